"""Training, loading and evaluating the paper's monolithic baselines (Section V-C): LR, CB and BP.

Each is one DDPG(+HER) policy for the spec's training task, trained by the same `Trainer` and with the same
defaults (`DDPGHERConfig`) as the skills it is compared with, on the task environment compiled from the spec
(sicdsl/runtime/monolithic.py, compilers/dmc/monolithic.py: rewards, landmarks, stages, object slots, episode
lengths are described there). What differs per method, and why:

| method | reward | relabelling | stages | other config |
|---|---|---|---|---|
| `lr` | landmarks achieved so far (0 .. #landmarks) | none: the reward is no function of a goal | - | `clip_target_q=False` (returns are positive) |
| `cb` | 0 / -1: the stage's goal bodies within tolerance | HER 'future' | 3, from the plan's prefixes | `curriculum_check_every=10000` |
| `bp` | -(bodies out of their goals) | HER 'future' | - | `clip_target_q=False` (returns go below -1/(1-gamma)) |

Every method also averages its target networks after each skill's rollout batch of updates (`target_cycle_steps`,
`trainer_config`), not after each of its own (far longer) rollout batches.

CB's stage advances when `curriculum_window` episodes of the deterministic policy on the current stage succeed
at least `curriculum_advance` of the time (the trainer checks every `curriculum_check_every` env steps, which
CB sets to 10 000 here: a check of 10 episodes of 300 steps costs 3 000 uncounted steps). Training episodes put
the bodies into shuffled object slots (slot rule `largest`; with `--slots training` each body has its own slot
and no other task's bodies fit; with `--slots objects` each body of whichever task has its own slot, read by
networks shared across objects); the trainer's evaluation, and `evaluate_baseline`, run the task itself (the
whole goal, bodies in the first slots). `--config` overrides (`parse_overrides`) apply on top.

`--config start_curriculum=plan` (any method; off by default, as in the paper) starts `curriculum_fraction` of
the training episodes from the training plan's states inside the current stage (its waypoints: for LR and BP,
whose one stage is the whole task, every state along the plan where an operator starts but the first),
realised with L⁻¹ as the SIC skills' starts are, each moved as from a level of the skills' reverse start
curriculum drawn uniformly (`curriculum_first_steps`, `curriculum_growth`, `curriculum_max_steps`; or not
moved): the monolithic policy then trains from the starts the skill set trains from, and from states between
them like those the reverse start curriculum gave its skills (not those after the last operator: the plan's
final state is no waypoint). An LR episode from a waypoint counts the landmarks the plan achieved before it.
CB's checks still run from the stage's own start, so a stage advances on what it asks for.

`--config stage_episodes=plan` (CB only; off by default) gives each stage its own episode length, the time the
training plan gives the skills of its span (sicdsl/runtime/monolithic.py `curriculum_stages`), in training and
in its checks, where by default every stage runs the task's: as a curriculum over tasks of growing size gives
each its own episode. Placing the first cube then takes episodes of two operators' time, not of the whole
plan's, so a stage's episodes start over from its starts and waypoints as often as that time allows.

A run directory holds the trainer's files (policy.pt, checkpoint, progress.csv, train.log, summary.json) and
`manifest.json` (method, task, spec, seed, steps, t80, success, config, layout, landmarks, stages).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from compilers.dmc.curriculum import ReverseCurriculum
from compilers.dmc.monolithic import (
    MonolithicError,
    SlotLayout,
    SlotRule,
    StageCurriculum,
    slot_layout,
    task_bodies,
)
from sicdsl.checked import CheckedSpec
from sicdsl.errors import SicError
from sicdsl.fileio import atomic_write
from sicdsl.language.formulas import literal_str
from sicdsl.learning.skillset import (
    parse_overrides,
    portable_command,
    portable_path,
    read_manifest,
    train_with_notices,
    versions,
)

METHODS: tuple[str, ...] = ("lr", "cb", "bp")
REWARD_OF = {"lr": "landmarks", "cb": "binary", "bp": "incremental"}
NAMES = {"lr": "Landmark-Rewarding", "cb": "Curriculum-Based", "bp": "Binary-Policy"}
BASELINE_FORMAT = "sicdsl-baseline-1"

if TYPE_CHECKING:
    from sicdsl.learning.ddpg_her import DDPGHERConfig, Policy


class BaselineError(SicError):
    """A baseline that cannot be trained, loaded or evaluated as asked."""


def _check_method(method: str) -> str:
    if method not in METHODS:
        raise BaselineError(f"unknown baseline method `{method}`: one of {', '.join(METHODS)}")
    return method


def training_task(checked: CheckedSpec, task: str | None = None) -> str:
    """`task`, else the spec's one task marked `training`; BaselineError where there is none or several."""
    if task is not None:
        if task not in checked.domain.tasks:
            from sicdsl.diagnostics import did_you_mean

            raise BaselineError(f"no task `{task}` in {checked.path}{did_you_mean(task, checked.domain.tasks)}")
        return task
    marked = checked.domain.training_tasks()
    if len(marked) != 1:
        raise BaselineError(f"{checked.path} marks {len(marked)} tasks `training` ({', '.join(marked) or 'none'}); a "
                            "monolithic baseline trains on one: name it")
    return marked[0]


def baseline_config(method: str, seed: int = 0) -> DDPGHERConfig:
    """The trainer config of `method` before overrides: the skills' defaults with the method's changes (see the
    module docstring)."""
    from sicdsl.learning.ddpg_her import DDPGHERConfig

    cfg = DDPGHERConfig(seed=seed)
    if _check_method(method) == "lr":
        return dataclasses.replace(cfg, relabel_strategy="none", clip_target_q=False)
    if method == "bp":
        return dataclasses.replace(cfg, clip_target_q=False)
    return dataclasses.replace(cfg, curriculum_check_every=10_000)


@dataclass
class BaselinePlan:
    """What one method's environments are built from (all read off the spec and its training plan)."""

    method: str
    task: str
    layout: SlotLayout
    landmarks: list
    stages: list
    """CB's stages; LR's and BP's one stage, the whole task (both with the plan's states inside as waypoints).
    Each CB stage carries the time its span of the plan gives (`span_steps`); it runs episodes that long only in
    the plan `for_config` gives a config with `stage_episodes=plan`."""
    episode_length: int
    operator_steps: int
    """The planned operators' mean episode length: a skill's episode, the unit of the trainer's cycle."""

    def for_config(self, cfg: DDPGHERConfig) -> "BaselinePlan":
        """The plan a run of trainer config `cfg` trains by: its stages run the task's episode unless `cfg` asks
        for each stage's own (`stage_episodes=plan`)."""
        if cfg.stage_episodes != "plan":
            return self
        return dataclasses.replace(self, stages=[st.with_own_episodes() for st in self.stages])

    def metadata(self, checked: CheckedSpec) -> dict:
        """What the run records, a resume compares (operator, signature, dims) and a loaded policy is checked by."""
        return {"format": BASELINE_FORMAT, "spec_hash": checked.spec_hash(), "operator": f"baseline:{self.method}",
                "signature": f"{NAMES[self.method]} on {self.task}" + _rule_note(self.layout), "method": self.method, "task": self.task,
                "obs_dim": self.layout.obs_dim, "goal_dim": self.layout.goal_dim, "layout": self.layout.describe(),
                "landmarks": [literal_str(lit) for lit in self.landmarks],
                "stages": [st.describe() for st in self.stages], "episode_length": self.episode_length}


def _rule_note(layout: SlotLayout) -> str:
    """The slot rule's part of the signature a resume compares: two rules can give inputs of one size (where the
    training task is the largest), but one shuffles the bodies and the other does not. Empty for `largest`, so
    runs trained before there was a choice keep their signature."""
    return "" if layout.rule == "largest" else f" ({layout.rule} slots)"


def baseline_plan(checked: CheckedSpec, method: str, task: str | None = None,
                  slots: SlotRule = "largest") -> BaselinePlan:
    """Landmarks (LR), stages (CB), the slot layout (by rule `slots`, compilers/dmc/monolithic.py) and the
    episode length of `method` on the training task."""
    from sicdsl.runtime.monolithic import (
        curriculum_stages,
        monolithic_episode_steps,
        plan_episode_steps,
        plan_landmarks,
        task_stage,
    )

    task = training_task(checked, task)
    landmarks = plan_landmarks(checked, task) if _check_method(method) == "lr" else []
    stages = curriculum_stages(checked, task) if method == "cb" else [task_stage(checked, task)]
    try:
        layout = slot_layout(checked, len(landmarks), slots, task)
    except MonolithicError as e:
        raise BaselineError(str(e)) from None
    per_op = plan_episode_steps(checked, task)  # planned once: the episode is their sum
    length = sum(per_op) or monolithic_episode_steps(checked, task)
    return BaselinePlan(method, task, layout, landmarks, stages, length,
                        round(length / len(per_op)) if per_op else length)


def trainer_config(plan: BaselinePlan, overrides: list[str], seed: int) -> DDPGHERConfig:
    """`baseline_config` with `overrides`, and the target networks averaged after the updates of a skill's
    rollout batch (`n_envs` episodes of `plan.operator_steps`) unless the overrides set `target_cycle_steps`:
    the skills' cycle of gradient updates per target average (40 with the defaults), where once per rollout
    batch of the monolithic episodes (as long as the plan's operators' together: four to twelve skills' long)
    would average the targets as many times more rarely per update and slow the propagation of a sparse reward
    accordingly. With `target_update=update` (an average after every update) it stays 0. BaselineError for a
    start curriculum a monolithic policy has no use for (`reverse` is a skill's)."""
    cfg = parse_overrides(overrides, baseline_config(plan.method, seed))
    if cfg.start_curriculum not in ("none", "plan"):
        raise BaselineError(f"start_curriculum={cfg.start_curriculum} is not one of a monolithic baseline: 'none' "
                            "(every episode from its stage's start) or 'plan' (curriculum_fraction of them from "
                            "the states along the training plan)")
    if cfg.start_curriculum == "plan":
        waypoint_horizons(cfg)
    if cfg.stage_episodes != "task" and plan.method != "cb":
        raise BaselineError(f"stage_episodes={cfg.stage_episodes} sets the episode length of a curriculum's stages "
                            f"(--method cb); {NAMES[plan.method]} trains on one stage, the task")
    if cfg.stage_episodes != "task" and cfg.episode_length:
        raise BaselineError(f"episode_length={cfg.episode_length} makes every episode that long; stage_episodes="
                            f"{cfg.stage_episodes} gives each stage its own: set one of them")
    if plan.layout.object_input is not None and len(cfg.hidden_sizes) < 2:
        raise BaselineError(f"hidden_sizes={tuple(cfg.hidden_sizes)}: networks shared across objects (--slots objects) "
                            "need two or more hidden layers (an embedding per object, then one that reads it beside all of them)")
    if cfg.target_update != "cycle" or any(o.split("=", 1)[0].strip() == "target_cycle_steps" for o in overrides):
        return cfg
    return dataclasses.replace(cfg, target_cycle_steps=cfg.n_envs * plan.operator_steps)


def waypoint_horizons(cfg: DDPGHERConfig) -> list[int]:
    """The horizons of the reverse start curriculum `cfg` sets (`curriculum_*`), by which `start_curriculum=plan`
    moves its starts from the plan's states; BaselineError for settings no curriculum has."""
    try:
        return ReverseCurriculum(fraction=cfg.curriculum_fraction, first_steps=cfg.curriculum_first_steps,
                                 growth=cfg.curriculum_growth, max_steps=cfg.curriculum_max_steps, advance=0.0,
                                 window=1, check_every=1).horizons()
    except ValueError as e:
        raise BaselineError(f"training config: {e}") from None


class BaselineEnvs(NamedTuple):
    """The env factories of one baseline run (each call builds one env, seeded from the run's own stream)."""

    train: Callable[[], Any]
    """Training: the current stage (CB), bodies in shuffled slots (slot rule `largest`), part of the episodes
    from its waypoints."""
    evaluate: Callable[[], Any]
    """The trainer's evaluation: the task itself, bodies in the first slots."""
    check: Callable[[], Any]
    """CB's stage checks: the current stage from its own start, whatever the waypoints, slots as in training."""


def baseline_envs(checked: CheckedSpec, plan: BaselinePlan, cfg: DDPGHERConfig, seed: int,
                  curriculum: StageCurriculum | None = None) -> BaselineEnvs:
    """The envs `train_baseline` trains, evaluates and checks with (module docstring); the stages' episodes as
    `cfg` asks (`BaselinePlan.for_config`)."""
    from sicdsl.runtime.monolithic import make_monolithic_env

    plan = plan.for_config(cfg)

    reward = REWARD_OF[plan.method]
    fraction = cfg.curriculum_fraction if cfg.start_curriculum == "plan" else 0.0
    horizons = waypoint_horizons(cfg) if fraction else []
    env_seeds = iter(range(seed * 1000, seed * 1000 + 10_000))

    def staged(waypoints: float):
        return make_monolithic_env(checked, plan.task, plan.layout, reward, seed=next(env_seeds), landmarks=plan.landmarks,
                                   stages=plan.stages, curriculum=curriculum,
                                   shuffle_slots=plan.layout.shuffled,
                                   episode_length=plan.episode_length, waypoint_fraction=waypoints,
                                   waypoint_horizons=horizons)

    def evaluate():
        return make_monolithic_env(checked, plan.task, plan.layout, reward, seed=next(env_seeds), landmarks=plan.landmarks,
                                   episode_length=plan.episode_length)

    return BaselineEnvs(lambda: staged(fraction), evaluate, lambda: staged(0.0))


def trained_slots(run: Path) -> SlotRule | None:
    """The slot rule run directory `run` was trained with (its checkpoint's, else its policy's metadata; a run
    from before the choice existed: `largest`), or None where it holds neither or they cannot be read."""
    from sicdsl.learning.checkpoint import CHECKPOINT_NAME, CheckpointError, load_torch

    for name in (CHECKPOINT_NAME, "policy.pt"):
        path = Path(run) / name
        if not path.exists():
            continue
        try:
            state = load_torch(path)
        except CheckpointError:
            continue  # the trainer's resume, or loading the policy, reports an unreadable file
        layout = (state.get("metadata") or {}).get("layout") if isinstance(state, dict) else None
        if isinstance(layout, dict):
            return layout.get("rule", "largest")
    return None


def resolve_slots(out: Path, seeds: list[int], slots: SlotRule | None, resume: bool, overwrite: bool) -> SlotRule:
    """The slot rule to train `seeds` into run folder `out` with: `slots`, or where it is not given the one the
    folder's runs were trained with (default `largest`). BaselineError where `slots` differs from a run that
    the command would continue, or from another seed's in the folder (one folder, one input: `sicdsl eval
    --policy OUT` averages its seeds)."""
    replaced = {f"seed{s}" for s in seeds} if overwrite else set()
    kept = [] if not Path(out).is_dir() else sorted(
        (d for d in Path(out).iterdir() if d.is_dir() and d.name.startswith("seed") and d.name not in replaced),
        key=lambda d: (len(d.name), d.name))
    if not resume:
        kept = [d for d in kept if d.name not in {f"seed{s}" for s in seeds}]  # claim_run_dir refuses those
    rules = {d: r for d in kept if (r := trained_slots(d)) is not None}
    if slots is None:
        found = sorted(set(rules.values()))
        return found[0] if len(found) == 1 else "largest"
    for d, rule in rules.items():
        if rule != slots:
            resumed = resume and d.name in {f"seed{s}" for s in seeds}
            raise BaselineError(f"{d} was trained with --slots {rule}: "
                                + (f"resume it with --slots {rule}" if resumed else f"train with --slots {rule}")
                                + " (or without --slots), or into another --out")
    return slots


def train_baseline(checked: CheckedSpec, spec_path: str | Path, method: str, steps: int, seed: int, out: Path,
                   overrides: list[str], resume: bool, progress: bool = True, overwrite: bool = False,
                   task: str | None = None, slots: SlotRule = "largest") -> dict:
    """Train (or resume) baseline `method` ('lr', 'cb' or 'bp') on the training task for `steps` env steps into
    run directory `out`, and write its manifest; returns the manifest (`nothing_to_do` where a resume was
    already there). `overrides` are `key=value` trainer config strings, as `sicdsl train --config` takes;
    `slots` the slot rule of its input (a resume with another one is refused: the input differs)."""
    from sicdsl.learning.ddpg_her import Trainer

    out = Path(out)
    plan = baseline_plan(checked, method, task, slots)
    cfg = trainer_config(plan, overrides, seed)
    plan = plan.for_config(cfg)
    meta = plan.metadata(checked)
    curriculum = None
    if method == "cb":
        try:
            curriculum = StageCurriculum(len(plan.stages), advance=cfg.curriculum_advance, window=cfg.curriculum_window,
                                         check_every=cfg.curriculum_check_every)
        except ValueError as e:
            raise BaselineError(f"training config: {e}") from None
    envs = baseline_envs(checked, plan, cfg, seed, curriculum)

    t0 = time.time()
    with Trainer(envs.train, cfg, out, meta, resume=resume, progress=progress, name=f"{method}:{plan.task}",
                 overwrite=overwrite, eval_env_fn=envs.evaluate, curriculum=curriculum,
                 curriculum_env_fn=envs.check if curriculum is not None else None) as trainer:
        summary = train_with_notices(trainer, steps)
    path = out / "manifest.json"
    if summary.get("nothing_to_do"):
        return {**(read_manifest(path) or {"method": method, "steps": summary.get("env_steps")}), "nothing_to_do": True}
    manifest = {
        "format": BASELINE_FORMAT, "method": method, "name": NAMES[method], "task": plan.task,
        "spec": portable_path(spec_path, out),
        "spec_hash": meta["spec_hash"], "command": portable_command(sys.argv, out), "versions": versions(),
        "seed": seed, "steps": summary.get("env_steps"), "t80": summary.get("t80"),
        "final_success": summary.get("final_success"), "wall_s": summary.get("wall_s", time.time() - t0),
        "config": dataclasses.asdict(cfg), "episode_length": plan.episode_length, "layout": plan.layout.describe(),
        "landmarks": meta["landmarks"], "stages": meta["stages"],
    }
    if curriculum is not None:
        manifest["curriculum"] = curriculum.state_dict()
    old = read_manifest(path) if resume else None
    if old is not None:
        manifest["history"] = old.get("history", []) + [{k: old.get(k) for k in ("command", "steps", "t80", "final_success")}]
    text = json.dumps(manifest, indent=1, default=str).encode()
    atomic_write(path, lambda f: f.write(text))
    return manifest


@dataclass
class Baseline:
    """A trained baseline: its policy, what it was trained as, and its run directory."""

    policy: Policy
    method: str
    task: str
    layout: SlotLayout
    directory: Path
    metadata: dict


def load_baseline(directory: str | Path, checked: CheckedSpec | None = None) -> Baseline:
    """The baseline in run directory `directory` (its policy.pt); with `checked`, BaselineError unless the
    spec's slot layout is the one the policy was trained with."""
    import torch

    from sicdsl.learning.checkpoint import CheckpointError
    from sicdsl.learning.ddpg_her import Policy

    directory = Path(directory)
    p = directory / "policy.pt"
    if not p.exists():
        raise BaselineError(f"no trained baseline in {directory} (missing {p})")
    torch.set_num_threads(1)
    try:
        pol = Policy.load(p)
    except CheckpointError as e:
        raise BaselineError(str(e)) from None
    meta = pol.metadata
    if meta.get("format") != BASELINE_FORMAT or meta.get("method") not in METHODS:
        raise BaselineError(f"{p} is not a monolithic baseline's policy (a skill's? skills load with --skills)")
    lay = meta["layout"]
    layout = SlotLayout(int(lay["n_slots"]), tuple((str(k), int(d), float(t)) for k, d, t in lay["goal_slices"]),
                        int(lay["n_landmarks"]), lay.get("rule", "largest"))
    if checked is not None:
        if layout.rule != "largest" and meta["task"] not in checked.domain.tasks:
            raise BaselineError(f"baseline {directory} was trained on task `{meta['task']}`, which {checked.path} "
                                "does not have")
        try:
            want = slot_layout(checked, layout.n_landmarks, layout.rule, meta["task"])
        except MonolithicError as e:
            raise BaselineError(str(e)) from None
        if want != layout:
            raise BaselineError(f"baseline {directory} was trained with slot layout {layout.describe()}, but "
                                f"{checked.path} gives {want.describe()}")
    return Baseline(pol, meta["method"], meta["task"], layout, directory, meta)


def _holds_after_settle(task, settle_window: int) -> bool:
    """The chain's end test (sicdsl/chaining/executor.py): open the gripper and hold still until the scene
    settles (at most 3 settle windows), then the goal must hold at every step of one settle window."""
    hold = np.array([0.0, 0.0, 0.0, 1.0])
    for _ in range(3 * settle_window):
        task.step(hold)
        if np.abs(task.physics.data.ptr.qvel).max() < 0.05:
            break
    for _ in range(settle_window):
        task.step(hold)
        if not task.rt.goal_holds(task.rt.state(task.snapshot())):
            return False
    return True


def refuse_unfit(checked: CheckedSpec, baseline: Baseline, task: str) -> None:
    """BaselineError where `baseline`'s slots do not fit `task`'s bodies: more bodies than slots, or, for one
    trained with `--slots training` (every slot always full), fewer: an empty slot is an input it never saw; for
    `--slots objects`, a task without bodies."""
    n = len(task_bodies(checked.domain, checked.domain.tasks[task]))
    k, rule = baseline.layout.n_slots, baseline.layout.rule
    if baseline.layout.fits(n):
        return
    if rule == "objects":
        raise BaselineError(f"task `{task}` has no body for baseline {baseline.directory} to see (--slots objects: "
                            "one slot per body of the task)")
    raise BaselineError(f"task `{task}` has {n} bodies, but baseline {baseline.directory} "
                        + (f"sees {k}" if n > k else f"was trained with all its {k} slots full")
                        + f" (--slots {rule}: one slot per body of {baseline.task}): evaluate it on tasks of "
                        + (f"{k} bodies" if rule == "training" else f"at most {k} bodies")
                        + ", or train with --slots objects (or largest) to see every task's bodies")


def evaluate_baseline(checked: CheckedSpec, baseline: Baseline | str | Path, task: str, episodes: int,
                      seed: int = 0, seeds: list[int] | None = None, episode_length: int | None = None) -> list[bool]:
    """Success of each episode of `baseline` on `task`: episode k from seed `seed + k` (or `seeds`), the scene a
    chain of skills gets from that seed; the deterministic policy acts for the task's monolithic episode length
    (`monolithic_episode_steps`, or `episode_length`), then the chain's end test decides: the goal under L
    must hold once the gripper has opened and the scene settled, over the settle window."""
    from sicdsl.runtime.monolithic import make_monolithic_env

    if not isinstance(baseline, Baseline):
        baseline = load_baseline(baseline, checked)
    if task not in checked.domain.tasks:
        from sicdsl.diagnostics import did_you_mean

        raise BaselineError(f"no task `{task}` in {checked.path}{did_you_mean(task, checked.domain.tasks)}")
    refuse_unfit(checked, baseline, task)
    seeds = list(seeds) if seeds is not None else [seed + k for k in range(episodes)]
    layout = baseline.layout.for_bodies(len(task_bodies(checked.domain, checked.domain.tasks[task])))
    env = make_monolithic_env(checked, task, layout, REWARD_OF[baseline.method], episode_length=episode_length)
    t = env.task
    window = int(checked.setting("settle_steps", 10))
    out = []
    for s in seeds:
        t.reseed(s)
        t.initialize_episode()
        for _ in range(t.episode_steps):
            ob = t.get_observation()
            t.step(baseline.policy.act(ob))
        out.append(_holds_after_settle(t, window))
    return out


__all__ = [
    "METHODS",
    "NAMES",
    "Baseline",
    "BaselineError",
    "BaselineEnvs",
    "BaselinePlan",
    "baseline_envs",
    "baseline_config",
    "baseline_plan",
    "evaluate_baseline",
    "load_baseline",
    "refuse_unfit",
    "resolve_slots",
    "train_baseline",
    "trained_slots",
    "trainer_config",
    "training_task",
    "waypoint_horizons",
]
