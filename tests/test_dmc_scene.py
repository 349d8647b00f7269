"""The compiled MuJoCo scene ("Scene"): names, physical properties, timing, action and observation."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import set_state, step

from compilers.dmc import scene as S
from compilers.dmc.state import GRIPPER_OBS, OBJECT_OBS, rotation_vectors
from sicdsl.runtime.dmc import skill_task


def test_bodies_joints_and_sites_are_named_after_the_spec(runtimes):
    rt = runtimes("InTowerOfTwo")
    m = rt.physics.model
    bodies = {m.id2name(i, "body") for i in range(m.nbody)}
    assert {"grip", "grip_left_finger", "grip_right_finger", "a", "b"} <= bodies
    sites = {m.id2name(i, "site") for i in range(m.nsite)}
    assert {"goal_a", "goal_b", "grip_pinch"} <= sites
    # the MJCF model itself (what `sicdsl compile` writes) carries the same names
    for name in ("grip", "grip_left_finger", "a", "b"):
        assert rt.mjcf_model.find("body", name) is not None
    assert rt.mjcf_model.find("site", "goal_a") is not None
    xml = rt.mjcf_model.to_xml_string()
    assert 'name="goal_b"' in xml and 'name="grip_right_finger"' in xml


def test_scene_names_follow_the_gripper_and_object_names_of_the_task(checked):
    from compilers.dmc.scene import build_scene

    task = checked.domain.tasks["InTowerOfThree"]
    renamed = task.model_copy(update={"objects": [
        o.model_copy(update={"name": "hand"}) if o.type == "gripper" else o for o in task.objects]})
    root = build_scene(checked.domain, renamed)
    assert root.find("body", "hand") is not None and root.find("body", "hand_left_finger") is not None
    assert root.find("body", "grip") is None
    assert root.find("site", "goal_c") is not None


def test_object_properties_come_from_the_type(runtimes):
    rt = runtimes("InTowerOfThree")
    n = rt.physics.named.model
    for o in ("a", "b", "c"):
        np.testing.assert_allclose(n.geom_size[o], [0.025, 0.025, 0.025])
        assert n.body_mass[o] == pytest.approx(0.1)
        assert n.geom_friction[o][0] == pytest.approx(1.0)
        # goal markers: same size and hue as their body, transparent, no physics
        np.testing.assert_allclose(n.site_size[f"goal_{o}"], [0.025, 0.025, 0.025])
        np.testing.assert_allclose(n.site_rgba[f"goal_{o}"][:3], n.geom_rgba[o][:3])
        assert n.site_rgba[f"goal_{o}"][3] < 1.0
    # the first cube has the type's colour; the others are told apart by hue, same alpha
    np.testing.assert_allclose(n.geom_rgba["a"], [0.85, 0.25, 0.2, 1.0])
    assert not np.allclose(n.geom_rgba["b"], n.geom_rgba["a"])
    assert not np.allclose(n.geom_rgba["c"], n.geom_rgba["b"])
    assert n.geom_rgba["b"][3] == 1.0


def test_type_properties_of_another_spec_reach_the_scene(tmp_path, blocks_path):
    import shutil

    from compilers.dmc.tasks import SceneRuntime
    from sicdsl.language.checker import check_spec

    shutil.copy(blocks_path, tmp_path / "blocks.sic")
    (tmp_path / "heavy.sic").write_text(
        'import "blocks.sic"\n'
        "extend type cube {\n  half_size = 3 cm\n  mass = 0.25 kg\n  friction = 0.7\n  color = (0.1, 0.2, 0.9, 1)\n}\n")
    rt = SceneRuntime(check_spec(tmp_path / "heavy.sic"), "InTowerOfTwo")
    n = rt.physics.named.model
    np.testing.assert_allclose(n.geom_size["a"], [0.03] * 3)
    assert n.body_mass["b"] == pytest.approx(0.25)
    assert n.geom_friction["a"][0] == pytest.approx(0.7)
    np.testing.assert_allclose(n.geom_rgba["a"], [0.1, 0.2, 0.9, 1.0])
    np.testing.assert_allclose(rt.idx.half[1:], [0.03, 0.03])


def test_timestep_and_control_rate(runtimes):
    from compilers.dmc.tasks import CONTROL_DT

    rt = runtimes("InTowerOfTwo")
    assert rt.physics.model.opt.timestep == pytest.approx(0.002)
    assert S.N_SUBSTEPS == 20
    assert CONTROL_DT == pytest.approx(0.04)  # 25 Hz


def test_action_is_four_numbers_displacement_at_most_5cm(runtimes):
    rt = runtimes("InTowerOfTwo")
    set_state(rt, (0.0, 0.0, 0.2), {"a": (0.2, 0.2, 0.025), "b": (-0.2, 0.2, 0.025)})
    q = rt.physics.data.qpos[rt.idx.grip_qpos].copy()
    rt.apply_action(np.array([3.0, -1.0, 0.5, 1.0]))  # clipped to [-1, 1]
    ctrl = rt.physics.data.ctrl
    np.testing.assert_allclose(ctrl[rt.idx.ctrl_xyz], q + np.array([0.05, -0.05, 0.025]), atol=1e-12)
    np.testing.assert_allclose(ctrl[rt.idx.ctrl_fingers], [S.FINGER_RANGE] * 2)  # +1: open
    rt.apply_action(np.array([0, 0, 0, -1.0]))
    np.testing.assert_allclose(ctrl[rt.idx.ctrl_fingers], [0.0, 0.0])  # -1: closed
    # the pinch point never moves more than 5 cm per control step, and does move
    set_state(rt, (0.0, 0.0, 0.2), {"a": (0.2, 0.2, 0.025), "b": (-0.2, 0.2, 0.025)})
    p = rt.snap().points[0].copy()
    for _ in range(6):
        rt.apply_action(np.array([1.0, 1.0, 1.0, 1.0]))
        step(rt, 1)
        p2 = rt.snap().points[0].copy()
        assert 0.0 < np.linalg.norm(p2 - p) <= 0.05 * np.sqrt(3) + 1e-6
        assert np.all(p2 - p <= 0.05 + 1e-6)
        p = p2


def test_gripper_is_position_controlled_and_holds_still(runtimes):
    rt = runtimes("InTowerOfTwo")
    set_state(rt, (0.05, -0.1, 0.2), {"a": (0.2, 0.2, 0.025), "b": (-0.2, 0.2, 0.025)})
    step(rt, 25)  # gravity compensated: holding the target, it does not sag
    np.testing.assert_allclose(rt.snap().points[0], [0.05, -0.1, 0.2], atol=2e-3)


@pytest.mark.parametrize("skill,n_objects", [("Reach", 2), ("LiftUp", 1), ("StackOn", 3)])
def test_skill_observation_sizes(checked, skill, n_objects):
    from compilers.dmc.tasks import SkillView

    view = SkillView(checked.domain.operators[skill])
    assert view.obs_dim == GRIPPER_OBS + OBJECT_OBS * n_objects
    assert (GRIPPER_OBS, OBJECT_OBS) == (10, 15)


@pytest.mark.parametrize("task,n", [("InTowerOfTwo", 2), ("InTowerOfThree", 3), ("InTwoTower", 4)])
def test_task_observation_sizes(checked, task, n):
    from compilers.dmc.tasks import EvalTask

    t = EvalTask(checked, task, random=np.random.RandomState(0))
    t.initialize_episode()
    obs = t.get_observation()
    assert obs["observation"].shape == (10 + 15 * n,)
    assert obs["achieved_goal"].shape == obs["desired_goal"].shape == (3 * n,)


def test_observation_layout(checked):
    """Gripper: pinch position, velocity, fingers (10); object: pos, rotvec, vel, angvel, pos - gripper (15)."""
    from sicdsl.runtime.dmc import skill_task

    t = skill_task(checked, "LiftUp", random=np.random.RandomState(0))
    t.initialize_episode()
    rt = t.rt
    o = t.start.binding["o"]
    quat = np.array([np.cos(np.pi / 8), 0, 0, np.sin(np.pi / 8)])  # 45 deg about z
    other = next(n for n in ("a", "b") if n != o)
    set_state(rt, (0.01, 0.02, 0.15), {o: (0.05, -0.03, 0.025), other: (-0.2, 0.2, 0.025)}, fingers=(0.03, 0.04),
              quats={o: quat})
    obs = t.get_observation()["observation"]
    np.testing.assert_allclose(obs[0:3], [0.01, 0.02, 0.15], atol=1e-9)
    np.testing.assert_allclose(obs[3:6], 0.0, atol=1e-9)
    np.testing.assert_allclose(obs[6:8], [0.03, 0.04], atol=1e-9)
    ob = obs[10:25]
    np.testing.assert_allclose(ob[0:3], [0.05, -0.03, 0.025], atol=1e-9)
    np.testing.assert_allclose(ob[3:6], [0, 0, np.pi / 4], atol=1e-6)
    np.testing.assert_allclose(ob[12:15], np.array([0.05, -0.03, 0.025]) - [0.01, 0.02, 0.15], atol=1e-9)


def test_rotation_vectors():
    q = np.array([[1, 0, 0, 0], [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0], [0, 0, 1, 0]], dtype=float)
    r = rotation_vectors(q)
    np.testing.assert_allclose(r[0], 0.0)
    np.testing.assert_allclose(r[1], [np.pi / 2, 0, 0])
    np.testing.assert_allclose(np.linalg.norm(r[2]), np.pi)
    # q and -q are the same rotation: same rotation vector
    np.testing.assert_allclose(rotation_vectors(-q[:2]), r[:2])


def test_skill_observation_hides_object_identity(checked):
    """LiftUp of `b` in a scene sees `b` in the first object slot, exactly as LiftUp of `a` sees `a`."""
    from sicdsl.runtime.dmc import skill_task

    t = skill_task(checked, "LiftUp", random=np.random.RandomState(0))
    seen = set()
    for k in range(12):
        t.initialize_episode()
        o = t.start.binding["o"]
        seen.add(o)
        obs = t.get_observation()["observation"]
        np.testing.assert_allclose(obs[10:13], t.rt.snap().points[t.rt.idx.entity[o]])
    assert seen == {"a", "b"}


def test_context_slots(checked):
    """Reach sees the nearest other cube (one slot); StackOn sees the cubes its goal rests on (zero-padded to 2)."""
    from sicdsl.runtime.dmc import skill_task

    reach = skill_task(checked, "Reach", random=np.random.RandomState(1))
    stack = skill_task(checked, "StackOn", random=np.random.RandomState(1))
    seen = set()
    for _ in range(8):
        for t in (reach, stack):
            t.initialize_episode()
            rt, o = t.rt, t.start.binding["o"]
            other = "b" if o == "a" else "a"
            s = rt.snap()
            obs = t.get_observation()["observation"]
            assert obs.shape == ((40,) if t is reach else (55,))
            np.testing.assert_allclose(obs[10:13], s.points[rt.idx.entity[o]])
            if t is reach:  # its one slot: the other cube
                np.testing.assert_allclose(obs[25:28], s.points[rt.idx.entity[other]])
            else:  # goal_on(b, a): StackOn of b sees a; StackOn of a has nothing below
                if o == "b":
                    np.testing.assert_allclose(obs[25:28], s.points[rt.idx.entity["a"]])
                else:
                    np.testing.assert_array_equal(obs[25:40], 0.0)
                np.testing.assert_array_equal(obs[40:55], 0.0)
                seen.add(o)
    assert seen == {"a", "b"}


def test_write_scenes_gives_loadable_mjcf(checked, tmp_path):
    import mujoco

    written = S.write_scenes(checked.domain, tmp_path)
    assert {p.name for p in written} == {f"{t}.xml" for t in checked.domain.tasks}
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "InTwoTower.xml"))
    assert m.nu == 5 and m.opt.timestep == pytest.approx(0.002)
    assert {m.body(i).name for i in range(m.nbody)} >= {"grip", "a", "b", "c", "d"}


def test_canonical_cube_quat_removes_the_cubes_symmetries():
    import mujoco

    from compilers.dmc.state import CUBE_SYMMETRIES, canonical_cube_quat

    q = np.empty(4)
    rng = np.random.default_rng(0)
    for axis in np.eye(3):
        for angle in (np.pi / 2, np.pi, 3 * np.pi / 2):
            mujoco.mju_axisAngle2Quat(q, axis, angle)
            np.testing.assert_allclose(canonical_cube_quat(q), [1, 0, 0, 0], atol=1e-12)
    for _ in range(50):
        # a small turn is kept as it is; composed with any symmetry, the same small turn comes back
        axis = rng.normal(size=3)
        mujoco.mju_axisAngle2Quat(q, axis / np.linalg.norm(axis), rng.uniform(0, 0.6))
        np.testing.assert_allclose(canonical_cube_quat(q), q if q[0] >= 0 else -q, atol=1e-12)
        for s in CUBE_SYMMETRIES[rng.choice(len(CUBE_SYMMETRIES), 5)]:
            qs = np.empty(4)
            mujoco.mju_mulQuat(qs, q, s)
            np.testing.assert_allclose(canonical_cube_quat(qs), q if q[0] >= 0 else -q, atol=1e-9)
    # the result is always within 62.8° of upright (the cube's largest residual turn)
    for _ in range(200):
        r = rng.normal(size=4)
        c = canonical_cube_quat(r / np.linalg.norm(r))
        assert 2 * np.degrees(np.arccos(min(1.0, c[0]))) <= 62.81


def test_a_cube_turned_by_a_symmetry_is_observed_unturned(runtimes):
    """A skill placed a cube turned 90° about z: its observation reads as an unturned cube."""
    import mujoco

    from compilers.dmc.state import snapshot, write_obs

    rt = runtimes("InTowerOfTwo")
    i = rt.idx.free_qpos[0]
    d = rt.physics.data.ptr
    obs = []
    for angle in (0.0, np.pi / 2):
        q = np.empty(4)
        mujoco.mju_axisAngle2Quat(q, np.array([0.0, 0.0, 1.0]), angle + 0.1)
        d.qpos[i:i + 3] = (0.05, 0.0, 0.025)
        d.qpos[i + 3:i + 7] = q
        mujoco.mj_forward(rt.physics.model.ptr, d)
        obs.append(write_obs(snapshot(rt.physics, rt.idx, rt.goals), [1], np.empty(GRIPPER_OBS + OBJECT_OBS)))
    np.testing.assert_allclose(obs[1], obs[0], atol=1e-9)
    np.testing.assert_allclose(obs[0][GRIPPER_OBS + 3:GRIPPER_OBS + 6], [0, 0, 0.1], atol=1e-9)
