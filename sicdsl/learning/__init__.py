"""Learning layer: goal-conditioned DDPG + HER (``sicdsl.learning.ddpg_her``) and its run management:
checkpoint files, their schedule and signal handling (``checkpoint``), and the run directory's lock, logs,
progress rows and plots (``runlog``).

Importing this package is cheap; the torch-based names are loaded on first attribute access.
"""

from .checkpoint import CheckpointError
from .runlog import RunError

_LAZY = {"DDPGHERConfig", "Trainer", "Policy", "Normalizer", "HerReplayBuffer", "ReplaySamples", "HerIndices"}

__all__ = sorted(_LAZY | {"CheckpointError", "RunError"})


def __getattr__(name):
    if name in _LAZY:
        from . import ddpg_her

        return getattr(ddpg_her, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
