"""Formulas over symbolic states: truth, operator application, plan progression.

A symbolic state is a set of ground fluents `(pred, (arg, ...))` under the
closed-world assumption. Used to find the states along a plan (a skill's
initial set), to say which ground literals a precondition needs in a given
state (what L⁻¹ must realise), and by the executor to check expectations.
"""

from __future__ import annotations

from itertools import product

from sicdsl import ir

Fact = tuple[str, tuple[str, ...]]
GroundLiteral = tuple[str, tuple[str, ...], bool]


def objects_by_type(task: ir.Task) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for o in task.objects:
        out.setdefault(o.type, []).append(o.name)
    return out


def holds(f, state: set[Fact], env: dict[str, str], objs: dict[str, list[str]]) -> bool:
    if isinstance(f, ir.Atom):
        return (f.pred, tuple(env.get(a, a) for a in f.args)) in state
    if isinstance(f, ir.FNot):
        return not holds(f.operand, state, env, objs)
    if isinstance(f, ir.FAnd):
        return holds(f.left, state, env, objs) and holds(f.right, state, env, objs)
    if isinstance(f, ir.FOr):
        return holds(f.left, state, env, objs) or holds(f.right, state, env, objs)
    if isinstance(f, ir.FImplies):
        return (not holds(f.left, state, env, objs)) or holds(f.right, state, env, objs)
    if isinstance(f, ir.FQuant):
        vals = (holds(f.body, state, {**env, f.var: o}, objs) for o in objs.get(f.type, []))
        return all(vals) if f.quant == "forall" else any(vals)
    raise AssertionError(f)


def applicable(op: ir.Operator, binding: dict[str, str], state: set[Fact], objs: dict[str, list[str]]) -> bool:
    return all(holds(f, state, binding, objs) for f in op.pre)


def ground_outcome(op: ir.Operator, binding: dict[str, str], objs: dict[str, list[str]] | None = None) -> list[GroundLiteral]:
    """The ground literals of the action's effects and side effects; `forall c: t. lit` gives one per object of t."""
    out = []
    for lit in op.outcome():
        if lit.each is None:
            out.append((lit.atom.pred, tuple(binding[a] for a in lit.atom.args), lit.positive))
            continue
        if objs is None:
            raise ValueError(f"`{op.name}` has the quantified side effect `{lit}`: applying it needs the task's objects")
        for o in objs.get(lit.each.type, []):
            b = {**binding, lit.each.name: o}
            out.append((lit.atom.pred, tuple(b[a] for a in lit.atom.args), lit.positive))
    return out


def apply(op: ir.Operator, binding: dict[str, str], state: set[Fact], objs: dict[str, list[str]] | None = None) -> set[Fact]:
    """The successor state: delete effects first, then add effects (PDDL semantics); side effects count."""
    out = set(state)
    ground = ground_outcome(op, binding, objs)
    out -= {(p, a) for p, a, pos in ground if not pos}
    out |= {(p, a) for p, a, pos in ground if pos}
    return out


def unmet(lits: list[GroundLiteral], state: set[Fact]) -> list[GroundLiteral]:
    """The ground literals of `lits` that do not hold in `state`."""
    return [lit for lit in lits if ((lit[0], lit[1]) in state) != lit[2]]


def binding_of(op: ir.Operator, action: tuple[str, ...]) -> dict[str, str]:
    return {p.name: a for p, a in zip(op.params, action[1:])}


def ground_actions(op: ir.Operator, objs: dict[str, list[str]]) -> list[tuple[str, ...]]:
    """Every ground action `(op, arg, ...)` of `op` over the objects of each parameter's type."""
    return [(op.name, *args) for args in product(*(objs.get(p.type, []) for p in op.params))]


def progress(domain: ir.Domain, task: ir.Task, init: set[Fact], plan: list[tuple[str, ...]]) -> list[set[Fact]]:
    """States s0, s1, ..., sN along a plan."""
    states = [set(init)]
    objs = objects_by_type(task)
    for a in plan:
        op = domain.operators[a[0]]
        states.append(apply(op, binding_of(op, a), states[-1], objs))
    return states


def needed_literals(f, state: set[Fact], env: dict[str, str], objs: dict[str, list[str]], domain: ir.Domain) -> list[GroundLiteral]:
    """Ground literals over grounded predicates that make `f` true the way it is true in `state`.

    Symbolic parts are decided by `state`; an implication whose antecedent is
    false there needs the antecedent's negation, one whose antecedent is true
    needs the consequent.
    """
    def grounded(a: ir.Atom) -> bool:
        p = domain.predicates.get(a.pred)
        return p is not None and p.grounding is not None

    if isinstance(f, ir.Atom):
        return [(f.pred, tuple(env.get(a, a) for a in f.args), True)] if grounded(f) else []
    if isinstance(f, ir.FNot):
        if isinstance(f.operand, ir.Atom):
            a = f.operand
            return [(a.pred, tuple(env.get(x, x) for x in a.args), False)] if grounded(a) else []
        return []
    if isinstance(f, ir.FAnd):
        return needed_literals(f.left, state, env, objs, domain) + needed_literals(f.right, state, env, objs, domain)
    if isinstance(f, ir.FOr):
        side = f.left if holds(f.left, state, env, objs) else f.right
        return needed_literals(side, state, env, objs, domain)
    if isinstance(f, ir.FImplies):
        if holds(f.left, state, env, objs):
            return needed_literals(f.right, state, env, objs, domain)
        return needed_literals(ir.FNot(operand=f.left), state, env, objs, domain)
    if isinstance(f, ir.FQuant):
        out: list[GroundLiteral] = []
        for o in objs.get(f.type, []):
            e = {**env, f.var: o}
            if f.quant == "forall" or holds(f.body, state, e, objs):
                out += needed_literals(f.body, state, e, objs, domain)
                if f.quant == "exists":
                    break
        return out
    raise AssertionError(f)


def goal_literals(task: ir.Task, domain: ir.Domain, state: set[Fact]) -> list[GroundLiteral]:
    """The goal formula's grounded literals that already hold in `state` (earlier subgoals)."""
    objs = objects_by_type(task)
    out = []
    for f in task.goal:
        for lit in needed_literals(f, state, {}, objs, domain):
            if lit[2] == ((lit[0], lit[1]) in state):
                out.append(lit)
    return out


def fact_str(fact: Fact) -> str:
    """`pred(a, b)`: how a ground fluent is printed everywhere."""
    return f"{fact[0]}({', '.join(fact[1])})"


def literal_str(lit: GroundLiteral) -> str:
    """`pred(a, b)` or `not pred(a, b)`."""
    text = fact_str((lit[0], lit[1]))
    return text if lit[2] else f"not {text}"


def action_str(action: tuple[str, ...] | list[str]) -> str:
    """`Op(grip, a)`: how a ground action (operator name, then its arguments) is printed everywhere."""
    return f"{action[0]}({', '.join(action[1:])})"
