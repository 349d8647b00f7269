"""Scripted controllers for the blocks domain's operators (Reach, LiftUp, StackOn).

They read the same skill observation and desired goal as learned skills, so
the executor and the spec tests can chain them where no trained skill exists
(executor tests, measured composability in spec tests). Layout of the observation:
grip pos [0:3], grip vel [3:6], fingers [6:8], finger vels [8:10], then the
first bound object: pos [10:13], rotation vector [13:16], velocity [16:19], ..., position relative to the
grip [22:25].
"""

from __future__ import annotations

import numpy as np

GAIN = 1.0 / 0.05  # metres -> action units (0.05 m per step at |a| = 1)


def _move(g: np.ndarray, target: np.ndarray, grip: float) -> np.ndarray:
    return np.concatenate([np.clip((target - g) * GAIN, -1, 1), [grip]])


class ScriptedReach:
    """Rise clear, go above the cube, then down to cube + desired offset, fingers open."""

    def act(self, obs: dict) -> np.ndarray:
        o = obs["observation"]
        g, cube = o[0:3], o[10:13]
        target = cube + obs["desired_goal"][:3]
        if np.linalg.norm(target[:2] - g[:2]) > 0.015:
            clear = cube[2] + 0.08
            if g[2] < clear - 0.01:  # e.g. just released a cube: open fingers straddle it, so rise before moving
                return _move(g, np.array([g[0], g[1], clear]), 1.0)
            target = np.array([target[0], target[1], max(g[2], clear)])
        return _move(g, target, 1.0)


class ScriptedLiftUp:
    """Centre the pinch point on the cube, close, lift to the desired height."""

    def __init__(self, half_size: float = 0.025):
        self.half = half_size

    def act(self, obs: dict) -> np.ndarray:
        o = obs["observation"]
        g, fingers, cube = o[0:3], o[6:8], o[10:13]
        z = obs["desired_goal"][0]
        closed = fingers.max() < self.half + 0.003
        if not closed:
            if np.linalg.norm(cube - g) > 0.01:
                target = cube.copy()
                if np.linalg.norm(cube[:2] - g[:2]) > 0.015:
                    target[2] = max(g[2], cube[2] + 0.06)
                return _move(g, target, 1.0)
            return _move(g, g, -1.0)
        return _move(g, np.array([g[0], g[1], z]), -1.0)


class ScriptedStackOn:
    """Carry the held cube above its goal, lower it, open, and rise clear."""

    def act(self, obs: dict) -> np.ndarray:
        o = obs["observation"]
        g, fingers, cube = o[0:3], o[6:8], o[10:13]
        goal = obs["desired_goal"][:3]
        opened = fingers.min() > 0.04
        if opened:
            return _move(g, np.array([g[0], g[1], goal[2] + 0.12]), 1.0)
        if np.linalg.norm(goal[:2] - cube[:2]) > 0.006:
            return _move(g, np.array([goal[0], goal[1], max(g[2], goal[2] + 0.04)]) + (g - cube), -1.0)
        dz = cube[2] - goal[2]
        resting = dz < 0.015 and abs(o[18]) < 0.005  # set down on a support a little above its goal: let go
        if dz > 0.004 and not resting:
            return _move(g, goal + (g - cube), -1.0)
        return _move(g, g, 1.0)


def blocks_skills(half_size: float = 0.025) -> dict:
    return {"Reach": ScriptedReach(), "LiftUp": ScriptedLiftUp(half_size), "StackOn": ScriptedStackOn()}
