"""Carry a trained skill over a spec edit that removes observation features the skill never saw vary.

A context slot that no training start fills reads as a constant in every training episode, and the
normaliser maps such a feature to 0 whatever its value (`Normalizer.CONSTANT_STD`): the policy is the same
function without it. Replacing `below = goal_on(o, *) max 2` by `below = mean goal_on(o, *)` removes the
never-filled second slot (and fills the first with the mean, which for every training start is its one
object), so the trained actor and normalisers, less those inputs, are the policy of the edited spec on
every state training produced. `drop_observation_features` refuses a feature that did vary: then the edit
changes what the skill sees and it must be retrained.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from sicdsl.checked import CheckedSpec
from sicdsl.errors import SicError
from sicdsl.fileio import atomic_write
from sicdsl.learning.ddpg_her import Normalizer, Policy, build_mlp


class PortError(SicError):
    pass


def _first_layer_cols(state: dict, cols: torch.Tensor) -> dict:
    """A network's state dict with its first Linear reading only the input columns `cols`."""
    out = {k: v.clone() for k, v in state.items()}
    out["0.weight"] = out["0.weight"][:, cols]
    return out


def _refuse_varied(norm: Normalizer, drop: list[int]) -> None:
    """PortError unless the normaliser maps every feature of `drop` to 0 (it never varied in training)."""
    varied = [i for i in drop if norm.inv_std[i] != 0.0]
    if varied:
        raise PortError(f"observation features {varied} varied in training, so the policy depends on them; "
                        "dropping them would change the skill: retrain it")


def drop_observation_features(policy: Policy, drop: list[int]) -> Policy:
    """The same policy on observations without the features `drop`, each one it normalises to 0."""
    drop = sorted(set(int(i) for i in drop))
    if any(i < 0 or i >= policy.obs_dim for i in drop):
        raise PortError(f"feature indices {drop} are outside the observation (size {policy.obs_dim})")
    _refuse_varied(policy.o_norm, drop)
    keep = np.setdiff1d(np.arange(policy.obs_dim), drop)
    o = policy.o_norm
    o_new = Normalizer(len(keep), o.eps, o.clip, o.clip_obs)
    o_new.load_state_dict({"count": o.count, "mean": torch.from_numpy(o.mean64[keep].copy()),
                           "m2": torch.from_numpy(o.m2[keep].copy()), "eps": o.eps, "clip": o.clip, "clip_obs": o.clip_obs})
    cols = torch.from_numpy(np.concatenate([keep, policy.obs_dim + np.arange(policy.goal_dim)]))
    state = _first_layer_cols(policy.actor.state_dict(), cols)
    actor = build_mlp(len(keep) + policy.goal_dim, policy.hidden_sizes, policy.act_dim, tanh=True)
    actor.load_state_dict(state)
    meta = dict(policy.metadata, obs_dim=len(keep))
    return Policy(actor, o_new, policy.g_norm, policy.action_low, policy.action_high, policy.hidden_sizes, meta)


def _hashes(meta: dict) -> dict:
    """The fields that say which skill a run is (its hashes, and the content the skill hash is taken of)."""
    return {k: meta[k] for k in ("spec_hash", "skill_hash", "skill_format", "skill_content", "legacy_skill_hash")
            if k in meta}


def mean_slot_features(checked: CheckedSpec, op_name: str, slot_name: str, old_max: int) -> list[int]:
    """The observation features of slots 2..`old_max` of `slot_name`, which a `pred(o, *) max old_max` slot had
    and the spec's `mean pred(o, *)` slot of that name no longer has (the layout of `SkillView`)."""
    from compilers.dmc.state import GRIPPER_OBS, OBJECT_OBS
    from compilers.dmc.tasks import SkillView

    op = checked.domain.operators[op_name]
    at = next((k for k, s in enumerate(op.context) if s.name == slot_name and s.form == "mean"), None)
    if at is None:
        raise PortError(f"`{op_name}` in {checked.path} has no `mean` context slot named `{slot_name}`")
    first = len(SkillView(op).bodies) + sum(s.max for s in op.context[:at])  # the slot's object in the observation
    start = GRIPPER_OBS + OBJECT_OBS * (first + 1)  # after the slot's first object, where old slots 2.. were
    return list(range(start, start + OBJECT_OBS * (old_max - 1)))


def port_skill_dir(skill_dir: Path, checked: CheckedSpec, op_name: str, drop: list[int], how: str) -> dict:
    """Rewrite `skill_dir`/policy.pt and manifest.json for the spec `checked`: the policy without `drop`,
    stamped with today's spec and skill hashes; the manifest keeps its training record and says what was
    done under `ported` (`how`: the command)."""
    from sicdsl.learning.skillset import skill_metadata

    pol = Policy.load(skill_dir / "policy.pt")
    if pol.metadata.get("operator") not in (None, op_name):
        raise PortError(f"{skill_dir} holds a skill for `{pol.metadata['operator']}`, not `{op_name}`")
    want = skill_metadata(checked, op_name)  # dimensions and hashes from one reading of the initial set
    if pol.obs_dim == want["obs_dim"]:
        raise PortError(f"{skill_dir} already observes {pol.obs_dim} numbers, as `{op_name}` in {checked.path} does: "
                        "nothing to port (ported before?)")
    new = drop_observation_features(pol, drop)
    if (new.obs_dim, new.goal_dim) != (want["obs_dim"], want["goal_dim"]):
        raise PortError(f"{skill_dir}: without {len(drop)} features the skill observes {new.obs_dim} and {new.goal_dim} "
                        f"numbers, but `{op_name}` in {checked.path} has {want['obs_dim']} and {want['goal_dim']}")
    old_meta = dict(pol.metadata)
    new.metadata.update(_hashes(want))
    new.save(skill_dir / "policy.pt")
    mpath = skill_dir / "manifest.json"
    manifest = json.loads(mpath.read_text()) if mpath.exists() else {}
    manifest["ported"] = manifest.get("ported", []) + [{
        "command": how, "dropped_features": [int(i) for i in drop],
        "from": {k: old_meta.get(k) for k in ("spec_hash", "skill_hash", "obs_dim")},
    }]
    manifest.update(_hashes(want), obs_dim=new.obs_dim)
    text = json.dumps(manifest, indent=1, default=str).encode()
    atomic_write(mpath, lambda f: f.write(text))
    return manifest


def port_checkpoint_dir(src: Path, dst: Path, checked: CheckedSpec, op_name: str, drop: list[int], how: str) -> dict:
    """Write a resumable copy of the training run `src` (checkpoint.pt, its replay buffer, manifest and logs) to
    `dst` for the spec `checked`: actor, critic, their targets and Adam moments read no `drop` features, the
    normaliser and every stored observation lose them, and the metadata carry the new hashes. As for
    `port_skill_dir`, a feature that varied in training is refused. `sicdsl train ... --resume` continues it."""
    import shutil

    from sicdsl.learning.checkpoint import load_arrays, load_torch, save_arrays, save_torch
    from sicdsl.learning.ddpg_her import CHECKPOINT_FORMAT
    from sicdsl.learning.skillset import skill_metadata

    src, dst = Path(src), Path(dst)
    if not (src / "checkpoint.pt").exists():
        raise PortError(f"{src} holds no checkpoint.pt: there is no training run to port")
    if (dst / "checkpoint.pt").exists():
        raise PortError(f"{dst} already holds a checkpoint: port into an empty directory")
    state = load_torch(src / "checkpoint.pt")
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise PortError(f"{src / 'checkpoint.pt'} is not a sicdsl DDPG+HER checkpoint")
    meta, dims = state["metadata"], state["dims"]
    if int((state.get("config") or {}).get("n_critics", 1)) > 1:
        raise PortError(f"{src} trains an ensemble of critics (n_critics > 1): porting a checkpoint handles one "
                        "critic only; port its policy (policy.pt) instead, or train afresh")
    if meta.get("operator") not in (None, op_name):
        raise PortError(f"{src} is a training run of `{meta['operator']}`, not `{op_name}`")
    want = skill_metadata(checked, op_name)
    obs_dim, goal_dim, act_dim = int(dims["obs_dim"]), int(dims["goal_dim"]), int(dims["act_dim"])
    drop = sorted(set(int(i) for i in drop))
    keep = np.setdiff1d(np.arange(obs_dim), drop)
    if (len(keep), goal_dim) != (want["obs_dim"], want["goal_dim"]):
        raise PortError(f"{src}: without {len(drop)} features the skill observes {len(keep)} and {goal_dim} numbers, "
                        f"but `{op_name}` in {checked.path} has {want['obs_dim']} and {want['goal_dim']}")
    o = Normalizer(obs_dim)
    o.load_state_dict(state["o_norm"])
    _refuse_varied(o, drop)
    actor_cols = torch.from_numpy(np.concatenate([keep, obs_dim + np.arange(goal_dim)]))
    critic_cols = torch.from_numpy(np.concatenate([keep, obs_dim + np.arange(goal_dim + act_dim)]))
    for net, cols in (("actor", actor_cols), ("actor_targ", actor_cols), ("critic", critic_cols), ("critic_targ", critic_cols)):
        state[net] = _first_layer_cols(state[net], cols)
    for opt, cols in (("actor_opt", actor_cols), ("critic_opt", critic_cols)):
        first = state[opt]["param_groups"][0]["params"][0]  # the first Linear's weight
        moments = state[opt]["state"][first]
        for k in ("exp_avg", "exp_avg_sq"):
            moments[k] = moments[k][:, cols].clone()
    state["o_norm"] = dict(state["o_norm"], mean=state["o_norm"]["mean"][keep].clone(), m2=state["o_norm"]["m2"][keep].clone())
    state["metadata"] = dict(meta, **_hashes(want), obs_dim=len(keep))
    state["dims"] = dict(dims, obs_dim=len(keep))
    arrays = load_arrays(src / state["replay_file"])
    arrays["o"] = np.ascontiguousarray(arrays["o"][..., keep])
    dst.mkdir(parents=True, exist_ok=True)
    for name in ("progress.csv", "summary.json", "learning_curve.png", "train.log"):
        if (src / name).exists():
            shutil.copy2(src / name, dst / name)
    save_arrays(dst / state["replay_file"], arrays)
    save_torch(state, dst / "checkpoint.pt")
    if (src / "policy.pt").exists():
        pol = drop_observation_features(Policy.load(src / "policy.pt"), drop)
        pol.metadata.update(_hashes(want))
        pol.save(dst / "policy.pt")
    manifest = json.loads((src / "manifest.json").read_text()) if (src / "manifest.json").exists() else {}
    manifest["ported"] = manifest.get("ported", []) + [{
        "command": how, "dropped_features": drop, "from": {k: meta.get(k) for k in ("spec_hash", "skill_hash", "obs_dim")},
        "run": str(src),
    }]
    manifest.update(_hashes(want), obs_dim=len(keep))
    text = json.dumps(manifest, indent=1, default=str).encode()
    atomic_write(dst / "manifest.json", lambda f: f.write(text))
    return manifest
