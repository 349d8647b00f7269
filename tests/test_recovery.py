"""Recovery operators: `train_from: preconditions`, and specs/blocks_recovery.sic's Retreat and PutDown."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import sicdsl
from sicdsl.planning import NoStartsError
from sicdsl.language import formulas as F
from sicdsl.language.checker import check_spec
from sicdsl.language.nominal import nominal_facts
from sicdsl.learning.skillset import skill_hash
from sicdsl.planning import PlanningError, plan_task
from sicdsl.planning import skill_starts

SPECS = Path(__file__).resolve().parents[1] / "specs"


@pytest.fixture(scope="module")
def recovery():
    return check_spec(SPECS / "blocks_recovery.sic")


def test_preconditions_give_every_applicable_state_along_the_plans(recovery):
    d = recovery.domain
    task = d.tasks["InTowerOfTwo"]
    plan = plan_task(d, "InTowerOfTwo").plan
    states = F.progress(d, task, nominal_facts(d, task), plan)
    objs = F.objects_by_type(task)
    for op_name in ("Retreat", "PutDown"):
        starts = skill_starts(recovery, op_name)
        op = d.operators[op_name]
        got = {(st.step, st.action) for st in starts}
        want = {(i, (op_name, "grip", o)) for i, s in enumerate(states) for o in ("a", "b")
                if F.applicable(op, {"g": "grip", "o": o}, s, objs)}
        assert got == want and len(starts) == len(got)
    # Retreat: after each Reach and StackOn (close to the cube), PutDown: after each LiftUp (holding it)
    assert sorted({st.step for st in skill_starts(recovery, "Retreat")}) == [1, 3, 4, 6]
    assert [(st.step, st.action[2]) for st in skill_starts(recovery, "PutDown")] == [(2, "a"), (5, "b")]
    # the literals realised for PutDown at step 5: b held in the air, a at its goal
    lits = skill_starts(recovery, "PutDown")[1].literals
    assert ("grasped", ("grip", "b"), True) in lits and ("in_air", ("b",), True) in lits and ("in_goal", ("a",), True) in lits


def test_an_operator_no_plan_uses_asks_for_train_from(tmp_path):
    spec = tmp_path / "retreat.sic"
    spec.write_text(f'import "{SPECS / "blocks.sic"}"\n'
                    "operator Retreat(g: gripper, o: cube) {\n  pre: close_to(g, o)\n  eff: away_from(g, o), not close_to(g, o)\n}\n")
    with pytest.raises(NoStartsError, match=r"never appears in the plans .*`train_from: preconditions`"):
        skill_starts(check_spec(spec), "Retreat")


def test_recovery_operators_leave_the_other_skills_alone(recovery):
    framed = check_spec(SPECS / "blocks_goalframe.sic")
    for op in ("Reach", "LiftUp", "StackOn"):  # blocks_goalframe's skills load unchanged
        assert skill_hash(recovery, op) == skill_hash(framed, op)


def test_dead_ends_of_the_paper_domain_have_plans(recovery, checked):
    """Holding b while a was knocked off its goal; close to b, which missed its goal: no plan without them."""
    held = {("away_from", ("grip", "a")), ("close_to", ("grip", "b")), ("grasped", ("grip", "b")), ("in_air", ("b",))}
    near = {("close_to", ("grip", "b")), ("released", ("grip",)), ("away_from", ("grip", "a"))}
    for state, first in ((held, ("PutDown", "grip", "b")), (near, ("Retreat", "grip", "b"))):
        with pytest.raises(PlanningError):
            plan_task(checked.domain, "InTowerOfTwo", init=state)
        plan = plan_task(recovery.domain, "InTowerOfTwo", init=state).plan
        assert plan[0] == first and plan[-1] == ("StackOn", "grip", "b")


def test_put_down_is_asked_for_a_height_the_cube_can_rest_at(recovery):
    """`not in_air(o)` reads height < 5 cm; with span 10 cm the desired range would reach 7 cm below the table."""
    env = sicdsl.make_env(SPECS / "blocks_recovery.sic", skill="PutDown", seed=0, checked=recovery)
    enc = env.task.encoding
    (sl,) = [s for s in enc.slices if s.kind == "height"]
    assert (sl.lo, sl.hi) == pytest.approx((0.025, 0.03))  # the cube's half size .. 5 cm - tol
    for seed in range(3):
        o, _ = env.reset(seed=seed)
        assert 0.025 <= o["desired_goal"][sl.start] <= 0.03
        assert o["achieved_goal"][sl.start] >= 0.05  # starts in the air, held
    assert env.compute_reward(np.array(o["achieved_goal"]), o["desired_goal"]) == -1.0

