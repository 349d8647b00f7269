"""Every spec under tests/malformed/ is wrong on purpose and says what the checker must report.

Each file starts with one or more comment lines

    # expect: LINE:COL: SEVERITY: MESSAGE-SUBSTRING
    # expect: OTHER_FILE.sic:LINE:COL: SEVERITY: MESSAGE-SUBSTRING

(the second form for a diagnostic located in another file, e.g. an import cycle).
The test runs `check_spec` and asserts that every expected diagnostic is there,
that the file reports no error it does not expect (no spurious or duplicate
errors), and that all diagnostics render with their source line and caret.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from sicdsl.diagnostics import Diagnostic, SpecError, render_all
from sicdsl.language.checker import check_spec

HERE = Path(__file__).parent
MALFORMED = sorted((HERE / "malformed").glob("*.sic"))
EXPECT = re.compile(r"^# expect: (?:(?P<file>[\w.-]+\.sic):)?(?P<line>\d+):(?P<col>\d+): (?P<sev>error|warning): (?P<msg>.+?)\s*$")


def expectations(path: Path) -> list[tuple[str, int, int, str, str]]:
    out = []
    for line in path.read_text().splitlines():
        if not line.startswith("# expect:"):
            break
        m = EXPECT.match(line)
        assert m, f"{path.name}: malformed expect line: {line!r}"
        file = m["file"] or path.name
        out.append((file, int(m["line"]), int(m["col"]), m["sev"], m["msg"]))
    return out


def diagnostics_of(path: Path) -> tuple[list[Diagnostic], dict[str, str]]:
    try:
        checked = check_spec(path)
    except SpecError as e:
        return e.diagnostics, e.sources
    return checked.warnings, checked.sources


def test_there_are_at_least_40_malformed_specs():
    assert len(MALFORMED) >= 40
    assert all(expectations(p) for p in MALFORMED), [p.name for p in MALFORMED if not expectations(p)]


def test_one_file_reports_three_or_more_errors_in_different_items():
    many = HERE / "malformed" / "many_errors.sic"
    with pytest.raises(SpecError) as e:
        check_spec(many)
    lines = {d.span.line for d in e.value.errors}
    assert len(e.value.errors) >= 5 and len(lines) >= 4  # settings, predicate, operator, task


@pytest.mark.parametrize("path", MALFORMED, ids=[p.stem for p in MALFORMED])
def test_malformed_spec_reports_expected_diagnostics(path: Path):
    expected = expectations(path)
    diags, sources = diagnostics_of(path)
    if any(sev == "error" for *_, sev, _ in expected):
        assert any(d.severity == "error" for d in diags), f"{path.name} was accepted"

    def matches(d: Diagnostic, exp) -> bool:
        file, line, col, sev, msg = exp
        return (Path(d.span.path).name == file and d.span.line == line and d.span.col == col
                and d.severity == sev and msg in d.message)

    rendered = render_all(diags, sources)
    for exp in expected:
        assert any(matches(d, exp) for d in diags), f"{path.name}: missing {exp}; got:\n{rendered}"
    unexpected = [d for d in diags if d.severity == "error" and not any(matches(d, e) for e in expected)]
    assert not unexpected, f"{path.name}: errors nobody expected:\n{render_all(unexpected, sources)}"
    errors = [d for d in diags if d.severity == "error"]
    assert len(errors) == sum(sev == "error" for *_, sev, _ in expected), f"{path.name}: duplicate errors:\n{rendered}"

    # rendering: `path:line:col: severity: message`, the source line, a caret under the column
    for d in diags:
        text = d.render(sources)
        head, *rest = text.splitlines()
        assert head.startswith(f"{d.span.path}:{d.span.line}:{d.span.col}: {d.severity}: ")
        if d.span.line:
            src = Path(d.span.path).read_text().splitlines()[d.span.line - 1]
            assert rest[0] == "    " + src
            assert rest[1].index("^") == 4 + d.span.col - 1
    assert rendered.rstrip().endswith("generated.")


def test_syntax_errors_name_the_file_and_point_at_the_token():
    diags, sources = diagnostics_of(HERE / "malformed" / "syntax_bad_token.sic")
    (d,) = diags
    assert d.render(sources).splitlines()[0].endswith("4:27: error: unexpected character `$`")


def test_unknown_unit_gets_a_note():
    diags, _ = diagnostics_of(HERE / "malformed" / "syntax_bad_unit.sic")
    (d,) = diags
    assert any("`inch` after a number is not a unit" in n for n in d.notes)


def test_blocks_table1_warns_about_mutex_effects_and_the_dead_end():
    """The literal Table I: the checker names what blocks.sic adds and why."""
    checked = check_spec(HERE.parent / "specs" / "blocks_table1.sic")
    msgs = [d.message for d in checked.warnings]
    assert all(d.severity == "warning" for d in checked.warnings)

    def has(*parts: str) -> bool:
        return any(all(p in m for p in parts) for m in msgs)

    assert has("`Reach` adds `close_to(g, o)` but does not delete `away_from(g, o)`", "exclude each other")
    assert has("`LiftUp` adds `grasped(g, o)` but does not delete `released(g)`")
    assert has("`StackOn` adds `released(g)` but does not delete `grasped(g, o)`")
    assert has("`Reach` requires `away_from(g, o)`, which no operator makes true", "dead end")
    assert len(checked.warnings) == 4
    notes = [n for d in checked.warnings for n in d.notes]
    assert "add `not away_from(g, o)` to the effects of `Reach`" in notes
    # the warnings point into blocks_table1.sic itself, at the effect (or precondition) concerned
    for d in checked.warnings:
        assert Path(d.span.path).name == "blocks_table1.sic" and d.span.line > 0
