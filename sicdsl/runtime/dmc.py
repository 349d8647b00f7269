"""dm-control tasks and environments of a spec, with their starts read off the training plans.

The compiled task classes (compilers/dmc/tasks.py) take a skill's starts as an argument; this layer reads
them off the plans (sicdsl/planning) and names a Task class per operator and per task, as dm-control's
suites name theirs:

    from sicdsl.runtime.dmc import make_dm_env
    env = make_dm_env("specs/blocks.sic", skill="LiftUp", seed=0)   # a dm_env.Environment
    ts = env.reset(); ts = env.step(np.zeros(4))

`make_dm_env` returns `dm_control.rl.control.Environment` objects whose steps run the same physics step as
the Gymnasium adapter (sicdsl/runtime/env.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from dm_control.rl import control

from compilers.dmc.curriculum import CurriculumChecks, ReverseCurriculum
from compilers.dmc.handoff import HandoffState
from compilers.dmc.tasks import EvalTask, SceneRuntime, SkillTask, environment
from sicdsl.checked import CheckedSpec
from sicdsl.diagnostics import did_you_mean
from sicdsl.errors import InvalidArgumentError, UnknownNameError
from sicdsl.planning.starts import skill_starts


def skill_task(checked: CheckedSpec, op_name: str, random: np.random.RandomState | int | None = None,
               handoff: list[HandoffState] | None = None, handoff_fraction: float = 0.5,
               tasks: list[str] | None = None, runtimes: dict[str, SceneRuntime] | None = None,
               curriculum: ReverseCurriculum | CurriculumChecks | None = None) -> SkillTask:
    """The skill task of operator `op_name`, its starts read off its training tasks' plans (or those of `tasks`,
    to measure how it generalises to them); with `curriculum`, part of its starts come from that reverse start
    curriculum (compilers/dmc/curriculum.py)."""
    return SkillTask(checked, op_name, skill_starts(checked, op_name, tasks), random=random, runtimes=runtimes,
                     handoff=handoff, handoff_fraction=handoff_fraction, curriculum=curriculum)


def task_classes(checked: CheckedSpec) -> dict[str, type]:
    """One named Task class per operator (`ReachSkill`) and per task (`InTowerOfThreeTask`), each built with
    `Cls(random=...)`."""
    out: dict[str, type] = {}
    for name, op in checked.domain.operators.items():
        def init_skill(self, random=None, _n=name):
            SkillTask.__init__(self, checked, _n, skill_starts(checked, _n), random=random)

        out[f"{name}Skill"] = type(f"{name}Skill", (SkillTask,), {
            "__init__": init_skill, "__doc__": f"Skill task of operator {op.signature()}."})
    for name in checked.domain.tasks:
        def init_task(self, random=None, _n=name):
            EvalTask.__init__(self, checked, _n, random=random)

        out[f"{name}Task"] = type(f"{name}Task", (EvalTask,), {"__init__": init_task, "__doc__": f"Evaluation task {name}."})
    return out


def make_dm_env(spec: str | Path | CheckedSpec, skill: str | None = None, task: str | None = None,
                seed: int | None = None, time_limit_steps: int | None = None) -> control.Environment:
    """A `dm_control.rl.control.Environment` for operator `skill` or for `task` of `spec`.

    Observations are ordered dicts (`observation`, `achieved_goal`, `desired_goal`); the reward is the goal
    encoding's (0 on success, -1 otherwise); an episode lasts the skill's or task's episode length unless
    `time_limit_steps` says otherwise.
    """
    from sicdsl.language.checker import check_spec

    if (skill is None) == (task is None):
        raise InvalidArgumentError("give exactly one of skill= or task=")
    checked = spec if isinstance(spec, CheckedSpec) else check_spec(spec)
    rs = np.random.RandomState(seed)
    if skill is not None:
        if skill not in checked.domain.operators:
            raise UnknownNameError(f"no operator `{skill}` in {checked.path}{did_you_mean(skill, checked.domain.operators)}")
        t: SkillTask | EvalTask = skill_task(checked, skill, random=rs)
    else:
        if task not in checked.domain.tasks:
            raise UnknownNameError(f"no task `{task}` in {checked.path}{did_you_mean(task, checked.domain.tasks)}")
        t = EvalTask(checked, task, random=rs)
    return environment(t, time_limit_steps or t.episode_steps)


__all__ = ["make_dm_env", "skill_task", "task_classes"]
