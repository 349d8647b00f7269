"""The symbolic initial state a task's init scene guarantees, derived statically.

`sicdsl plan` and the PDDL problems need an initial state without running
physics. For each ground fluent this module bounds the terms of its grounding
from the init statements (a gripper `clearance 15 cm` from every body, bodies
resting on the table `separation` apart) and says the fluent holds only when
every constraint is guaranteed. What cannot be decided (a cube's distance to
its own goal) counts as false. The executor plans from L(s0) instead.
"""

from __future__ import annotations

from itertools import product

from sicdsl import ir
from sicdsl.language import groundings as G


def _half_size(domain: ir.Domain, typ: str) -> float:
    t = domain.types.get(typ)
    for p in t.props if t else []:
        if p.name == "half_size":
            return float(G.const_value(p.value))
    return 0.0


def _bounds(domain: ir.Domain, task: ir.Task):
    """Known intervals: distance between objects, heights of points, contacts."""
    types = {o.name: o.type for o in task.objects}
    on_table: dict[str, float] = {}
    sep: dict[str, float] = {}
    clearance: dict[str, float] = {}
    zrange: dict[str, tuple[float, float]] = {}
    for s in task.init:
        if isinstance(s, ir.PlaceTable):
            for n in s.objects:
                on_table[n] = _half_size(domain, types.get(n, ""))
                sep[n] = float(G.const_value(s.separation)) if s.separation is not None else 0.0
        else:
            clearance[s.obj] = float(G.const_value(s.clearance)) if s.clearance is not None else 0.0
            if len(s.box.ranges) == 3:
                c, h = G.const_value(s.box.ranges[2].center), G.const_value(s.box.ranges[2].half)
                zrange[s.obj] = (c - h, c + h)
    return types, on_table, sep, clearance, zrange


def nominal_facts(domain: ir.Domain, task: ir.Task) -> set[tuple[str, tuple[str, ...]]]:
    """Ground fluents guaranteed by the init scene, plus the task's facts."""
    types, on_table, sep, clearance, zrange = _bounds(domain, task)

    def distance_iv(p: G.Point, q: G.Point) -> G.Interval:
        if p.attr != "pos" or q.attr != "pos":
            return G.Interval(lo=0.0)
        for x, y in ((p.var, q.var), (q.var, p.var)):
            if x in clearance and y in on_table:
                return G.Interval(lo=clearance[x])
        if p.var in on_table and q.var in on_table and p.var != q.var:
            return G.Interval(lo=min(sep[p.var], sep[q.var]))
        if p.var == q.var:
            return G.Interval(0.0, 0.0)
        return G.Interval(lo=0.0)

    def height_iv(p: G.Point) -> G.Interval:
        if p.var in on_table:
            h = on_table[p.var]
            z = {"pos": h, "bottom": 0.0, "top": 2 * h}.get(p.attr)
            if z is not None:
                return G.Interval(z, z)
        if p.var in zrange and p.attr == "pos":
            return G.Interval(*zrange[p.var])
        return G.Interval()

    def contact(c: G.Contact) -> bool | None:
        a, b = c.a, c.b
        if b == G.TABLE or a == G.TABLE:
            other = a if b == G.TABLE else b
            if other.var in on_table:
                return True
            if other.var in clearance:
                return False if zrange.get(other.var, (0, 0))[0] > 0 else None
            return None
        grip = [x for x in (a, b) if x.var in clearance]
        if grip:
            rest = b if grip[0] is a else a
            far = clearance[grip[0].var] > max(on_table.values(), default=0.0) * 2
            return False if (rest == G.ANY or rest.var in on_table) and far else None
        if a.var in on_table and (b == G.ANY or b.var in on_table):
            if b == G.ANY:
                return False if all(sep[a.var] > 2 * on_table[a.var] for _ in [0]) else None
            return False if sep[a.var] > on_table[a.var] + on_table[b.var] else None
        return None

    def holds(c: G.Constraint) -> bool:
        if isinstance(c, G.Contact):
            v = contact(G.Contact(c.a, c.b))
            return v is not None and v == c.positive
        if isinstance(c, G.Distance):
            iv = distance_iv(c.a, c.b)
        elif isinstance(c, G.Height):
            iv = height_iv(c.p)
        else:
            return False
        inter = iv.intersect(c.range)
        return not inter.empty() and inter == iv  # iv lies inside the range

    facts: set[tuple[str, tuple[str, ...]]] = {(a.pred, tuple(a.args)) for a in task.facts}
    for pred in domain.predicates.values():
        if pred.grounding is None:
            continue
        choices = [[n for n, t in types.items() if t == p.type] for p in pred.params]
        for args in product(*choices):
            cs = G.constraints(pred.grounding, {p.name: a for p, a in zip(pred.params, args)})
            if cs and all(holds(c) for c in cs):
                facts.add((pred.name, tuple(args)))
    return facts
