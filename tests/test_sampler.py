"""L⁻¹ and the skills' initial and goal sets ("Labelling L and reverse labelling L⁻¹", "Tests")."""

from __future__ import annotations

import shutil
from collections import Counter

import numpy as np
import pytest
from conftest import step

from compilers.dmc.sampler import SamplerError
from compilers.dmc.tasks import effect_literals
from sicdsl.language import formulas as F
from sicdsl.planning import skill_starts
from sicdsl.runtime.dmc import skill_task

OPERATORS = ("Reach", "LiftUp", "StackOn")
N_STARTS = 200  # enough starts that every start of every operator is drawn


def _holds(rt, lits, state=None):
    state = rt.state() if state is None else state
    return [F.literal_str(lit) for lit in lits if ((lit[0], lit[1]) in state) != lit[2]]


@pytest.fixture(scope="module")
def skill_tasks(checked):
    return {op: skill_task(checked, op, random=np.random.RandomState(17)) for op in OPERATORS}


def test_skill_starts_follow_the_training_plan(checked):
    """Initial sets come from InTowerOfTwo's plan: StackOn of the upper cube starts with the lower one placed."""
    for op in OPERATORS:
        starts = skill_starts(checked, op)
        assert {st.task for st in starts} == {"InTowerOfTwo"}
        assert {st.binding["o"] for st in starts} == {"a", "b"}
    stack_b = next(st for st in skill_starts(checked, "StackOn") if st.binding["o"] == "b")
    assert {("in_air", ("b",), True), ("grasped", ("grip", "b"), True), ("in_goal", ("a",), True)} <= set(stack_b.literals)
    stack_a = next(st for st in skill_starts(checked, "StackOn") if st.binding["o"] == "a")
    assert ("in_goal", ("a",), True) not in stack_a.literals


@pytest.mark.parametrize("op", OPERATORS)
def test_initial_states_satisfy_the_preconditions_and_are_not_goals(skill_tasks, op):
    """200 sampled initial states: preconditions hold by L after settling; the goal encoding says -1."""
    task = skill_tasks[op]
    operator = task.op
    bindings = Counter()
    for k in range(N_STARTS):
        task.initialize_episode()
        rt, st = task.rt, task.start
        # the sampler settled the scene; settle again with the controls held: nothing may change
        step(rt, rt.sampler.settle_steps)
        state = rt.state()
        assert not _holds(rt, st.literals, state), f"sample {k}: {st.action} start literals fail"
        failing = [f for f in operator.pre if not F.holds(f, state, st.binding, rt.objs)]
        assert not failing, f"sample {k}: precondition of {st.action} fails: {failing}; L = {sorted(state)}"
        # not yet achieved: -1 for the episode's desired goal and for fresh ones
        s = rt.snap()
        assert task.get_reward() == -1.0
        ag = task.encoding.achieved(s)
        rng = np.random.default_rng(k)
        dg = np.stack([task.encoding.sample_desired(s, rng) for _ in range(8)])
        assert np.all(task.encoding.compute_reward(np.broadcast_to(ag, dg.shape), dg) == -1.0)
        # and the effects do not all hold yet
        assert _holds(rt, effect_literals(operator, st.binding), state)
        bindings[st.binding["o"]] += 1
    assert set(bindings) == {"a", "b"}  # both plan steps of the operator are sampled


def _effect_state(task, rng, hold_goals=True):
    """Realise the operator's effects (with the placed cubes of its start) in the episode's scene."""
    rt, st = task.rt, task.start
    lits = effect_literals(task.op, st.binding)
    if hold_goals:
        lits += [lit for lit in st.literals if lit[0] == "in_goal" and lit[2]]
    pl = rt.sampler.realise(rt.physics, lits, rng, scene=rt.placement, what="test")
    rt.set_goals(pl)
    return lits


def test_stackon_effect_states_get_reward_zero(skill_tasks):
    """StackOn: the cube at its goal (on the lower cube for `b`), the gripper open and away: reward 0."""
    task = skill_tasks["StackOn"]
    seen = set()
    for k in range(12):
        task.initialize_episode()
        rng = np.random.default_rng(100 + k)
        lits = _effect_state(task, rng)
        rt = task.rt
        step(rt, 5)
        assert not _holds(rt, lits)
        s = rt.snap()
        ag = task.encoding.achieved(s)
        for _ in range(5):
            assert task.encoding.compute_reward(ag, task.encoding.sample_desired(s, rng)) == 0.0
        seen.add(task.start.binding["o"])
    assert seen == {"a", "b"}


def test_stackon_released_above_the_goal_gets_reward_zero(skill_tasks):
    """By hand: the cube resting in its goal, the opened gripper just above it, not touching it."""
    from conftest import set_state

    task = skill_tasks["StackOn"]
    while task.start.binding["o"] != "a":
        task.initialize_episode()
    rt = task.rt
    goal = rt.goals[rt.idx.entity["a"]].copy()
    other = goal + np.array([0.2 if goal[0] < 0 else -0.2, 0.0, 0.0])
    set_state(rt, goal + (0, 0, 0.06), {"a": goal + (0.005, -0.004, 0.0), "b": other})
    step(rt, 10)
    state = rt.state()
    assert {("in_goal", ("a",)), ("released", ("grip",))} <= state and ("grasped", ("grip", "a")) not in state
    s = rt.snap()
    assert task.encoding.compute_reward(task.encoding.achieved(s), task.desired) == 0.0
    # the same cube still held by the gripper: not released, -1
    set_state(rt, goal + (0, 0, 0.005), {"a": goal + (0, 0, 0.005), "b": other}, fingers=(0.024, 0.024), finger_ctrl=0.0)
    step(rt, 10)
    assert ("grasped", ("grip", "a")) in rt.state()
    assert task.encoding.compute_reward(task.encoding.achieved(rt.snap()), task.desired) == -1.0


def test_liftup_grasp_at_the_desired_height_gets_reward_zero(skill_tasks):
    task = skill_tasks["LiftUp"]
    for k in range(10):
        task.initialize_episode()
        enc = task.encoding  # built per episode, for the episode's binding
        rng = np.random.default_rng(200 + k)
        lits = _effect_state(task, rng, hold_goals=False)  # a grasp in the air
        rt = task.rt
        desired = enc.sample_desired(rt.snap(), rng)
        h = desired[enc.slices[0].start]
        assert 0.07 <= h <= 0.17  # in_air's 5 cm, shrunk by its 2 cm tolerance
        # carry the grasp to the desired height
        rt.physics.data.ctrl[rt.idx.ctrl_xyz[2]] = h
        step(rt, 20)
        assert not _holds(rt, lits)
        s = rt.snap()
        assert abs(s.points[rt.idx.entity[task.start.binding["o"]], 2] - h) < 0.02
        assert enc.compute_reward(enc.achieved(s), desired) == 0.0
        # the same grasp far below the desired height is not the goal
        rt.physics.data.ctrl[rt.idx.ctrl_xyz[2]] = h + 0.1
        step(rt, 20)
        assert enc.compute_reward(enc.achieved(rt.snap()), desired) == -1.0


def test_reach_at_the_desired_offset_gets_reward_zero(skill_tasks):
    from conftest import set_state

    task = skill_tasks["Reach"]
    for k in range(10):
        task.initialize_episode()
        enc = task.encoding  # built per episode, for the episode's binding
        rt, o = task.rt, task.start.binding["o"]
        rng = np.random.default_rng(300 + k)
        desired = enc.sample_desired(rt.snap(), rng)
        off = desired.copy()
        assert np.linalg.norm(off) <= 0.025 + 1e-12  # 7.5 cm shrunk by 5 cm
        off[2] = abs(off[2])  # the open fingers around the cube, not through the table
        s = rt.snap()
        cubes = {n: s.points[rt.idx.entity[n]].copy() for n in ("a", "b")}
        set_state(rt, cubes[o] + off, cubes)
        step(rt, 10)
        s = rt.snap()
        state = rt.state(s)
        assert ("close_to", ("grip", o)) in state and ("away_from", ("grip", o)) not in state
        assert enc.compute_reward(enc.achieved(s), off) == 0.0


@pytest.mark.parametrize("op", OPERATORS)
def test_realised_effects_hold_by_labelling(skill_tasks, op):
    task = skill_tasks[op]
    rng = np.random.default_rng(7)
    for _ in range(6):
        task.initialize_episode()
        lits = _effect_state(task, rng)
        assert not _holds(task.rt, lits)


def test_realise_places_supports_first(runtimes):
    """The goal literals of a tower: the sampler builds it bottom up, so it stands after settling."""
    rt = runtimes("InTowerOfThree")
    lits = [("in_goal", (o,), True) for o in ("c", "b", "a")]  # given top first
    rng = np.random.default_rng(0)
    for _ in range(5):
        pl = rt.sampler.realise(rt.physics, lits, rng)
        rt.set_goals(pl)
        step(rt, 10)
        s = rt.snap()
        z = [s.points[rt.idx.entity[o], 2] for o in ("a", "b", "c")]
        np.testing.assert_allclose(z, [0.025, 0.075, 0.125], atol=0.004)
        assert {("in_goal", (o,)) for o in "abc"} <= rt.state()


# ---- errors ----------------------------------------------------------------------------------------------------
def _spec(tmp_path, blocks_path, body: str):
    shutil.copy(blocks_path, tmp_path / "blocks.sic")
    p = tmp_path / "variant.sic"
    p.write_text('import "blocks.sic"\n' + body)
    return p


def test_unrealisable_start_literal_names_it(tmp_path, blocks_path):
    """in_air at 1 m is above the gripper's workspace: StackOn's start (a cube in the air) never holds."""
    from sicdsl.runtime.env import make_env

    p = _spec(tmp_path, blocks_path, "replace predicate in_air(o: cube) := height(o.pos) >= 1 m\n")
    env = make_env(p, skill="StackOn", seed=0)
    n = env.runtime.sampler.attempts
    with pytest.raises(SamplerError) as e:
        env.reset(seed=0)
    msg = str(e.value)
    assert "in_air(" in msg and f"held in 0 of {n} attempts" in msg
    assert "StackOn" in msg


def test_unrealisable_effect_names_it(tmp_path, blocks_path):
    """The same spec: LiftUp's effect in_air cannot be realised either, and the error says which literal."""
    from compilers.dmc.tasks import SceneRuntime
    from sicdsl.language.checker import check_spec

    p = _spec(tmp_path, blocks_path, "replace predicate in_air(o: cube) := height(o.pos) >= 1 m\n")
    rt = SceneRuntime(check_spec(p), "InTowerOfTwo")
    rt.sampler.attempts = 5
    with pytest.raises(SamplerError, match=r"`in_air\(a\)`.*held in 0 of 5 attempts"):
        rt.sampler.realise(rt.physics, [("in_air", ("a",), True), ("grasped", ("grip", "a"), True)],
                           np.random.default_rng(0))


def test_contradictory_literals_name_the_one_that_never_held(runtimes):
    rt = runtimes("InTowerOfTwo")
    rt.sampler.attempts, saved = 4, rt.sampler.attempts
    try:
        with pytest.raises(SamplerError, match=r"held in 0 of 4 attempts"):
            rt.sampler.realise(rt.physics, [("close_to", ("grip", "a"), True), ("away_from", ("grip", "a"), True)],
                               np.random.default_rng(0))
    finally:
        rt.sampler.attempts = saved


def test_init_region_too_small_for_its_separation_names_the_object(tmp_path, blocks_path):
    """A region with room for its bodies only in its corners (the checker rejects one with none at all) fails
    at sampling, with the body named."""
    from compilers.dmc.tasks import SceneRuntime
    from sicdsl.language.checker import check_spec

    text = (blocks_path.read_text().split("task InTowerOfTwo {", 1)[1].split("task InTowerOfThree", 1)[0]
            .replace("place a, b on table within (0 +- 15 cm, 0 +- 15 cm)", "place a, b on table within (0 +- 2.85 cm, 0 +- 2.85 cm)"))
    assert "(0 +- 2.85 cm, 0 +- 2.85 cm) separation 8 cm" in text
    p = _spec(tmp_path, blocks_path, "replace task InTowerOfTwo {" + text)
    rt = SceneRuntime(check_spec(p), "InTowerOfTwo")
    with pytest.raises(SamplerError, match=r"`b` could not be placed 8 cm from the other bodies"):
        rt.sampler.sample_scene(np.random.default_rng(0), tries=20)


def test_goals_drawn_on_the_table_keep_the_separation_from_one_another(checked):
    """InTwoTower draws both towers' bases in overlapping boxes (x within -7 ± 6 and 7 ± 6 cm): they keep the
    layout's 8 cm, while the pyramid's second base, set 5.5 cm from the first, stays where the layout says."""
    from compilers.dmc.tasks import EvalTask

    two = EvalTask(checked, "InTwoTower", random=np.random.RandomState(0))
    gaps = []
    for seed in range(60):
        two.reseed(seed)
        two.initialize_episode()
        g = {n: two.rt.goals[two.rt.idx.entity[n]] for n in ("a", "c")}
        gaps.append(float(np.linalg.norm(g["a"][:2] - g["c"][:2])))
    assert min(gaps) >= 0.08
    pyr = EvalTask(checked, "InPyramid", random=np.random.RandomState(0))
    pyr.initialize_episode()
    a, b = (pyr.rt.goals[pyr.rt.idx.entity[n]] for n in ("a", "b"))
    assert np.linalg.norm(a - b) == pytest.approx(0.055)
