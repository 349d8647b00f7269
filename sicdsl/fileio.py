"""Atomic file writes, shared by checkpoints (sicdsl.learning) and hand-off pools (compilers.dmc).

A file is written to a temporary file in the destination directory, flushed, ``fsync``-ed and moved into
place with :func:`os.replace`, so a reader (or a run resumed after ``kill -9``) sees either the previous
complete file or the new complete file, never a partial one.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import tempfile
from typing import Any, Callable


def _fsync_dir(directory: pathlib.Path) -> None:
    # Make the rename itself durable.  Not supported everywhere (e.g. Windows).
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write: Callable[[Any], None]) -> pathlib.Path:
    """Call ``write(fileobj)`` on a temp file next to ``path``, then atomically replace ``path``.

    The file gets the permissions an ordinary new file would (``mkstemp`` makes it owner-only).
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)
    return path


__all__ = ["atomic_write"]
