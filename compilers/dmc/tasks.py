"""dm-control task classes compiled from a spec: one per operator (a skill) and one per task.

`SceneRuntime` holds one task's compiled scene: physics, indices, L, the
sampler. `SkillTask` and `EvalTask` are `dm_control.suite.base.Task`
subclasses (`initialize_episode` samples with L⁻¹, `before_step` applies the
action, `get_observation` and `get_reward` read the goal encoding), run by
`dm_control.rl.control.Environment` or by the Gymnasium adapter in
sicdsl/runtime/env.py. `task_classes(checked)` names a class per operator and
task, as dm-control's factories do.
"""

from __future__ import annotations

import collections
import functools
import hashlib
from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control import mjcf
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from compilers.dmc.encoding import GoalEncoding
from compilers.dmc.handoff import HandoffError, HandoffState, restore
from compilers.dmc.labelling import Labeller, fluent_str
from compilers.dmc.sampler import Placement, SamplerError, SceneSampler
from compilers.dmc.scene import (FINGER_RANGE, MAX_DISPLACEMENT, N_SUBSTEPS, TIMESTEP, WORKSPACE_HI, WORKSPACE_LO,
                                 build_scene)
from compilers.dmc.state import GRIPPER_OBS, OBJECT_OBS, SceneIndex, snapshot, write_obs
from sicdsl import ir
from sicdsl.language import formulas as F
from sicdsl.language import groundings as G
from sicdsl.language.nominal import nominal_facts

CONTROL_DT = TIMESTEP * N_SUBSTEPS
_LO, _HI = np.array(WORKSPACE_LO), np.array(WORKSPACE_HI)
DEFAULT_EPISODE_STEPS = 50
# The 4 numbers of the action (pinch-point displacement in units of 5 cm, grip command), not the 5 actuators
# that base.Task.action_spec would report.
ACTION_SPEC = specs.BoundedArray(shape=(4,), dtype=np.float64, minimum=-1.0, maximum=1.0, name="action")


class SceneRuntime:
    """One task's compiled scene with its L and sampler."""

    def __init__(self, checked, task_name: str):
        self.checked = checked
        self.domain: ir.Domain = checked.domain
        self.task: ir.Task = self.domain.tasks[task_name]
        self.mjcf_model = build_scene(self.domain, self.task)
        self.physics = mjcf.Physics.from_mjcf_model(self.mjcf_model)
        self.idx = SceneIndex(self.physics, self.domain, self.task)
        self.labeller = Labeller(self.domain, self.task, self.idx)
        self.sampler = SceneSampler(self.domain, self.task, self.idx, self.labeller,
                                    settle_steps=int(checked.setting("settle_steps", 10)),
                                    settle_tolerance=checked.setting("settle_tolerance", 0.01),
                                    attempts=int(checked.setting("sampler_attempts", 50)))
        self.facts = {(a.pred, tuple(a.args)) for a in self.task.facts}
        self.objs = F.objects_by_type(self.task)
        self.goals = np.full((len(self.idx.names), 3), np.nan)
        self.placement: Placement | None = None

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

    def state(self, s=None) -> set[F.Fact]:
        """L(s) plus the task's symbolic facts: the symbolic state the planner sees."""
        return self.labeller.true_fluents(s if s is not None else self.snap()) | self.facts

    def apply_action(self, action: np.ndarray) -> None:
        """Fetch-like: move the pinch point's target by at most 5 cm per step; grip command -1 close .. 1 open."""
        a = np.minimum(np.maximum(np.asarray(action, dtype=np.float64), -1.0), 1.0)  # np.clip costs more here
        d = self.physics.data.ptr
        idx = self.idx
        target = np.minimum(np.maximum(d.qpos[idx.grip_qpos] + MAX_DISPLACEMENT * a[:3], _LO), _HI)
        d.ctrl[idx.ctrl_xyz] = target
        # The grip command moves the fingers' target (each finger's travel per unit command): 0 keeps the
        # target, so a closed grasp keeps squeezing and an open hand stays open; -1 closes fully, +1 opens fully
        d.ctrl[idx.ctrl_fingers] = np.minimum(np.maximum(d.ctrl[idx.ctrl_fingers] + a[3] * FINGER_RANGE, 0.0), FINGER_RANGE)

    def step_physics(self) -> None:
        """One control step: N_SUBSTEPS physics steps, called the way dm-control's Physics.step calls them
        (mj_step2, mj_step x (n-1), mj_step1, so positions, contacts and sensors match the new state),
        without its per-call Python checks."""
        m, d = self.physics.model.ptr, self.physics.data.ptr
        mujoco.mj_step2(m, d)
        mujoco.mj_step(m, d, N_SUBSTEPS - 1)
        mujoco.mj_step1(m, d)

    def goal_holds(self, state: set[F.Fact]) -> bool:
        return all(F.holds(f, state, {}, self.objs) for f in self.task.goal)

    def off_table(self, s=None) -> list[str]:
        """The bodies whose centre is below the tabletop: fallen off it, out of every skill's reach."""
        s = s if s is not None else self.snap()
        return [n for n in self.idx.names[1:] if s.points[self.idx.entity[n], 2] < 0.0]


_PLANS: dict[tuple[str, str], list] = {}


def _plan_cached(checked, task_name: str) -> list[tuple[str, ...]]:
    from sicdsl.planning import plan_task

    key = (checked.spec_hash(), task_name)
    if key not in _PLANS:
        _PLANS[key] = plan_task(checked.domain, task_name).plan
    return _PLANS[key]


@dataclass
class SkillStart:
    """One element of a skill's initial set: a state along a training task's plan."""

    task: str
    step: int
    action: tuple[str, ...]
    binding: dict[str, str]
    state: frozenset
    literals: list[F.GroundLiteral]


def skill_starts(checked, op_name: str, tasks: list[str] | None = None) -> list[SkillStart]:
    """States where `op_name` is applied along the plans of its training tasks (or of `tasks`), with the
    literals to realise; with `train_from: preconditions`, every state along them where it is applicable."""
    d = checked.domain
    op = d.operators[op_name]
    tasks = tasks or d.training_tasks_of(op_name)
    if not tasks:
        raise SamplerError(f"operator `{op_name}` has no training task: mark a task `training` or add `train_on:` to it")
    from_pre = op.train_from == "preconditions"
    starts = []
    for t in tasks:
        task = d.tasks[t]
        plan = _plan_cached(checked, t)
        states = F.progress(d, task, nominal_facts(d, task), plan)
        objs = F.objects_by_type(task)
        if from_pre:  # every state along the plan, every binding under which the operator is applicable there
            actions = [(i, a) for i in range(len(states)) for a in F.ground_actions(op, objs)
                       if F.applicable(op, F.binding_of(op, a), states[i], objs)]
        else:
            actions = [(i, a) for i, a in enumerate(plan) if a[0] == op_name]
        for i, a in actions:
            binding = F.binding_of(op, a)
            lits: list[F.GroundLiteral] = []
            for f in op.pre:
                lits += F.needed_literals(f, states[i], binding, objs, d)
            lits += F.goal_literals(task, d, states[i])
            starts.append(SkillStart(t, i, a, binding, frozenset(states[i]), list(dict.fromkeys(lits))))
    if not starts:
        if from_pre:
            raise SamplerError(f"operator `{op_name}` is applicable in no state along the plans of its training tasks "
                               f"({', '.join(tasks)}), so it has no initial states")
        raise SamplerError(f"operator `{op_name}` never appears in the plans of its training tasks ({', '.join(tasks)}), "
                           "so it has no initial states; a recovery operator that no plan uses can train from the states "
                           "where its preconditions hold (`train_from: preconditions`)")
    return starts


def related_objects(slot: ir.ContextSlot, binding: dict[str, str], facts) -> list[str]:
    """The objects a `pred(o, *)` context slot holds: the `*` of every fact that matches it under `binding`."""
    found = []
    for pred, args in sorted(facts):
        if pred != slot.pred or len(args) != len(slot.args):
            continue
        star = None
        for want, got in zip(slot.args, args):
            if want == "*":
                star = got
            elif binding.get(want, want) != got:
                break
        else:
            if star is not None:
                found.append(star)
    return found


def unfilled_context_slots(checked, op_name: str, starts: list[SkillStart]) -> list[str]:
    """Context slots (`name[k]`, 1-based) that no start of `starts` fills: the skill sees zeros there in every
    training episode, so it cannot learn what they hold where an evaluation task fills them."""
    d = checked.domain
    op = d.operators[op_name]
    out = []
    for slot in op.context:
        most = 0
        for st in starts:
            task = d.tasks[st.task]
            if slot.form in ("related", "mean"):  # what SkillView fills the slot with: the task's facts
                n = len(related_objects(slot, st.binding, {(a.pred, tuple(a.args)) for a in task.facts}))
            else:
                bound = {st.binding[p.name] for p in op.params if p.type != "gripper"}
                n = sum(1 for o in F.objects_by_type(task).get(slot.type, []) if o not in bound)
            most = max(most, n)
        out += [f"{slot.name}[{k}]" for k in range(most + 1, slot.max + 1)]
    return out


def effect_literals(op: ir.Operator, binding: dict[str, str]) -> list[F.GroundLiteral]:
    return [(lit.atom.pred, tuple(binding[a] for a in lit.atom.args), lit.positive) for lit in op.eff]


def episode_steps(checked, op: ir.Operator | None = None) -> int:
    if op is not None:
        for p in op.config:
            if p.name == "episode_steps":
                return int(G.const_value(p.value))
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
        self.n_objects = len(self.bodies) + sum(s.max for s in op.context)
        self.obs_dim = GRIPPER_OBS + OBJECT_OBS * self.n_objects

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


class SkillTask(base.Task):
    """The goal-conditioned MDP of one operator: ρ0 from L⁻¹ of states along training plans, G from its effects.

    With `handoff` (states recorded where chained skills invoked this operator, see compilers/dmc/handoff.py),
    a `handoff_fraction` of episodes starts from one of them instead of an L⁻¹ sample.
    """

    def __init__(self, checked, op_name: str, random=None, runtimes: dict[str, SceneRuntime] | None = None,
                 handoff: list[HandoffState] | None = None, handoff_fraction: float = 0.5,
                 tasks: list[str] | None = None):
        super().__init__(random=random)
        self.checked = checked
        self.op = checked.domain.operators[op_name]
        self.starts = skill_starts(checked, op_name, tasks)  # `tasks`: other tasks' plans, to measure generalisation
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

    def action_spec(self, physics=None):
        return ACTION_SPEC

    @property
    def physics(self):
        return self.rt.physics

    def _encoding(self, st: SkillStart) -> GoalEncoding:
        return GoalEncoding(self.checked.domain, effect_literals(self.op, st.binding), self.runtimes[st.task].idx,
                            origin=frame_origin(self.op, st.binding))

    def initialize_episode(self, physics=None) -> None:
        rng = self.random
        if self.handoff_fraction and rng.uniform() < self.handoff_fraction:
            self._start_from_handoff(self.handoff[rng.randint(len(self.handoff))])
            return
        st = self.starts[rng.randint(len(self.starts))]
        self.start, self.rt = st, self.runtimes[st.task]
        self.encoding = self._encoding(st)
        pl = self.rt.sampler.realise(self.rt.physics, st.literals, rng=np.random.default_rng(rng.randint(2**31)),
                                     what=f"{self.op.name} at step {st.step + 1} of {st.task}'s plan")
        self.rt.set_goals(pl)
        self.desired = self.encoding.sample_desired(self.rt.snap(), np.random.default_rng(rng.randint(2**31)))

    def _start_from_handoff(self, h: HandoffState) -> None:
        st = SkillStart(h.task, -1, h.action, F.binding_of(self.op, h.action), frozenset(), [])
        self.start, self.rt = st, self.runtimes[h.task]
        self.encoding = self._encoding(st)
        restore(self.rt, h)
        self.desired = self.encoding.sample_desired(self.rt.snap(), np.random.default_rng(self.random.randint(2**31)))

    def before_step(self, action, physics=None) -> None:
        self.rt.apply_action(action)

    def get_observation(self, physics=None, s=None) -> collections.OrderedDict:
        s = s if s is not None else self.rt.snap()
        return collections.OrderedDict(
            observation=self.view.observation(self.rt, self.start.binding, s),
            achieved_goal=self.encoding.achieved(s),
            desired_goal=self.desired.copy(),
        )

    def get_reward(self, physics=None) -> float:
        s = self.rt.snap()
        return float(self.encoding.compute_reward(self.encoding.achieved(s), self.desired))

    def compute_reward(self, achieved, desired, info=None):
        return self.encoding.compute_reward(achieved, desired, info)


class EvalTask(base.Task):
    """A whole task: its init scene and goal layout; success is its goal formula under L."""

    def __init__(self, checked, task_name: str, random=None):
        super().__init__(random=random)
        self.checked = checked
        self.rt = SceneRuntime(checked, task_name)
        t = self.rt.task
        self.bodies = [o.name for o in t.objects if o.type != "gripper"]
        objs = self.rt.objs
        lits = []
        for f in t.goal:
            full = {(p, a) for p, a, _ in F.needed_literals(f, set(), {}, objs, checked.domain)}
            lits += [(p, a, True) for p, a in sorted(full)]
        self.goal_literals = list(dict.fromkeys(lits))
        self.encoding = GoalEncoding(checked.domain, self.goal_literals, self.rt.idx)
        self.obs_dim = GRIPPER_OBS + OBJECT_OBS * len(self.bodies)
        self.goal_dim = self.encoding.dim
        self.episode_steps = episode_steps(checked) * max(1, len(self.bodies)) * 3
        self.desired = np.zeros(self.goal_dim)

    def action_spec(self, physics=None):
        return ACTION_SPEC

    @property
    def physics(self):
        return self.rt.physics

    def initialize_episode(self, physics=None) -> None:
        rng = np.random.default_rng(self.random.randint(2**31))
        pl = self.rt.sampler.sample_scene(rng)
        self.rt.sampler.apply(self.rt.physics, pl)
        self.rt.set_goals(pl)
        self.rt.sampler.settle(self.rt.physics)
        self.desired = self.encoding.sample_desired(self.rt.snap(), rng)

    def before_step(self, action, physics=None) -> None:
        self.rt.apply_action(action)

    def get_observation(self, physics=None, s=None) -> collections.OrderedDict:
        s = s if s is not None else self.rt.snap()
        ents = [self.rt.idx.entity[n] for n in self.bodies]
        return collections.OrderedDict(
            observation=write_obs(s, ents, np.empty(self.obs_dim)),
            achieved_goal=self.encoding.achieved(s), desired_goal=self.desired.copy())

    def get_reward(self, physics=None, s=None) -> float:
        return 0.0 if self.rt.goal_holds(self.rt.state(s)) else -1.0

    def compute_reward(self, achieved, desired, info=None):
        return self.encoding.compute_reward(achieved, desired, info)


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


def task_classes(checked) -> dict[str, type]:
    """One named Task class per operator (`ReachSkill`) and per task (`InTowerOfThreeTask`)."""
    out: dict[str, type] = {}
    for name in checked.domain.operators:
        out[f"{name}Skill"] = type(f"{name}Skill", (SkillTask,), {
            "__init__": lambda self, random=None, _n=name: SkillTask.__init__(self, checked, _n, random=random),
            "__doc__": f"Skill task of operator {checked.domain.operators[name].signature()}."})
    for name in checked.domain.tasks:
        out[f"{name}Task"] = type(f"{name}Task", (EvalTask,), {
            "__init__": lambda self, random=None, _n=name: EvalTask.__init__(self, checked, _n, random=random),
            "__doc__": f"Evaluation task {name}."})
    return out


__all__ = ["SceneRuntime", "SkillTask", "frame_origin", "EvalTask", "SkillView", "SkillStart", "skill_starts", "task_classes",
           "environment", "effect_literals", "fluent_str", "episode_steps", "CONTROL_DT"]
