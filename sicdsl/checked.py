"""`CheckedSpec`: a resolved domain the checker accepted, as every later stage receives it.

It lives in the IR layer, not in the checker, because the compilers, the planner,
the runtime and the learners take a `CheckedSpec` (its domain, settings and hash)
without needing the language layer that produced it. `spec_hash()` keys shipped
skills and training runs, so it depends on the domain's structure only.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

from sicdsl import ir
from sicdsl.diagnostics import Diagnostic


@dataclass
class CheckedSpec:
    """A domain that passed the checker, with its warnings and source texts."""

    domain: ir.Domain
    warnings: list[Diagnostic] = field(default_factory=list)
    sources: dict[str, str] = field(default_factory=dict)

    @property
    def path(self) -> str:
        """The path of the spec's main file."""
        return self.domain.path

    def spec_hash(self) -> str:
        """Hash of the resolved domain's structure (spans, comments and file paths excluded:
        the same spec checked from another directory or copied elsewhere hashes the same)."""
        s = ir.structure(self.domain)
        s.pop("path", None)
        s.pop("files", None)
        h = hashlib.sha256(repr(s).encode())
        return h.hexdigest()[:16]

    def setting(self, name: str, default: float) -> float:
        """The value of setting `name` (the checker made sure it is a constant), or `default` if unset."""
        p = self.domain.settings.get(name)
        return default if p is None else float(ir.const_value(p.value))


__all__ = ["CheckedSpec"]
