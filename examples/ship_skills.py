"""Write skills/<domain>/manifest.json: every seed's skills, their measured success and t80, the default seed.

    python examples/ship_skills.py sicdsl/skills/blocks

The default seed is the one with the best mean final success over its skills (ties: lowest mean t80);
its rank among the seeds is stated, so Table III's spread can be recomputed from all of them.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path


def main(root: Path) -> None:
    seeds = {}
    for d in sorted(p for p in root.iterdir() if p.is_dir() and p.name.startswith("seed")):
        skills = {}
        for m in sorted(d.glob("*/manifest.json")):
            data = json.loads(m.read_text())
            skills[m.parent.name] = {k: data.get(k) for k in ("final_success", "t80", "steps", "seed", "spec_hash", "command", "wall_s")}
        if skills:
            seeds[d.name] = skills
    if not seeds:
        raise SystemExit(f"no seed<N>/<Operator>/manifest.json under {root}")

    def score(name):
        s = seeds[name]
        succ = statistics.mean(v["final_success"] or 0.0 for v in s.values())
        t80 = statistics.mean(v["t80"] if v["t80"] is not None else 1e12 for v in s.values())
        return (-succ, t80)

    ranked = sorted(seeds, key=score)
    out = {"default_seed": ranked[0], "ranking": ranked, "rule": "best mean final success over the skills, then lowest mean t80",
           "seeds": seeds}
    (root / "manifest.json").write_text(json.dumps(out, indent=1))
    print(f"{root}/manifest.json: default {ranked[0]} (rank 1 of {len(ranked)})")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
