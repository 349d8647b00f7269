"""The monolithic baselines' environments, with what they read off the plans: landmarks, stages, episode lengths.

compilers/dmc/monolithic.py compiles the MDP and takes these as arguments (the compiler plans nothing):

- `plan_landmarks`: LR's landmarks, the distinct ground effect literals of the task's plan that do not hold in
  the plan's initial state (`released(grip)` and `not grasped(grip, a)` hold before anything is done, so nothing
  achieves them: counted, they would only add a constant).
- `curriculum_stages`: CB's three stages from the plan's prefixes. A goal formula is *placed* at the first plan
  state from which it holds to the end; the distinct placing steps m1 < ... < mk split the goal into groups.
  Stage 1: from the task's initial scene, the goal formulas placed by m1 (place the first cube); stage 2: from
  the plan's state m(k-1), where all but the last group are placed (realised with L⁻¹ from the literals a skill
  start there is given, as skill starts are derived: the next action's preconditions and the goals achieved),
  the whole goal (with the lower cube placed, stack the other); stage 3: the task itself. Identical consecutive
  stages are merged (a goal placed in one step leaves one stage). Each stage also lists its *waypoints*: the
  plan's states strictly inside its span, each where a planned operator starts (stage 1: after the first
  action, before the first group is placed; stage 2: after its start; stage 3: all but the initial and the
  final state), realised like skill starts, from which
  `start_curriculum=plan` starts part of the training episodes, and the time the plan gives the skills of its
  span (`span_steps`; stage 1: the operators before the first group is placed; stage 2: those from its start to
  the end; stage 3, the task: its own), which a CB run with `stage_episodes=plan` gives its episodes
  (blocks_goalframe_no_reach_retreat.sic: 100, 150, 250 steps; blocks.sic: 150, 150, 300). `task_stage` is the one stage of LR and BP.
- `monolithic_episode_steps`: a task's episode length for a monolithic policy, the time its plan gives the
  skills chained open loop: the sum of each planned operator's episode length (blocks.sic: 6 x 50 = 300 steps
  for InTowerOfTwo, 450 for InTowerOfThree and InPyramid, 600 for InTwoTower; without Reach 200, 300, 300, 400).
  `plan_episode_steps` lists them per operator (the baselines' trainer cycle is one skill's, their mean).

`MonolithicEnv` is the Gymnasium adapter of a `MonolithicTask`: its reward is the task's, its `is_success` the
stage goal under L at that step (the LR reward is no 0/-1 reward to read success off).
"""

from __future__ import annotations

import numpy as np

from compilers.dmc.monolithic import (
    MonolithicTask,
    RewardKind,
    SlotLayout,
    Stage,
    StageCurriculum,
)
from compilers.dmc.skillspec import SkillStart, effect_literals
from compilers.dmc.tasks import episode_steps
from sicdsl.checked import CheckedSpec
from sicdsl.errors import UnknownNameError
from sicdsl.language import formulas
from sicdsl.language.formulas import GroundLiteral
from sicdsl.language.nominal import nominal_facts
from sicdsl.planning.cache import cached_plan
from sicdsl.planning.starts import skill_starts
from sicdsl.runtime.env import Fluents, SicEnv


def _plan_states(checked: CheckedSpec, task_name: str) -> tuple[list[tuple[str, ...]], list[set]]:
    domain = checked.domain
    if task_name not in domain.tasks:
        from sicdsl.diagnostics import did_you_mean

        raise UnknownNameError(f"no task `{task_name}` in {checked.path}{did_you_mean(task_name, domain.tasks)}")
    task = domain.tasks[task_name]
    plan = list(cached_plan(domain, task_name))
    return plan, formulas.progress(domain, task, nominal_facts(domain, task), plan)


def plan_landmarks(checked: CheckedSpec, task_name: str) -> list[GroundLiteral]:
    """LR's landmarks of `task_name`: the distinct ground effect literals of its plan, in plan order, less those
    that hold in the plan's initial state (see the module docstring)."""
    plan, states = _plan_states(checked, task_name)
    out: list[GroundLiteral] = []
    for action in plan:
        op = checked.domain.operators[action[0]]
        for lit in effect_literals(op, formulas.binding_of(op, action)):
            if ((lit[0], lit[1]) in states[0]) != lit[2] and lit not in out:
                out.append(lit)
    return out


def plan_episode_steps(checked: CheckedSpec, task_name: str) -> list[int]:
    """The episode length of each planned operator of `task_name`'s plan, in plan order (empty: nothing to do)."""
    plan, _ = _plan_states(checked, task_name)
    return [episode_steps(checked, checked.domain.operators[a[0]]) for a in plan]


def monolithic_episode_steps(checked: CheckedSpec, task_name: str) -> int:
    """A monolithic policy's episode length on `task_name`: the sum of the planned operators' episode lengths."""
    return sum(plan_episode_steps(checked, task_name)) or episode_steps(checked)


def _start_at(checked: CheckedSpec, task_name: str, step: int, action: tuple[str, ...]) -> SkillStart:
    """The skill start of the plan's action `step` (its literals: what L⁻¹ realises there)."""
    for st in skill_starts(checked, action[0], [task_name]):
        if st.step == step and tuple(st.action) == tuple(action):
            return st
    raise AssertionError(f"no start of {action} at step {step} of {task_name}'s plan")  # skill_starts lists every plan step


def _waypoints(checked: CheckedSpec, task_name: str, plan: list[tuple[str, ...]], first: int,
               last: int) -> tuple[SkillStart, ...]:
    """The skill starts of the plan's states `first` .. `last`-1 (a stage's waypoints)."""
    return tuple(_start_at(checked, task_name, j, plan[j]) for j in range(first, last))


def curriculum_stages(checked: CheckedSpec, task_name: str) -> list[Stage]:
    """CB's stages of `task_name` from its plan's prefixes (see the module docstring)."""
    domain = checked.domain
    task = domain.tasks[task_name]
    plan, states = _plan_states(checked, task_name)
    objs = formulas.objects_by_type(task)
    n = len(states) - 1
    placed = []
    for f in task.goal:
        i = n
        while i > 0 and formulas.holds(f, states[i - 1], {}, objs):
            i -= 1
        placed.append(i)
    steps = sorted({p for p in placed if p > 0})
    whole = task_stage(checked, task_name)
    if len(steps) < 2:
        return [whole]
    first = tuple(j for j, p in enumerate(placed) if p <= steps[0])
    before_last = steps[-2]
    per_op = plan_episode_steps(checked, task_name)
    return [Stage("first goal", None, first, _waypoints(checked, task_name, plan, 1, steps[0]),
                  span_steps=sum(per_op[:steps[0]])),
            Stage("last goal", _start_at(checked, task_name, before_last, plan[before_last]), whole.goal,
                  _waypoints(checked, task_name, plan, before_last + 1, n), span_steps=sum(per_op[before_last:])),
            whole]


def task_stage(checked: CheckedSpec, task_name: str) -> Stage:
    """The one stage of a policy trained on the whole task (LR, BP): the task's initial scene, its whole goal,
    and as waypoints the states along its plan but the initial and the final one (what `start_curriculum=plan`
    starts from)."""
    plan, _ = _plan_states(checked, task_name)
    goal = tuple(range(len(checked.domain.tasks[task_name].goal)))
    return Stage("whole task", None, goal, _waypoints(checked, task_name, plan, 1, len(plan)))


class MonolithicEnv(SicEnv):
    """A monolithic task as a goal-conditioned Gymnasium env: reward the task's, success its stage goal under L."""

    task: MonolithicTask

    @property
    def object_input(self) -> dict | None:
        """How the input is made of object slots where the layout's rule reads them with shared networks
        (`SlotLayout.object_input`; the trainer builds its networks by it), else None."""
        return self.task.layout.object_input

    @property
    def next_episode_length(self) -> int:
        """The length of the next episode, its stage's (`episode_length`, the longest, is the task's): the trainer
        plays that many steps."""
        return self.task.next_episode_steps

    def step(self, action):
        obs, reward, terminated, _, info = super().step(action)
        return obs, reward, terminated, self._t >= self.task.current_episode_steps, info

    def _observe(self):
        task = self.task
        s = task.snapshot()
        obs = task.get_observation(s=s)
        reward = float(task.compute_reward(obs["achieved_goal"], obs["desired_goal"]))
        info = {"is_success": task.success(s)}
        if self.fluents_in_info:
            info["fluents"] = Fluents(task.rt.labeller, s)
        return obs, reward, info


def make_monolithic_env(checked: CheckedSpec, task_name: str, layout: SlotLayout, reward: RewardKind,
                        seed: int | None = None, landmarks: list[GroundLiteral] | None = None,
                        stages: list[Stage] | None = None, curriculum: StageCurriculum | None = None,
                        shuffle_slots: bool = False, episode_length: int | None = None,
                        fluents_in_info: bool = False, waypoint_fraction: float = 0.0,
                        waypoint_horizons: list[int] | tuple[int, ...] = ()) -> MonolithicEnv:
    """A monolithic policy's env on `task_name`: episode length `monolithic_episode_steps` unless given;
    `waypoint_fraction` of its episodes from the stage's waypoints (`MonolithicTask`)."""
    T = episode_length or monolithic_episode_steps(checked, task_name)
    plan_states = _plan_states(checked, task_name)[1] if landmarks else ()
    task = MonolithicTask(checked, task_name, layout, reward, T, landmarks=landmarks or (), stages=stages,
                          curriculum=curriculum, shuffle_slots=shuffle_slots, random=np.random.RandomState(seed),
                          waypoint_fraction=waypoint_fraction, waypoint_horizons=waypoint_horizons,
                          plan_states=plan_states)
    return MonolithicEnv(task, fluents_in_info=fluents_in_info)


__all__ = [
    "MonolithicEnv",
    "curriculum_stages",
    "make_monolithic_env",
    "monolithic_episode_steps",
    "plan_episode_steps",
    "plan_landmarks",
    "task_stage",
]
