"""Goal encodings: effect literals -> (achieved, desired) vectors and a pure reward.

Definition 1 rewards membership of the goal set; HER needs a reward of
(achieved, desired) alone. Each constraint of an effect literal's grounding
gets a slice of the goal vector, a tolerance ε and a sampler that draws the
desired value from the goal set shrunk by ε, so that reaching it within ε
implies the literal:

| grounding form                | achieved                 | desired                                  | default ε |
|-------------------------------|--------------------------|------------------------------------------|-----------|
| distance(a, b) <= r, b a body | a - b (moves with b)     | offset in the ball of radius r - ε       | min(5 cm, r) |
| distance(a, o.goal) <= r      | a (absolute)             | o.goal + offset in the ball r - ε        | min(5 cm, r) |
| distance(a, b) >= r           | a - b                    | offset at radius r + ε .. r + ε + span   | 5 cm      |
| height(p) >= h  (or <= h)     | p.z                      | h + ε .. h + ε + span (mirrored for <=,  | 2 cm      |
|                               |                          | never below where p rests on the table)  |           |
| contact(...) / not contact    | 1 or 0                   | 1 or 0                                   | 0.5       |
| any other scalar term vs c    | the term                 | inside the interval shrunk by ε          | 1 cm      |

A predicate overrides ε, frame and span with `with { tol = 3 cm  frame = "absolute"  span = 10 cm }`,
and the radius a ball's desired offsets are drawn from with `spread` (default r - ε; `spread = 0 cm`
asks for the centre itself, e.g. a goal position that a stack needs exactly; spread + ε must not exceed r).
A height or scalar condition's `ask` sets what a chain asks its skill for (default: the middle of the shrunk
interval); training still draws desired goals from the whole interval, so the ask must lie inside it.
Negative effects implied by a positive one (close_to excludes away_from) get no slice.

An operator's `frame: o.goal` makes absolute slices relative to that point (achieved a - o.goal, desired
goal - o.goal), as its observation is: a stack onto a two-cube tower then looks like one onto a single cube.
Heights stay heights above the table.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from compilers.dmc.evaluate import evaluate
from compilers.dmc.labelling import contact_mask
from compilers.dmc.layout import EncodingError, _prop, literal_constraints, slice_shape
from compilers.dmc.state import POINT_ATTRS, SceneIndex, Snapshot
from sicdsl import ir
from sicdsl.language import groundings


@dataclass
class GoalSlice:
    literal: str           # e.g. "close_to(grip, a)" or "not released(grip)"
    constraint: groundings.Constraint
    kind: str              # rel_ball | abs_ball | rel_shell | height | contact | scalar
    start: int
    dim: int
    tol: float
    radius: float = 0.0    # ball radius (r - tol), or shell inner radius
    lo: float = 0.0        # desired range for height/scalar/shell
    hi: float = 0.0
    rows: tuple[int, ...] = ()  # point rows read (a, b) or (p,)
    mask: int = -1         # contact mask index
    sub: dict[str, str] = field(default_factory=dict)  # the literal's binding (scalar terms are evaluated under it)
    ask: float | None = None  # height/scalar: what a chained skill is asked for (default: the middle of [lo, hi])


class GoalEncoding:
    """The goal vector of a set of ground literals in one scene."""

    def __init__(self, domain: ir.Domain, literals: list[tuple[str, tuple[str, ...], bool]], idx: SceneIndex,
                 origin: tuple[str, str] | None = None):
        self.idx = idx
        self.slices: list[GoalSlice] = []
        self.masks: list[np.ndarray] = []
        n_entities = len(idx.names)
        row = lambda p: POINT_ATTRS.index(p.attr) * n_entities + idx.entity[p.var]  # noqa: E731
        start = 0
        for text, pred, sub, cs, positive in literal_constraints(domain, literals):
            tol_o, frame_o, span_o = _prop(pred, "tol"), _prop(pred, "frame"), _prop(pred, "span")
            spread_o = _prop(pred, "spread")
            ask_o = _prop(pred, "ask") if positive else None  # what a chain asks for; a negated literal has none
            for c in cs:
                sl = self._slice(text, c, start, row, tol_o, frame_o, span_o, spread_o, ask_o)
                sl.sub = sub
                self.slices.append(sl)
                start += sl.dim
        self.dim = start
        # (entity, attr) of the frame's origin: its row of the snapshot's points
        self.origin_row = row(groundings.Point(*origin)) if origin is not None else None
        self.tols = np.array([s.tol for s in self.slices])
        self._contact_masks = np.array(self.masks, dtype=bool).reshape(len(self.masks), idx.n_parts, idx.n_parts)

    def _slice(self, text, c, start, row, tol_o, frame_o, span_o, spread_o=None, ask_o=None) -> GoalSlice:
        kind, _, tol = slice_shape(text, c, tol_o, frame_o)
        r = c.range if not isinstance(c, groundings.Contact) else None
        if isinstance(c, groundings.Distance):
            a, b = c.a, c.b
            if a.attr == "goal" and b.attr != "goal":
                a, b = b, a
            if kind in ("abs_ball", "rel_ball"):
                radius = max(r.hi - tol, 0.0)
                if spread_o is not None:
                    if spread_o + tol > r.hi + 1e-12:
                        raise EncodingError(f"effect `{text}`: spread {spread_o:g} + tol {tol:g} exceeds the radius {r.hi:g}, "
                                            "so reaching a desired goal would not imply the literal")
                    radius = spread_o
                return GoalSlice(text, c, kind, start, 3, tol, radius=radius, rows=(row(a), row(b)))
            span = span_o or 0.05
            return GoalSlice(text, c, "rel_shell", start, 3, tol, lo=r.lo + tol, hi=r.lo + tol + span, rows=(row(a), row(b)))
        if isinstance(c, (groundings.Height, groundings.Scalar)):
            rows = (row(c.p),) if isinstance(c, groundings.Height) else ()
            # a body's point cannot go below where it rests on the table: never ask for that (and an interval
            # wholly under it is empty: no desired height there is reachable)
            body = isinstance(c, groundings.Height) and c.p.var in self.idx.entity
            lo, hi = groundings.desired_range(c, tol, span_o, float(self.idx.half[self.idx.entity[c.p.var]]) if body else None)
            if lo > hi and groundings.desired_range(c, tol, span_o)[0] <= hi:
                raise EncodingError(f"effect `{text}`: its goal set, {r} less its tolerance {tol:g}, lies under "
                                    f"{lo:g}, where the body rests on the table; lower its tol")
            if lo > hi:
                raise EncodingError(f"effect `{text}`: the interval {r} is narrower than twice its tolerance {tol:g}")
            if ask_o is not None and not lo - 1e-9 <= ask_o <= hi + 1e-9:
                raise EncodingError(f"effect `{text}`: ask {ask_o:g} is outside the goal set its skill is trained on, "
                                    f"[{lo:g}, {hi:g}]")
            return GoalSlice(text, c, "height" if isinstance(c, groundings.Height) else "scalar", start, 1, tol, lo=lo, hi=hi, rows=rows,
                             ask=ask_o)
        # contact
        self.masks.append(contact_mask(self.idx, c))
        return GoalSlice(text, c, "contact", start, 1, 0.5, lo=float(c.positive), hi=float(c.positive), mask=len(self.masks) - 1)

    # ---- vectors -------------------------------------------------------------
    def achieved(self, s: Snapshot) -> np.ndarray:
        out = np.empty(self.dim)
        for sl in self.slices:
            k = sl.start
            if sl.kind == "rel_ball" or sl.kind == "rel_shell":
                out[k:k + 3] = s.points[sl.rows[0]] - s.points[sl.rows[1]]
            elif sl.kind == "abs_ball":
                out[k:k + 3] = self._abs(s, sl.rows[0])
            elif sl.kind == "height":
                out[k] = s.points[sl.rows[0], 2]
            elif sl.kind == "scalar":
                out[k] = float(evaluate(sl.constraint.expr, sl.sub, s, self.idx))
            else:
                touching = bool((self._contact_masks[sl.mask] & s.contacts).any())
                out[k] = float(touching)
        return out

    def sample_desired(self, s: Snapshot, rng: np.random.Generator) -> np.ndarray:
        """A goal inside the effects' goal set shrunk by ε (absolute slices read the static point from `s`)."""
        out = np.empty(self.dim)
        for sl in self.slices:
            k = sl.start
            if sl.kind in ("rel_ball", "abs_ball"):
                off = _in_ball(rng, sl.radius)
                out[k:k + 3] = off + (self._abs(s, sl.rows[1]) if sl.kind == "abs_ball" else 0.0)
            elif sl.kind == "rel_shell":
                d = rng.normal(size=3)
                d[2] = abs(d[2])  # away upwards: below the table is no place for a gripper
                out[k:k + 3] = d / np.linalg.norm(d) * rng.uniform(sl.lo, sl.hi)
            elif sl.kind in ("height", "scalar"):
                out[k] = rng.uniform(sl.lo, sl.hi)
            else:
                out[k] = sl.lo
        return out

    def nominal_desired(self, s: Snapshot) -> np.ndarray:
        """What a chained skill is asked for (no sampling noise): the centre of the shrunk goal set, or a
        height's or scalar's `ask` where its predicate sets one."""
        out = np.empty(self.dim)
        for sl in self.slices:
            k = sl.start
            if sl.kind in ("rel_ball", "abs_ball"):
                out[k:k + 3] = self._abs(s, sl.rows[1]) if sl.kind == "abs_ball" else 0.0
            elif sl.kind == "rel_shell":
                out[k:k + 3] = np.array([0.0, 0.0, 0.5 * (sl.lo + sl.hi)])
            elif sl.kind in ("height", "scalar"):
                out[k] = sl.ask if sl.ask is not None else 0.5 * (sl.lo + sl.hi)
            else:
                out[k] = sl.lo
        return out

    def _abs(self, s: Snapshot, r: int) -> np.ndarray:
        """Point row `r` in the frame (absolute without one)."""
        return s.points[r] - s.points[self.origin_row] if self.origin_row is not None else s.points[r]

    def compute_reward(self, achieved: np.ndarray, desired: np.ndarray, info=None) -> np.ndarray:
        """0 where every slice of `achieved` is within its ε of `desired`, else -1. Vectorised, pure."""
        return -(~self.success(achieved, desired)).astype(np.float64)

    def success(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        a, d = np.asarray(achieved, dtype=np.float64), np.asarray(desired, dtype=np.float64)
        ok = None
        for sl in self.slices:
            diff = a[..., sl.start:sl.start + sl.dim] - d[..., sl.start:sl.start + sl.dim]
            dist = np.sqrt((diff * diff).sum(axis=-1))
            r = dist <= sl.tol
            ok = r if ok is None else ok & r
        return ok if ok is not None else np.ones(a.shape[:-1], dtype=bool)

    def describe(self) -> list[dict]:
        return [{"literal": s.literal, "kind": s.kind, "slice": [s.start, s.start + s.dim], "tol": s.tol} for s in self.slices]


def _in_ball(rng: np.random.Generator, r: float) -> np.ndarray:
    if r <= 0:
        return np.zeros(3)
    d = rng.normal(size=3)
    return d / np.linalg.norm(d) * r * rng.uniform() ** (1 / 3)
