"""The `sicdsl` command line (tyro). Heavy libraries are imported inside the
subcommands that need them, so `sicdsl check` answers at once."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated

import tyro


class UserError(Exception):
    """An error the user can fix; printed as one line, exit code 1."""


def _load(spec: Path, quiet: bool = False):
    from sicdsl.diagnostics import render_all
    from sicdsl.language.checker import check_spec

    checked = check_spec(spec)
    if checked.warnings and not quiet:
        print(render_all(checked.warnings, checked.sources), file=sys.stderr)
    return checked


def _task(checked, task: str):
    from sicdsl.diagnostics import did_you_mean

    if task not in checked.domain.tasks:
        raise UserError(f"unknown task `{task}` in {checked.path}{did_you_mean(task, checked.domain.tasks)} "
                        f"(tasks: {', '.join(checked.domain.tasks)})")
    return task


def check(spec: Path, /, quiet: bool = False) -> int:
    """Parse and check a spec; print every error and warning with its location.

    Args:
        spec: The .sic file.
        quiet: Print only errors.
    """
    checked = _load(spec, quiet=quiet)
    d = checked.domain
    print(f"{spec}: ok: {len(d.types)} types, {len(d.predicates)} predicates, {len(d.operators)} operators, "
          f"{len(d.tasks)} tasks; {len(checked.warnings)} warnings")
    return 0


def compile(spec: Path, /, out: Path = Path("build"), mjcf: bool = True) -> int:  # noqa: A001 - the subcommand's name
    """Compile a spec: domain.pddl, one problem per task, and (with MuJoCo) one MJCF scene per task.

    Args:
        spec: The .sic file.
        out: Output directory.
        mjcf: Also write each task's MuJoCo scene (needs dm-control).
    """
    from compilers.pddl import write_all

    checked = _load(spec)
    written = write_all(checked.domain, out / "pddl")
    if mjcf:
        from compilers.dmc import write_scenes

        written += write_scenes(checked, out / "mjcf")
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
    from sicdsl.planning import plan_task

    checked = _load(spec, quiet=json_out)
    result = plan_task(checked.domain, _task(checked, task), mode="optimal" if optimal else "satisficing")
    if json_out:
        print(json.dumps(result.to_json()))
    else:
        for i, a in enumerate(result.plan, 1):
            print(f"{i:3d}. {a[0]}({', '.join(a[1:])})")
        print(f"{len(result.plan)} actions, {result.planner}, {result.seconds:.2f} s")
    return 0


def fmt(specs: tuple[Path, ...], /, check: bool = False, write: bool = False) -> int:
    """Print the spec(s) in the canonical layout, comments kept.

    Args:
        specs: One or more .sic files.
        check: Print nothing; exit 1 if a file is not in canonical layout.
        write: Rewrite the files in place.
    """
    from sicdsl.language.formatter import format_spec
    from sicdsl.language.parser import parse_file

    if not specs:
        raise UserError("fmt needs at least one .sic file")
    rc = 0
    for spec in specs:
        parsed = parse_file(spec)
        text = spec.read_text()
        out = format_spec(parsed, text)
        if check:
            if out != text:
                print(f"{spec}: not in canonical layout (run `sicdsl fmt --write {spec}`)", file=sys.stderr)
                rc = 1
        elif write:
            if out != text:
                spec.write_text(out)
                print(f"reformatted {spec}")
        else:
            sys.stdout.write(out)
    return rc


SUBCOMMANDS = {"check": check, "compile": compile, "plan": plan, "fmt": fmt}


def _extra_subcommands() -> None:
    """Subcommands that live in other modules (training, evaluation, rendering, spec tests)."""
    for name, target in (("train", "sicdsl.commands:train"), ("eval", "sicdsl.commands:eval_"),
                         ("run", "sicdsl.commands:run"), ("render", "sicdsl.commands:render"),
                         ("handoff", "sicdsl.commands:handoff"),
                         ("test", "sicdsl.commands:test")):
        mod, fn = target.split(":")
        try:
            module = __import__(mod, fromlist=[fn])
        except ModuleNotFoundError as e:
            if e.name != mod:
                raise
            continue
        if hasattr(module, fn):
            SUBCOMMANDS[name] = getattr(module, fn)


def main(argv: list[str] | None = None) -> int:
    from sicdsl.diagnostics import SpecError

    _extra_subcommands()
    try:
        rc = tyro.extras.subcommand_cli_from_dict(
            SUBCOMMANDS, args=argv, prog="sicdsl",
            description="sicdsl: declarative robot-skill domains. Check a spec, compile it to PDDL and MuJoCo, "
                        "plan with Fast Downward, train one DDPG+HER skill per operator, chain them.",
        )
    except SpecError as e:
        print(e.render(), file=sys.stderr)
        return 1
    except (UserError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - the one place that turns failures into one sentence
        from sicdsl.errors import SicError

        if isinstance(e, SicError):
            print(f"error: {e}", file=sys.stderr)
            return 1
        if os.environ.get("SICDSL_DEBUG"):
            raise
        print(f"internal error: {type(e).__name__}: {e} (set SICDSL_DEBUG=1 for a traceback)", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
