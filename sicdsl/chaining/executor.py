"""Chaining skills along a plan, with monitoring and re-planning.

An episode: label s0, plan from L(s0) plus the task's facts with Fast
Downward, then run each ground action's skill (bound to the action's
objects) for at most its budget T, stopping early once its effects hold.
An effect counts only after the scene has settled and the effects have held
for the settle window. Open loop (the paper's SIC) fails the episode at the
first skill whose effects do not hold. Closed loop labels the state after
every skill; when the rest of the plan no longer applies to what is observed
(an effect missing, an earlier goal undone) it re-plans from the observed
state, within a bounded number of re-plans and a total step budget, and logs
each re-plan with its reason. A skill that failed twice from one observed
symbolic state is not tried a third time from it: the executor re-plans for the
shortest plan that starts with another action (e.g. a recovery operator that
changes the scene), and ends the episode only when there is none.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field
from typing import Callable, Literal, Protocol

import numpy as np

from compilers.dmc.encoding import GoalEncoding
from compilers.dmc.tasks import (
    BareSceneTask,
    EvalTask,
    SceneRuntime,
    SceneTask,
    SkillView,
    effect_literals,
    episode_steps,
    frame_origin,
)
from sicdsl.checked import CheckedSpec
from sicdsl.language import formulas
from sicdsl.language.formatter import format_formula
from sicdsl.language.formulas import action_str
from sicdsl.planning import PlanningError, plan_task

REPLANS_PER_BODY = 3  # default re-plan budget per body of the task: every body adds subgoals that can fail


class Skill(Protocol):
    def act(self, obs: dict) -> np.ndarray: ...


@dataclass
class SkillOutcome:
    action: list[str]
    success: bool
    steps: int
    missing: list[str] = field(default_factory=list)


@dataclass
class EpisodeResult:
    task: str
    seed: int
    success: bool
    plan: list[list[str]]
    outcomes: list[SkillOutcome]
    replans: list[dict]
    failure: str | None
    env_steps: int
    completed_subtasks: int

    def to_json(self) -> dict:
        return asdict(self)


StopRule = Literal["goal", "effects"]


def hold_window(checked: CheckedSpec, hold_steps: int | None = None, settle_window: int | None = None) -> int:
    """How many steps a skill keeps control with its effects holding: `hold_steps`, else the settle window."""
    if hold_steps is not None:
        return hold_steps
    return settle_window if settle_window is not None else int(checked.setting("settle_steps", 10))


class SkillRunner:
    """Runs ground actions' skills on one scene, judging effects after the settle window.

    A skill stops early at its `stop` rule: "goal" (default) once it reaches the goal it was asked for, within
    the tolerance its training reward used, which is never looser than its effects; "effects" as soon as
    its effect fluents hold. The stricter rule hands the next skill states like those it was trained from
    (a skill stopped at the edge of its effect's threshold leaves the next one a state at the edge of its
    initial set). After that the skill keeps control until its effects have held over `hold_steps`
    consecutive steps of its own actions (default: the settle window), so that it can finish the motion it
    is in (let go, move clear), then the runner holds still, lets the scene settle and requires the effects
    over the settle window; `hold_steps=1` hands over at once. Success is judged by the effect fluents after
    settling, also when the budget runs out. Every step goes through the scene Task's hooks, as in training.
    """

    def __init__(self, checked: CheckedSpec, scene: SceneTask | SceneRuntime, settle_window: int | None = None,
                 frame_hook: Callable[[object], None] | None = None, stop: StopRule = "goal", hold_steps: int | None = None,
                 start_hook: Callable[[tuple[str, ...]], None] | None = None):
        # every step goes through a Task's hooks, as in training: a bare scene gets the base Task around it
        self.task = scene if isinstance(scene, SceneTask) else BareSceneTask(scene)
        self.checked, self.domain, self.rt = checked, checked.domain, self.task.rt
        self.start_hook = start_hook  # called with the ground action before its skill acts (hand-off recording)
        self.stop = stop
        self.settle_window = settle_window if settle_window is not None else int(checked.setting("settle_steps", 10))
        self.hold_steps = hold_window(checked, hold_steps, self.settle_window)
        self.frame_hook = frame_hook
        self.views = {name: SkillView(op) for name, op in self.domain.operators.items()}
        self.env_steps = 0

    def _step(self, action: np.ndarray) -> None:
        self.task.step(action)
        self.env_steps += 1
        if self.frame_hook is not None:
            self.frame_hook(self.rt.physics)

    def missing(self, lits: list[formulas.GroundLiteral], s=None) -> list[formulas.GroundLiteral]:
        """The literals of `lits` that do not hold now (in snapshot `s` when given)."""
        return formulas.unmet(lits, self.rt.state(s))

    def settle(self, grip_cmd: float) -> None:
        hold = np.array([0.0, 0.0, 0.0, grip_cmd])
        for _ in range(3 * self.settle_window):
            self._step(hold)
            if np.abs(self.rt.physics.data.ptr.qvel).max() < 0.05:
                break

    def settled_hold(self, lits: list[formulas.GroundLiteral], grip_cmd: float) -> list[formulas.GroundLiteral]:
        """Hold still until the scene settles, then require `lits` over the settle window; returns what failed."""
        self.settle(grip_cmd)
        hold = np.array([0.0, 0.0, 0.0, grip_cmd])
        for _ in range(self.settle_window):
            self._step(hold)
            missing = self.missing(lits)
            if missing:
                return missing
        return []

    def run_skill(self, action: tuple[str, ...], policy: Skill, max_steps: int | None = None) -> SkillOutcome:
        """Run `action`'s skill for at most its budget T, stopping once its effects hold after settling."""
        op = self.domain.operators[action[0]]
        binding = formulas.binding_of(op, action)
        lits = effect_literals(op, binding)
        view = self.views[op.name]
        enc = GoalEncoding(self.domain, lits, self.rt.idx, origin=frame_origin(op, binding))
        # the caller may have set the scene's state: read it afresh; after that, the snapshot each step takes
        # serves the goal test, the effects and the next observation
        self.task.state_changed()
        s = self.task.snapshot()
        desired = enc.nominal_desired(s)
        budget = episode_steps(self.checked, op)
        if max_steps is not None:
            budget = min(budget, max_steps)
        if self.start_hook is not None:
            self.start_hook(tuple(action))
        grip_cmd, steps, missing, held = 1.0, 0, lits, 0
        while steps < budget:
            obs = {"observation": view.observation(self.rt, binding, s), "achieved_goal": enc.achieved(s), "desired_goal": desired}
            a = np.asarray(policy.act(obs), dtype=np.float64)
            grip_cmd = float(np.clip(a[3], -1, 1))
            self._step(a)
            steps += 1
            s = self.task.snapshot()
            if not held and self.stop == "goal" and not bool(enc.success(enc.achieved(s), desired)):
                continue
            missing = self.missing(lits, s)
            held = held + 1 if not missing else 0
            if held and held >= self.hold_steps:
                missing = self.settled_hold(lits, grip_cmd)
                if not missing:
                    return SkillOutcome(list(action), True, steps)
                held, s = 0, self.rt.snap()
        # out of budget, short of its goal or of the hold window: the effects may still hold
        missing = self.missing(lits, s)
        if not missing:
            missing = self.settled_hold(lits, grip_cmd)
            if not missing:
                return SkillOutcome(list(action), True, steps)
        return SkillOutcome(list(action), False, steps, [formulas.literal_str(m) for m in missing])


def _drops_steps_only(new: list, rest: list) -> bool:
    """Whether plan `new` is `rest` with some of its steps left out (in the same order)."""
    it = iter(tuple(x) for x in rest)
    return len(new) < len(rest) and all(tuple(x) in it for x in new)


class Executor:
    """Runs one task with a skill per operator."""

    def __init__(self, checked: CheckedSpec, task_name: str, skills: dict[str, Skill], mode: Literal["open", "closed"] = "closed",
                 max_replans: int | None = None, step_budget: int | None = None, settle_window: int | None = None,
                 frame_hook: Callable[[object], None] | None = None, log: Callable[[str], None] | None = None,
                 stop_on_repeat: bool = True, stop: StopRule = "goal", hold_steps: int | None = None,
                 start_hook: Callable[[tuple[str, ...]], None] | None = None):
        self.checked = checked
        self.domain = checked.domain
        # a skill that failed twice from one symbolic state is not run from it again (another plan, or the end)
        self.stop_on_repeat = stop_on_repeat
        self.task = EvalTask(checked, task_name)
        self.rt = self.task.rt
        self.skills = skills
        self.mode = mode
        n_bodies = len(self.task.bodies)
        # both budgets grow with the task: every body adds subgoals, and so places where a skill can fail
        self.max_replans = max_replans if max_replans is not None else REPLANS_PER_BODY * n_bodies
        self.runner = SkillRunner(checked, self.task, settle_window, frame_hook, stop=stop, hold_steps=hold_steps,
                                  start_hook=start_hook)
        self.step_budget = step_budget or 3 * episode_steps(checked) * 3 * n_bodies
        self.log = log or (lambda s: None)
        self._plans: dict[frozenset, list[tuple[str, ...]] | PlanningError] = {}

    @property
    def env_steps(self) -> int:
        return self.runner.env_steps

    def use_skills(self, skills: dict[str, Skill]) -> None:
        """Chain another skill set from the next episode on: the scene and the memo of plans stay (they do not
        depend on the skills), so evaluating several seeds' sets compiles one scene and plans each state once."""
        self.skills = skills

    def run_skill(self, action: tuple[str, ...]) -> SkillOutcome:
        return self.runner.run_skill(action, self.skills[action[0]], max_steps=self.step_budget - self.env_steps)

    # ---- plans -----------------------------------------------------------------
    def _plan(self, state: set[formulas.Fact]) -> list[tuple[str, ...]]:
        """Fast Downward's plan from `state`, memoised: the planner is deterministic, episodes of one task mostly
        start from the same symbolic state, and each call costs ~0.3 s of driver and translator start-up."""
        key = frozenset(state)
        if key not in self._plans:
            try:
                self._plans[key] = plan_task(self.domain, self.task.rt.task.name, init=state).plan
            except PlanningError as e:
                self._plans[key] = e
        got = self._plans[key]
        if isinstance(got, PlanningError):
            raise got
        return list(got)

    def _applicable(self, state: set[formulas.Fact]) -> list[tuple[str, ...]]:
        """Every ground action applicable in `state`."""
        objs = self.rt.objs
        return [a for op in self.domain.operators.values() for a in formulas.ground_actions(op, objs)
                if formulas.applicable(op, formulas.binding_of(op, a), state, objs)]

    def _plan_avoiding(self, state: set[formulas.Fact], banned: set[tuple[str, ...]]) -> list[tuple[str, ...]]:
        """The planner's plan from `state`, or, if it starts with a `banned` action (one that failed twice from
        this state), the shortest plan that starts with another applicable action; PlanningError if none."""
        plan = self._plan(state)
        if not plan or tuple(plan[0]) not in banned:
            return plan
        best = None
        for b in self._applicable(state):
            if b in banned:
                continue
            op = self.domain.operators[b[0]]
            try:
                rest = self._plan(formulas.apply(op, formulas.binding_of(op, b), state, self.rt.objs))
            except PlanningError:
                continue
            if best is None or 1 + len(rest) < len(best):
                best = [b, *rest]
        if best is None:
            raise PlanningError("every plan starts with an action that failed twice from this state")
        return best

    def _still_valid(self, plan: list[tuple[str, ...]], state: set[formulas.Fact]) -> str | None:
        """None if `plan` applies from `state` and reaches the goal; else why not."""
        objs = self.rt.objs
        s = set(state)
        for a in plan:
            op = self.domain.operators[a[0]]
            b = formulas.binding_of(op, a)
            if not formulas.applicable(op, b, s, objs):
                return f"{action_str(a)} no longer applies"
            s = formulas.apply(op, b, s, objs)
        if not self.rt.goal_holds(s):
            return "the rest of the plan no longer reaches the goal"
        return None

    def run(self, seed: int) -> EpisodeResult:
        self.task.reseed(seed)
        self.task.initialize_episode()
        self.runner.env_steps = 0
        if self.runner.frame_hook is not None:
            self.runner.frame_hook(self.rt.physics)
        state = self.rt.state()
        outcomes: list[SkillOutcome] = []
        replans: list[dict] = []
        failure = None
        try:
            plan = self._plan(state)
        except PlanningError as e:
            return EpisodeResult(self.rt.task.name, seed, False, [], [], [], f"no plan from the initial state: {e}", 0, 0)
        first_plan = [list(a) for a in plan]
        self.log("plan: " + ", ".join(map(action_str, plan)))
        completed = 0
        goal_settled = False
        goal_facts = self._goal_facts()
        failed_from: set = set()
        banned: dict[frozenset, set[tuple[str, ...]]] = {}  # symbolic state -> actions that failed twice from it
        achieved_goals: set[formulas.Fact] = goal_facts & state  # goals that hold: undoing one is a reason to re-plan
        i = 0
        while i < len(plan):
            a = plan[i]
            out = self.run_skill(a)
            outcomes.append(out)
            self.log(f"  {action_str(a)}: {'ok' if out.success else 'FAILED, missing ' + ', '.join(out.missing)} "
                     f"in {out.steps} steps")
            completed += out.success
            if self.env_steps >= self.step_budget:
                failure = "step budget exhausted"
                break
            fallen = self.rt.off_table()
            if fallen:  # no skill can bring it back: name the cause instead of trying on
                failure = f"{', '.join(fallen)} fell off the table during {action_str(a)}"
                break
            stranded = self._stranded()
            if stranded:  # the gripper cannot reach it any more, and the goal still needs it moved
                failure = f"{', '.join(stranded)} left the gripper's workspace during {action_str(a)}"
                break
            if self.mode == "open":
                if not out.success:
                    failure = f"skill {action_str(a)} did not achieve {', '.join(out.missing)}"
                    break
                i += 1
                continue
            # closed loop: compare what is observed with what the plan expects
            state = self.rt.state()
            if out.success:  # its goal effects held after settling, whatever the state is now
                b = formulas.binding_of(self.domain.operators[a[0]], a)
                achieved_goals |= {(p, x) for p, x, pos in effect_literals(self.domain.operators[a[0]], b)
                                   if pos and (p, x) in goal_facts}
            undone = sorted(achieved_goals - state)
            achieved_goals |= goal_facts & state
            why, kind = None, "invalid"
            if not out.success:
                why, kind = f"{action_str(a)} missed {', '.join(out.missing)}", "missed"
            elif undone:
                why, kind = "goal undone: " + ", ".join(formulas.fact_str(f) for f in undone), "undone"
            rest = plan[i + 1:]
            invalid = self._still_valid(rest, state)
            if not rest and self.rt.goal_holds(state):
                # the plan is done and the goal holds now: judge it after settling, re-plan if it does not last
                missing = self._goal_missing_after_settle()
                if not missing:
                    goal_settled = True
                    break
                state = self.rt.state()
                why, invalid, kind = "task goal not held after settling: " + ", ".join(missing), None, "not held"
            elif why is None and invalid is None:
                i += 1
                continue
            if len(replans) >= self.max_replans:
                failure = f"re-plan budget ({self.max_replans}) exhausted; last reason: {why or invalid}"
                break
            twice = None
            if not out.success and self.stop_on_repeat:
                key = (tuple(a), frozenset(state))
                if key in failed_from:  # the same skill from the same symbolic state: it would fail again
                    banned.setdefault(key[1], set()).add(key[0])
                    twice = f"skill {action_str(a)} did not achieve {', '.join(out.missing)}, twice from the same observed state"
                    why = twice
                failed_from.add(key)
            try:
                plan = self._plan_avoiding(state, banned.get(frozenset(state), set()))
            except PlanningError:
                if twice is not None:
                    failure = f"{twice}, and no plan starts otherwise"
                    break
                observed = sorted(formulas.fact_str((p, x)) for p, x in state
                                  if p in self.domain.predicates and not self.domain.predicates[p].symbolic)
                failure = (f"no plan from the observed state after {action_str(a)}"
                           f" ({why or invalid}); observed: {', '.join(observed)}")
                break
            if kind == "invalid" and _drops_steps_only(plan, rest):
                kind = "dropped"  # e.g. a Retreat the skill before made unneeded: the plan goes on as it was
            replans.append({"after": list(a), "reason": why or invalid, "kind": kind, "env_steps": self.env_steps,
                            "new_plan": [list(x) for x in plan]})
            self.log(f"  re-plan ({why or invalid}): " + ", ".join(map(action_str, plan)))
            achieved_goals = goal_facts & state  # the new plan starts from what is observed
            i = 0
        success = False
        if failure is None:
            missing = [] if goal_settled else self._goal_missing_after_settle()
            success = not missing
            if missing:
                failure = "task goal not held after settling: " + ", ".join(missing)
        completed = len(first_plan) if success else min(completed, len(first_plan))
        return EpisodeResult(self.rt.task.name, seed, success, first_plan, outcomes, replans, failure, self.env_steps, completed)

    def _stranded(self) -> list[str]:
        """The bodies outside the gripper's workspace that a goal fact which does not hold now names: the task
        needs them moved, and no skill can reach them."""
        far = self.rt.out_of_reach()
        if not far:
            return []
        unmet = self._goal_facts() - self.rt.state()
        needed = {x for _, args in unmet for x in args}
        return [n for n in far if n in needed]

    def _goal_facts(self) -> set[formulas.Fact]:
        lits = [lit for f in self.rt.task.goal for lit in formulas.needed_literals(f, set(), {}, self.rt.objs, self.domain)]
        return {(p, a) for p, a, _ in lits}

    def _goal_missing_after_settle(self) -> list[str]:
        r = self.runner
        r.settle(1.0)
        hold = np.array([0.0, 0.0, 0.0, 1.0])
        for _ in range(r.settle_window):
            r._step(hold)
            state = self.rt.state()
            if not self.rt.goal_holds(state):
                return [format_formula(f) for f in self.rt.task.goal if not formulas.holds(f, state, {}, self.rt.objs)]
        return []


def summarize(results: list[EpisodeResult]) -> dict:
    """Success rate, progressive completion per plan position, re-plans, failure census, steps."""
    n = len(results)
    longest = max((len(r.plan) for r in results), default=0)
    # a successful episode completed every subtask, also where its plan was shorter (a cube started in its goal)
    progressive = [sum(r.success or r.completed_subtasks > k for r in results) / max(1, n) for k in range(longest)]
    census = Counter(_reason_kind(r.failure) for r in results if r.failure)
    fluent_census = Counter(m for r in results for o in r.outcomes if not o.success for m in o.missing)
    skill_census = Counter(o.action[0] for r in results for o in r.outcomes if not o.success)
    return {
        "episodes": n, "success_rate": sum(r.success for r in results) / max(1, n),
        "progressive_completion": progressive,
        "replans_per_episode": sum(len(r.replans) for r in results) / max(1, n),
        "failure_census": dict(census), "failed_fluents": dict(fluent_census), "failed_skills": dict(skill_census),
        "env_steps_per_episode": sum(r.env_steps for r in results) / max(1, n),
    }


def _reason_kind(reason: str) -> str:
    for key in ("fell off the table", "left the gripper's workspace", "did not achieve", "no plan from the observed state", "re-plan budget", "step budget",
                "task goal not held", "no plan from the initial state"):
        if key in reason:
            return key
    return reason
