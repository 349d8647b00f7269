"""Deprecated aliases: names that moved keep working from their old place for one release, with a warning.

A module whose names moved declares them with `moved(__name__, {"old_name": "new.module"})` as its module
`__getattr__`; a name that was renamed as it moved is written `"new.module:NewName"`. The new module is
imported only when an old name is used, so the alias adds no import edge against the order of the layers at
load time. This module is the one place that imports by name at run time; the import-order test names it as
the exception.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable
from typing import Any

REMOVED_IN = "0.3"


def resolve(module: str, name: str, old: str, stacklevel: int = 3) -> Any:
    """`module.name`, warning that `old` is deprecated in favour of it."""
    warnings.warn(f"{old} is deprecated and goes in sicdsl {REMOVED_IN}; use {module}.{name}", DeprecationWarning,
                  stacklevel=stacklevel)
    return getattr(importlib.import_module(module), name)


def target(old_name: str, where: str) -> tuple[str, str]:
    """(module, name) of a `moved` entry: `where` is "module" (the name is kept) or "module:NewName"."""
    module, sep, new = where.partition(":")
    if not module or (sep and not new.isidentifier()) or ":" in new:
        raise ValueError(f"bad target {where!r} for moved name {old_name!r}: write 'module' or 'module:NewName'")
    return module, new or old_name


def moved(old_module: str, names: dict[str, str]) -> Callable[[str], Any]:
    """A module `__getattr__` that serves `names` (old name -> "module" or "module:NewName") with a warning.

    The returned function's `moved` attribute is `names` as given; `target(old, where)` reads an entry.
    """
    targets = {old: target(old, where) for old, where in names.items()}  # a bad entry fails at import

    def __getattr__(name: str) -> Any:
        if name in targets:
            module, new = targets[name]
            return resolve(module, new, f"{old_module}.{name}")
        raise AttributeError(f"module {old_module!r} has no attribute {name!r}")

    __getattr__.moved = dict(names)  # type: ignore[attr-defined]
    return __getattr__


__all__ = ["REMOVED_IN", "moved", "resolve", "target"]
