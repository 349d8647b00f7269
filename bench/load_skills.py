"""Loading a shipped skill set: cold (a fresh process) and warm, one seed and five, before and after a change.

    .venv/bin/python bench/load_skills.py [--before REV] [--reps 5] [--spec specs/blocks_goalframe_no_reach_retreat.sic]

`--before REV` (default: the last commit before the layers were made one-way) exports that revision of the
repository to a temporary folder with `git archive` and runs the same measurements on it in the same run,
alternating with the working tree's, so that both see the same machine. Each measurement runs in a fresh
Python process (`PYTHONPATH` pointing at the tree measured), which checks the spec and then calls
`load_skill_set` on the default seed's set ("one") or on every `seed<N>/` set ("five"), and reports:

- `cold_s`: the first load in the process, with every import it needs (torch, and what the loader pulls in);
- `warm_s`: the median of `--reps` further loads in the same process;
- `planner_calls` / `scenes_compiled`: how often the load ran Fast Downward and built an MJCF scene
  (counted by wrapping the planner call and the scene builder).

Prints one JSON object and writes it to bench/results/load_skills.json. Medians of `--rounds` fresh processes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEFORE = "7d6e939"  # the last commit before the compilers stopped planning and dimensions stopped needing scenes

PROBE = r"""
import json, os, sys, time
t0 = time.perf_counter()
counts = {"planner_calls": 0, "scenes_compiled": 0}

def counting(module, name, key):
    import importlib
    mod = importlib.import_module(module)
    inner = getattr(mod, name)
    def wrapped(*a, **k):
        counts[key] += 1
        return inner(*a, **k)
    setattr(mod, name, wrapped)

try:
    counting("sicdsl.planning.fast_downward", "run_fast_downward", "planner_calls")
except ImportError:
    counting("sicdsl.planning", "run_fast_downward", "planner_calls")
import compilers.dmc.scene as scene
counting("compilers.dmc.scene", "build_scene", "scenes_compiled")
import compilers.dmc.tasks as tasks  # the task module binds build_scene by name
if hasattr(tasks, "build_scene"):
    tasks.build_scene = scene.build_scene
setup_s = time.perf_counter() - t0

from sicdsl.language.checker import check_spec
from sicdsl.learning.skillset import default_seed_dir, default_skills_dir, load_skill_set, seed_dirs
spec, which, reps = sys.argv[1], sys.argv[2], int(sys.argv[3])
checked = check_spec(spec)
root = default_skills_dir(spec)
dirs = [default_seed_dir(root)] if which == "one" else seed_dirs(root)

def load():
    return [load_skill_set(d, checked) for d in dirs]

t = time.perf_counter()
load()
cold = time.perf_counter() - t
first = dict(counts)
warm = []
for _ in range(reps):
    t = time.perf_counter()
    load()
    warm.append(time.perf_counter() - t)
import sicdsl
print(json.dumps({"cold_s": cold, "warm_s": sorted(warm)[len(warm) // 2], "first_load_counts": first,
                  "counts_after_warm_loads": counts, "sets": len(dirs), "sicdsl": os.path.dirname(sicdsl.__file__)}))
"""


def measure(tree: Path, spec: str, which: str, reps: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    env.pop("SICDSL_CACHE_DIR", None)
    with tempfile.TemporaryDirectory() as cache:  # no plan cached on disk from earlier runs
        env["SICDSL_CACHE_DIR"] = cache
        out = subprocess.run([sys.executable, "-c", PROBE, spec, which, str(reps)], capture_output=True, text=True,
                             cwd=tree, env=env, check=True).stdout
    got = json.loads(out.strip().splitlines()[-1])
    assert Path(got.pop("sicdsl")).resolve() == (tree / "sicdsl").resolve(), "measured the wrong tree"
    return got


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--before", default=BEFORE)
    ap.add_argument("--spec", default="specs/blocks_goalframe_no_reach_retreat.sic")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="sicdsl-before-") as tmp:
        before = Path(tmp)
        archive = subprocess.run(["git", "archive", args.before], cwd=ROOT, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(before)], input=archive, check=True)
        trees = {"before": before, "after": ROOT}
        runs: dict = {name: {"one": [], "five": []} for name in trees}
        for _ in range(args.rounds):  # alternate, so that both trees see the same machine state
            for which in ("one", "five"):
                for name, tree in trees.items():
                    runs[name][which].append(measure(tree, args.spec, which, args.reps))
    result: dict = {"spec": args.spec, "before_rev": args.before, "rounds": args.rounds, "reps": args.reps,
                    "machine": {"python": platform.python_version(), "cpus": os.cpu_count()}}
    for name, by in runs.items():
        result[name] = {}
        for which, rs in by.items():
            result[name][which] = {
                "cold_s": round(statistics.median(r["cold_s"] for r in rs), 4),
                "warm_s": round(statistics.median(r["warm_s"] for r in rs), 5),
                "sets": rs[0]["sets"],
                "first_load_counts": rs[0]["first_load_counts"],
            }
    result["ratio_before_over_after"] = {
        which: {k: round(result["before"][which][k] / max(result["after"][which][k], 1e-9), 1) for k in ("cold_s", "warm_s")}
        for which in ("one", "five")}
    text = json.dumps(result, indent=1)
    print(text)
    out = ROOT / "bench" / "results" / "load_skills.json"
    out.write_text(text + "\n")


if __name__ == "__main__":
    main()
