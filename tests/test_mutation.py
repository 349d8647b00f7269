"""Mutated specs (a token deleted, duplicated, swapped, or the file truncated) give clean diagnostics.

Whatever the text, `check_spec` either returns or raises `SpecError`; every
diagnostic has a path and a line (0 for a file-level one), renders without an
exception, and the CLI never prints a Python traceback.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sicdsl.diagnostics import SpecError, render_all
from sicdsl.language.checker import check_spec
from sicdsl.language.formatter import format_spec
from sicdsl.language.parser import parse_text

ROOT = Path(__file__).resolve().parents[1]
SPECS = {p.name: p.read_text() for p in sorted((ROOT / "specs").glob("*.sic"))}

# Tokens roughly as the grammar sees them; whitespace and comments are kept as tokens
# so that the text can be rebuilt, but mutations pick only the others.
TOKEN = re.compile(r'\s+|#[^\n]*|"[^"\n]*"|\d+(?:\.\d+)?(?:[ \t]*(?:cm|mm|m|kg|deg|rad)\b)?|[A-Za-z_]\w*'
                   r"|:=|->|\+-|<=|>=|==|!=|.", re.S)


def tokens(text: str) -> list[str]:
    toks = TOKEN.findall(text)
    assert "".join(toks) == text
    return toks


def mutate(text: str, op: str, i: int, j: int) -> str:
    toks = tokens(text)
    idx = [k for k, t in enumerate(toks) if not t.isspace() and not t.startswith("#")]
    if not idx:  # nothing but blanks and comments left
        return text
    a, b = idx[i % len(idx)], idx[j % len(idx)]
    if op == "delete":
        del toks[a]
    elif op == "duplicate":
        toks.insert(a, toks[a] + " ")
    elif op == "swap":
        toks[a], toks[b] = toks[b], toks[a]
    elif op == "truncate":
        toks = toks[:a]
    else:
        raise AssertionError(op)
    return "".join(toks)


@pytest.fixture(scope="module")
def workdir():
    d = Path(tempfile.mkdtemp(prefix="sicdsl-mut-"))
    shutil.copy(ROOT / "specs" / "blocks.sic", d / "blocks.sic")  # what the mutated importers import
    yield d
    shutil.rmtree(d, ignore_errors=True)


def write_mutant(workdir: Path, name: str, text: str) -> Path:
    # a mutated blocks.sic must not overwrite the pristine copy the other specs import
    p = workdir / ("mut_" + name)
    p.write_text(text)
    return p


def assert_clean(path: Path) -> None:
    try:
        checked = check_spec(path)
    except SpecError as e:
        diags, sources = e.diagnostics, e.sources
        assert e.errors, "SpecError without an error"
        str(e)
        e.render()
    else:
        diags, sources = checked.warnings, checked.sources
    for d in diags:
        assert d.span.path, d
        assert d.span.line >= 1 or (d.span.line == 0 and d.span.col == 0), d
        assert d.message and d.severity in ("error", "warning", "note")
        d.render(sources)
        d.render(None)
    render_all(diags, sources)


MUTATION = st.tuples(st.sampled_from(sorted(SPECS)), st.sampled_from(["delete", "duplicate", "swap", "truncate"]),
                     st.integers(0, 10_000), st.integers(0, 10_000))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(MUTATION, min_size=1, max_size=3))
def test_mutated_specs_give_clean_diagnostics(workdir, mutations):
    name = mutations[0][0]
    text = SPECS[name]
    for _, op, i, j in mutations:
        text = mutate(text, op, i, j)
    assert_clean(write_mutant(workdir, name, text))
    # the formatter either rejects the text (syntax error) or round-trips it
    try:
        parsed = parse_text(text, "m.sic")
    except SpecError:
        return
    out = format_spec(parsed, text)
    assert format_spec(parse_text(out, "m.sic"), out) == out


def test_mutation_helpers():
    t = "predicate p(o: cube) := height(o.pos) >= 5 cm  # c\n"
    assert mutate("# only a comment\n", "delete", 3, 4) == "# only a comment\n"
    assert mutate(t, "delete", 0, 0) == " p(o: cube) := height(o.pos) >= 5 cm  # c\n"
    assert mutate(t, "swap", 1, 2).startswith("predicate (p")
    assert mutate(t, "truncate", 2, 0) == "predicate p"
    assert "5 cm" in tokens(t)


# A handful through the CLI: exit 0 or 1, never a traceback or an internal error.
CLI_CASES = [("blocks.sic", "delete", 40, 0), ("blocks.sic", "swap", 120, 333), ("blocks_no_reach.sic", "truncate", 17, 0),
             ("blocks_table1.sic", "duplicate", 25, 0), ("blocks_no_reach.sic", "swap", 3, 30)]


def test_cli_never_prints_a_traceback(workdir):
    exe = Path(sys.executable).with_name("sicdsl")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "sicdsl.cli"]
    for k, (name, op, i, j) in enumerate(CLI_CASES):
        p = write_mutant(workdir, f"{k}_{name}", mutate(SPECS[name], op, i, j))
        for sub in (["check", str(p)], ["fmt", "--check", str(p)])[: 2 if k < 2 else 1]:
            r = subprocess.run(cmd + sub, capture_output=True, text=True, timeout=60)
            out = r.stdout + r.stderr
            assert r.returncode in (0, 1), (sub, out)
            assert "Traceback" not in out and "internal error" not in out, (sub, out)
            if r.returncode == 1 and sub[0] == "check":
                assert re.search(r"\.sic(:\d+:\d+)?: error: ", r.stderr), out
