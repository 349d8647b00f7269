"""L against hand-computed distances and contacts on constructed states ("Labelling L").

blocks.sic: close_to <= 7.5 cm and away_from >= 15 cm of the pinch point from a cube's centre; in_air: the
centre 5 cm above the tabletop; in_goal: the centre within 5 cm of the goal; grasped: both fingers touch the
cube; released: the gripper touches no object (the table is not one).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import labels, set_state, step

FAR = {"b": (-0.25, -0.25, 0.025)}  # b out of the way, resting on the table


def _grasp(rt, o="a", z=0.10, xy=(0.0, 0.0), others=None):
    """The cube between the open fingers at height z, fingers commanded closed, then settled."""
    cubes = {"a": (0.2, -0.2, 0.025), "b": (-0.25, -0.25, 0.025)}
    cubes.update(others or {})
    cubes[o] = (xy[0], xy[1], z)
    set_state(rt, (xy[0], xy[1], z), cubes, fingers=(0.024, 0.024), finger_ctrl=0.0)
    step(rt, 15)


# ---- distances -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("offset,close,away", [
    ((0, 0, 0.05), True, False),
    ((0.07, 0, 0), True, False),
    ((0.04, 0.04, 0.04), True, False),        # 6.93 cm
    ((0, 0.08, 0), False, False),             # the band between the radii: neither holds
    ((0.06, 0.08, 0), False, False),          # 10 cm
    ((0, 0, 0.14), False, False),
    ((0.1, 0.1, 0.049), False, False),        # 14.93 cm
    ((0.1, 0.1, 0.06), False, True),          # 15.6 cm
    ((0, 0, 0.3), False, True),
])
def test_close_to_and_away_from_at_known_distances(rt2, offset, close, away):
    cube = np.array([0.0, 0.0, 0.025])
    grip = cube + np.array(offset, dtype=float)
    set_state(rt2, grip, {"a": cube, **FAR})
    s = rt2.snap()
    assert np.linalg.norm(s.points[0] - s.points[1]) == pytest.approx(np.linalg.norm(offset), abs=1e-9)
    got = labels(rt2)
    assert ("close_to(grip, a)" in got) == close
    assert ("away_from(grip, a)" in got) == away


def test_labelling_agrees_with_numpy_on_random_states(rt2):
    """Random poses (read without stepping): every fluent equals its hand-computed definition."""
    rng = np.random.default_rng(3)
    idx = rt2.idx
    goals = {"a": np.array([0.1, 0.05, 0.025]), "b": np.array([0.1, 0.05, 0.075])}
    for n, g in goals.items():
        rt2.goals[idx.entity[n]] = g
    seen = set()
    n_close = n_band = 0
    for k in range(200):
        cubes = {"a": rng.uniform([-0.3, -0.3, 0.025], [0.3, 0.3, 0.12]),
                 "b": rng.uniform([-0.3, -0.3, 0.025], [0.3, 0.3, 0.12])}
        if k % 2:  # near a: above it, inside and outside the close_to radius
            grip = cubes["a"] + rng.uniform([-0.06, -0.06, 0.055], [0.06, 0.06, 0.1])
        else:
            grip = rng.uniform([-0.3, -0.3, 0.15], [0.3, 0.3, 0.4])
        if np.linalg.norm(cubes["a"][:2] - cubes["b"][:2]) < 0.08:
            continue
        # the fingertips stay above the cubes' tops, so no contact is involved
        if any(np.linalg.norm(grip[:2] - c[:2]) < 0.15 and grip[2] - c[2] < 0.055 for c in cubes.values()):
            continue
        set_state(rt2, grip, cubes)
        got = labels(rt2)
        expect = {"released(grip)"}
        for n, c in cubes.items():
            d = np.linalg.norm(grip - c)
            if d <= 0.075:
                expect.add(f"close_to(grip, {n})")
            if d >= 0.15:
                expect.add(f"away_from(grip, {n})")
            if c[2] >= 0.05:
                expect.add(f"in_air({n})")
            if np.linalg.norm(c - goals[n]) <= 0.05:
                expect.add(f"in_goal({n})")
        assert got == expect
        seen |= expect
        d = np.linalg.norm(grip - cubes["a"])
        n_close += d <= 0.075
        n_band += 0.075 < d < 0.15
    # the sample exercised every fluent except the contact ones
    assert {"close_to(grip, a)", "away_from(grip, a)", "away_from(grip, b)", "in_air(a)", "in_goal(b)", "released(grip)"} <= seen
    assert n_close > 10 and n_band > 10


# ---- in_air ----------------------------------------------------------------------------------------------------
def test_in_air_lifted_resting_and_stacked(rt2):
    # resting on the table: centre at 2.5 cm
    set_state(rt2, (0, 0, 0.3), {"a": (0, 0, 0.025), **FAR})
    step(rt2, 20)
    z = rt2.snap().points[1, 2]
    assert "in_air(a)" not in labels(rt2)
    assert abs(z - 0.05) >= 0.01  # the resting state is clear of the threshold
    # resting on another cube: centre at 7.5 cm, which blocks.sic documents as in_air
    set_state(rt2, (0.2, 0.2, 0.3), {"a": (0, 0, 0.025), "b": (0, 0, 0.0755)})
    step(rt2, 25)
    s = rt2.snap()
    assert s.points[2, 2] == pytest.approx(0.075, abs=0.003)
    assert np.linalg.norm(s.vel[1:]) < 0.01  # at rest
    got = labels(rt2)
    assert "in_air(b)" in got and "in_air(a)" not in got
    assert abs(s.points[2, 2] - 0.05) >= 0.01
    # lifted in a grasp
    _grasp(rt2, "a", z=0.12)
    s = rt2.snap()
    assert s.points[1, 2] > 0.1
    assert "in_air(a)" in labels(rt2)


# ---- in_goal ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("goal_offset,expect", [
    ((0.025, 0, 0), True),     # error = the half-size: 2.5 cm < 5 cm
    ((0, 0, 0.025), True),
    ((0.03, 0.0399, 0), True),  # 4.99 cm
    ((0.06, 0, 0), False),
    ((0, 0.04, 0.04), False),  # 5.66 cm
])
def test_in_goal_at_known_errors(rt2, goal_offset, expect):
    cube = np.array([0.05, 0.0, 0.025])
    set_state(rt2, (0.0, 0.2, 0.3), {"a": cube, **FAR})
    rt2.goals[rt2.idx.entity["a"]] = cube + np.array(goal_offset)
    assert ("in_goal(a)" in labels(rt2)) == expect


def test_in_goal_of_a_cube_resting_at_its_goal_is_clear_of_the_threshold(rt2):
    """Released on its goal on top of another cube, the settled error is far below 5 cm."""
    goal_a, goal_b = np.array([0.0, 0.0, 0.025]), np.array([0.0, 0.0, 0.075])
    rt2.goals[rt2.idx.entity["a"]], rt2.goals[rt2.idx.entity["b"]] = goal_a, goal_b
    set_state(rt2, (0.0, 0.0, 0.3), {"a": goal_a + (0.004, -0.003, 0), "b": goal_b + (0.003, 0.004, 0.001)})
    step(rt2, 25)
    s = rt2.snap()
    got = labels(rt2)
    assert {"in_goal(a)", "in_goal(b)"} <= got
    for e, g in ((1, goal_a), (2, goal_b)):
        assert abs(np.linalg.norm(s.points[e] - g) - 0.05) >= 0.01


# ---- contacts --------------------------------------------------------------------------------------------------
def test_grasped_with_both_fingers(rt2):
    _grasp(rt2, "a", z=0.10)
    s = rt2.snap()
    got = labels(rt2)
    assert "grasped(grip, a)" in got
    assert "released(grip)" not in got
    assert "grasped(grip, b)" not in got
    # the hand-computed reference: the finger pads are on the cube's faces
    assert s.fingers == pytest.approx([0.025, 0.025], abs=0.002)
    # resting configuration of a grasp: the pinch is at the cube's centre, far from both distance thresholds
    d = np.linalg.norm(s.points[0] - s.points[1])
    assert d <= 0.075 - 0.01 and "close_to(grip, a)" in got


def test_one_finger_touching_is_not_a_grasp(rt2):
    # open fingers (5 cm each); the left pad (on +y) rests against the cube's +y face, the right one is 5 cm away
    set_state(rt2, (0.0, -0.0255, 0.03), {"a": (0, 0, 0.025), **FAR})
    step(rt2, 3)
    got = labels(rt2)
    assert "grasped(grip, a)" not in got
    assert "released(grip)" not in got  # the finger touches an object
    C, part = rt2.snap().contacts, rt2.idx.part
    assert C[part["grip.left_finger"], part["a"]] and not C[part["grip.right_finger"], part["a"]]


def test_touching_only_the_table_is_released(rt2):
    """The table is not an object: a gripper pressing on the table has released."""
    set_state(rt2, (0.0, 0.2, 0.024), {"a": (0, 0, 0.025), **FAR})
    step(rt2, 3)
    C, part = rt2.snap().contacts, rt2.idx.part
    assert C[part["grip.left_finger"], part["table"]] or C[part["grip.right_finger"], part["table"]]
    got = labels(rt2)
    assert "released(grip)" in got
    assert not any(f.startswith("grasped") for f in got)


def test_palm_touching_a_cube_is_not_released(rt2):
    """`contact(g, any)` covers every part of the gripper, the palm included."""
    # the palm's bottom face is 2.5 cm above the pinch point; put it on a's top face, fingers wide open beside it
    set_state(rt2, (0.0, 0.0, 0.025 - 0.0002), {"a": (0, 0, 0.025), **FAR})
    rt2.physics.data.ctrl[rt2.idx.ctrl_xyz[2]] = 0.015  # press down: fingers on the table, palm on the cube
    step(rt2, 3)
    C, part = rt2.snap().contacts, rt2.idx.part
    assert C[part["grip.palm"], part["a"]]
    assert "released(grip)" not in labels(rt2)


def test_labeller_is_compiled_for_every_binding(rt2, checked):
    lab = rt2.labeller
    names = {f"{p}({', '.join(a)})" for p, a in lab.fluents}
    assert names == {"away_from(grip, a)", "away_from(grip, b)", "close_to(grip, a)", "close_to(grip, b)",
                     "in_air(a)", "in_air(b)", "grasped(grip, a)", "grasped(grip, b)", "released(grip)",
                     "in_goal(a)", "in_goal(b)"}
    assert lab.fallback == []  # every blocks.sic grounding is in constraint form: no interpreted fluent


def test_groundings_outside_constraint_form_are_interpreted(tmp_path, blocks_path):
    """An `or` grounding goes to the interpreter, a scalar term (tilt) to the compiled program; both agree with numpy."""
    import shutil

    from compilers.dmc.tasks import SceneRuntime
    from sicdsl.language.checker import check_spec

    shutil.copy(blocks_path, tmp_path / "blocks.sic")
    (tmp_path / "extra.sic").write_text(
        'import "blocks.sic"\n'
        "predicate high_or_near(g: gripper, o: cube) := height(o.pos) >= 10 cm or distance(g.pos, o.pos) <= 5 cm\n"
        "predicate level(o: cube) := o.tilt <= 0.2 rad\n")
    rt = SceneRuntime(check_spec(tmp_path / "extra.sic"), "InTowerOfTwo")
    assert {rt.labeller.fluents[fi] for fi, _, _ in rt.labeller.fallback} == {
        ("high_or_near", ("grip", "a")), ("high_or_near", ("grip", "b"))}
    tilt = 0.3  # about x
    q = (np.cos(tilt / 2), np.sin(tilt / 2), 0.0, 0.0)
    set_state(rt, (0.0, 0.0, 0.065), {"a": (0.0, 0.0, 0.025), "b": (0.2, 0.0, 0.15)}, quats={"b": q})
    got = labels(rt)
    assert "high_or_near(grip, a)" in got      # 4 cm away
    assert "high_or_near(grip, b)" in got      # 15 cm high
    assert "level(a)" in got and "level(b)" not in got
    set_state(rt, (0.0, 0.0, 0.3), {"a": (0.0, 0.0, 0.025), "b": (0.2, 0.0, 0.025)})
    got = labels(rt)
    assert not any(f.startswith("high_or_near") for f in got)
    assert {"level(a)", "level(b)"} <= got
