"""The paper's monolithic baselines (LR, CB, BP) beside SIC: t80, learning curves, and success on the four tasks.

    .venv/bin/python bench/baselines.py [--spec specs/blocks.sic] [--runs RUNS] [--methods lr cb bp]
        [--sic sicdsl/skills/blocks] [--episodes 20] [--out bench/results/baselines.json]
        [--plot bench/results/baselines_curves.png]

RUNS/<method> is the `--out` of a baseline's training, one seed<N>/ folder per training seed:

    sicdsl train specs/blocks.sic --method lr --seeds 0 --out RUNS/lr --no-progress --algorithm paper \
        --config eval_every=20000

(`--algorithm paper`: the settings blocks.sic's shipped skills were trained with, which the baselines are
compared with; `--resume` continues an interrupted one.)

This script trains nothing. For each method it reads every seed's manifest and progress.csv (the trainer's
evaluation on the training task every 20 000 env steps: 20 episodes of the deterministic policy, the task
itself with the bodies in their own slots), takes t80 (the first env steps at 80 %), and runs, for each of the
four tasks,

    sicdsl eval SPEC --task TASK --policy RUNS/<method> --episodes EPISODES --json-out ...

(episodes from seeds 0 .. EPISODES-1, the scenes the SIC rows of bench/table3.py chain skills from: the same
episode seeds and count per training seed; a policy trained with `--slots training` only on the tasks with as
many bodies as its training task, the others recorded as not evaluated). SIC's side comes from the shipped set `--sic`: each skill's t80 and
evaluation curve from its manifest and progress.csv (5 000-step evaluations on fresh L⁻¹ samples), and its
open-loop success per task from bench/table3.py's results (`--table3`, default bench/results/table3.json, row
`--row`, default "SIC (open loop)"; for a set trained elsewhere: `bench/table3.py --spec SPEC --skills DIR
--label L --out FILE`, then `--table3 FILE --row "L (open loop)"`). Writes JSON to --out and
the curves of all methods in one plot (the paper's Fig. 3) to --plot.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for _p in (str(ROOT), str(ROOT / "bench")):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from start_curriculum import first_at, read_curve  # noqa: E402

TASKS = ["InTowerOfTwo", "InPyramid", "InTowerOfThree", "InTwoTower"]
PAPER = {"cb": [100.0, 65.0, 0.0, 1.6], "lr": [88.0, 8.0, 0.0, 4.8], "bp": [0.0, 0.0, 0.0, 0.0],
         "sic": [90.0, 68.0, 64.0, 54.0]}
NAMES = {"lr": "Landmark-Rewarding", "cb": "Curriculum-Based", "bp": "Binary-Policy"}
TUNED = ("start_curriculum", "curriculum_fraction", "actor_lr", "critic_lr", "updates_per_step")
"""Config fields a recorded training command names where a run set them otherwise than its method's default."""
os.environ.setdefault("MUJOCO_GL", "egl")


def seed_dirs(folder: Path) -> list[Path]:
    return sorted((p for p in folder.iterdir() if p.is_dir() and p.name.startswith("seed") and (p / "policy.pt").exists()),
                  key=lambda p: int(p.name[4:]))


def baseline(spec: str, runs: Path, method: str, episodes: int, tmp: Path) -> dict:
    from compilers.dmc.monolithic import task_bodies
    from sicdsl.language.checker import check_spec
    from sicdsl.learning.baselines import baseline_config, load_baseline
    from sicdsl.learning.ddpg_her import DDPGHERConfig
    from sicdsl.learning.schedule import ALGORITHMS
    from sicdsl.learning.skillset import parse_overrides

    folder = runs / method
    seeds, widths, trained, layouts = {}, set(), {}, {}
    for d in seed_dirs(folder):
        b = load_baseline(d)
        widths.add(tuple(b.policy.hidden_sizes))
        layouts[d.name] = b.layout
        rows = read_curve(d / "progress.csv")
        mpath = d / "manifest.json"  # written when a training ends; a run stopped by a signal has none yet
        m = json.loads(mpath.read_text()) if mpath.exists() else {}
        seeds[d.name] = {"steps": m.get("steps", rows[-1]["env_steps"] if rows else 0), "finished": bool(m),
                         "t80": first_at(rows, 0.8), "final_eval_success": rows[-1]["eval_success"] if rows else None,
                         "wall_s": m.get("wall_s"), "episode_length": m.get("episode_length"), "curve": rows}
        if m:
            trained = trained or m["config"]  # the first manifest's config, for the recorded command below
            seeds[d.name]["config"] = {k: m["config"][k] for k in ("hidden_sizes", "actor_lr", "critic_lr",
                                                                   "updates_per_step", "relabel_strategy",
                                                                   "clip_target_q")}
        if "curriculum" in m:
            seeds[d.name]["curriculum"] = m["curriculum"]
    paper = tuple(parse_overrides(list(ALGORITHMS["paper"]), DDPGHERConfig()).hidden_sizes)
    algorithm = " --algorithm paper" if widths == {paper} else ""
    # the --config items the runs were trained with beyond the method's defaults (from the first manifest)
    default = baseline_config(method)
    extra = "".join(f" {k}={trained[k]}" for k in TUNED if k in trained and trained[k] != getattr(default, k))
    if len(set(layouts.values())) > 1:
        raise SystemExit(f"the seeds in {folder} were trained with different inputs "
                         f"({sorted({(lay.rule, lay.n_slots) for lay in layouts.values()})}): one folder per rule")
    layout = next(iter(layouts.values()))
    rule, n_slots = layout.rule, layout.n_slots
    domain = check_spec(spec).domain
    tasks = {}
    for task in TASKS:
        bodies = len(task_bodies(domain, domain.tasks[task]))
        if not layout.fits(bodies):  # `sicdsl eval` refuses these
            tasks[task] = {"success": None, "not_evaluated": f"{bodies} bodies, the policy has {n_slots} "
                                                              f"slots (--slots {rule})"}
            print(f"{method} {task}: not evaluated ({tasks[task]['not_evaluated']})", file=sys.stderr, flush=True)
            continue
        out = tmp / f"{method}_{task}.json"
        cmd = [sys.executable, "-m", "sicdsl.cli", "eval", spec, "--task", task, "--policy", str(folder),
               "--episodes", str(episodes), "--json-out", str(out)]
        subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True)
        r = json.loads(out.read_text())
        tasks[task] = {"success": round(100 * r["mean"], 1), "episode_steps": r["episode_steps"],
                       "first_seed": r["first_seed"], "episodes": r["episodes"],
                       "per_seed": {k: round(100 * v["success"], 1) for k, v in r["runs"].items()}}
        print(f"{method} {task}: {tasks[task]['success']} %", file=sys.stderr, flush=True)
    slots_flag = "" if rule == "largest" else f" --slots {rule}"
    return {"name": NAMES[method], "seeds": seeds, "tasks": tasks, "slots": rule,
            "command": f"sicdsl train {spec} --method {method} --seeds {' '.join(s[4:] for s in seeds)} "
                       f"--steps {max(s['steps'] for s in seeds.values())} "
                       f"--out RUNS/{method} --no-progress{slots_flag}{algorithm} --config eval_every=20000{extra}",
            "hidden_sizes": sorted(widths),
            "eval_command": f"sicdsl eval {spec} --task TASK --policy RUNS/{method} --episodes {episodes}"}


def sic(skills: Path, table3: Path, row: str) -> dict:
    from sicdsl.learning.skillset import seed_dirs as skill_sets

    out: dict = {"skills": {}}
    for d in skill_sets(skills):
        for op_dir in sorted(p for p in d.iterdir() if (p / "manifest.json").exists()):
            rows = read_curve(op_dir / "progress.csv")
            m = json.loads((op_dir / "manifest.json").read_text())
            out["skills"].setdefault(op_dir.name, {})[d.name] = {"t80": first_at(rows, 0.8), "steps": m["steps"],
                                                                 "curve": rows}
    if table3.exists():
        t3 = json.loads(table3.read_text())
        cells = t3["table"].get(row, {})
        out["open_loop"] = {t: cells[t]["success_mean"] for t in TASKS if t in cells}
        out["open_loop_episodes_per_seed"] = t3["episodes_per_seed"]
        out["open_loop_command"] = t3.get("command", f"python bench/table3.py --rows '{row}'")
    return out


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharex=True, sharey=True)
    ax = axes[0]
    for op, seeds in results["sic"]["skills"].items():
        grid = sorted({r["env_steps"] for s in seeds.values() for r in s["curve"]})
        ys = np.array([[next((r["eval_success"] for r in reversed(s["curve"]) if r["env_steps"] <= x), 0.0) for x in grid]
                       for s in seeds.values()])
        ax.plot(grid, ys.mean(0), label=f"SIC {op}")
        ax.fill_between(grid, ys.mean(0) - ys.std(0), ys.mean(0) + ys.std(0), alpha=0.2)
    ax.set_title(f"SIC skills ({len(next(iter(results['sic']['skills'].values())))} seeds, fresh L⁻¹ starts)")
    ax = axes[1]
    for method, r in results["baselines"].items():
        for seed, s in r["seeds"].items():
            ax.plot([p["env_steps"] for p in s["curve"]], [p["eval_success"] for p in s["curve"]],
                    label=f"{method.upper()} {seed}")
    ax.set_title("monolithic baselines on InTowerOfTwo")
    for ax in axes:
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("success (20 eval episodes)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spec", default="specs/blocks.sic")
    ap.add_argument("--runs", type=Path, required=True)
    ap.add_argument("--methods", nargs="+", default=["lr", "cb", "bp"])
    ap.add_argument("--sic", type=Path, default=ROOT / "sicdsl" / "skills" / "blocks")
    ap.add_argument("--table3", type=Path, default=ROOT / "bench" / "results" / "table3.json",
                    help="bench/table3.py's results holding SIC's open-loop row")
    ap.add_argument("--row", default="SIC (open loop)", help="the row of --table3 that is SIC's open loop")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "baselines.json")
    ap.add_argument("--plot", type=Path, default=ROOT / "bench" / "results" / "baselines_curves.png")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="baselines-"))
    results = {"spec": args.spec, "episodes_per_seed": args.episodes, "paper": PAPER,
               "command": f"python bench/baselines.py --spec {args.spec} --runs RUNS --methods "
                          + " ".join(args.methods) + f" --episodes {args.episodes}",
               "sic": sic(args.sic, args.table3, args.row), "baselines": {}}
    for method in args.methods:
        if (args.runs / method).is_dir() and seed_dirs(args.runs / method):
            results["baselines"][method] = baseline(args.spec, args.runs, method, args.episodes, tmp)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=1) + "\n")
    plot(results, args.plot)
    print(f"wrote {args.out} and {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
