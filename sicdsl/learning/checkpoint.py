"""Atomic checkpoint files for the learning layer.

Every file is written with :func:`sicdsl.fileio.atomic_write` (a temporary file,
``fsync``-ed and moved into place), so a reader (or a run resumed after ``kill -9``)
sees either the previous complete file or the new one, never a partial one.  Checkpoints are read back with
``torch.load(..., weights_only=True)``: they may hold only tensors and primitive
containers (dict, list, tuple, str, int, float, bool, None).
"""

from __future__ import annotations

import os
import pathlib
import zipfile
from typing import Any, Mapping

import numpy as np

from sicdsl.errors import SicError
from sicdsl.fileio import atomic_write

__all__ = [
    "CheckpointError",
    "METADATA_KEYS",
    "atomic_write",
    "save_torch",
    "load_torch",
    "save_arrays",
    "load_arrays",
    "check_metadata",
    "resume_keys",
]

#: Metadata fields that must agree between a checkpoint and the run resuming it.
METADATA_KEYS = ("spec_hash", "operator", "signature", "obs_dim", "goal_dim")


def resume_keys(saved: Mapping[str, Any], current: Mapping[str, Any], keys=METADATA_KEYS) -> tuple[str, ...]:
    """`keys`, with the skill hash standing in for the spec hash where both sides have one: a spec edit
    that leaves this skill's MDP alone does not stop its run from resuming (older checkpoints have none)."""
    if saved.get("skill_hash") is not None and current.get("skill_hash") is not None:
        return tuple("skill_hash" if k == "spec_hash" else k for k in keys)
    return tuple(keys)


class CheckpointError(SicError, RuntimeError):
    """A checkpoint cannot be used: it is corrupt, truncated or from another run."""


def save_torch(obj: Any, path: str | os.PathLike) -> pathlib.Path:
    """Atomically ``torch.save`` ``obj`` to ``path``."""
    import torch

    return atomic_write(path, lambda f: torch.save(obj, f))


def load_torch(path: str | os.PathLike) -> Any:
    """``torch.load(path, weights_only=True)``; any failure to read becomes :class:`CheckpointError`."""
    import torch

    path = pathlib.Path(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as exc:  # unpickling / zip errors of every kind
        raise CheckpointError(f"checkpoint {path} is corrupt or truncated: {type(exc).__name__}: {exc}") from exc


def save_arrays(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> pathlib.Path:
    """Atomically write ``arrays`` as an uncompressed ``.npz`` (fast for large replay buffers)."""
    return atomic_write(path, lambda f: np.savez(f, **arrays))


def load_arrays(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read every array of an ``.npz`` file; failure to read becomes :class:`CheckpointError`."""
    path = pathlib.Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise CheckpointError(f"checkpoint {path} is corrupt or truncated: {type(exc).__name__}: {exc}") from exc


def check_metadata(
    saved: Mapping[str, Any], current: Mapping[str, Any], path: str | os.PathLike, keys=METADATA_KEYS
) -> None:
    """Raise :class:`CheckpointError` naming the first of ``keys`` whose values differ.

    A key absent from one side counts as ``None``, so it differs from any present value.
    """
    for key in keys:
        old, new = saved.get(key), current.get(key)
        if _normalise(old) != _normalise(new):
            raise CheckpointError(
                f"checkpoint {path} does not match this run: field {key!r} is {old!r} in the checkpoint "
                f"but {new!r} now (delete the checkpoint or run without resume to start fresh)"
            )


def _normalise(value: Any) -> Any:
    # Tuples and lists compare equal (a tuple saved by torch may come back as a tuple, JSON gives lists).
    if isinstance(value, (list, tuple)):
        return [_normalise(v) for v in value]
    if isinstance(value, dict):
        return {k: _normalise(v) for k, v in value.items()}
    return value
