"""A skill that learns nothing from its own starts, trained with the reverse start curriculum: success over time.

    .venv/bin/python bench/start_curriculum.py [--spec specs/blocks_goalframe_no_reach_retreat.sic]
        [--skill LiftUp] [--steps 100000] [--seeds 0] [--runs /tmp/start_curriculum] [--baseline]
        [--switch-at STEPS] [--config KEY=VALUE ...] [--fresh] [--min-episodes 100]
        [--out bench/results/start_curriculum.json]

For each seed it runs, one at a time (one core each: the trainer's torch uses one thread),

    sicdsl train SPEC --skills SKILL --steps STEPS --seed N --retrain --out RUNS/curriculum/seedN --no-progress
                 --overwrite --config start_curriculum=reverse [KEY=VALUE ...]

(with `--baseline` also the same command without the curriculum, into RUNS/baseline/seedN; with `--switch-at S`
also S steps without it, then `--resume` with it to STEPS, into RUNS/switch_at_S/seedN: a skill that stalled
and goes on with the curriculum), then reads the run: the training's evaluation from progress.csv (20 episodes from L⁻¹ samples of the skill's own initial set every
5000 env steps, the deterministic policy; never from the curriculum's starts), the env steps at which it
first reached 80 % and 95 %, the curriculum's levels (env steps at which each was reached, from the manifest),
and the final policy's success on fresh L⁻¹ episodes (seeds from 900000, which training never uses; at least
`--min-episodes`, until the Wilson 95 % interval is ±5 points; sicdsl/learning/measure.py). A run already in
RUNS that was trained to STEPS is read, not trained again (its command is the one its manifest records),
unless `--fresh`. Writes JSON to `--out`, keeping the arms and seeds it already holds for the same spec, skill
and steps. The known case: the no-Reach LiftUp of specs/blocks_goalframe_no_reach_retreat.sic starts 15+ cm
from the cube and learned nothing in 200k env steps from L⁻¹ samples alone.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")


def train(spec: str, skill: str, steps: int, seed: int, out: Path, config: list[str],
          resume: bool = False) -> tuple[list[str], float]:
    """Run one `sicdsl train` (a fresh run, or `resume` one in `out`); its command line and wall-clock seconds."""
    cmd = [str(ROOT / ".venv" / "bin" / "sicdsl"), "train", spec, "--skills", skill, "--steps", str(steps),
           "--seed", str(seed), "--retrain", "--out", str(out), "--no-progress", "--algorithm", "paper",
           "--resume" if resume else "--overwrite"]
    if config:
        cmd += ["--config", *config]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT)
    return cmd, time.perf_counter() - t0


def read_curve(progress: Path) -> list[dict]:
    """A run's progress.csv rows: env steps, evaluation and training success, wall-clock seconds."""
    with open(progress) as f:
        return [{"env_steps": int(r["env_steps"]), "eval_success": float(r["eval_success"]),
                 "train_success": float(r["train_success"]), "wall_s": float(r["wall_s"])} for r in csv.DictReader(f)]


def first_at(curve: list[dict], rate: float) -> int | None:
    """The first env steps at which the evaluation reached `rate`."""
    return next((r["env_steps"] for r in curve if r["eval_success"] >= rate - 1e-9), None)


def read_run(run_dir: Path, spec: str, skill: str, half_width: float, min_episodes: int) -> dict:
    """What one run says: its evaluation curve, t80/t95, the curriculum's levels, and a measurement of its final
    policy on fresh L⁻¹ episodes (at least `min_episodes`, until the Wilson interval is ±`half_width`)."""
    from sicdsl.language.checker import check_spec
    from sicdsl.learning.ddpg_her import Policy
    from sicdsl.learning.measure import MEASURE_FIRST_SEED, measure, run_episode, sample_starts, wilson
    from sicdsl.runtime.env import make_env

    curve = read_curve(run_dir / "progress.csv")
    manifest = json.loads((run_dir / "manifest.json").read_text())
    checked = check_spec(spec)
    env = make_env(spec, skill=skill, seed=MEASURE_FIRST_SEED, fluents_in_info=False, checked=checked)
    policy = Policy.load(run_dir / "policy.pt")
    m = measure(lambda kw: run_episode(env, policy, kw), sample_starts(), "samples", half_width,
                min_episodes=min_episodes)
    lo, hi = wilson(m.successes, m.episodes)
    cur = manifest.get("curriculum")
    return {
        "curve": curve, "t80": first_at(curve, 0.8), "t95": first_at(curve, 0.95),
        "final_eval_success": curve[-1]["eval_success"] if curve else None,
        "steps": manifest.get("steps"), "wall_s": manifest.get("wall_s"),
        "curriculum_levels": None if cur is None else [
            {"level": h["level"], "horizon": h["horizon"], "env_steps": h["env_steps"]} for h in cur["history"]],
        "curriculum_checks": None if cur is None else cur["checks"],
        "measured": {"successes": m.successes, "episodes": m.episodes, "rate": m.rate, "wilson95": [lo, hi]},
    }


def portable_command(args, arm: str, seed: int, config: list[str]) -> str:
    """The command that trained a run, as one runs it from the repository (RUNS for --runs): no machine path."""
    base = (f"sicdsl train {args.spec} --skills {args.skill} --steps {{steps}} --seed {seed} --retrain "
            f"--out RUNS/{arm}/seed{seed} --no-progress --algorithm paper")
    with_cfg = lambda cfg: " --config " + " ".join(cfg) if cfg else ""  # noqa: E731
    if arm.startswith("switch_at_"):
        return (base.format(steps=args.switch_at) + with_cfg(list(args.config)) + " && "
                + base.format(steps=args.steps) + " --resume" + with_cfg(config))
    return base.format(steps=args.steps) + " --overwrite" + with_cfg(config)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spec", default="specs/blocks_goalframe_no_reach_retreat.sic")
    ap.add_argument("--skill", default="LiftUp")
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--runs", type=Path, default=Path("/tmp/start_curriculum"))
    ap.add_argument("--config", nargs="*", default=[], help="more trainer config overrides, KEY=VALUE")
    ap.add_argument("--baseline", action="store_true", help="also train without the curriculum")
    ap.add_argument("--switch-at", type=int, default=None,
                    help="also train this many steps without the curriculum, then resume with it (a stalled skill)")
    ap.add_argument("--fresh", action="store_true", help="train again where --runs holds a run trained to --steps")
    ap.add_argument("--half-width", type=float, default=0.05)
    ap.add_argument("--min-episodes", type=int, default=100, help="fewest measuring episodes per run")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "start_curriculum.json")
    args = ap.parse_args(argv)

    arms = {"curriculum": ["start_curriculum=reverse", *args.config]}
    if args.switch_at:
        arms[f"switch_at_{args.switch_at}"] = ["start_curriculum=reverse", *args.config]
    if args.baseline:
        arms["baseline"] = list(args.config)
    results: dict = {"spec": args.spec, "skill": args.skill, "steps": args.steps, "machine": platform.processor()
                     or platform.machine(), "cpus": os.cpu_count(), "arms": {}}
    if args.out.exists():  # runs of other arms and seeds recorded before for the same skill and steps stay
        old = json.loads(args.out.read_text())
        if all(old.get(k) == results[k] for k in ("spec", "skill", "steps")):
            results["arms"] = old.get("arms", {})
    for arm, config in arms.items():
        for seed in args.seeds:
            out = args.runs / arm / f"seed{seed}"
            manifest = out / args.skill / "manifest.json"
            done = manifest.exists() and (json.loads(manifest.read_text()).get("steps") or 0) >= args.steps
            cmd, wall = None, None
            if not done or args.fresh:
                if arm.startswith("switch_at_"):  # the first leg without the curriculum, then on with it
                    _, wall0 = train(args.spec, args.skill, args.switch_at, seed, out, list(args.config))
                    cmd, wall = train(args.spec, args.skill, args.steps, seed, out, config, resume=True)
                    wall += wall0
                else:
                    cmd, wall = train(args.spec, args.skill, args.steps, seed, out, config)
            run = read_run(out / args.skill, args.spec, args.skill, args.half_width, args.min_episodes)
            run["command"] = portable_command(args, arm, seed, config)
            run["command_wall_s"] = wall
            results["arms"].setdefault(arm, {})[f"seed{seed}"] = run
            print(f"{arm} seed {seed}: t80 {run['t80']}, t95 {run['t95']}, final eval {run['final_eval_success']}, "
                  f"measured {run['measured']['rate']:.2f} (n={run['measured']['episodes']})", flush=True)
            args.out.parent.mkdir(parents=True, exist_ok=True)  # after every run: a long bench stopped keeps its runs
            args.out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
