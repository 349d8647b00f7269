"""What one `sicdsl train SPEC` (the staged recipe) did: wall-clock, env steps per skill, rounds, the measured success.

    .venv/bin/sicdsl train SPEC --seeds 0 --retrain --out RUNS/NAME --no-progress     # the run, then:
    .venv/bin/python bench/recipe_set.py RUNS/NAME [--out bench/results/recipe_NAME.json]

This script trains nothing: it reads a finished (or stopped) run folder. Times come from RUNS/NAME/jobs.log (one
line per job's start and end, written by the recipe's scheduler); a seed's wall-clock runs from its first job's
start to its last job's end, and is split into the kinds of job (training a skill in a round, recording the
hand-offs by chaining the skills, measuring a skill). Per skill, from seed<N>/recipe/<Operator>.json: env steps,
the rounds it trained in (start and end steps, why it stopped), when the start curriculum went on, and the last
full measurements from fresh L⁻¹ samples and from held-back hand-off states (Wilson 95 % intervals).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from recipe_jobs import journal  # noqa: E402


def kind_of(what: str) -> str:
    """A job's kind from its jobs.log description ('training LiftUp in round 0', 'recording ...', 'measuring ...')."""
    for kind in ("training", "recording", "measuring"):
        if what.startswith(kind):
            return kind
    return what.split(" ", 1)[0]


def interval(m: dict | None) -> dict | None:
    if not m:
        return None
    return {"rate": m["rate"], "low": m["low"], "high": m["high"], "episodes": m["episodes"]}


def summarize(run: Path) -> dict:
    jobs: dict[int, list[dict]] = {}
    for j in journal(run) if (run / "jobs.log").exists() else []:
        jobs.setdefault(j["seed"], []).append({**j, "kind": kind_of(j["what"])})
    seeds = {}
    for seed_dir in sorted(run.glob("seed*/recipe.json"), key=lambda p: int(p.parent.name[4:])):
        seed = int(seed_dir.parent.name[4:])
        state = json.loads(seed_dir.read_text())
        skills = {}
        for op in state["operators"]:
            rec_path = seed_dir.parent / "recipe" / f"{op}.json"
            if not rec_path.exists():
                skills[op] = {"status": "not started"}
                continue
            rec = json.loads(rec_path.read_text())
            skills[op] = {"status": rec["status"], "steps": rec["steps"],
                          "rounds": [{k: r.get(k) for k in ("round", "start", "end", "stopped")} for r in rec["rounds"]],
                          "curriculum": rec.get("curriculum"), "raised": rec.get("raised") or [],
                          "samples": interval(rec.get("samples")), "handoffs": interval(rec.get("handoffs")),
                          "checks": [c for r in rec["rounds"] for c in r.get("checks", [])]}
        mine = jobs.get(seed, [])
        done = [j for j in mine if j["end"] is not None]
        t0 = min((j["start"] for j in mine), default=None)
        t1 = max((j["end"] for j in done), default=None)
        by_kind: dict[str, float] = {}
        for j in done:
            by_kind[j["kind"]] = by_kind.get(j["kind"], 0.0) + (j["end"] - j["start"]).total_seconds()
        per_job = [{"what": j["what"], "event": j["event"],
                    "seconds": None if j["end"] is None else round((j["end"] - j["start"]).total_seconds(), 1)}
                   for j in mine]
        seeds[seed] = {
            "finished": all(s.get("status") in ("met", "missed") for s in skills.values()),
            "rounds_entered": state.get("round"),
            "wall_s": None if t0 is None or t1 is None else round((t1 - t0).total_seconds(), 1),
            "started": None if t0 is None else t0.isoformat(timespec="seconds"),
            "seconds_by_kind": {k: round(v, 1) for k, v in sorted(by_kind.items())},
            "env_steps": sum(s.get("steps", 0) for s in skills.values()),
            "chains": state.get("chains"), "chain_episodes": state.get("chain_episodes"),
            "chain_failures": state.get("chain_failures"), "chain_rates": state.get("chain_rates"),
            "skills": skills, "jobs": per_job, "recipe_config": state.get("config"),
        }
    return {"run": run.name, "seeds": seeds}


def fmt(m: dict | None) -> str:
    return "-" if not m else f"{100 * m['rate']:.0f}% [{100 * m['low']:.0f}, {100 * m['high']:.0f}] n={m['episodes']}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path, help="the --out folder of a `sicdsl train SPEC` staged run")
    ap.add_argument("--out", type=Path, default=None, help="write the JSON here (default: print it only)")
    ap.add_argument("--train-command", default=None,
                    help="the training command to record beside the results (paths as RUNS/NAME)")
    a = ap.parse_args(argv)
    result = {"command": f"python bench/recipe_set.py RUNS/{a.run.name}", "train_command": a.train_command,
              **summarize(a.run)}
    for seed, s in result["seeds"].items():
        wall = "-" if s["wall_s"] is None else f"{s['wall_s'] / 60:.1f} min"
        print(f"seed {seed}: {wall}, {s['env_steps']} env steps, {s['seconds_by_kind']}", file=sys.stderr)
        for op, k in s["skills"].items():
            print(f"  {op:10s} {k.get('status'):8s} {k.get('steps', 0):>7} steps  rounds "
                  f"{[(r['round'], r['end'], r['stopped']) for r in k.get('rounds', [])]}  samples {fmt(k.get('samples'))}"
                  f"  hand-offs {fmt(k.get('handoffs'))}", file=sys.stderr)
    text = json.dumps(result, indent=1, default=str) + "\n"
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
