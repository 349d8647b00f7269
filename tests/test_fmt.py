"""`sicdsl fmt`: formatting never changes the parsed IR, is idempotent and keeps every comment."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sicdsl import ir
from sicdsl.language.formatter import format_spec
from sicdsl.language.parser import parse_text

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted((ROOT / "specs").glob("*.sic"))

# Comments in odd places: after an opening brace, between list items, inside a
# multi-line grounding, before a closing brace, at the end of the file, items
# squeezed onto one line, and a `#` inside a string.
ODD_COMMENTS = {
    "odd_braces": """\
# head comment
domain   odd # after the header
# before settings

settings{episode_steps=50 # trailing a property on the brace line
# own line in settings
settle_steps = 10}
type cube { # after an opening brace
  half_size = 2.5 cm # half size
  shape = "box#1"  # a hash inside a string
  # before a closing brace
}
""",
    "odd_predicates": """\
predicate close_to(g: gripper, o: cube) := distance(g.pos, o.pos) <= 7.5 cm # trailing
predicate far(g: gripper, o: cube) :=   # a grounding over several lines
   distance(g.pos, o.pos) >= 15 cm and   # first part
   not contact(g, o)   # second part
predicate lifted(o: cube) := height(o.pos) >= 5 cm with { tol = 1 cm frame = "relative" }  # encoding
# between predicates

predicate goal_on(top: cube, base: cube)
""",
    "odd_operator": """\
operator Reach(g: gripper, o: cube) { pre: not close_to(g, o), # first condition
  forall c: cube. (close_to(g, c) -> lifted(c)) # second condition
  eff: close_to(g, o) , not far(g, o) # effects
  train_on: T  # where
  context { near = nearest cube max 2 # slot
  below = goal_on(o, *) max 2 }
  config { lr = 0.001 # learning rate
  }
} # after the operator
operator LiftUp(g: gripper, o: cube) { pre: close_to(g, o) eff: lifted(o) }
""",
    "odd_task": """\
task T { training objects { grip: gripper
 a, b: cube # cubes
 }
 init { place a, b on table within (0 +- 15 cm, 0 ± 15 cm) separation 8 cm  # table
        place grip within (0 +- 10 cm, 0 +- 10 cm, 20 cm +- 5 cm) clearance 15 cm }
 layout { a on table within (0 +- 15 cm, 0 +- 15 cm) b = a + (0, 0, 5 cm) separation 8 cm }
 facts { goal_on(b, a) }  # facts
 goal: lifted(a) and not lifted(b) or lifted(b), # goal one
       exists c: cube. lifted(c) -> lifted(a)
 config { x = 1 }
}
drop task Old  # dropped
import "other.sic"
# the very end
""",
    "odd_expressions": """\
predicate p(o: cube) := -(o.pos.x - 1 cm) * 2 >= (1 + 2) / 3 and not (height(o.pos) > 1 or o.pos.y < 0)
predicate q(o: cube) := (height(o.pos) > 1 and height(o.pos) < 2) or not not contact(o, any)
predicate r(o: cube) := 1 - (2 - 3) < 1 - 2 - 3 and dot(o.up, (0, 0, 1)) >= 0.9  # associativity
""",
}


def _cases():
    for p in SPECS:
        yield pytest.param(p.read_text(), id=p.name)
    for name, text in ODD_COMMENTS.items():
        yield pytest.param(text, id=name)


@pytest.mark.parametrize("text", list(_cases()))
def test_format_keeps_ir_comments_and_is_idempotent(text: str):
    parsed = parse_text(text, "a.sic")
    out = format_spec(parsed, text)
    again = parse_text(out, "a.sic")
    assert ir.structure(again)["items"] == ir.structure(parsed)["items"]
    assert again.domain == parsed.domain
    assert format_spec(again, out) == out
    kept = [c.text for c in again.comments]
    for c in parsed.comments:
        assert c.text in out
    assert sorted(kept) == sorted(c.text for c in parsed.comments)
    assert out.endswith("\n") and not out.endswith("\n\n")


@pytest.mark.parametrize("path", SPECS, ids=[p.name for p in SPECS])
def test_specs_are_in_canonical_layout(path: Path):
    text = path.read_text()
    assert format_spec(parse_text(text, str(path)), text) == text


def test_canonical_layout_examples():
    text = ODD_COMMENTS["odd_operator"]
    out = format_spec(parse_text(text, "a.sic"), text)
    lines = out.splitlines()
    assert lines[0] == "operator Reach(g: gripper, o: cube) {"
    # a trailing comment stays with the code it trailed, aligned with its neighbours
    assert lines[1] == "  pre: not close_to(g, o),                            # first condition"
    assert lines[2] == "       forall c: cube. (close_to(g, c) -> lifted(c))  # second condition"
    assert "    near = nearest cube max 2  # slot" in lines
    assert "}  # after the operator" in lines
    assert lines[-4:] == ["operator LiftUp(g: gripper, o: cube) {", "  pre: close_to(g, o)", "  eff: lifted(o)", "}"]
    braces = format_spec(parse_text(ODD_COMMENTS["odd_braces"], "b.sic"), ODD_COMMENTS["odd_braces"]).splitlines()
    assert "  episode_steps = 50  # trailing a property on the brace line" in braces
    assert "  # before a closing brace" in braces  # indented as the block's body


def test_cli_fmt_check_accepts_all_specs_and_rejects_unformatted(tmp_path: Path):
    sicdsl = [sys.executable, "-m", "sicdsl.cli"]
    ok = subprocess.run(sicdsl + ["fmt", "--check", *map(str, SPECS)], capture_output=True, text=True, cwd=ROOT)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout == "" and ok.stderr == ""
    messy = tmp_path / "messy.sic"
    messy.write_text(ODD_COMMENTS["odd_task"])
    bad = subprocess.run(sicdsl + ["fmt", "--check", str(messy)], capture_output=True, text=True)
    assert bad.returncode == 1 and "not in canonical layout" in bad.stderr
    expected = format_spec(parse_text(messy.read_text()), messy.read_text())
    wrote = subprocess.run(sicdsl + ["fmt", "--write", str(messy), str(SPECS[0])], capture_output=True, text=True)
    assert wrote.returncode == 0 and wrote.stdout == f"reformatted {messy}\n"  # the canonical spec is left alone
    assert messy.read_text() == expected
