"""Helpers every subcommand shares: load a checked spec, validate names and counts."""

from __future__ import annotations

import sys
from collections.abc import Iterable
from pathlib import Path

from sicdsl.checked import CheckedSpec
from sicdsl.diagnostics import did_you_mean, render_all
from sicdsl.errors import UserError


def load_checked(spec: Path, quiet: bool = False) -> CheckedSpec:
    """Parse and check `spec`, printing its warnings to stderr unless `quiet`; a bad spec raises SpecError."""
    from sicdsl.language.checker import check_spec

    checked = check_spec(spec)
    if checked.warnings and not quiet:
        print(render_all(checked.warnings, checked.sources), file=sys.stderr)
    return checked


def require_task(checked: CheckedSpec, task: str) -> str:
    """`task`, if the spec defines it; else a UserError with a did-you-mean and the list of tasks."""
    if task not in checked.domain.tasks:
        raise UserError(f"unknown task `{task}` in {checked.path}{did_you_mean(task, checked.domain.tasks)} "
                        f"(tasks: {', '.join(checked.domain.tasks)})")
    return task


def require_operators(checked: CheckedSpec, names: Iterable[str]) -> list[str]:
    """`names`, if the spec defines each as an operator; else a UserError naming the first unknown one."""
    ops = checked.domain.operators
    for n in names:
        if n not in ops:
            raise UserError(f"unknown operator `{n}` in {checked.path}{did_you_mean(n, ops)} (operators: {', '.join(ops)})")
    return list(names)


def at_least(flag: str, value: int | float | None, minimum: int | float) -> None:
    """A UserError naming `flag` unless `value` (when given) is at least `minimum`."""
    if value is not None and value < minimum:
        raise UserError(f"{flag} must be at least {minimum}, not {value}")


SEED_LIMIT = 2**31 - 1000 * 10_000  # room for the per-episode and per-scene seeds derived from it


def valid_seed(flag: str, seed: int) -> None:
    """A UserError naming `flag` unless `seed` is one numpy's generators take (with the seeds derived from it)."""
    if not 0 <= seed <= SEED_LIMIT:
        raise UserError(f"{flag} must be in [0, {SEED_LIMIT}], not {seed}")


def in_range(flag: str, value: float, lo: float, hi: float) -> None:
    """A UserError naming `flag` unless lo <= value <= hi."""
    if not lo <= value <= hi:
        raise UserError(f"{flag} must be in [{lo:g}, {hi:g}], not {value}")


def resolve_skills(spec: Path, skills: Path | None) -> Path:
    """The skill directory given with --skills, else the spec's shipped skills; a file is refused."""
    from sicdsl.learning.skillset import default_skills_dir

    if skills is not None and skills.exists() and not skills.is_dir():
        raise UserError(f"--skills {skills} is a file; give the directory that holds the skill set (OPERATOR/policy.pt)")
    return skills if skills is not None else default_skills_dir(spec)


def check_skills_serve(checked: CheckedSpec, paths: dict[str, Path], allow_mismatch: bool) -> list[str]:
    """Refuse skills whose recorded skill hash is not this spec's for their operator (a skill trained for
    another MDP that the dimensions let through), naming where the two differ; with `allow_mismatch`, use them
    with one warning line each. Returns the lines."""
    from sicdsl.learning.identity import first_difference, skill_content
    from sicdsl.learning.skillset import serves, skill_record, wanted_hashes

    lines = []
    for op, skill_dir in paths.items():
        record = skill_record(skill_dir)
        wanted = wanted_hashes(checked, op)
        if record.get("skill_hash") is None or wanted[0] is None or serves(record, wanted):
            continue
        content = skill_content(checked, op)
        why = first_difference(record["skill_content"], content) if record.get("skill_content") else None
        trained_for = record.get("spec") or "another spec"
        lines.append(f"skill {skill_dir} was trained for `{op}` of {trained_for}, not for `{op}` of {checked.path} "
                     f"({why or 'skill hash ' + str(record['skill_hash'])})")
    if lines and not allow_mismatch:
        more = f" (and {len(lines) - 1} more)" if len(lines) > 1 else ""
        raise UserError(f"{lines[0]}{more}; pass --allow-mismatch to use it anyway, or train the skill for this spec")
    for line in lines:
        print(f"warning: {line}; its success may not carry over", file=sys.stderr)
    return lines


def load_skill_sets(spec: Path, checked: CheckedSpec, skills: Path | None, every_seed: bool,
                    with_paths: bool = False, allow_mismatch: bool = False) -> dict[Path, dict]:
    """{source: {operator: policy}}: the skill sets to chain, each checked against the spec before anything runs
    (with `with_paths`, {source: ({operator: skill folder}, {operator: policy})}).

    With --skills (or the shipped set named after the spec): its seed<N>/ sets (`every_seed`) or its default
    seed's; a skill trained for another MDP than the spec's operator is refused with the difference named (used
    with a warning with `allow_mismatch`). Without: the skills found by their skill hash in the library
    (`library_roots`: what `sicdsl train SPEC` wrote into runs/<spec name>/ first, then the shipped sets) when
    that run folder exists or no shipped set is named after the spec (any spec whose operators define the same
    skills: a spec that imports another and adds a task uses the other's skills), assembled per seed; else the
    shipped set named after the spec.
    """
    from sicdsl.learning.skillset import (
        DEFAULT_RUNS,
        PACKAGE_SKILLS,
        default_seed_dir,
        describe_root,
        find_skill_sets,
        load_skill_set,
        load_skills,
        read_manifest,
        seed_dirs,
        skill_record,
    )

    ops = list(checked.domain.operators)
    own_runs = (DEFAULT_RUNS / Path(spec).stem).is_dir()  # what `sicdsl train SPEC` trained comes first
    if skills is None and (own_runs or not (PACKAGE_SKILLS / Path(spec).stem).is_dir()):
        found = find_skill_sets(checked)
        first = next(iter(found.values()))[ops[0]].parent.parent  # the best-ranked set: its default seed, if complete
        default = (read_manifest(first / "manifest.json") or {}).get("default_seed")
        names = list(found) if every_seed else [default if default in found else next(iter(found))]
        origin = {op: sorted({describe_root(found[n][op].parent.parent) for n in names}) for op in ops}
        print(f"note: skills found by their skill hash ({', '.join(names)}): " +
              ", ".join(f"{op} from {' and '.join(where)}" for op, where in origin.items()), file=sys.stderr)
        for op in ops:
            record = skill_record(found[names[0]][op])
            shipped = record.get("shipped_for")
            if shipped and shipped.get("skill_hash") != record.get("skill_hash"):
                print(f"note: {op} was trained for a variant of its operator ({shipped.get('differs')}); it is "
                      f"shipped for {shipped.get('spec')}, with the success BENCHMARKS.md measured there", file=sys.stderr)
        shipped = all(describe_root(p.parent.parent).startswith("shipped ") for n in names for p in found[n].values())
        sets = {Path("shipped" if shipped else "found") / name: (found[name], load_skills(found[name], checked))
                for name in names}
        return sets if with_paths else {k: v[1] for k, v in sets.items()}
    root = resolve_skills(spec, skills)
    dirs = seed_dirs(root) if every_seed else [default_seed_dir(root)]
    for d in dirs:  # a shipped set named after the spec serves it too: an edited copy of blocks.sic is told
        check_skills_serve(checked, {op: d / op for op in ops}, allow_mismatch)
    sets = {d: ({op: d / op for op in ops}, load_skill_set(d, checked)) for d in dirs}
    return sets if with_paths else {k: v[1] for k, v in sets.items()}
