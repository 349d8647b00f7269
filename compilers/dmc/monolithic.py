"""Monolithic baselines compiled from a spec: one policy for a whole task, three rewards, object slots.

The paper (Section V-C) compares its skill chains with three monolithic policies trained on the training task.
This module is their MDP, built from the spec alone, so that the comparison reruns for any spec:

- **Landmark-Rewarding (LR)**, `reward="landmarks"`: the reward of a step is the number of *landmarks* achieved
  so far in the episode. The landmarks are the distinct ground effect literals of the training task's plan that
  do not already hold in the plan's initial state (the planning layer reads them off the plan and passes them
  here). A landmark counts from the first step at which it holds under L until the episode ends, **also once it
  is undone**: the paper rewards "the # landmarks achieved", "without regard to their relative ordering", and the
  plan itself undoes some of its own landmarks (`grasped(grip, a)` ends when StackOn places `a`; `close_to` ends
  when the gripper moves on), so a count of what holds *now* would penalise following the plan, and the plan's
  landmarks never all hold at once. The count is kept in the achieved-goal vector (one 0/1 flag per landmark;
  the desired goal holds a 1 for each), so that the trainer's reward of (achieved, desired) computes it; it is not
  a function of a goal the policy is asked for, so hindsight relabelling does not apply (train with
  `relabel_strategy='none'`). The flags are not in the observation: the policy sees the scene only, like the
  others, and the reward depends on the episode's history beyond it (the critic has to infer from the scene
  which transient landmarks were reached); that is the paper's LR too (its input is 10 + 15 n numbers).
- **Curriculum-Based (CB)**, `reward="binary"` with `stages`: 0 when every wanted body is within its goal
  encoding's tolerance of its goal, else -1 (HER applies), trained through `Stage`s of growing difficulty (the
  runtime layer derives them from the training plan's prefixes) advanced by a `StageCurriculum`.
- **Starts along the plan** (any method, `waypoint_fraction`): part of the training episodes start from one of
  the stage's *waypoints*, the training plan's states inside it realised with L⁻¹ as skill starts are, the
  starts the skills of a SIC set train from, each then moved as a reverse start curriculum moves its starts
  (compilers/dmc/curriculum.py) but with all its levels at once: a level drawn uniformly (or none: the waypoint
  itself), then 1 .. K random control steps for that level's horizon K. A waypoint where a cube is held in the
  air gives, after a few random steps, the cube let go near the gripper: the starts between one operator's
  start and the next, which the no-Reach LiftUp needs to learn at all. The rest of the episodes, the checks of
  the stage curriculum and evaluation start where the stage does. Off by default (the paper's baselines start
  every episode at the stage's start).
- **Binary-Policy (BP)**, `reward="incremental"`: (bodies in their goals) - (bodies with a goal), i.e. minus the
  number still out of place; a function of (achieved, desired), so HER applies.

**Object slots: how a fixed-input policy sees more cubes than it was trained with.** The policy observes
`n_slots` object slots, as many as the spec's largest task has bodies: per slot a presence flag and the 15 numbers
a skill sees per object; per slot of the goal a *wanted* flag and that body's goal encoding (the slices of its goal
literals, `in_goal(o)`: 3 numbers). In training each episode puts the task's bodies into a uniformly random choice
and order of slots (`shuffle_slots`), the rest empty (zeros, presence 0); in evaluation the bodies fill the first
slots in declaration order. So every slot holds a cube in part of the training episodes, its features vary and
the normaliser gives them real statistics (a feature that never varied normalises to 0, which would make a slot
that only evaluation fills invisible). Its cost: a larger input (blocks: 10 + 4 x 16 = 74 observation and 16 goal
numbers against 40 and 6 unpadded); the policy must learn the same behaviour for every placement of its bodies in
the slots (12 for 2 bodies in 4 slots), each slot holds a body in only n/K of the episodes; and it never sees more
bodies at once than the training task has, so a full evaluation scene is still outside what it was trained on.
Every body's goal must have the same encoding (`SlotLayout.goal_slices`); a goal literal over no body has no slot.

That rule is `rule="largest"`, the default. `rule="training"` is the paper's fixed input instead (its 10 + 15 n
numbers for the training task's n objects, plus each slot's presence and wanted flags, which are then always 1
and normalise to 0): as many slots as the training task has bodies, each body always in its own slot
(declaration order, never shuffled). It measures what the rule above costs; such a policy is evaluated only on
tasks with as many bodies (an empty slot, or a missing one, is an input it never saw).

`rule="objects"` sees every cube without either cost: one slot per body of the task at hand (the training
task's in training, each evaluation task's own there, never empty, never shuffled), read by networks shared
across the slots (sicdsl/learning/ddpg_her.py `ObjectNet`: a layer per object, a second that reads each object
beside the maximum over all of them, the maximum over the objects, then the head) and normalised with statistics shared by the slots (`SlotNormalizer`). The input then
does not grow with the spec's largest task, holds no placement to learn, and a scene of four cubes is read as
each of the two of training was. The env says its input is so (`SlotLayout.object_input`); the policy's input
width follows the task (`SlotLayout.for_bodies`). What it cannot give a policy trained on two cubes is
experience of a third: how it acts among more cubes is what the evaluation on the larger tasks measures.
"""

from __future__ import annotations

import collections
import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from compilers.dmc.curriculum import LevelChecks
from compilers.dmc.layout import GRIPPER_OBS, OBJECT_OBS, goal_layout
from compilers.dmc.sampler import SamplerError
from compilers.dmc.scene import body_specs
from compilers.dmc.skillspec import SkillStart
from compilers.dmc.state import Snapshot, write_obs
from compilers.dmc.tasks import EvalTask, random_walk
from sicdsl import ir
from sicdsl.checked import CheckedSpec
from sicdsl.errors import SicError
from sicdsl.language import formulas
from sicdsl.language.formulas import GroundLiteral, literal_str

RewardKind = Literal["landmarks", "binary", "incremental"]
REWARDS: tuple[str, ...] = ("landmarks", "binary", "incremental")
SlotRule = Literal["largest", "training", "objects"]
SLOT_RULES: tuple[str, ...] = ("largest", "training", "objects")
STAGES_FORMAT = "sicdsl-stage-curriculum-1"


class MonolithicError(SicError):
    """A spec or task that the monolithic baselines cannot be compiled for."""


def task_goal_literals(domain: ir.Domain, task: ir.Task, goal: Sequence | None = None) -> list[GroundLiteral]:
    """The ground literals that make the task's goal formulas (or `goal`, a subset of them) true, as EvalTask
    encodes them."""
    objs = formulas.objects_by_type(task)
    lits: list[GroundLiteral] = []
    for f in task.goal if goal is None else goal:
        full = {(p, a) for p, a, _ in formulas.needed_literals(f, set(), {}, objs, domain)}
        lits += [(p, a, True) for p, a in sorted(full)]
    return list(dict.fromkeys(lits))


def _literal_body(lit: GroundLiteral, body_names: set[str]) -> str | None:
    return next((a for a in lit[1] if a in body_names), None)


@dataclass(frozen=True)
class SlotLayout:
    """The input of a monolithic policy (see the module docstring): `n_slots` object slots, each body's goal
    encoded as `goal_slices` ((kind, size, tolerance) per slice), `n_landmarks` LR flags, and the `rule` the
    slots were sized by (`largest`: the largest task's, training shuffles the bodies among them; `training`: one
    fixed slot per body of the training task; `objects`: one per body of the task at hand, `for_bodies`, read by
    networks shared across objects)."""

    n_slots: int
    goal_slices: tuple[tuple[str, int, float], ...]
    n_landmarks: int = 0
    rule: SlotRule = "largest"

    @property
    def shuffled(self) -> bool:
        """Whether training puts the bodies into a random choice and order of the slots."""
        return self.rule == "largest"

    def fits(self, n_bodies: int) -> bool:
        """Whether a task of `n_bodies` bodies is an input this policy can read: for `objects` any number of one
        or more (one slot each); else no more bodies than slots, and for `training` exactly as many (every slot
        was always full; an empty one is an input it never saw)."""
        if self.rule == "objects":
            return n_bodies >= 1
        return n_bodies <= self.n_slots and (self.shuffled or n_bodies == self.n_slots)

    def for_bodies(self, n_bodies: int) -> "SlotLayout":
        """The layout of this policy's input on a task of `n_bodies` bodies: for `objects` one slot per body, for
        the fixed rules this one."""
        return dataclasses.replace(self, n_slots=int(n_bodies)) if self.rule == "objects" else self

    @property
    def object_input(self) -> dict | None:
        """For `objects`, how the input is made of slots (sicdsl/learning/ddpg_her.py `ObjectInput`); else None
        (a fixed input, read by plain MLPs)."""
        if self.rule != "objects":
            return None
        return {"obs_head": GRIPPER_OBS, "obs_slot": self.slot_obs, "goal_slot": self.slot_goal,
                "goal_tail": self.n_landmarks}

    @property
    def goal_width(self) -> int:
        """Numbers of one body's goal encoding (without its wanted flag)."""
        return sum(d for _, d, _ in self.goal_slices)

    @property
    def slot_obs(self) -> int:
        return 1 + OBJECT_OBS

    @property
    def slot_goal(self) -> int:
        return 1 + self.goal_width

    @property
    def obs_dim(self) -> int:
        return GRIPPER_OBS + self.n_slots * self.slot_obs

    @property
    def goal_dim(self) -> int:
        return self.n_slots * self.slot_goal + self.n_landmarks

    def describe(self) -> dict:
        """Plain data (what a run's metadata records and a loaded policy is checked against)."""
        return {"n_slots": self.n_slots, "goal_slices": [list(s) for s in self.goal_slices],
                "n_landmarks": self.n_landmarks, "obs_dim": self.obs_dim, "goal_dim": self.goal_dim,
                "rule": self.rule}

    # ---- pure, vectorised rewards of (achieved, desired) ---------------------------------------------
    def slot_ok(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """(..., n_slots) bool: the slot's body is within every slice's tolerance of its goal, or is not wanted."""
        a, d = np.asarray(achieved, np.float64), np.asarray(desired, np.float64)
        n = self.n_slots * self.slot_goal
        a = a[..., :n].reshape(a.shape[:-1] + (self.n_slots, self.slot_goal))
        d = d[..., :n].reshape(d.shape[:-1] + (self.n_slots, self.slot_goal))
        ok = np.ones(d.shape[:-1], dtype=bool)
        k = 1
        for _, dim, tol in self.goal_slices:
            diff = a[..., k:k + dim] - d[..., k:k + dim]
            ok &= np.sqrt((diff * diff).sum(axis=-1)) <= tol
            k += dim
        return ok | (d[..., 0] < 0.5)

    def reward(self, kind: RewardKind, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """The reward `kind` of (achieved, desired): landmarks achieved so far (LR), 0 / -1 for every wanted
        body in its goal or not (CB), or minus the wanted bodies out of their goals (BP)."""
        if kind == "landmarks":
            n = self.n_slots * self.slot_goal
            a, d = np.asarray(achieved, np.float64), np.asarray(desired, np.float64)
            return (a[..., n:] * d[..., n:]).sum(axis=-1)
        ok = self.slot_ok(achieved, desired)
        if kind == "binary":
            return np.where(ok.all(axis=-1), 0.0, -1.0)
        if kind == "incremental":
            return -(~ok).sum(axis=-1).astype(np.float64)
        raise MonolithicError(f"unknown monolithic reward `{kind}`: one of {', '.join(REWARDS)}")


def task_bodies(domain: ir.Domain, task: ir.Task) -> list[str]:
    """The bodies of `task`'s scene a monolithic policy's slots hold, in declaration order."""
    return list(dict.fromkeys(b.name for b in body_specs(domain, task)))


def slot_layout(checked: CheckedSpec, n_landmarks: int = 0, rule: SlotRule = "largest",
                task: str | None = None) -> SlotLayout:
    """The slot layout of `checked`'s monolithic policies, from the spec alone (no scene): as many slots as its
    largest task has bodies (`rule="largest"`), or as training task `task` has (`rule="training"`, the only task
    whose goals it reads; `rule="objects"`, whose slots follow each task's bodies); MonolithicError where two
    bodies' goals are encoded differently or a goal literal concerns no body."""
    domain = checked.domain
    if rule not in SLOT_RULES:
        raise MonolithicError(f"unknown slot rule `{rule}`: one of {', '.join(SLOT_RULES)}")
    if rule != "largest" and task not in domain.tasks:
        raise MonolithicError(f"slot rule `{rule}` needs the training task, got {task!r}")
    n_slots, signature, first = 0, None, None
    for t in ([domain.tasks[task]] if rule == "training" else domain.tasks.values()):
        names = set(task_bodies(domain, t))
        if rule == "largest" or t.name == task:
            n_slots = max(n_slots, len(names))
        per_body: dict[str, list[tuple[str, int, float]]] = {}
        for lit in task_goal_literals(domain, t):
            body = _literal_body(lit, names)
            if body is None:
                raise MonolithicError(f"task `{t.name}`: goal literal `{literal_str(lit)}` concerns no body, so a "
                                      "monolithic policy's object slots have no place for it")
            per_body.setdefault(body, []).extend(
                (d["kind"], d["slice"][1] - d["slice"][0], float(d["tol"])) for d in goal_layout(domain, [lit]))
        for body, sig in per_body.items():
            if signature is None:
                signature, first = tuple(sig), f"`{body}` in `{t.name}`"
            elif tuple(sig) != signature:
                raise MonolithicError(f"the goal of `{body}` in task `{t.name}` is encoded as {sig}, that of {first} "
                                      f"as {list(signature)}: a monolithic policy's slots need one encoding for every body")
    if n_slots == 0:
        raise MonolithicError(f"{checked.path}: " + ("no task has a body to manipulate" if rule == "largest" else
                                                    f"training task `{task}` has no body to manipulate"))
    return SlotLayout(n_slots, signature or (), n_landmarks, rule)


@dataclass(frozen=True)
class Stage:
    """One stage of a curriculum: where its episodes start (`start`: a state along the training plan, realised
    with L⁻¹; None: the task's own initial scene), which of the task's goal formulas it asks for (`goal`: their
    indices in `task.goal`), and the plan's states inside it (`waypoints`, realised like `start`), from which a
    `waypoint_fraction` of the training episodes start instead. `span_steps` is the time the plan gives the
    skills of its span (None: the task's); `episode_steps` the stage's own episode length where it runs one
    (None: the task's; `with_own_episodes` sets it to `span_steps`)."""

    name: str
    start: SkillStart | None
    goal: tuple[int, ...]
    waypoints: tuple[SkillStart, ...] = ()
    span_steps: int | None = None
    episode_steps: int | None = None

    def with_own_episodes(self) -> "Stage":
        """This stage running episodes of its span's time rather than the task's."""
        return dataclasses.replace(self, episode_steps=self.span_steps)

    def episode_length(self, task_steps: int) -> int:
        """How many steps this stage's episodes run in a task whose episode is `task_steps` long."""
        return task_steps if self.episode_steps is None else self.episode_steps

    def describe(self) -> dict:
        out = {"name": self.name, "start_step": None if self.start is None else self.start.step,
               "start_literals": [] if self.start is None else [literal_str(lit) for lit in self.start.literals],
               "goal": list(self.goal), "waypoint_steps": [w.step for w in self.waypoints]}
        if self.episode_steps is not None:  # absent where the stage runs the task's episode, as in runs before
            out["episode_steps"] = self.episode_steps
        return out


@dataclass
class StageCurriculum(LevelChecks):
    """The current stage of a CB curriculum and the checks it advances by.

    Every `check_every` env steps the trainer runs `window` episodes of its deterministic policy on the current
    stage (`judge`); the stage advances when at least `advance` of them succeeded, and stays at the last stage.
    One object serves every training environment (each draws its episodes' stage from `level`); its state is plain
    data that the trainer keeps in its checkpoint.
    """

    n_stages: int
    advance: float
    window: int
    check_every: int
    level: int = 0
    checks: int = 0
    last: float | None = None
    history: list[dict] = field(default_factory=list)
    FORMAT, KIND = STAGES_FORMAT, "stage curriculum"

    def __post_init__(self) -> None:
        if self.n_stages < 1:
            raise ValueError("a stage curriculum needs at least one stage")
        self._check_settings("stage curriculum")

    @property
    def at_top(self) -> bool:
        return self.level >= self.n_stages - 1

    def describe(self) -> str:
        last = "no check yet" if self.last is None else f"last check {self.last:.2f}"
        return f"stage {self.level + 1} of {self.n_stages}{' (the last)' if self.at_top else ''}, {last}, {self.checks} checks"


class MonolithicTask(EvalTask):
    """A whole task as one monolithic policy's MDP: slot observation and goal, one of three rewards, optional
    curriculum stages (see the module docstring).

    `episode_steps` is the episode length (the runtime layer gives the time the task's plan gives its skills), the
    longest: a stage with an `episode_steps` of its own runs that many steps (`next_episode_steps` before a reset,
    `current_episode_steps` after it), no more than `episode_steps`.
    `landmarks` are LR's (may be empty where the layout has flags: evaluation of an LR policy on another task,
    where only success counts). Without `stages` an episode is the task itself; with them, the episode's stage is
    `curriculum.level` (the last stage without a curriculum). With `waypoint_fraction` > 0 that fraction of the
    episodes starts from one of the stage's waypoints, drawn uniformly, instead of its start (training only:
    the checks of a curriculum and evaluation start where the stage does), then moved from there as a start of
    a reverse curriculum level drawn uniformly from `waypoint_horizons` (its horizons K, the waypoint itself one
    more choice): 1 .. K random control steps. `plan_states` are the symbolic states along the task's plan: an
    episode that starts at plan step j (a waypoint, or a stage's start) counts the landmarks the plan achieved
    in states 1 .. j-1 as achieved, as an episode that followed the plan there would have (LR's count of a
    landmark once undone). Success is the stage's goal under L.
    """

    def __init__(self, checked: CheckedSpec, task_name: str, layout: SlotLayout, reward: RewardKind, episode_steps: int,
                 landmarks: Sequence[GroundLiteral] = (), stages: Sequence[Stage] | None = None,
                 curriculum: StageCurriculum | None = None, shuffle_slots: bool = False, random=None,
                 waypoint_fraction: float = 0.0, waypoint_horizons: Sequence[int] = (),
                 plan_states: Sequence[frozenset] = ()):
        super().__init__(checked, task_name, random=random)
        if reward not in REWARDS:
            raise MonolithicError(f"unknown monolithic reward `{reward}`: one of {', '.join(REWARDS)}")
        if not 0.0 <= waypoint_fraction <= 1.0:
            raise MonolithicError(f"the fraction of episodes from waypoints must be in [0, 1], not {waypoint_fraction}")
        if any(h < 1 for h in waypoint_horizons):
            raise MonolithicError(f"the horizons of random steps from a waypoint must be at least 1: {list(waypoint_horizons)}")
        self.waypoint_fraction, self.waypoint_horizons = float(waypoint_fraction), [int(h) for h in waypoint_horizons]
        self.plan_states = list(plan_states)
        if landmarks and len(landmarks) != layout.n_landmarks:
            raise MonolithicError(f"{len(landmarks)} landmarks for a layout with {layout.n_landmarks} flags")
        self.layout, self.reward_kind, self.shuffle_slots = layout, reward, shuffle_slots
        self.body_names = list(self.rt.idx.names[1:])
        if len(self.body_names) > layout.n_slots:
            raise MonolithicError(f"task `{task_name}` has {len(self.body_names)} bodies, the policy {layout.n_slots} slots")
        self.episode_steps = int(episode_steps)
        self.obs_dim, self.goal_dim = layout.obs_dim, layout.goal_dim
        self.landmarks = list(landmarks)
        self._landmark_flags = np.zeros(layout.n_landmarks)
        # which slices of the task's goal encoding belong to which body
        names = set(self.body_names)
        cols_of: dict[str, list[int]] = {}
        for sl in self.encoding.slices:
            body = next((v for v in sl.sub.values() if v in names), None)
            if body is None:
                raise MonolithicError(f"task `{task_name}`: goal literal `{sl.literal}` concerns no body")
            cols_of.setdefault(body, []).extend(range(sl.start, sl.start + sl.dim))
        self._body_cols: dict[str, np.ndarray] = {b: np.array(c, dtype=int) for b, c in cols_of.items()}
        for body, cols in self._body_cols.items():
            if len(cols) != layout.goal_width:
                raise MonolithicError(f"task `{task_name}`: the goal of `{body}` takes {len(cols)} numbers, the policy's "
                                      f"slots {layout.goal_width}")
        self.stages = list(stages) if stages else [Stage("task", None, tuple(range(len(self.rt.task.goal))))]
        for st in self.stages:
            if st.start is not None and st.start.task != task_name:
                raise MonolithicError(f"stage `{st.name}` starts in task `{st.start.task}`, not `{task_name}`")
            if st.episode_steps is not None and not 1 <= st.episode_steps <= self.episode_steps:
                raise MonolithicError(f"stage `{st.name}` asks for episodes of {st.episode_steps} steps: 1 .. the "
                                      f"{self.episode_steps} of the task")
        self.curriculum = curriculum
        self.stage = self.stages[-1]
        self.from_waypoint = False
        """Whether the current episode started from one of its stage's waypoints."""
        self.slots: list[int] = list(range(len(self.body_names))) + [-1] * (layout.n_slots - len(self.body_names))
        self._wanted = np.zeros(layout.n_slots)
        self._full_desired = np.zeros(self.encoding.dim)
        self.desired = np.zeros(self.goal_dim)

    # ---- episodes ---------------------------------------------------------------------------------
    def current_stage(self) -> Stage:
        """The stage the next episode runs: the curriculum's, else the last."""
        if self.curriculum is None:
            return self.stages[-1]
        return self.stages[min(self.curriculum.level, len(self.stages) - 1)]

    @property
    def next_episode_steps(self) -> int:
        """The length of the next episode: its stage's (`current_stage`)."""
        return self.current_stage().episode_length(self.episode_steps)

    @property
    def current_episode_steps(self) -> int:
        """The length of the episode that the last reset began: its stage's."""
        return self.stage.episode_length(self.episode_steps)

    def initialize_episode(self, physics=None) -> None:
        """Draw the stage's start, or one of its waypoints (`waypoint_fraction`; these draws are taken only where
        it is above 0 and the stage has waypoints, so that otherwise the task's initial scene takes the random
        draws EvalTask takes and a seed gives the scene a chain of skills gets), then the slots of its bodies
        (shuffled in training). A waypoint that L⁻¹ cannot realise within the sampler's budget gives the episode
        the stage's own start instead, as a reverse curriculum's start that cannot be built does."""
        self.stage = stage = self.current_stage()
        self.from_waypoint, step = False, 0
        if self.waypoint_fraction > 0.0 and stage.waypoints:
            u, j = self.random.uniform(), self.random.randint(len(stage.waypoints))
            if u < self.waypoint_fraction:
                try:
                    self._start_from(stage, stage.waypoints[j], moved=True)
                    self.from_waypoint, step = True, stage.waypoints[j].step
                except SamplerError:
                    pass
        if not self.from_waypoint:
            if stage.start is None:
                super().initialize_episode(physics)
            else:
                self._start_from(stage, stage.start)
                step = stage.start.step
        self._full_desired = np.asarray(self.desired, np.float64).copy()
        n, k = len(self.body_names), self.layout.n_slots
        order = self.random.permutation(k)[:n] if self.shuffle_slots else np.arange(n)
        self.slots = [-1] * k
        for i, slot in enumerate(order):
            self.slots[int(slot)] = i
        wanted_bodies = {b for lit in task_goal_literals(self.checked.domain, self.rt.task,
                                                         [self.rt.task.goal[i] for i in stage.goal])
                         for b in lit[1] if b in self._body_cols}
        self._wanted = np.array([1.0 if i >= 0 and self.body_names[i] in wanted_bodies else 0.0 for i in self.slots])
        self.desired = self._slot_goal(self._full_desired)
        if self.layout.n_landmarks:
            self.desired[self.layout.n_slots * self.layout.slot_goal:] = 1.0
        self._landmark_flags = np.zeros(self.layout.n_landmarks)
        for k, lit in enumerate(self.landmarks):  # an episode from plan step `step` has passed the plan's states before it
            if any(((lit[0], lit[1]) in st) == lit[2] for st in self.plan_states[1:step]):
                self._landmark_flags[k] = 1.0
        self._mark_landmarks(self.snapshot())

    def _start_from(self, stage: Stage, start: SkillStart, moved: bool = False) -> None:
        """Realise `start` with L⁻¹ (its goals the task's), moved by a waypoint's random steps where `moved`."""
        self.state_changed()
        rng = np.random.default_rng(self.random.randint(2**31))
        pl = self.rt.sampler.realise(self.rt.physics, start.literals, rng=rng,
                                     what=f"stage `{stage.name}` of {self.rt.task.name} (step {start.step + 1} of its plan)")
        self.rt.set_goals(pl)
        if moved and self.waypoint_horizons:
            j = int(rng.integers(len(self.waypoint_horizons) + 1))
            if j < len(self.waypoint_horizons):
                self._random_steps(1 + int(rng.integers(self.waypoint_horizons[j])), rng)
        self.desired = self.encoding.sample_desired(self.rt.snap(), rng)

    def _random_steps(self, k: int, rng: np.random.Generator) -> None:
        """`k` random control steps, as a reverse curriculum's start is moved (`random_walk`)."""
        random_walk(self.rt, k, rng)
        self.state_changed()

    def after_step(self, physics=None) -> None:
        super().after_step(physics)
        self._mark_landmarks(self.snapshot())

    def _mark_landmarks(self, s: Snapshot) -> None:
        """Set the flag of every landmark that holds now; a set flag stays set until the episode ends."""
        if not self.landmarks:
            return
        state = self.rt.state(s)
        for j, lit in enumerate(self.landmarks):
            if ((lit[0], lit[1]) in state) == lit[2]:
                self._landmark_flags[j] = 1.0

    @property
    def landmarks_achieved(self) -> list[GroundLiteral]:
        """The landmarks achieved so far in this episode."""
        return [lit for lit, f in zip(self.landmarks, self._landmark_flags) if f]

    # ---- vectors ----------------------------------------------------------------------------------
    def _slot_goal(self, full: np.ndarray) -> np.ndarray:
        """A goal-encoding vector of the task (achieved or desired) in slot layout: per slot the wanted flag and,
        for a wanted body, its slices (zeros otherwise)."""
        lay = self.layout
        out = np.zeros(self.goal_dim)
        for slot, i in enumerate(self.slots):
            if i < 0 or not self._wanted[slot]:
                continue
            k = slot * lay.slot_goal
            out[k] = 1.0
            out[k + 1:k + lay.slot_goal] = full[self._body_cols[self.body_names[i]]]
        return out

    def achieved(self, s: Snapshot) -> np.ndarray:
        out = self._slot_goal(self.encoding.achieved(s))
        if self.layout.n_landmarks:
            out[self.layout.n_slots * self.layout.slot_goal:] = self._landmark_flags
        return out

    def observation(self, s: Snapshot) -> np.ndarray:
        lay = self.layout
        ents = [self.rt.idx.entity[self.body_names[i]] if i >= 0 else -1 for i in self.slots]
        raw = write_obs(s, ents, np.empty(GRIPPER_OBS + OBJECT_OBS * lay.n_slots))
        out = np.zeros(lay.obs_dim)
        out[:GRIPPER_OBS] = raw[:GRIPPER_OBS]
        for slot, e in enumerate(ents):
            if e < 0:
                continue
            k = GRIPPER_OBS + slot * lay.slot_obs
            out[k] = 1.0
            out[k + 1:k + lay.slot_obs] = raw[GRIPPER_OBS + OBJECT_OBS * slot:GRIPPER_OBS + OBJECT_OBS * (slot + 1)]
        return out

    def get_observation(self, physics=None, s: Snapshot | None = None) -> collections.OrderedDict:
        s = s if s is not None else self.snapshot()
        return collections.OrderedDict(observation=self.observation(s), achieved_goal=self.achieved(s),
                                       desired_goal=self.desired.copy())

    def compute_reward(self, achieved, desired, info=None) -> np.ndarray:
        return self.layout.reward(self.reward_kind, achieved, desired)

    def get_reward(self, physics=None, s: Snapshot | None = None) -> float:
        s = s if s is not None else self.snapshot()
        return float(self.compute_reward(self.achieved(s), self.desired))

    def success(self, s: Snapshot | None = None) -> bool:
        """Whether the episode's stage goal (the task's goal without stages) holds under L now."""
        state = self.rt.state(s if s is not None else self.snapshot())
        return all(formulas.holds(self.rt.task.goal[i], state, {}, self.rt.objs) for i in self.stage.goal)


__all__ = [
    "REWARDS",
    "SLOT_RULES",
    "MonolithicError",
    "MonolithicTask",
    "RewardKind",
    "SlotLayout",
    "SlotRule",
    "Stage",
    "StageCurriculum",
    "slot_layout",
    "task_bodies",
    "task_goal_literals",
]
