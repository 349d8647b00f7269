"""Goal-conditioned DDPG with Hindsight Experience Replay (single file, CleanRL spirit).

Follows OpenAI baselines' HER (Andrychowicz et al. 2017; Plappert et al. 2018):
'future' relabelling with k = 4 done with numpy at sample time over whole stored
episodes, running mean/std normalisers updated from relabelled samples of every new
episode batch, polyak-averaged target networks updated after each cycle of
gradient updates, an L2 penalty on actor actions, target-Q clipping to
[-1/(1-gamma), 0], and the exploration of baselines (gaussian noise plus uniform
random actions).

Schedule: ``n_envs`` environments (a plain in-process list, stepped in lock-step)
each play one episode of exactly ``episode_length`` steps (or of the length they declare,
below); the episodes are stored, the normalisers updated, and then
``updates_per_step * n_envs * steps`` gradient updates run (fractions carry over), followed by one target-network update
(``target_update="cycle"``, as baselines) or one after every gradient update
(``target_update="update"``).  With the defaults (2 envs x 50 steps, 0.4) that is
baselines' cycle of 2 rollouts and 40 batches; ``target_cycle_steps`` keeps that cycle for
longer episodes.

An env whose input is a set of object slots (``env.unwrapped.object_input``: a monolithic baseline's
``--slots objects``) gets networks shared across the objects (``ObjectNet``) and normalisers whose statistics
the slots share (``SlotNormalizer``), so that its policy acts on scenes of any number of objects.

Two options beyond baselines, both off by default: n-step targets (``n_step``: the rewards of the next n
steps of the stored episode against the relabelled goal, then the bootstrap) and an ensemble of critics
(``n_critics``, ``critic_subset``: REDQ's minimum over a random subset of target critics, evaluated as one
batched network, ``EnsembleMLP``).  With both off an update is DDPG's, operation for operation.

Environment contract: gymnasium goal env (dict observation with ``observation``,
``achieved_goal``, ``desired_goal``), actions in a Box (rescaled from [-1, 1]),
``env.unwrapped.compute_reward(achieved, desired, info)`` vectorised over a leading
axis, ``info["is_success"]`` at the final step defines success.  ``terminated`` is
ignored: every episode runs exactly ``episode_length`` steps, or, for an env whose episodes differ in length
(a curriculum's stages: ``env.unwrapped.next_episode_length``), the length it declares for the next one, never
more than ``episode_length``; the replay buffer keeps each episode's length and samples its transitions
uniformly.

Process-wide side effects of constructing a Trainer: ``torch.set_num_threads(torch_threads)``,
``torch.set_flush_denormal(flush_denormal)`` and ``torch.manual_seed(seed)`` (network init).
Evaluation uses fixed reset seeds (the same ``eval_episodes`` start states every time) and does
not count towards ``env_steps``.

The file reads top to bottom: the config, the normaliser, the replay buffer, the networks and the
standalone policy, then the trainer (acting, the update, the training loop).  Run management lives
elsewhere: checkpoint files, their schedule and signal handling in ``checkpoint.py``; the run
directory's lock, train.log, progress rows, TensorBoard, plot and summary in ``runlog.py``.
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import math
import os
import pathlib
import time
from dataclasses import dataclass
from typing import Any, Callable, Collection, Literal, NamedTuple

import numpy as np
import torch
import torch.nn as nn

from .checkpoint import (
    CHECKPOINT_FORMAT,
    POLICY_FORMAT,
    Checkpointer,
    CheckpointError,
    CheckpointSchedule,
    StopSignals,
    load_torch,
    plain,
    save_torch,
)
from .runlog import CSV_FIELDS, RunError, RunLock, RunLog, claim_run_dir, first_success_at, trained_run_files

__all__ = [
    "DDPGHERConfig",
    "Normalizer",
    "HerIndices",
    "ReplaySamples",
    "HerReplayBuffer",
    "her_indices",
    "relabel_batch",
    "build_mlp",
    "build_actor",
    "build_critic",
    "ObjectInput",
    "ObjectNet",
    "SlotNormalizer",
    "normalizer_from_state",
    "Policy",
    "Trainer",
    "CheckpointError",
    "RunError",
    "CHECKPOINT_FORMAT",
    "POLICY_FORMAT",
    "CSV_FIELDS",
]


# ----------------------------------------------------------------------------------------------
# Configuration
# ----------------------------------------------------------------------------------------------
@dataclass
class DDPGHERConfig:
    """DDPG + HER hyper-parameters and run settings. The defaults are OpenAI baselines' HER for Fetch except the
    networks' width: 3×128 instead of 3×256, 1.7× the env steps per second on a 2-core CPU, which took the best
    spec's StackOn to 80 % and 95 % sooner in wall-clock on both seeds measured, with somewhat more env steps
    (BENCHMARKS, "Training algorithms"). ``ALGORITHMS["paper"]`` (sicdsl/learning/schedule.py, ``sicdsl train
    --algorithm paper``) restores baselines' settings exactly, as the paper trained."""

    seed: int = 0
    """Seed for network initialisation, exploration, replay sampling and environment resets."""
    n_envs: int = 2
    """Environments stepped in lock-step in this process; one rollout batch = one episode from each."""
    episode_length: int | None = None
    """Steps per episode T; None reads env.spec.max_episode_steps or env.unwrapped.episode_length."""
    buffer_size: int = 1_000_000
    """Replay capacity in transitions (stored as buffer_size // T whole episodes, FIFO). Episodes shorter than T
    (a staged baseline's, `stage_episodes=plan`) still take one of those places each, so that a buffer of
    shorter episodes holds fewer transitions: the capacity counts episodes of T steps."""
    batch_size: int = 256
    """Transitions per gradient update."""
    hidden_sizes: tuple[int, ...] = (128, 128, 128)
    """Hidden layer widths of actor and critic MLPs (ReLU; actor output tanh); baselines' are (256, 256, 256)."""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor."""
    critic_lr: float = 1e-3
    """Adam learning rate of the critic."""
    gamma: float = 0.98
    """Discount factor."""
    polyak: float = 0.95
    """Target network averaging: target <- polyak * target + (1 - polyak) * main."""
    action_l2: float = 1.0
    """Weight of the mean squared actor action added to the actor loss (keeps actions off the tanh saturation)."""
    noise_eps: float = 0.2
    """Std of gaussian exploration noise added to actions in [-1, 1]."""
    random_eps: float = 0.3
    """Probability of replacing an exploration action by a uniform random action."""
    relabel_strategy: Literal["future", "none"] = "future"
    """HER goal selection: 'future' (achieved goal of a later step of the same episode) or 'none' (plain DDPG)."""
    replay_k: int = 4
    """Relabelled : original ratio for 'future'; relabel probability is 1 - 1/(1+k)."""
    norm_clip: float = 5.0
    """Normalised observations and goals are clipped to [-norm_clip, norm_clip]."""
    norm_eps: float = 0.01
    """Lower bound of the normaliser standard deviation."""
    clip_obs: float = 200.0
    """Raw observations and goals are clipped to [-clip_obs, clip_obs] before normalising."""
    clip_target_q: bool = True
    """Clip the TD target to [-1/(1-gamma), 0], the range of returns of rewards in {-1, 0}."""
    updates_per_step: float = 0.4
    """Gradient updates per environment step (0.4 = baselines' 40 updates per 2 episodes of 50 steps)."""
    target_update: Literal["cycle", "update"] = "cycle"
    """Polyak-update targets once after each rollout batch's updates ('cycle', baselines) or after every update."""
    target_cycle_steps: int = 0
    """With 'cycle': the env steps whose updates make one cycle. 0 = one rollout batch (``n_envs`` episodes, as
    baselines). N > 0 averages the targets after every ``round(updates_per_step * N)`` updates (at least 1)
    instead, counted over the whole run, whatever the episode length: a policy with episodes five times a
    skill's keeps the skills' updates per target average (the monolithic baselines set it to the skills'
    rollout batch) rather than averaging five times more rarely."""
    n_step: int = 1
    """Rewards summed before the target bootstraps: ``sum_k gamma^k r_{t+k} + gamma^m Q(o_{t+m}, g)`` over the
    stored episode with the (relabelled) goal, m = min(n_step, T - t). 1 = baselines' one-step target. Longer
    sums carry a sparse reward back faster, at the price of a bias from the exploration actions in them."""
    n_critics: int = 1
    """Critics of an ensemble (REDQ, Chen et al. 2021); 1 = DDPG's one critic. Each update trains every critic
    on the same target; the actor ascends the critics' mean. An update costs about n_critics times more."""
    critic_subset: int = 2
    """With ``n_critics > 1``: the target takes the minimum over this many target critics drawn at random for
    each update (REDQ's M), which keeps the ensemble's over-estimation in check."""
    torch_threads: int = 1
    """torch.set_num_threads for this process. The networks are small, so more intra-op threads gain little,
    and they compete for the cores with the environments and with any other process."""
    flush_denormal: bool = True
    """torch.set_flush_denormal: flush denormal floats, which appear in the weights and Adam moments as training
    goes on, to zero. CPU arithmetic on denormals is slow, and zero is numerically harmless here."""
    eval_every: int = 5_000
    """Evaluate the deterministic policy every this many training env steps (0 disables periodic eval)."""
    eval_episodes: int = 20
    """Episodes per evaluation; success is info['is_success'] at the final step."""
    checkpoint_every: int = 50_000
    """Also checkpoint (checkpoint.pt, the replay data added since the last one, policy.pt) at every multiple of
    this many env steps (0: not by steps). A run always checkpoints at its end."""
    checkpoint_seconds: float = 60.0
    """Checkpoint at the first episode boundary that would end this many seconds of wall-clock after the last
    checkpoint (0: not by time), so that a kill or a crash loses at most about this much training."""
    train_success_window: int = 100
    """Number of recent training episodes averaged for the reported training success."""
    start_curriculum: Literal["none", "reverse", "plan"] = "none"
    """Where part of a skill's training starts come from besides its L⁻¹ samples: 'none', or 'reverse', a
    reverse start curriculum (compilers/dmc/curriculum.py): starts a few random control steps from a state
    where the operator has just succeeded, moved further as the skill succeeds from them. For a skill that
    learns nothing from its own starts (they lie too far from its goal to ever succeed while exploring).
    Evaluation still starts from L⁻¹ samples only. 'plan' is a monolithic baseline's (and only its): part of
    its episodes start from the states along the training plan inside its stage (compilers/dmc/monolithic.py)."""
    curriculum_fraction: float = 0.5
    """Fraction of training episodes that start from the curriculum (the rest from L⁻¹ samples, or from the
    stage's start with 'plan')."""
    curriculum_first_steps: int = 2
    """Most random control steps between the after-state and a start at the curriculum's first level."""
    curriculum_growth: float = 1.5
    """Factor by which that horizon grows per level (by at least one step): 2, 3, 4, 6, 9, 14, 21, 32, 48, 50."""
    curriculum_max_steps: int = 50
    """Largest horizon, where the level stops rising (50: one episode of random actions)."""
    curriculum_check_every: int = 2_000
    """Env steps between two checks of the curriculum's level (episodes of the deterministic policy from
    starts of that level, not counted as env steps, like evaluation)."""
    curriculum_window: int = 10
    """Episodes per check."""
    curriculum_advance: float = 0.8
    """Success of a check at which the level rises."""
    stage_episodes: Literal["task", "plan"] = "task"
    """A staged monolithic baseline's (CB's) episode length in each stage: 'task', the task's monolithic episode
    in every stage; 'plan', each stage the time the training plan gives the skills of its span (the sum of their
    episode lengths), as a curriculum of tasks of growing size gives each its own episode. Only CB has stages."""

    def __post_init__(self) -> None:
        """Refuse values no run can use (a ValueError naming the field, which `--config` reports as one line)."""
        at_least = {"n_envs": 1, "batch_size": 1, "n_step": 1, "n_critics": 1, "checkpoint_every": 0,
                    "checkpoint_seconds": 0, "target_cycle_steps": 0}
        for name, low in at_least.items():
            if getattr(self, name) < low:
                raise ValueError(f"{name} must be >= {low}, not {getattr(self, name)}")
        if self.n_critics > 1 and not 1 <= self.critic_subset <= self.n_critics:
            raise ValueError(f"critic_subset must lie in 1 .. n_critics ({self.n_critics}), not {self.critic_subset}")
        if self.stage_episodes not in ("task", "plan"):
            raise ValueError(f"stage_episodes must be 'task' or 'plan', not {self.stage_episodes!r}")



# ----------------------------------------------------------------------------------------------
# Normaliser
# ----------------------------------------------------------------------------------------------
def _normalize(x: np.ndarray, mean: np.ndarray, inv_std: np.ndarray, clip_obs: float, clip: float,
               out: np.ndarray | None) -> np.ndarray:
    """``clip((clip(x, -clip_obs, clip_obs) - mean) * inv_std, -clip, clip)`` in float32, into ``out`` if given."""
    if out is None:
        out = np.empty(np.shape(x), np.float32)
    # ufuncs directly: np.clip's Python wrapper costs more than the arithmetic at these sizes.
    np.minimum(x, clip_obs, out=out)
    np.maximum(out, -clip_obs, out=out)
    out -= mean
    out *= inv_std
    np.minimum(out, clip, out=out)
    np.maximum(out, -clip, out=out)
    return out


class Normalizer:
    """Running mean/std (parallel Welford in float64) with baselines' clipping.

    ``normalize(x) = clip((clip(x, -clip_obs, clip_obs) - mean) / max(std, eps), -clip, clip)``.
    Statistics are updated with ``clip(x, -clip_obs, clip_obs)``.

    A feature that never varied in what the statistics saw (std under ``CONSTANT_STD``, e.g. a context slot no
    training start filled) normalises to 0 whatever its value: the network's weights on it were never trained,
    so baselines' ``(x - mean) / eps`` would feed it up to ``clip`` of noise the first time the value differs.
    """

    CONSTANT_STD = 1e-6  # below a micron (or micro-anything): a constant up to float rounding

    def __init__(self, size: int, eps: float = 0.01, clip: float = 5.0, clip_obs: float = 200.0):
        self.size, self.eps, self.clip, self.clip_obs = int(size), float(eps), float(clip), float(clip_obs)
        self.count = 0
        self.mean64 = np.zeros(size, np.float64)
        self.m2 = np.zeros(size, np.float64)
        self._refresh()

    @property
    def std(self) -> np.ndarray:
        var = self.m2 / self.count if self.count > 0 else np.ones(self.size)
        return np.maximum(np.sqrt(var), self.eps)

    def _refresh(self) -> None:
        self.mean = self.mean64.astype(np.float32)
        inv = 1.0 / self.std
        if self.count > 0:
            inv[np.sqrt(self.m2 / self.count) < self.CONSTANT_STD] = 0.0
        self.inv_std = inv.astype(np.float32)

    def update(self, x: np.ndarray) -> None:
        x = np.clip(np.asarray(x, np.float64).reshape(-1, self.size), -self.clip_obs, self.clip_obs)
        n = x.shape[0]
        if n == 0:
            return
        bmean = x.mean(axis=0)
        bm2 = ((x - bmean) ** 2).sum(axis=0)
        tot = self.count + n
        delta = bmean - self.mean64
        self.mean64 = self.mean64 + delta * (n / tot)
        self.m2 = self.m2 + bm2 + delta**2 * (self.count * n / tot)
        self.count = tot
        self._refresh()

    def normalize(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Normalise ``x`` (float32 result); writes into ``out`` (may be a strided view) when given."""
        return _normalize(x, self.mean, self.inv_std, self.clip_obs, self.clip, out)

    def state_dict(self) -> dict:
        return {"count": int(self.count), "mean": torch.from_numpy(self.mean64.copy()), "m2": torch.from_numpy(self.m2.copy()),
                "eps": self.eps, "clip": self.clip, "clip_obs": self.clip_obs}

    def load_state_dict(self, state: dict) -> None:
        mean = np.asarray(state["mean"].numpy(), np.float64)
        if mean.shape != (self.size,):
            raise ValueError(f"normaliser size {mean.shape} != {(self.size,)}")
        self.count = int(state["count"])
        self.mean64 = mean.copy()
        self.m2 = np.asarray(state["m2"].numpy(), np.float64).copy()
        self.eps, self.clip, self.clip_obs = float(state["eps"]), float(state["clip"]), float(state["clip_obs"])
        self._refresh()

    @classmethod
    def from_state_dict(cls, state: dict) -> "Normalizer":
        norm = cls(int(state["mean"].numel()), state["eps"], state["clip"], state["clip_obs"])
        norm.load_state_dict(state)
        return norm


def slot_count(width: int, head: int, slot: int, tail: int, what: str) -> int:
    """k where `width` = head + k x slot + tail, k >= 1; ValueError naming `what` where no k gives it."""
    k, rest = divmod(width - head - tail, slot)
    if rest or k < 1:
        raise ValueError(f"{what} of {width} numbers is not {head} + k x {slot}" + (f" + {tail}" if tail else ""))
    return k


class SlotNormalizer:
    """A ``Normalizer`` for an input made of object slots: ``[head | n x slot | tail]`` (the gripper's numbers,
    one block per object, then numbers about none of them). The statistics of a slot's features are shared by
    every slot (each row updates them once per slot), so that the normalisation of an object does not depend on
    which slot holds it, and one of an input with any number of slots (``normalize`` reads it off the width) is
    defined: a policy trained with two objects normalises a scene of four as it normalised each of the two.

    ``size``, ``mean`` and ``inv_std`` are those of the input of ``n_slots`` slots (the trainer's, whose
    replay rows are that wide)."""

    def __init__(self, head: int, slot: int, tail: int, n_slots: int, eps: float = 0.01, clip: float = 5.0,
                 clip_obs: float = 200.0):
        if slot < 1 or n_slots < 1 or head < 0 or tail < 0:
            raise ValueError(f"a slot input needs slots of at least one number: head {head}, slot {slot}, "
                             f"tail {tail}, {n_slots} slots")
        self.head, self.slot, self.tail, self.n_slots = int(head), int(slot), int(tail), int(n_slots)
        self.parts = [Normalizer(d, eps, clip, clip_obs) for d in (self.head, self.slot, self.tail)]
        self.eps, self.clip, self.clip_obs = float(eps), float(clip), float(clip_obs)
        self.size = self.width(self.n_slots)
        self._expanded: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def width(self, n_slots: int) -> int:
        return self.head + n_slots * self.slot + self.tail

    def slots_of(self, width: int) -> int:
        """The number of slots of an input `width` numbers wide (ValueError where no number of slots gives it)."""
        return slot_count(width, self.head, self.slot, self.tail, "an input")

    @property
    def count(self) -> int:
        return self.parts[0].count if self.head else self.parts[1].count // self.n_slots

    def expanded(self, n_slots: int) -> tuple[np.ndarray, np.ndarray]:
        """(mean, inv_std) of an input of `n_slots` slots (float32, cached until the next update)."""
        if n_slots not in self._expanded:
            h, s, t = self.parts
            self._expanded[n_slots] = (np.concatenate([h.mean, np.tile(s.mean, n_slots), t.mean]),
                                       np.concatenate([h.inv_std, np.tile(s.inv_std, n_slots), t.inv_std]))
        return self._expanded[n_slots]

    @property
    def mean(self) -> np.ndarray:
        return self.expanded(self.n_slots)[0]

    @property
    def inv_std(self) -> np.ndarray:
        return self.expanded(self.n_slots)[1]

    def update(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float64).reshape(-1, self.size)
        h, k = self.head, self.n_slots * self.slot
        for part, cols in zip(self.parts, (x[:, :h], x[:, h:h + k].reshape(-1, self.slot), x[:, h + k:])):
            if part.size:
                part.update(cols)
        self._expanded.clear()

    def normalize(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """As ``Normalizer.normalize``, for an input of any number of slots."""
        mean, inv = self.expanded(self.slots_of(np.shape(x)[-1]))
        return _normalize(x, mean, inv, self.clip_obs, self.clip, out)

    def state_dict(self) -> dict:
        return {"slots": [self.head, self.slot, self.tail, self.n_slots],
                "parts": [p.state_dict() for p in self.parts], "eps": self.eps, "clip": self.clip,
                "clip_obs": self.clip_obs}

    def load_state_dict(self, state: dict) -> None:
        if [int(v) for v in state["slots"]] != [self.head, self.slot, self.tail, self.n_slots]:
            raise ValueError(f"slot normaliser {list(state['slots'])} != {[self.head, self.slot, self.tail, self.n_slots]}")
        for part, sd in zip(self.parts, state["parts"], strict=True):
            part.load_state_dict(sd)
        self.eps, self.clip, self.clip_obs = float(state["eps"]), float(state["clip"]), float(state["clip_obs"])
        self._expanded.clear()

    @classmethod
    def from_state_dict(cls, state: dict) -> "SlotNormalizer":
        head, slot, tail, n = (int(v) for v in state["slots"])
        norm = cls(head, slot, tail, n, state["eps"], state["clip"], state["clip_obs"])
        norm.load_state_dict(state)
        return norm


def normalizer_from_state(state: dict) -> Normalizer | SlotNormalizer:
    """The normaliser a state dict describes: a ``SlotNormalizer``'s has its slot structure (``slots``)."""
    return SlotNormalizer.from_state_dict(state) if "slots" in state else Normalizer.from_state_dict(state)


# ----------------------------------------------------------------------------------------------
# Hindsight replay
# ----------------------------------------------------------------------------------------------
class HerIndices(NamedTuple):
    """Which transitions a batch takes and how their goals are relabelled."""

    ep: np.ndarray
    """Episode index of each sample."""
    t: np.ndarray
    """Time step in [0, L) of each sample, L its episode's length (T where every episode is as long)."""
    future_t: np.ndarray
    """A future time step in [t+1, L]: an index into the episode's L+1 achieved goals."""
    relabel: np.ndarray
    """Mask of the samples whose goal becomes ``achieved_goal[ep, future_t]``."""


class ReplaySamples(NamedTuple):
    """A batch of transitions with relabelled goals (raw, not normalised)."""

    observations: np.ndarray
    """``o[ep, t]``"""
    next_observations: np.ndarray
    """``o[ep, t + 1]``"""
    next_achieved_goals: np.ndarray
    """``ag[ep, t + 1]``, which the reward compares with the goal."""
    goals: np.ndarray
    """The episode's goal at t, or for relabelled samples a future achieved goal."""
    actions: np.ndarray | None
    """``a[ep, t]`` in [-1, 1] (None where actions were not gathered)."""
    rewards: np.ndarray | None
    """``reward_fn(next_achieved_goals, goals)`` (None until computed); an n-step sample's discounted sum."""
    discounts: np.ndarray | None = None
    """An n-step sample's ``gamma^m`` for the bootstrap at ``next_observations`` (None: one step, ``gamma``)."""


def her_indices(n_episodes: int, T: int, batch_size: int, future_p: float, rng: np.random.Generator,
                lengths: np.ndarray | None = None) -> HerIndices:
    """Vectorised 'future' sampling as in baselines' her_sampler: uniform episodes and steps, a future step
    uniform in [t+1, T] for each, relabelled with probability ``future_p``.

    With ``lengths`` (each episode's length, some shorter than T) the transitions are drawn uniformly over all the
    episodes' steps, so that each stored transition is as likely as with episodes of one length, and the
    future step uniformly in [t+1, L] of its own episode."""
    if lengths is None:
        ep = rng.integers(0, n_episodes, size=batch_size)
        t = rng.integers(0, T, size=batch_size)
        L: int | np.ndarray = T
    else:
        ends = np.cumsum(np.asarray(lengths[:n_episodes], np.int64))
        k = rng.integers(0, ends[-1], size=batch_size)
        ep = np.searchsorted(ends, k, side="right")
        L = np.asarray(lengths, np.int64)[ep]
        t = k - (ends[ep] - L)
    relabel = rng.random(batch_size) < future_p
    future_t = t + 1 + (rng.random(batch_size) * (L - t)).astype(np.int64)
    return HerIndices(ep, t, future_t, relabel)


def relabel_batch(o, ag, g, a, idx: HerIndices) -> ReplaySamples:
    """Gather the transitions ``idx`` from episode arrays, goals relabelled; rewards are left to the caller."""
    ep, t = idx.ep, idx.t
    goals = g[ep, t]
    goals[idx.relabel] = ag[ep[idx.relabel], idx.future_t[idx.relabel]]
    return ReplaySamples(o[ep, t], o[ep, t + 1], ag[ep, t + 1], goals, None if a is None else a[ep, t], None)


class HerReplayBuffer:
    """Whole episodes in arrays ``o[N, T+1, od]``, ``ag[N, T+1, gd]``, ``g[N, T, gd]``, ``a[N, T, ad]`` (FIFO),
    and each one's length in ``length[N]``: T, or fewer steps for an episode shorter than the longest (the rest of
    its rows zeros, never sampled). The capacity counts episodes of T steps. Where the held episodes differ in
    length, ``her_indices`` draws by their lengths (T only bounds them).

    ``reward_fn(achieved_goal, desired_goal) -> rewards`` (vectorised) recomputes rewards for
    relabelled goals at sample time.  Episode number ``k`` (counting every episode ever stored,
    ``n_added`` of them) sits in slot ``k % capacity``.
    """

    def __init__(self, obs_dim: int, goal_dim: int, act_dim: int, T: int, capacity_transitions: int,
                 reward_fn: Callable[[np.ndarray, np.ndarray], np.ndarray], future_p: float):
        self.T = int(T)
        self.capacity = max(1, int(capacity_transitions) // self.T)
        self.reward_fn, self.future_p = reward_fn, float(future_p)
        self.dims = (int(obs_dim), int(goal_dim), int(act_dim))
        # np.zeros maps lazily: untouched parts of a large buffer cost no memory.
        self.o = np.zeros((self.capacity, T + 1, obs_dim), np.float32)
        self.ag = np.zeros((self.capacity, T + 1, goal_dim), np.float32)
        self.g = np.zeros((self.capacity, T, goal_dim), np.float32)
        self.a = np.zeros((self.capacity, T, act_dim), np.float32)
        self.length = np.full(self.capacity, self.T, np.int64)
        self.n_stored = 0
        self.ptr = 0
        self.n_added = 0

    def __len__(self) -> int:
        return int(self.length[:self.n_stored].sum())

    def _lengths(self) -> np.ndarray | None:
        """The stored episodes' lengths where some are shorter than T, else None (one length: the plain draw)."""
        held = self.length[:self.n_stored]
        return None if bool((held == self.T).all()) else held

    def store(self, o: np.ndarray, ag: np.ndarray, g: np.ndarray, a: np.ndarray) -> None:
        """Store a batch of whole episodes (leading axis = episodes) of one length, T or fewer steps."""
        n, L = o.shape[0], a.shape[1]
        if not 1 <= L <= self.T:
            raise ValueError(f"an episode of {L} steps does not fit a replay buffer of {self.T}-step episodes")
        idx = (self.ptr + np.arange(n)) % self.capacity
        if L == self.T:
            self.o[idx], self.ag[idx], self.g[idx], self.a[idx] = o, ag, g, a
        else:
            for arr, new, steps in ((self.o, o, L + 1), (self.ag, ag, L + 1), (self.g, g, L), (self.a, a, L)):
                block = np.zeros((n,) + arr.shape[1:], np.float32)
                block[:, :steps] = new
                arr[idx] = block
        self.length[idx] = L
        self.ptr = int((self.ptr + n) % self.capacity)
        self.n_stored = int(min(self.capacity, self.n_stored + n))
        self.n_added += n

    # Sampling, in three steps: which transitions, gather them with relabelled goals, recompute rewards.
    def sample_indices(self, batch_size: int, rng: np.random.Generator) -> HerIndices:
        return her_indices(self.n_stored, self.T, batch_size, self.future_p, rng, self._lengths())

    def gather(self, idx: HerIndices) -> ReplaySamples:
        batch = relabel_batch(self.o, self.ag, self.g, self.a, idx)
        rewards = np.asarray(self.reward_fn(batch.next_achieved_goals, batch.goals), np.float32).reshape(-1)
        return batch._replace(rewards=rewards)

    def gather_n_step(self, idx: HerIndices, n_step: int, gamma: float) -> ReplaySamples:
        """``gather`` with n-step returns: the rewards of steps t .. t+m-1 (m = min(n_step, L - t), L the episode's
        length) against the sample's goal, discounted and summed; ``next_observations`` is ``o[ep, t + m]``,
        ``discounts`` gamma^m."""
        batch = relabel_batch(self.o, self.ag, self.g, self.a, idx)
        B, n = idx.t.shape[0], int(n_step)
        L = self.length[idx.ep]
        m = np.minimum(n, L - idx.t)
        k = np.arange(n)
        steps = np.minimum(idx.t[:, None] + 1 + k[None, :], L[:, None])  # (B, n) into the L+1 achieved goals
        achieved = self.ag[idx.ep[:, None], steps].reshape(B * n, -1)
        r = np.asarray(self.reward_fn(achieved, np.repeat(batch.goals, n, axis=0)), np.float32).reshape(B, n)
        weights = np.where(k[None, :] < m[:, None], np.float32(gamma) ** k[None, :].astype(np.float32), 0.0)
        return batch._replace(next_observations=self.o[idx.ep, idx.t + m],
                              rewards=(r * weights).sum(axis=1, dtype=np.float32),
                              discounts=(np.float32(gamma) ** m.astype(np.float32)).astype(np.float32))

    def sample(self, batch_size: int, rng: np.random.Generator, n_step: int = 1, gamma: float = 1.0) -> ReplaySamples:
        """Sample transitions with 'future' relabelling; rewards recomputed with ``reward_fn`` (n-step sums
        discounted by ``gamma`` when ``n_step > 1``)."""
        idx = self.sample_indices(batch_size, rng)
        return self.gather(idx) if n_step <= 1 else self.gather_n_step(idx, n_step, gamma)

    def state_arrays(self) -> dict[str, np.ndarray]:
        """The filled part only, in storage order, plus the write pointer and counts."""
        n = self.n_stored
        return {"o": self.o[:n], "ag": self.ag[:n], "g": self.g[:n], "a": self.a[:n], "length": self.length[:n],
                "ptr": np.array(self.ptr, np.int64), "n_stored": np.array(n, np.int64),
                "n_added": np.array(self.n_added, np.int64)}

    def load_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        n = int(arrays["n_stored"])
        if n > self.capacity:
            raise ValueError(f"stored {n} episodes exceed the capacity of {self.capacity}")
        for key in ("o", "ag", "g", "a"):
            src, dst = arrays[key], getattr(self, key)
            if src.shape != (n,) + dst.shape[1:]:
                raise ValueError(f"replay array {key!r} has shape {src.shape}, expected {(n,) + dst.shape[1:]}")
            dst[:n] = src
        # Files of runs from before episodes could differ in length hold none: every episode had T steps.
        length = np.asarray(arrays["length"], np.int64) if "length" in arrays else np.full(n, self.T, np.int64)
        if length.shape != (n,) or n and not ((length >= 1) & (length <= self.T)).all():
            raise ValueError(f"replay array 'length' has shape {length.shape} or lengths outside 1 .. {self.T}")
        self.length[:n], self.length[n:] = length, self.T
        self.n_stored, self.ptr = n, int(arrays["ptr"])
        # Files without the count (whole-buffer files of older runs): the smallest count that fits the ring.
        self.n_added = int(arrays["n_added"]) if "n_added" in arrays else (n if n < self.capacity else n + self.ptr)


# ----------------------------------------------------------------------------------------------
# Networks and the standalone policy
# ----------------------------------------------------------------------------------------------
def build_mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, tanh: bool = False) -> nn.Sequential:
    layers: list[nn.Module] = []
    last = in_dim
    for h in hidden:
        layers += [nn.Linear(last, h), nn.ReLU()]
        last = h
    layers.append(nn.Linear(last, out_dim))
    if tanh:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class EnsembleMLP(nn.Module):
    """``n`` MLPs of one shape evaluated together: batched matrix products over stacked weights, so that an
    ensemble of critics costs a few large products rather than n small ones. ``forward(x)`` maps a batch
    ``(B, in)`` to ``(n, B, out)``. Each member is initialised as ``nn.Linear`` would be."""

    def __init__(self, n: int, in_dim: int, hidden: tuple[int, ...], out_dim: int):
        super().__init__()
        sizes = [in_dim, *hidden, out_dim]
        self.weights, self.biases = nn.ParameterList(), nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(fan_in)
            self.weights.append(nn.Parameter(torch.empty(n, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(n, 1, fan_out).uniform_(-bound, bound)))
        self.n = int(n)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = x.unsqueeze(0).expand(self.n, *x.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = torch.relu(h)
        return h


@dataclass(frozen=True)
class ObjectInput:
    """How a flat ``[observation, goal]`` input is made of object slots, for networks shared across objects:
    the observation is ``[obs_head | n x obs_slot]`` (the gripper's numbers, then one block per object), the goal
    ``[n x goal_slot | goal_tail]`` (one block per object, then numbers about none of them, e.g. LR's landmark
    flags). An env says its input is so with ``env.unwrapped.object_input`` (a dict of these four numbers)."""

    obs_head: int
    obs_slot: int
    goal_slot: int
    goal_tail: int = 0

    @classmethod
    def from_dict(cls, d: dict) -> "ObjectInput":
        return cls(int(d["obs_head"]), int(d["obs_slot"]), int(d["goal_slot"]), int(d.get("goal_tail", 0)))

    def describe(self) -> dict:
        return dataclasses.asdict(self)

    def n_slots(self, obs_dim: int) -> int:
        """The number of objects of an observation `obs_dim` numbers wide."""
        return slot_count(obs_dim, self.obs_head, self.obs_slot, 0, "an observation")

    def normalizers(self, obs_dim: int, eps: float, clip: float, clip_obs: float) -> tuple[SlotNormalizer, SlotNormalizer]:
        """Observation and goal normalisers of an input with ``n_slots(obs_dim)`` slots."""
        k = self.n_slots(obs_dim)
        return (SlotNormalizer(self.obs_head, self.obs_slot, 0, k, eps, clip, clip_obs),
                SlotNormalizer(0, self.goal_slot, self.goal_tail, k, eps, clip, clip_obs))


class ObjectNet(nn.Module):
    """A network shared across objects (Deep Sets, Zaheer et al. 2017, with one round of context): each object
    slot's numbers, with the gripper's (and, for a critic, the action) beside them, go through one embedding
    layer shared by all slots (``hidden[0]`` wide); a second shared layer (``hidden[1]``) reads each embedding
    beside the maximum over all of them, so that an object is seen in the context of the others (which cube is
    placed, which is next); the maximum over the slots of that, with the gripper's numbers and the goal's tail,
    goes through the head MLP (``hidden[2:]``) to the output: as many hidden layers as the plain MLP of the same
    ``hidden_sizes``. The maximum, not the mean or the sum: the features of the one cube that matters pass
    unscaled whatever the number of cubes.

    The output depends on neither the slots' number nor their order, so a policy trained on two cubes acts on a
    scene of four with every cube seen, and no slot is empty or ever fixed. ``forward`` takes the flat normalised
    input ``[observation, goal(, action)]`` of any number of slots, with any leading batch shape. The context
    round is two products (own embedding, and the maximum's, broadcast) rather than a self-attention layer,
    whose extra products would make every update of the CPU-bound trainer dearer still."""

    def __init__(self, spec: ObjectInput, hidden: tuple[int, ...], out_dim: int, act_dim: int = 0,
                 tanh: bool = False):
        super().__init__()
        if len(hidden) < 2:
            raise ValueError(f"a network shared across objects needs two or more hidden sizes, not {list(hidden)}")
        self.spec, self.act_dim = spec, int(act_dim)
        d0, d1 = int(hidden[0]), int(hidden[1])
        self.embed = nn.Linear(spec.obs_head + spec.obs_slot + spec.goal_slot + self.act_dim, d0)
        # [e, max over all slots of e (this one's included)] @ W, in two products; `others` names the pooled half
        self.own, self.others = nn.Linear(d0, d1), nn.Linear(d0, d1, bias=False)
        self.head = build_mlp(d1 + spec.obs_head + spec.goal_tail + self.act_dim, tuple(hidden[2:]), out_dim, tanh)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        sp, lead = self.spec, x.shape[:-1]
        x = x.reshape(-1, x.shape[-1])
        k, rest = divmod(x.shape[-1] - sp.obs_head - sp.goal_tail - self.act_dim, sp.obs_slot + sp.goal_slot)
        if rest or k < 1:
            raise ValueError(f"an input of {x.shape[-1]} numbers is no whole number of object slots")
        o_end = sp.obs_head + k * sp.obs_slot
        g_end = o_end + k * sp.goal_slot
        gripper, tail, action = x[:, :sp.obs_head], x[:, g_end:g_end + sp.goal_tail], x[:, g_end + sp.goal_tail:]
        parts = [gripper.unsqueeze(1).expand(-1, k, -1), x[:, sp.obs_head:o_end].reshape(-1, k, sp.obs_slot),
                 x[:, o_end:g_end].reshape(-1, k, sp.goal_slot)]
        if self.act_dim:
            parts.append(action.unsqueeze(1).expand(-1, k, -1))
        e = torch.relu(self.embed(torch.cat(parts, dim=-1)))
        e = torch.relu(self.own(e) + self.others(e.amax(dim=1, keepdim=True)))
        out = self.head(torch.cat([e.amax(dim=1), gripper, tail, action], dim=-1))
        return out.reshape(*lead, out.shape[-1])


class ObjectEnsemble(nn.Module):
    """``n`` ObjectNets, one after the other (not batched as EnsembleMLP's products are): ``forward(x)`` maps
    ``(B, in)`` to ``(n, B, out)``, EnsembleMLP's shape, so the trainer's ensemble code serves both."""

    def __init__(self, n: int, spec: ObjectInput, hidden: tuple[int, ...], out_dim: int, act_dim: int = 0):
        super().__init__()
        self.members = nn.ModuleList(ObjectNet(spec, hidden, out_dim, act_dim) for _ in range(n))
        self.n = int(n)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.stack([m(x) for m in self.members])


def build_actor(in_dim: int, hidden: tuple[int, ...], act_dim: int, objects: ObjectInput | None = None) -> nn.Module:
    """The actor: an MLP over the flat input, or with `objects` a network shared across its object slots."""
    return build_mlp(in_dim, hidden, act_dim, tanh=True) if objects is None else \
        ObjectNet(objects, hidden, act_dim, tanh=True)


def build_critic(in_dim: int, hidden: tuple[int, ...], act_dim: int, n_critics: int = 1,
                 objects: ObjectInput | None = None) -> nn.Module:
    """The critic of ``[observation, goal, action]`` (``in_dim`` without the action): one, or an ensemble."""
    if objects is None:
        return build_mlp(in_dim + act_dim, hidden, 1) if n_critics == 1 else \
            EnsembleMLP(n_critics, in_dim + act_dim, hidden, 1)
    return ObjectNet(objects, hidden, 1, act_dim) if n_critics == 1 else \
        ObjectEnsemble(n_critics, objects, hidden, 1, act_dim)


def _obs_arrays(obs: dict) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(obs["observation"], np.float32), np.asarray(obs["desired_goal"], np.float32)


class Policy:
    """Deterministic actor plus normalisers (no optimiser): ``Policy.load(path).act(obs_dict)``.

    With `objects` the actor is an ``ObjectNet`` and the normalisers ``SlotNormalizer``s: the policy acts on
    inputs of any number of object slots (``obs_dim``, ``goal_dim`` are those it was trained with)."""

    def __init__(self, actor: nn.Module, o_norm: Normalizer | SlotNormalizer, g_norm: Normalizer | SlotNormalizer,
                 action_low: np.ndarray, action_high: np.ndarray, hidden_sizes: tuple[int, ...],
                 metadata: dict | None = None, objects: ObjectInput | None = None):
        self.actor, self.o_norm, self.g_norm, self.objects = actor.eval(), o_norm, g_norm, objects
        self.action_low = np.asarray(action_low, np.float32)
        self.action_high = np.asarray(action_high, np.float32)
        self.hidden_sizes = tuple(int(h) for h in hidden_sizes)
        self.metadata = dict(metadata or {})
        self.obs_dim, self.goal_dim = o_norm.size, g_norm.size
        self.act_dim = int(self.action_low.shape[0])
        self._unit_box = bool(np.all(self.action_low == -1.0) and np.all(self.action_high == 1.0))

    def normalized_input(self, observation: np.ndarray, goal: np.ndarray) -> np.ndarray:
        od = observation.shape[-1]
        if self.objects is not None:
            k_obs, k_goal = self.o_norm.slots_of(od), self.g_norm.slots_of(goal.shape[-1])
            if k_obs != k_goal:
                raise ValueError(f"an observation of {k_obs} object slots with a goal of {k_goal}")
        x = np.empty(observation.shape[:-1] + (od + goal.shape[-1],), np.float32)
        self.o_norm.normalize(observation, out=x[..., :od])
        self.g_norm.normalize(goal, out=x[..., od:])
        return x

    def act_unit(self, observation: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Actions in [-1, 1] for (batched or single) raw observation and goal arrays."""
        x = torch.from_numpy(self.normalized_input(observation, goal))
        with torch.inference_mode():
            return self.actor(x).numpy()

    def to_env_action(self, u: np.ndarray) -> np.ndarray:
        """Map actions in [-1, 1] linearly onto the env's Box bounds (identity for a [-1, 1] Box)."""
        if self._unit_box:
            return u
        return np.clip(self.action_low + (u + 1.0) * 0.5 * (self.action_high - self.action_low),
                       self.action_low, self.action_high)

    def act(self, obs: dict) -> np.ndarray:
        """Deterministic env action for one observation dict (or a dict of batched arrays)."""
        return self.to_env_action(self.act_unit(*_obs_arrays(obs)))

    def state_dict(self) -> dict:
        return {"format": POLICY_FORMAT, "actor": self.actor.state_dict(), "hidden_sizes": list(self.hidden_sizes),
                "o_norm": self.o_norm.state_dict(), "g_norm": self.g_norm.state_dict(),
                "action_low": torch.from_numpy(self.action_low.copy()),
                "action_high": torch.from_numpy(self.action_high.copy()), "metadata": self.metadata,
                **({"objects": self.objects.describe()} if self.objects is not None else {})}

    def save(self, path: str | os.PathLike) -> pathlib.Path:
        return save_torch(self.state_dict(), path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Policy":
        state = load_torch(path, what="policy file")
        if not isinstance(state, dict) or state.get("format") != POLICY_FORMAT:
            raise CheckpointError(f"{path} is not a sicdsl DDPG+HER policy file")
        try:
            o_norm, g_norm = normalizer_from_state(state["o_norm"]), normalizer_from_state(state["g_norm"])
            low = state["action_low"].numpy()
            objects = ObjectInput.from_dict(state["objects"]) if state.get("objects") else None
            actor = build_actor(o_norm.size + g_norm.size, tuple(state["hidden_sizes"]), low.shape[0], objects)
            actor.load_state_dict(state["actor"])
            return cls(actor, o_norm, g_norm, low, state["action_high"].numpy(), state["hidden_sizes"],
                       state["metadata"], objects)
        except (KeyError, ValueError, RuntimeError, TypeError, AttributeError):
            raise CheckpointError(f"policy file {path} is corrupt or truncated: its contents are incomplete; "
                                  "delete it or retrain") from None


# ----------------------------------------------------------------------------------------------
# Trainer
# ----------------------------------------------------------------------------------------------
def _episode_length(env, configured: int | None) -> int:
    if configured:
        return int(configured)
    spec = getattr(env, "spec", None)
    if spec is not None and getattr(spec, "max_episode_steps", None):
        return int(spec.max_episode_steps)
    length = getattr(env.unwrapped, "episode_length", None)
    if length:
        return int(length)
    raise ValueError("episode length unknown: set DDPGHERConfig.episode_length, env.spec.max_episode_steps "
                     "or env.unwrapped.episode_length")


def _seed(base: int, stream: int, index: int) -> int:
    """Independent, reproducible reset seed for (stream, index); stream 0 = training, 1 = evaluation."""
    return int(np.random.SeedSequence([int(base), int(stream), int(index)]).generate_state(1)[0])


def _to_float(value) -> float:
    return float(np.asarray(value, dtype=np.float64).reshape(-1)[0])


class Trainer:
    """DDPG+HER trainer for one skill; see the module docstring for the schedule.

    ``out_dir`` receives the run: checkpoints and policy.pt (``checkpoint.py``), train.log, progress.csv,
    TensorBoard events, learning_curve.png and summary.json (``runlog.py``).  One training at a time holds
    the directory.  ``resume=True`` continues from its checkpoint (exactly: the same weights and progress rows
    as an uninterrupted run); without a checkpoint it starts fresh and says so in ``notices``.  A fresh start
    refuses a directory that holds a trained run unless ``overwrite=True``.
    """

    def __init__(self, env_fn: Callable[[], Any], config: DDPGHERConfig, out_dir: pathlib.Path, metadata: dict,
                 resume: bool = False, progress: bool = True, name: str = "skill", overwrite: bool = False,
                 eval_env_fn: Callable[[], Any] | None = None, curriculum: Any = None,
                 curriculum_env_fn: Callable[[], Any] | None = None, decided: Collection[str] = ()):
        self.env_fn, self.cfg, self.name, self.progress = env_fn, config, name, progress
        # Config fields the caller changed on purpose before a resume (the staged recipe switching a start
        # curriculum on): their change goes to train.log, not to the user as a warning.
        self.decided = frozenset(decided)
        # Evaluation envs (default: env_fn's); training envs with a start curriculum do not measure the skill.
        self.eval_env_fn = eval_env_fn or env_fn
        # A start curriculum the training envs share (compilers/dmc/curriculum.py: check_every, window, judge,
        # describe, state_dict, load_state_dict), checked with the deterministic policy in curriculum_env_fn's
        # envs, which start every episode from it. Its level is part of the checkpoint, so that a resumed run
        # draws the starts an uninterrupted one would.
        if (curriculum is None) != (curriculum_env_fn is None):
            raise ValueError("a start curriculum needs the envs of its checks (curriculum_env_fn), and they need it")
        self.curriculum, self.curriculum_env_fn = curriculum, curriculum_env_fn
        self._curriculum_envs: list | None = None
        self.out_dir = pathlib.Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.metadata = dict(metadata or {})
        self.notices: list[str] = []  # sentences for the user: no checkpoint to resume, nothing to do
        self.envs: list = []
        self._eval_envs: list | None = None
        self._lock = RunLock(self.out_dir)
        self.runlog = RunLog(self.out_dir, name, progress)
        self.checkpointer = Checkpointer(self.out_dir)
        self.ckpt_path, self.policy_path = self.checkpointer.ckpt_path, self.checkpointer.policy_path
        try:
            resuming = claim_run_dir(self.out_dir, resume, overwrite, self.checkpointer.exists())
            self._build()
            if resuming:
                self._restore()
            else:
                self._start_fresh(resume)
        except BaseException:
            self.close()
            raise
        self.runlog.log(f"{self.name}: obs_dim={self.obs_dim} goal_dim={self.goal_dim} act_dim={self.act_dim} "
                        f"T={self.T} n_envs={self.cfg.n_envs} env_steps={self.env_steps}")

    def _build(self) -> None:
        cfg = self.cfg
        torch.set_num_threads(int(cfg.torch_threads))
        if cfg.flush_denormal:
            torch.set_flush_denormal(True)

        # Environments: a plain list stepped in lock-step (cheaper than a subprocess vector env on 2 cores).
        self.envs = [self.env_fn() for _ in range(cfg.n_envs)]
        env0 = self.envs[0]
        self.T = _episode_length(env0, cfg.episode_length)
        space = getattr(env0, "observation_space", None)
        if space is not None and hasattr(space, "spaces") and "observation" in space.spaces:
            self.obs_dim = int(np.prod(space["observation"].shape))
            self.goal_dim = int(np.prod(space["desired_goal"].shape))
        else:
            o, _ = env0.reset(seed=_seed(cfg.seed, 2, 0))
            self.obs_dim, self.goal_dim = int(np.size(o["observation"])), int(np.size(o["desired_goal"]))
        self.act_dim = int(np.prod(env0.action_space.shape))
        low = np.broadcast_to(np.asarray(env0.action_space.low, np.float32), (self.act_dim,))
        high = np.broadcast_to(np.asarray(env0.action_space.high, np.float32), (self.act_dim,))
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise ValueError("action space must be bounded")
        self._compute_reward = env0.unwrapped.compute_reward

        # Networks, targets and optimisers.
        torch.manual_seed(cfg.seed)
        D = self.obs_dim + self.goal_dim
        hidden = tuple(cfg.hidden_sizes)
        # An env whose input is a set of object slots says so; its networks are then shared across objects.
        described = getattr(env0.unwrapped, "object_input", None)
        self.objects = ObjectInput.from_dict(described) if described else None
        self.actor = build_actor(D, hidden, self.act_dim, self.objects)
        self.critic = build_critic(D, hidden, self.act_dim, cfg.n_critics, self.objects)
        self.actor_targ, self.critic_targ = copy.deepcopy(self.actor), copy.deepcopy(self.critic)
        for p in [*self.actor_targ.parameters(), *self.critic_targ.parameters()]:
            p.requires_grad_(False)
        self._actor_params = list(self.actor.parameters())
        self._main_params = self._actor_params + list(self.critic.parameters())
        self._targ_params = list(self.actor_targ.parameters()) + list(self.critic_targ.parameters())
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, fused=True)
        if self.objects is None:
            self.o_norm = Normalizer(self.obs_dim, cfg.norm_eps, cfg.norm_clip, cfg.clip_obs)
            self.g_norm = Normalizer(self.goal_dim, cfg.norm_eps, cfg.norm_clip, cfg.clip_obs)
        else:
            self.o_norm, self.g_norm = self.objects.normalizers(self.obs_dim, cfg.norm_eps, cfg.norm_clip, cfg.clip_obs)
            if self.g_norm.size != self.goal_dim:
                raise ValueError(f"the goal of {self.goal_dim} numbers is not {self.o_norm.n_slots} slots of "
                                 f"{self.objects.goal_slot} and {self.objects.goal_tail} more")
        self._refresh_norm_cache()
        self.policy = Policy(self.actor, self.o_norm, self.g_norm, low, high, hidden, self.metadata, self.objects)
        self.actor.train()  # Policy() put it in eval mode; no dropout/batchnorm, so only cosmetic.

        # Replay and the exploration / sampling RNG.
        self.future_p = 1.0 - 1.0 / (1.0 + cfg.replay_k) if cfg.relabel_strategy == "future" else 0.0
        self.buffer = HerReplayBuffer(self.obs_dim, self.goal_dim, self.act_dim, self.T, cfg.buffer_size,
                                      self._reward_fn, self.future_p)
        self.rng = np.random.default_rng(cfg.seed)

        # Preallocated update tensors; the numpy views are filled in place (no copies into torch).
        B = cfg.batch_size
        self._x, self._x2 = torch.zeros(B, D), torch.zeros(B, D)
        self._xa, self._r = torch.zeros(B, D + self.act_dim), torch.zeros(B, 1)
        self._disc = torch.full((B, 1), cfg.gamma)  # gamma^m per sample (n-step); gamma for one step
        self._x_np, self._x2_np, self._xa_np, self._r_np = (t.numpy() for t in (self._x, self._x2, self._xa, self._r))
        self._disc_np = self._disc.numpy()
        self._loss_acc = torch.zeros(2)
        self._q_lo = -1.0 / (1.0 - cfg.gamma) if cfg.clip_target_q else -math.inf
        self._q_hi = 0.0 if cfg.clip_target_q else math.inf

        # Counters and histories (all saved in checkpoints).
        self.env_steps = self.episodes = self.updates = 0
        self._update_credit = 0.0
        self.eval_history: list[dict] = []
        self._recent_success: collections.deque = collections.deque(maxlen=cfg.train_success_window)
        self._saved_at: int | None = None  # env_steps of the last checkpoint, None once state changed since

    # ---------------------------------------------------------------- helpers
    def _notice(self, msg: str) -> None:
        self.notices.append(msg)
        self.runlog.log(msg)

    def _reward_fn(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        return self._compute_reward(achieved, desired, {})

    @property
    def wall_s(self) -> float:
        return self.runlog.wall_s

    @property
    def csv_rows(self) -> list[dict]:
        """The progress rows so far (progress.csv without the header)."""
        return self.runlog.rows

    def _curriculum_env_list(self) -> list:
        if self._curriculum_envs is None:
            self._curriculum_envs = [self.curriculum_env_fn() for _ in range(min(self.cfg.n_envs, self.curriculum.window))]
        return self._curriculum_envs

    def _eval_env_list(self) -> list:
        if self._eval_envs is None:
            self._eval_envs = [self.eval_env_fn() for _ in range(min(self.cfg.n_envs, max(1, self.cfg.eval_episodes)))]
        return self._eval_envs

    # ---------------------------------------------------------------- acting
    def _noisy(self, u: np.ndarray) -> np.ndarray:
        """Baselines exploration: gaussian noise, clip, then with prob random_eps a uniform random action."""
        cfg = self.cfg
        u = np.clip(u + cfg.noise_eps * self.rng.standard_normal(u.shape, dtype=np.float32), -1.0, 1.0)
        rand = self.rng.random(u.shape[0]) < cfg.random_eps
        u[rand] = self.rng.uniform(-1.0, 1.0, size=(int(rand.sum()), u.shape[1]))
        return u

    def act(self, obs: dict, deterministic: bool = True) -> np.ndarray:
        """Env action for one observation dict; exploration noise unless ``deterministic``."""
        o, g = _obs_arrays(obs)
        u = self.policy.act_unit(o.reshape(1, -1), g.reshape(1, -1))
        if not deterministic:
            u = self._noisy(u)
        return self.policy.to_env_action(u[0])

    def _next_length(self, envs: list) -> int:
        """The length of the next episode of every one of ``envs``: T, unless ``episode_length`` is not set in the
        config and they declare a length of their own (``next_episode_length``: a curriculum's stage), which
        they must agree on (they run in lock-step) and which the replay buffer must hold."""
        if self.cfg.episode_length:
            return self.T
        lengths = {int(getattr(env.unwrapped, "next_episode_length", self.T)) for env in envs}
        if len(lengths) != 1 or not 1 <= min(lengths) <= self.T:
            raise ValueError(f"environments stepped together declare next episodes of {sorted(lengths)} steps; "
                             f"they must agree, at most the {self.T} steps of the longest")
        return lengths.pop()

    def _run_episodes(self, envs: list, seeds: list[int], explore: bool):
        """One episode in each of ``envs`` in lock-step; returns episode arrays and final successes."""
        n, T = len(envs), self._next_length(envs)
        o = np.empty((n, T + 1, self.obs_dim), np.float32)
        ag = np.empty((n, T + 1, self.goal_dim), np.float32)
        g = np.empty((n, T, self.goal_dim), np.float32)
        a = np.empty((n, T, self.act_dim), np.float32)
        success = np.zeros(n, np.float32)
        for i, (env, seed) in enumerate(zip(envs, seeds)):
            ob, _ = env.reset(seed=seed)
            o[i, 0], ag[i, 0], g[i, 0] = ob["observation"], ob["achieved_goal"], ob["desired_goal"]
        for t in range(T):
            u = self.policy.act_unit(o[:, t], g[:, t])
            if explore:
                u = self._noisy(u)
            a[:, t] = u
            act = self.policy.to_env_action(u)
            for i, env in enumerate(envs):
                ob, _, _, _, info = env.step(act[i])
                o[i, t + 1], ag[i, t + 1] = ob["observation"], ob["achieved_goal"]
                if t + 1 < T:
                    g[i, t + 1] = ob["desired_goal"]
                else:
                    success[i] = _to_float(info.get("is_success", 0.0))
        return o, ag, g, a, success

    def evaluate(self, n_episodes: int) -> float:
        """Success rate of the deterministic policy over ``n_episodes`` (fixed evaluation seeds)."""
        envs = self._eval_env_list()
        successes = []
        while len(successes) < n_episodes:
            k = min(len(envs), n_episodes - len(successes))
            seeds = [_seed(self.cfg.seed, 1, len(successes) + i) for i in range(k)]
            successes.extend(self._run_episodes(envs[:k], seeds, explore=False)[4].tolist())
        return float(np.mean(successes)) if successes else 0.0

    # ---------------------------------------------------------------- the update
    def _store(self, o, ag, g, a) -> None:
        self.buffer.store(o, ag, g, a)
        # Baselines: update the normalisers from relabelled samples of the new episodes.
        n, T = a.shape[:2]
        batch = relabel_batch(o, ag, g, None, her_indices(n, T, n * T, self.future_p, self.rng))
        self.o_norm.update(batch.observations)
        self.g_norm.update(batch.goals)
        self._refresh_norm_cache()

    def _refresh_norm_cache(self) -> None:
        self._norm_cache = (np.concatenate([self.o_norm.mean, self.g_norm.mean]),
                            np.concatenate([self.o_norm.inv_std, self.g_norm.inv_std]))

    def _fill_batch(self) -> None:
        """Sample a relabelled batch and write it, normalised, into the preallocated update tensors."""
        b = self.buffer.sample(self.cfg.batch_size, self.rng, self.cfg.n_step, self.cfg.gamma)
        od, D = self.obs_dim, self.obs_dim + self.goal_dim
        x, x2, xa = self._x_np, self._x2_np, self._xa_np
        # Raw [o, g] and [o2, g] rows, then one in-place normalisation over the whole matrix
        # (same arithmetic as Normalizer.normalize with the two normalisers' statistics side by side).
        x[:, :od], x[:, od:] = b.observations, b.goals
        x2[:, :od] = b.next_observations
        lo, hi = self._norm_cache
        for m in (x, x2[:, :od]):
            np.minimum(m, self.cfg.clip_obs, out=m)
            np.maximum(m, -self.cfg.clip_obs, out=m)
        x -= lo
        x *= hi
        x2[:, :od] -= lo[:od]
        x2[:, :od] *= hi[:od]
        for m in (x, x2[:, :od]):
            np.minimum(m, self.cfg.norm_clip, out=m)
            np.maximum(m, -self.cfg.norm_clip, out=m)
        x2[:, od:] = x[:, od:]
        xa[:, :D] = x
        xa[:, D:] = b.actions
        self._r_np[:, 0] = b.rewards
        if b.discounts is not None:
            self._disc_np[:, 0] = b.discounts

    def update(self, n_updates: int = 1) -> tuple[float, float]:
        """``n_updates`` gradient updates (critic then actor), then target update(s) per ``target_update``.

        Returns the mean critic and actor losses.
        """
        cfg = self.cfg
        if n_updates <= 0 or self.buffer.n_stored == 0:
            return float("nan"), float("nan")
        x, x2, xa, r = self._x, self._x2, self._xa, self._r
        acc = self._loss_acc.zero_()
        per_update = cfg.target_update == "update"
        every = max(1, round(cfg.updates_per_step * cfg.target_cycle_steps)) if cfg.target_cycle_steps > 0 else 0
        ensemble = cfg.n_critics > 1
        for i in range(n_updates):
            self._fill_batch()
            with torch.no_grad():
                q2 = self.critic_targ(torch.cat([x2, self.actor_targ(x2)], dim=1))
                if ensemble:  # REDQ: the minimum over a random subset of the target critics
                    subset = torch.from_numpy(self.rng.choice(cfg.n_critics, cfg.critic_subset, replace=False))
                    q2 = q2.index_select(0, subset).amin(dim=0)
                y = (r + (self._disc if cfg.n_step > 1 else cfg.gamma) * q2).clamp_(self._q_lo, self._q_hi)
            # One target for every critic; the ensemble's losses are summed so that each critic's gradient is
            # that of its own mean squared error.
            q = self.critic(xa)
            critic_loss = (q - y).pow(2).mean(dim=(-2, -1)).sum() if ensemble else (q - y).pow(2).mean()
            self.critic_opt.zero_grad(set_to_none=True)
            critic_loss.backward()
            self.critic_opt.step()

            pi = self.actor(x)
            actor_loss = -self.critic(torch.cat([x, pi], dim=1)).mean() + cfg.action_l2 * pi.pow(2).mean()
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward(inputs=self._actor_params)  # no gradients into the critic's weights
            self.actor_opt.step()
            with torch.no_grad():
                acc[0] += critic_loss / cfg.n_critics if ensemble else critic_loss
                acc[1] += actor_loss
                if per_update or (every and (self.updates + i + 1) % every == 0):
                    torch._foreach_lerp_(self._targ_params, self._main_params, 1.0 - cfg.polyak)
        if not per_update and not every:
            with torch.no_grad():
                torch._foreach_lerp_(self._targ_params, self._main_params, 1.0 - cfg.polyak)
        self.updates += n_updates
        closs, aloss = (acc / n_updates).tolist()
        return closs, aloss

    # ---------------------------------------------------------------- the training loop
    def _rollout_batch(self) -> None:
        """One episode per environment, stored, then the gradient updates they buy."""
        cfg = self.cfg
        seeds = [_seed(cfg.seed, 0, self.episodes + i) for i in range(cfg.n_envs)]
        o, ag, g, a, success = self._run_episodes(self.envs, seeds, explore=True)
        steps_per_batch = a.shape[0] * a.shape[1]
        self._store(o, ag, g, a)
        self._recent_success.extend(success.tolist())
        self.env_steps += steps_per_batch
        self.episodes += cfg.n_envs

        self._update_credit += cfg.updates_per_step * steps_per_batch
        n_upd = int(self._update_credit + 1e-9)
        self._update_credit -= n_upd
        if n_upd:
            closs, aloss = self.update(n_upd)
            self.runlog.add_losses(closs, aloss, n_upd)

    def train(self, total_env_steps: int) -> dict:
        """Train until ``env_steps >= total_env_steps`` and return the summary.

        ``total_env_steps`` is absolute: a resumed run continues up to it, and one already there does nothing
        (it says so in ``notices``; the summary it returns has ``nothing_to_do=True``).  Steps come in whole
        rollout batches (``n_envs`` episodes), so the count may overshoot by less than one batch.  Checkpoints by
        ``checkpoint_every`` and ``checkpoint_seconds``, and on SIGINT/SIGTERM (then the signal acts:
        KeyboardInterrupt, or termination).  Ends with an evaluation (unless one was just made), a checkpoint,
        policy.pt, learning_curve.png and summary.json.
        """
        cfg = self.cfg
        if isinstance(total_env_steps, bool) or not isinstance(total_env_steps, (int, np.integer)) \
                or total_env_steps <= 0:
            raise RunError(f"the number of training steps must be a positive whole number, not {total_env_steps!r}")
        if self.env_steps >= total_env_steps and self._finished():
            self._notice(f"{self.name} is already trained to {self.env_steps} env steps (asked for "
                         f"{total_env_steps}): nothing to do")
            if not self.runlog.has_summary():  # the run ended between its last checkpoint and its summary
                self._write_outputs(self.summary())
            return dict(self._session_summary(self.env_steps, 0.0), nothing_to_do=True)
        self.checkpointer.remove_temporaries()  # of writes that a kill cut short
        self.runlog.begin(self.env_steps)
        start_steps, t0 = self.env_steps, time.perf_counter()
        next_eval = self._next_multiple(cfg.eval_every)
        next_check = self._next_multiple(self.curriculum.check_every) if self.curriculum is not None else 0
        schedule = CheckpointSchedule(cfg.checkpoint_every, cfg.checkpoint_seconds, self.env_steps)
        bar = self.runlog.progress_bar(total_env_steps, self.env_steps)
        with StopSignals() as stop:
            try:
                while self.env_steps < total_env_steps:
                    t_batch = time.perf_counter()
                    self._rollout_batch()
                    if next_check and self.env_steps >= next_check:
                        self._check_curriculum()
                        next_check = self._next_multiple(self.curriculum.check_every)
                    if cfg.eval_every and self.env_steps >= next_eval:
                        self._evaluate_and_log()
                        next_eval = self._next_multiple(cfg.eval_every)
                    if schedule.due(self.env_steps, time.perf_counter() - t_batch):
                        self.save_checkpoint()
                        schedule.done(self.env_steps)
                    if stop.received is not None:
                        self._stop(stop)
                        schedule.done(self.env_steps)
                    bar.update(min(self.env_steps, total_env_steps) - bar.n)
                    bar.set_postfix(ep=self.episodes, train=f"{self.train_success:.2f}",
                                    eval=f"{self.eval_history[-1]['success']:.2f}" if self.eval_history else "-",
                                    refresh=False)
                if not self._finished():
                    self._evaluate_and_log()
                if self._saved_at != self.env_steps:
                    self.save_checkpoint()
                if stop.received is not None:
                    self._stop(stop)
            finally:
                bar.close()
                self.runlog.flush()
        summary = self._session_summary(start_steps, time.perf_counter() - t0)
        self._write_outputs(summary)
        self.runlog.log(f"{self.name}: done at {self.env_steps} env steps, final success {summary['final_success']}, "
                        f"t80 {summary['t80']}")
        return summary

    def _stop(self, stop: StopSignals) -> None:
        """A signal arrived: checkpoint (unless this state is saved), then let the signal act."""
        if self._saved_at != self.env_steps:
            self.save_checkpoint()
        self.runlog.log(f"{self.name}: {stop.name} at {self.env_steps} env steps; checkpoint written, stopping")
        self.runlog.flush()
        stop.deliver()

    def _finished(self) -> bool:
        """The last evaluation (and, after a restore, the checkpoint) is of the current step."""
        return bool(self.eval_history) and self.eval_history[-1]["env_steps"] == self.env_steps

    def _next_multiple(self, every: int) -> int:
        return (self.env_steps // every + 1) * every if every else 0

    def _check_curriculum(self) -> None:
        """The deterministic policy's success from `window` starts of the curriculum's current level (seeds fixed
        by the env steps, stream 3), which decides whether the level rises; not counted as env steps."""
        cur = self.curriculum
        envs, first = self._curriculum_env_list(), (self.env_steps // cur.check_every) * cur.window
        successes: list[float] = []
        while len(successes) < cur.window:
            k = min(len(envs), cur.window - len(successes))
            seeds = [_seed(self.cfg.seed, 3, first + len(successes) + i) for i in range(k)]
            successes.extend(self._run_episodes(envs[:k], seeds, explore=False)[4].tolist())
        level = cur.level
        rose = cur.judge(successes, self.env_steps)
        if rose:
            self.runlog.log(f"{self.name}: {self.env_steps} env steps: {np.mean(successes):.2f} success at start "
                            f"curriculum level {level}: {cur.describe()}")
        self._saved_at = None  # the curriculum changed since any checkpoint of this step

    def _evaluate_and_log(self) -> None:
        success = self.evaluate(self.cfg.eval_episodes)
        self.eval_history.append({"env_steps": self.env_steps, "success": success, "wall_s": self.wall_s})
        self.runlog.add_row(self.env_steps, self.episodes, self.updates, success, self.train_success, self.wall_s)
        if self.curriculum is not None:
            self.runlog.log(f"{self.name}: {self.env_steps} env steps: {self.curriculum.describe()}")
        self._saved_at = None  # the rows changed since any checkpoint of this step

    @property
    def train_success(self) -> float:
        return float(np.mean(self._recent_success)) if self._recent_success else 0.0

    @property
    def t80(self) -> int | None:
        return first_success_at(self.eval_history)

    def summary(self) -> dict:
        out = self.runlog.summary(
            {"env_steps": self.env_steps, "episodes": self.episodes, "updates": self.updates}, self.eval_history,
            self.train_success, {"out_dir": self.out_dir, "policy_path": self.policy_path,
                                 "checkpoint_path": self.ckpt_path})
        if self.curriculum is not None:
            out["curriculum"] = self.curriculum.state_dict()
        return out

    def _session_summary(self, start_steps: int, dt: float) -> dict:
        summary = self.summary()
        summary.update(session_wall_s=dt, session_env_steps=self.env_steps - start_steps,
                       session_env_steps_per_s=(self.env_steps - start_steps) / dt if dt > 0 else float("nan"))
        return summary

    def _write_outputs(self, summary: dict) -> None:
        self.runlog.plot(self.t80)
        self.runlog.write_summary(summary)

    # ---------------------------------------------------------------- the run directory and checkpoints
    def _start_fresh(self, resume: bool) -> None:
        if resume:
            self._notice(f"resume requested, but there is no checkpoint in {self.out_dir}: "
                         f"training {self.name} from scratch")
        elif trained_run_files(self.out_dir):
            self.runlog.log(f"starting fresh (overwrite=True): removing the previous run's checkpoint, policy "
                            f"and TensorBoard events in {self.out_dir}", level=30)
        self.checkpointer.remove()
        self.checkpointer.remove_temporaries()
        self.runlog.start_fresh()

    def _dims(self) -> dict:
        return {"obs_dim": self.obs_dim, "goal_dim": self.goal_dim, "act_dim": self.act_dim, "episode_length": self.T}

    def state_dict(self) -> dict:
        """Everything a resumed run needs to continue exactly as this one would (the replay buffer aside)."""
        return {
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "actor_targ": self.actor_targ.state_dict(), "critic_targ": self.critic_targ.state_dict(),
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "o_norm": self.o_norm.state_dict(), "g_norm": self.g_norm.state_dict(),
            "config": dataclasses.asdict(self.cfg), "metadata": self.metadata, "dims": self._dims(),
            "counters": {"env_steps": self.env_steps, "episodes": self.episodes, "updates": self.updates,
                         "update_credit": float(self._update_credit), "wall_s": float(self.wall_s)},
            "rng": {"numpy": plain(self.rng.bit_generator.state), "torch": torch.get_rng_state()},
            "eval_history": [dict(r) for r in self.eval_history],
            "recent_success": [float(s) for s in self._recent_success],
            **self.runlog.state_dict(),
            **({"curriculum": self.curriculum.state_dict()} if self.curriculum is not None else {}),
        }

    def load_state_dict(self, state: dict) -> None:
        for key in ("actor", "critic", "actor_targ", "critic_targ"):
            getattr(self, key).load_state_dict(state[key])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.o_norm.load_state_dict(state["o_norm"])
        self.g_norm.load_state_dict(state["g_norm"])
        self._refresh_norm_cache()
        c = state["counters"]
        self.env_steps, self.episodes, self.updates = int(c["env_steps"]), int(c["episodes"]), int(c["updates"])
        self._update_credit = float(c["update_credit"])
        self.rng.bit_generator.state = state["rng"]["numpy"]
        torch.set_rng_state(state["rng"]["torch"])
        self.eval_history = [dict(r) for r in state["eval_history"]]
        self._recent_success.extend(state["recent_success"])
        self.runlog.restore(state["csv_rows"], state["since_row"], float(c["wall_s"]))
        if self.curriculum is not None:
            if "curriculum" in state:
                self.curriculum.load_state_dict(state["curriculum"])
            else:  # e.g. a skill that stalled without one and goes on with it
                msg = f"{self.name}: the checkpoint holds no start curriculum; it begins at its first level"
                if "start_curriculum" in self.decided:
                    self.runlog.log(msg)
                else:
                    self._notice(msg)

    def save_policy(self, path: str | os.PathLike | None = None) -> pathlib.Path:
        return self.policy.save(path or self.policy_path)

    def save_checkpoint(self) -> pathlib.Path:
        """Commit a checkpoint of the current state (see ``checkpoint.Checkpointer.save``)."""
        path = self.checkpointer.save(self.state_dict(), self.buffer, self.policy.state_dict())
        self._saved_at = self.env_steps
        return path

    def _restore(self) -> None:
        state, arrays, changed = self.checkpointer.load(self.metadata, self._dims(), dataclasses.asdict(self.cfg))
        if changed:  # allowed, and the continued trajectory differs from an uninterrupted run's: say so
            self.runlog.log("resuming with changed config fields: " + ", ".join(changed), level=30)
            unasked = [c for c in changed if c.split(":", 1)[0] not in self.decided]
            if unasked:
                self._notice(f"{self.name} resumes with changed config fields: " + ", ".join(unasked))
        try:
            self.load_state_dict(state)
            self.buffer.load_state_arrays(arrays)
        except (KeyError, ValueError, RuntimeError, TypeError, AttributeError) as exc:
            what = f"missing entry {exc.args[0]!r}" if isinstance(exc, KeyError) else "its contents do not fit"
            raise CheckpointError(f"checkpoint {self.ckpt_path} is corrupt or truncated ({what}); "
                                  "delete it or retrain") from None
        self._saved_at = self.env_steps
        self.runlog.log(f"resumed from {self.ckpt_path} at {self.env_steps} env steps, {self.episodes} episodes, "
                        f"{self.updates} updates")

    # ---------------------------------------------------------------- cleanup
    def close(self) -> None:
        for env in self.envs + (self._eval_envs or []) + (self._curriculum_envs or []):
            try:
                env.close()
            except Exception:  # noqa: BLE001 - closing is best effort
                pass
        self.envs, self._eval_envs, self._curriculum_envs = [], None, None
        self.runlog.close()
        self._lock.release()

    def __enter__(self) -> "Trainer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
