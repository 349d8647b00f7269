"""Executor tests: scripted skills chained on real physics.

The scripted Reach/LiftUp/StackOn controllers read the same skill observation as learned skills. Recorders
around them check that each skill sees its bound cube (and its context slots); the tests knock cubes about
through physics.data to exercise the settle window, re-planning and dead ends.
"""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from compilers.dmc.tasks import episode_steps
from sicdsl.chaining.executor import EpisodeResult, Executor, SkillOutcome, summarize
from sicdsl.chaining.scripted import blocks_skills

TASK = "InTowerOfTwo"
SEEDS = (1, 2, 3)  # seeds whose scenes start with neither cube in its goal: the full 6-step plan


# ---- helpers -------------------------------------------------------------------

def body_pos(rt, name: str) -> np.ndarray:
    return rt.physics.data.xpos[rt.physics.model.name2id(name, "body")].copy()


class Recorder:
    """Wraps a scripted controller: asserts the observation's object slots are the right cubes, records calls."""

    def __init__(self, op: str, inner, rt, calls: list):
        self.op, self.inner, self.rt, self.calls = op, inner, rt, calls

    def cube_at(self, pos: np.ndarray) -> str | None:
        for b in self.rt.idx.bodies:
            if np.allclose(pos, body_pos(self.rt, b.name), atol=1e-9):
                return b.name
        return None

    def act(self, obs: dict) -> np.ndarray:
        o = obs["observation"]
        np.testing.assert_allclose(o[0:3], self.rt.physics.data.site_xpos[self.rt.idx.pinch_site], atol=1e-9)
        cube = self.cube_at(o[10:13])
        assert cube is not None, f"{self.op}: first object slot {o[10:13]} is no cube's position"
        # position relative to the gripper, the last 3 numbers of the slot
        np.testing.assert_allclose(o[22:25], o[10:13] - o[0:3], atol=1e-9)
        self.calls.append((self.op, cube, o.copy()))
        return self.inner.act(obs)


def recorded_skills(rt, calls: list, skills: dict | None = None) -> dict:
    skills = skills or blocks_skills()
    return {op: Recorder(op, s, rt, calls) for op, s in skills.items()}


def runs(items):
    """Collapse consecutive repeats."""
    out = []
    for x in items:
        if not out or out[-1] != x:
            out.append(x)
    return out


def free_spot(rt, avoid: list[np.ndarray], clearance: float = 0.1) -> np.ndarray:
    """A table position in the init box at least `clearance` (xy) from every point of `avoid`."""
    best, best_d = None, -1.0
    for x in np.linspace(-0.15, 0.15, 13):
        for y in np.linspace(-0.15, 0.15, 13):
            p = np.array([x, y])
            d = min(np.linalg.norm(p - q[:2]) for q in avoid)
            if d > best_d:
                best, best_d = p, d
    assert best_d >= clearance, "no free spot on the table"
    return np.array([best[0], best[1], rt.idx.half[1]])


def move_cube(rt, name: str, pos: np.ndarray) -> None:
    """Teleport a cube (upright, at rest) and recompute positions and contacts."""
    i = [b.name for b in rt.idx.bodies].index(name)
    qa, va = rt.idx.free_qpos[i], rt.idx.free_qvel[i]
    d = rt.physics.data.ptr
    d.qpos[qa:qa + 3] = pos
    d.qpos[qa + 3:qa + 7] = (1.0, 0.0, 0.0, 0.0)
    d.qvel[va:va + 6] = 0.0
    mujoco.mj_forward(rt.physics.model.ptr, d)


def knock_off(rt, name: str) -> None:
    """Move cube `name` to a free table spot away from its goal, the other cubes and the gripper."""
    idx = rt.idx
    avoid = [rt.goals[idx.entity[name]], body_pos(rt, idx.grip)]
    avoid += [body_pos(rt, b.name) for b in idx.bodies if b.name != name]
    move_cube(rt, name, free_spot(rt, avoid))
    assert ("in_goal", (name,)) not in rt.state()


class Null:
    """A skill that holds still."""

    def act(self, obs):
        return np.array([0.0, 0.0, 0.0, 1.0])


# ---- chaining scripted skills ------------------------------------------------------

@pytest.fixture(scope="module")
def closed_runs(checked):
    """Closed-loop episodes of the scripted skills, with the recorders' calls."""
    out = []
    for seed in SEEDS:
        calls: list = []
        ex = Executor(checked, TASK, {})
        ex.skills = recorded_skills(ex.rt, calls)
        out.append((ex.run(seed), calls, ex))
    return out


def test_scripted_closed_loop_succeeds(closed_runs):
    for r, _, _ in closed_runs:
        assert r.success, (r.seed, r.failure)
        assert r.failure is None
        assert r.replans == []
        assert r.plan == [["Reach", "grip", "a"], ["LiftUp", "grip", "a"], ["StackOn", "grip", "a"],
                          ["Reach", "grip", "b"], ["LiftUp", "grip", "b"], ["StackOn", "grip", "b"]]
        assert [o.action for o in r.outcomes] == r.plan
        assert all(o.success and o.missing == [] for o in r.outcomes)
        assert r.completed_subtasks == len(r.plan)


def test_each_skill_gets_its_bound_objects(closed_runs, checked):
    for r, calls, ex in closed_runs:
        # the sequence of (operator, cube in the first slot) is the plan's
        assert runs([(op, cube) for op, cube, _ in calls]) == [(a[0], a[2]) for a in r.plan]
        # one policy call per counted step, none during the settle windows
        for op in ("Reach", "LiftUp", "StackOn"):
            assert sum(1 for c in calls if c[0] == op) == sum(o.steps for o in r.outcomes if o.action[0] == op)
        assert r.env_steps > sum(o.steps for o in r.outcomes)  # settling is stepped too
        # context slots: Reach sees the nearest other cube (its one slot); StackOn(b) sees a below it
        for op, cube, o in calls:
            if op == "Reach":
                assert o.shape == (40,), "Reach: gripper (10) + its cube and one context slot (15 each)"
                assert np.any(o[25:40] != 0.0)
            if op == "StackOn":
                if cube == "a":
                    assert np.all(o[25:55] == 0.0), "StackOn(a) has no cube below"
                else:
                    assert np.any(o[25:28] != 0.0) and np.all(o[40:55] == 0.0)


def test_context_slot_positions(checked):
    """The context slots hold the other cube's position (checked against physics at the step of the call)."""
    calls: list = []
    ex = Executor(checked, TASK, {})
    seen = []

    class Check(Recorder):
        def act(self, obs):
            o = obs["observation"]
            if self.op in ("Reach", "StackOn"):
                seen.append((self.op, self.cube_at(o[10:13]), self.cube_at(o[25:28])))
            return super().act(obs)

    ex.skills = {op: Check(op, s, ex.rt, calls) for op, s in blocks_skills().items()}
    r = ex.run(SEEDS[0])
    assert r.success, r.failure
    assert {(op, c, x) for op, c, x in seen if op == "Reach"} == {("Reach", "a", "b"), ("Reach", "b", "a")}
    assert {(op, c, x) for op, c, x in seen if op == "StackOn"} == {("StackOn", "a", None), ("StackOn", "b", "a")}


def test_skills_stop_early_once_effects_hold(closed_runs, checked):
    for r, _, _ in closed_runs:
        for o in r.outcomes:
            budget = episode_steps(checked, checked.domain.operators[o.action[0]])
            assert o.steps < budget, o


def test_skill_that_never_achieves_runs_its_whole_budget(checked):
    ex = Executor(checked, TASK, {**blocks_skills(), "Reach": Null()}, mode="open")
    r = ex.run(SEEDS[0])
    assert not r.success
    assert len(r.outcomes) == 1
    o = r.outcomes[0]
    assert o.action == ["Reach", "grip", "a"] and not o.success
    assert o.steps == episode_steps(checked, checked.domain.operators["Reach"])
    assert "close_to(grip, a)" in o.missing
    assert "did not achieve" in r.failure and "Reach(grip, a)" in r.failure
    assert r.completed_subtasks == 0


def test_scripted_open_loop_succeeds(checked):
    ex = Executor(checked, TASK, blocks_skills(), mode="open")
    for seed in SEEDS[:2]:
        r = ex.run(seed)
        assert r.success, r.failure
        assert r.replans == [] and r.completed_subtasks == 6


# ---- success after the settle window ------------------------------------------------

class KnockAfterRelease:
    """Frame hook: once StackOn(b)'s effects hold and the skill has handed over (a frame without a policy
    call: the runner is settling passively), knock b off (inside the settle window)."""

    def __init__(self, ex, calls):
        self.ex, self.calls = ex, calls
        self.held_at_call = None
        self.prev_calls = None
        self.knocked_in_settle = None

    def __call__(self, physics):
        if self.knocked_in_settle is not None or not self.calls or self.calls[-1][:2] != ("StackOn", "b"):
            return
        rt = self.ex.rt
        n_calls = len(self.calls)
        if self.held_at_call is None:
            state = rt.state()
            if ("in_goal", ("b",)) in state and ("released", ("grip",)) in state and ("grasped", ("grip", "b")) not in state:
                self.held_at_call = self.prev_calls = n_calls
            return
        if n_calls != self.prev_calls:  # the skill still acts: it keeps its effects for the hold window itself
            self.prev_calls = n_calls
            return
        self.knocked_in_settle = n_calls >= self.held_at_call
        knock_off(rt, "b")


@pytest.mark.parametrize("mode", ["open", "closed"])
def test_knocked_off_after_release_is_no_success(checked, mode):
    calls: list = []
    ex = Executor(checked, TASK, {}, mode=mode, max_replans=2)
    hook = KnockAfterRelease(ex, calls)
    ex.runner.frame_hook = hook
    ex.skills = recorded_skills(ex.rt, calls)
    r = ex.run(SEEDS[0])
    assert hook.knocked_in_settle is True, "the knock must come after the effects held, while settling"
    stack_b = [o for o in r.outcomes if o.action == ["StackOn", "grip", "b"]]
    assert not stack_b[0].success
    assert "in_goal(b)" in stack_b[0].missing
    if mode == "open":
        assert not r.success
        assert "StackOn(grip, b)" in r.failure and "in_goal(b)" in r.failure
        assert r.completed_subtasks == 5
    else:
        assert r.replans and "in_goal(b)" in r.replans[0]["reason"] and r.replans[0]["kind"] == "missed"
        assert r.replans[0]["after"] == ["StackOn", "grip", "b"]


# ---- re-planning and dead ends --------------------------------------------------

class DisturbAfter(Executor):
    """Changes the scene (`disturb`) right after `action` ran the first time; `disturbed` says it did."""

    def __init__(self, *args, after: tuple, **kw):
        super().__init__(*args, **kw)
        self.after, self.disturbed = list(after), False

    def disturb(self, out) -> None:
        raise NotImplementedError

    def run_skill(self, action):
        out = super().run_skill(action)
        if not self.disturbed and list(action) == self.after:
            self.disturb(out)
            self.disturbed = True
        return out


class KnockAfter(DisturbAfter):
    """Knocks cube `victim` off (teleports it away from its goal) right after `action` ran the first time."""

    def __init__(self, *args, victim: str, **kw):
        super().__init__(*args, **kw)
        self.victim = victim

    def disturb(self, out) -> None:
        assert out.success, out
        knock_off(self.rt, self.victim)


def test_closed_loop_replans_after_lower_cube_knocked_off(checked):
    ex = KnockAfter(checked, TASK, blocks_skills(), after=("StackOn", "grip", "a"), victim="a")
    r = ex.run(SEEDS[0])
    assert ex.disturbed
    assert r.replans, r.failure
    rp = r.replans[0]
    assert rp["after"] == ["StackOn", "grip", "a"]
    assert "in_goal(a)" in rp["reason"] and "undone" in rp["reason"] and rp["kind"] == "undone"
    assert rp["new_plan"][0] == ["Reach", "grip", "a"]
    assert rp["env_steps"] <= r.env_steps
    assert r.success, r.failure
    assert r.outcomes[3].action == ["Reach", "grip", "a"]  # executed the new plan
    assert r.plan[3] == ["Reach", "grip", "b"]  # the first plan is kept as it was


def test_open_loop_fails_after_lower_cube_knocked_off(checked):
    ex = KnockAfter(checked, TASK, blocks_skills(), mode="open", after=("StackOn", "grip", "a"), victim="a")
    r = ex.run(SEEDS[0])
    assert ex.disturbed
    assert not r.success
    assert r.replans == []
    assert r.failure and "in_goal" in r.failure
    assert r.completed_subtasks >= 3


class KnockAtFinalSettle(Executor):
    """Knocks b off its goal when the executor starts judging the task goal after the last skill."""

    knocked = False

    def _goal_missing_after_settle(self):
        if not self.knocked:
            knock_off(self.rt, "b")
            self.knocked = True
        return super()._goal_missing_after_settle()


def test_task_goal_judged_after_settling(checked):
    r = KnockAtFinalSettle(checked, TASK, blocks_skills(), mode="open").run(SEEDS[0])
    assert all(o.success for o in r.outcomes) and len(r.outcomes) == 6
    assert not r.success
    assert r.failure == "task goal not held after settling: in_goal(b)"
    # closed loop re-plans from the settled state instead of giving up
    r = KnockAtFinalSettle(checked, TASK, blocks_skills()).run(SEEDS[0])
    assert r.replans
    assert r.replans[0]["after"] == ["StackOn", "grip", "b"]
    assert r.replans[0]["reason"] == "task goal not held after settling: in_goal(b)"
    assert r.replans[0]["kind"] == "not held"
    assert r.replans[0]["new_plan"][0] == ["Reach", "grip", "b"]
    assert r.success, r.failure


class MoveGripAfter(DisturbAfter):
    """Right after `action` first ran, teleports the gripper's pinch point 6 cm above cube `over` (close to
    it), or, with no cube, 20 cm up from where it is."""

    def __init__(self, *args, over: str | None = None, **kw):
        super().__init__(*args, **kw)
        self.over = over

    def disturb(self, out) -> None:
        assert out.success, out
        rt, d = self.rt, self.rt.physics.data.ptr
        pinch = rt.physics.data.site_xpos[rt.idx.pinch_site].copy()
        target = body_pos(rt, self.over) + (0.0, 0.0, 0.06) if self.over else pinch + (0.0, 0.0, 0.2)
        d.qpos[rt.idx.grip_qpos] += target - pinch
        d.ctrl[rt.idx.ctrl_xyz] = d.qpos[rt.idx.grip_qpos]
        d.qvel[:] = 0.0
        mujoco.mj_forward(rt.physics.model.ptr, d)


def test_a_replan_that_only_leaves_out_steps_is_dropped_and_one_that_adds_steps_invalid(checked):
    from sicdsl.chaining.handoff import solved_first_try

    # the gripper brought to b once a is placed: Reach(b) is not needed, the plan goes on without it
    ex = MoveGripAfter(checked, TASK, blocks_skills(), after=("StackOn", "grip", "a"), over="b")
    r = ex.run(SEEDS[0])
    assert ex.disturbed and r.success, r.failure
    assert [rp["kind"] for rp in r.replans] == ["dropped"]
    assert "Reach(grip, b) no longer applies" in r.replans[0]["reason"]
    assert r.replans[0]["new_plan"] == [["LiftUp", "grip", "b"], ["StackOn", "grip", "b"]]
    assert solved_first_try(r)  # no skill failed: the first try stands
    # the gripper taken away from a after Reach(a): LiftUp(a) no longer applies, and the new plan reaches again
    ex = MoveGripAfter(checked, TASK, blocks_skills(), after=("Reach", "grip", "a"))
    r = ex.run(SEEDS[0])
    assert ex.disturbed and r.success, r.failure
    assert [rp["kind"] for rp in r.replans] == ["invalid"]
    assert "LiftUp(grip, a) no longer applies" in r.replans[0]["reason"]
    assert r.replans[0]["new_plan"][0] == ["Reach", "grip", "a"]
    assert not solved_first_try(r)


def test_dead_end_ends_the_episode_with_its_reason(checked):
    """Holding b in the air while a is knocked off its goal: no operator applies (StackOn(b) needs a placed)."""
    ex = KnockAfter(checked, TASK, blocks_skills(), after=("LiftUp", "grip", "b"), victim="a")
    r = ex.run(SEEDS[0])
    assert ex.disturbed
    assert not r.success
    assert r.replans == []
    assert "no plan" in r.failure and "LiftUp(grip, b)" in r.failure and "in_goal(a)" in r.failure
    assert "grasped(grip, b)" in r.failure  # the observed state is reported
    assert len(r.outcomes) == 5
    assert summarize([r])["failure_census"] == {"no plan from the observed state": 1}


class ThrowOff(KnockAfter):
    """Throws cube `victim` off the table (onto the floor beside it) right after `action` ran the first time."""

    def disturb(self, out) -> None:
        move_cube(self.rt, self.victim, np.array([0.8, 0.0, -0.3]))


@pytest.mark.parametrize("mode", ["open", "closed"])
def test_a_cube_off_the_table_ends_the_episode_with_that_reason(checked, mode):
    ex = ThrowOff(checked, TASK, blocks_skills(), mode=mode, after=("Reach", "grip", "a"), victim="b")
    r = ex.run(SEEDS[0])
    assert ex.disturbed and not r.success
    assert r.failure == "b fell off the table during Reach(grip, a)"
    assert len(r.outcomes) == 1 and r.outcomes[0].success  # Reach itself succeeded; nothing after it ran
    assert summarize([r])["failure_census"] == {"fell off the table": 1}


def test_replan_budget_is_bounded(checked):
    ex = Executor(checked, TASK, {**blocks_skills(), "Reach": Null()}, max_replans=2, stop_on_repeat=False)
    r = ex.run(SEEDS[0])
    assert not r.success
    assert len(r.replans) == 2
    assert all("Reach(grip, a)" in rp["reason"] and "close_to(grip, a)" in rp["reason"] for rp in r.replans)
    assert "re-plan budget (2)" in r.failure
    assert len(r.outcomes) == 3


def test_a_skill_failing_twice_from_the_same_state_ends_the_episode(checked):
    ex = Executor(checked, TASK, {**blocks_skills(), "Reach": Null()}, max_replans=100)
    r = ex.run(SEEDS[0])
    assert not r.success
    assert len(r.replans) == 1 and len(r.outcomes) == 2
    # blocks.sic has no other way: a gripper close to b while a is not placed is a dead end
    assert "twice from the same observed state, and no plan starts otherwise" in r.failure and "Reach(grip, a)" in r.failure


def test_a_skill_failing_twice_is_replaced_by_another_plan_where_there_is_one():
    """With the recovery operators, LiftUp failing twice beside a cube is followed by Retreat (then Reach and
    LiftUp again from another approach), not by a third LiftUp from the same state."""
    from pathlib import Path

    from sicdsl.language.checker import check_spec

    recovery = check_spec(Path(__file__).resolve().parents[1] / "specs" / "blocks_recovery.sic")
    skills = {**blocks_skills(), "LiftUp": Null(), "Retreat": Null(), "PutDown": Null()}
    ex = Executor(recovery, TASK, skills, max_replans=3)
    r = ex.run(SEEDS[0])
    assert not r.success
    assert [o.action[0] for o in r.outcomes[:4]] == ["Reach", "LiftUp", "LiftUp", "Retreat"]
    after_twice = r.replans[1]
    assert "twice from the same observed state" in after_twice["reason"]
    assert after_twice["new_plan"][:3] == [["Retreat", "grip", "a"], ["Reach", "grip", "a"], ["LiftUp", "grip", "a"]]


def test_default_budgets_grow_with_the_task(checked):
    two, four = Executor(checked, TASK, {}), Executor(checked, "InTwoTower", {})
    assert (two.max_replans, four.max_replans) == (6, 12)
    assert four.step_budget == 2 * two.step_budget


def test_step_budget_is_bounded(checked):
    ex = Executor(checked, TASK, {**blocks_skills(), "Reach": Null()}, max_replans=100, step_budget=120, stop_on_repeat=False)
    r = ex.run(SEEDS[0])
    assert not r.success
    assert "step budget" in r.failure
    assert r.env_steps <= 120 + 4 * ex.runner.settle_window  # the budget bounds the skills' steps


# ---- summaries and JSON ----------------------------------------------------------

def _ep(success, plan_len, completed, failure=None, outcomes=(), replans=(), steps=100):
    return EpisodeResult(TASK, 0, success, [["Reach", "grip", "a"]] * plan_len, list(outcomes), list(replans), failure,
                         steps, completed)


def test_summarize():
    fail = SkillOutcome(["StackOn", "grip", "b"], False, 50, ["in_goal(b)"])
    results = [
        _ep(True, 6, 6),
        _ep(True, 3, 3),  # a cube started in its goal: a shorter plan, all done
        _ep(False, 6, 5, "skill StackOn(grip, b) did not achieve in_goal(b)", [fail]),
        _ep(False, 6, 0, "re-plan budget (6) exhausted; last reason: x", replans=[{"reason": "x"}] * 6),
        _ep(False, 6, 2, "no plan from the observed state after LiftUp(grip, b) (goal undone: in_goal(a))"),
        _ep(False, 6, 2, "skill Reach(grip, b) did not achieve close_to(grip, b)"),
    ]
    s = summarize(results)
    assert s["episodes"] == 6
    assert 0.0 <= s["success_rate"] <= 1.0 and math.isclose(s["success_rate"], 2 / 6)
    p = s["progressive_completion"]
    assert len(p) == 6
    assert all(0.0 <= x <= 1.0 for x in p)
    assert all(a >= b for a, b in zip(p, p[1:])), p
    assert p[-1] >= s["success_rate"]  # a successful episode completed every subtask
    assert math.isclose(p[0], 5 / 6)
    assert s["failure_census"] == {"did not achieve": 2, "re-plan budget": 1, "no plan from the observed state": 1}
    assert sum(s["failure_census"].values()) == sum(not r.success for r in results)
    assert s["failed_skills"] == {"StackOn": 1} and s["failed_fluents"] == {"in_goal(b)": 1}
    assert math.isclose(s["replans_per_episode"], 1.0)
    assert math.isclose(s["env_steps_per_episode"], 100.0)
    json.dumps(s)


def test_summarize_real_episodes(closed_runs, checked):
    results = [r for r, _, _ in closed_runs]
    results.append(Executor(checked, TASK, {**blocks_skills(), "Reach": Null()}, mode="open").run(SEEDS[0]))
    s = summarize(results)
    p = s["progressive_completion"]
    assert all(a >= b for a, b in zip(p, p[1:]))
    assert math.isclose(s["success_rate"], len(SEEDS) / (len(SEEDS) + 1))
    assert s["failure_census"] == {"did not achieve": 1}
    assert p == [len(SEEDS) / (len(SEEDS) + 1)] * 6


def _check_type(value, spec, where):
    if isinstance(spec, dict):
        assert isinstance(value, dict), where
        assert set(value) == set(spec), (where, set(value) ^ set(spec))
        for k, v in spec.items():
            _check_type(value[k], v, f"{where}.{k}")
    elif isinstance(spec, list):
        assert isinstance(value, list), where
        for i, x in enumerate(value):
            _check_type(x, spec[0], f"{where}[{i}]")
    else:
        assert isinstance(value, spec) and not (spec is int and isinstance(value, bool)), (where, type(value))


ACTION = [str]
OUTCOME = {"action": ACTION, "success": bool, "steps": int, "missing": [str]}
REPLAN = {"after": ACTION, "reason": str, "kind": str, "env_steps": int, "new_plan": [ACTION]}
EPISODE = {"task": str, "seed": int, "success": bool, "plan": [ACTION], "outcomes": [OUTCOME], "replans": [REPLAN],
           "failure": (str, type(None)), "env_steps": int, "completed_subtasks": int}


def test_episode_json_schema(closed_runs, checked):
    ex = KnockAfter(checked, TASK, blocks_skills(), after=("StackOn", "grip", "a"), victim="a")
    knocked = ex.run(SEEDS[0])
    dead = KnockAfter(checked, TASK, blocks_skills(), after=("LiftUp", "grip", "b"), victim="a").run(SEEDS[0])
    for r in [closed_runs[0][0], knocked, dead]:
        j = r.to_json()
        j = json.loads(json.dumps(j))  # serialisable, and the same after a round trip
        assert j == r.to_json()
        _check_type(j, EPISODE, "episode")
        assert j["task"] == TASK and j["seed"] == r.seed
        assert all(len(a) == 3 for a in j["plan"])
        assert (j["failure"] is None) == j["success"]
        assert all(rp["kind"] in ("missed", "undone", "not held", "invalid", "dropped") for rp in j["replans"])
    assert knocked.to_json()["replans"][0]["kind"] == "undone"
    assert dead.to_json()["failure"]


class SlowApproach:
    """Glides the pinch point straight at its cube, 5 mm per step: it crosses close_to's 7.5 cm edge well
    before the 5 cm of Reach's goal, so the two stop rules end it at different places."""

    def act(self, obs: dict) -> np.ndarray:
        o = obs["observation"]
        d = o[10:13] - o[0:3]
        return np.concatenate([0.1 * d / max(np.linalg.norm(d), 1e-9), [1.0]])


@pytest.mark.parametrize("stop, lo, hi", [("effects", 0.05, 0.075), ("goal", 0.0, 0.05)])
def test_stop_rule_goal_or_effects(checked, stop, lo, hi):
    ex = Executor(checked, TASK, blocks_skills(), stop=stop)
    ex.runner.hold_steps = 1  # hand over at once: the place where the stop rule ended the skill is measured
    ex.task.reseed(SEEDS[0])
    ex.task.initialize_episode()
    rt = ex.rt
    assert ex.runner.missing([("close_to", ("grip", "a"), True)]), "the gripper starts away from a"
    out = ex.runner.run_skill(("Reach", "grip", "a"), SlowApproach())
    assert out.success
    pinch = rt.physics.data.site_xpos[rt.idx.pinch_site]
    assert lo < np.linalg.norm(pinch - body_pos(rt, "a")) <= hi


class ApproachThenWait:
    """Glides to within 4 cm of its cube, then holds still; records the distance it saw at each call."""

    def __init__(self):
        self.seen: list[float] = []

    def act(self, obs: dict) -> np.ndarray:
        o = obs["observation"]
        d = o[10:13] - o[0:3]
        self.seen.append(float(np.linalg.norm(d)))
        if self.seen[-1] <= 0.04:
            return np.array([0.0, 0.0, 0.0, 1.0])
        return np.concatenate([0.1 * d / max(np.linalg.norm(d), 1e-9), [1.0]])


def test_skill_keeps_control_for_the_hold_window_after_its_goal(checked):
    """Once at its goal, a skill acts `hold_steps` (default: the settle window) more steps with its effects
    holding before the runner takes over and settles the scene (a StackOn stopped the instant it let go left
    a gripper hovering against the cube)."""
    ex = Executor(checked, TASK, blocks_skills())
    assert ex.runner.hold_steps == ex.runner.settle_window == 10
    ex.task.reseed(SEEDS[0])
    ex.task.initialize_episode()
    skill = ApproachThenWait()
    out = ex.runner.run_skill(("Reach", "grip", "a"), skill)
    assert out.success
    # the effects held over 10 consecutive steps of the skill's own actions: the step that reached the goal
    # (5 cm) and 9 more, whose calls saw the goal reached
    at_goal = [d for d in skill.seen if d <= 0.05]
    assert len(at_goal) == 9
    assert out.steps == len(skill.seen)


@pytest.mark.parametrize("stop", ["goal", "effects"])
def test_effects_holding_when_the_budget_runs_out_count_after_settling(checked, stop):
    """A hold window longer than the budget: the skill runs out of steps with its effects holding, and is
    judged by them after settling under either stop rule."""
    ex = Executor(checked, TASK, blocks_skills(), stop=stop)
    ex.runner.hold_steps = 10_000
    ex.task.reseed(SEEDS[0])
    ex.task.initialize_episode()
    out = ex.runner.run_skill(("Reach", "grip", "a"), ApproachThenWait())
    assert out.success and out.missing == []
    assert out.steps == episode_steps(checked, checked.domain.operators["Reach"])
