"""A reverse start curriculum for skills that learn nothing from L⁻¹ samples of their initial set.

A skill whose starts lie far from its goal region (LiftUp without a Reach before it starts wherever the gripper
is) may never see a success while exploring, and so learns nothing. Reverse Curriculum Generation (Florensa et
al. 2017) trains such a skill from starts near its goal first and moves them away as it succeeds. Here the
starts are built from what the spec already says, for any operator:

1. the *after* literals of a start: its literals with the operator's effects applied (an effect replaces the
   literal of the same atom, as a planner progresses a state), realised with L⁻¹ (`SceneSampler.realise`):
   the state right after the operator succeeded, from where it was invoked;
2. `k` control steps of uniformly random actions from there (the gripper opens, lets go, wanders), then the
   scene settles as an L⁻¹ sample does: a start `k` random steps from the goal region;
3. `k` is drawn uniformly from 1 .. K, where K is the level's horizon: `first_steps` at level 0, times
   `growth` per level (at least one more step), at most `max_steps`.

A `fraction` of the training episodes start this way, the others from L⁻¹ samples as without the curriculum,
so the skill also trains from its own starts all along. Every `check_every` env steps the trainer runs `window`
episodes of its deterministic policy from starts of the current level (`checks()`: the same draws, every one
from the curriculum); the level rises when at least `advance` of them succeed. The deterministic policy
decides, not the training episodes: their exploration noise (uniform random actions 30 % of the time) opens a
grasp often enough that a skill which succeeds every time on its own succeeds in 20-30 % of its training
episodes, so no fixed rate of theirs would say that the level is mastered.

`ReverseCurriculum` holds the level and the checks' results; the skill task (compilers/dmc/tasks.py) draws
its starts from it. Its state is plain data (`state_dict`), which the trainer keeps in its checkpoint, so
that a resumed run continues at the same level and draws the same starts.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from sicdsl.language.formulas import GroundLiteral

STATE_FORMAT = "sicdsl-reverse-curriculum-1"


def after_literals(start: Iterable[GroundLiteral], effects: Iterable[GroundLiteral]) -> list[GroundLiteral]:
    """The literals that hold right after the operator succeeded from a start with literals `start`: every
    start literal whose atom no effect mentions, then the effects (STRIPS progression of a partial state)."""
    effects = list(effects)
    touched = {(pred, args) for pred, args, _ in effects}
    kept = [lit for lit in start if (lit[0], lit[1]) not in touched]
    return list(dict.fromkeys(kept + effects))


class LevelChecks:
    """What every curriculum that rises by checks shares: `judge` a check of the deterministic policy, and the
    level and checks as plain data for the trainer's checkpoint.

    A subclass is a dataclass with the fields `advance`, `window`, `check_every`, `level`, `checks`, `last` and
    `history`, class attributes `FORMAT` (its state's format) and `KIND` (its name in errors), and the property
    `at_top`; `_reached` adds to a level's history entry what the subclass knows of it.
    """

    FORMAT = ""
    KIND = ""

    def _reached(self) -> dict:
        """What a history entry records of the level just reached besides its env steps and checks."""
        return {}

    def _check_settings(self, what: str) -> None:
        """Refuse bad check settings; start the history at level 0."""
        if not 0.0 <= self.advance <= 1.0 or self.window < 1 or self.check_every < 1:
            raise ValueError(f"{what} advance must be in [0, 1] ({self.advance}), window ({self.window}) and "
                             f"check_every ({self.check_every}) at least 1")
        if not self.history:
            self.history.append({"level": 0, **self._reached(), "env_steps": 0, "checks": 0})

    def judge(self, successes: Iterable[bool], env_steps: int) -> bool:
        """One check's outcome (its episodes' successes, at `env_steps`): the level rises when at least
        `advance` of them succeeded, never past the top. Returns whether it rose."""
        successes = [bool(s) for s in successes]
        self.checks += 1
        self.last = float(np.mean(successes)) if successes else 0.0
        if self.at_top or not successes or self.last < self.advance:
            return False
        self.level += 1
        self.history.append({"level": self.level, **self._reached(), "env_steps": int(env_steps),
                             "checks": self.checks})
        return True

    def state_dict(self) -> dict:
        """The level and the checks as plain data (what a checkpoint keeps)."""
        return {"format": self.FORMAT, "level": int(self.level), "checks": int(self.checks), "last": self.last,
                "history": [dict(h) for h in self.history]}

    def load_state_dict(self, state: dict) -> None:
        """Continue at the level and with the checks of `state` (from `state_dict`)."""
        if state.get("format") != self.FORMAT:
            raise ValueError(f"not a {self.KIND} state: {state.get('format')!r}")
        self.level, self.checks = int(state["level"]), int(state["checks"])
        self.last = None if state["last"] is None else float(state["last"])
        self.history = [dict(h) for h in state["history"]]


class CurriculumStart(NamedTuple):
    """What one episode's start was drawn as: at which level, and how many random steps from the after-state."""

    level: int
    steps: int


@dataclass
class ReverseCurriculum(LevelChecks):
    """The level of a reverse start curriculum and the checks it rises by (see the module docstring).

    One object serves every training environment of a skill: each draws its starts from it. The defaults of
    its settings live in the trainer's config (`DDPGHERConfig`, fields `curriculum_*`).
    """

    fraction: float
    """Fraction of training episodes that start from a perturbed after-state (the rest from L⁻¹ samples)."""
    first_steps: int
    """Horizon K of level 0: the most random control steps between the after-state and a start."""
    growth: float
    """Factor by which K grows per level (it grows by at least one step)."""
    max_steps: int
    """Largest horizon K; the level stops rising there."""
    advance: float
    """Success of a check's episodes at which the level rises."""
    window: int
    """Episodes of the deterministic policy per check."""
    check_every: int
    """Env steps between two checks."""
    level: int = 0
    checks: int = 0
    """Checks run so far."""
    history: list[dict] = field(default_factory=list)
    """One entry per level reached: the level, its horizon, and the env steps and checks when it was reached."""
    last: float | None = None
    """Success of the last check."""
    FORMAT, KIND = STATE_FORMAT, "reverse curriculum"

    def __post_init__(self) -> None:
        if not 0.0 <= self.fraction <= 1.0:
            raise ValueError(f"curriculum fraction must be in [0, 1], not {self.fraction}")
        if self.first_steps < 1 or self.max_steps < self.first_steps:
            raise ValueError(f"curriculum steps must satisfy 1 <= first_steps ({self.first_steps}) <= max_steps "
                             f"({self.max_steps})")
        if self.growth < 1.0:
            raise ValueError(f"curriculum growth must be at least 1, not {self.growth}")
        self._check_settings("curriculum")

    def horizon_of(self, level: int) -> int:
        """K of `level`: `first_steps * growth**level`, rounded, at least one more step per level, capped."""
        k = self.first_steps
        for _ in range(level):
            k = max(k + 1, int(round(k * self.growth)))
            if k >= self.max_steps:
                return self.max_steps
        return min(k, self.max_steps)

    def horizons(self) -> list[int]:
        """K of every level, from the first to the top."""
        out = [self.horizon_of(0)]
        while out[-1] < self.max_steps:
            out.append(self.horizon_of(len(out)))
        return out

    @property
    def horizon(self) -> int:
        """K of the current level."""
        return self.horizon_of(self.level)

    @property
    def at_top(self) -> bool:
        """Whether the level has reached `max_steps` and rises no more."""
        return self.horizon >= self.max_steps

    def draw(self, rng: np.random.RandomState, always: bool = False) -> CurriculumStart | None:
        """For one episode: None (start from an L⁻¹ sample) or a start `steps` random steps from the
        after-state, `steps` uniform in 1 .. K; `always` draws from the curriculum whatever the fraction.
        Consumes the same draws of `rng` in every case, so that levels and fractions differ only in the start."""
        u, k = rng.uniform(), rng.randint(1 << 30)
        if u >= self.fraction and not always:
            return None
        return CurriculumStart(self.level, 1 + k % self.horizon)

    def for_checks(self) -> CurriculumChecks:
        """What the envs of the checks draw from: this curriculum's level, every start from it."""
        return CurriculumChecks(self)

    def _reached(self) -> dict:
        return {"horizon": self.horizon}

    def describe(self) -> str:
        """One line for the training log: the level, its horizon and the last check's success."""
        last = "no check yet" if self.last is None else f"last check {self.last:.2f}"
        return (f"start curriculum level {self.level} (up to {self.horizon} random steps from the goal"
                f"{', the top' if self.at_top else ''}), {last}, {self.checks} checks")


class CurriculumChecks:
    """A curriculum as the envs of its checks see it: every start drawn from its current level."""

    def __init__(self, curriculum: ReverseCurriculum):
        self.curriculum = curriculum

    def draw(self, rng: np.random.RandomState) -> CurriculumStart | None:
        return self.curriculum.draw(rng, always=True)


__all__ = ["ReverseCurriculum", "CurriculumChecks", "CurriculumStart", "after_literals", "STATE_FORMAT"]
