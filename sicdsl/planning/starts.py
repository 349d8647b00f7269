"""A skill's initial set, read off the plans of its training tasks.

Section IV of the paper: the skill of operator O starts where O is applied along the plans of its training
tasks (or, with `train_from: preconditions`, wherever O is applicable along them), with the literals its
preconditions need there and the goal literals already achieved. The compiled skill task (compilers/dmc) gets
these starts as an argument and realises them with L⁻¹.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from compilers.dmc.skillspec import SkillStart, related_objects
from sicdsl.errors import SicError
from sicdsl.language import formulas
from sicdsl.language.nominal import nominal_facts
from sicdsl.planning.cache import cached_plan

if TYPE_CHECKING:
    from sicdsl.checked import CheckedSpec


class NoStartsError(SicError):
    """An operator has no initial state along its training tasks' plans."""


def skill_starts(checked: CheckedSpec, op_name: str, tasks: list[str] | None = None) -> list[SkillStart]:
    """States where `op_name` is applied along the plans of its training tasks (or of `tasks`), with the
    literals to realise; with `train_from: preconditions`, every state along them where it is applicable."""
    domain = checked.domain
    op = domain.operators[op_name]
    tasks = tasks or domain.training_tasks_of(op_name)
    if not tasks:
        raise NoStartsError(f"operator `{op_name}` has no training task: mark a task `training` or add `train_on:` to it")
    from_pre = op.train_from == "preconditions"
    starts = []
    for task_name in tasks:
        task = domain.tasks[task_name]
        plan = cached_plan(domain, task_name)
        states = formulas.progress(domain, task, nominal_facts(domain, task), plan)
        objs = formulas.objects_by_type(task)
        if from_pre:  # every state along the plan, every binding under which the operator is applicable there
            actions = [(i, a) for i in range(len(states)) for a in formulas.ground_actions(op, objs)
                       if formulas.applicable(op, formulas.binding_of(op, a), states[i], objs)]
        else:
            actions = [(i, a) for i, a in enumerate(plan) if a[0] == op_name]
        for i, action in actions:
            binding = formulas.binding_of(op, action)
            lits: list[formulas.GroundLiteral] = []
            for f in op.pre:
                lits += formulas.needed_literals(f, states[i], binding, objs, domain)
            lits += formulas.goal_literals(task, domain, states[i])
            starts.append(SkillStart(task_name, i, action, binding, frozenset(states[i]), list(dict.fromkeys(lits))))
    if not starts:
        if from_pre:
            raise NoStartsError(f"operator `{op_name}` is applicable in no state along the plans of its training tasks "
                                f"({', '.join(tasks)}), so it has no initial states")
        raise NoStartsError(f"operator `{op_name}` never appears in the plans of its training tasks ({', '.join(tasks)}), "
                            "so it has no initial states; a recovery operator that no plan uses can train from the states "
                            "where its preconditions hold (`train_from: preconditions`)")
    return starts


def unfilled_context_slots(checked: CheckedSpec, op_name: str, starts: list[SkillStart]) -> list[str]:
    """Context slots (`name[k]`, 1-based) that no start of `starts` fills: the skill sees zeros there in every
    training episode, so it cannot learn what they hold where an evaluation task fills them."""
    domain = checked.domain
    op = domain.operators[op_name]
    out = []
    for slot in op.context:
        most = 0
        for st in starts:
            task = domain.tasks[st.task]
            if slot.form in ("related", "mean"):  # what the skill's view fills the slot with: the task's facts
                n = len(related_objects(slot, st.binding, {(a.pred, tuple(a.args)) for a in task.facts}))
            else:
                bound = {st.binding[p.name] for p in op.params if p.type != "gripper"}
                n = sum(1 for o in formulas.objects_by_type(task).get(slot.type, []) if o not in bound)
            most = max(most, n)
        out += [f"{slot.name}[{k}]" for k in range(most + 1, slot.max + 1)]
    return out


__all__ = ["NoStartsError", "SkillStart", "skill_starts", "unfilled_context_slots"]
