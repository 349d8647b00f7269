"""A baseline's tuning budget: learning rate x update ratio, one seed, trained and compared on one grid.

    .venv/bin/python bench/baseline_tuning.py --spec specs/blocks_goalframe_no_reach_retreat.sic --method cb \
        --runs RUNS/tune_cb --steps 200000 [--lr 3e-4 1e-3 3e-3] [--ratio 0.2 0.4 0.8] [--seed 0] [--jobs 2] \
        [--config start_curriculum=plan] [--no-train] [--out bench/results/baselines_tuning.json]

Each cell of the grid is one `sicdsl train SPEC --method METHOD` run into RUNS/lr<LR>_ups<RATIO>/ with
`--config actor_lr=LR critic_lr=LR updates_per_step=RATIO eval_every=20000` and the `--config` items given
here; `--jobs` cells train at once (one process each, a local pool). Every cell runs with `--resume` (a
fresh folder starts from scratch), one whose manifest already reaches `--steps` is left alone, so an
interrupted grid continues where it stopped. `--no-train` only reads the runs. The script exits 1 when a cell's
training failed or a cell has no run, naming it (its output is in RUNS/<cell>.log).

Each cell is then summarised from its progress.csv and manifest: the trainer's evaluations on the training task
(20 000 env steps apart; 20 episodes of the deterministic policy from the task's own scenes), t80, the best
and the last evaluation, the training episodes' success (the mean of the last three rows' `train_success`: the
one signal that moves while every evaluation reads 0), for CB the stage reached, and how far the cell's
deterministic policy gets from the training task's own scene where it does not solve it (`from_scene`, over
`--scene-episodes` episodes, reset seeds 0 .., bench/baseline_waypoints.py's measure: the mean number of the
task's goal formulas that hold at the last step, and of the training plan's landmarks reached that did not hold
at the start), the one signal left where no training episode ever succeeds (LR and BP). Only cells that trained
all of `--steps` with this cell's learning rate and update ratio are ranked; the chosen cell is the best by
(last evaluation, best evaluation, stage reached, training success, goal formulas held, landmarks reached), in
that order. Where several cells tie on all six, none is chosen over the others: `chosen` is null and `tied`
lists them. Writes JSON to --out.
"""

from __future__ import annotations

import argparse
import functools
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for _p in (str(ROOT), str(ROOT / "bench")):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from start_curriculum import first_at, read_curve  # noqa: E402


def cell_name(lr: float, ratio: float) -> str:
    return f"lr{lr:g}_ups{ratio:g}"


def cell_overrides(lr: float, ratio: float, extra: list[str]) -> list[str]:
    return [f"actor_lr={lr:g}", f"critic_lr={lr:g}", f"updates_per_step={ratio:g}", "eval_every=20000", *extra]


def train_cell(spec: str, method: str, run: Path, seed: int, steps: int, overrides: list[str]) -> int:
    """Train (or resume) one cell; its output goes to RUN.log. Returns the exit status."""
    m = run / f"seed{seed}" / "manifest.json"
    if m.exists() and (json.loads(m.read_text()).get("steps") or 0) >= steps:
        return 0
    cmd = [sys.executable, "-m", "sicdsl.cli", "train", spec, "--method", method, "--seeds", str(seed), "--steps",
           str(steps), "--out", str(run), "--no-progress", "--resume", "--config", *overrides]
    run.parent.mkdir(parents=True, exist_ok=True)
    with open(run.parent / f"{run.name}.log", "a") as log:  # not with_suffix: a cell's name has dots
        return subprocess.run(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT).returncode


def summarise(run: Path, seed: int, lr: float, ratio: float) -> dict:
    """One cell's run read back; `ranked` where it trained `--steps` (set by the caller) with this cell's settings."""
    d = run / f"seed{seed}"
    rows = read_curve(d / "progress.csv") if (d / "progress.csv").exists() else []
    m = json.loads((d / "manifest.json").read_text()) if (d / "manifest.json").exists() else {}
    out = {"steps": m.get("steps", rows[-1]["env_steps"] if rows else 0), "finished": bool(m),
           "t80": first_at(rows, 0.8), "last_eval": rows[-1]["eval_success"] if rows else None,
           "best_eval": max((r["eval_success"] for r in rows), default=None),
           "train_success_last3": round(sum(r["train_success"] for r in rows[-3:]) / len(rows[-3:]), 4) if rows else None,
           "wall_s": m.get("wall_s")}
    cfg = m.get("config", {})
    out["settings_match"] = bool(m) and (cfg.get("actor_lr"), cfg.get("critic_lr"), cfg.get("updates_per_step")) == (
        lr, lr, ratio)
    if "curriculum" in m:
        out["stage_reached"] = int(m["curriculum"]["level"]) + 1
        out["stage_history"] = m["curriculum"]["history"]
    return out


@functools.cache
def _checked(spec: str):
    from sicdsl.language.checker import check_spec

    return check_spec(spec)


def from_scene(spec: str, run: Path, seed: int, episodes: int) -> dict | None:
    """How far cell `run`'s deterministic policy gets on the training task from its own scene (module docstring);
    None where the cell has no policy yet or `episodes` is 0."""
    d = run / f"seed{seed}"
    if episodes <= 0 or not (d / "policy.pt").exists():
        return None
    from baseline_waypoints import success_from

    from compilers.dmc.monolithic import Stage
    from sicdsl.learning.baselines import baseline_plan, load_baseline
    from sicdsl.runtime.monolithic import plan_landmarks

    checked = _checked(spec)
    b = load_baseline(d, checked)
    plan = baseline_plan(checked, b.method, b.task, b.layout.rule)
    whole = plan.stages[-1]  # every method's last stage is the task itself
    r = success_from(checked, b, plan.task, Stage(whole.name, whole.start, whole.goal), episodes, plan.episode_length,
                     plan_landmarks(checked, plan.task))
    return {"episodes": episodes, "success": r["success"], "goal_held": r["goal_held"],
            "goal_formulas": r["goal_formulas"], "landmarks_new": r["landmarks_new"],
            "landmarks_total": r["landmarks_total"]}


def rank_key(cell: dict) -> tuple:
    scene = cell.get("from_scene") or {}
    return (cell["last_eval"] or 0.0, cell["best_eval"] or 0.0, cell.get("stage_reached", 0),
            cell["train_success_last3"] or 0.0, scene.get("goal_held", 0.0), scene.get("landmarks_new", 0.0))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spec", required=True)
    ap.add_argument("--method", required=True, choices=["lr", "cb", "bp"])
    ap.add_argument("--runs", type=Path, required=True)
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--lr", type=float, nargs="+", default=[3e-4, 1e-3, 3e-3])
    ap.add_argument("--ratio", type=float, nargs="+", default=[0.2, 0.4, 0.8])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--config", nargs="*", default=[], help="more --config items of every cell")
    ap.add_argument("--scene-episodes", type=int, default=20,
                    help="episodes of each cell's policy from the task's own scene (0: not measured)")
    ap.add_argument("--no-train", action="store_true", help="only summarise the runs there are")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "baselines_tuning.json")
    args = ap.parse_args(argv)

    args.runs, spec = args.runs.resolve(), str(Path(args.spec).resolve())  # the trainings run in the repo root
    cells = [(lr, r) for lr in args.lr for r in args.ratio]
    failed: list[str] = []
    if not args.no_train:
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            codes = list(pool.map(lambda c: train_cell(spec, args.method, args.runs / cell_name(*c), args.seed,
                                                       args.steps, cell_overrides(*c, args.config)), cells))
        for c, code in zip(cells, codes):
            if code:
                failed.append(cell_name(*c))
                print(f"{cell_name(*c)}: training exited {code}; see {args.runs / cell_name(*c)}.log", file=sys.stderr)
    grid = {}
    for lr, ratio in cells:
        run = args.runs / cell_name(lr, ratio)
        if (run / f"seed{args.seed}" / "progress.csv").exists():
            cell = {"actor_lr": lr, "critic_lr": lr, "updates_per_step": ratio, **summarise(run, args.seed, lr, ratio)}
            cell["ranked"] = cell["settings_match"] and cell["steps"] >= args.steps
            if cell["ranked"]:
                cell["from_scene"] = from_scene(spec, run, args.seed, args.scene_episodes)
            grid[cell_name(lr, ratio)] = cell
        else:
            failed.append(cell_name(lr, ratio))
            print(f"{cell_name(lr, ratio)}: no run in {run}", file=sys.stderr)
    ranked = {k: rank_key(c) for k, c in grid.items() if c["ranked"]}
    best = max(ranked.values(), default=None)
    tied = [k for k, key in ranked.items() if key == best]
    chosen = tied[0] if len(tied) == 1 else None
    result = {"spec": args.spec, "method": args.method, "seed": args.seed, "steps": args.steps,
              "config": args.config, "grid": grid, "chosen": chosen, "tied": tied if chosen is None else [],
              "failed": failed,
              "command": f"python bench/baseline_tuning.py --spec {args.spec} --method {args.method} --runs RUNS "
                         f"--steps {args.steps} --lr {' '.join(f'{x:g}' for x in args.lr)} "
                         f"--ratio {' '.join(f'{x:g}' for x in args.ratio)} --seed {args.seed}"
                         + (f" --config {' '.join(args.config)}" if args.config else "")
                         + (f" --scene-episodes {args.scene_episodes}" if args.scene_episodes != 20 else "")}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    for k, c in grid.items():
        print(f"{k}: steps {c['steps']}, last eval {c['last_eval']}, best {c['best_eval']}, stage "
              f"{c.get('stage_reached', '-')}, train success {c['train_success_last3']}"
              + (f", from the scene: goal formulas held {c['from_scene']['goal_held']:.2f}/"
                 f"{c['from_scene']['goal_formulas']}, landmarks reached {c['from_scene']['landmarks_new']:.2f}"
                 if c.get("from_scene") else "")
              + ("" if c["ranked"] else " (not ranked: unfinished or trained with other settings)"))
    print(f"chosen: {chosen}" if chosen or not tied else f"no cell ahead: {', '.join(tied)} tie on every measure")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
