"""Per-skill training results of the shipped skills: t80 (mean, std, per seed), final success, wall-clock.

    .venv/bin/python bench/skills_table.py [sicdsl/skills/blocks ...]

Reads every seed<N>/<Operator>/manifest.json (written by `sicdsl train`) and prints JSON.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def table(root: Path) -> dict:
    per_op: dict[str, list[dict]] = {}
    for m in sorted(root.glob("seed*/*/manifest.json")):
        data = json.loads(m.read_text())
        if data.get("spec") and Path(data["spec"]).stem != root.name:
            continue  # shared from another spec (the no-Reach variant reuses blocks' StackOn)
        per_op.setdefault(m.parent.name, []).append(data)
    out = {}
    for op, runs in per_op.items():
        t80 = [r["t80"] for r in runs if r.get("t80") is not None]
        succ = [r["final_success"] for r in runs]
        out[op] = {
            "seeds": [r["seed"] for r in runs], "steps": [r["steps"] for r in runs],
            "t80_mean": statistics.mean(t80) if t80 else None, "t80_std": statistics.pstdev(t80) if len(t80) > 1 else 0.0,
            "t80_per_seed": [r.get("t80") for r in runs], "reached_80": f"{len(t80)}/{len(runs)}",
            "final_success_mean": round(statistics.mean(succ), 3), "final_success_per_seed": succ,
            "wall_s_mean": round(statistics.mean(r["wall_s"] for r in runs), 1),
            "command": runs[0].get("command"),
        }
    return out


def main() -> None:
    roots = [Path(a) for a in sys.argv[1:]] or [ROOT / "sicdsl" / "skills" / "blocks", ROOT / "sicdsl" / "skills" / "blocks_no_reach"]
    print(json.dumps({r.name: table(r) for r in roots if r.exists()}, indent=1))


if __name__ == "__main__":
    main()
