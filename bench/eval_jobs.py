"""`sicdsl eval` with `--jobs 2` beside `--jobs 1`, in one run: wall-clock of the whole command.

    .venv/bin/python bench/eval_jobs.py [--spec specs/blocks_goalframe_no_reach_retreat.sic] [--task InTowerOfThree]
                                        [--episodes 20] [--rounds 2] [--out FILE]

Each round runs the command once sequentially and once with two workers (alternating, fresh processes),
checks that their JSON results are identical, and times both; prints JSON and writes it to
bench/results/eval_jobs.json (or --out). Run on an idle machine: the two workers need both cores.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--spec", default="specs/blocks_goalframe_no_reach_retreat.sic")
    ap.add_argument("--task", default="InTowerOfThree")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "eval_jobs.json")
    args = ap.parse_args()
    exe = Path(sys.executable).with_name("sicdsl")
    times: dict[str, list[float]] = {"1": [], "2": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            outs = {}
            for jobs in ("1", "2"):
                outs[jobs] = Path(tmp) / f"r{r}_j{jobs}.json"
                t = time.perf_counter()
                subprocess.run([str(exe), "eval", args.spec, "--task", args.task, "--episodes", str(args.episodes),
                                "--no-progress", "--no-plot", "--json-out", str(outs[jobs]), "--jobs", jobs],
                               cwd=ROOT, check=True, capture_output=True)
                times[jobs].append(time.perf_counter() - t)
            assert outs["1"].read_bytes() == outs["2"].read_bytes(), "--jobs 2 changed the results"
        episodes = len(json.loads(outs["1"].read_text())["per_seed"]) * args.episodes
    result = {"spec": args.spec, "task": args.task, "episodes_per_set": args.episodes, "episodes": episodes,
              "rounds": args.rounds, "cpus": os.cpu_count(),
              "jobs1_s": round(statistics.median(times["1"]), 2), "jobs2_s": round(statistics.median(times["2"]), 2),
              "all_s": {k: [round(x, 2) for x in v] for k, v in times.items()}, "results_identical": True}
    result["speedup"] = round(result["jobs1_s"] / result["jobs2_s"], 2)
    text = json.dumps(result, indent=1)
    print(text)
    args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
