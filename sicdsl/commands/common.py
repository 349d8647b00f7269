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


def warn_about_other_specs_skills(checked: CheckedSpec, directory: Path, policies: dict) -> list[str]:
    """One warning line per skill of `directory` whose recorded skill hash is not this spec's for its operator:
    a skill trained for another MDP (another spec's operator, another cube) that the dimensions let through."""
    from sicdsl.learning.skillset import read_manifest, skill_hash

    lines = []
    for op, policy in policies.items():
        recorded = policy.metadata.get("skill_hash")
        if recorded is None:
            continue
        here = skill_hash(checked, op)
        if recorded != here:
            trained_for = (read_manifest(directory / op / "manifest.json") or {}).get("spec") or "another spec"
            lines.append(f"warning: skill {directory / op} was trained for `{op}` of {trained_for} (skill hash {recorded}), "
                         f"not for `{op}` of {checked.path} (skill hash {here}); its success may not carry over")
    for line in lines:
        print(line, file=sys.stderr)
    return lines


def load_skill_sets(spec: Path, checked: CheckedSpec, skills: Path | None, every_seed: bool) -> dict[Path, dict]:
    """{directory: {operator: policy}}: every seed<N>/ set under --skills (or the spec's shipped skills) with
    `every_seed`, else only the default seed's set; each checked against the spec before anything runs, and a
    set given with --skills warned about where its skills were trained for another spec's operator."""
    from sicdsl.learning.skillset import default_seed_dir, load_skill_set, seed_dirs

    root = resolve_skills(spec, skills)
    dirs = seed_dirs(root) if every_seed else [default_seed_dir(root)]
    sets = {d: load_skill_set(d, checked) for d in dirs}
    if skills is not None:  # the spec's own shipped skills are vouched for by its tests
        for d, policies in sets.items():
            warn_about_other_specs_skills(checked, d, policies)
    return sets
