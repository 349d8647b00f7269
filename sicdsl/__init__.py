"""sicdsl: declarative domain specifications for robot skill learning and chaining.

`import sicdsl` stays light; MuJoCo and torch load only when an environment,
a trainer or an executor is asked for.
"""

import logging

__version__ = "0.1.0"

logging.getLogger("sicdsl").addHandler(logging.NullHandler())  # a library logs; its application shows the records


def make_env(spec, skill=None, task=None, seed=None, **kwargs):
    """A Gymnasium env for an operator's skill or a task of `spec` (see sicdsl.runtime.env)."""
    from sicdsl.runtime.env import make_env as _make_env

    return _make_env(spec, skill=skill, task=task, seed=seed, **kwargs)


def make_dm_env(spec, skill=None, task=None, seed=None, **kwargs):
    """A dm-control `control.Environment` for an operator's skill or a task of `spec` (see sicdsl.runtime.dmc)."""
    from sicdsl.runtime.dmc import make_dm_env as _make_dm_env

    return _make_dm_env(spec, skill=skill, task=task, seed=seed, **kwargs)


def check(spec):
    """Parse and check a spec; returns a CheckedSpec or raises SpecError."""
    from sicdsl.language.checker import check_spec

    return check_spec(spec)
