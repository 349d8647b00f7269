"""The errors sicdsl reports to users, all under one root.

`SicError` is the root of every error sicdsl reports to a user (as opposed to
an internal error, which is a bug): a spec with mistakes (`diagnostics.SpecError`),
a mistake in a command's input (`UserError`), and failures with a cause the user
can act on (a missing checkpoint, an unsatisfiable sampler...). A caller that
catches `SicError` has caught everything that is the input's fault.
"""


class SicError(Exception):
    """The root of every error sicdsl reports to users: a failure with a cause the user can act on (a spec
    with mistakes, a bad flag, a missing checkpoint, an unsatisfiable sampler...)."""


class UserError(SicError):
    """A mistake in a command's input: a flag, a name, a path; printed as one line, exit 1."""


class UnknownNameError(UserError, KeyError):
    """A name (operator, task, skill) the spec does not define; a KeyError for code that looks names up."""

    def __str__(self) -> str:  # KeyError would print the message quoted
        return str(self.args[0]) if self.args else ""


class InvalidArgumentError(UserError, ValueError):
    """An argument out of its range or of the wrong kind; a ValueError for code that checks arguments."""


class Terminated(KeyboardInterrupt):
    """The command received SIGTERM (a batch scheduler's stop, `kill`): it stops as on Ctrl-C, exit status 143."""


__all__ = ["InvalidArgumentError", "SicError", "Terminated", "UnknownNameError", "UserError"]
