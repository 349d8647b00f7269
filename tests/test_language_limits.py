"""Bad input to the language layer is a diagnostic, never a traceback.

A spec file that is not UTF-8, or too large, is one line naming the file. An expression or
formula nested past `MAX_DEPTH` levels, or longer than `MAX_TERMS` terms, is a diagnostic
where the limit is crossed; inputs just under the limits parse, check, format and hash with
a wide margin below Python's recursion limit (the passes over the IR recurse along an
expression, and pydantic serialises at most about 250 nested models). A diagnostic echoes
at most `MAX_SHOWN_WIDTH` columns of its source line, around the caret. An empty spec checks
with a warning.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from sicdsl import ir
from sicdsl.checked import CheckedSpec
from sicdsl.diagnostics import MAX_SHOWN_WIDTH, Diagnostic, SpecError
from sicdsl.language import parser as P
from sicdsl.language.checker import check_spec
from sicdsl.language.formatter import format_spec
from sicdsl.language.parser import MAX_DEPTH, MAX_TERMS, parse_file, parse_text, read_source

SICDSL = Path(sys.executable).with_name("sicdsl")

# The passes over the IR must fit in this many Python frames for any input under the limits (they use about
# 300 at worst); Python's default recursion limit is 1000, and callers (the CLI, pytest, the spec-test plugin)
# need room of their own.
FRAME_BUDGET = 450

SPEC = """type cube {{ half_size = 2 cm }}
predicate p(o: cube) := {expr}
predicate q(g: gripper, o: cube) := distance(g.pos, o.pos) <= 5 cm
operator Op(g: gripper, o: cube) {{
  pre: {formula}
  eff: q(g, o), p(o)
}}
task T {{
  training
  objects {{ grip: gripper  a: cube }}
  init {{
    place a on table within (0 +- 10 cm, 0 +- 10 cm)
    place grip within (0 +- 1 cm, 0 +- 1 cm, 20 cm +- 1 cm)
  }}
  goal: q(grip, a), p(a)
}}
"""
EXPR_LINE, FORMULA_LINE = 2, 5


def spec(expr: str = "o.mass >= 1", formula: str = "q(g, o)") -> str:
    return SPEC.format(expr=expr, formula=formula)


def chain(item: str, op: str, n: int) -> str:
    return f" {op} ".join([item] * n)


@contextlib.contextmanager
def frame_budget(frames: int) -> Iterator[None]:
    """Python's recursion limit set to `frames` frames above the caller's."""
    depth, f = 0, sys._getframe()
    while f is not None:
        depth, f = depth + 1, f.f_back
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(depth + frames)
    try:
        yield
    finally:
        sys.setrecursionlimit(old)


def only_error(text: str, path: str = "t.sic") -> Diagnostic:
    with pytest.raises(SpecError) as e:
        parse_text(text, path)
    (d,) = e.value.diagnostics
    assert d.severity == "error"
    return d


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(SICDSL), *args], capture_output=True, text=True, cwd=cwd, timeout=300)


# ---- files that are not UTF-8, too large, not files ---------------------------------------------------


@pytest.fixture
def latin1(tmp_path: Path) -> Path:
    p = tmp_path / "bad.sic"
    p.write_bytes("type cube { half_size = 2 cm }\n# café\n".encode("latin-1"))
    return p


def test_a_spec_that_is_not_utf8_is_one_diagnostic_naming_the_file_and_the_byte(latin1: Path):
    with pytest.raises(SpecError) as e:
        check_spec(latin1)
    (d,) = e.value.diagnostics
    assert (d.span.path, d.span.line, d.span.col) == (str(latin1), 2, 6)
    assert "not UTF-8" in d.message and "byte 0xe9 at byte offset 36" in d.message
    assert e.value.render().splitlines() == [
        f"{latin1}:2:6: error: spec file is not UTF-8: byte 0xe9 at byte offset 36 cannot be decoded; "
        "save the file as UTF-8", "1 error generated."]
    with pytest.raises(SpecError):
        read_source(latin1)
    with pytest.raises(SpecError):
        parse_file(latin1)


def test_rendering_a_diagnostic_about_an_unreadable_file_reads_nothing_it_cannot(latin1: Path):
    d = Diagnostic("error", "something", ir.Span(path=str(latin1), line=2, col=1, end_line=2, end_col=2))
    assert d.render() == f"{latin1}:2:1: error: something"  # no source line, no crash


def test_importing_a_spec_that_is_not_utf8_points_at_that_file(latin1: Path):
    main = latin1.with_name("main.sic")
    main.write_text('import "bad.sic"\n')
    with pytest.raises(SpecError) as e:
        check_spec(main)
    assert [Path(d.span.path).name for d in e.value.errors] == ["bad.sic"]


@pytest.mark.parametrize("command", [["check"], ["fmt", "--check"], ["fmt"]])
def test_the_cli_reports_a_non_utf8_spec_in_one_line_and_exits_1(latin1: Path, command: list[str]):
    r = run_cli(*command, latin1.name, cwd=latin1.parent)
    assert r.returncode == 1, r.stderr
    assert r.stderr.splitlines()[0].startswith("bad.sic:2:6: error: spec file is not UTF-8: byte 0xe9 at byte offset 36")
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr


def test_read_source_drops_a_byte_order_mark_and_names_missing_files_and_directories(tmp_path: Path):
    p = tmp_path / "bom.sic"
    p.write_bytes(b"\xef\xbb\xbftype cube { half_size = 2 cm }\n")
    assert read_source(p) == "type cube { half_size = 2 cm }\n"
    for path, message in ((tmp_path / "nope.sic", "no such spec file"), (tmp_path, "is a directory")):
        with pytest.raises(SpecError) as e:
            read_source(path)
        assert message in e.value.diagnostics[0].message


def test_a_spec_file_over_1_mb_is_refused_before_it_is_read(tmp_path: Path):
    p = tmp_path / "huge.sic"
    p.write_bytes(b"# " + b"x" * P.MAX_FILE_BYTES + b"\n")
    with pytest.raises(SpecError) as e:
        check_spec(p)
    (d,) = e.value.diagnostics
    assert d.span.path == str(p) and f"{P.MAX_FILE_BYTES + 3} bytes; the limit is {P.MAX_FILE_BYTES}" in d.message
    assert only_error("#" * (P.MAX_FILE_BYTES + 1)).message.startswith("spec is too large")


def test_the_size_limit_counts_utf8_bytes_and_lets_the_limit_itself_through(tmp_path: Path, monkeypatch):
    monkeypatch.setattr(P, "MAX_FILE_BYTES", 100)
    p = tmp_path / "s.sic"
    p.write_text("#" * 99 + "\n")  # 100 bytes
    assert parse_file(p).items == []
    p.write_text("é" * 50 + "\n")  # 51 characters, 101 bytes
    with pytest.raises(SpecError):
        read_source(p)
    with pytest.raises(SpecError):
        parse_text("# " + "é" * 49 + "\n")


# ---- nesting and length of expressions and formulas --------------------------------------------------

# `not`s around `o.mass >= 1`: each `not`, the comparison, `.mass` and `o` are a level.
NOT_OK = MAX_DEPTH - 3


@pytest.mark.parametrize("text, line, message", [
    (spec("not " * 500 + "o.mass >= 1"), EXPR_LINE, "this expression nests more than 100 levels deep"),
    (spec("o.mass >= " + "- " * 500 + "1 kg"), EXPR_LINE, "this expression nests more than 100 levels deep"),
    (spec("o.mass >= " + "-" * 500 + "1 kg"), EXPR_LINE, "this expression nests more than 100 levels deep"),
    (spec("abs(" * 500 + "o.mass" + ")" * 500 + " >= 1"), EXPR_LINE, "this expression nests more than 100 levels"),
    (spec("-abs(" * 250 + "o.mass" + ")" * 250 + " >= 1"), EXPR_LINE, "this expression nests more than 100"),
    (spec(formula="not " * 500 + "q(g, o)"), FORMULA_LINE, "this formula nests more than 100 levels deep"),
    (spec(formula="".join(f"exists c{i}: cube. " for i in range(500)) + "q(g, o)"), FORMULA_LINE,
     "this formula nests more than 100 levels deep"),
    (spec(chain("o.mass", "+", 500) + " >= 1"), EXPR_LINE, "this expression has 501 terms (numbers and names)"),
    (spec(chain("o.mass", "*", 250) + " - " + chain("o.mass", "/", 250) + " >= 1"), EXPR_LINE,
     "this expression has 501 terms"),
    (spec(chain("o.mass >= 1", "and", 500)), EXPR_LINE, "this expression has 1000 terms"),
    (spec(chain("o.mass >= 1", "or", 500)), EXPR_LINE, "this expression has 1000 terms"),
    (spec(formula=chain("q(g, o)", "and", 500)), FORMULA_LINE, "this formula has 500 terms (atoms); the limit is 100"),
    (spec(formula=chain("q(g, o)", "or", 500)), FORMULA_LINE, "this formula has 500 terms (atoms)"),
    (spec(formula=chain("q(g, o)", "->", 500)), FORMULA_LINE, "this formula has 500 terms (atoms)"),
])
def test_past_a_limit_is_one_diagnostic_on_the_expressions_line(text: str, line: int, message: str, tmp_path: Path):
    d = only_error(text)
    assert d.span.line == line and message in d.message and d.notes
    p = tmp_path / "limit.sic"
    p.write_text(text)
    with pytest.raises(SpecError) as e:
        check_spec(p)
    assert [x.message for x in e.value.diagnostics] == [d.message]
    r = run_cli("check", "limit.sic", cwd=tmp_path) if message.endswith("deep") else None
    if r is not None:
        assert r.returncode == 1 and r.stderr.startswith(f"limit.sic:{line}:") and "Traceback" not in r.stderr


def test_a_long_run_of_one_operator_is_reported_at_its_start_a_deep_one_where_it_crosses_the_limit():
    start = SPEC.splitlines()[1].index("{expr}") + 1
    assert only_error(spec(chain("o.mass", "+", 500) + " >= 1")).span.col == start
    deep = only_error(spec("not " * 500 + "o.mass >= 1"))
    assert deep.span.col == start + 4 * MAX_DEPTH  # the 101st `not`


def test_exactly_at_the_limits_is_accepted_one_past_is_not():
    parse_text(spec("not " * NOT_OK + "o.mass >= 1"))
    assert "nests more than" in only_error(spec("not " * (NOT_OK + 1) + "o.mass >= 1")).message
    parse_text(spec(chain("o.mass", "+", MAX_TERMS - 1) + " >= 1"))  # and the constant: MAX_TERMS terms
    assert "has 101 terms" in only_error(spec(chain("o.mass", "+", MAX_TERMS) + " >= 1")).message
    parse_text(spec(formula=chain("q(g, o)", "and", MAX_TERMS)))
    assert "has 101 terms" in only_error(spec(formula=chain("q(g, o)", "and", MAX_TERMS + 1))).message
    parse_text(spec("(" * 2000 + "o.mass" + ")" * 2000 + " >= 1"))  # parentheses alone nest nothing


def test_every_expression_is_measured_and_reported_on_its_own():
    text = spec("not " * 200 + "o.mass >= 1", formula=chain("q(g, o)", "and", 300))
    with pytest.raises(SpecError) as e:
        parse_text(text, "t.sic")
    assert sorted((d.span.line, d.message.split(" ")[2]) for d in e.value.diagnostics) == [
        (EXPR_LINE, "nests"), (FORMULA_LINE, "has")]


# The largest inputs the limits let through, in each shape that makes the IR deep: nesting around a run of one
# operator as long as the term limit allows (a run is one level but as many IR nodes as it has operators).
UNDER_LIMITS = {
    "abs around a sum": spec("abs(" * (MAX_DEPTH - 4) + chain("o.mass", "+", MAX_TERMS - 1) + ")" * (MAX_DEPTH - 4)
                             + " >= 1"),
    "max around a sum": spec("max(" * (MAX_DEPTH - 4) + chain("o.mass", "+", MAX_TERMS - MAX_DEPTH + 3)
                             + ", 1)" * (MAX_DEPTH - 4) + " >= 1"),
    "minus around a sum": spec("- " * (MAX_DEPTH - 4) + "(" + chain("o.mass", "+", MAX_TERMS - 1) + ") >= 1"),
    "not around an and": spec("not " * (MAX_DEPTH - 4) + "(" + chain("o.mass >= 1", "and", MAX_TERMS // 2) + ")"),
    "alternating operators": spec("(" * (MAX_TERMS - 3) + "o.mass"
                                  + "".join(f" {'+*'[i % 2]} o.mass)" for i in range(MAX_TERMS - 3)) + " >= 1"),
    "not around a conjunction": spec(formula="not " * (MAX_DEPTH - 2) + "(" + chain("q(g, o)", "and", MAX_TERMS) + ")"),
    "quantifiers around a conjunction": spec(formula="".join(f"exists c{i}: cube. " for i in range(MAX_DEPTH - 2))
                                         + "(" + chain("q(g, o)", "and", MAX_TERMS) + ")"),
    "implications": spec(formula=chain("q(g, o)", "->", MAX_TERMS)),
}


@pytest.mark.parametrize("name", sorted(UNDER_LIMITS))
def test_just_under_the_limits_parse_check_format_and_hash_with_room_to_spare(name: str, tmp_path: Path):
    text = UNDER_LIMITS[name]
    p = tmp_path / "under.sic"
    p.write_text(text)
    with frame_budget(FRAME_BUDGET):
        parsed = parse_text(text, str(p))
        checked: CheckedSpec = check_spec(p)
        checked.spec_hash()
        formatted = format_spec(parsed, text)
        again = parse_text(formatted, str(p))
        assert [ir.structure(it) for it in again.items] == [ir.structure(it) for it in parsed.items]
        assert format_spec(again, formatted) == formatted


def test_the_shapes_under_the_limits_are_at_the_limits():
    """Each shape above is as large as the limits allow: one more level or term is refused."""
    assert "nests" in only_error(spec("abs(" * (MAX_DEPTH - 3) + chain("o.mass", "+", MAX_TERMS - 1)
                                      + ")" * (MAX_DEPTH - 3) + " >= 1")).message
    assert "terms" in only_error(spec("abs(" * (MAX_DEPTH - 4) + chain("o.mass", "+", MAX_TERMS)
                                      + ")" * (MAX_DEPTH - 4) + " >= 1")).message
    assert "nests" in only_error(spec(formula="not " * (MAX_DEPTH - 1) + "(" + chain("q(g, o)", "and", MAX_TERMS)
                                      + ")")).message


# ---- the echoed source line ------------------------------------------------------------------------------


@pytest.mark.parametrize("col, cut_left, cut_right", [
    (1, False, True), (3, False, True), (500, True, True), (1000, True, False), (1001, True, False)])
def test_a_long_source_line_is_echoed_around_the_caret(col: int, cut_left: bool, cut_right: bool):
    line = "".join(chr(ord("a") + i % 26) for i in range(1000))
    d = Diagnostic("error", "msg", ir.Span(path="x.sic", line=1, col=col, end_line=1, end_col=col + 5))
    head, shown, caret = d.render({"x.sic": line + "\n"}).splitlines()
    assert head == f"x.sic:1:{col}: error: msg"
    assert len(shown) <= 4 + MAX_SHOWN_WIDTH and len(caret) <= 4 + MAX_SHOWN_WIDTH + 1
    i = caret.index("^")
    if col <= len(line):
        assert shown[i] == line[col - 1]  # the caret is under the same character
    assert shown.startswith("    ...") == cut_left and shown.endswith("...") == cut_right


def test_a_short_source_line_is_echoed_whole():
    d = Diagnostic("error", "msg", ir.Span(path="x.sic", line=1, col=5, end_line=1, end_col=8))
    assert d.render({"x.sic": "abc defghi\n"}).splitlines()[1:] == ["    abc defghi", "        ^~~"]


# ---- an empty spec -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["", "# only a comment\n", "domain d\n", "settings { episode_steps = 50 }\n"])
def test_a_spec_that_defines_nothing_checks_with_a_warning(text: str, tmp_path: Path):
    p = tmp_path / "empty.sic"
    p.write_text(text)
    (w,) = check_spec(p).warnings
    assert w.severity == "warning" and w.message.startswith("spec defines nothing")
    assert (w.span.path, w.span.line, w.span.col) == (str(p), 1, 1)


def test_a_spec_that_defines_something_gets_no_such_warning(tmp_path: Path):
    p = tmp_path / "one.sic"
    p.write_text("type cube { half_size = 2 cm }\n")
    assert check_spec(p).warnings == []
