"""dm-control task classes compiled from a spec: one per operator (a skill) and one per task.

`SceneRuntime` holds one task's compiled scene: physics, indices, L, the
sampler. `SkillTask` and `EvalTask` are `dm_control.suite.base.Task`
subclasses (`initialize_episode` samples with L⁻¹, `before_step` applies the
action, `get_observation` and `get_reward` read the goal encoding), run by
`dm_control.rl.control.Environment` or by the Gymnasium adapter in
sicdsl/runtime/env.py. A skill task is given its starts (the states along the
training plans, read off them by sicdsl/planning/starts.py); the compiler
itself plans nothing. sicdsl/runtime/dmc.py names a class per operator and
task, as dm-control's factories do.
"""

from __future__ import annotations

import collections
import functools
import hashlib

import mujoco
import numpy as np
from dm_control import mjcf
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from compilers.dmc.curriculum import CurriculumChecks, CurriculumStart, ReverseCurriculum, after_literals
from compilers.dmc.encoding import GoalEncoding
from compilers.dmc.handoff import HandoffError, HandoffState, restore
from compilers.dmc.labelling import Labeller, fluent_str
from compilers.dmc.layout import observation_size, observed_objects
from compilers.dmc.sampler import Placement, SamplerError, SceneSampler
from compilers.dmc.scene import (
    FINGER_RANGE,
    N_SUBSTEPS,
    TIMESTEP,
    WORKSPACE_HI,
    WORKSPACE_LO,
    build_scene,
)
from compilers.dmc.skillspec import SkillStart, effect_literals, related_objects
from compilers.dmc.state import GRIPPER_OBS, OBJECT_OBS, SceneIndex, Snapshot, snapshot, write_obs
from sicdsl import ir
from sicdsl.checked import CheckedSpec
from sicdsl.compat import moved
from sicdsl.language import bodies, formulas, groundings

CONTROL_DT = TIMESTEP * N_SUBSTEPS
_LO, _HI = np.array(WORKSPACE_LO), np.array(WORKSPACE_HI)
DEFAULT_EPISODE_STEPS = 50
# The 4 numbers of the action (pinch-point displacement in units of 5 cm, grip command), not the 5 actuators
# that base.Task.action_spec would report.
ACTION_SPEC = specs.BoundedArray(shape=(4,), dtype=np.float64, minimum=-1.0, maximum=1.0, name="action")


def random_walk(rt, steps: int, rng: np.random.Generator) -> None:
    """`steps` control steps of uniformly random actions on runtime `rt`, then the scene settles: how a reverse
    curriculum's start (and a monolithic baseline's waypoint start) is moved away from the state it was built as."""
    for a in rng.uniform(-1.0, 1.0, size=(steps, ACTION_SPEC.shape[0])):
        rt.apply_action(a)
        rt.step_physics()
    rt.sampler.settle(rt.physics)


class ScenePhysics(mjcf.Physics):
    """The Physics of a compiled scene.

    `step(n)` runs what dm-control's `Physics.step` runs for the legacy step (mj_step2, mj_step x (n-1),
    mj_step1, so positions, contacts and sensors match the new state), without its per-call Python checks
    for invalid states: every caller, the Gymnasium adapter, `control.Environment` and the chaining executor
    alike, steps through this one function.
    """

    def step(self, nstep: int = 1) -> None:
        m, d = self.model.ptr, self.data.ptr
        mujoco.mj_step2(m, d)
        if nstep > 1:
            mujoco.mj_step(m, d, nstep - 1)
        mujoco.mj_step1(m, d)


class SceneRuntime:
    """One task's compiled scene with its L and sampler."""

    def __init__(self, checked: CheckedSpec, task_name: str):
        self.checked = checked
        self.domain: ir.Domain = checked.domain
        self.task: ir.Task = self.domain.tasks[task_name]
        self.mjcf_model = build_scene(self.domain, self.task)
        self.physics = ScenePhysics.from_mjcf_model(self.mjcf_model)
        self.idx = SceneIndex(self.physics, self.domain, self.task)
        self.labeller = Labeller(self.domain, self.task, self.idx)
        self.sampler = SceneSampler(self.domain, self.task, self.idx, self.labeller,
                                    settle_steps=int(checked.setting("settle_steps", 10)),
                                    settle_tolerance=checked.setting("settle_tolerance", 0.01),
                                    attempts=int(checked.setting("sampler_attempts", 50)))
        self.facts = {(a.pred, tuple(a.args)) for a in self.task.facts}
        self.objs = formulas.objects_by_type(self.task)
        self.goals = np.full((len(self.idx.names), 3), np.nan)
        self.placement: Placement | None = None
        # the spec's gripper (`type gripper { ... }`, today's constants by default): workspace and action scale
        self.gripper = bodies.gripper(self.domain)
        self._lo, self._hi = np.array(self.gripper.workspace_lo), np.array(self.gripper.workspace_hi)

    @functools.cached_property
    def scene_hash(self) -> str:
        """Hash of the compiled scene (its MJCF without the model's name): what a recorded physics state fits."""
        xml = self.mjcf_model.to_xml_string().replace(f'model="{self.mjcf_model.model}"', "", 1)
        return hashlib.sha256(xml.encode()).hexdigest()[:16]

    def set_goals(self, placement: Placement) -> None:
        self.placement = placement
        self.goals = self.sampler.goals_array(placement.goals)

    def snap(self):
        return snapshot(self.physics, self.idx, self.goals)

    def state(self, s=None) -> set[formulas.Fact]:
        """L(s) plus the task's symbolic facts: the symbolic state the planner sees."""
        return self.labeller.true_fluents(s if s is not None else self.snap()) | self.facts

    def apply_action(self, action: np.ndarray) -> None:
        """Fetch-like: move the pinch point's target by at most the gripper's `max_step` (5 cm) per step; grip
        command -1 close .. 1 open, moving the fingers' target by at most `finger_speed` x the control period."""
        a = np.minimum(np.maximum(np.asarray(action, dtype=np.float64), -1.0), 1.0)  # np.clip costs more here
        d = self.physics.data.ptr
        idx = self.idx
        target = np.minimum(np.maximum(d.qpos[idx.grip_qpos] + self.gripper.max_step * a[:3], self._lo), self._hi)
        d.ctrl[idx.ctrl_xyz] = target
        # The grip command moves the fingers' target (each finger's travel per unit command): 0 keeps the
        # target, so a closed grasp keeps squeezing and an open hand stays open; -1 closes fully, +1 opens fully
        d.ctrl[idx.ctrl_fingers] = np.minimum(np.maximum(d.ctrl[idx.ctrl_fingers] + a[3] * self.gripper.finger_step, 0.0),
                                              FINGER_RANGE)

    def step_physics(self) -> None:
        """The physics of one control step (N_SUBSTEPS physics steps); `SceneTask.step` is the whole step."""
        self.physics.step(N_SUBSTEPS)

    def goal_holds(self, state: set[formulas.Fact]) -> bool:
        return all(formulas.holds(f, state, {}, self.objs) for f in self.task.goal)

    def out_of_reach(self, s=None) -> list[str]:
        """The bodies whose centre lies outside the pinch point's horizontal workspace: the gripper cannot be
        brought over them, so no skill can pick them up again (the table is wider than the workspace). A body the
        pinch point is over now (within its footprint's horizontal reach: one held in the gripper near the
        workspace's edge, its centre a little past it) is within reach, whatever its centre."""
        s = s if s is not None else self.snap()
        n = len(self.idx.names)
        xy = s.points[1:n, :2]
        out = np.any((xy < self._lo[:2] - 1e-9) | (xy > self._hi[:2] + 1e-9), axis=1)
        under = np.linalg.norm(xy - s.points[0, :2], axis=1) <= self.idx.radius[1:n]
        return [name for name, o, u in zip(self.idx.names[1:], out, under) if o and not u]

    def off_table(self, s=None) -> list[str]:
        """The bodies whose centre is below the tabletop: fallen off it, out of every skill's reach."""
        s = s if s is not None else self.snap()
        return [n for n in self.idx.names[1:] if s.points[self.idx.entity[n], 2] < 0.0]


def episode_steps(checked: CheckedSpec, op: ir.Operator | None = None) -> int:
    if op is not None:
        for p in op.config:
            if p.name == "episode_steps":
                return int(groundings.const_value(p.value))
    return int(checked.setting("episode_steps", DEFAULT_EPISODE_STEPS))


def frame_origin(op: ir.Operator, binding: dict[str, str]) -> tuple[str, str] | None:
    """(object, attribute) of the operator's `frame:` point under `binding`, or None."""
    if op.frame is None:
        return None
    var, _, attr = op.frame.partition(".")
    return binding[var], attr


class SkillView:
    """What a skill sees: the gripper, its bound objects, and its context slots (zero-padded).

    A `mean` slot shows the mean of what each of its objects would show in a slot of its own (position,
    rotation vector, velocities, position - gripper): the middle of a pyramid top's two bases reads like a
    tower top's one base. With the operator's `frame: o.goal`, every position (the gripper's, each object's)
    is relative to that point; velocities, rotations and object-minus-gripper vectors do not depend on the frame.
    """

    def __init__(self, op: ir.Operator):
        self.op = op
        self.bodies = [p.name for p in op.params if p.type != "gripper"]
        self.slots = op.context
        self.n_objects = observed_objects(op)
        self.obs_dim = observation_size(op)

    def members(self, rt: SceneRuntime, binding: dict[str, str], s) -> list[list[int]]:
        """The entities behind each observed object: one per bound object and per filled slot, several
        behind a `mean` slot, none behind an empty slot."""
        idx = rt.idx
        bound = [idx.entity[binding[b]] for b in self.bodies]
        out = [[e] for e in bound]
        for slot in self.slots:
            if slot.form in ("related", "mean"):
                found = [idx.entity[n] for n in related_objects(slot, binding, rt.facts)]
            else:
                ref = bound[0] if bound else 0
                cands = [idx.entity[n] for n in rt.objs.get(slot.type, []) if idx.entity[n] not in bound]
                found = sorted(cands, key=lambda e: float(np.linalg.norm(s.points[e] - s.points[ref])))
            if slot.form == "mean":
                out.append(found)
            else:
                found = found[: slot.max]
                out += [[e] for e in found] + [[]] * (slot.max - len(found))
        return out

    def observation(self, rt: SceneRuntime, binding: dict[str, str], s) -> np.ndarray:
        members = self.members(rt, binding, s)
        ents = [m[0] if m else -1 for m in members]
        out = write_obs(s, ents, np.empty(self.obs_dim))
        for i, m in enumerate(members):
            if len(m) > 1:
                k = GRIPPER_OBS + OBJECT_OBS * i
                each = write_obs(s, m, np.empty(GRIPPER_OBS + OBJECT_OBS * len(m)))[GRIPPER_OBS:]
                out[k:k + OBJECT_OBS] = each.reshape(len(m), OBJECT_OBS).mean(axis=0)
        origin = frame_origin(self.op, binding)
        if origin is not None:
            o = s.point(rt.idx.entity[origin[0]], origin[1])
            out[0:3] -= o
            for i, e in enumerate(ents):
                if e >= 0:
                    k = GRIPPER_OBS + OBJECT_OBS * i
                    out[k:k + 3] -= o
        return out


class SceneTask(base.Task):
    """A dm-control Task on a compiled scene: the action, the one control step, the reward, reseeding.

    `before_step` applies the action, the scene's `ScenePhysics.step` advances it, `after_step` reads the new
    state once (`snapshot()`), which the observation, the reward and L then share. `control.Environment`,
    the Gymnasium adapter and the chaining executor all step through `step()` or these same hooks.
    Subclasses set `rt` (the scene the episode runs in), `encoding` and `desired` in `initialize_episode`.
    """

    rt: SceneRuntime
    encoding: GoalEncoding
    desired: np.ndarray
    episode_steps: int

    def __init__(self, rt: SceneRuntime | None = None, random=None):
        super().__init__(random=random)
        if rt is not None:
            self.rt = rt
        self._snapshot: Snapshot | None = None

    @property
    def physics(self) -> ScenePhysics:
        return self.rt.physics

    def action_spec(self, physics=None) -> specs.BoundedArray:
        return ACTION_SPEC

    def reseed(self, seed: int | None) -> None:
        """Draw the following episodes' scenes from a fresh random stream seeded with `seed`."""
        self._random = np.random.RandomState(seed)

    def before_step(self, action, physics=None) -> None:
        self._snapshot = None
        self.rt.apply_action(action)

    def after_step(self, physics=None) -> None:
        self._snapshot = self.rt.snap()

    def step(self, action) -> None:
        """One control step, as `control.Environment` runs it: before_step, the physics, after_step."""
        self.before_step(action, self.physics)
        self.physics.step(N_SUBSTEPS)
        self.after_step(self.physics)

    def snapshot(self) -> Snapshot:
        """The scene's state now, read once per step (and after each reset)."""
        if self._snapshot is None:
            self._snapshot = self.rt.snap()
        return self._snapshot

    def state_changed(self) -> None:
        """Forget the snapshot: the state was set from outside a step (a reset, a restored state)."""
        self._snapshot = None

    def compute_reward(self, achieved, desired, info=None) -> np.ndarray:
        return self.encoding.compute_reward(achieved, desired, info)


class BareSceneTask(SceneTask):
    """A scene stepped as a Task without an MDP of its own: what runs skills on a scene set up by hand
    (the executor's skill runner and the spec tests), so that every step goes through the same hooks."""

    def __init__(self, rt: SceneRuntime):
        super().__init__(rt)
        self.episode_steps = episode_steps(rt.checked)

    def initialize_episode(self, physics=None) -> None:
        self.state_changed()  # the caller sets the scene's state

    def get_observation(self, physics=None) -> collections.OrderedDict:
        raise NotImplementedError("a bare scene has no observation of its own; the skill's view reads it")

    def get_reward(self, physics=None) -> float:
        raise NotImplementedError("a bare scene has no reward of its own")


class SkillTask(SceneTask):
    """The goal-conditioned MDP of one operator: ρ0 from L⁻¹ of states along training plans, G from its effects.

    With `handoff` (states recorded where chained skills invoked this operator, see compilers/dmc/handoff.py),
    a `handoff_fraction` of episodes starts from one of them instead of an L⁻¹ sample. With `curriculum` (a
    reverse start curriculum, compilers/dmc/curriculum.py), part of the other episodes (all of them with its
    `for_checks()` view) start a few random steps from a state where the operator has just succeeded.
    """

    def __init__(self, checked: CheckedSpec, op_name: str, starts: list[SkillStart] | None = None, random=None,
                 runtimes: dict[str, SceneRuntime] | None = None, handoff: list[HandoffState] | None = None,
                 handoff_fraction: float = 0.5, curriculum: ReverseCurriculum | CurriculumChecks | None = None):
        super().__init__(random=random)
        self.curriculum = curriculum
        self.curriculum_start: CurriculumStart | None = None  # what this episode's start was drawn as, if drawn
        self._after: dict[int, bool] = {}  # start index -> whether its after-state can be realised
        self.checked = checked
        self.op = checked.domain.operators[op_name]
        if starts is None:
            raise TypeError(f"SkillTask({op_name!r}) needs its starts (the compiler plans nothing); "
                            "use sicdsl.runtime.dmc.skill_task(checked, op_name, ...), which reads them off the plans")
        if not starts:
            raise ValueError(f"skill task `{op_name}` needs at least one start")
        self.starts = list(starts)
        self.runtimes = runtimes or {}
        if not 0.0 <= handoff_fraction <= 1.0:
            raise ValueError(f"handoff_fraction must be in [0, 1], not {handoff_fraction}")
        self.handoff = [h for h in (handoff or []) if h.operator == op_name]
        self.handoff_fraction = handoff_fraction if self.handoff else 0.0
        for h in self.handoff:
            if h.task not in checked.domain.tasks:
                raise HandoffError(f"hand-off state from {h.source or h.task}: the spec has no task `{h.task}`")
            if len(h.action) != 1 + len(self.op.params):
                raise HandoffError(f"hand-off state from {h.source or h.task}: {h.action[0]} takes "
                                   f"{len(self.op.params)} arguments, the record has {len(h.action) - 1}")
        for task_name in [st.task for st in self.starts] + [h.task for h in self.handoff]:
            if task_name not in self.runtimes:
                self.runtimes[task_name] = SceneRuntime(checked, task_name)
        for h in self.handoff:
            if h.scene and h.scene != self.runtimes[h.task].scene_hash:
                raise HandoffError(f"hand-off state from {h.source or h.task} was recorded in another scene of task "
                                   f"`{h.task}` (scene hash {h.scene}, now {self.runtimes[h.task].scene_hash}); collect the pool again")
        self.view = SkillView(self.op)
        self.episode_steps = episode_steps(checked, self.op)
        first = self.starts[0]
        self.rt = self.runtimes[first.task]
        self.start = first
        self.encoding = self._encoding(first)
        self.desired = np.zeros(self.encoding.dim)
        self.goal_dim = self.encoding.dim

    def _encoding(self, st: SkillStart) -> GoalEncoding:
        return GoalEncoding(self.checked.domain, effect_literals(self.op, st.binding), self.runtimes[st.task].idx,
                            origin=frame_origin(self.op, st.binding))

    def initialize_episode(self, physics=None) -> None:
        self.state_changed()
        rng = self.random
        self.curriculum_start = None
        if self.handoff_fraction and rng.uniform() < self.handoff_fraction:
            self._start_from_handoff(self.handoff[rng.randint(len(self.handoff))])
            return
        if self.curriculum is not None:
            drawn = self.curriculum.draw(rng)
            if drawn is not None and self._start_from_after_state(drawn, rng):
                return
        st = self.starts[rng.randint(len(self.starts))]
        self.start, self.rt = st, self.runtimes[st.task]
        self.encoding = self._encoding(st)
        pl = self.rt.sampler.realise(self.rt.physics, st.literals, rng=np.random.default_rng(rng.randint(2**31)),
                                     what=f"{self.op.name} at step {st.step + 1} of {st.task}'s plan")
        self.rt.set_goals(pl)
        self.desired = self.encoding.sample_desired(self.rt.snap(), np.random.default_rng(rng.randint(2**31)))

    # ---- the reverse start curriculum ------------------------------------------------------------------
    def after_literals(self, st: SkillStart) -> list[formulas.GroundLiteral]:
        """The literals of `st` with the operator's effects applied: what holds right after it succeeded."""
        return after_literals(st.literals, effect_literals(self.op, st.binding))

    def _after_state_realisable(self, i: int) -> bool:
        """Whether start `i`'s after-state can be built with L⁻¹: tried once, with a fixed seed, the first time
        it is asked (so the answer does not depend on the episodes before it, and a resumed run gets it too)."""
        if i not in self._after:
            st = self.starts[i]
            rt = self.runtimes[st.task]
            try:
                rt.sampler.realise(rt.physics, self.after_literals(st), rng=np.random.default_rng(i))
                self._after[i] = True
            except SamplerError:
                self._after[i] = False
        return self._after[i]

    def _start_from_after_state(self, drawn: CurriculumStart, rng: np.random.RandomState) -> bool:
        """Start `drawn.steps` random control steps from a realised after-state, then let the scene settle.
        False (and the episode starts from an L⁻¹ sample) where no start's after-state can be realised or this
        one could not be within the sampler's budget."""
        choice, seed, noise = rng.randint(len(self.starts)), rng.randint(2**31), rng.randint(2**31)
        ok = [i for i in range(len(self.starts)) if self._after_state_realisable(i)]
        if not ok:
            return False
        st = self.starts[ok[choice % len(ok)]]
        rt = self.runtimes[st.task]
        try:
            pl = rt.sampler.realise(rt.physics, self.after_literals(st), rng=np.random.default_rng(seed),
                                    what=f"the state after {self.op.name} at step {st.step + 1} of {st.task}'s plan")
        except SamplerError:
            return False
        self.start, self.rt = st, rt
        self.encoding = self._encoding(st)
        rt.set_goals(pl)
        random_walk(rt, drawn.steps, np.random.default_rng(noise))
        self.state_changed()
        self.desired = self.encoding.sample_desired(rt.snap(), np.random.default_rng(rng.randint(2**31)))
        self.curriculum_start = drawn
        return True

    def initialize_from_handoff(self, index: int) -> None:
        """Start this episode from hand-off state `index` of the pool (instead of a random draw): measuring a
        skill on held-back hand-off states runs each one once."""
        if not 0 <= index < len(self.handoff):
            raise IndexError(f"hand-off state {index} of {len(self.handoff)} for `{self.op.name}`")
        self.state_changed()
        self.curriculum_start = None
        self._start_from_handoff(self.handoff[index])

    def _start_from_handoff(self, h: HandoffState) -> None:
        st = SkillStart(h.task, -1, h.action, formulas.binding_of(self.op, h.action), frozenset(), [])
        self.start, self.rt = st, self.runtimes[h.task]
        self.encoding = self._encoding(st)
        restore(self.rt, h)
        self.desired = self.encoding.sample_desired(self.rt.snap(), np.random.default_rng(self.random.randint(2**31)))

    def get_observation(self, physics=None, s: Snapshot | None = None) -> collections.OrderedDict:
        s = s if s is not None else self.snapshot()
        return collections.OrderedDict(
            observation=self.view.observation(self.rt, self.start.binding, s),
            achieved_goal=self.encoding.achieved(s),
            desired_goal=self.desired.copy(),
        )

    def get_reward(self, physics=None, s: Snapshot | None = None) -> float:
        s = s if s is not None else self.snapshot()
        return float(self.encoding.compute_reward(self.encoding.achieved(s), self.desired))


class EvalTask(SceneTask):
    """A whole task: its init scene and goal layout; success is its goal formula under L."""

    def __init__(self, checked: CheckedSpec, task_name: str, random=None):
        super().__init__(SceneRuntime(checked, task_name), random=random)
        self.checked = checked
        t = self.rt.task
        self.bodies = [o.name for o in t.objects if o.type != "gripper"]
        objs = self.rt.objs
        lits = []
        for f in t.goal:
            full = {(p, a) for p, a, _ in formulas.needed_literals(f, set(), {}, objs, checked.domain)}
            lits += [(p, a, True) for p, a in sorted(full)]
        self.goal_literals = list(dict.fromkeys(lits))
        self.encoding = GoalEncoding(checked.domain, self.goal_literals, self.rt.idx)
        self.obs_dim = GRIPPER_OBS + OBJECT_OBS * len(self.bodies)
        self.goal_dim = self.encoding.dim
        self.episode_steps = episode_steps(checked) * max(1, len(self.bodies)) * 3
        self.desired = np.zeros(self.goal_dim)

    def initialize_episode(self, physics=None) -> None:
        self.state_changed()
        rng = np.random.default_rng(self.random.randint(2**31))
        sampler = self.rt.sampler
        for attempt in range(sampler.attempts):
            pl = sampler.sample_scene(rng)
            sampler.apply(self.rt.physics, pl)
            self.rt.set_goals(pl)
            sampler.settle(self.rt.physics)
            fallen = sampler.unsupported(self.rt.physics, pl)  # a stacked start must still stand once settled
            if not fallen:
                break
        else:
            raise SamplerError(f"task `{self.rt.task.name}`: `{fallen[0]}` fell off the body it was placed on while "
                               f"the scene settled, in each of {sampler.attempts} scenes; narrow its `offset`")
        self.desired = self.encoding.sample_desired(self.rt.snap(), rng)

    def get_observation(self, physics=None, s: Snapshot | None = None) -> collections.OrderedDict:
        s = s if s is not None else self.snapshot()
        ents = [self.rt.idx.entity[n] for n in self.bodies]
        return collections.OrderedDict(
            observation=write_obs(s, ents, np.empty(self.obs_dim)),
            achieved_goal=self.encoding.achieved(s), desired_goal=self.desired.copy())

    def get_reward(self, physics=None, s: Snapshot | None = None) -> float:
        return 0.0 if self.rt.goal_holds(self.rt.state(s if s is not None else self.snapshot())) else -1.0


class _Environment(control.Environment):
    """control.Environment whose physics follows the task's: a skill trained on several tasks switches
    scenes (and so Physics objects) in `initialize_episode`, and the episode must step the scene it observes."""

    def reset(self):
        ts = super().reset()
        self._physics = self._task.physics
        return ts


def environment(task: base.Task, time_limit_steps: int) -> control.Environment:
    """A dm_env environment running `task` (25 Hz control, 20 physics steps per control step)."""
    return _Environment(task.physics, task, time_limit=time_limit_steps * CONTROL_DT, n_sub_steps=N_SUBSTEPS,
                        flat_observation=False)


__all__ = ["SceneRuntime", "ScenePhysics", "SceneTask", "BareSceneTask", "SkillTask", "frame_origin", "EvalTask", "SkillView", "SkillStart",
           "environment", "effect_literals", "fluent_str", "episode_steps", "CONTROL_DT"]

__getattr__ = moved(__name__, {"skill_starts": "sicdsl.planning.starts", "unfilled_context_slots": "sicdsl.planning.starts",
                               "task_classes": "sicdsl.runtime.dmc"})
