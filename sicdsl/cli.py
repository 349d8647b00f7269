"""The `sicdsl` command line: a static table of subcommands and one mapping from errors to exit codes.

The command bodies live in `sicdsl/commands/`; they keep MuJoCo and torch imports inside the functions that
need them, so `sicdsl check` answers at once. Exit codes: 0 success, 1 a mistake in the input (a bad spec,
flag, name or file: one `error:` line, or the spec's diagnostics), 2 an internal error (a bug: one line, and a
traceback with SICDSL_DEBUG=1), 130 interrupted.
"""

from __future__ import annotations

import errno
import functools
import io
import logging
import os
import re
import sys
from collections.abc import Callable

import tyro

from sicdsl.commands import evaluate, language, library, simulate, spectests, training
from sicdsl.diagnostics import SpecError
from sicdsl.errors import SicError, Terminated, UserError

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
    "skills": library.skills,
}

DESCRIPTION = ("sicdsl: declarative robot-skill domains. Check a spec, compile it to PDDL and MuJoCo, plan with Fast "
               "Downward, train one DDPG+HER skill per operator, chain them.")

# OSErrors whose message names the path and the cause: a file the user named that is missing or of the wrong kind
USER_OS_ERRORS = (FileNotFoundError, NotADirectoryError, IsADirectoryError, PermissionError, FileExistsError)
DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


def exit_code(e: BaseException) -> tuple[int, str]:
    """The exit code of a failure and what to print for it."""
    if isinstance(e, SpecError):
        return 1, e.render()
    if isinstance(e, (SicError, *USER_OS_ERRORS)):
        return 1, f"error: {e}"
    if isinstance(e, OSError) and e.errno in DISK_FULL:
        where = f" writing {e.filename}" if e.filename else ""
        return 1, f"error: no space left on the device{where}; make room and run the command again"
    if isinstance(e, Terminated):
        return 143, "stopped (SIGTERM)"
    if isinstance(e, KeyboardInterrupt):
        return 130, "interrupted"
    if isinstance(e, BrokenPipeError):  # the reader of our output went away (`sicdsl ... | head`)
        return 0, ""
    return 2, f"internal error: {type(e).__name__}: {e} (set SICDSL_DEBUG=1 for a traceback)"


def usage_error(box: str, argv: list[str]) -> str:
    """One `error:` line for what tyro reports in a box when the command line does not parse."""
    rows = [ln.strip().strip("│").strip() for ln in box.splitlines()]
    rows = [r for r in rows if r and not r.startswith(("╭", "╰")) and set(r) - set("─ ")]
    sub = next((a for a in argv if a in SUBCOMMANDS), None)
    see = f"see `sicdsl {sub} --help`" if sub else "see `sicdsl --help`"
    text = " ".join(rows)
    if m := re.search(r"Error parsing (\S+): invalid literal for (int|float)\(\)[^:]*: '([^']*)'", text):
        kind = "a whole number" if m.group(2) == "int" else "a number"
        return f"error: {m.group(1)} expects {kind}, not '{m.group(3)}' ({see})"
    if m := re.search(r"Error parsing (\S+): no type matching \{None\}\|(INT|FLOAT) could be instantiated from "
                      r"\['([^']*)'\]", text):  # an optional number
        kind = "a whole number" if m.group(2) == "INT" else "a number"
        return f"error: {m.group(1)} expects {kind}, not '{m.group(3)}' ({see})"
    if m := re.search(r"Error parsing (\S+): could not convert string to float: '([^']*)'", text):
        return f"error: {m.group(1)} expects a number, not '{m.group(2)}' ({see})"
    if m := re.search(r"nvalid choice '([^']*)' for argument '([^']*)'\. Expected one of \(([^)]*)\)", text):
        choices = ", ".join(c.strip().strip("'") for c in m.group(3).split(",") if c.strip())
        return f"error: {m.group(2)} must be one of {choices}, not '{m.group(1)}' ({see})"
    if m := re.search(r"Unrecognized options: (.*?)(?: ─| Available| For full|$)", text):
        what = m.group(1).strip()
        if sub is None:
            return f"error: unknown subcommand `{what}` (subcommands: {', '.join(SUBCOMMANDS)}; {see})"
        return f"error: unknown option {what} for `sicdsl {sub}` ({see})"
    if m := re.search(r"Missing from (sicdsl \w+): (\S+)", text):
        return f"error: `{m.group(1)}` needs {m.group(2)} ({see})"
    first = next((r for r in rows if ":" in r), rows[0] if rows else "the command line does not parse")
    return f"error: {first} ({see})"


def _restoring(command: Callable[..., int], stderr) -> Callable[..., int]:
    """`command`, which gets the real stderr back once the command line has parsed."""

    @functools.wraps(command)
    def run(*args, **kwargs):
        sys.stderr = stderr
        return command(*args, **kwargs)

    return run


def main(argv: list[str] | None = None) -> int:
    # the CLI prints its own `warning:`/`error:` lines; the library's log records go to the runs' train.log only
    logging.getLogger("sicdsl").propagate = False
    args = list(sys.argv[1:] if argv is None else argv)
    real_stderr, parse_errors = sys.stderr, io.StringIO()
    commands = {name: _restoring(f, real_stderr) for name, f in SUBCOMMANDS.items()}
    sys.stderr = parse_errors  # tyro reports a command line that does not parse in a box: turn it into one line
    try:
        rc = tyro.extras.subcommand_cli_from_dict(commands, args=args, prog="sicdsl", description=DESCRIPTION)
    except BaseException as e:  # noqa: BLE001 - the one place that turns failures into an exit code
        parsing = sys.stderr is parse_errors
        sys.stderr = real_stderr
        if isinstance(e, SystemExit):
            if parsing and e.code not in (0, None):
                print(usage_error(parse_errors.getvalue(), args), file=sys.stderr)
                return 1
            sys.stderr.write(parse_errors.getvalue())  # --help and the like: what tyro wrote, as it wrote it
            raise
        code, text = exit_code(e)
        if code == 2 and os.environ.get("SICDSL_DEBUG"):
            raise
        if isinstance(e, BrokenPipeError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing more to flush at exit
        else:
            print(text, file=sys.stderr)
        return code
    finally:
        sys.stderr = real_stderr
    return int(rc or 0)


__all__ = ["SUBCOMMANDS", "UserError", "exit_code", "main"]

if __name__ == "__main__":
    sys.exit(main())
