"""The language subcommands: check, compile, plan, fmt (no MuJoCo or torch unless a scene is written)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import tyro

from sicdsl.commands.common import load_checked, require_task
from sicdsl.errors import UserError


def check(spec: Path, /, quiet: bool = False) -> int:
    """Parse and check a spec; print every error and warning with its location.

    Args:
        spec: The .sic file.
        quiet: Print only errors.
    """
    checked = load_checked(spec, quiet=quiet)
    d = checked.domain
    counts = [(len(d.types), "type"), (len(d.predicates), "predicate"), (len(d.operators), "operator"),
              (len(d.tasks), "task")]
    n_warn = len(checked.warnings)
    print(f"{spec}: ok: " + ", ".join(f"{n} {what}{'s' * (n != 1)}" for n, what in counts) +
          f"; {n_warn} warning{'s' * (n_warn != 1)}")
    return 0


def compile(spec: Path, /, out: Path = Path("build"), mjcf: bool = True) -> int:  # noqa: A001 - the subcommand's name
    """Compile a spec: domain.pddl, one problem per task, and (with MuJoCo) one MJCF scene per task.

    Args:
        spec: The .sic file.
        out: Output directory.
        mjcf: Also write each task's MuJoCo scene (needs dm-control).
    """
    from compilers.pddl import write_all

    checked = load_checked(spec)
    written = write_all(checked.domain, out / "pddl")
    if mjcf:
        from compilers.dmc.scene import write_scenes

        written += write_scenes(checked.domain, out / "mjcf")
    for p in written:
        print(p)
    return 0


def plan(spec: Path, /, task: str, json_out: Annotated[bool, tyro.conf.arg(name="json")] = False,
         optimal: bool = False) -> int:
    """Plan a task with Fast Downward from its nominal initial state and print the plan.

    Args:
        spec: The .sic file.
        task: The task to plan.
        json_out: Print {"task", "plan", "planner", "seconds"} as JSON.
        optimal: Use an optimal search (A* with the blind heuristic) instead of LAMA's first plan.
    """
    from sicdsl.language.formulas import action_str
    from sicdsl.planning import plan_task

    checked = load_checked(spec, quiet=json_out)
    result = plan_task(checked.domain, require_task(checked, task), mode="optimal" if optimal else "satisficing")
    if json_out:
        print(json.dumps(result.to_json()))
    else:
        for i, a in enumerate(result.plan, 1):
            print(f"{i:3d}. {action_str(a)}")
        print(f"{len(result.plan)} actions, {result.planner}, {result.seconds:.2f} s")
    return 0


def fmt(specs: tuple[Path, ...], /, check: bool = False, write: bool = False) -> int:
    """Print the spec(s) in the canonical layout, comments kept.

    Args:
        specs: One or more .sic files.
        check: Exit 1 (naming each file) if a file is not in canonical layout; print nothing else.
        write: Rewrite the files in place.
    """
    from sicdsl.fileio import atomic_write
    from sicdsl.language.formatter import format_spec
    from sicdsl.language.parser import parse_text, read_source

    if not specs:
        raise UserError("fmt needs at least one .sic file")
    if check and write:
        raise UserError("--check and --write exclude each other: --check only reports, --write rewrites")
    rc = 0
    for spec in specs:
        text = read_source(spec)
        out = format_spec(parse_text(text, str(spec)), text)
        if check:
            if out != text:
                print(f"{spec}: not in canonical layout (run `sicdsl fmt --write {spec}`)", file=sys.stderr)
                rc = 1
        elif write:
            if out != text:
                data = out.encode("utf-8")
                atomic_write(spec, lambda f: f.write(data))  # a kill mid-write leaves the spec as it was
                print(f"reformatted {spec}")
        else:
            sys.stdout.write(out)
    return rc
