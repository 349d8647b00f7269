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

from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from compilers.dmc.curriculum import CurriculumChecks, ReverseCurriculum
from compilers.dmc.render import render_frame
from compilers.dmc.tasks import EvalTask, SkillTask
from sicdsl.checked import CheckedSpec
from sicdsl.errors import InvalidArgumentError, UnknownNameError
from sicdsl.runtime.dmc import skill_task


class Fluents(Sequence):
    """The sorted true ground fluents of one step, labelled by L when first read.

    Most training loops never look at them, so a step does not pay for L unless they do.
    """

    __slots__ = ("_labeller", "_snap", "_names")

    def __init__(self, labeller, snap):
        self._labeller, self._snap, self._names = labeller, snap, None

    def _get(self) -> list[str]:
        if self._names is None:
            self._names = self._labeller.names(self._snap)
            self._snap = None
        return self._names

    def __getitem__(self, i):
        return self._get()[i]

    def __len__(self) -> int:
        return len(self._get())

    def __eq__(self, other) -> bool:
        return list(self._get()) == list(other)

    def __repr__(self) -> str:
        return repr(self._get())

    def __reduce__(self):
        # pickled or deep-copied (SubprocVecEnv pipes, SB3's HER buffer copying infos) as the plain sorted
        # list, not as the labeller and snapshot behind it
        return (list, (list(self._get()),))


def _space(dim: int) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float64)


class SicEnv(gym.Env):
    """One skill or task of a spec as a goal-conditioned Gymnasium environment."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, task: SkillTask | EvalTask, fluents_in_info: bool = True, render_mode: str | None = None,
                 width: int = 320, height: int = 240, camera: str = "overview"):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InvalidArgumentError(f"render_mode must be one of {self.metadata['render_modes']} or None, not {render_mode!r}")
        self.task = task
        self.fluents_in_info = fluents_in_info
        self.render_mode = render_mode
        self.width, self.height, self.camera = width, height, camera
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

    def _observe(self):
        """Observation, reward and info from one snapshot of the physics."""
        task = self.task
        s = task.snapshot()
        obs = task.get_observation(s=s)
        if isinstance(task, SkillTask):
            reward = float(task.compute_reward(obs["achieved_goal"], obs["desired_goal"]))
        else:
            reward = task.get_reward(s=s)
        info = {"is_success": reward == 0.0}
        if self.fluents_in_info:
            info["fluents"] = Fluents(task.rt.labeller, s)
        return obs, reward, info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task.reseed(seed)
        if options and "handoff" in options:  # a chosen hand-off state of the skill's pool, not a random start
            if not isinstance(self.task, SkillTask):
                raise InvalidArgumentError("reset(options={'handoff': i}) is for a skill's env, not a task's")
            self.task.initialize_from_handoff(int(options["handoff"]))
        else:
            self.task.initialize_episode(self.task.physics)
        self._t = 0
        obs, _, info = self._observe()
        return obs, info

    def step(self, action):
        self.task.step(action)
        self._t += 1
        obs, reward, info = self._observe()
        truncated = self._t >= self.episode_length
        return obs, reward, False, truncated, info

    def render(self, width: int | None = None, height: int | None = None, camera: str | None = None) -> np.ndarray:
        """An RGB frame of the scene now (offscreen; the env's size and camera unless given)."""
        return render_frame(self.task.physics, width or self.width, height or self.height, camera or self.camera)


def make_env(spec: str | Path, skill: str | None = None, task: str | None = None, seed: int | None = None,
             fluents_in_info: bool = True, checked: CheckedSpec | None = None, handoff: list | None = None,
             handoff_fraction: float = 0.5, skill_tasks: list[str] | None = None, render_mode: str | None = None,
             width: int = 320, height: int = 240, camera: str = "overview",
             curriculum: ReverseCurriculum | CurriculumChecks | None = None) -> SicEnv:
    """A Gymnasium env for operator `skill` (trained on its training tasks) or for `task`.

    With `render_mode="rgb_array"`, `env.render()` returns a `height` x `width` frame from `camera` (offscreen,
    no display needed; `gymnasium.wrappers.RecordVideo` works on it).

    `handoff` (HandoffState records, compilers/dmc/handoff.py) makes a `handoff_fraction` of a skill's episodes
    start where chained skills invoked it. `skill_tasks` samples a skill's starts along the plans of these tasks
    instead of its training tasks (to measure how it generalises to them). `curriculum` (a
    `compilers.dmc.curriculum.ReverseCurriculum`, shared by the envs of one training) makes part of a skill's
    episodes start a few random steps from a state where its operator has just succeeded (its level says how
    many; the trainer raises it as the skill succeeds from them); its `for_checks()` makes every episode start so.
    """
    from sicdsl.language.checker import check_spec

    if (skill is None) == (task is None):
        raise InvalidArgumentError("give exactly one of skill= or task=")
    if curriculum is not None and skill is None:
        raise InvalidArgumentError("a start curriculum is for a skill's env (skill=), not a task's")
    checked = checked or check_spec(spec)
    rs = np.random.RandomState(seed)
    if skill is not None:
        if skill not in checked.domain.operators:
            from sicdsl.diagnostics import did_you_mean

            raise UnknownNameError(f"no operator `{skill}` in {checked.path}{did_you_mean(skill, checked.domain.operators)}")
        t = skill_task(checked, skill, random=rs, handoff=handoff, handoff_fraction=handoff_fraction, tasks=skill_tasks,
                       curriculum=curriculum)
    else:
        if task not in checked.domain.tasks:
            from sicdsl.diagnostics import did_you_mean

            raise UnknownNameError(f"no task `{task}` in {checked.path}{did_you_mean(task, checked.domain.tasks)}")
        t = EvalTask(checked, task, random=rs)
    return SicEnv(t, fluents_in_info=fluents_in_info, render_mode=render_mode, width=width, height=height, camera=camera)
