"""Gymnasium adapter: `make_env(spec, skill="LiftUp")` or `make_env(spec, task="InTowerOfThree")`.

The adapter drives the compiled dm-control Task the way
`dm_control.rl.control.Environment` does (`before_step`, 20 physics steps,
`after_step`, `get_observation`), without building dm_env TimeSteps, and
exposes Fetch's conventions: a Dict observation (`observation`,
`achieved_goal`, `desired_goal`), a vectorised `compute_reward`,
`info["is_success"]`, plus `info["fluents"]` (the sorted true ground
fluents under L) and `.physics`.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from compilers.dmc.scene import N_SUBSTEPS
from compilers.dmc.tasks import EvalTask, SkillTask


def _space(dim: int) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float64)


class SicEnv(gym.Env):
    """One skill or task of a spec as a goal-conditioned Gymnasium environment."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, task: SkillTask | EvalTask, fluents_in_info: bool = True, render_mode: str | None = None):
        self.task = task
        self.fluents_in_info = fluents_in_info
        self.render_mode = render_mode
        obs_dim = task.view.obs_dim if isinstance(task, SkillTask) else task.obs_dim
        self.observation_space = spaces.Dict({
            "observation": _space(obs_dim), "achieved_goal": _space(task.goal_dim), "desired_goal": _space(task.goal_dim)})
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.episode_length = task.episode_steps
        self._t = 0

    @property
    def physics(self):
        return self.task.physics

    @property
    def runtime(self):
        return self.task.rt

    def compute_reward(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        return self.task.compute_reward(achieved_goal, desired_goal, info)

    def _info(self, obs) -> dict:
        success = bool(self.task.compute_reward(obs["achieved_goal"], obs["desired_goal"]) == 0) \
            if isinstance(self.task, SkillTask) else bool(self.task.get_reward() == 0)
        info = {"is_success": success}
        if self.fluents_in_info:
            info["fluents"] = self.task.rt.labeller.names(self.task.rt.snap())
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task._random = np.random.RandomState(seed)
        self.task.initialize_episode(self.task.physics)
        self._t = 0
        obs = self.task.get_observation()
        return obs, self._info(obs)

    def step(self, action):
        task = self.task
        task.before_step(action, task.physics)
        task.physics.step(N_SUBSTEPS)
        task.after_step(task.physics)
        self._t += 1
        obs = task.get_observation()
        info = self._info(obs)
        if isinstance(task, SkillTask):
            reward = float(task.compute_reward(obs["achieved_goal"], obs["desired_goal"]))
        else:
            reward = 0.0 if info["is_success"] else -1.0
        truncated = self._t >= self.episode_length
        return obs, reward, False, truncated, info

    def render(self, width: int = 320, height: int = 240, camera: str = "overview"):
        return self.task.physics.render(height=height, width=width, camera_id=camera)


def make_env(spec: str | Path, skill: str | None = None, task: str | None = None, seed: int | None = None,
             fluents_in_info: bool = True, checked=None) -> SicEnv:
    """A Gymnasium env for operator `skill` (trained on its training tasks) or for `task`."""
    from sicdsl.language.checker import check_spec

    if (skill is None) == (task is None):
        raise ValueError("give exactly one of skill= or task=")
    checked = checked or check_spec(spec)
    rs = np.random.RandomState(seed)
    if skill is not None:
        if skill not in checked.domain.operators:
            from sicdsl.diagnostics import did_you_mean

            raise KeyError(f"no operator `{skill}` in {checked.path}{did_you_mean(skill, checked.domain.operators)}")
        t = SkillTask(checked, skill, random=rs)
    else:
        if task not in checked.domain.tasks:
            from sicdsl.diagnostics import did_you_mean

            raise KeyError(f"no task `{task}` in {checked.path}{did_you_mean(task, checked.domain.tasks)}")
        t = EvalTask(checked, task, random=rs)
    return SicEnv(t, fluents_in_info=fluents_in_info)
