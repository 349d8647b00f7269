"""`sicdsl skills`: the trained skills in a folder (default: the shipped ones), with what each was trained for."""

from __future__ import annotations

from pathlib import Path

from sicdsl.commands.common import load_checked
from sicdsl.errors import UserError


def skills(directory: Path | None = None, /, spec: Path | None = None) -> int:
    """List trained skills: operator, seed, skill hash, the spec it was trained for, success, steps, provenance.

    Args:
        directory: A folder of skills (a skill set, a folder of seed<N>/ sets, or of such folders); default: the
            shipped skills.
        spec: Also say which skills serve this spec's operators (same skill hash).
    """
    from sicdsl.learning.skillset import PACKAGE_SKILLS, serves, skill_record, wanted_hashes

    root = directory if directory is not None else PACKAGE_SKILLS
    if not root.is_dir():
        raise UserError(f"{root} is not a directory of skills")
    folders = sorted({p.parent for p in root.rglob("policy.pt")})
    if not folders:
        raise UserError(f"no trained skill (OPERATOR/policy.pt) under {root}")
    wanted = {}
    if spec is not None:
        checked = load_checked(spec, quiet=True)
        wanted = {op: wanted_hashes(checked, op) for op in checked.domain.operators}
    rows = [("skill", "hash", "trained for", "success", "steps", "provenance") + (("serves",) if spec else ())]
    for folder in folders:
        record = skill_record(folder)
        op = record.get("operator") or folder.name
        success = record.get("final_success")
        measured = (record.get("measured") or {}).get("samples")
        if measured and measured.get("episodes"):  # the staged recipe's measurement, to ±5 points, over the last eval
            success = measured["successes"] / measured["episodes"]
        provenance = []
        if record.get("measured"):
            m = record["measured"]
            provenance.append(f"recipe: {'at' if m.get('status') == 'met' else 'below'} target "
                              f"{100 * float(m.get('target', 0)):.0f}%")
        if record.get("trained_for"):
            provenance.append(f"trained in {record['trained_for']}")
        if record.get("shipped_for"):
            provenance.append(f"shipped for {Path(record['shipped_for'].get('spec', '')).name}")
        if record.get("ported"):
            provenance.append("ported")
        if record.get("handoff"):
            provenance.append("hand-off starts")
        row = (str(folder.relative_to(root)) if folder != root else folder.name, str(record.get("skill_hash") or "-"),
               Path(str(record.get("spec") or "-")).name, "-" if success is None else f"{100 * float(success):.0f}%",
               str(record.get("steps") or "-"), ", ".join(provenance) or "-")
        if spec is not None:
            row += ("yes" if op in wanted and serves(record, wanted[op]) else "no",)
        rows.append(row)
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    print(f"{len(folders)} skill{'s' * (len(folders) != 1)} under {root}")
    return 0
