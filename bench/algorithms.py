"""Candidate training algorithms side by side on one skill: env steps to 80 % / 95 % and what a step costs.

    .venv/bin/python bench/algorithms.py learn [--arms ddpg nstep3 ...] [--spec S] [--skill StackOn]
        [--steps 150000] [--seeds 0] [--runs /tmp/algorithms] [--out bench/results/algorithms.json]
    .venv/bin/python bench/algorithms.py throughput [--arms ...] [--repeats 3] [--batches 6]

Arms (name: trainer config overrides on the DDPG+HER defaults; DDPGHERConfig in sicdsl/learning/ddpg_her.py):

    ddpg     hidden_sizes=256,256,256               OpenAI baselines' DDPG+HER (the paper's algorithm)
    nstep3   ddpg's, n_step=3                       3-step returns over the stored episode, HER goals
    redq     ddpg's, n_critics=5 critic_subset=2    REDQ-style ensemble, DDPG's update ratio (0.4)
    redq_utd redq's, updates_per_step=1.0
    small    hidden_sizes=128,128,128               networks of half the width, a quarter of the cost (the
                                                    trainer's default since this comparison)
    nstep3_small                                    both
    ddpg_t2, small_t2  torch_threads=2              ddpg / small with two threads per update (throughput only:
                                                    they learn as their base arm)

`learn` trains each arm and seed with the tool, one `sicdsl train SPEC --skills SKILL --steps STEPS --seed N
--retrain --out RUNS/ARM/seedN --no-progress --overwrite --config eval_every=10000 [OVERRIDES]` at a time per
core (runs of different arms may share the machine: env steps to a success rate do not depend on the load),
then reads each run: evaluation every 10 000 env steps (20 episodes from L⁻¹ samples, the deterministic policy),
the first env steps at which it reached 80 % and 95 %, and the final policy's success on at least 100 fresh L⁻¹
episodes (sicdsl/learning/measure.py). A run already trained to STEPS is read, not trained again; with
`--no-train` every run in RUNS is read as it stands (one stopped early, with SIGTERM, is marked so).

`throughput` needs an idle machine (it records the other processes' CPU share, `foreign_cpu`): for each arm, in
the same process, round robin over `--repeats` rounds, a Trainer on the skill's env runs `--batches` rollout
batches (episodes plus the updates they buy, no evaluation or checkpoint) after a warm-up, and times env steps
per second; then `Trainer.update` alone, updates per second. The estimated wall-clock of an arm to a success
rate is its env steps to it (from `learn`) over its env steps per second (from `throughput`), written by either
command once both are in the JSON.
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
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for _p in (str(ROOT), str(ROOT / "bench")):
    if _p not in sys.path:
        sys.path.insert(0, _p)
os.environ.setdefault("MUJOCO_GL", "egl")

from sicdsl.learning.schedule import ALGORITHMS  # noqa: E402

# every arm names its width: the paper's (`--algorithm paper`) or half of it
WIDE, NARROW = ALGORITHMS["paper"][0], "hidden_sizes=128,128,128"
ARMS: dict[str, list[str]] = {
    "ddpg": [WIDE],
    "nstep3": [WIDE, "n_step=3"],
    "redq": [WIDE, "n_critics=5", "critic_subset=2"],
    "redq_utd": [WIDE, "n_critics=5", "critic_subset=2", "updates_per_step=1.0"],
    "small": [NARROW],
    "nstep3_small": [NARROW, "n_step=3"],
    # the same learning as their base arm, with two torch threads per update (the second core): throughput only
    "ddpg_t2": [WIDE, "torch_threads=2"],
    "small_t2": [NARROW, "torch_threads=2"],
}
LEARNS_AS = {"ddpg_t2": "ddpg", "small_t2": "small"}  # arms whose learning is their base arm's
EVAL = ["eval_every=10000"]


def load(path: Path, spec: str, skill: str) -> dict:
    """The results file, kept where it is of the same spec and skill."""
    base = {"spec": spec, "skill": skill, "machine": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(), "learn": {}, "throughput": None}
    if path.exists():
        old = json.loads(path.read_text())
        if old.get("spec") == spec and old.get("skill") == skill:
            base.update({k: old[k] for k in ("learn", "throughput") if k in old})
    return base


def save(path: Path, results: dict) -> None:
    results["wall_clock_estimate"] = estimate(results)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=1) + "\n")


def estimate(results: dict) -> dict:
    """Per arm and seed: env steps to 80 % / 95 % over the arm's measured env steps per second, in minutes."""
    tp = (results.get("throughput") or {}).get("arms", {})
    out: dict = {}
    for arm, measured in tp.items():
        seeds, rate = results.get("learn", {}).get(LEARNS_AS.get(arm, arm)), measured.get("env_steps_per_s")
        if not seeds or not rate:
            continue
        out[arm] = {seed: {f"min_to_{k}": None if run.get(f"t{k}") is None else round(run[f"t{k}"] / rate / 60, 1)
                           for k in (80, 95)} for seed, run in seeds.items()}
    return out


def learn(args) -> None:
    from start_curriculum import first_at, read_curve, read_run

    results = load(args.out, args.spec, args.skill)
    if set(args.arms) & set(LEARNS_AS):
        raise SystemExit(f"{', '.join(sorted(set(args.arms) & set(LEARNS_AS)))}: throughput-only arms (they learn "
                         "as their base arm)")
    for arm in args.arms:
        for seed in args.seeds:
            out = args.runs / arm / f"seed{seed}"
            manifest = out / args.skill / "manifest.json"
            config = EVAL + ARMS[arm]
            done = manifest.exists() and (json.loads(manifest.read_text()).get("steps") or 0) >= args.steps
            if args.no_train and not (out / args.skill / "progress.csv").exists():
                continue
            if not done and not args.no_train:
                cmd = [str(ROOT / ".venv" / "bin" / "sicdsl"), "train", args.spec, "--skills", args.skill,
                       "--steps", str(args.steps), "--seed", str(seed), "--retrain", "--out", str(out),
                       "--no-progress", "--overwrite", "--config", *config]
                subprocess.run(cmd, check=True, cwd=ROOT)
            if manifest.exists():
                run = read_run(out / args.skill, args.spec, args.skill, 0.05, 100)
            else:  # stopped by a signal before its end: its evaluation curve only, no final measurement
                curve = read_curve(out / args.skill / "progress.csv")
                run = {"curve": curve, "t80": first_at(curve, 0.8), "t95": first_at(curve, 0.95),
                       "final_eval_success": curve[-1]["eval_success"] if curve else None,
                       "steps": curve[-1]["env_steps"] if curve else 0, "measured": None}
            run["stopped_early"] = not done  # --no-train: stopped before --steps (its steps are run["steps"])
            run["command"] = (f"sicdsl train {args.spec} --skills {args.skill} --steps {args.steps} --seed {seed} "
                              f"--retrain --out RUNS/{arm}/seed{seed} --no-progress --overwrite --config "
                              + " ".join(config))
            run["config"] = ARMS[arm]
            results["learn"].setdefault(arm, {})[f"seed{seed}"] = run
            m = run["measured"]
            print(f"{arm} seed {seed}: t80 {run['t80']}, t95 {run['t95']}, final eval {run['final_eval_success']}, "
                  + (f"measured {m['rate']:.2f} (n={m['episodes']})" if m else f"stopped at {run['steps']}"), flush=True)
            save(args.out, results)


def throughput(args) -> None:
    import torch
    from train_throughput import ForeignLoad

    from sicdsl.language.checker import check_spec
    from sicdsl.learning.ddpg_her import DDPGHERConfig, Trainer
    from sicdsl.learning.skillset import parse_overrides
    from sicdsl.runtime.env import make_env

    checked = check_spec(args.spec)
    env_fn = lambda: make_env(args.spec, skill=args.skill, seed=0, fluents_in_info=False, checked=checked)  # noqa: E731
    trainers = {}
    tmp = tempfile.TemporaryDirectory()
    for arm in args.arms:
        cfg = parse_overrides(ARMS[arm] + ["eval_every=0", "checkpoint_every=0", "checkpoint_seconds=0"],
                              DDPGHERConfig(seed=0))
        tr = Trainer(env_fn, cfg, Path(tmp.name) / arm, {"operator": args.skill}, progress=False, name=arm)
        for _ in range(args.warmup):  # a buffer to sample from, the normalisers started
            tr._rollout_batch()
        trainers[arm] = tr
    steps_s: dict = {a: [] for a in args.arms}
    upd_s: dict = {a: [] for a in args.arms}
    foreign = ForeignLoad()
    with foreign:
        for _ in range(args.repeats):
            for arm, tr in trainers.items():
                torch.set_num_threads(tr.cfg.torch_threads)  # process-wide: each arm's own setting while it runs
                s0, t0 = tr.env_steps, time.perf_counter()
                for _ in range(args.batches):
                    tr._rollout_batch()
                steps_s[arm].append((tr.env_steps - s0) / (time.perf_counter() - t0))
                t0 = time.perf_counter()
                tr.update(args.updates)
                upd_s[arm].append(args.updates / (time.perf_counter() - t0))
    for tr in trainers.values():
        tr.close()
    tmp.cleanup()
    results = load(args.out, args.spec, args.skill)
    ref = statistics.median(steps_s["ddpg"]) if "ddpg" in steps_s else None
    results["throughput"] = {
        "command": "python bench/algorithms.py throughput --arms " + " ".join(args.arms)
                   + f" --repeats {args.repeats} --batches {args.batches} --updates {args.updates}",
        "foreign_cpu": foreign.fraction, "arms": {
            arm: {"env_steps_per_s": statistics.median(steps_s[arm]), "updates_per_s": statistics.median(upd_s[arm]),
                  "env_steps_per_s_runs": steps_s[arm], "updates_per_s_runs": upd_s[arm],
                  "env_steps_per_s_vs_ddpg": None if ref is None else statistics.median(steps_s[arm]) / ref}
            for arm in args.arms}}
    save(args.out, results)
    print(json.dumps(results["throughput"], indent=1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("command", choices=("learn", "throughput"))
    ap.add_argument("--arms", nargs="+", default=["ddpg", "nstep3"], choices=sorted(ARMS))
    ap.add_argument("--spec", default="specs/blocks_goalframe_no_reach_retreat.sic")
    ap.add_argument("--skill", default="StackOn")
    ap.add_argument("--steps", type=int, default=150_000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--runs", type=Path, default=Path("/tmp/algorithms"))
    ap.add_argument("--no-train", action="store_true",
                    help="learn: read the runs in RUNS as they are, also those stopped before --steps")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--batches", type=int, default=6, help="rollout batches (2 episodes each) per timing")
    ap.add_argument("--updates", type=int, default=200, help="updates per timing of Trainer.update alone")
    ap.add_argument("--warmup", type=int, default=4, help="rollout batches before timing")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "algorithms.json")
    args = ap.parse_args(argv)
    (learn if args.command == "learn" else throughput)(args)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
