"""Port shipped skills (or training runs) to a spec whose `pred(o, *) max K` context slot became `mean pred(o, *)`.

    python examples/port_mean_slot.py specs/blocks_goalframe.sic sicdsl/skills/blocks_goalframe StackOn below --old-max 2
    python examples/port_mean_slot.py specs/blocks_goalframe_no_reach_putdown.sic ~/sicdsl-runs/blocks_goalframe \
        StackOn below --old-max 2 --to ~/sicdsl-runs/blocks_goalframe_no_reach_putdown

Every seed<N>/OPERATOR/ under SKILLS loses the observation features of the slot's objects 2..K, which must be
ones its normaliser maps to 0 (no training start filled them), so the ported policy is the trained one on
every state training produced (`sicdsl/learning/porting.py`). Each manifest keeps its training record and
gains a `ported` entry with this command; rerun `examples/ship_skills.py SKILLS` afterwards.

With `--to DST`, SKILLS holds training runs (seed<N>/OPERATOR/checkpoint.pt): each is ported whole (networks,
their targets and Adam moments, normalisers, replay buffer) into DST/seed<N>/OPERATOR/, where `sicdsl train
... --out DST/seed<N> --resume` continues it under the spec; the runs in SKILLS are left as they are.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sicdsl.errors import SicError  # noqa: E402
from sicdsl.language.checker import check_spec  # noqa: E402
from sicdsl.learning.porting import mean_slot_features, port_checkpoint_dir, port_skill_dir  # noqa: E402
from sicdsl.learning.skillset import seed_dirs  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("spec")
    ap.add_argument("skills", type=Path)
    ap.add_argument("operator")
    ap.add_argument("slot")
    ap.add_argument("--old-max", type=int, required=True, help="the K of the slot the skills were trained with")
    ap.add_argument("--to", type=Path, default=None, help="port training runs into this directory of seed<N>/ runs")
    ap.add_argument("--seeds", type=int, nargs="*", default=None, help="only these seeds (default: every seed<N>/)")
    a = ap.parse_args()
    how = " ".join(shlex.quote(x) for x in ["python", "examples/port_mean_slot.py", *sys.argv[1:]])
    try:
        checked = check_spec(a.spec)
        drop = mean_slot_features(checked, a.operator, a.slot, a.old_max)
        for d in seed_dirs(a.skills):
            if a.seeds is not None and d.name not in {f"seed{s}" for s in a.seeds}:
                continue
            if a.to is None:
                port_skill_dir(d / a.operator, checked, a.operator, drop, how)
                print(f"{d / a.operator}: dropped observation features {drop[0]}..{drop[-1]}")
            else:
                port_checkpoint_dir(d / a.operator, a.to / d.name / a.operator, checked, a.operator, drop, how)
                print(f"{d / a.operator} -> {a.to / d.name / a.operator}: dropped observation features {drop[0]}..{drop[-1]}")
    except SicError as e:
        raise SystemExit(f"error: {e}") from None


if __name__ == "__main__":
    main()
