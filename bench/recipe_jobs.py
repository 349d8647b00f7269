"""The staged recipe's jobs on one process, on a local pool of two workers and on Ray, side by side in one run.

    .venv/bin/python bench/recipe_jobs.py [--spec specs/blocks_goalframe_no_reach_retreat.sic] [--seeds 2]
                                          [--budget 1000] [--no-ray] [--out FILE]

Trains every operator of the spec for `--seeds` seeds on a short fixed budget (one round, small hand-off and
measurement settings: the work is the recipe's, its sizes are not), once with `--jobs 1`, once with `--jobs 2`
and, where Ray is installed, once with `--backend ray --jobs 2`, in fresh folders; checks that the skills'
states and weights are identical; times the commands; reads each job's time from the journal (OUT/jobs.log).
From the per-job times of the sequential run it computes the bound that one seed's longest chain of
dependent jobs allows, and, by list scheduling over the same dependency graph, the wall-clock of the seeds on
16 workers (one 16-core node) and on 64 (four). Ray's overhead per task is timed with 200 no-op tasks. Prints
JSON and writes it to bench/results/recipe_jobs.json. Run on an idle machine: the two workers need both cores.
"""

from __future__ import annotations

import argparse
import datetime
import heapq
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# measurements to ±15 points: a target of 85 % allows it (a measurement runs to at most ± 1 - target)
RECIPE = ["--rounds", "1", "--recipe", "check_every=1000", "stall_steps=100000", "handoff_episodes=4",
          "heldback_episodes=4", "max_heldback_episodes=8", "half_width=0.15", "target=0.85",
          "max_measure_episodes=40", "--no-progress"]


def journal(run: Path) -> list[dict]:
    """Every job of OUT/jobs.log: {job, seed, what, event, start, end}, in the order they ended (`event` is the
    line that ended it, `done` or a failure); then those that started and never ended (`event` "unfinished",
    `end` None: running, or stopped by a signal). `job` is "seed N: what", without the worker's pid."""
    opened: dict[str, datetime.datetime] = {}
    rows = []
    for line in (run / "jobs.log").read_text().splitlines():
        stamp, event, text = line.split(" ", 2)
        t, name = datetime.datetime.fromisoformat(stamp), text.split(" (")[0]
        if event == "start":
            opened[name] = t
        elif name in opened:
            rows.append({"job": name, "event": event, "start": opened.pop(name), "end": t})
    rows += [{"job": name, "event": "unfinished", "start": t, "end": None} for name, t in opened.items()]
    for r in rows:
        seed_part, r["what"] = r["job"].split(": ", 1)
        r["seed"] = int(seed_part.split()[1])
    return rows


def jobs_of(run: Path) -> list[dict]:
    """[{job, seed, stage, s}] of the jobs that ended `done`; stage = the job's position in its seed's sequence
    of stages (train, record, measure per round)."""
    rows = [{"job": r["job"], "seed": r["seed"], "what": r["what"], "s": (r["end"] - r["start"]).total_seconds()}
            for r in journal(run) if r["event"] == "done"]
    for r in rows:
        what = r.pop("what")
        k = int(what.rsplit(" ", 1)[1])
        if what.startswith("training"):
            r["stage"] = 3 * k
        elif what.startswith("recording"):
            r["stage"] = 3 * (k - 1) + 1
        else:
            r["stage"] = 3 * (k - 1) + 2
    return rows


def makespan(rows: list[dict], workers: int) -> float:
    """Wall-clock of the jobs on `workers` by list scheduling: a seed's stage starts when its previous stage
    has ended; jobs take the measured times."""
    by_seed: dict[int, dict[int, list[float]]] = {}
    for r in rows:
        by_seed.setdefault(r["seed"], {}).setdefault(r["stage"], []).append(r["s"])
    free = [0.0] * workers
    heapq.heapify(free)
    ready = {seed: 0.0 for seed in by_seed}
    stage = {seed: min(st) for seed, st in by_seed.items()}
    end = 0.0
    while stage:
        seed = min(stage, key=lambda s: (ready[s], s))
        finish = ready[seed]
        for d in sorted(by_seed[seed][stage[seed]], reverse=True):
            t0 = max(heapq.heappop(free), ready[seed])
            heapq.heappush(free, t0 + d)
            finish = max(finish, t0 + d)
        ready[seed] = finish
        end = max(end, finish)
        later = [s for s in by_seed[seed] if s > stage[seed]]
        if later:
            stage[seed] = min(later)
        else:
            del stage[seed]
    return end


def critical_path(rows: list[dict], seed: int) -> float:
    """One seed's longest chain of dependent jobs: the sum over its stages of the longest job."""
    stages: dict[int, float] = {}
    for r in rows:
        if r["seed"] == seed:
            stages[r["stage"]] = max(stages.get(r["stage"], 0.0), r["s"])
    return sum(stages.values())


def states(seed_dirs: list[Path]) -> dict:
    from sicdsl.learning.ddpg_her import Policy

    out = {}
    for d in seed_dirs:
        for f in sorted((d / "recipe").glob("*.json")):
            pol = Policy.load(d / f.stem / "policy.pt")
            out[f"{d.name}/{f.stem}"] = (json.loads(f.read_text()),
                                         [v.numpy().tobytes() for v in pol.actor.state_dict().values()])
    return out


def ray_overhead(n: int = 200) -> dict:
    import ray

    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR")

    @ray.remote(num_cpus=1)
    def noop() -> None:
        return None

    ray.get([noop.remote() for _ in range(10)])  # workers started
    t = time.perf_counter()
    for _ in range(n):
        ray.get(noop.remote())
    serial = (time.perf_counter() - t) / n
    t = time.perf_counter()
    ray.get([noop.remote() for _ in range(n)])
    batch = (time.perf_counter() - t) / n
    ray.shutdown()
    return {"tasks": n, "one_at_a_time_ms": round(serial * 1e3, 2), "submitted_together_ms": round(batch * 1e3, 2)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--spec", default="specs/blocks_goalframe_no_reach_retreat.sic")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--budget", type=int, default=1000)
    ap.add_argument("--no-ray", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "recipe_jobs.json")
    args = ap.parse_args()
    exe = str(Path(sys.executable).with_name("sicdsl"))
    seeds = [str(s) for s in range(args.seeds)]
    variants = {"jobs1": ["--jobs", "1"], "jobs2": ["--jobs", "2"]}
    try:
        import ray  # noqa: F401

        if not args.no_ray:
            variants["ray_jobs2"] = ["--backend", "ray", "--jobs", "2"]
    except ImportError:
        pass
    result: dict = {"spec": args.spec, "seeds": args.seeds, "budget_per_skill": args.budget, "cpus": os.cpu_count(),
                    "recipe": RECIPE, "wall_s": {}}
    with tempfile.TemporaryDirectory() as tmp:
        got = {}
        for name, flags in variants.items():
            where = Path(tmp) / name
            where.mkdir()
            cmd = [exe, "train", str(ROOT / args.spec), "--retrain", "--seeds", *seeds, "--budget", str(args.budget),
                   "--algorithm", "paper", *RECIPE, *flags]
            t = time.perf_counter()
            r = subprocess.run(cmd, cwd=where, capture_output=True, text=True)
            result["wall_s"][name] = round(time.perf_counter() - t, 2)
            if r.returncode not in (0, 1):
                raise SystemExit(r.stderr)
            run = where / "runs" / Path(args.spec).stem
            got[name] = states(sorted(run.glob("seed*")))
            if name == "jobs1":
                rows = jobs_of(run)
        result["identical"] = {name: got[name] == got["jobs1"] for name in got}
    result["speedup_jobs2"] = round(result["wall_s"]["jobs1"] / result["wall_s"]["jobs2"], 2)
    if "ray_jobs2" in result["wall_s"]:
        result["ray_vs_pool"] = round(result["wall_s"]["ray_jobs2"] / result["wall_s"]["jobs2"], 2)
    work = sum(r["s"] for r in rows)
    one_seed = [r for r in rows if r["seed"] == 0]
    result["sequential_job_s"] = round(work, 1)
    result["one_seed"] = {"job_s": round(sum(r["s"] for r in one_seed), 1),
                          "critical_path_s": round(critical_path(rows, 0), 1),
                          "speedup_bound": round(sum(r["s"] for r in one_seed) / critical_path(rows, 0), 2)}
    result["on_paper_s"] = {f"{w}_workers": round(makespan(rows, w), 1) for w in (1, 2, 16, 64)}
    result["jobs"] = [{k: (round(v, 2) if isinstance(v, float) else v) for k, v in r.items()} for r in rows]
    if "ray_jobs2" in variants:
        result["ray_task_overhead"] = ray_overhead()
    text = json.dumps(result, indent=1)
    print(text)
    args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
