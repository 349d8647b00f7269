"""Table III of the paper with the shipped skills: success per task for SIC open-loop, SIC w/o Reach
open-loop and closed-loop with re-planning (and both with the goal-frame StackOn of
specs/blocks_goalframe.sic); mean ± std over training seeds, 20 episodes each.

    .venv/bin/python bench/table3.py [--episodes 20] [--rows ROW...] [--out bench/results/table3.json]
    .venv/bin/python bench/table3.py --spec SPEC --skills DIR --label LABEL [--episodes 100] --out FILE

    .venv/bin/python bench/table3.py --combine FILE... --label LABEL --out FILE

Runs `sicdsl eval` for each row and task and prints one JSON object (also written to --out). With `--spec`
and `--skills` the rows are that skill set's instead, open loop and closed loop, named after `--label`
(a set trained anywhere, or one seed of a shipped set: `--skills sicdsl/skills/NAME/seed0`). `--combine`
runs nothing: it takes result files of one seed each (written with `--spec`/`--skills`) and writes their
open- and closed-loop rows as one row each, mean ± std over the files' seeds, as `sicdsl eval` reports a
folder of seeds (the census counts summed).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TASKS = ["InTowerOfTwo", "InPyramid", "InTowerOfThree", "InTwoTower"]
ROWS = {
    "SIC (open loop)": ("specs/blocks.sic", "sicdsl/skills/blocks", ["--open-loop"]),
    "SIC w/o Reach (open loop)": ("specs/blocks_no_reach.sic", "sicdsl/skills/blocks_no_reach", ["--open-loop"]),
    "closed loop with re-planning": ("specs/blocks.sic", "sicdsl/skills/blocks", []),
    # StackOn observing in its goal's frame (specs/blocks_goalframe.sic); Reach and LiftUp are blocks' skills
    "goal-frame StackOn (open loop)": ("specs/blocks_goalframe.sic", "sicdsl/skills/blocks_goalframe", ["--open-loop"]),
    "goal-frame StackOn, closed loop": ("specs/blocks_goalframe.sic", "sicdsl/skills/blocks_goalframe", []),
    # blocks_goalframe plus the recovery operators Retreat and PutDown (specs/blocks_recovery.sic)
    "goal-frame + recovery, closed loop": ("specs/blocks_recovery.sic", "sicdsl/skills/blocks_recovery", []),
    # "SIC w/o Reach" with blocks_goalframe's StackOn (specs/blocks_goalframe_no_reach.sic)
    "goal-frame w/o Reach (open loop)": ("specs/blocks_goalframe_no_reach.sic", "sicdsl/skills/blocks_goalframe_no_reach",
                                         ["--open-loop"]),
    "goal-frame w/o Reach, closed loop": ("specs/blocks_goalframe_no_reach.sic", "sicdsl/skills/blocks_goalframe_no_reach", []),
    "goal-frame w/o Reach + PutDown, closed loop": ("specs/blocks_goalframe_no_reach_putdown.sic",
                                                    "sicdsl/skills/blocks_goalframe_no_reach_putdown", []),
    "goal-frame w/o Reach + Retreat (open loop)": ("specs/blocks_goalframe_no_reach_retreat.sic",
                                                   "sicdsl/skills/blocks_goalframe_no_reach_retreat", ["--open-loop"]),
    "goal-frame w/o Reach + PutDown + Retreat, closed loop": ("specs/blocks_goalframe_no_reach_retreat.sic",
                                                              "sicdsl/skills/blocks_goalframe_no_reach_retreat", []),
}
PAPER = {"SIC (open loop)": [90.0, 68.0, 64.0, 54.0], "SIC w/o Reach (open loop)": [95.0, 85.0, 77.0, 63.0]}


def markdown(paths: list[Path]) -> str:
    """The rows of result files as BENCHMARKS.md's table, then one line of detail per row and task."""
    lines = ["| row | " + " | ".join(TASKS) + " | paper |", "|---|" + "---|" * (len(TASKS) + 1)]
    detail = []
    for p in paths:
        for row, tasks in json.loads(p.read_text())["table"].items():
            if "skipped" in tasks:
                continue
            cells = [f"{tasks[t]['success_mean']:.1f} ± {tasks[t]['success_std']:.1f} %" for t in TASKS]
            paper = " / ".join(f"{x:g}" for x in PAPER[row]) + " %" if row in PAPER else "—"
            lines.append(f"| {row} | " + " | ".join(cells) + f" | {paper} |")
            for t in TASKS:
                r = tasks[t]
                detail.append(f"- {row}, {t}: progressive completion {r['progressive_completion_mean']}, re-plans/episode "
                              f"{r['replans_per_episode']}, steps/episode {r['env_steps_per_episode']}, failed skills "
                              f"{r['failed_skills']}, failures {r['failure_census']}")
    return "\n".join(lines) + "\n\n" + "\n".join(detail)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--out", type=Path, default=None, help="the results file (default bench/results/table3.json; "
                    "--combine needs one)")
    ap.add_argument("--rows", nargs="*", default=list(ROWS))
    ap.add_argument("--spec", help="with --skills: evaluate this spec's skill set instead of ROWS")
    ap.add_argument("--skills", help="a skill set or a folder of seed<N>/ sets (absolute or relative to the repo)")
    ap.add_argument("--label", default="set", help="the rows' name with --spec/--skills")
    ap.add_argument("--markdown", nargs="*", type=Path, default=None,
                    help="print the table of these result files as Markdown instead of running anything")
    ap.add_argument("--combine", nargs="+", type=Path, default=None,
                    help="write the mean rows of these one-seed result files (with --label and --out)")
    a = ap.parse_args()
    if a.markdown is not None:
        print(markdown(a.markdown))
        return
    if a.combine is not None:
        if a.out is None:
            ap.error("--combine needs --out (the file of the combined rows)")
        result = combine(a.combine, a.label)
        result["command"] = "python bench/table3.py " + shlex.join(_portable(x) for x in sys.argv[1:])
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(result, indent=1))
        print(markdown([a.out]))
        return
    a.out = a.out or ROOT / "bench" / "results" / "table3.json"
    rows = ROWS
    if (a.spec is None) != (a.skills is None):
        ap.error("--spec and --skills go together")
    if a.spec is not None:
        rows = {f"{a.label} (open loop)": (a.spec, a.skills, ["--open-loop"]), f"{a.label}, closed loop": (a.spec, a.skills, [])}
        a.rows = list(rows)
    table = {}
    tmp = Path(tempfile.mkdtemp(prefix="table3-"))
    for i, row in enumerate(a.rows):
        spec, skills, flags = rows[row]
        if not (ROOT / skills).exists():
            table[row] = {"skipped": f"no skills in {skills}"}
            continue
        table[row] = {}
        for task in TASKS:
            out = tmp / f"row{i}_{task}.json"
            cmd = [sys.executable, "-m", "sicdsl.cli", "eval", spec, "--task", task, "--skills", skills,
                   "--episodes", str(a.episodes), "--json-out", str(out), "--no-plot", *flags]
            subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True)
            r = json.loads(out.read_text())
            seeds = {k: v["summary"] for k, v in r["per_seed"].items()}
            table[row][task] = {
                "success_mean": round(100 * r["success_mean"], 1), "success_std": round(100 * r["success_std"], 1),
                "seeds": list(seeds), "progressive_completion_mean": [round(x, 3) for x in r["progressive_completion_mean"]],
                "replans_per_episode": round(sum(s["replans_per_episode"] for s in seeds.values()) / len(seeds), 2),
                "failure_census": _merge(s["failure_census"] for s in seeds.values()),
                "failed_skills": _merge(s["failed_skills"] for s in seeds.values()),
                "failed_fluents": _merge(s["failed_fluents"] for s in seeds.values()),
                "env_steps_per_episode": round(sum(s["env_steps_per_episode"] for s in seeds.values()) / len(seeds), 1),
            }
            print(f"{row:32s} {task:15s} {table[row][task]['success_mean']:5.1f} ± {table[row][task]['success_std']:4.1f}",
                  file=sys.stderr)
    result = {"episodes_per_seed": a.episodes, "paper": PAPER, "table": table,
              "command": "python bench/table3.py " + shlex.join(_portable(x) for x in sys.argv[1:])}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=1))
    print(json.dumps(result))


def combine(paths: list[Path], label: str) -> dict:
    """One open- and one closed-loop row over the one-seed result files `paths`: success mean ± std (numpy's, as
    `sicdsl eval` computes it over seeds), progressive completion, re-plans and steps averaged, censuses summed."""
    loaded = [json.loads(p.read_text()) for p in paths]
    episodes = {r["episodes_per_seed"] for r in loaded}
    if len(episodes) != 1:
        raise SystemExit(f"error: the files were measured with different --episodes ({sorted(episodes)})")
    table: dict = {}
    for kind, suffix in (("open", " (open loop)"), ("closed", ", closed loop")):
        rows = []
        for p, r in zip(paths, loaded):
            found = [name for name in r["table"] if name.endswith(suffix)]
            if len(found) != 1:
                raise SystemExit(f"error: {p} has no single {kind}-loop row (rows: {', '.join(r['table'])})")
            row = r["table"][found[0]]
            if "skipped" in row or len(row[TASKS[0]]["seeds"]) != 1:
                raise SystemExit(f"error: {p}'s row {found[0]} is not one seed's measurement "
                                 f"({row.get('skipped') or ', '.join(row[TASKS[0]]['seeds'])})")
            rows.append(row)
        seeds = [s for row in rows for s in row[TASKS[0]]["seeds"]]
        if len(set(seeds)) != len(seeds):
            raise SystemExit(f"error: a seed appears twice in the files ({', '.join(seeds)})")
        cells = {}
        for t in TASKS:
            cell = [row[t] for row in rows]
            rates = np.array([c["success_mean"] for c in cell])
            width = max(len(c["progressive_completion_mean"]) for c in cell)
            cells[t] = {
                "success_mean": round(float(rates.mean()), 1), "success_std": round(float(rates.std()), 1),
                "seeds": seeds, "per_seed": [float(x) for x in rates],
                "progressive_completion_mean": [round(float(np.mean([c["progressive_completion_mean"][i] for c in cell
                                                                     if i < len(c["progressive_completion_mean"])])), 3)
                                                for i in range(width)],
                "replans_per_episode": round(float(np.mean([c["replans_per_episode"] for c in cell])), 2),
                "failure_census": _merge(c["failure_census"] for c in cell),
                "failed_skills": _merge(c["failed_skills"] for c in cell),
                "failed_fluents": _merge(c["failed_fluents"] for c in cell),
                "env_steps_per_episode": round(float(np.mean([c["env_steps_per_episode"] for c in cell])), 1),
            }
        table[label + suffix] = cells
    return {"episodes_per_seed": episodes.pop(), "paper": PAPER, "table": table,
            "combined": [_portable(str(p)) for p in paths]}


def _portable(arg: str) -> str:
    """A command-line argument as the results file records it: a path outside the repo as RUNS/<its last part>
    (the last two for a seed's folder, `RUNS/<run>/seed<N>`)."""
    p = Path(arg)
    if p.is_absolute() and p.exists() and ROOT not in p.resolve().parents:
        p = p.resolve()
        return "RUNS/" + (f"{p.parent.name}/{p.name}" if p.name.startswith("seed") else p.name)
    return arg


def _merge(dicts) -> dict:
    out: dict = {}
    for d in dicts:
        for k, v in d.items():
            out[k] = out.get(k, 0) + v
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


if __name__ == "__main__":
    main()
