"""Ship skill sets: copy a staged run's seeds into the package, and write skills/<domain>/manifest.json.

    python examples/ship_skills.py sicdsl/skills/blocks
    python examples/ship_skills.py sicdsl/skills/blocks_goalframe_no_reach_retreat \\
        --from RUNS/best --spec specs/blocks_goalframe_no_reach_retreat.sic --seeds 0 1 2 --replace

With `--from`, every operator's skill of each seed of a finished `sicdsl train SPEC` run (RUN/seed<N>/<Op>/:
its policy, manifest, progress.csv and learning curve) replaces the shipped one of that seed; `--replace` is
required where a shipped skill is there already (git keeps the old one). The run's manifests name the spec by
its path relative to the run folder, which means nothing once the skill is in the package: every such word (in
`spec` and `command`) that names a file with the spec's bytes becomes the spec's path relative to the
repository, as the other shipped manifests record it. A run that has not finished, or a skill without the
recipe's measurement, is refused.

Then the set manifest: every seed's skills, their success and t80, the default seed. The default seed is the one
with the best mean success over its skills (the recipe's measurement from samples where the skill has one, else
its final evaluation; ties: lowest mean t80); its rank among the seeds is stated, so Table III's spread can be
recomputed from all of them.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FILES = ("policy.pt", "manifest.json", "progress.csv", "learning_curve.png")


def _spec_words(value: str, run_dir: Path, spec_bytes: bytes, spec_rel: str) -> str:
    """`value` (a path, or a command line) with every word that names the spec (relative to `run_dir`) replaced."""
    def fix(word: str) -> str:
        if not word.endswith(".sic"):
            return word
        path = Path(word) if os.path.isabs(word) else run_dir / word
        return spec_rel if path.is_file() and path.read_bytes() == spec_bytes else word

    if " " in value:
        return " ".join(shlex.quote(fix(w)) for w in shlex.split(value))
    return fix(value)


def copy_run(root: Path, run: Path, spec: Path, seeds: list[int], replace: bool) -> None:
    """Copy seeds of a finished staged run into the shipped set `root` (see the module docstring)."""
    spec = Path(os.path.abspath(spec))  # the path as given: specs/ is a link into the package
    spec_rel, spec_bytes = os.path.relpath(spec, ROOT), spec.read_bytes()
    for seed in seeds:
        src = run / f"seed{seed}"
        state = json.loads((src / "recipe.json").read_text())
        if not state.get("finished"):
            raise SystemExit(f"{src} has not finished its staged run; finish it with `sicdsl train ... --resume`")
        for op in state["operators"]:
            manifest = json.loads((src / op / "manifest.json").read_text())
            if "measured" not in manifest:
                raise SystemExit(f"{src / op} has no measurement of the recipe in its manifest")
            dst = root / f"seed{seed}" / op
            if dst.exists() and not replace:
                raise SystemExit(f"{dst} is shipped already; pass --replace to ship the run's skill in its place")
            for key in ("spec", "command"):
                if isinstance(manifest.get(key), str):
                    manifest[key] = _spec_words(manifest[key], src / op, spec_bytes, spec_rel)
            if dst.exists():
                shutil.rmtree(dst)
            dst.mkdir(parents=True)
            for name in FILES:
                if name == "manifest.json":
                    (dst / name).write_text(json.dumps(manifest, indent=1) + "\n")
                elif (src / op / name).exists():
                    shutil.copyfile(src / op / name, dst / name)
            print(f"{dst.relative_to(ROOT) if dst.is_relative_to(ROOT) else dst}: {manifest['steps']} env steps, "
                  f"{manifest['measured']['status']}")


def success(entry: dict) -> float:
    measured = (entry.get("measured") or {}).get("samples")
    if measured:
        return float(measured["rate"])
    return float(entry.get("final_success") or 0.0)


def write_set_manifest(root: Path) -> None:
    seeds = {}
    for d in sorted(p for p in root.iterdir() if p.is_dir() and p.name.startswith("seed")):
        skills = {}
        for m in sorted(d.glob("*/manifest.json")):
            data = json.loads(m.read_text())
            entry = {k: data.get(k) for k in ("final_success", "t80", "steps", "seed", "spec_hash", "command", "wall_s")}
            if data.get("measured"):
                entry["measured"] = {k: data["measured"].get(k) for k in ("target", "status", "samples", "handoffs")}
            skills[m.parent.name] = entry
        if skills:
            seeds[d.name] = skills
    if not seeds:
        raise SystemExit(f"no seed<N>/<Operator>/manifest.json under {root}")

    def score(name):
        s = seeds[name]
        t80 = statistics.mean(v["t80"] if v["t80"] is not None else 1e12 for v in s.values())
        return (-statistics.mean(success(v) for v in s.values()), t80)

    ranked = sorted(seeds, key=score)
    out = {"default_seed": ranked[0], "ranking": ranked,
           "rule": "best mean success over the skills (measured by the recipe from samples where it was, else the "
                   "final evaluation), then lowest mean t80",
           "seeds": seeds}
    (root / "manifest.json").write_text(json.dumps(out, indent=1))
    print(f"{root}/manifest.json: default {ranked[0]} (rank 1 of {len(ranked)})")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path, help="the shipped set: sicdsl/skills/<spec name>")
    ap.add_argument("--from", dest="run", type=Path, help="a finished `sicdsl train SPEC` run folder (--out)")
    ap.add_argument("--spec", type=Path, help="the spec the run trained (with --from)")
    ap.add_argument("--seeds", type=int, nargs="+", help="the run's seeds to ship (with --from)")
    ap.add_argument("--replace", action="store_true", help="ship over skills that are shipped already")
    args = ap.parse_args(argv)
    if args.run is not None:
        if args.spec is None or not args.seeds:
            ap.error("--from needs --spec and --seeds")
        copy_run(args.root, args.run, args.spec, args.seeds, args.replace)
    write_set_manifest(args.root)


if __name__ == "__main__":
    main(sys.argv[1:])
