"""`side:` effects: literals an action leaves that the planner counts on and the skill is not trained for
(specs/blocks_goalframe_no_reach_retreat.sic: StackOn leaves the gripper at the cube it placed)."""

from __future__ import annotations

from pathlib import Path

import pytest

from compilers.dmc.tasks import effect_literals
from compilers.pddl import domain_pddl
from sicdsl.language import formulas as F
from sicdsl.language.checker import check_spec
from sicdsl.language.formatter import format_spec
from sicdsl.language.parser import parse_text
from sicdsl.learning.skillset import skill_dims
from sicdsl.planning import plan_task

SPECS = Path(__file__).resolve().parents[1] / "specs"


@pytest.fixture(scope="module")
def retreat():
    return check_spec(SPECS / "blocks_goalframe_no_reach_retreat.sic")


def test_side_clause_parses_formats_and_extends():
    text = "operator Op(g: gripper, o: cube) {\n  eff: in_air(o)\n  side: close_to(g, o),\n        not away_from(g, o)\n}\n"
    op = parse_text(text).items[0]
    assert [str(x) for x in op.eff] == ["in_air(o)"]
    assert [str(x) for x in op.side] == ["close_to(g, o)", "not away_from(g, o)"]
    assert format_spec(parse_text(text), text) == text


def test_side_effects_reach_the_planner_but_not_the_skills_goal(retreat, checked):
    stack = retreat.domain.operators["StackOn"]
    assert [str(x) for x in stack.side] == ["not away_from(g, o)"]
    b = {"g": "grip", "o": "a"}
    assert ("away_from", ("grip", "a"), False) not in effect_literals(stack, b)
    assert skill_dims(retreat, "StackOn")["goal_dim"] == skill_dims(checked, "StackOn")["goal_dim"]
    after = F.apply(stack, b, {("away_from", ("grip", "a")), ("grasped", ("grip", "a"))})
    assert ("away_from", ("grip", "a")) not in after and ("grasped", ("grip", "a")) not in after
    action = domain_pddl(retreat.domain).split("(:action StackOn")[1].split("(:action")[0]
    assert "(not (away_from ?g ?o))" in action


def test_the_planner_retreats_from_each_placed_cube_before_the_next(retreat):
    plan = plan_task(retreat.domain, "InTowerOfThree").plan
    assert [a[0] for a in plan] == ["LiftUp", "StackOn", "Retreat"] * 2 + ["LiftUp", "StackOn"]
    assert [a for a in plan if a[0] == "Retreat"] == [("Retreat", "grip", "a"), ("Retreat", "grip", "b")]


def test_a_universal_side_effect_applies_to_every_object_of_its_type(retreat):
    op = retreat.domain.operators["Retreat"]
    assert [str(x) for x in op.side] == ["forall c: cube. away_from(g, c)", "forall c: cube. not close_to(g, c)"]
    objs = {"gripper": ["grip"], "cube": ["a", "b", "c"]}
    after = F.apply(op, {"g": "grip", "o": "b"}, {("close_to", ("grip", "a")), ("close_to", ("grip", "b"))}, objs)
    assert after == {("away_from", ("grip", x)) for x in "abc"}
    assert effect_literals(op, {"g": "grip", "o": "b"}) == [("away_from", ("grip", "b"), True), ("close_to", ("grip", "b"), False)]
    with pytest.raises(ValueError, match="needs the task's objects"):
        F.apply(op, {"g": "grip", "o": "b"}, set())


def test_retreat_starts_within_15_cm_of_its_cube(retreat):
    """L⁻¹ realises `not away_from(g, o)`, a far condition negated, like a close_to of radius 15 cm."""
    import numpy as np

    import sicdsl

    env = sicdsl.make_env(SPECS / "blocks_goalframe_no_reach_retreat.sic", skill="Retreat", seed=0, checked=retreat)
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        rt, o = env.task.rt, env.task.start.action[2]
        assert np.linalg.norm(obs["observation"][:3] - rt.snap().points[rt.idx.entity[o]]) < 0.15
