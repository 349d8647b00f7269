"""A tiny numpy-only goal-conditioned environment for tests and benchmarks.

2-D point mass: ``observation`` = ``achieved_goal`` = position, ``desired_goal`` =
target.  Each step moves the point by ``step_size * action`` (action in
[-1, 1]^2) and clips it to the arena [-1, 1]^2.  Like FetchReach, the start is
uniform in [-start_range, start_range]^2 and the target lies within
``goal_range`` per axis of the start (a few steps away).  Success: within
``distance_threshold`` (0.05) of the target.  Sparse reward as in Fetch: 0 on
success, -1 otherwise.  Episodes are ``episode_length`` steps long and are
``truncated`` at the end (never ``terminated``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class PointReachEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, episode_length: int = 25, step_size: float = 0.1, distance_threshold: float = 0.05,
                 goal_range: float = 0.3, start_range: float = 0.5):
        self.episode_length = int(episode_length)
        self.step_size = float(step_size)
        self.distance_threshold = float(distance_threshold)
        self.goal_range = float(goal_range)
        self.start_range = float(start_range)
        box = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._pos = np.zeros(2)
        self._goal = np.zeros(2)
        self._t = 0

    def compute_reward(self, achieved_goal, desired_goal, info=None):
        d = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -(d > self.distance_threshold).astype(np.float32)

    def _obs(self):
        return {"observation": self._pos.copy(), "achieved_goal": self._pos.copy(), "desired_goal": self._goal.copy()}

    def _info(self):
        d = np.linalg.norm(self._pos - self._goal)
        return {"is_success": float(d <= self.distance_threshold)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._pos = self.np_random.uniform(-self.start_range, self.start_range, size=2)
        offset = self.np_random.uniform(-self.goal_range, self.goal_range, size=2)
        self._goal = np.clip(self._pos + offset, -1.0, 1.0)
        self._t = 0
        return self._obs(), self._info()

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self._pos = np.clip(self._pos + self.step_size * a, -1.0, 1.0)
        self._t += 1
        obs, info = self._obs(), self._info()
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))
        return obs, reward, False, self._t >= self.episode_length, info


def make_point_reach(**kwargs) -> PointReachEnv:
    """``env_fn`` for the trainer and ``bench/train_throughput.py --env-fn tests.toy_goal_env:make_point_reach``."""
    return PointReachEnv(**kwargs)


# What the trainer tests record for a run on this env: the episode length and the run's metadata.
EPISODE_LENGTH = 25
RUN_METADATA = {"spec_hash": "abc", "operator": "Reach", "signature": "reach(grip,obj)", "obs_dim": 2, "goal_dim": 2}
