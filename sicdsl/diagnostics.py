"""Diagnostics: `path:line:col: error: message`, the source line and a caret."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from sicdsl.errors import SicError
from sicdsl.ir import NOSPAN, Span

Severity = Literal["error", "warning", "note"]

# The widest source line a diagnostic echoes: a longer line is cut to this many columns around the caret,
# with `...` marking what was cut, so one huge line cannot flood the terminal.
MAX_SHOWN_WIDTH = 120
ELLIPSIS = "..."


@dataclass
class Diagnostic:
    """One finding about a spec: severity, message, where (a span) and notes, rendered compiler-style."""

    severity: Severity
    message: str
    span: Span = NOSPAN
    notes: list[str] = field(default_factory=list)

    def render(self, sources: dict[str, str] | None = None) -> str:
        """`path:line:col: severity: message`, the source line and a caret under the span, then the notes."""
        s = self.span
        loc = f"{s.path}:{s.line}:{s.col}" if s.line else s.path
        out = [f"{loc}: {self.severity}: {self.message}"]
        text = _source_of(s.path, sources)
        if s.line and text is not None:
            lines = text.splitlines()
            if 0 < s.line <= len(lines):
                width = 1
                if s.end_line == s.line and s.end_col > s.col:
                    width = s.end_col - s.col
                src, col, width = _window(lines[s.line - 1], s.col, width)
                out.append(f"    {src}")
                out.append("    " + " " * (col - 1) + "^" + "~" * (width - 1))
        out.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(out)


def _window(line: str, col: int, width: int) -> tuple[str, int, int]:
    """`line` cut to at most MAX_SHOWN_WIDTH columns around column `col`, with the caret's new column and
    width (clipped to what is shown)."""
    if len(line) <= MAX_SHOWN_WIDTH:
        return line, col, width
    room = MAX_SHOWN_WIDTH - 2 * len(ELLIPSIS)
    start = max(0, min(col - 1 - room // 3, len(line) - room))  # the caret a third of the way in
    shown = line[start:start + room]
    prefix = ELLIPSIS if start > 0 else ""
    suffix = ELLIPSIS if start + room < len(line) else ""
    new_col = col - start + len(prefix)
    return prefix + shown + suffix, new_col, max(1, min(width, len(shown) - (col - 1 - start)))


def _source_of(path: str, sources: dict[str, str] | None) -> str | None:
    """The text of `path` for echoing a line: from `sources`, else read from disk; None if it cannot be read
    as UTF-8 (a diagnostic about such a file is then shown without its line)."""
    if sources and path in sources:
        return sources[path]
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None


class SpecError(SicError):
    """Raised when a spec has errors; carries every diagnostic found (rendered by `render()`)."""

    def __init__(self, diagnostics: list[Diagnostic], sources: dict[str, str] | None = None):
        self.diagnostics = diagnostics
        self.sources = sources or {}
        errors = [d for d in diagnostics if d.severity == "error"]
        first = errors[0] if errors else diagnostics[0]
        super().__init__(first.render(self.sources).splitlines()[0])

    def render(self) -> str:
        return render_all(self.diagnostics, self.sources)

    @property
    def errors(self) -> list[Diagnostic]:
        return [d for d in self.diagnostics if d.severity == "error"]


def render_all(diagnostics: list[Diagnostic], sources: dict[str, str] | None = None) -> str:
    """Every diagnostic in file and line order, then `N errors, M warnings generated.`"""
    ordered = sorted(diagnostics, key=lambda d: (d.span.path, d.span.line, d.span.col))
    body = "\n".join(d.render(sources) for d in ordered)
    n_err = sum(d.severity == "error" for d in diagnostics)
    n_warn = sum(d.severity == "warning" for d in diagnostics)
    parts = []
    if n_err:
        parts.append(f"{n_err} error{'s' * (n_err != 1)}")
    if n_warn:
        parts.append(f"{n_warn} warning{'s' * (n_warn != 1)}")
    return body + ("\n" + ", ".join(parts) + " generated." if parts else "")


def did_you_mean(name: str, candidates: list[str] | set[str] | tuple[str, ...]) -> str:
    """' (did you mean `x`?)' for the closest candidate, or ''."""
    import difflib

    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f"; did you mean `{close[0]}`?" if close else ""
