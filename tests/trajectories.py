"""Seeded trajectories of the shipped skills, as fingerprints: the behaviour a refactor must not change.

For each spec below, every operator's skill runs two seeded episodes in its Gymnasium env (observation,
achieved and desired goal, the shipped policy's action, reward, success flag and the true fluents of each
step), and every task runs one seeded closed-loop episode of the executor (each skill's observation and
action, the physics state and the fluents after every control step, and the episode's result). Each field
is stored as one 8-hex-digit digest per step, so a difference is reported at the first step it appears.

Regenerate (only when behaviour is meant to change, and say why in the commit):
    python tests/trajectories.py --write
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden" / "trajectories.json"
SPECS = ("blocks.sic", "blocks_goalframe_no_reach_retreat.sic")
SKILL_EPISODES = (1000, 1001)
TASK_SEEDS = (3, 4, 5)


def _digest(value) -> str:
    if isinstance(value, np.ndarray):
        data = np.ascontiguousarray(value).tobytes() + str(value.dtype).encode() + str(value.shape).encode()
    else:
        data = json.dumps(value, sort_keys=True, default=str).encode()
    return hashlib.sha256(data).hexdigest()[:8]


class _Recorder:
    def __init__(self) -> None:
        self.fields: dict[str, list[str]] = {}

    def add(self, name: str, value) -> None:
        self.fields.setdefault(name, []).append(_digest(value))

    def result(self) -> dict[str, str]:
        return {k: "".join(v) for k, v in sorted(self.fields.items())}


class _Recording:
    """A policy that records what it sees and what it does."""

    def __init__(self, policy, rec: _Recorder) -> None:
        self.policy, self.rec = policy, rec

    def act(self, obs: dict) -> np.ndarray:
        a = np.asarray(self.policy.act(obs))
        for k in ("observation", "achieved_goal", "desired_goal"):
            self.rec.add(f"skill_{k}", np.asarray(obs[k], dtype=np.float64))
        self.rec.add("skill_action", a)
        return a


def record() -> dict:
    """{case: {field: per-step digests}} for every skill and task of SPECS."""
    import sicdsl
    from sicdsl.learning.skillset import default_seed_dir, default_skills_dir, load_skill_set

    out: dict[str, dict[str, str]] = {}
    for name in SPECS:
        spec = ROOT / "specs" / name
        checked = sicdsl.check(spec)
        policies = load_skill_set(default_seed_dir(default_skills_dir(spec)), checked)
        for op in checked.domain.operators:
            env = sicdsl.make_env(spec, skill=op, seed=0, checked=checked)
            for ep in SKILL_EPISODES:
                rec = _Recorder()
                obs, info = env.reset(seed=ep)
                for _ in range(env.episode_length):
                    for k in ("observation", "achieved_goal", "desired_goal"):
                        rec.add(k, obs[k])
                    action = policies[op].act(obs)
                    rec.add("action", np.asarray(action))
                    obs, reward, _, truncated, info = env.step(action)
                    rec.add("reward", float(reward))
                    rec.add("is_success", bool(info["is_success"]))
                    rec.add("fluents", list(info["fluents"]))
                    if truncated:
                        break
                out[f"{name}:skill:{op}:{ep}"] = rec.result()
        for task in checked.domain.tasks:
            for seed in TASK_SEEDS:
                out[f"{name}:task:{task}:{seed}"] = _task_episode(checked, task, policies, seed)
    return out


def _task_episode(checked, task: str, policies: dict, seed: int) -> dict[str, str]:
    from sicdsl.chaining.executor import Executor

    rec = _Recorder()
    recording = {op: _Recording(p, rec) for op, p in policies.items()}
    ex = Executor(checked, task, recording, mode="closed")

    def hook(physics) -> None:
        d = physics.data.ptr
        rec.add("qpos", np.array(d.qpos))
        rec.add("qvel", np.array(d.qvel))
        rec.add("state_fluents", ex.rt.labeller.names(ex.rt.snap()))

    ex.runner.frame_hook = hook
    rec.add("result", ex.run(seed).to_json())
    return rec.result()


def first_difference(want: str, got: str) -> str:
    """Where two per-step digest strings first differ, in steps."""
    n = min(len(want), len(got)) // 8
    for i in range(n):
        if want[8 * i:8 * i + 8] != got[8 * i:8 * i + 8]:
            return f"step {i}"
    return f"length {len(got) // 8} steps, recorded {len(want) // 8}"


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/trajectories.py --write")
    GOLDEN.write_text(json.dumps(record(), indent=1, sort_keys=True) + "\n")
    print(GOLDEN)
