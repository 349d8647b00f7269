"""Spec tests: `test` blocks in the language, their checks, `sicdsl test` and the pytest plugin.

Deliberately broken specs must fail the right spec test with the right message.
Every spec here is written into a temporary directory next to a copy of
blocks.sic (never under tests/, where the plugin would collect failing specs).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from sicdsl import ir  # noqa: E402
from sicdsl.diagnostics import SpecError  # noqa: E402
from sicdsl.language.checker import check_spec  # noqa: E402
from sicdsl.language.formatter import format_spec  # noqa: E402
from sicdsl.language.parser import SpannedError, ToIR, lark_parser, parse_text  # noqa: E402
from sicdsl import ir as M  # noqa: E402
from sicdsl.spectest.runner import run_tests  # noqa: E402

pytest_plugins = ["pytester"]

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = ROOT / "sicdsl" / "specs" / "blocks.sic"
SUITE_MARK = "# ---- spec tests"
HEAD = 'domain probe\nimport "blocks.sic"\n\n'


def blocks_without_tests() -> str:
    text = BLOCKS.read_text()
    assert SUITE_MARK in text
    return text.split(SUITE_MARK)[0]


def sicdsl(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("sicdsl")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "sicdsl.cli"]
    env = {**os.environ, "MUJOCO_GL": "egl"}
    return subprocess.run(cmd + list(args), capture_output=True, text=True, cwd=cwd, timeout=180, env=env)


def run_spec(path: Path, **kw):
    """Run a spec's tests in-process: (exit code, printed lines, outcomes by name)."""
    from sicdsl.spectest import runner

    lines: list[str] = []
    outcomes = {}
    orig = runner.run_block

    def spy(ctx, block):
        o = orig(ctx, block)
        outcomes[o.name] = o
        return o

    runner.run_block = spy
    try:
        rc = run_tests(check_spec(path), out=lines.append, **kw)
    finally:
        runner.run_block = orig
    return rc, lines, outcomes


def result_at(outcome, line: int):
    (r,) = [r for r in outcome.results if r.span.line == line]
    return r


# ---- 1. parsing, formatting, checking --------------------------------------------

ALL_KINDS = HEAD + """\
test every_kind {
  plan InTowerOfTwo: length 6, starts Reach(grip, a) LiftUp(grip, a), contains StackOn(grip, b) Reach(grip, b)
  plan InTowerOfThree: optimal, length 9
  plan InPyramid: none
  scene InTowerOfTwo {
    grip at (0, 0, 9.5 cm)
    a at (1 cm, -2 cm, 25 mm)
    goal b at (0.1, 0, 0.075)
    opening 5 cm
    touching grip.left_finger, a
    touching grip, table
    touching a, b
    holds close_to(grip, a)
    holds not away_from(grip, a)
  }
  sample Reach: rate >= 90%, episodes 30
  sample LiftUp: >= 75.5%
  compose InTowerOfTwo: static
  compose InTowerOfTwo: measured >= 80%, episodes 5, skills scripted
  compose InTowerOfThree: measured, skills trained
  skill StackOn: success >= 70%, episodes 4
  chain Reach -> LiftUp: rate >= 60%, episodes 3
}
"""


def _checks(text: str) -> list:
    spec = parse_text(text, "probe.sic")
    (block,) = [it for it in spec.items if isinstance(it, M.TestBlock)]
    return block, block.checks


def test_every_check_kind_parses_to_its_model():
    block, c = _checks(ALL_KINDS)
    assert block.name == "every_kind" and block.mode == "define" and block.span.line == 4
    assert [type(x).__name__ for x in c] == ["PlanCheck"] * 3 + ["SceneBlock"] + ["SamplingCheck"] * 2 + [
        "ComposeCheck"] * 3 + ["SkillCheck", "ChainCheck"]
    p = c[0]
    assert (p.task, p.length, p.none, p.optimal) == ("InTowerOfTwo", 6, False, False)
    assert [(a.pred, a.args) for a in p.starts] == [("Reach", ["grip", "a"]), ("LiftUp", ["grip", "a"])]
    assert [(a.pred, a.args) for a in p.contains] == [("StackOn", ["grip", "b"]), ("Reach", ["grip", "b"])]
    assert (c[1].optimal, c[1].length, c[1].none) == (True, 9, False)
    assert (c[2].task, c[2].none, c[2].length, c[2].starts) == ("InPyramid", True, None, [])

    sc = c[3]
    assert sc.task == "InTowerOfTwo" and sc.span.line == 8
    kinds = [type(s).__name__ for s in sc.config]
    assert kinds == ["Place", "Place", "GoalAt", "Opening", "Touching", "Touching", "Touching"]
    from sicdsl.language.groundings import const_value

    assert sc.config[0].obj == "grip" and [const_value(x) for x in sc.config[0].pos.items] == pytest.approx([0, 0, 0.095])
    assert [const_value(x) for x in sc.config[1].pos.items] == pytest.approx([0.01, -0.02, 0.025])
    assert sc.config[2].obj == "b" and [const_value(x) for x in sc.config[2].pos.items] == pytest.approx([0.1, 0, 0.075])
    assert const_value(sc.config[3].value) == pytest.approx(0.05)
    t1, t2, t3 = sc.config[4:]
    assert (t1.a, t1.a_part, t1.b, t1.b_part) == ("grip", "left_finger", "a", None)
    assert (t2.a, t2.a_part, t2.b, t2.b_part) == ("grip", None, "table", None)
    assert (t3.a, t3.b) == ("a", "b")
    assert [(h.literal.atom.pred, h.literal.atom.args, h.literal.positive) for h in sc.checks] == [
        ("close_to", ["grip", "a"], True), ("away_from", ["grip", "a"], False)]

    assert (c[4].operator, c[4].rate, c[4].episodes) == ("Reach", pytest.approx(0.9), 30)
    assert (c[5].operator, c[5].rate, c[5].episodes) == ("LiftUp", pytest.approx(0.755), 50)  # default episodes
    assert (c[6].task, c[6].measured) == ("InTowerOfTwo", False)
    assert (c[7].measured, c[7].rate, c[7].episodes, c[7].skills) == (True, pytest.approx(0.8), 5, "scripted")
    assert (c[8].task, c[8].measured, c[8].rate, c[8].skills) == ("InTowerOfThree", True, 1.0, "trained")
    assert (c[9].operator, c[9].rate, c[9].episodes) == ("StackOn", pytest.approx(0.7), 4)
    assert (c[10].first, c[10].second, c[10].rate, c[10].episodes) == ("Reach", "LiftUp", pytest.approx(0.6), 3)
    assert all(getattr(x, "old_spelling", None) is None for x in c)  # the current spellings: nothing to warn about


def test_replace_extend_and_drop_of_tests(spec_dir):
    spec = parse_text(HEAD + "replace test plans { plan InTowerOfTwo: none }\nextend test samplers { }\ndrop test composability\n")
    kinds = [(getattr(it, "mode", None), getattr(it, "name", None)) for it in spec.items if isinstance(it, M.TestBlock)]
    assert kinds == [("replace", "plans"), ("extend", "samplers")]
    # tests of an imported spec are not inherited: only this spec's own block runs
    p = spec_dir("own.sic", HEAD + "test own {\n  plan InTowerOfTwo: length 6\n}\n")
    assert list(check_spec(p).domain.tests) == ["own"]


MESSY = HEAD + """\
# the suite
test   fmt_me{ # after the brace
plan InTowerOfTwo :length 6,starts Reach( grip,a )   # trailing
  plan InPyramid: none
    scene InTowerOfTwo{grip at(0,0,9.5 cm)
  a at (0, 0, 2.5 cm)    touching grip.right_finger,a
     holds   not  away_from( grip , a )  # why
  opening 4 cm
  }
  sample StackOn : rate>=90%,episodes 3
  compose InTowerOfTwo:static, episodes 7
  compose InTowerOfTwo:  measured >= 80% ,skills scripted
  skill Reach: success >= 50%
  chain LiftUp->StackOn: >= 40%, episodes 2
  # before the closing brace
}
"""


def test_fmt_round_trips_test_blocks_and_is_idempotent(spec_dir):
    for name, text in (("messy.sic", MESSY), ("all.sic", ALL_KINDS), ("blocks.sic", BLOCKS.read_text())):
        before = parse_text(text, name)
        out = format_spec(before, text)
        after = parse_text(out, name)
        assert [ir.structure(i) for i in after.items] == [ir.structure(i) for i in before.items], name
        assert format_spec(after, out) == out, name
        for comment in re.findall(r"#[^\n]*", text):
            assert comment in out, (name, comment)
    out = format_spec(parse_text(MESSY), MESSY)
    assert "  plan InTowerOfTwo: length 6, starts Reach(grip, a)  # trailing\n" in out
    assert "  compose InTowerOfTwo: static, episodes 7\n" in out
    assert "  compose InTowerOfTwo: measured >= 80%, episodes 20, skills scripted\n" in out
    assert "  chain LiftUp -> StackOn: success >= 40%, episodes 2\n" in out
    assert "    touching grip.right_finger, a\n" in out and "    opening 4 cm\n" in out
    # the CLI: `sicdsl fmt` prints the same canonical text, and --check accepts it
    p = spec_dir("messy.sic", MESSY)
    r = sicdsl("fmt", "messy.sic", cwd=p.parent)
    assert r.returncode == 0 and r.stdout == out, r.stderr
    spec_dir("canon.sic", out)
    assert sicdsl("fmt", "--check", "canon.sic", "messy.sic", cwd=p.parent).returncode == 1
    assert sicdsl("fmt", "--check", "canon.sic", cwd=p.parent).returncode == 0


BAD_TESTS = [
    ("plan InTowerOfTwoo: length 6", "unknown task `InTowerOfTwoo`; did you mean `InTowerOfTwo`?", 3),
    ("plan InTowerOfTwo: starts Reech(grip, a)", "unknown operator `Reech`; did you mean `Reach`?", 29),
    ("plan InTowerOfTwo: contains LiftUp(grip, aa)", "`aa` is not an object of task `InTowerOfTwo`; did you mean `a`?", 44),
    ("plan InTowerOfTwo: none, length 6", "`none` (no plan) cannot be combined with length, starts or contains", 3),
    ("sample Rech: rate >= 50%", "unknown operator `Rech`; did you mean `Reach`?", 3),
    ("compose InTowerOfThre: static", "unknown task `InTowerOfThre`; did you mean `InTowerOfThree`?", 3),
    ("skill LiftUpp: success >= 50%", "unknown operator `LiftUpp`; did you mean `LiftUp`?", 3),
    ("chain Reach -> StackOff: >= 50%", "unknown operator `StackOff`; did you mean `StackOn`?", 3),
    ("chain Reach -> LiftUp: >= 50%, skills scripted", "a chain check takes no `skills` option", 3),
    ("sample Reach: rate >= 50%, episodes 0", "`episodes` must be at least 1", 3),
    ("scene InTowerOfTwo { grap at (0, 0, 0.1) }", "unknown object `grap` in task `InTowerOfTwo`; did you mean `grip`?", 24),
    ("scene InTowerOfTwo { holds clse_to(grip, a) }", "unknown predicate `clse_to`; did you mean `close_to`?", 30),
    ("scene InTowerOfTwo { holds close_to(grip, bb) }", "`bb` is not bound in task `InTowerOfTwo` (objects: grip, a, b); did you mean `b`?", 45),
    ("scene InTowerOfTwo { touching grip.left_fingr, a }",
     "`grip.left_fingr` is not a body part; the gripper has palm, left_finger, right_finger", 24),
    ("scene InTowerOfTwo { touching a.left_finger, b }", "`a.left_finger` is not a body part", 24),
    ("scene InTowerOfTwo { a at (0, 0) }", "a position is a vector of three numbers", 29),
    # values the grammar takes but the language does not: errors from the parser, with line:col
    ("sample Reach: rate >= 150%", "a rate of 150% is more than 100%", 25),
    ("sample Reach: rate <= 50%", "a threshold is written `>= N%`, not `<= N%`", 22),
    ("compose InTowerOfTwo: measured <= 90%", "a threshold is written `>= N%`, not `<= N%`", 34),
    ("compose InTowerOfTwo: measured >= 80%, skills foo", "`skills foo`: choose trained, scripted or auto", 49),
    ("sample Reach: rate >= 50%, skills scripted", "a sample check takes no `skills` option", 3),
]


@pytest.mark.parametrize("stmt,message,col", BAD_TESTS, ids=[b[1][:40] for b in BAD_TESTS])
def test_checker_reports_bad_tests_with_location(spec_dir, stmt: str, message: str, col: int):
    p = spec_dir("bad.sic", HEAD + f"test t {{\n  {stmt}\n}}\n")
    with pytest.raises(SpecError) as e:
        check_spec(p)
    errs = e.value.errors
    assert len(errs) == 1, [d.message for d in errs]
    assert errs[0].message.startswith(message), errs[0].message
    assert (Path(errs[0].span.path).name, errs[0].span.line, errs[0].span.col) == ("bad.sic", 5, col)


@pytest.mark.parametrize("stmt,message,col", [b for b in BAD_TESTS if b[1].startswith(("a rate", "a threshold"))])
def test_rate_errors_are_spanned_errors(stmt: str, message: str, col: int):
    tree = lark_parser().parse(HEAD + f"test t {{\n  {stmt}\n}}\n")
    with pytest.raises(Exception) as e:  # lark wraps what a transformer method raises in a VisitError
        ToIR("x.sic").transform(tree)
    err = e.value.orig_exc
    assert isinstance(err, SpannedError) and str(err) == message
    assert (err.span.line, err.span.col) == (5, col)


# ---- 2. deliberately broken specs ---------------------------------------------------

WIDE_CLOSE = HEAD + """\
# close_to's radius made larger than away_from's 15 cm
replace predicate close_to(g: gripper, o: cube) := distance(g.pos, o.pos) <= 20 cm

test thresholds {
  scene InTowerOfTwo {
    grip at (0, 0, 19.5 cm)  # 17 cm above a's centre
    a at (0, 0, 2.5 cm)
    holds not close_to(grip, a)
    holds away_from(grip, a)
  }
}

test composability {
  compose InTowerOfTwo: static
}

test plans {
  plan InTowerOfTwo: length 6
}
"""


def test_close_to_wider_than_away_from_fails_threshold_and_static_composability(spec_dir):
    rc, lines, out = run_spec(spec_dir("wide.sic", WIDE_CLOSE))
    assert rc == 1
    th = out["thresholds"]
    assert not th.passed
    bad = result_at(th, 11)  # holds not close_to(grip, a)
    assert not bad.passed and (bad.span.line, bad.span.col) == (11, 5)
    assert bad.message.startswith("`not close_to(grip, a)` does not hold in this configuration")
    assert "distance(grip.pos, a.pos) = 0.1700 m, needs <= 0.2 m" in bad.message
    assert result_at(th, 12).passed  # away_from still holds at 17 cm
    (f,) = th.failures()

    comp = out["composability"]
    (r,) = comp.results
    assert not r.passed
    assert r.message.startswith("the initial scene -> Reach(grip, a): `not close_to(grip, a)` is not guaranteed by the init scene")
    assert "distance(grip.pos, a.pos) <= 0.2 m" in r.message and "may hold there" in r.message
    assert ("the initial scene", "Reach(grip, a)") == r.details["problems"][0][:2]
    assert out["plans"].passed  # symbolically nothing changed
    assert lines[-1].startswith("1 passed, 2 failed")
    report = "\n".join(lines)
    assert f"wide.sic:11:5: thresholds: {f.message}" in report and "wide.sic:7::thresholds FAILED" in report


HIGH_STACK = HEAD + """\
predicate high(o: cube) := height(o.pos) >= 30 cm

# StackOn needs a literal that LiftUp (or any operator) never makes true
extend operator StackOn(g: gripper, o: cube) {
  pre: high(o)
}

test plans {
  plan InTowerOfTwo: length 6
}

test composability {
  compose InTowerOfTwo: static
}

test samplers {
  sample StackOn: rate >= 50%, episodes 3
}

test thresholds {
  scene InTowerOfTwo {
    a at (0, 0, 31 cm)
    b at (0, 10 cm, 2.5 cm)
    holds high(a)
    holds not high(b)
  }
}
"""


def test_stack_on_precondition_lift_up_never_produces(spec_dir):
    rc, lines, out = run_spec(spec_dir("high.sic", HIGH_STACK))
    assert rc == 1 and lines[-1].startswith("1 passed, 3 failed")
    assert out["thresholds"].passed
    (plan,) = out["plans"].results
    assert not plan.passed and plan.span.line == 12
    assert plan.message.startswith("task `InTowerOfTwo` has no plan: no sequence of operators reaches in_goal(a), in_goal(b)")
    for name in ("plans", "composability", "samplers"):
        (r,) = out[name].results
        assert not r.passed
        assert "`high(a)` (needed by StackOn(grip, a)) never holds: it is false in the initial state and no operator " \
               "makes it true (and 1 more)" in r.message, (name, r.message)


LOW_STACK = HEAD + """\
predicate low(o: cube) := height(o.pos) <= 4 cm

# true where the cubes start and never deleted, so a plan exists; but LiftUp lifts the cube above 5 cm
extend operator StackOn(g: gripper, o: cube) {
  pre: low(o)
}

test plans {
  plan InTowerOfTwo: length 6
}

test composability {
  compose InTowerOfTwo: static
}

test samplers {
  sample StackOn: rate >= 50%, episodes 2
}
"""


def test_stack_on_precondition_contradicting_lift_up_goal_set(spec_dir):
    rc, lines, out = run_spec(spec_dir("low.sic", LOW_STACK))
    assert rc == 1 and lines[-1].startswith("1 passed, 2 failed")
    assert out["plans"].passed
    (r,) = out["composability"].results
    assert r.message.startswith("LiftUp(grip, a) -> StackOn(grip, a): `low(a)`: LiftUp(grip, a)'s goal set gives height")
    assert "not inside <= 0.04 m" in r.message
    (s,) = out["samplers"].results
    assert not s.passed
    assert s.message.startswith("StackOn: acceptance 0.0%")
    assert "could not realise `low(a)`" in s.message and "it held in 0 of" in s.message


def test_blocks_suite_passes_with_junit(tmp_path: Path):
    junit = tmp_path / "out.xml"
    r = sicdsl("test", "specs/blocks.sic", "--junit", str(junit), cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.strip().splitlines()
    names = ["plans", "reach_thresholds", "lift_and_stack_thresholds", "samplers", "composability"]
    assert [re.match(r"specs/blocks\.sic:\d+::(\w+) PASSED", ln).group(1) for ln in lines[:-1]] == names
    assert re.fullmatch(r"5 passed, 0 failed in \d+\.\d s", lines[-1])
    root = ET.parse(junit).getroot()
    assert root.tag == "testsuite" and root.get("name") == "blocks"
    assert (root.get("tests"), root.get("failures"), root.get("skipped")) == ("5", "0", "0")
    cases = root.findall("testcase")
    assert [c.get("name") for c in cases] == names
    assert all(c.get("classname") == "blocks" and list(c) == [] for c in cases)


def test_k_selects_matching_tests_and_junit_records_failures(spec_dir, tmp_path: Path):
    p = spec_dir("wide.sic", WIDE_CLOSE)
    rc, lines, out = run_spec(p, pattern="thresh")
    assert rc == 1 and list(out) == ["thresholds"] and lines[-1].startswith("0 passed, 1 failed")
    rc, lines, out = run_spec(p, pattern="pl*s")
    assert rc == 0 and list(out) == ["plans"] and lines[-1].startswith("1 passed, 0 failed")
    junit = tmp_path / "junit" / "wide.xml"
    rc, _, _ = run_spec(p, junit=junit)
    root = ET.parse(junit).getroot()
    assert (root.get("tests"), root.get("failures"), root.get("skipped")) == ("3", "2", "0")
    cases = {c.get("name"): c for c in root.findall("testcase")}
    assert list(cases) == ["thresholds", "composability", "plans"]
    assert cases["plans"].find("failure") is None
    f = cases["thresholds"].find("failure")
    assert f.get("message").startswith("`not close_to(grip, a)` does not hold") and "wide.sic:11:5: thresholds:" in f.text
    assert cases["thresholds"].get("line") == "7" and cases["thresholds"].get("file") == str(p)
    assert "the initial scene -> Reach(grip, a)" in cases["composability"].find("failure").get("message")


def test_cli_k_option_selects_by_name():
    r = sicdsl("test", "specs/blocks.sic", "--k", "reach", cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 2 and "::reach_thresholds PASSED" in lines[0] and lines[1].startswith("1 passed, 0 failed")


def test_cli_short_k_option():
    r = sicdsl("test", "specs/blocks.sic", "-k", "reach", cwd=ROOT)
    assert r.returncode == 0 and "1 passed, 0 failed" in r.stdout


# ---- 3. the pytest plugin -------------------------------------------------------------

GOOD = HEAD + """\
test plans {
  plan InTowerOfTwo: length 6, starts Reach(grip, a)
}

test thresholds {
  scene InTowerOfTwo {
    grip at (0, 0, 9.5 cm)
    a at (0, 0, 2.5 cm)
    holds close_to(grip, a)
  }
}
"""

BAD = HEAD + """\
test plans {
  plan InTowerOfTwo: length 6
}

test wrong_length {
  plan InTowerOfTwo: length 5
}

test wrong_threshold {
  scene InTowerOfTwo {
    grip at (0, 0, 13.5 cm)
    a at (0, 0, 2.5 cm)
    holds close_to(grip, a)
  }
}
"""


@pytest.fixture
def preloaded():
    """Import the simulation's extension modules here first: an inline pytester run drops the modules it
    imported from sys.modules afterwards, and importing such a module a second time can crash."""
    import compilers.dmc.tasks  # noqa: F401


@pytest.fixture
def torch_loaded(preloaded):
    import sicdsl.learning.ddpg_her  # noqa: F401 - torch


@pytest.fixture
def plugin_dir(preloaded, pytester):  # in this order: the snapshot pytester takes holds the preloaded modules
    pytester.path.joinpath("blocks.sic").write_text(blocks_without_tests())  # collected only if it had tests
    pytester.path.joinpath("good.sic").write_text(GOOD)
    pytester.path.joinpath("bad.sic").write_text(BAD)
    pytester.path.joinpath("notests.sic").write_text(HEAD + "# test later { plan X: none }\n")
    pytester.path.joinpath("malformed.sic").write_text("domain broken\ntype { oops\n")
    return pytester


def test_plugin_collects_one_item_per_test_block(plugin_dir):
    r = plugin_dir.runpytest("--collect-only", "-q")
    items = [ln for ln in r.outlines if "::" in ln]
    assert sorted(items) == ["bad.sic::plans", "bad.sic::wrong_length", "bad.sic::wrong_threshold",
                             "good.sic::plans", "good.sic::thresholds"]
    assert r.ret == 0 and "error" not in r.stdout.str().lower()


def test_plugin_runs_and_reports_failures_with_spec_location(plugin_dir):
    r = plugin_dir.runpytest("-q", "-p", "no:cacheprovider")
    r.assert_outcomes(passed=3, failed=2)
    text = r.stdout.str()
    bad = plugin_dir.path / "bad.sic"
    assert f"{bad}:9:3: wrong_length: the optimal plan of InTowerOfTwo has 6 actions, expected 5" in text
    assert f"{bad}:16:5: wrong_threshold: `close_to(grip, a)` does not hold in this configuration; " \
           "distance(grip.pos, a.pos) = 0.1100 m, needs <= 0.075 m" in text
    assert re.search(r"FAILED bad\.sic::wrong_length\b", text) and re.search(r"FAILED bad\.sic::wrong_threshold\b", text)
    assert "Traceback" not in text and "SicTestFailure" not in text


def test_plugin_reports_a_broken_spec_with_tests_as_collection_error(preloaded, pytester):
    pytester.path.joinpath("blocks.sic").write_text(blocks_without_tests())
    pytester.path.joinpath("typo.sic").write_text(HEAD + "test t {\n  plan InTowerOfTwoo: length 6\n}\n")
    r = pytester.runpytest("-q", "-p", "no:cacheprovider")
    r.assert_outcomes(errors=1)
    assert f"{pytester.path / 'typo.sic'}:5:3: error: unknown task `InTowerOfTwoo`; did you mean `InTowerOfTwo`?" in r.stdout.str()


def test_plugin_skips_skill_checks_without_skills(torch_loaded, pytester, tmp_path: Path):
    pytester.path.joinpath("blocks.sic").write_text(blocks_without_tests())
    pytester.path.joinpath("sk.sic").write_text(HEAD + "test skills {\n  skill Reach: success >= 50%, episodes 2\n}\n")
    empty = tmp_path / "no_skills"
    empty.mkdir()
    r = pytester.runpytest("-q", "-rs", "-p", "no:cacheprovider", f"--sic-skills={empty}")
    r.assert_outcomes(skipped=1)
    assert "skill check needs trained skills: no trained skill for operator `Reach`" in r.stdout.str()


# ---- 4. `sicdsl test` exit codes and skipped checks -------------------------------------

def test_cli_exit_codes(spec_dir):
    good = spec_dir("good.sic", GOOD)
    r = sicdsl("test", "good.sic", cwd=good.parent)
    assert r.returncode == 0 and r.stdout.strip().splitlines()[-1].startswith("2 passed, 0 failed"), r.stdout + r.stderr
    spec_dir("bad.sic", BAD)
    r = sicdsl("test", "bad.sic", cwd=good.parent)
    assert r.returncode == 1 and r.stdout.strip().splitlines()[-1].startswith("1 passed, 2 failed")
    assert "bad.sic:8::wrong_length FAILED" in r.stdout
    assert "    bad.sic:9:3: wrong_length: the optimal plan of InTowerOfTwo has 6 actions, expected 5: Reach(grip, a)," in r.stdout
    spec_dir("typo.sic", HEAD + "test t {\n  scene InTowerOfTwo { holds clse_to(grip, a) }\n}\n")
    r = sicdsl("test", "typo.sic", cwd=good.parent)
    assert r.returncode == 1 and r.stdout == ""
    assert r.stderr.startswith("typo.sic:5:30: error: unknown predicate `clse_to`; did you mean `close_to`?")
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr


SKILLS = HEAD + """\
test skills {
  skill Reach: success >= 50%, episodes 2
  chain Reach -> LiftUp: >= 50%, episodes 2
}

test mixed {
  plan InTowerOfTwo: length 6
  skill LiftUp: success >= 50%, episodes 2
}

test trained_composability {
  compose InTowerOfTwo: measured >= 50%, episodes 2, skills trained
}
"""


def test_skill_checks_without_skills_are_skipped(spec_dir, tmp_path: Path):
    empty = tmp_path / "empty_skills"
    empty.mkdir()
    p = spec_dir("skills.sic", SKILLS)
    rc, lines, out = run_spec(p, skills_dir=empty)
    assert rc == 0 and lines[-1].startswith("1 passed, 0 failed, 2 skipped")
    assert out["skills"].skipped and out["trained_composability"].skipped
    assert [r.message for r in out["skills"].results] == [
        f"skill check needs trained skills: no trained skill for operator `Reach` in {empty} (missing {empty}/Reach/policy.pt)",
        f"chain check needs trained skills: no trained skill for operator `Reach` in {empty} (missing {empty}/Reach/policy.pt)"]
    assert out["trained_composability"].results[0].message.startswith("cannot measure composability: no trained skill for operator")
    # a skipped check does not fail the checks beside it
    m = out["mixed"]
    assert m.passed and not m.skipped and m.failures() == [] and [r.skipped for r in m.results] == [False, True]
    assert f"{p}:4::skills SKIPPED" in lines[0] and lines[1].startswith("    skill check needs trained skills")
    # a skills directory that does not exist is a skip too, not a crash
    rc, lines, out = run_spec(p, skills_dir=tmp_path / "nowhere")
    assert rc == 0 and out["skills"].skipped
    assert out["skills"].results[0].message.endswith(f"skills directory {tmp_path / 'nowhere'} does not exist")
    r = sicdsl("test", "skills.sic", "--skills", str(empty), "--junit", "j.xml", cwd=p.parent)
    assert r.returncode == 0 and "::skills SKIPPED" in r.stdout and "::mixed PASSED" in r.stdout
    root = ET.parse(p.parent / "j.xml").getroot()
    assert (root.get("tests"), root.get("failures"), root.get("skipped")) == ("3", "0", "2")
    sk = {c.get("name"): c.find("skipped") for c in root.findall("testcase")}
    assert sk["mixed"] is None and sk["skills"].get("message").startswith("skill check needs trained skills")
