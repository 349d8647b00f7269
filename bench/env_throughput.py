"""Env steps per second of compiled envs beside raw mj_step of the same model, and the L⁻¹ sampler.

Prints one JSON object. Run on an otherwise idle machine (no training in the background):

    .venv/bin/python bench/env_throughput.py [--steps 3000] [--fetch]

- `env`: for the LiftUp skill env and the InTowerOfThree task env, random actions (drawn before the
  timed loop), measured in
  interleaved rounds with raw `mujoco.mj_step(model, data, 20)` on the env's own model and data,
  so both see the same machine state; `ratio` = env / raw (target >= 0.8); `reading_fluents_every_step`
  repeats it with info["fluents"] read (L run) every step. `with_resets` also
  counts a reset every 50 steps (what the Fetch script below does).
- `dm_env_vs_gymnasium`: the dm-control Environment of the same skill or task beside the Gymnasium env,
  same actions, alternating rounds; `ratio` = dm_env / Gymnasium (target >= 0.95).
- `sampler`: realised initial states per second and acceptance rate per operator.
- `--fetch`: runs ../shared/peers/fetch_throughput.sh in the same run (gymnasium-robotics Fetch
  in its own venv with mujoco<3.4) for the side-by-side comparison.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import sicdsl  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "specs" / "blocks.sic"


def interleaved(env, steps: int, rounds: int = 10, read_fluents: bool = False) -> dict:
    """Env step rate vs raw mj_step(20) rate, alternating rounds of `steps // rounds` each.

    info["fluents"] is labelled when read: with `read_fluents` every step pays for L."""
    env.reset(seed=0)
    env.action_space.seed(0)
    m, d = env.physics.model.ptr, env.physics.data.ptr
    per = max(1, steps // rounds)
    t_env = t_raw = 0.0
    actions = np.random.default_rng(0).uniform(-1, 1, size=(per, 4))  # drawn outside the timed loops
    for _ in range(rounds):
        env.reset()
        t = time.perf_counter()
        for k in range(per):
            info = env.step(actions[k])[4]
            if read_fluents:
                len(info["fluents"])
        t_env += time.perf_counter() - t
        t = time.perf_counter()
        for _ in range(per):
            mujoco.mj_step(m, d, 20)
        t_raw += time.perf_counter() - t
    n = per * rounds
    return {"env_steps_per_s": round(n / t_env, 1), "raw_steps_per_s": round(n / t_raw, 1), "ratio": round(t_raw / t_env, 3)}


def dm_vs_gym(steps: int, rounds: int = 10, **kw) -> dict:
    """The dm-control `control.Environment` (sicdsl.runtime.dmc.make_dm_env) beside the Gymnasium env of the same
    skill or task, same actions, in alternating rounds; `ratio` = dm_env rate / Gymnasium rate (target >= 0.95).
    Neither resets inside a round (the dm env's time limit is set beyond the round)."""
    from sicdsl.runtime.dmc import make_dm_env

    gym_env = sicdsl.make_env(SPEC, seed=0, fluents_in_info=False, **kw)
    dm_env = make_dm_env(SPEC, seed=0, time_limit_steps=10**9, **kw)
    per = max(1, steps // rounds)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(per, 4))
    t_gym = t_dm = 0.0
    for _ in range(rounds):
        gym_env.reset()
        t = time.perf_counter()
        for k in range(per):
            gym_env.step(actions[k])
        t_gym += time.perf_counter() - t
        dm_env.reset()
        t = time.perf_counter()
        for k in range(per):
            dm_env.step(actions[k])
        t_dm += time.perf_counter() - t
    n = per * rounds
    return {"dm_env_steps_per_s": round(n / t_dm, 1), "gymnasium_steps_per_s": round(n / t_gym, 1),
            "ratio": round(t_gym / t_dm, 3)}


def with_resets(env, steps: int) -> float:
    env.reset(seed=1)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return round(steps / (time.perf_counter() - t), 1)


def sampler(op: str, n: int) -> dict:
    env = sicdsl.make_env(SPEC, skill=op, seed=0)
    sam = env.task.rt.sampler
    t = time.perf_counter()
    for _ in range(n):
        env.task.initialize_episode()
    dt = time.perf_counter() - t
    stats = {k: 0 for k in ("attempts", "accepted")}
    for rt in env.task.runtimes.values():
        for k in stats:
            stats[k] += rt.sampler.stats[k]
    del sam
    return {"states_per_s": round(n / dt, 1), "acceptance": round(stats["accepted"] / max(1, stats["attempts"]), 3),
            "attempts": stats["attempts"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--sampler-states", type=int, default=100)
    ap.add_argument("--fetch", action="store_true", help="also run the gymnasium-robotics Fetch peer script")
    a = ap.parse_args()
    out: dict = {"machine": {"cpus": os.cpu_count(), "load_avg_1m": os.getloadavg()[0], "mujoco": mujoco.__version__}}
    out["env"] = {}
    for name, kw in (("LiftUp skill", dict(skill="LiftUp")), ("InTowerOfThree task", dict(task="InTowerOfThree"))):
        env = sicdsl.make_env(SPEC, seed=0, **kw)
        r = interleaved(env, a.steps)
        r["reading_fluents_every_step"] = interleaved(env, a.steps, read_fluents=True)
        r["with_resets_steps_per_s"] = with_resets(env, a.steps)
        out["env"][name] = r
    out["dm_env_vs_gymnasium"] = {"LiftUp skill": dm_vs_gym(a.steps, skill="LiftUp"),
                                   "InTowerOfThree task": dm_vs_gym(a.steps, task="InTowerOfThree")}
    out["sampler"] = {op: sampler(op, a.sampler_states) for op in ("Reach", "LiftUp", "StackOn")}
    if a.fetch:
        script = ROOT.parent / "shared" / "peers" / "fetch_throughput.sh"
        res = subprocess.run(["bash", str(script), str(a.steps)], capture_output=True, text=True)
        out["fetch"] = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
        mine = out["env"]["LiftUp skill"]["with_resets_steps_per_s"]
        for f in out["fetch"]:
            if f["env"].startswith("FetchPickAndPlace"):
                out["liftup_vs_fetch_pick_and_place"] = round(mine / f["steps_per_s"], 2)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    sys.exit(main())
