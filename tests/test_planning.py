"""Planning blocks.sic with Fast Downward: lengths, executability by one gripper, goal order, no dead ends."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from sicdsl.language.checker import check_spec
from sicdsl.language.nominal import nominal_facts
from sicdsl.planning import PlanningError, PlanResult, plan_task

SPECS = Path(__file__).resolve().parents[1] / "specs"
LENGTHS = {"InTowerOfTwo": 6, "InTowerOfThree": 9, "InPyramid": 9, "InTwoTower": 12}
MODES = ("satisficing", "optimal")


@pytest.fixture(scope="module")
def blocks():
    return check_spec(SPECS / "blocks.sic").domain


@pytest.fixture(scope="module")
def plans(blocks) -> dict[tuple[str, str], PlanResult]:
    return {(t, m): plan_task(blocks, t, mode=m) for t in LENGTHS for m in MODES}


def cubes_in_order(plan) -> list[str]:
    """The cube of each Reach / LiftUp / StackOn triple; fails unless the plan is such triples."""
    assert len(plan) % 3 == 0, plan
    order = []
    for i in range(0, len(plan), 3):
        (r, g1, c1), (l, g2, c2), (s, g3, c3) = plan[i:i + 3]
        assert (r, l, s) == ("Reach", "LiftUp", "StackOn"), plan
        assert g1 == g2 == g3 == "grip" and c1 == c2 == c3, plan
        order.append(c1)
    return order


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("task", list(LENGTHS))
def test_plan_lengths(plans, task: str, mode: str):
    r = plans[(task, mode)]
    assert len(r.plan) == LENGTHS[task]
    assert r.task == task and r.planner.startswith("fast-downward") and r.seconds > 0


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("task", list(LENGTHS))
def test_each_cube_is_finished_before_the_next_and_goal_order_holds(blocks, plans, task: str, mode: str):
    order = cubes_in_order(plans[(task, mode)].plan)
    t = blocks.tasks[task]
    assert sorted(order) == sorted(o.name for o in t.objects if o.type == "cube")  # every cube exactly once
    for fact in t.facts:  # goal_on(top, base): base is placed before top
        top, base = fact.args
        assert order.index(base) < order.index(top), (fact, order)


def test_plan_result_json(plans):
    j = plans[("InTowerOfTwo", "satisficing")].to_json()
    assert set(j) == {"task", "plan", "planner", "seconds"}
    assert j["plan"][0] == ["Reach", "grip", "a"] and all(isinstance(a, list) for a in j["plan"])


def test_no_dead_end_in_the_band_between_close_to_and_away_from(blocks):
    """The gripper 7.5-15 cm from every cube: neither away_from nor close_to holds."""
    for task in ("InTowerOfThree", "InPyramid"):
        nominal = nominal_facts(blocks, blocks.tasks[task])
        band = {f for f in nominal if f[0] != "away_from"}
        assert band != nominal and not any(f[0] == "close_to" for f in band)
        r = plan_task(blocks, task, init=band)
        assert len(r.plan) == LENGTHS[task]
        cubes_in_order(r.plan)


def test_replanning_from_a_midway_state(blocks):
    """After a is placed and the gripper is near b (L(s) of a physical state), the plan goes on from there."""
    state = {("in_goal", ("a",)), ("in_air", ("a",)), ("close_to", ("grip", "b")), ("released", ("grip",)),
             ("away_from", ("grip", "c"))}
    r = plan_task(blocks, "InTowerOfThree", init=state)
    assert r.plan == [("LiftUp", "grip", "b"), ("StackOn", "grip", "b"),
                      ("Reach", "grip", "c"), ("LiftUp", "grip", "c"), ("StackOn", "grip", "c")]


def test_unreachable_goal_names_the_task_and_the_unmet_literal(tmp_path: Path):
    shutil.copy(SPECS / "blocks.sic", tmp_path / "blocks.sic")
    spec = tmp_path / "stuck.sic"
    spec.write_text(
        'import "blocks.sic"\n\n'
        "task HoldAndPlace {\n  objects {\n    grip: gripper\n    a: cube\n  }\n"
        "  init {\n    place a on table within (0 +- 15 cm, 0 +- 15 cm)\n"
        "    place grip within (0 +- 10 cm, 0 +- 10 cm, 20 cm +- 5 cm) clearance 15 cm\n  }\n"
        "  layout {\n    a on table within (0 +- 15 cm, 0 +- 15 cm)\n  }\n"
        "  goal: in_goal(a), grasped(grip, a)\n}\n")
    d = check_spec(spec).domain
    with pytest.raises(PlanningError) as e:
        plan_task(d, "HoldAndPlace")
    msg = str(e.value)
    assert "task `HoldAndPlace` has no plan" in msg and "grasped(grip, a)" in msg and "in_goal(a)" in msg
    # a literal that already holds is not named
    with pytest.raises(PlanningError) as e2:
        plan_task(d, "HoldAndPlace", init={("in_goal", ("a",)), ("released", ("grip",))})
    assert "grasped(grip, a)" in str(e2.value) and "in_goal(a)" not in str(e2.value)


def test_no_reach_plans_two_actions_per_cube():
    d = check_spec(SPECS / "blocks_no_reach.sic").domain
    for task, n in LENGTHS.items():
        plan = plan_task(d, task).plan
        assert len(plan) == 2 * n // 3
        for i in range(0, len(plan), 2):
            (l, _, c1), (s, _, c2) = plan[i:i + 2]
            assert (l, s) == ("LiftUp", "StackOn") and c1 == c2
        order = [a[2] for a in plan[::2]]
        for fact in d.tasks[task].facts:
            assert order.index(fact.args[1]) < order.index(fact.args[0])
