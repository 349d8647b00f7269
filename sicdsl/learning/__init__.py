"""Learning layer: goal-conditioned DDPG + HER (``sicdsl.learning.ddpg_her``) and atomic checkpoints.

Importing this package is cheap; the torch-based names are loaded on first attribute access.
"""

from .checkpoint import CheckpointError

_LAZY = {"DDPGHERConfig", "Trainer", "Policy", "Normalizer", "HerReplayBuffer"}

__all__ = sorted(_LAZY | {"CheckpointError"})


def __getattr__(name):
    if name in _LAZY:
        from . import ddpg_her

        return getattr(ddpg_her, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
