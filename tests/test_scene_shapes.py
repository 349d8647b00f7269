"""Bodies beyond the cube and the gripper described in the spec: what the scene compiles, what L reads and
what a skill observes. The checker's messages for bad uses are in tests/malformed."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from compilers.dmc.scene import FINGER_RANGE, MAX_DISPLACEMENT, build_scene
from compilers.dmc.state import GRIPPER_OBS, OBJECT_OBS, cylinder_rotation, write_obs
from compilers.dmc.tasks import SceneRuntime
from sicdsl.language import bodies
from sicdsl.language.checker import check_spec
from sicdsl.language.scenelimits import FINGER_FORCE, WORKSPACE_HI, WORKSPACE_LO

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = ROOT / "specs" / "blocks.sic"
CANS = ROOT / "examples" / "tray" / "cans.sic"


def _spec(tmp_path: Path, text: str, name: str = "s.sic"):
    p = tmp_path / name
    p.write_text(f'import "{BLOCKS}"\n' + text)
    return check_spec(p)


def _teleport(rt: SceneRuntime, name: str, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
    i = [b.name for b in rt.idx.bodies].index(name)
    qa, va = rt.idx.free_qpos[i], rt.idx.free_qvel[i]
    d = rt.physics.data.ptr
    d.qpos[qa:qa + 3] = pos
    d.qpos[qa + 3:qa + 7] = quat
    d.qvel[va:va + 6] = 0.0
    mujoco.mj_forward(rt.physics.model.ptr, d)


# ---- the gripper -------------------------------------------------------------------------------------------


def test_the_default_gripper_is_todays_constants():
    g = bodies.gripper(check_spec(BLOCKS).domain)
    assert g == bodies.Gripper()
    assert (g.workspace_lo, g.workspace_hi, g.max_step, g.finger_step, g.finger_force) == (
        WORKSPACE_LO, WORKSPACE_HI, MAX_DISPLACEMENT, FINGER_RANGE, FINGER_FORCE)


def test_gripper_properties_change_the_compiled_actuators_and_the_action(tmp_path):
    checked = _spec(tmp_path, "type gripper {\n  finger_force = 20 N\n  finger_speed = 0.05 m/s\n  max_step = 2 cm\n"
                    "  workspace = (0 +- 30 cm, 5 cm +- 25 cm, 20 cm +- 15 cm)\n}\n")
    rt = SceneRuntime(checked, "InTowerOfTwo")
    m = rt.physics.model
    left = m.actuator("grip_left_finger")
    np.testing.assert_allclose(left.forcerange, [-20, 20])
    np.testing.assert_allclose(m.actuator("grip_y").ctrlrange, [-0.2, 0.3])
    np.testing.assert_allclose(m.jnt_range[m.joint("grip_z").id], [0.05, 0.35])
    d = rt.physics.data
    with rt.physics.reset_context():
        d.qpos[rt.idx.grip_qpos] = (0.0, 0.0, 0.2)
        d.ctrl[rt.idx.ctrl_fingers] = 0.0
    rt.apply_action(np.array([1.0, -0.5, 0.0, 1.0]))
    np.testing.assert_allclose(d.ctrl[rt.idx.ctrl_xyz], [0.02, -0.01, 0.2])  # 2 cm per step at |action| = 1
    np.testing.assert_allclose(d.ctrl[rt.idx.ctrl_fingers], [0.002, 0.002])  # 5 cm/s x 40 ms
    rt.apply_action(np.array([0.0, -1.0, 0.0, 0.0]))
    np.testing.assert_allclose(d.ctrl[rt.idx.ctrl_xyz][1], -0.02)
    # the executor's workspace rule reads the same workspace: x = 32 cm is out of this one's reach, not today's
    _teleport(rt, "a", (0.32, 0.0, 0.025))
    _teleport(rt, "b", (0.0, 0.0, 0.025))
    assert rt.out_of_reach() == ["a"]


def test_a_workspace_in_the_spec_is_the_checkers(tmp_path):
    p = tmp_path / "narrow.sic"
    p.write_text(f'import "{BLOCKS}"\ntype gripper {{\n  workspace = (0 +- 10 cm, 0 +- 10 cm, 20 cm +- 15 cm)\n}}\n')
    warnings = [d.message for d in check_spec(p).warnings]  # blocks' regions of ±15 cm reach past ±10 cm
    assert any("reaches past the gripper's workspace (±10 cm by ±10 cm)" in w for w in warnings)
    assert not any("workspace" in d.message for d in check_spec(BLOCKS).warnings)


# ---- shapes ------------------------------------------------------------------------------------------------

SHAPES = """type can {
  shape = "cylinder"
  radius = 2 cm
  half_height = 4 cm
}
type ball {
  shape = "sphere"
  radius = 3 cm
}
predicate tall(o: can) := height(o.top) >= 7.5 cm
predicate ball_low(o: ball) := height(o.top) <= 6.5 cm
task Shapes {
  objects {
    grip: gripper
    c: can
    s: ball
    a: cube
  }
  init {
    place c, s on table within (0 +- 10 cm, 0 +- 10 cm) separation 9 cm
    place a on c
    place grip within (0 +- 5 cm, 0 +- 5 cm, 30 cm +- 2 cm) clearance 15 cm
  }
  layout {
    a on table within (0 +- 10 cm, 0 +- 10 cm)
  }
  goal: in_goal(a)
}
"""


def test_cylinders_and_spheres_compile_to_their_geoms_and_rest_as_their_heights_say(tmp_path):
    rt = SceneRuntime(_spec(tmp_path, SHAPES), "Shapes")
    m = rt.physics.model
    assert m.geom("c").type == mujoco.mjtGeom.mjGEOM_CYLINDER and m.geom("s").type == mujoco.mjtGeom.mjGEOM_SPHERE
    np.testing.assert_allclose(m.geom("c").size[:2], [0.02, 0.04])
    np.testing.assert_allclose(m.geom("s").size[0], 0.03)
    pl = rt.sampler.sample_scene(np.random.default_rng(3))
    assert pl.positions["c"][2] == pytest.approx(0.04) and pl.positions["s"][2] == pytest.approx(0.03)
    assert pl.positions["a"][2] == pytest.approx(0.08 + 0.025)  # on the can's top face
    assert np.linalg.norm(pl.positions["c"][:2] - pl.positions["s"][:2]) >= 0.09
    rt.sampler.apply(rt.physics, pl)
    rt.set_goals(pl)
    rt.sampler.settle(rt.physics)
    assert rt.sampler.unsupported(rt.physics, pl) == []
    s = rt.snap()
    np.testing.assert_allclose(s.point(rt.idx.entity["c"], "top")[2], 0.08, atol=2e-3)
    np.testing.assert_allclose(s.point(rt.idx.entity["s"], "bottom")[2], 0.0, atol=2e-3)
    assert {"tall(c)", "ball_low(s)", "in_air(a)"} <= set(rt.labeller.names(s))


def test_a_cylinders_observed_rotation_is_its_tilt_alone():
    def quat(axis, angle):
        axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])

    def mul(p, q):
        out = np.empty(4)
        mujoco.mju_mulQuat(out, p, q)
        return out

    out = np.empty(3)
    np.testing.assert_allclose(cylinder_rotation(quat((0, 0, 1), 1.2), out), 0.0, atol=1e-12)  # about its axis
    tilt = quat((1, 0, 0), 0.3)
    np.testing.assert_allclose(cylinder_rotation(tilt, out), [0.3, 0, 0], atol=1e-12)
    spun = mul(tilt, quat((0, 0, 1), 2.0))  # the same tilt after a turn about its own axis
    np.testing.assert_allclose(cylinder_rotation(spun, out), [0.3, 0, 0], atol=1e-12)
    flipped = mul(tilt, quat((1, 0, 0), np.pi))  # end over end: the same cylinder
    np.testing.assert_allclose(cylinder_rotation(flipped, out), [0.3, 0, 0], atol=1e-9)


def test_observations_keep_one_size_per_object_whatever_its_shape(tmp_path):
    rt = SceneRuntime(_spec(tmp_path, SHAPES), "Shapes")
    _teleport(rt, "s", (0.1, 0.1, 0.03), quat=(np.cos(0.4), np.sin(0.4), 0.0, 0.0))
    _teleport(rt, "c", (-0.1, 0.1, 0.04), quat=(np.cos(0.5), 0.0, 0.0, np.sin(0.5)))  # turned about its axis
    s = rt.snap()
    e = [rt.idx.entity[n] for n in ("c", "s", "a")]
    obs = write_obs(s, e, np.empty(GRIPPER_OBS + 3 * OBJECT_OBS))
    rot = lambda k: obs[GRIPPER_OBS + OBJECT_OBS * k + 3: GRIPPER_OBS + OBJECT_OBS * k + 6]  # noqa: E731
    np.testing.assert_allclose(rot(0), 0.0, atol=1e-9)  # a can turned about its axis looks unturned
    np.testing.assert_allclose(rot(1), 0.0)  # a sphere's rotation is not observed


# ---- fixtures ----------------------------------------------------------------------------------------------


def test_a_tray_is_a_static_body_whose_interior_l_reads():
    rt = SceneRuntime(check_spec(CANS), "CansInTray")
    m = rt.physics.model
    tray = m.body("bin")
    assert tray.jntnum[0] == 0 and tray.geomnum[0] == 5  # no joint; a floor and four walls
    np.testing.assert_allclose(tray.pos, [0.18, 0.0, 0.02])
    assert rt.idx.names == ["grip", "a", "b"]  # not an entity: no skill observes it
    assert rt.idx.part["bin"] not in rt.idx.object_parts()  # not `any` object
    for seed in range(3):
        pl = rt.sampler.sample_scene(np.random.default_rng(seed))
        for n in ("a", "b"):  # the init region's draws stay off the tray
            assert not (abs(pl.positions[n][0] - 0.18) < 0.1 + 0.025 and abs(pl.positions[n][1]) < 0.1 + 0.025)
    rt.sampler.apply(rt.physics, pl)
    rt.set_goals(pl)
    rt.sampler.settle(rt.physics)
    assert "in_tray(a)" not in rt.labeller.names(rt.snap())
    _teleport(rt, "a", (0.2, 0.03, 0.005 + 0.04 + 0.001))  # dropped onto the tray's floor
    for _ in range(15):
        rt.step_physics()
    names = rt.labeller.names(rt.snap())
    assert "in_tray(a)" in names and "in_tray(b)" not in names
    s = rt.snap()
    assert s.contacts[rt.idx.part["a"], rt.idx.part["bin"]]  # the floor is the tray's
    _teleport(rt, "a", (0.2, 0.03, 0.2))  # above the rim: not inside
    assert "in_tray(a)" not in rt.labeller.names(rt.snap())


def test_contact_with_a_fixture_type_reads_every_fixture_of_it():
    rt = SceneRuntime(check_spec(CANS), "CanBesideWall")
    _teleport(rt, "a", (0.215 - 0.001, 0.0, 0.04))
    for _ in range(5):
        rt.step_physics()
    assert "at_wall(a)" not in rt.labeller.names(rt.snap())
    _teleport(rt, "a", (0.215 + 0.001, 0.0, 0.04))  # pressed into the wall's face
    mujoco.mj_forward(rt.physics.model.ptr, rt.physics.data.ptr)
    assert "at_wall(a)" in rt.labeller.names(rt.snap())


def test_fixtures_and_shapes_round_trip_through_the_formatter():
    from sicdsl import ir
    from sicdsl.language.formatter import format_spec
    from sicdsl.language.parser import parse_text

    text = CANS.read_text()
    once = format_spec(parse_text(text, str(CANS)), text)
    twice = format_spec(parse_text(once, str(CANS)), once)
    assert once == twice
    items = lambda t: [ir.structure(i) for i in parse_text(t, str(CANS)).items]  # noqa: E731
    assert items(once) == items(text)


def test_the_example_builds_one_scene_per_task():
    checked = check_spec(CANS)
    for t in checked.domain.tasks.values():
        model = mujoco.MjModel.from_xml_string(build_scene(checked.domain, t).to_xml_string())
        assert model.nbody >= 4
