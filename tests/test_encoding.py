"""Goal encodings and the goal-conditioned reward ("Goal-conditioned rewards (Definition 1)")."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import set_state, step

from compilers.dmc.tasks import effect_literals
from sicdsl.runtime.dmc import skill_task

OPERATORS = ("Reach", "LiftUp", "StackOn")


@pytest.fixture(scope="module")
def skill_tasks(checked):
    return {op: skill_task(checked, op, random=np.random.RandomState(5)) for op in OPERATORS}


def in_shrunk_goal_set(enc, s, g) -> bool:
    """Is `g` in the effects' goal set shrunk by ε (the set the desired-goal sampler draws from)?"""
    for sl in enc.slices:
        x = g[sl.start:sl.start + sl.dim]
        if sl.kind == "rel_ball" and not np.linalg.norm(x) <= sl.radius + 1e-12:
            return False
        if sl.kind == "abs_ball" and not np.linalg.norm(x - s.points[sl.rows[1]]) <= sl.radius + 1e-12:
            return False
        if sl.kind == "rel_shell" and not sl.lo - 1e-12 <= np.linalg.norm(x) <= sl.hi + 1e-12:
            return False
        if sl.kind in ("height", "scalar") and not sl.lo - 1e-12 <= x[0] <= sl.hi + 1e-12:
            return False
        if sl.kind == "contact" and x[0] != sl.lo:
            return False
    return True


def test_slices_per_grounding_form(skill_tasks):
    kinds = {op: [(s.literal, s.kind, s.dim, s.tol) for s in t.encoding.slices] for op, t in skill_tasks.items()}
    o = {op: t.start.binding["o"] for op, t in skill_tasks.items()}
    # close_to: an offset from the cube (moves with it); not away_from is implied by close_to: no slice
    assert kinds["Reach"] == [(f"close_to(grip, {o['Reach']})", "rel_ball", 3, 0.05)]
    # in_air: a height; grasped: one contact bit per finger; not released is implied by grasped
    assert kinds["LiftUp"] == [(f"in_air({o['LiftUp']})", "height", 1, 0.02),
                               (f"grasped(grip, {o['LiftUp']})", "contact", 1, 0.5),
                               (f"grasped(grip, {o['LiftUp']})", "contact", 1, 0.5)]
    # in_goal: the absolute goal position (blocks.sic asks for it within 2 cm); released: a contact bit;
    # not grasped is implied by released
    assert kinds["StackOn"] == [(f"in_goal({o['StackOn']})", "abs_ball", 3, 0.02),
                                ("released(grip)", "contact", 1, 0.5)]
    for t in skill_tasks.values():
        assert t.goal_dim == t.encoding.dim == sum(s.dim for s in t.encoding.slices)


@pytest.mark.parametrize("op", OPERATORS)
def test_desired_goals_lie_in_the_shrunk_goal_set(skill_tasks, op):
    task = skill_tasks[op]
    rng = np.random.default_rng(1)
    for _ in range(5):
        task.initialize_episode()
        s = task.rt.snap()
        assert in_shrunk_goal_set(task.encoding, s, task.desired)
        for _ in range(50):
            assert in_shrunk_goal_set(task.encoding, s, task.encoding.sample_desired(s, rng))


def test_spread_sets_the_radius_desired_goals_are_drawn_from(checked, skill_tasks):
    from compilers.dmc.encoding import EncodingError, GoalEncoding

    task = skill_tasks["StackOn"]
    task.initialize_episode()
    s = task.rt.snap()
    sl = task.encoding.slices[0]
    goal = s.points[sl.rows[1]]
    # blocks.sic: in_goal with { tol = 2 cm  spread = 0 cm }: every desired goal is the goal position itself
    assert sl.radius == 0.0
    rng = np.random.default_rng(0)
    for _ in range(20):
        np.testing.assert_array_equal(task.encoding.sample_desired(s, rng)[:3], goal)
    # the default is the whole shrunk ball (r - tol), a given spread replaces it, and spread + tol > r is refused
    pred = checked.domain.predicates["in_goal"]
    lits = [("in_goal", ("a",), True)]

    def with_fields(**fields):
        props = [type(pred.encoding[0])(name=k, value=type(pred.encoding[0].value)(value=v, span=pred.encoding[0].span),
                                        span=pred.encoding[0].span) for k, v in fields.items()]
        d = checked.domain.model_copy(deep=True)
        d.predicates["in_goal"] = pred.model_copy(update={"encoding": props})
        return GoalEncoding(d, lits, task.rt.idx)

    assert with_fields(tol=0.02).slices[0].radius == pytest.approx(0.03)
    assert with_fields(tol=0.02, spread=0.01).slices[0].radius == pytest.approx(0.01)
    with pytest.raises(EncodingError, match="spread 0.04 \\+ tol 0.02 exceeds the radius 0.05"):
        with_fields(tol=0.02, spread=0.04)


def test_close_to_goal_moves_with_the_cube(skill_tasks):
    task = skill_tasks["Reach"]
    task.initialize_episode()
    rt, o = task.rt, task.start.binding["o"]
    other = "b" if o == "a" else "a"
    far = np.array([-0.25, -0.25, 0.025]) if o == "a" else np.array([0.25, 0.25, 0.025])
    set_state(rt, (0.0, 0.0, 0.07), {o: (0.0, 0.0, 0.025), other: far})
    ag1 = task.encoding.achieved(rt.snap())
    set_state(rt, (0.1, -0.05, 0.07), {o: (0.1, -0.05, 0.025), other: far})
    ag2 = task.encoding.achieved(rt.snap())
    np.testing.assert_allclose(ag1, ag2, atol=1e-9)
    np.testing.assert_allclose(ag1, [0, 0, 0.045], atol=1e-9)


# ---- compute_reward ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("op", OPERATORS)
def test_compute_reward_is_vectorised_and_pure(skill_tasks, op):
    task = skill_tasks[op]
    enc = task.encoding
    rng = np.random.default_rng(2)
    task.initialize_episode()
    s = task.rt.snap()
    desired = np.stack([enc.sample_desired(s, rng) for _ in range(64)])
    # achieved: half of them at the goal (within ε), half perturbed far beyond it
    achieved = desired + rng.uniform(-1, 1, desired.shape) * 0.3 * np.array([sl.tol for sl in enc.slices for _ in range(sl.dim)])
    achieved[32:] += 1.0
    a0, d0 = achieved.copy(), desired.copy()
    r = task.compute_reward(achieved, desired, None)
    assert r.shape == (64,) and r.dtype == np.float64
    assert set(np.unique(r)) == {0.0, -1.0}
    np.testing.assert_array_equal(r[:32], 0.0)
    np.testing.assert_array_equal(r[32:], -1.0)
    # row by row gives the same numbers; infos do not matter (HER passes empty ones)
    rows = np.array([float(task.compute_reward(achieved[i], desired[i], None)) for i in range(64)])
    np.testing.assert_array_equal(rows, r)
    np.testing.assert_array_equal(task.compute_reward(achieved, desired, {}), r)
    np.testing.assert_array_equal(task.compute_reward(achieved, desired, [{}] * 64), r)
    # batches of batches (n_envs, batch, dim), as SB3's replay buffers pass them
    np.testing.assert_array_equal(task.compute_reward(achieved.reshape(4, 16, -1), desired.reshape(4, 16, -1), None),
                                  r.reshape(4, 16))
    # pure: inputs untouched, no state read (another episode changes nothing)
    np.testing.assert_array_equal(achieved, a0)
    np.testing.assert_array_equal(desired, d0)
    task.initialize_episode()
    np.testing.assert_array_equal(task.compute_reward(achieved, desired, None), r)


def test_reward_boundary_is_the_tolerance(skill_tasks):
    enc = skill_tasks["Reach"].encoding
    d = np.zeros(3)
    assert enc.compute_reward(np.array([0.05, 0, 0]), d) == 0.0
    assert enc.compute_reward(np.array([0.0501, 0, 0]), d) == -1.0
    enc = skill_tasks["LiftUp"].encoding
    d = np.array([0.1, 1.0, 1.0])
    assert enc.compute_reward(np.array([0.119, 1.0, 1.0]), d) == 0.0
    assert enc.compute_reward(np.array([0.1, 1.0, 0.0]), d) == -1.0  # one finger off: no grasp


# ---- reward 0 implies the effects ----------------------------------------------------------------------------
def _varied_states(task, rng):
    """States of one scene around the operator's effects: inside, on the border and outside of the goal set."""
    rt, o = task.rt, task.start.binding["o"]
    other = "b" if o == "a" else "a"
    idx = rt.idx
    s0 = rt.snap()
    cubes = {n: s0.points[idx.entity[n]].copy() for n in ("a", "b")}
    goal = rt.goals[idx.entity[o]].copy()
    out = []
    if task.op.name == "Reach":
        for _ in range(40):
            d = rng.normal(size=3)
            d[2] = abs(d[2]) + 0.1
            d *= rng.uniform(0.0, 0.13) / np.linalg.norm(d)
            set_state(rt, cubes[o] + d, cubes)
            step(rt, 1)
            out.append(rt.snap())
    elif task.op.name == "LiftUp":
        for _ in range(30):
            xy = cubes[o][:2]
            h = rng.uniform(0.025, 0.2)
            closed = rng.uniform() < 0.8
            set_state(rt, (xy[0], xy[1], h), {**cubes, o: (xy[0], xy[1], h)}, fingers=(0.024, 0.024) if closed else (0.05, 0.05),
                      finger_ctrl=0.0 if closed else None)
            step(rt, 6)
            out.append(rt.snap())
    else:
        for _ in range(30):
            err = np.zeros(3)
            err[:2] = rng.normal(size=2)
            err[:2] *= rng.uniform(0, 0.08) / np.linalg.norm(err[:2])
            held = rng.uniform() < 0.3
            grip_z = rng.uniform(0.0, 0.002) if held else rng.uniform(0.056, 0.12)
            set_state(rt, goal + err + (0, 0, grip_z), {**cubes, o: goal + err}, fingers=(0.024, 0.024) if held else (0.05, 0.05),
                      finger_ctrl=0.0 if held else None)
            step(rt, 6)
            out.append(rt.snap())
    # and a short random walk from the last state
    for _ in range(10):
        rt.apply_action(rng.uniform(-1, 1, 4))
        step(rt, 1)
        out.append(rt.snap())
    return out


@pytest.mark.parametrize("op", OPERATORS)
def test_reward_zero_implies_every_effect_literal(skill_tasks, op):
    """Sampled and relabelled goals (achieved goals of other states in the shrunk goal set): reward 0 => L has the effects."""
    task = skill_tasks[op]
    rng = np.random.default_rng(11)
    n_zero = n_zero_relabelled = n_minus = 0
    for _ in range(4):
        task.initialize_episode()
        enc, rt = task.encoding, task.rt
        effects = effect_literals(task.op, task.start.binding)
        states = _varied_states(task, rng)
        ags = np.stack([enc.achieved(s) for s in states])
        ok = np.array([all(((p, a) in rt.state(s)) == pos for p, a, pos in effects) for s in states])
        sampled = [enc.sample_desired(states[0], rng) for _ in range(20)]
        relabelled = [ag for ag, s in zip(ags, states) if in_shrunk_goal_set(enc, s, ag)]
        for goals, is_relabelled in ((sampled, False), (relabelled, True)):
            for g in goals:
                r = enc.compute_reward(ags, np.broadcast_to(g, ags.shape))
                bad = np.flatnonzero((r == 0.0) & ~ok)
                assert bad.size == 0, f"reward 0 for goal {g} but the effects fail in L: {rt.labeller.names(states[bad[0]])}"
                n_zero += int((r == 0).sum())
                n_zero_relabelled += int((r == 0).sum()) if is_relabelled else 0
                n_minus += int((r == -1).sum())
        # the state set straddles the goal set
        assert ok.any() and (~ok).any()
    assert n_zero >= 20 and n_minus >= 100
    # in_goal's default ε equals its radius, so its shrunk goal set is the goal point alone, which no achieved
    # goal hits: StackOn gets no relabelled goal inside it; the others do
    if all(sl.kind != "abs_ball" or sl.radius > 0 for sl in task.encoding.slices):
        assert n_zero_relabelled >= 10
    else:
        assert n_zero_relabelled == 0


def test_scalar_goal_encoding_reads_the_literals_binding(tmp_path, blocks_path):
    """A scalar grounding (`g.opening >= 6 cm`) is evaluated for the literal's gripper, not for the name `g`."""
    import shutil

    from compilers.dmc.encoding import GoalEncoding
    from compilers.dmc.tasks import SceneRuntime
    from sicdsl.language.checker import check_spec

    shutil.copy(blocks_path, tmp_path / "blocks.sic")
    (tmp_path / "hand.sic").write_text('import "blocks.sic"\npredicate open_hand(g: gripper) := g.opening >= 6 cm\n')
    rt = SceneRuntime(check_spec(tmp_path / "hand.sic"), "InTowerOfTwo")
    enc = GoalEncoding(rt.domain, [("open_hand", ("grip",), True)], rt.idx)
    assert [(s.kind, s.dim) for s in enc.slices] == [("scalar", 1)]
    rng = np.random.default_rng(0)
    for opening, is_open in ((0.04, True), (0.02, False)):
        set_state(rt, (0.0, 0.0, 0.3), {"a": (0.1, 0.1, 0.025), "b": (-0.1, 0.1, 0.025)}, fingers=(opening, opening))
        s = rt.snap()
        np.testing.assert_allclose(enc.achieved(s), [2 * opening])
        assert ("open_hand(grip)" in rt.labeller.names(s)) == is_open
        g = enc.sample_desired(s, rng)
        assert 0.07 <= g[0] <= 0.17  # 6 cm shrunk by the default 1 cm
        assert enc.compute_reward(enc.achieved(s), g) == (0.0 if abs(2 * opening - g[0]) <= 0.01 else -1.0)


def test_effects_without_a_goal_encoding_are_rejected_clearly(tmp_path, blocks_path):
    import shutil

    from compilers.dmc.encoding import EncodingError, GoalEncoding
    from compilers.dmc.tasks import SceneRuntime
    from sicdsl.language.checker import check_spec

    shutil.copy(blocks_path, tmp_path / "blocks.sic")
    (tmp_path / "odd.sic").write_text(
        'import "blocks.sic"\n'
        "predicate high_or_near(g: gripper, o: cube) := height(o.pos) >= 10 cm or distance(g.pos, o.pos) <= 5 cm\n")
    checked = check_spec(tmp_path / "odd.sic")
    rt = SceneRuntime(checked, "InTowerOfTwo")
    with pytest.raises(EncodingError, match=r"`high_or_near\(grip, a\)` has no goal encoding"):
        GoalEncoding(rt.domain, [("high_or_near", ("grip", "a"), True)], rt.idx)
    with pytest.raises(EncodingError, match=r"`not grasped\(grip, a\)` has no goal encoding: only the negation of a single"):
        # the negation of a conjunction (two finger contacts) is a disjunction: no goal encoding
        GoalEncoding(rt.domain, [("grasped", ("grip", "a"), False)], rt.idx)
    # not close_to alone: the complement of a ball, a shell around the cube
    enc = GoalEncoding(rt.domain, [("close_to", ("grip", "a"), False)], rt.idx)
    assert [s.kind for s in enc.slices] == ["rel_shell"]
