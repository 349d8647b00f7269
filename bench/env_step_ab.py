"""A compiled env's step rate before and after a change, side by side in one run.

    .venv/bin/python bench/env_step_ab.py [--before REV] [--rounds 3]

Exports revision REV (default: the last commit before the one-way layers) with `git archive` and, alternating
with the working tree, runs the same loop in a fresh process per tree: blocks.sic's LiftUp skill env
(`fluents_in_info=False`, as training steps it), 10 rounds of 300 pre-drawn random actions, each round
beside raw `mujoco.mj_step(model, data, 20)` on the env's own model and data. Prints JSON and writes it
to bench/results/env_step_ab.json: per tree, env steps/s, raw steps/s and their ratio, per round.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PROBE = r"""
import json, time, mujoco, numpy as np, sicdsl
env = sicdsl.make_env("specs/blocks.sic", skill="LiftUp", seed=0, fluents_in_info=False)
env.reset(seed=0)
acts = np.random.default_rng(0).uniform(-1, 1, size=(300, 4))
m, d = env.physics.model.ptr, env.physics.data.ptr
t_env = t_raw = 0.0
for _ in range(10):
    env.reset()
    t = time.perf_counter()
    for k in range(300):
        env.step(acts[k])
    t_env += time.perf_counter() - t
    t = time.perf_counter()
    for _ in range(300):
        mujoco.mj_step(m, d, 20)
    t_raw += time.perf_counter() - t
print(json.dumps({"env_steps_per_s": 3000 / t_env, "raw_steps_per_s": 3000 / t_raw, "mujoco": mujoco.__version__}))
"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--before", default="7d6e939")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    runs: dict[str, list[dict]] = {"before": [], "after": []}
    with tempfile.TemporaryDirectory(prefix="sicdsl-before-") as tmp:
        archive = subprocess.run(["git", "archive", args.before], cwd=ROOT, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        for _ in range(args.rounds):
            for name, tree in (("before", Path(tmp)), ("after", ROOT)):
                env = {**os.environ, "PYTHONPATH": str(tree), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
                out = subprocess.run([sys.executable, "-c", PROBE], cwd=tree, env=env, capture_output=True, text=True,
                                     check=True).stdout
                runs[name].append(json.loads(out.strip().splitlines()[-1]))
    result: dict = {"before_rev": args.before, "rounds": args.rounds, "load_avg_1m": os.getloadavg()[0]}
    for name, rs in runs.items():
        result[name] = {
            "env_steps_per_s": round(statistics.median(r["env_steps_per_s"] for r in rs), 1),
            "raw_steps_per_s": round(statistics.median(r["raw_steps_per_s"] for r in rs), 1),
            "ratio": round(statistics.median(r["env_steps_per_s"] / r["raw_steps_per_s"] for r in rs), 3),
            "mujoco": rs[0]["mujoco"],
        }
    result["after_over_before"] = round(result["after"]["env_steps_per_s"] / result["before"]["env_steps_per_s"], 3)
    text = json.dumps(result, indent=1)
    print(text)
    (ROOT / "bench" / "results" / "env_step_ab.json").write_text(text + "\n")


if __name__ == "__main__":
    main()
