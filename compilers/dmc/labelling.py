"""The labelling function L: physical state -> the true ground fluents.

Every grounded predicate is bound to every tuple of the scene's objects of its
parameter types. Groundings in constraint form (groundings.py) are compiled
into one flat program: all distances of all fluents in one vectorised norm,
all heights in one gather, all contacts in one masked reduction over the
contact matrix, then one matrix product says which fluents have all their
constraints satisfied. Other groundings are evaluated by the interpreter in
evaluate.py. No spec text is ever `eval`ed.
"""

from __future__ import annotations

from itertools import product

import numpy as np

from compilers.dmc.evaluate import evaluate
from compilers.dmc.state import POINT_ATTRS, SceneIndex, Snapshot
from sicdsl import ir
from sicdsl.language import groundings
from sicdsl.language.formulas import Fact, fact_str

Fluent = Fact  # a ground fluent: one fact type across the layers


def fluent_str(f: Fluent) -> str:
    """`pred(a, b)`: the language's `fact_str`, for the fluents L labels."""
    return fact_str(f)


def ground_fluents(domain: ir.Domain, task: ir.Task) -> list[tuple[ir.Predicate, dict[str, str], Fluent]]:
    """Every binding of every grounded predicate to the task's objects."""
    out = []
    for pred in domain.predicates.values():
        if pred.grounding is None:
            continue
        choices = [[o.name for o in task.objects if o.type == p.type] for p in pred.params]
        for args in product(*choices):
            out.append((pred, {p.name: a for p, a in zip(pred.params, args)}, (pred.name, tuple(args))))
    return out


class Labeller:
    """L for one task's scene."""

    def __init__(self, domain: ir.Domain, task: ir.Task, idx: SceneIndex):
        self.idx = idx
        self.entries = ground_fluents(domain, task)
        self.fluents: list[Fluent] = [e[2] for e in self.entries]
        self.position = {f: i for i, f in enumerate(self.fluents)}
        n_entities = len(idx.names)
        row = lambda p: POINT_ATTRS.index(p.attr) * n_entities + idx.entity[p.var]  # noqa: E731
        dist_a, dist_b, heights, scalars, contacts = [], [], [], [], []
        ranges = {"dist": [], "height": [], "scalar": []}
        self.constraint_of: dict = {}
        cons_per_fluent: list[list[tuple[str, int, bool]]] = []
        self.fallback: list[tuple[int, ir.Predicate, dict[str, str]]] = []
        self.constraints: list[list[groundings.Constraint]] = []
        for fi, (pred, sub, _) in enumerate(self.entries):
            cs = groundings.constraints(pred.grounding, sub)
            self.constraints.append(cs or [])
            if cs is None:
                self.fallback.append((fi, pred, sub))
                cons_per_fluent.append([])
                continue
            mine = []
            for c in cs:
                key = (type(c).__name__, str(c))
                if key not in self.constraint_of:
                    if isinstance(c, groundings.Distance):
                        self.constraint_of[key] = ("dist", len(dist_a))
                        dist_a.append(row(c.a))
                        dist_b.append(row(c.b))
                        ranges["dist"].append(c.range)
                    elif isinstance(c, groundings.Height):
                        self.constraint_of[key] = ("height", len(heights))
                        heights.append(row(c.p))
                        ranges["height"].append(c.range)
                    elif isinstance(c, groundings.Scalar):
                        self.constraint_of[key] = ("scalar", len(scalars))
                        scalars.append((c.expr, sub))
                        ranges["scalar"].append(c.range)
                    elif isinstance(c, groundings.Inside):  # interpreted: 1 inside the fixture's interior, else 0
                        self.constraint_of[key] = ("scalar", len(scalars))
                        scalars.append((c.expr, sub))
                        ranges["scalar"].append(groundings.Interval(lo=0.5))
                    else:
                        self.constraint_of[key] = ("contact", len(contacts))
                        contacts.append(contact_mask(idx, c))
                kind, k = self.constraint_of[key]
                mine.append((kind, k, getattr(c, "positive", True)))
            cons_per_fluent.append(mine)
        self.dist_a, self.dist_b = np.array(dist_a, dtype=int), np.array(dist_b, dtype=int)
        self.height_rows = np.array(heights, dtype=int)
        self.scalars = scalars
        self.contact_masks = np.array(contacts, dtype=bool).reshape(len(contacts), idx.n_parts, idx.n_parts)
        self.bounds = {k: _bounds(v) for k, v in ranges.items()}
        # one column per constraint value: dist..., height..., scalar..., contact...
        offsets = {"dist": 0, "height": len(dist_a), "scalar": len(dist_a) + len(heights),
                   "contact": len(dist_a) + len(heights) + len(scalars)}
        n_cols = offsets["contact"] + len(contacts)
        self.need_true = np.zeros((len(self.fluents), n_cols), dtype=np.int32)
        self.need_false = np.zeros((len(self.fluents), n_cols), dtype=np.int32)
        for fi, mine in enumerate(cons_per_fluent):
            for kind, k, positive in mine:
                (self.need_true if positive else self.need_false)[fi, offsets[kind] + k] = 1
        self.n_cols = n_cols
        self.sub_of = [e[1] for e in self.entries]
        self._names = [fluent_str(f) for f in self.fluents]
        self._name_order = sorted(range(len(self._names)), key=lambda i: self._names[i])

    def constraint_values(self, s: Snapshot) -> np.ndarray:
        """Truth of every compiled constraint, in column order."""
        parts = []
        if len(self.dist_a):
            d = np.linalg.norm(s.points[self.dist_a] - s.points[self.dist_b], axis=1)
            parts.append(_within(d, self.bounds["dist"]))
        if len(self.height_rows):
            parts.append(_within(s.points[self.height_rows, 2], self.bounds["height"]))
        if self.scalars:
            v = np.array([float(evaluate(e, sub, s, self.idx)) for e, sub in self.scalars])
            parts.append(_within(v, self.bounds["scalar"]))
        if len(self.contact_masks):
            parts.append((self.contact_masks & s.contacts).any(axis=(1, 2)))
        return np.concatenate(parts) if parts else np.zeros(0, dtype=bool)

    def values(self, s: Snapshot) -> np.ndarray:
        """Truth of every ground fluent (order of `self.fluents`)."""
        t = self.constraint_values(s).astype(np.int32)
        failing = self.need_true @ (1 - t) + self.need_false @ t
        out = failing == 0
        for fi, pred, sub in self.fallback:
            out[fi] = bool(evaluate(pred.grounding, sub, s, self.idx))
        return out

    def true_fluents(self, s: Snapshot) -> set[Fluent]:
        v = self.values(s)
        return {f for f, ok in zip(self.fluents, v) if ok}

    def names(self, s: Snapshot) -> list[str]:
        """The true ground fluents as sorted strings ("close_to(grip, a)")."""
        v = self.values(s)
        return [self._names[i] for i in self._name_order if v[i]]


def _bounds(ranges: list[groundings.Interval]):
    lo = np.array([r.lo for r in ranges], dtype=float)
    hi = np.array([r.hi for r in ranges], dtype=float)
    lo_open = np.array([r.lo_open for r in ranges], dtype=bool)
    hi_open = np.array([r.hi_open for r in ranges], dtype=bool)
    return lo, hi, lo_open, hi_open


def _within(v: np.ndarray, bounds) -> np.ndarray:
    lo, hi, lo_open, hi_open = bounds
    return np.where(lo_open, v > lo, v >= lo) & np.where(hi_open, v < hi, v <= hi)


def contact_mask(idx: SceneIndex, c: groundings.Contact) -> np.ndarray:
    """Pairs of parts whose touching makes `contact(a, b)` true (`any`: any object but a itself, not the table)."""
    mask = np.zeros((idx.n_parts, idx.n_parts), dtype=bool)
    if c.a in (groundings.ANY, groundings.TABLE):
        c = groundings.Contact(c.b, c.a, c.positive)
    pa = idx.parts_of(c.a.var, c.a.part)
    if c.b == groundings.TABLE:
        pb = [0]
    elif c.b == groundings.ANY:
        pb = sorted(idx.object_parts() - set(idx.parts_of(c.a.var, None)))
    else:
        pb = idx.parts_of(c.b.var, c.b.part)
    for i in pa:
        for j in pb:
            mask[i, j] = mask[j, i] = True
    return mask
