"""What a grounding expression says geometrically, in normal form.

A grounding that is a conjunction of comparisons of a distance, a height or a
scalar with a constant, and of contacts, becomes a list of `Constraint`s. The
checker uses them to find groundings that never hold and mutually exclusive
predicates; the dm-control compiler uses them to realise literals (L⁻¹) and to
derive goal encodings. Anything else (an `or`, a comparison of two terms) is
still evaluated by L, but gets no sampler or default goal encoding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from sicdsl import ir
from sicdsl.ir import const_value  # re-exported: groundings.const_value is ir.const_value

INF = math.inf

POINT_ATTRS = ("pos", "goal", "bottom", "top")


@dataclass(frozen=True)
class Point:
    """A named reference point of an object: `o.pos`, `o.goal`, `o.bottom`, `o.top`."""

    var: str
    attr: str = "pos"

    def __str__(self) -> str:
        return f"{self.var}.{self.attr}"


@dataclass(frozen=True)
class Body:
    """A body for contact tests: an object, or a part of it (`g.left_finger`)."""

    var: str
    part: str | None = None

    def __str__(self) -> str:
        return self.var if self.part is None else f"{self.var}.{self.part}"


ANY = Body("any")
TABLE = Body("table")


@dataclass(frozen=True)
class Interval:
    lo: float = -INF
    hi: float = INF
    lo_open: bool = False
    hi_open: bool = False

    def empty(self) -> bool:
        return self.lo > self.hi or (self.lo == self.hi and (self.lo_open or self.hi_open))

    def intersect(self, o: "Interval") -> "Interval":
        lo, lo_open = max((self.lo, self.lo_open), (o.lo, o.lo_open), key=lambda t: (t[0], t[1]))
        hi, hi_open = min((self.hi, not self.hi_open), (o.hi, not o.hi_open), key=lambda t: (t[0], t[1]))
        return Interval(lo, hi, lo_open, not hi_open)

    def __str__(self) -> str:
        if self.lo == -INF:
            return f"{'<' if self.hi_open else '<='} {self.hi:g} m"
        if self.hi == INF:
            return f"{'>' if self.lo_open else '>='} {self.lo:g} m"
        return f"in [{self.lo:g}, {self.hi:g}] m"


@dataclass(frozen=True)
class Distance:
    a: Point
    b: Point
    range: Interval

    def key(self):
        return ("distance", frozenset((self.a, self.b)))

    def __str__(self) -> str:
        return f"distance({self.a}, {self.b}) {self.range}"


@dataclass(frozen=True)
class Height:
    p: Point
    range: Interval

    def key(self):
        return ("height", self.p)

    def __str__(self) -> str:
        return f"height({self.p}) {self.range}"


@dataclass(frozen=True)
class Scalar:
    """Any other scalar term compared with a constant (e.g. `g.opening >= 4 cm`)."""

    term: str  # canonical text of the term, with variables substituted
    expr: object
    range: Interval

    def key(self):
        return ("scalar", self.term)

    def __str__(self) -> str:
        return f"{self.term} {self.range}"


@dataclass(frozen=True)
class Contact:
    a: Body
    b: Body  # ANY, TABLE or a body
    positive: bool = True

    def key(self):
        return ("contact", frozenset((self.a, self.b)))

    def __str__(self) -> str:
        s = f"contact({self.a}, {self.b})"
        return s if self.positive else f"not {s}"


@dataclass(frozen=True)
class Inside:
    """`inside(o, T)`: the point lies within the interior of a fixture of type T (a tray's, floor to rim).
    A condition between a point and a fixture, as a contact is between two bodies: no distance or height
    can say it, since the interior is a box of the fixture's own size."""

    p: Point
    fixture: str  # the fixture type
    expr: object  # the call, for the interpreter
    positive: bool = True

    def key(self):
        return ("inside", self.p, self.fixture)

    def __str__(self) -> str:
        s = f"inside({self.p}, {self.fixture})"
        return s if self.positive else f"not {s}"


Constraint = Distance | Height | Scalar | Contact | Inside

DEFAULT_TOL = {"height": 0.02, "scalar": 0.01}
DEFAULT_SPAN = 0.1


def desired_range(c: Height | Scalar, tol: float | None = None, span: float | None = None,
                  half: float | None = None) -> tuple[float, float]:
    """The interval a height or scalar condition's desired goals are drawn from: the condition shrunk by its
    tolerance (a one-sided threshold extends `span` beyond it). Empty (lo > hi) when the interval is narrower
    than twice the tolerance. With `half`, the half size of the body whose `pos` or `top` a height reads, the
    interval starts no lower than where that point is with the body resting on the table: empty too when the
    condition shrunk by its tolerance lies wholly under that (no desired height the body can reach within the
    tolerance then implies the condition)."""
    tol = tol or DEFAULT_TOL["height" if isinstance(c, Height) else "scalar"]
    span = span or DEFAULT_SPAN
    r = c.range
    if r.hi == INF:
        lo, hi = r.lo + tol, r.lo + tol + span
    elif r.lo == -INF:
        lo, hi = r.hi - tol - span, r.hi - tol
    else:
        lo, hi = r.lo + tol, r.hi - tol
    if half is not None and isinstance(c, Height):
        lo = max(lo, rest_height(c, half))
    return lo, hi


def rest_height(c: Height, half: float) -> float:
    """Where the point a height condition reads (a body's `pos` or `top`) is with the body resting on the table."""
    return {"pos": half, "top": 2 * half}.get(c.p.attr, 0.0)

# Natural lower bounds of terms: a distance is never negative.
FLOOR = {"distance": 0.0}


def interval_of(op: str, c: float, const_on_right: bool) -> Interval | None:
    if not const_on_right:
        op = {"<=": ">=", ">=": "<=", "<": ">", ">": "<", "==": "==", "!=": "!="}[op]
    return {
        "<=": Interval(hi=c), "<": Interval(hi=c, hi_open=True),
        ">=": Interval(lo=c), ">": Interval(lo=c, lo_open=True), "==": Interval(c, c),
    }.get(op)


def _point(e, sub: dict[str, str]) -> Point | None:
    if isinstance(e, ir.Name):
        return Point(sub.get(e.id, e.id), "pos")
    if isinstance(e, ir.Attr) and isinstance(e.base, ir.Name) and e.attr in POINT_ATTRS:
        return Point(sub.get(e.base.id, e.base.id), e.attr)
    return None


def _body(e, sub: dict[str, str]) -> Body | None:
    if isinstance(e, ir.Name):
        if e.id == "any":
            return ANY
        if e.id == "table":
            return TABLE
        return Body(sub.get(e.id, e.id))
    if isinstance(e, ir.Attr) and isinstance(e.base, ir.Name):
        return Body(sub.get(e.base.id, e.base.id), e.attr)
    return None


def term_text(e, sub: dict[str, str]) -> str:
    """Canonical text of an expression with variables renamed by `sub`."""
    from sicdsl.language.formatter import format_expr

    def rename(x):
        if isinstance(x, ir.Name):
            return x.model_copy(update={"id": sub.get(x.id, x.id)})
        upd = {}
        for f in ("base", "left", "right", "operand"):
            if hasattr(x, f):
                upd[f] = rename(getattr(x, f))
        if hasattr(x, "args") and isinstance(x, ir.Call):
            upd["args"] = [rename(a) for a in x.args]
        if isinstance(x, ir.Vec):
            upd["items"] = [rename(a) for a in x.items]
        return x.model_copy(update=upd) if upd else x

    return format_expr(rename(e))


def constraints(expr, sub: dict[str, str] | None = None) -> list[Constraint] | None:
    """The conjunction `expr` as constraints, variables renamed by `sub`; None if not of that form."""
    sub = sub or {}
    if isinstance(expr, ir.BoolOp) and expr.op == "and":
        a, b = constraints(expr.left, sub), constraints(expr.right, sub)
        return None if a is None or b is None else a + b
    if isinstance(expr, ir.Not):
        inner = constraints(expr.operand, sub)
        if inner is not None and len(inner) == 1:
            n = negate(inner[0])
            return None if n is None else [n]
        return None
    if isinstance(expr, ir.Call) and expr.func == "inside" and len(expr.args) == 2 and isinstance(expr.args[1], ir.Name):
        p = _point(expr.args[0], sub)
        return None if p is None else [Inside(p, expr.args[1].id, expr)]
    if isinstance(expr, ir.Call) and expr.func == "contact" and len(expr.args) == 2:
        a, b = _body(expr.args[0], sub), _body(expr.args[1], sub)
        return None if a is None or b is None else [Contact(a, b, True)]
    if isinstance(expr, ir.Compare):
        for term, const, right in ((expr.left, expr.right, True), (expr.right, expr.left, False)):
            c = const_value(const)
            if c is None:
                continue
            iv = interval_of(expr.op, c, right)
            if iv is None:
                return None
            if isinstance(term, ir.Call) and term.func == "distance" and len(term.args) == 2:
                p, q = _point(term.args[0], sub), _point(term.args[1], sub)
                if p and q:
                    return [Distance(p, q, iv)]
            if isinstance(term, ir.Call) and term.func == "height" and len(term.args) == 1:
                p = _point(term.args[0], sub)
                if p:
                    return [Height(p, iv)]
            return [Scalar(term_text(term, sub), term, iv)]
    return None


def negate(c: Constraint) -> Constraint | None:
    if isinstance(c, (Contact, Inside)):
        return replace(c, positive=not c.positive)
    r = c.range
    if r.lo == -INF and r.hi != INF:
        return replace(c, range=Interval(lo=r.hi, lo_open=not r.hi_open))
    if r.hi == INF and r.lo != -INF:
        return replace(c, range=Interval(hi=r.lo, hi_open=not r.lo_open))
    return None  # the complement of a bounded interval is two pieces


def _covers(general: Body, specific: Body) -> bool:
    """Does contact with `specific` imply contact with `general`?"""
    if general == ANY:  # `any` is any object of the scene, not the table
        return specific != TABLE
    if general == specific:
        return True
    return general.part is None and general.var == specific.var and specific.part is not None


def contact_excludes(pos: Contact, neg: Contact) -> bool:
    """Is `pos` (a contact) incompatible with `neg` (no contact)?"""
    (pa, pb), (na, nb) = (pos.a, pos.b), (neg.a, neg.b)
    for x, y in ((pa, pb), (pb, pa)):
        for u, v in ((na, nb), (nb, na)):
            if _covers(u, x) and _covers(v, y):
                return True
    return False


def excludes(c1: Constraint, c2: Constraint) -> bool:
    """Can c1 and c2 never hold together?"""
    if isinstance(c1, Contact) and isinstance(c2, Contact):
        if c1.positive and not c2.positive:
            return contact_excludes(c1, c2)
        if c2.positive and not c1.positive:
            return contact_excludes(c2, c1)
        return False
    if isinstance(c1, Inside) and isinstance(c2, Inside):
        return c1.key() == c2.key() and c1.positive != c2.positive
    if isinstance(c1, (Contact, Inside)) or isinstance(c2, (Contact, Inside)):
        return False
    if c1.key() != c2.key():
        return False
    return c1.range.intersect(c2.range).empty()


def mutually_exclusive(a: list[Constraint], b: list[Constraint]) -> tuple[Constraint, Constraint] | None:
    for x in a:
        for y in b:
            if excludes(x, y):
                return x, y
    return None


def never_holds(cs: list[Constraint]) -> str | None:
    """Why a conjunction can never hold, or None."""
    by_key: dict = {}
    for c in cs:
        if isinstance(c, Inside):
            continue
        if isinstance(c, Contact):
            if not c.positive and c.a == c.b:
                return f"{c} is always false (a body touches itself)"
            continue
        floor = FLOOR.get(c.key()[0])
        r = c.range
        if floor is not None:
            r = r.intersect(Interval(lo=floor))
        prev = by_key.get(c.key())
        r = r if prev is None else prev.intersect(r)
        if r.empty():
            return f"`{c}` cannot hold" + ("" if prev is None else " together with the other conditions on the same term")
        by_key[c.key()] = r
    for i, x in enumerate(cs):
        for y in cs[i + 1:]:
            if isinstance(x, (Contact, Inside)) and type(x) is type(y) and excludes(x, y):
                return f"`{x}` and `{y}` exclude each other"
    return None
