"""The `sicdsl` command line: a static table of subcommands and one mapping from errors to exit codes.

The command bodies live in `sicdsl/commands/`; they keep MuJoCo and torch imports inside the functions that
need them, so `sicdsl check` answers at once. Exit codes: 0 success, 1 a mistake in the input (a bad spec,
flag, name or file: one `error:` line, or the spec's diagnostics), 2 an internal error (a bug: one line, and a
traceback with SICDSL_DEBUG=1), 130 interrupted.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable

import tyro

from sicdsl.commands import evaluate, language, simulate, spectests, training
from sicdsl.diagnostics import SpecError
from sicdsl.errors import SicError, UserError

SUBCOMMANDS: dict[str, Callable[..., int]] = {
    "check": language.check,
    "compile": language.compile,
    "plan": language.plan,
    "fmt": language.fmt,
    "render": simulate.render,
    "run": simulate.run,
    "train": training.train,
    "handoff": training.handoff,
    "eval": evaluate.eval_,
    "test": spectests.test,
}

DESCRIPTION = ("sicdsl: declarative robot-skill domains. Check a spec, compile it to PDDL and MuJoCo, plan with Fast "
               "Downward, train one DDPG+HER skill per operator, chain them.")

# OSErrors whose message names the path and the cause: a file the user named that is missing or of the wrong kind
USER_OS_ERRORS = (FileNotFoundError, NotADirectoryError, IsADirectoryError, PermissionError)


def exit_code(e: BaseException) -> tuple[int, str]:
    """The exit code of a failure and what to print for it."""
    if isinstance(e, SpecError):
        return 1, e.render()
    if isinstance(e, (SicError, *USER_OS_ERRORS)):
        return 1, f"error: {e}"
    if isinstance(e, KeyboardInterrupt):
        return 130, "interrupted"
    return 2, f"internal error: {type(e).__name__}: {e} (set SICDSL_DEBUG=1 for a traceback)"


def main(argv: list[str] | None = None) -> int:
    # the CLI prints its own `warning:`/`error:` lines; the library's log records go to the runs' train.log only
    logging.getLogger("sicdsl").propagate = False
    try:
        rc = tyro.extras.subcommand_cli_from_dict(SUBCOMMANDS, args=argv, prog="sicdsl", description=DESCRIPTION)
    except BaseException as e:  # noqa: BLE001 - the one place that turns failures into an exit code
        if isinstance(e, SystemExit):
            raise
        code, text = exit_code(e)
        if code == 2 and os.environ.get("SICDSL_DEBUG"):
            raise
        print(text, file=sys.stderr)
        return code
    return int(rc or 0)


__all__ = ["SUBCOMMANDS", "UserError", "exit_code", "main"]

if __name__ == "__main__":
    sys.exit(main())
