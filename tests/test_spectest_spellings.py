"""The composability checks' names: `chain A -> B` and `compose T: measured`, and their deprecated spellings.

"Hand-off" names the start states `sicdsl handoff` records for training. The spec-test checks of composability
were spelled `handoff A -> B: ...` and `compose T: handoff >= ...`; those spellings still parse for one release,
into the same IR as the new ones, with a checker warning that names the new spelling, and `sicdsl fmt` writes
the new one. Renaming the IR (`HandoffCheck` -> `ChainCheck`, the field `handoff` -> `measured`) changes no
spec hash: the shipped skills are keyed by them.
"""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from sicdsl import compat, ir
from sicdsl.diagnostics import SpecError, render_all
from sicdsl.language.checker import check_spec
from sicdsl.language.formatter import format_spec
from sicdsl.language.parser import parse_text

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = ROOT / "sicdsl" / "specs" / "blocks.sic"
HEAD = 'domain probe\nimport "blocks.sic"\n\n'

OLD = HEAD + """\
test composability {
  compose InTowerOfTwo: handoff >= 80%, episodes 5, skills scripted
  compose InTowerOfThree:  handoff ,skills trained
  handoff LiftUp->StackOn: success >= 80%, episodes 20
}
"""
NEW = HEAD + """\
test composability {
  compose InTowerOfTwo: measured >= 80%, episodes 5, skills scripted
  compose InTowerOfThree: measured, skills trained
  chain LiftUp -> StackOn: success >= 80%, episodes 20
}
"""
CANONICAL = 'domain probe\n\nimport "blocks.sic"\n\n' + """\
test composability {
  compose InTowerOfTwo: measured >= 80%, episodes 5, skills scripted
  compose InTowerOfThree: measured >= 100%, episodes 20, skills trained
  chain LiftUp -> StackOn: success >= 80%, episodes 20
}
"""


def _checks(text: str) -> list:
    (block,) = [it for it in parse_text(text, "probe.sic").items if isinstance(it, ir.TestBlock)]
    return block.checks


# ---- parsing ---------------------------------------------------------------------------------------------------

def test_the_new_spellings_parse_to_chain_and_measured_checks():
    c = _checks(NEW)
    assert [type(x) for x in c] == [ir.ComposeCheck, ir.ComposeCheck, ir.ChainCheck]
    assert (c[0].task, c[0].measured, c[0].rate, c[0].episodes, c[0].skills) == ("InTowerOfTwo", True, 0.8, 5, "scripted")
    assert (c[1].measured, c[1].rate, c[1].skills) == (True, 1.0, "trained")
    assert (c[2].first, c[2].second, c[2].rate, c[2].episodes) == ("LiftUp", "StackOn", 0.8, 20)
    assert [x.old_spelling for x in c] == [None, None, None]
    assert _checks(HEAD + "test t { compose InTowerOfTwo: static }\n")[0].measured is False


def test_the_old_spellings_parse_to_the_same_ir_and_remember_where_they_were_written():
    old, new = _checks(OLD), _checks(NEW)
    assert [ir.structure(x) for x in old] == [ir.structure(x) for x in new]
    assert [type(x) for x in old] == [type(x) for x in new]
    spans = [(x.old_spelling.line, x.old_spelling.col, x.old_spelling.end_col) for x in old]
    assert spans == [(5, 25, 32), (6, 28, 35), (7, 3, 10)]  # each `handoff` keyword


def test_the_old_spellings_keep_their_errors():
    text = HEAD + "test t {\n  compose InTowerOfTwo: handoff <= 90%\n}\n"
    with pytest.raises(SpecError) as e:
        parse_text(text, "bad.sic")
    (d,) = e.value.errors
    assert d.message == "a threshold is written `>= N%`, not `<= N%`" and (d.span.line, d.span.col) == (5, 33)
    with pytest.raises(SpecError) as e:
        parse_text(HEAD + "test t {\n  handoff A -> B: >= 80%, skills scripted\n}\n", "bad.sic")
    assert e.value.errors[0].message.startswith("a chain check takes no `skills` option")


def test_syntax_errors_offer_the_new_spelling_only():
    with pytest.raises(SpecError) as e:
        parse_text(HEAD + "test t {\n  bogus A\n}\n", "bad.sic")
    msg = e.value.errors[0].message
    assert "'chain'" in msg and "handoff" not in msg
    with pytest.raises(SpecError) as e:
        parse_text(HEAD + "test t {\n  compose T: bogus\n}\n", "bad.sic")
    msg = e.value.errors[0].message
    assert "'measured'" in msg and "'static'" in msg and "handoff" not in msg


# ---- the checker's warning -----------------------------------------------------------------------------------

def test_the_old_spellings_check_with_a_deprecation_warning_each(spec_dir):
    p = spec_dir("old.sic", OLD)
    result = check_spec(p)  # warnings only: the spec checks
    dep = [d for d in result.warnings if "deprecated" in d.message]
    assert [(d.severity, Path(d.span.path).name, d.span.line, d.span.col) for d in dep] == [
        ("warning", "old.sic", 5, 25), ("warning", "old.sic", 6, 28), ("warning", "old.sic", 7, 3)]
    assert dep[0].message == (f"`compose InTowerOfTwo: handoff` is deprecated and goes in sicdsl {compat.REMOVED_IN}: "
                              "write `compose InTowerOfTwo: measured` (`sicdsl fmt` rewrites it)")
    assert dep[1].message.startswith("`compose InTowerOfThree: handoff` is deprecated")
    assert dep[2].message == (f"`handoff LiftUp -> StackOn` is deprecated and goes in sicdsl {compat.REMOVED_IN}: "
                              "write `chain LiftUp -> StackOn` (`sicdsl fmt` rewrites it)")
    rendered = render_all(dep, result.sources)
    assert ("old.sic:7:3: warning: `handoff LiftUp -> StackOn` is deprecated" in rendered
            and "\n      handoff LiftUp->StackOn: success >= 80%, episodes 20\n      ^~~~~~~\n" in rendered)
    assert "\n      compose InTowerOfTwo: handoff >= 80%, episodes 5, skills scripted\n" \
           "                            ^~~~~~~\n" in rendered


def test_the_new_spellings_check_without_a_deprecation_warning(spec_dir):
    assert not [d for d in check_spec(spec_dir("new.sic", NEW)).warnings if "deprecated" in d.message]
    assert not [d for d in check_spec(BLOCKS).warnings if "deprecated" in d.message]


def test_the_cli_check_prints_the_warning_and_succeeds(spec_dir):
    p = spec_dir("old.sic", OLD)
    r = subprocess.run([sys.executable, "-m", "sicdsl.cli", "check", "old.sic"], capture_output=True, text=True,
                       cwd=p.parent, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "old.sic:7:3: warning: `handoff LiftUp -> StackOn` is deprecated" in r.stderr
    assert "write `compose InTowerOfTwo: measured`" in r.stderr


# ---- the formatter -----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("text", [OLD, NEW], ids=["old", "new"])
def test_fmt_writes_the_new_spelling_and_round_trips(text: str):
    before = parse_text(text, "probe.sic")
    out = format_spec(before, text)
    assert out == CANONICAL
    after = parse_text(out, "probe.sic")
    assert [ir.structure(i) for i in after.items] == [ir.structure(i) for i in before.items]
    assert format_spec(after, out) == out
    assert all(c.old_spelling is None for c in _checks(out))


def test_fmt_write_rewrites_a_file_with_the_old_spellings(spec_dir):
    p = spec_dir("old.sic", OLD)
    cmd = [sys.executable, "-m", "sicdsl.cli", "fmt"]
    assert subprocess.run(cmd + ["--check", "old.sic"], capture_output=True, cwd=p.parent, timeout=120).returncode == 1
    r = subprocess.run(cmd + ["--write", "old.sic"], capture_output=True, text=True, cwd=p.parent, timeout=120)
    assert r.returncode == 0, r.stderr
    assert p.read_text() == CANONICAL
    assert not [d for d in check_spec(p).warnings if "deprecated" in d.message]


# ---- spec hashes ---------------------------------------------------------------------------------------------------

def test_the_structure_keeps_the_names_the_spec_hashes_were_taken_under():
    """`ir.structure` (what the spec hash is taken of) gives the renamed checks their names of before, in order."""
    compose, _, chain = _checks(NEW)
    assert list(ir.structure(compose).items()) == [
        ("kind", "compose"), ("task", "InTowerOfTwo"), ("handoff", True), ("rate", 0.8), ("episodes", 5),
        ("skills", "scripted")]
    assert list(ir.structure(chain).items()) == [
        ("kind", "handoff"), ("first", "LiftUp"), ("second", "StackOn"), ("rate", 0.8), ("episodes", 20)]


def test_the_old_and_the_new_spelling_hash_the_same(spec_dir):
    old, new = check_spec(spec_dir("old.sic", OLD)), check_spec(spec_dir("new.sic", NEW))
    assert old.spec_hash() == new.spec_hash()
    # blocks.sic as it was shipped, with the old spelling, has the hash its skills are keyed by
    shipped = BLOCKS.read_text()
    assert "compose InTowerOfTwo: measured >= 80%" in shipped
    p = spec_dir("blocks_old.sic", shipped.replace("compose InTowerOfTwo: measured >=", "compose InTowerOfTwo: handoff >="))
    assert check_spec(p).spec_hash() == check_spec(BLOCKS).spec_hash() == "da54b28ebddc4471"


# ---- the Python names -------------------------------------------------------------------------------------------

def test_the_old_model_name_resolves_to_chain_check_with_a_warning():
    import importlib

    model = importlib.import_module("sicdsl.spectest.model")  # by name: only the alias tests import it

    with pytest.warns(DeprecationWarning, match=r"sicdsl\.spectest\.model\.HandoffCheck is deprecated .*; "
                                                r"use sicdsl\.ir\.ChainCheck$"):
        old = model.HandoffCheck
    assert old is ir.ChainCheck
    assert not hasattr(ir, "HandoffCheck")


def test_the_spectest_functions_have_their_new_names():
    from sicdsl.spectest import checks

    assert callable(checks.check_chain) and callable(checks.measured_composability)
    assert callable(checks.static_composability)
    assert not any(hasattr(checks, n) for n in ("check_handoff", "handoff_rates", "static_handoffs"))


def test_compat_targets_name_a_module_and_optionally_a_new_name():
    assert compat.target("Old", "pkg.mod") == ("pkg.mod", "Old")
    assert compat.target("Old", "pkg.mod:New") == ("pkg.mod", "New")
    for bad in ("", ":New", "pkg.mod:", "pkg.mod:New:More", "pkg.mod:not a name"):
        with pytest.raises(ValueError, match="bad target"):
            compat.target("Old", bad)
    with pytest.raises(ValueError):
        compat.moved("x", {"Old": "pkg.mod:"})  # a bad entry fails where it is declared


def test_compat_moved_serves_renamed_and_kept_names():
    getattr_ = compat.moved("old.place", {"ChainCheck": "sicdsl.ir", "HandoffCheck": "sicdsl.ir:ChainCheck"})
    assert getattr_.moved == {"ChainCheck": "sicdsl.ir", "HandoffCheck": "sicdsl.ir:ChainCheck"}
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        assert getattr_("HandoffCheck") is getattr_("ChainCheck") is ir.ChainCheck
    assert [str(x.message) for x in w] == [
        f"old.place.HandoffCheck is deprecated and goes in sicdsl {compat.REMOVED_IN}; use sicdsl.ir.ChainCheck",
        f"old.place.ChainCheck is deprecated and goes in sicdsl {compat.REMOVED_IN}; use sicdsl.ir.ChainCheck"]
    with pytest.raises(AttributeError, match="has no attribute 'Other'"):
        getattr_("Other")
