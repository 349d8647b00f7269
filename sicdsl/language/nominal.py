"""The symbolic initial state a task's init scene guarantees, derived statically.

`sicdsl plan` and the PDDL problems need an initial state without running
physics. For each ground fluent this module bounds the terms of its grounding
from the init and layout statements (a gripper `clearance 15 cm` from every
body, bodies resting on the table `separation` apart, goals on the table kept
`separation` from every start) and says the fluent holds only when every
constraint is guaranteed. What cannot be decided counts as false. The
executor plans from L(s0) instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import product

from sicdsl import ir
from sicdsl.language import bodies, groundings


def _half_size(domain: ir.Domain, typ: str) -> float:
    """The vertical half extent of a type's body (a box's half size, a cylinder's half height, a sphere's radius)."""
    return bodies.geometry(domain, typ).half_height if typ in domain.types else 0.0


@dataclass
class SceneBounds:
    """What the init and layout statements guarantee about the start."""

    on_table: dict[str, float]      # body -> half size (resting on the table at the start)
    sep: dict[str, float]           # body -> separation from the other bodies' start
    clearance: dict[str, float]     # gripper -> clearance from every body
    zrange: dict[str, tuple[float, float]]
    goal_clear: dict[str, float]    # body -> lower bound of the horizontal distance from any start to its goal
    half: dict[str, float] = field(default_factory=dict)    # every placed body -> half size
    centre_z: dict[str, float] = field(default_factory=dict)  # every placed body -> height of its centre
    support: dict[str, tuple[str, float]] = field(default_factory=dict)  # stacked body -> (its base, max offset)
    fixed_xy: dict[str, tuple[float, float]] = field(default_factory=dict)  # `place a at (x, y)` -> (x, y)
    radius: dict[str, float] = field(default_factory=dict)  # every placed body -> horizontal reach of its footprint

    @classmethod
    def of(cls, domain: ir.Domain, task: ir.Task) -> "SceneBounds":
        types = {o.name: o.type for o in task.objects}
        b = cls({}, {}, {}, {}, {})
        num = lambda e: float(groundings.const_value(e) or 0.0)  # noqa: E731 - the checker saw they are numbers
        for s in task.init:
            if isinstance(s, ir.PlaceFree):
                b.clearance[s.obj] = num(s.clearance) if s.clearance is not None else 0.0
                if len(s.box.ranges) == 3:
                    c, h = groundings.const_value(s.box.ranges[2].center), groundings.const_value(s.box.ranges[2].half)
                    b.zrange[s.obj] = (c - h, c + h)
                continue
            for n in s.objects:
                if bodies.is_fixed(domain, types.get(n, "")):
                    continue  # a fixture: part of the scene, no object the planner's fluents are about
                h = _half_size(domain, types.get(n, ""))
                b.half[n] = h
                b.radius[n] = bodies.geometry(domain, types[n]).radius if types.get(n) in domain.types else 0.0
                if isinstance(s, ir.PlaceOn):
                    base = s.base
                    off = max((abs(num(r.center)) + abs(num(r.half)) for r in s.offset.ranges), default=0.0) \
                        if s.offset is not None else 0.0
                    b.support[n] = (base, off * 2 ** 0.5)  # the offset box's corner, the farthest it can draw
                    b.centre_z[n] = b.centre_z.get(base, 0.0) + b.half.get(base, 0.0) + h
                    continue
                b.on_table[n] = h
                b.centre_z[n] = h
                if isinstance(s, ir.PlaceTable):
                    b.sep[n] = num(s.separation) if s.separation is not None else 0.0
                else:
                    b.sep[n] = 0.0
                    b.fixed_xy[n] = (num(s.pos.items[0]), num(s.pos.items[1]))
        sep = next((float(groundings.const_value(s.value)) for s in task.layout if isinstance(s, ir.LayoutSeparation)), 0.0)
        shift: dict[str, float] = {}
        for s in task.layout:
            if isinstance(s, ir.LayoutTable):
                shift[s.obj] = 0.0
            elif isinstance(s, ir.LayoutOffset) and s.base in shift:
                v = [groundings.const_value(x) or 0.0 for x in s.offset.items]
                shift[s.obj] = shift[s.base] + (v[0] ** 2 + v[1] ** 2) ** 0.5
        for o, d in shift.items():
            b.goal_clear[o] = max(0.0, sep - d)
        return b

    def distance(self, p: groundings.Point, q: groundings.Point) -> groundings.Interval:
        if {p.attr, q.attr} == {"pos", "goal"} and p.var == q.var and p.var in self.half:
            return groundings.Interval(lo=self.goal_clear.get(p.var, 0.0))
        if p.attr != "pos" or q.attr != "pos":
            return groundings.Interval(lo=0.0)
        for x, y in ((p.var, q.var), (q.var, p.var)):
            if x in self.clearance and y in self.half:
                return groundings.Interval(lo=self.clearance[x])
        if p.var == q.var:
            return groundings.Interval(0.0, 0.0)
        for x, y in ((p.var, q.var), (q.var, p.var)):
            if self.support.get(x, ("", 0.0))[0] == y:  # x rests on y: one on top of the other
                v = self.half[x] + self.half[y]
                return groundings.Interval(v, (v * v + self.support[x][1] ** 2) ** 0.5)
        if p.var in self.fixed_xy and q.var in self.fixed_xy:
            (x1, y1), (x2, y2) = self.fixed_xy[p.var], self.fixed_xy[q.var]
            d = ((x1 - x2) ** 2 + (y1 - y2) ** 2 + (self.centre_z[p.var] - self.centre_z[q.var]) ** 2) ** 0.5
            return groundings.Interval(d, d)
        if p.var in self.on_table and q.var in self.on_table:
            return groundings.Interval(lo=min(self.sep[p.var], self.sep[q.var]))
        return groundings.Interval(lo=0.0)

    def height(self, p: groundings.Point) -> groundings.Interval:
        if p.var in self.centre_z:
            z, h = self.centre_z[p.var], self.half[p.var]
            z = {"pos": z, "bottom": z - h, "top": z + h}.get(p.attr)
            if z is not None:
                return groundings.Interval(z, z)
        if p.var in self.zrange and p.attr == "pos":
            return groundings.Interval(*self.zrange[p.var])
        return groundings.Interval()

    def contact(self, a: groundings.Body, b: groundings.Body) -> bool | None:
        """Known truth of contact(a, b) at the start, or None."""
        if groundings.TABLE in (a, b):
            other = b if a == groundings.TABLE else a
            if other.var in self.on_table:
                return True
            if other.var in self.support:
                return False  # it rests on another body, whose top is above the table
            if other.var in self.clearance and self.zrange.get(other.var, (0.0, 0.0))[0] > 0.05:
                return False
            return None
        biggest = 2 * max([*self.half.values(), *self.radius.values()], default=0.0)
        for x, y in ((a, b), (b, a)):
            if x.var in self.clearance and self.clearance[x.var] > biggest and (y == groundings.ANY or y.var in self.half):
                return False
        for x, y in ((a, b), (b, a)):
            if x.var in self.support and (self.support[x.var][0] == y.var or y == groundings.ANY):
                return True  # a stacked body touches its base
            if y == groundings.ANY and x.var in self.half and any(base == x.var for base, _ in self.support.values()):
                return True  # a base touches the body it carries
        if a.var in self.on_table and b.var in self.on_table and a.var != b.var:
            return False if self.sep[a.var] > self.radius[a.var] + self.radius[b.var] else None
        return None

    def guaranteed(self, c: groundings.Constraint) -> bool:
        """Does every start the init scene can produce satisfy `c`?"""
        if isinstance(c, groundings.Contact):
            v = self.contact(c.a, c.b)
            return v is not None and v == c.positive
        if isinstance(c, groundings.Distance):
            iv = self.distance(c.a, c.b)
        elif isinstance(c, groundings.Height):
            iv = self.height(c.p)
        elif isinstance(c, groundings.Scalar) and c.term.endswith(".tilt") and c.term[:-5] in self.half:
            iv = groundings.Interval(0.0, 0.0)  # every placed body starts upright (a yaw turns it about the vertical)
        else:
            return False
        return iv.intersect(c.range) == iv  # the start's interval lies inside the range


def literal_guaranteed(domain: ir.Domain, bounds: SceneBounds, pred: ir.Predicate, args: tuple[str, ...], positive: bool) -> bool:
    cs = groundings.constraints(pred.grounding, {p.name: a for p, a in zip(pred.params, args)}) if pred.grounding else None
    if not cs:
        return False
    if positive:
        return all(bounds.guaranteed(c) for c in cs)
    return any((n := groundings.negate(c)) is not None and bounds.guaranteed(n) for c in cs)


def nominal_facts(domain: ir.Domain, task: ir.Task) -> set[tuple[str, tuple[str, ...]]]:
    """Ground fluents guaranteed by the init scene, plus the task's facts."""
    bounds = SceneBounds.of(domain, task)
    types = {o.name: o.type for o in task.objects}
    facts: set[tuple[str, tuple[str, ...]]] = {(a.pred, tuple(a.args)) for a in task.facts}
    for pred in domain.predicates.values():
        if pred.grounding is None:
            continue
        choices = [[n for n, t in types.items() if t == p.type] for p in pred.params]
        for args in product(*choices):
            if literal_guaranteed(domain, bounds, pred, tuple(args), True):
                facts.add((pred.name, tuple(args)))
    return facts
