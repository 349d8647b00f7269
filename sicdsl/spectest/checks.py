"""Running the checks of spec tests: plans, groundings, sampling, composability, skills.

Each check returns a `CheckResult` whose message says what was measured and,
on failure, which literal failed and how often.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sicdsl import ir
from sicdsl.checked import CheckedSpec
from sicdsl.language import formulas, groundings
from sicdsl.language.nominal import SceneBounds, literal_guaranteed, nominal_facts


@dataclass
class CheckResult:
    passed: bool
    message: str
    span: ir.Span
    skipped: bool = False
    details: dict = field(default_factory=dict)


def _act(a: ir.Atom) -> tuple[str, ...]:
    return (a.pred,) + tuple(a.args)


class Context:
    """Shared state of one spec's test run: the checked spec, scene runtimes, skills."""

    def __init__(self, checked: CheckedSpec, skills_dir=None, seed: int = 0):
        self.checked = checked
        self.domain = checked.domain
        self.skills_dir = skills_dir
        self.seed = seed
        self._runtimes: dict = {}
        self._skills = None
        self._plans: dict = {}

    def runtime(self, task: str):
        from compilers.dmc.tasks import SceneRuntime

        if task not in self._runtimes:
            self._runtimes[task] = SceneRuntime(self.checked, task)
        return self._runtimes[task]

    def plan(self, task: str, optimal: bool = False):
        from sicdsl.planning import PlanningError, plan_task

        key = (task, optimal)
        if key not in self._plans:
            try:
                self._plans[key] = plan_task(self.domain, task, mode="optimal" if optimal else "satisficing").plan
            except PlanningError as e:
                if "has no plan" not in str(e):
                    raise
                raise PlanningError(str(e) + why_no_plan(self.domain, task)) from None
        return self._plans[key]

    def trained_skills(self):
        """{op: Policy} from --skills, the spec's shipped skills (default seed) or, where none are named after the
        spec, the shipped skills found by their hash; None if there are none."""
        if self._skills is None:
            from sicdsl.learning.skillset import (PACKAGE_SKILLS, SkillSetError, default_seed_dir, find_skill_sets,
                                                  load_skill_set, load_skills)

            try:
                named = PACKAGE_SKILLS / Path(self.checked.path).stem
                if not self.skills_dir and not named.is_dir():
                    self._skills = load_skills(next(iter(find_skill_sets(self.checked).values())), self.checked)
                    return self._skills
                root = Path(self.skills_dir) if self.skills_dir else named
                if not root.is_dir():
                    raise SkillSetError(f"skills directory {root} does not exist")
                d = default_seed_dir(root) if any(p.name.startswith("seed") for p in root.iterdir()) else root
                self._skills = load_skill_set(d, self.checked)
            except SkillSetError as e:
                self._skills = e
        return None if isinstance(self._skills, Exception) else self._skills

    def skills_error(self) -> str:
        self.trained_skills()
        return str(self._skills) if isinstance(self._skills, Exception) else ""


# ---- plan --------------------------------------------------------------------

def check_plan(ctx: Context, c: ir.PlanCheck) -> CheckResult:
    from sicdsl.planning import PlanningError

    try:
        plan = ctx.plan(c.task, optimal=c.optimal or c.length is not None)
    except PlanningError as e:
        if c.none:
            return CheckResult(True, f"{c.task} has no plan, as expected", c.span)
        return CheckResult(False, str(e), c.span)
    text = ", ".join(formulas.action_str(a) for a in plan)
    if c.none:
        return CheckResult(False, f"{c.task} was expected to have no plan, but has one of {len(plan)} actions: {text}", c.span)
    if c.length is not None and len(plan) != c.length:
        return CheckResult(False, f"the optimal plan of {c.task} has {len(plan)} actions, expected {c.length}: {text}", c.span)
    want = [_act(a) for a in c.starts]
    if want and [tuple(a) for a in plan[: len(want)]] != want:
        return CheckResult(False, f"the plan of {c.task} starts with {', '.join(formulas.action_str(a) for a in plan[:len(want)])}, "
                                  f"expected {', '.join(formulas.action_str(a) for a in want)}", c.span)
    for a in c.contains:
        if _act(a) not in [tuple(x) for x in plan]:
            return CheckResult(False, f"the plan of {c.task} does not contain {formulas.action_str(_act(a))}: {text}", c.span)
    return CheckResult(True, f"{c.task}: {len(plan)} actions", c.span)


def _relaxed(f, reached: set, env: dict, objs: dict, positive: bool = True) -> bool:
    """Can `f` (or its negation) become true when no fact is ever deleted? Negated atoms always can."""
    if isinstance(f, ir.Atom):
        return not positive or (f.pred, tuple(env.get(a, a) for a in f.args)) in reached
    if isinstance(f, ir.FNot):
        return _relaxed(f.operand, reached, env, objs, not positive)
    if isinstance(f, (ir.FAnd, ir.FOr, ir.FImplies)):
        left_pos = positive if not isinstance(f, ir.FImplies) else not positive
        left, right = _relaxed(f.left, reached, env, objs, left_pos), _relaxed(f.right, reached, env, objs, positive)
        both = isinstance(f, ir.FAnd) == positive  # and / not-or / not-implies need both sides
        return (left and right) if both else (left or right)
    if isinstance(f, ir.FQuant):
        vals = [_relaxed(f.body, reached, {**env, f.var: o}, objs, positive) for o in objs.get(f.type, [])]
        return all(vals) if (f.quant == "forall") == positive else any(vals)
    raise AssertionError(f)


def why_no_plan(domain: ir.Domain, task_name: str) -> str:
    """The preconditions that can never hold in `task_name` (delete-relaxed reachability from its nominal state)."""
    t = domain.tasks[task_name]
    objs = formulas.objects_by_type(t)
    reached = set(nominal_facts(domain, t))
    ground = [(op, formulas.binding_of(op, a), a) for op in domain.operators.values() for a in formulas.ground_actions(op, objs)]
    grew = True
    while grew:
        grew = False
        for op, b, _ in ground:
            if all(_relaxed(f, reached, b, objs) for f in op.pre):
                new = {(p, x) for p, x, pos in formulas.ground_outcome(op, b, objs) if pos} - reached
                reached |= new
                grew = grew or bool(new)
    added = {lit.atom.pred for op in domain.operators.values() for lit in op.outcome() if lit.positive}
    never, blocked = [], []
    for op, b, act in ground:
        for f in op.pre:
            if _relaxed(f, reached, b, objs):
                continue
            if isinstance(f, ir.Atom) and f.pred not in added:
                lit = formulas.fact_str((f.pred, tuple(b.get(a, a) for a in f.args)))
                never.append(f"`{lit}` (needed by {formulas.action_str(act)}) never holds: it is false in the initial state "
                             "and no operator makes it true")
            else:
                blocked.append(f"{formulas.action_str(act)} can never apply: its precondition `{_fmt(f)}` is never reached")
    found = list(dict.fromkeys(never or blocked))
    if not found:
        return ""
    return "; " + found[0] + (f" (and {len(found) - 1} more)" if len(found) > 1 else "")


# ---- grounding -------------------------------------------------------------------

def configured_snapshot(ctx: Context, block: ir.SceneBlock):
    """A Snapshot of the written configuration: positions, goals, opening, and exactly the declared contacts."""
    from compilers.dmc.state import Snapshot

    rt = ctx.runtime(block.task)
    idx = rt.idx
    n_entities = len(idx.names)
    pos = np.zeros((n_entities, 3))
    for k in range(n_entities):  # unplaced objects are parked far from everything
        pos[k] = (2.0 + k, 2.0, idx.half[k])
    goals = np.full((n_entities, 3), np.nan)
    opening = 0.1
    contacts = np.zeros((idx.n_parts, idx.n_parts), dtype=bool)
    for s in block.config:
        if isinstance(s, (ir.Place, ir.GoalAt)):
            v = np.array([groundings.const_value(x) for x in s.pos.items], dtype=float)
            (pos if isinstance(s, ir.Place) else goals)[idx.entity[s.obj]] = v
        elif isinstance(s, ir.Opening):
            opening = float(groundings.const_value(s.value))
        else:
            for i in idx.parts_of(s.a, s.a_part):
                for j in ([0] if s.b == "table" else idx.parts_of(s.b, s.b_part)):
                    contacts[i, j] = contacts[j, i] = True
    points = np.concatenate((pos, goals, pos - idx.half_up, pos + idx.half_up))
    quat = np.zeros((n_entities, 4))
    quat[:, 0] = 1
    return rt, Snapshot(points, np.zeros((n_entities, 3)), np.zeros((n_entities, 3)), quat, np.full(2, opening / 2), np.zeros(2), contacts, n_entities)


def check_scene(ctx: Context, block: ir.SceneBlock) -> list[CheckResult]:
    rt, s = configured_snapshot(ctx, block)
    true = rt.labeller.true_fluents(s) | rt.facts
    out = []
    for h in block.checks:
        lit = h.literal
        fact = (lit.atom.pred, tuple(lit.atom.args))
        ok = (fact in true) == lit.positive
        why = ""
        if not ok:
            why = "; " + _explain(ctx, rt, s, fact)
        out.append(CheckResult(ok, f"`{lit}` {'holds' if ok else 'does not hold'} in this configuration{why}", h.span))
    return out


def _explain(ctx: Context, rt, s, fact) -> str:
    """The measured values of the fluent's grounding constraints."""
    pred = ctx.domain.predicates.get(fact[0])
    if pred is None or pred.grounding is None:
        return "symbolic predicates come from the task's facts"
    cs = groundings.constraints(pred.grounding, {p.name: a for p, a in zip(pred.params, fact[1])}) or []
    idx = rt.idx
    parts = []
    for c in cs:
        if isinstance(c, groundings.Distance):
            d = np.linalg.norm(s.point(idx.entity[c.a.var], c.a.attr) - s.point(idx.entity[c.b.var], c.b.attr))
            parts.append(f"distance({c.a}, {c.b}) = {d:.4f} m, needs {c.range}")
        elif isinstance(c, groundings.Height):
            parts.append(f"height({c.p}) = {s.point(idx.entity[c.p.var], c.p.attr)[2]:.4f} m, needs {c.range}")
        elif isinstance(c, groundings.Contact):
            from compilers.dmc.labelling import contact_mask

            touching = bool((contact_mask(idx, groundings.Contact(c.a, c.b)) & s.contacts).any())
            parts.append(f"contact({c.a}, {c.b}) is {touching}, needs {c.positive}")
    return "; ".join(parts)


# ---- sampling ---------------------------------------------------------------------

def check_sampling(ctx: Context, c: ir.SamplingCheck) -> CheckResult:
    from compilers.dmc.sampler import SamplerError
    from sicdsl.runtime.dmc import skill_task

    op = ctx.domain.operators[c.operator]
    for t in ctx.domain.training_tasks_of(c.operator):
        ctx.plan(t)  # a task without a plan fails here, with the precondition that never holds
    task = skill_task(ctx.checked, c.operator, random=np.random.RandomState(ctx.seed))
    bad = {}
    errors = 0
    first_error = ""
    for _ in range(c.episodes):
        try:
            task.initialize_episode()
        except SamplerError as e:
            errors += 1
            first_error = first_error or str(e)
            continue
        state = task.rt.state()
        for f in op.pre:
            if not formulas.holds(f, state, task.start.binding, task.rt.objs):
                key = f"{_fmt(f)} for {formulas.action_str(task.start.action)}"
                bad[key] = bad.get(key, 0) + 1
    attempts = sum(rt.sampler.stats["attempts"] for rt in task.runtimes.values())
    accepted = sum(rt.sampler.stats["accepted"] for rt in task.runtimes.values())
    rate = accepted / max(1, attempts)
    msg = f"{c.operator}: acceptance {rate * 100:.1f}% ({accepted} of {attempts} attempts), {c.episodes} states"
    if errors:
        msg += f", {errors} states never realised ({first_error})"
    if bad:
        worst = max(bad, key=bad.get)
        return CheckResult(False, msg + f"; precondition `{worst}` failed in {bad[worst]} of {c.episodes} realised states", c.span)
    ok = rate >= c.rate and not errors
    return CheckResult(ok, msg + ("" if ok else f"; expected at least {c.rate * 100:g}%"), c.span)


def _fmt(f) -> str:
    from sicdsl.language.formatter import format_formula

    return format_formula(f)


# ---- composability -------------------------------------------------------------------

def _goal_region(ctx: Context, op: ir.Operator, lit_binding) -> dict:
    """Constraint key -> interval that T1's goal encoding guarantees when its reward is 0."""
    out = {}
    for lit in op.eff:
        pred = ctx.domain.predicates[lit.atom.pred]
        if pred.grounding is None or not lit.positive:
            continue
        sub = {p.name: lit_binding[a] for p, a in zip(pred.params, lit.atom.args)}
        for c in groundings.constraints(pred.grounding, sub) or []:
            if not isinstance(c, groundings.Contact):
                out[c.key()] = c.range
            else:
                out[c.key()] = c.positive
    return out


def static_composability(ctx: Context, task: str) -> list[tuple[str, str, str]]:
    """(from, to, literal and why) for every precondition literal of a plan step that is not guaranteed: by the
    init scene for the first step, by the previous step's goal set for the others (Proposition 1, statically)."""
    d = ctx.domain
    t = d.tasks[task]
    plan = ctx.plan(task)
    init = nominal_facts(d, t)
    states = formulas.progress(d, t, init, plan)
    objs = formulas.objects_by_type(t)
    bounds = SceneBounds.of(d, t)
    problems = []
    prev_name = "the initial scene"
    for i, a in enumerate(plan):
        op = d.operators[a[0]]
        b = formulas.binding_of(op, a)
        needed = [lit for f in op.pre for lit in formulas.needed_literals(f, states[i], b, objs, d)]
        prev = plan[i - 1] if i else None
        prev_op = d.operators[prev[0]] if prev else None
        region = _goal_region(ctx, prev_op, formulas.binding_of(prev_op, prev)) if prev_op else {}
        for pred_name, args, positive in needed:
            pred = d.predicates[pred_name]
            cs = groundings.constraints(pred.grounding, {p.name: x for p, x in zip(pred.params, args)})
            if cs is None:
                continue
            if prev_op is None:
                if not literal_guaranteed(d, bounds, pred, args, positive):
                    lit = formulas.literal_str((pred_name, tuple(args), positive))
                    problems.append((prev_name, formulas.action_str(a), f"`{lit}` is not guaranteed by the init scene: "
                                     f"its grounding ({', '.join(str(c) for c in cs)}) {'may fail' if positive else 'may hold'} there"))
                continue
            want = cs if positive else ([groundings.negate(cs[0])] if len(cs) == 1 else [])
            for c in want:
                if c is None or c.key() not in region:
                    continue  # persisting or untouched by T1: checked empirically
                got = region[c.key()]
                if isinstance(c, groundings.Contact):
                    if got != c.positive:
                        problems.append((formulas.action_str(prev), formulas.action_str(a), f"`{formulas.literal_str((pred_name, tuple(args), positive))}`: "
                                         f"{formulas.action_str(prev)} ends with {c.a}/{c.b} contact {got}"))
                elif not _nested(got, c.range):
                    problems.append((formulas.action_str(prev), formulas.action_str(a), f"`{formulas.literal_str((pred_name, tuple(args), positive))}`: "
                                     f"{formulas.action_str(prev)}'s goal set gives {c.key()[0]} {got}, not inside {c.range}"))
    return problems


def _nested(inner: groundings.Interval, outer: groundings.Interval) -> bool:
    return inner.intersect(outer) == inner


def check_compose(ctx: Context, c: ir.ComposeCheck) -> CheckResult:
    if not c.measured:
        problems = static_composability(ctx, c.task)
        if problems:
            f, t, why = problems[0]
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            return CheckResult(False, f"{f} -> {t}: {why}{more}", c.span, details={"problems": problems})
        return CheckResult(True, f"{c.task}: every step along the plan composes with the next where the groundings "
                                 "decide it", c.span)
    return measured_composability(ctx, c)


def _controllers(ctx: Context, which: str):
    if which in ("auto", "trained"):
        sk = ctx.trained_skills()
        if sk is not None:
            return sk, "trained skills"
        if which == "trained":
            return None, ctx.skills_error()
    from sicdsl.chaining.scripted import blocks_skills

    sk = blocks_skills()
    if all(op in sk for op in ctx.domain.operators):
        return sk, "scripted controllers"
    return None, "no trained skills and no scripted controllers for these operators"


def measured_composability(ctx: Context, c: ir.ComposeCheck) -> CheckResult:
    """Run each plan step's controller from its realised initial state; the rate at which the next step's
    preconditions hold where it ended is that pair's measured composability."""
    from compilers.dmc.tasks import SceneRuntime
    from sicdsl.chaining.executor import SkillRunner

    skills, what = _controllers(ctx, c.skills)
    if skills is None:
        return CheckResult(False, f"cannot measure composability: {what}", c.span, skipped=True)
    d = ctx.domain
    t = d.tasks[c.task]
    plan = ctx.plan(c.task)
    states = formulas.progress(d, t, nominal_facts(d, t), plan)
    objs = formulas.objects_by_type(t)
    rt = SceneRuntime(ctx.checked, c.task)
    runner = SkillRunner(ctx.checked, rt)
    rng = np.random.default_rng(ctx.seed)
    rates = []
    worst = None
    for i in range(len(plan) - 1):
        a, nxt = plan[i], plan[i + 1]
        op, op2 = d.operators[a[0]], d.operators[nxt[0]]
        need_now = [lit for f in op.pre for lit in formulas.needed_literals(f, states[i], formulas.binding_of(op, a), objs, d)]
        need_now += formulas.goal_literals(t, d, states[i])
        need_next = [lit for f in op2.pre for lit in formulas.needed_literals(f, states[i + 1], formulas.binding_of(op2, nxt), objs, d)]
        ok = 0
        fails: dict[str, int] = {}
        for _ in range(c.episodes):
            pl = rt.sampler.realise(rt.physics, list(dict.fromkeys(need_now)), rng)
            rt.set_goals(pl)
            runner.run_skill(a, skills[a[0]])
            miss = runner.missing(need_next)
            if not miss:
                ok += 1
            for m in miss:
                fails[formulas.literal_str(m)] = fails.get(formulas.literal_str(m), 0) + 1
        rate = ok / c.episodes
        rates.append((formulas.action_str(a), formulas.action_str(nxt), rate, fails))
        if rate < c.rate and (worst is None or rate < worst[2]):
            worst = rates[-1]
    details = {"rates": [(f, t2, r) for f, t2, r, _ in rates], "controllers": what}
    if worst:
        f, t2, r, fails = worst
        lit = max(fails, key=fails.get) if fails else "?"
        return CheckResult(False, f"{f} -> {t2}: composability {r * 100:.0f}% < {c.rate * 100:g}% with {what}; `{lit}` failed in "
                                  f"{fails.get(lit, 0)} of {c.episodes}", c.span, details=details)
    lo = min((r for _, _, r, _ in rates), default=1.0)
    return CheckResult(True, f"{c.task}: every step composes with the next >= {lo * 100:.0f}% with {what}", c.span,
                       details=details)


# ---- skills ---------------------------------------------------------------------------

def check_skill(ctx: Context, c: ir.SkillCheck) -> CheckResult:
    from sicdsl.chaining.executor import SkillRunner
    from sicdsl.runtime.dmc import skill_task

    skills = ctx.trained_skills()
    if skills is None:
        return CheckResult(False, f"skill check needs trained skills: {ctx.skills_error()}", c.span, skipped=True)
    task = skill_task(ctx.checked, c.operator, random=np.random.RandomState(ctx.seed))
    ok = 0
    fails: dict[str, int] = {}
    for _ in range(c.episodes):
        task.initialize_episode()
        out = SkillRunner(ctx.checked, task.rt).run_skill(task.start.action, skills[c.operator])
        ok += out.success
        for m in out.missing:
            fails[m] = fails.get(m, 0) + 1
    rate = ok / c.episodes
    msg = f"{c.operator}: {rate * 100:.0f}% of {c.episodes} episodes reach its effects"
    if rate < c.rate:
        lit = max(fails, key=fails.get) if fails else "?"
        return CheckResult(False, msg + f" (< {c.rate * 100:g}%); `{lit}` missing in {fails.get(lit, 0)}", c.span)
    return CheckResult(True, msg, c.span)


def check_chain(ctx: Context, c: ir.ChainCheck) -> CheckResult:
    """The measured composability of two consecutive operators along the training tasks' plans, with trained skills."""
    skills = ctx.trained_skills()
    if skills is None:
        return CheckResult(False, f"chain check needs trained skills: {ctx.skills_error()}", c.span, skipped=True)
    for t in ctx.domain.training_tasks() or list(ctx.domain.tasks):
        plan = ctx.plan(t)
        for a, b in zip(plan, plan[1:]):
            if a[0] == c.first and b[0] == c.second:
                r = measured_composability(ctx, ir.ComposeCheck(task=t, measured=True, rate=c.rate, episodes=c.episodes,
                                                                skills="trained", span=c.span))
                pair = [x for x in r.details.get("rates", []) if x[0].startswith(c.first) and x[1].startswith(c.second)]
                if pair:
                    rate = min(x[2] for x in pair)
                    return CheckResult(rate >= c.rate, f"{c.first} -> {c.second} on {t}: composability {rate * 100:.0f}%"
                                       + ("" if rate >= c.rate else f" < {c.rate * 100:g}%"), c.span)
    return CheckResult(False, f"{c.first} is never followed by {c.second} in the training tasks' plans", c.span)


def run_check(ctx: Context, c) -> list[CheckResult]:
    try:
        if isinstance(c, ir.PlanCheck):
            return [check_plan(ctx, c)]
        if isinstance(c, ir.SceneBlock):
            return check_scene(ctx, c)
        if isinstance(c, ir.SamplingCheck):
            return [check_sampling(ctx, c)]
        if isinstance(c, ir.ComposeCheck):
            return [check_compose(ctx, c)]
        if isinstance(c, ir.SkillCheck):
            return [check_skill(ctx, c)]
        if isinstance(c, ir.ChainCheck):
            return [check_chain(ctx, c)]
    except Exception as e:  # noqa: BLE001 - a check that crashes fails with its reason, the run goes on
        from sicdsl.errors import SicError

        if not isinstance(e, SicError):
            raise
        return [CheckResult(False, str(e), c.span)]
    raise AssertionError(c)
