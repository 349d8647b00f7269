"""Resolution (import / replace / extend / drop) and the checker on valid specs.

The malformed specs and their diagnostics are in test_malformed.py.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from sicdsl import ir
from sicdsl.diagnostics import Diagnostic, SpecError, did_you_mean, render_all
from sicdsl.language import groundings as G
from sicdsl.language.checker import check_spec
from sicdsl.language.nominal import nominal_facts

SPECS = Path(__file__).resolve().parents[1] / "specs"
BLOCKS = SPECS / "blocks.sic"


@pytest.fixture
def beside_blocks(tmp_path: Path):
    """Write a spec next to a copy of blocks.sic and check it."""
    shutil.copy(BLOCKS, tmp_path / "blocks.sic")

    def write(text: str, name: str = "spec.sic") -> Path:
        p = tmp_path / name
        p.write_text(text)
        return p

    return write


def test_blocks_checks_clean():
    c = check_spec(BLOCKS)
    d = c.domain
    assert c.warnings == []
    assert d.name == "blocks" and list(d.types) == ["cube"]
    assert sorted(d.predicates) == ["away_from", "close_to", "goal_on", "grasped", "in_air", "in_goal", "released"]
    assert [p for p, v in d.predicates.items() if v.symbolic] == ["goal_on"]
    assert list(d.operators) == ["Reach", "LiftUp", "StackOn"]
    assert list(d.tasks) == ["InTowerOfTwo", "InTowerOfThree", "InPyramid", "InTwoTower"]
    assert d.training_tasks() == ["InTowerOfTwo"]
    assert c.setting("episode_steps", 0) == 50 and c.setting("settle_steps", 0) == 10
    assert c.setting("control_hz", 25.0) == 25.0  # not set: the default
    assert c.path == str(BLOCKS)


def test_table_ii_thresholds_live_in_the_spec():
    d = check_spec(BLOCKS).domain

    def cs(name: str):
        p = d.predicates[name]
        return G.constraints(p.grounding)

    (away,) = cs("away_from")
    assert isinstance(away, G.Distance) and away.range.lo == pytest.approx(0.15)
    (close,) = cs("close_to")
    assert close.range.hi == pytest.approx(0.075)
    (air,) = cs("in_air")
    assert isinstance(air, G.Height) and air.range.lo == pytest.approx(0.05)
    left, right = cs("grasped")
    assert (left.a.part, right.a.part) == ("left_finger", "right_finger") and left.positive
    (rel,) = cs("released")
    assert isinstance(rel, G.Contact) and not rel.positive and rel.b == G.ANY
    (goal,) = cs("in_goal")
    assert goal.b.attr == "goal" and goal.range.hi == pytest.approx(0.05)
    assert G.mutually_exclusive([close], [away]) == (close, away)
    assert G.mutually_exclusive([close], [air]) is None
    assert G.mutually_exclusive(cs("grasped"), [rel]) is not None


def test_no_reach_drops_reach_and_replaces_liftup():
    c = check_spec(SPECS / "blocks_no_reach.sic")
    d = c.domain
    assert list(d.operators) == ["LiftUp", "StackOn"]
    lift = d.operators["LiftUp"]
    assert lift.mode == "define"
    assert "close_to(g, o)" not in [str(f) for f in lift.pre]  # it starts wherever the gripper is
    assert ir.structure(d.operators["StackOn"]) == ir.structure(check_spec(BLOCKS).domain.operators["StackOn"])
    assert d.name == "blocks"  # no header: the imported domain's name
    assert [Path(f).name for f in d.files] == ["blocks_no_reach.sic", "blocks.sic"]
    assert c.warnings == []


def test_table1_replaces_all_three_operators_literally():
    d = check_spec(SPECS / "blocks_table1.sic").domain
    reach = d.operators["Reach"]
    assert [str(f) for f in reach.pre] == ["away_from(g, o)"] and [str(e) for e in reach.eff] == ["close_to(g, o)"]
    assert all(lit.positive for op in d.operators.values() for lit in op.eff)  # Table I has no delete effects


def test_extend_operator_adds_a_condition_unstack_style(beside_blocks):
    p = beside_blocks('import "blocks.sic"\n'
                      "predicate clear(o: cube)  # nothing rests on o\n"
                      "extend operator LiftUp(g: gripper, o: cube) {\n  pre: clear(o)\n  eff: not in_goal(o)\n}\n")
    d = check_spec(p).domain
    base = check_spec(BLOCKS).domain.operators["LiftUp"]
    lift = d.operators["LiftUp"]
    assert [ir.structure(f) for f in lift.pre[:-1]] == [ir.structure(f) for f in base.pre]
    assert str(lift.pre[-1]) == "clear(o)"
    assert [str(e) for e in lift.eff] == [str(e) for e in base.eff] + ["not in_goal(o)"]
    assert lift.mode == "define" and lift.span.line == base.span.line


def test_extend_task_type_and_predicate(beside_blocks):
    p = beside_blocks('import "blocks.sic"\n'
                      "extend type cube { mass = 0.2 kg  friction = 0.5 }\n"
                      "extend predicate in_goal(o: cube) with { tol = 1 cm }\n"
                      "extend task InTowerOfThree { training }\n"
                      "extend operator StackOn(g: gripper, o: cube) { train_on: InPyramid  config { lr = 0.001 } }\n")
    d = check_spec(p).domain
    props = {q.name: q.value.value for q in d.types["cube"].props if not isinstance(q.value, (str, ir.Vec))}
    assert props == {"half_size": pytest.approx(0.025), "mass": pytest.approx(0.2), "friction": 0.5}
    # extend replaces the fields it sets (tol) and keeps the others (blocks.sic's spread)
    enc = {q.name: q.value.value for q in d.predicates["in_goal"].encoding}
    assert enc == {"spread": 0.0, "tol": pytest.approx(0.01)}
    assert d.predicates["in_goal"].grounding is not None
    assert d.training_tasks() == ["InTowerOfTwo", "InTowerOfThree"]
    assert ir.structure(d.tasks["InTowerOfThree"]) == {**ir.structure(check_spec(BLOCKS).domain.tasks["InTowerOfThree"]),
                                                       "training": True}
    assert d.operators["StackOn"].train_on == ["InPyramid"] and [q.name for q in d.operators["StackOn"].config] == ["lr"]


def test_replace_predicate_and_drop_task(beside_blocks):
    p = beside_blocks('import "blocks.sic"\n'
                      "replace predicate in_air(o: cube) := height(o.pos) >= 6 cm\n"
                      "drop task InTwoTower\nsettings { episode_steps = 80 }\n")
    c = check_spec(p)
    (air,) = G.constraints(c.domain.predicates["in_air"].grounding)
    assert air.range.lo == pytest.approx(0.06)
    assert "InTwoTower" not in c.domain.tasks and len(c.domain.tasks) == 3
    assert c.setting("episode_steps", 0) == 80 and c.setting("settle_steps", 0) == 10


def test_imports_chain_and_a_later_file_defines_new_things(beside_blocks):
    beside_blocks('domain middle\nimport "blocks.sic"\ntype ball { half_size = 2 cm }\n', "middle.sic")
    p = beside_blocks('import "middle.sic"\n'
                      "predicate ball_up(b: ball) := height(b.pos) >= 10 cm\n")
    d = check_spec(p).domain
    assert d.name == "middle" and set(d.types) == {"cube", "ball"}
    assert "ball_up" in d.predicates and "Reach" in d.operators
    assert [Path(f).name for f in d.files] == ["spec.sic", "middle.sic", "blocks.sic"]


def test_errors_of_an_imported_file_point_into_it(beside_blocks):
    beside_blocks("domain base\ntype cube { half_size = 2 cm  colr = (1, 0, 0) }\n", "base.sic")
    p = beside_blocks('import "base.sic"\npredicate up(o: cube) := height(o.pos) >= 1 cm\n')
    with pytest.raises(SpecError) as e:
        check_spec(p)
    (d,) = e.value.errors
    assert Path(d.span.path).name == "base.sic" and (d.span.line, d.span.col) == (2, 31)
    assert "colr = (1, 0, 0)" in e.value.render()


def test_unused_parameter_and_missing_training_are_warnings(beside_blocks):
    p = beside_blocks('import "blocks.sic"\n'
                      "predicate high(g: gripper, o: cube) := height(o.pos) >= 30 cm\n"
                      "extend task InTowerOfTwo { }\n")
    c = check_spec(p)
    (w,) = c.warnings
    assert w.severity == "warning" and "parameter `g` of `high` is not used" in w.message and w.span.line == 2

    text = BLOCKS.read_text().replace("  training  #", "  #")
    q = beside_blocks(text, "untrained.sic")
    (w,) = check_spec(q).warnings
    assert "no task is marked `training`" in w.message


def test_spec_hash_ignores_layout_and_comments_but_not_content(beside_blocks):
    base = check_spec(BLOCKS).spec_hash()
    assert check_spec(beside_blocks(BLOCKS.read_text(), "copy.sic")).spec_hash() == base  # paths do not count
    spaced = BLOCKS.read_text().replace("\n", "\n\n").replace("# ADDITION", "# addition")
    assert check_spec(beside_blocks(spaced, "spaced.sic")).spec_hash() == base
    changed = BLOCKS.read_text().replace("<= 7.5 cm", "<= 7 cm")
    assert check_spec(beside_blocks(changed, "changed.sic")).spec_hash() != base


def test_nominal_initial_state_of_every_task():
    d = check_spec(BLOCKS).domain
    for task in d.tasks.values():
        cubes = [o.name for o in task.objects if o.type == "cube"]
        facts = nominal_facts(d, task)
        expected = {("away_from", ("grip", c)) for c in cubes} | {("released", ("grip",))}
        expected |= {(a.pred, tuple(a.args)) for a in task.facts}
        assert facts == expected, task.name


def test_nominal_state_does_not_claim_what_the_scene_cannot_guarantee(beside_blocks):
    # clearance 10 cm: the gripper may be inside away_from's 15 cm radius, so away_from is not claimed
    text = BLOCKS.read_text().replace("clearance 15 cm", "clearance 10 cm")
    d = check_spec(beside_blocks(text, "near.sic")).domain
    facts = nominal_facts(d, d.tasks["InTowerOfTwo"])
    assert facts == {("released", ("grip",)), ("goal_on", ("b", "a"))}


def test_groundings_normal_form_helpers():
    assert G.negate(G.Distance(G.Point("g"), G.Point("o"), G.Interval(hi=0.075))).range == G.Interval(lo=0.075, lo_open=True)
    assert G.negate(G.Height(G.Point("o"), G.Interval(0.0, 1.0))) is None  # two pieces
    assert G.never_holds([G.Height(G.Point("o"), G.Interval(lo=0.1)), G.Height(G.Point("o"), G.Interval(hi=0.05))])
    assert G.never_holds([G.Height(G.Point("o"), G.Interval(lo=0.1))]) is None
    assert G.never_holds([G.Distance(G.Point("a"), G.Point("b"), G.Interval(hi=-0.01))])  # a distance is >= 0
    touch = G.Contact(G.Body("g", "left_finger"), G.Body("o"))
    assert G.contact_excludes(touch, G.Contact(G.Body("g"), G.ANY, False))
    assert not G.contact_excludes(touch, G.Contact(G.Body("g", "right_finger"), G.Body("x"), False))


def test_diagnostic_rendering_without_source_and_did_you_mean():
    d = Diagnostic("error", "something is wrong", ir.Span(path="/nope/x.sic", line=3, col=2, end_line=3, end_col=5))
    assert d.render() == "/nope/x.sic:3:2: error: something is wrong"  # unreadable source: no excerpt, no crash
    d2 = Diagnostic("warning", "careful", ir.Span(path="x.sic", line=1, col=3, end_line=1, end_col=6), ["a note"])
    assert d2.render({"x.sic": "ab cde\n"}).splitlines() == ["x.sic:1:3: warning: careful", "    ab cde", "      ^~~", "  note: a note"]
    assert render_all([d, d2], {"x.sic": "ab cde\n"}).endswith("1 error, 1 warning generated.")
    assert did_you_mean("close", ["close_to", "in_air"]) == "; did you mean `close_to`?"
    assert did_you_mean("zzz", ["close_to"]) == ""


def test_skill_hash_follows_the_skill_not_the_whole_spec(beside_blocks):
    from sicdsl.learning.skillset import skill_hash

    base = check_spec(BLOCKS)
    text = BLOCKS.read_text()
    # another operator's precondition changes and no training plan does (Reach without "finish one cube
    # before the next"): StackOn's and LiftUp's runs stay resumable
    quantifier = "forall c: cube. not grasped(g, c),  # ADDITION: nothing in the hand"
    assert quantifier in text and "       forall c: cube. (close_to(g, c) -> in_goal(c))\n" in text
    reach = check_spec(beside_blocks(text.replace(quantifier, "forall c: cube. not grasped(g, c)")
                                     .replace("       forall c: cube. (close_to(g, c) -> in_goal(c))\n", ""), "reach.sic"))
    assert reach.spec_hash() != base.spec_hash()
    assert skill_hash(reach, "StackOn") == skill_hash(base, "StackOn")
    assert skill_hash(reach, "LiftUp") == skill_hash(base, "LiftUp")
    assert skill_hash(reach, "Reach") != skill_hash(base, "Reach")
    # a grounding StackOn's goal uses changes: its hash changes
    goal = check_spec(beside_blocks(text.replace("distance(o.pos, o.goal) <= 5 cm", "distance(o.pos, o.goal) <= 4 cm"),
                                    "goal.sic"))
    assert skill_hash(goal, "StackOn") != skill_hash(base, "StackOn")
