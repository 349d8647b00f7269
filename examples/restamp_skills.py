"""Re-stamp the shipped skills with the skill hash of their MDP, and make their manifests portable.

    .venv/bin/python examples/restamp_skills.py [--check]

For every shipped skill (sicdsl/skills/SPEC/seed<N>/OPERATOR/manifest.json), the skill hash it was recorded
with (the previous definition, which also covered the positions of starts in their plans) names the spec it
was trained for: its own, or, for a skill shared or ported from another spec, the spec whose previous hash
it carries. The manifest then records the new hash and the content it is taken of
(sicdsl/learning/identity.py) for that spec. Where that MDP differs from the one of the spec the skill is
shipped for, `shipped_for` says so with the first difference and that spec's hash (the skill is used there
as shipped, with the success BENCHMARKS measured); a lookup by hash finds it under either.

Every absolute path of the training machine (a command's arguments, hand-off pools, ported runs, in the
skill manifests and in each set's manifest) becomes relative to the run folder it was recorded in (the
command's `--out` plus the operator). `--check` changes nothing and exits 1 if a manifest would change.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sicdsl.language.checker import check_spec  # noqa: E402
from sicdsl.learning.identity import CONTENT_FORMAT, content_hash, first_difference, skill_content  # noqa: E402
from sicdsl.learning.skillset import PACKAGE_SKILLS, legacy_skill_hash  # noqa: E402

SPECS = ROOT / "specs"


def run_folder(command: str | None, op: str | None) -> str | None:
    """The absolute run folder a recorded command trained into (`--out` plus the operator), if it says."""
    if not command:
        return None
    args = shlex.split(command)
    if "--out" in args and args.index("--out") + 1 < len(args):
        out = args[args.index("--out") + 1]
        if os.path.isabs(out):
            return f"{out}/{op}" if op else out
    return None


def relative(value, base: str | None):
    """Every absolute path in `value` (strings, and the words of commands) relative to `base`."""
    if isinstance(value, dict):
        return {k: relative(v, base) for k, v in value.items()}
    if isinstance(value, list):
        return [relative(v, base) for v in value]
    if not isinstance(value, str) or base is None or "/" not in value:
        return value
    if " " in value:  # a command line
        return " ".join(shlex.quote(relative(w, base)) for w in shlex.split(value))
    return os.path.relpath(value, base) if os.path.isabs(value) else value


PATH_FIELDS = ("command", "spec", "handoff", "ported")  # the fields that hold paths; the rest is left as it is


def portable(manifest: dict, op: str | None) -> dict:
    base = run_folder(manifest.get("command"), op)
    out = {k: relative(v, base) if k in PATH_FIELDS else v for k, v in manifest.items() if k != "history"}
    if "history" in manifest:
        out["history"] = [relative(h, run_folder(h.get("command"), op) or base) for h in manifest["history"]]
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    specs = {p.stem: check_spec(p) for p in sorted(SPECS.glob("*.sic"))}
    legacy = {(name, op): legacy_skill_hash(c, op) for name, c in specs.items() for op in c.domain.operators}
    changed = []
    for set_dir in sorted(p for p in PACKAGE_SKILLS.iterdir() if p.is_dir()):
        here = specs[set_dir.name]
        for path in sorted(set_dir.glob("seed*/*/manifest.json")):
            op = path.parent.name
            m = json.loads(path.read_text())
            current = m.get("skill_format") == CONTENT_FORMAT and m.get("skill_content")
            native = current and "legacy_skill_hash" not in m  # trained under this definition (sicdsl train)
            if native:  # its content names the specs it serves
                origins = [name for name, c in specs.items() if op in c.domain.operators
                           and content_hash(skill_content(c, op)) == m["skill_hash"]]
            else:
                recorded = m.get("legacy_skill_hash") if m.get("skill_format") else m.get("skill_hash")
                origins = [name for (name, o), h in legacy.items() if o == op and h == recorded]
            named = Path(m.get("spec") or "").stem  # the spec its training command named
            origin = next((o for o in (set_dir.name, named) if o in origins), origins[0] if origins else set_dir.name)
            # a skill stamped with this definition keeps what it was stamped for (a later spec edit must not
            # re-stamp a stale skill as serving the edited spec); otherwise its content is its origin spec's
            content = m["skill_content"] if current else skill_content(specs[origin], op)
            content_here = skill_content(here, op)
            new = {k: v for k, v in m.items() if k not in ("skill_content", "shipped_for", "trained_for")}
            new.update(skill_hash=content_hash(content), skill_format=CONTENT_FORMAT, skill_content=content)
            if not native:
                new["legacy_skill_hash"] = recorded
            if origin != set_dir.name:
                new["trained_for"] = f"{origin}.sic"  # the spec whose MDP it was trained in (specs/)
            if not origins and native:  # its content is recorded: the spec it names, as it stood then
                new["trained_for"] = f"{named or set_dir.name}.sic as it was when trained (no spec has its content now)"
            elif not origins:
                new["trained_for"] = "unknown: its recorded hash matches no spec's; taken as this spec's"
            if content != content_here:
                new["shipped_for"] = {"spec": f"specs/{set_dir.name}.sic", "skill_hash": content_hash(content_here),
                                      "differs": first_difference(content, content_here)}
            new = portable(new, op)
            if new != m:
                changed.append(path)
                if not args.check:
                    path.write_text(json.dumps(new, indent=1) + "\n")
        top = set_dir / "manifest.json"
        if top.exists():
            m = json.loads(top.read_text())
            new = dict(m)
            if "seeds" in m:
                new["seeds"] = {s: {op: portable(e, op) if isinstance(e, dict) else e for op, e in ops.items()}
                                if isinstance(ops, dict) else ops for s, ops in m["seeds"].items()}
            new = {k: (v if k == "seeds" else relative(v, None)) for k, v in new.items()}
            if new != m:
                changed.append(top)
                if not args.check:
                    top.write_text(json.dumps(new, indent=1) + "\n")
    for p in changed:
        print(p.relative_to(ROOT))
    print(f"{len(changed)} manifest(s) {'would change' if args.check else 'changed'}")
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())
