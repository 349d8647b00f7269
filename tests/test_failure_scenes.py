"""bench/failure_scenes.py reads a failed chain's scene off the physics: who touches whom, how tilted."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def scenes():
    spec = importlib.util.spec_from_file_location("failure_scenes", ROOT / "bench" / "failure_scenes.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _place(physics, body: str, pos, quat) -> None:
    m = physics.model
    adr = m.jnt_qposadr[m.body_jntadr[m.body(body).id]]
    physics.data.qpos[adr:adr + 7] = [*pos, *quat]


def test_a_cube_fallen_on_its_neighbour_is_read_as_touching_it_and_tilted(scenes):
    from sicdsl.chaining.executor import Executor
    from sicdsl.language.checker import check_spec

    ex = Executor(check_spec(str(ROOT / "specs" / "blocks.sic")), "InPyramid", {}, mode="open")
    ex.task.reseed(0)
    ex.task.initialize_episode()
    p = ex.rt.physics
    turn = np.radians(30) / 2  # 30 degrees about the y axis
    _place(p, "a", (0.0, 0.0, 0.025), (1, 0, 0, 0))
    _place(p, "b", (0.045, 0.0, 0.055), (np.cos(turn), 0, np.sin(turn), 0))  # leaning on a's edge
    _place(p, "c", (0.0, 0.2, 0.025), (1, 0, 0, 0))
    p.forward()
    pairs = scenes.touching(p, set(ex.rt.idx.names))
    assert ("a", "b") in pairs and not any("c" in pair for pair in pairs)
    assert scenes.tilt_degrees(p, "b") == pytest.approx(30, abs=0.5)
    assert scenes.tilt_degrees(p, "a") == pytest.approx(0, abs=0.5)
    # a finger on a cube is the gripper touching it
    grip = p.model.jnt_qposadr[p.model.joint("grip_x").id]
    p.data.qpos[grip:grip + 3] = (0.0, 0.0, 0.3)
    p.forward()
    finger = p.named.data.xpos["grip_left_finger"]
    _place(p, "c", finger + (0.0, 0.0, -0.045), (1, 0, 0, 0))  # under the fingertip, clear of the palm
    p.forward()
    pairs = scenes.touching(p, set(ex.rt.idx.names))
    assert ("c", "grip") in pairs and not any("finger" in b for pair in pairs for b in pair)
    # a box turned 90 degrees stands on another face: upright again
    _place(p, "a", (0.0, 0.0, 0.025), (np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0))
    p.forward()
    assert scenes.tilt_degrees(p, "a") == pytest.approx(0, abs=0.5)


def test_failures_are_counted_per_action_with_what_the_object_touches(scenes):
    scene = {"action": ["StackOn", "grip", "b"], "achieved": False, "missing": ["released(grip)"], "tilt": {"b": 40.0},
             "object_touches": {"b": ["a", "grip"]}, "lost": []}
    upright = {"action": ["StackOn", "grip", "b"], "achieved": False, "missing": ["in_goal(b)"], "tilt": {"b": 2.0},
               "object_touches": {"b": []}, "lost": ["a"]}
    gone_itself = {"action": ["StackOn", "grip", "b"], "achieved": True, "missing": [], "tilt": {"b": 2.0},
                   "object_touches": {"b": []}, "lost": ["b"]}
    summary = scenes.summarise([scene, upright, gone_itself], 15.0, {"grip"})
    assert summary == {"StackOn grip b": {
        "another body knocked off the table or out of reach": 1, "episodes": 3,
        "its effects held (the episode failed after it)": 1, "missing in_goal(b)": 1, "missing released(grip)": 1, "object on another body": 1,
        "object tilted over 15 degrees": 1, "object touched by the gripper": 1}}
