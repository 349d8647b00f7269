"""Ship skill sets: copy a staged run's seeds into the package, and write skills/<domain>/manifest.json.

    python examples/ship_skills.py sicdsl/skills/blocks
    python examples/ship_skills.py sicdsl/skills/blocks_goalframe_no_reach_retreat \\
        --from RUNS/best --spec specs/blocks_goalframe_no_reach_retreat.sic --seeds 0 1 2 --replace

With `--from`, every operator's skill of each seed of a finished `sicdsl train SPEC` run (RUN/seed<N>/<Op>/:
its policy, manifest, progress.csv and learning curve) replaces the shipped one of that seed; `--replace` is
required where a shipped skill is there already (git keeps the old one). The run's manifests name the spec by
its path relative to the run folder, which means nothing once the skill is in the package: `spec` becomes
`specs/<name>.sic`, as the other shipped manifests record it, and so does the SPEC of each recorded
`sicdsl train SPEC` command that names the skill's own spec: the manifest's, a file with the spec's bytes, or a
path since gone, taken to be a copy of it (a removed worktree: the skill hash check below proves the final skill
is the shipped spec's, not which spec an earlier leg trained with). A leg trained with another spec that is
still there keeps its word. Everything is checked before anything is copied: a run that has not
finished or still trains, a skill without the recipe's measurement or trained for another spec (its skill
hash), a set folder not named after the spec, are refused.

Then the set manifest: every seed's skills, their success and t80, the default seed. The default seed is the one
with the best mean success over its skills (the recipe's measurement from samples where every skill has one,
else their final evaluation; ties: lowest mean t80); its rank among the seeds is stated, so Table III's spread can be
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
sys.path.insert(0, str(ROOT))

from sicdsl.learning.runlog import RunError, RunLock  # noqa: E402

FILES = ("policy.pt", "manifest.json", "progress.csv", "learning_curve.png")


def _spec_words(command: str, run_dir: Path, spec_bytes: bytes, spec_rel: str, recorded: str) -> str:
    """`command` (`sicdsl train SPEC ...`) with SPEC replaced by `spec_rel` where SPEC (relative to `run_dir`) is
    `recorded` (the manifest's spec), has the spec's bytes, or is gone; other commands as they are."""
    words = shlex.split(command)
    after = next((i + 1 for i, w in enumerate(words) if w == "train" and i and words[i - 1].endswith("sicdsl")), None)
    at = next((i for i in range(after, len(words)) if words[i].endswith(".sic")), None) if after else None
    if at is None:
        return command
    word = words[at]
    path = Path(word) if os.path.isabs(word) else run_dir / word
    if word == recorded or not path.exists() or (path.is_file() and path.read_bytes() == spec_bytes):
        words[at] = spec_rel
    return " ".join(shlex.quote(w) for w in words)


def _fail(message: str) -> None:
    raise SystemExit(f"error: {message}")


def _read(path: Path, what: str) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        _fail(f"cannot read {what} {path} ({e.__class__.__name__}); is it a finished `sicdsl train SPEC` run?")


def copy_run(root: Path, run: Path, spec: Path, seeds: list[int], replace: bool) -> None:
    """Copy seeds of a finished staged run into the shipped set `root` (see the module docstring). Everything is
    checked before anything is copied; each seed's folder is locked meanwhile, as a training locks it."""
    from sicdsl.language.checker import check_spec
    from sicdsl.learning.identity import content_hash, skill_content

    spec = Path(os.path.abspath(spec))
    if spec.parent != ROOT / "specs" or not spec.is_file():
        _fail(f"--spec {spec} is not a spec of the package's specs/ folder (the shipped sets are named after them)")
    if root.name != spec.stem:
        _fail(f"{root} is not the shipped set of {spec.name}: its folder is sicdsl/skills/{spec.stem}")
    if len(set(seeds)) != len(seeds):
        _fail("--seeds names a seed twice")
    checked = check_spec(spec)
    spec_rel, spec_bytes = f"specs/{spec.name}", spec.read_bytes()
    locks, plan = [], []
    try:
        for seed in seeds:
            src = run / f"seed{seed}"
            if not src.is_dir():
                _fail(f"{run} has no seed{seed}/ (train it with `sicdsl train {spec_rel} --seeds {seed} --out {run}`)")
            locks.append(RunLock(src))  # refused while a training still writes it
            state = _read(src / "recipe.json", "the recipe state")
            if not state.get("finished"):
                _fail(f"{src} has not finished its staged run; finish it with `sicdsl train ... --resume`")
            for op in state["operators"]:
                manifest = _read(src / op / "manifest.json", "the skill manifest")
                if "measured" not in manifest or not (src / op / "policy.pt").is_file():
                    _fail(f"{src / op} holds no policy measured by the recipe")
                if op not in checked.domain.operators or \
                        manifest.get("skill_hash") != content_hash(skill_content(checked, op)):
                    _fail(f"{src / op} was not trained for {spec_rel}'s {op} (its skill hash differs)")
                dst = root / f"seed{seed}" / op
                if dst.exists() and not replace:
                    _fail(f"{dst} is shipped already; pass --replace to ship the run's skill in its place")
                recorded, manifest["spec"] = manifest.get("spec"), spec_rel
                for entry in [manifest, *(manifest.get("history") or [])]:
                    if isinstance(entry.get("command"), str):
                        entry["command"] = _spec_words(entry["command"], src / op, spec_bytes, spec_rel, recorded)
                plan.append((src / op, dst, manifest))
        for src, dst, manifest in plan:
            if dst.exists():
                shutil.rmtree(dst)
            dst.mkdir(parents=True)
            for name in FILES:
                if name == "manifest.json":
                    (dst / name).write_text(json.dumps(manifest, indent=1) + "\n")
                elif (src / name).exists():
                    shutil.copyfile(src / name, dst / name)
            print(f"{dst}: {manifest['steps']} env steps, {manifest['measured']['status']}")
    except RunError as e:
        _fail(str(e))
    finally:
        for lock in locks:
            lock.release()


def success(entry: dict, measured: bool) -> float:
    """A skill's success: the recipe's measurement from samples (`measured`), else its final evaluation."""
    if measured:
        return float(entry["measured"]["samples"]["rate"])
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

    # the recipe's measurement where every skill of every seed has one: the seeds are ranked on one measure
    measured = all((v.get("measured") or {}).get("samples") for s in seeds.values() for v in s.values())

    def score(name):
        s = seeds[name]
        t80 = statistics.mean(v["t80"] if v["t80"] is not None else 1e12 for v in s.values())
        return (-statistics.mean(success(v, measured) for v in s.values()), t80)

    ranked = sorted(seeds, key=score)
    out = {"default_seed": ranked[0], "ranking": ranked,
           "rule": "best mean success over the skills (" + ("measured by the recipe from samples" if measured else
                                                           "final evaluation") + "), then lowest mean t80",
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
