"""The interpreter of grounding expressions over a Snapshot (no `eval`).

Used for groundings outside constraint form (an `or`, two terms compared) and
for scalar terms; the common forms are compiled in labelling.py.
"""

from __future__ import annotations

import numpy as np

from compilers.dmc.state import POINT_ATTRS, SceneIndex, Snapshot
from sicdsl import ir


def evaluate(e, sub: dict[str, str], s: Snapshot, idx: SceneIndex):
    """Value of `e` with parameters bound by `sub`: a float, a 3-vector, a bool or a body reference."""
    if isinstance(e, ir.Num):
        return e.value
    if isinstance(e, ir.Vec):
        return np.array([float(evaluate(x, sub, s, idx)) for x in e.items])
    if isinstance(e, ir.Name):
        if e.id in ("any", "table"):
            return ("body", e.id, None)
        return ("body", sub.get(e.id, e.id), None)
    if isinstance(e, ir.Attr):
        base = evaluate(e.base, sub, s, idx)
        if isinstance(base, tuple):
            name = base[1]
            ent = idx.entity[name]
            if e.attr in POINT_ATTRS:
                return s.point(ent, e.attr)
            if e.attr == "vel":
                return s.vel[ent]
            if e.attr == "angvel":
                return s.angvel[ent]
            if e.attr == "opening":
                return float(s.fingers.sum())
            if e.attr in ("half_size", "half_height"):  # the vertical half extent
                return float(idx.half[ent])
            if e.attr == "radius":
                return float(idx.radius[ent])
            if e.attr == "mass":
                return float(next(b.mass for b in idx.bodies if b.name == name))
            if e.attr in ("up", "tilt"):
                w, x, y, z = s.quat[ent]
                up = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
                return up if e.attr == "up" else float(np.arccos(np.clip(up[2], -1.0, 1.0)))
            return ("body", name, e.attr)  # a body part: left_finger, right_finger
        return float(base["xyz".index(e.attr)])
    if isinstance(e, ir.Call):
        f = e.func
        if f == "contact":
            a, b = (evaluate(x, sub, s, idx) for x in e.args)
            pa = _parts(a, idx, None)
            pb = _parts(b, idx, pa)
            return bool(s.contacts[np.ix_(pa, pb)].any()) if pa and pb else False
        if f == "inside":  # a point within the interior of a fixture of the named type (a tray)
            p = evaluate(e.args[0], sub, s, idx)
            p = s.point(idx.entity[p[1]], "pos") if isinstance(p, tuple) else np.asarray(p)
            kind = e.args[1].id if isinstance(e.args[1], ir.Name) else ""
            return any(bool(np.all(p >= lo) and np.all(p <= hi)) for lo, hi in idx.interiors.get(kind, []))
        args = [evaluate(x, sub, s, idx) for x in e.args]
        args = [s.point(idx.entity[a[1]], "pos") if isinstance(a, tuple) else a for a in args]
        if f == "distance":
            return float(np.linalg.norm(np.asarray(args[0]) - np.asarray(args[1])))
        if f == "height":
            return float(np.asarray(args[0])[2])
        if f == "norm":
            return float(np.linalg.norm(args[0]))
        if f == "abs":
            return abs(args[0])
        if f == "min":
            return min(args)
        if f == "max":
            return max(args)
        if f == "dot":
            return float(np.dot(args[0], args[1]))
        raise ValueError(f"unknown function {f}")
    if isinstance(e, ir.BinOp):
        a, b = evaluate(e.left, sub, s, idx), evaluate(e.right, sub, s, idx)
        return {"+": lambda: a + b, "-": lambda: a - b, "*": lambda: a * b, "/": lambda: a / b}[e.op]()
    if isinstance(e, ir.Neg):
        return -evaluate(e.operand, sub, s, idx)
    if isinstance(e, ir.Compare):
        a, b = evaluate(e.left, sub, s, idx), evaluate(e.right, sub, s, idx)
        return {"<=": a <= b, ">=": a >= b, "<": a < b, ">": a > b, "==": a == b, "!=": a != b}[e.op]
    if isinstance(e, ir.BoolOp):
        a = bool(evaluate(e.left, sub, s, idx))
        if e.op == "and":
            return a and bool(evaluate(e.right, sub, s, idx))
        return a or bool(evaluate(e.right, sub, s, idx))
    if isinstance(e, ir.Not):
        return not bool(evaluate(e.operand, sub, s, idx))
    raise AssertionError(e)


def _parts(ref, idx: SceneIndex, other: list[int] | None) -> list[int]:
    _, name, part = ref
    if name == "table":
        return [0]
    if name == "any":
        own = set()
        if other is not None:
            for n in idx.names:
                if set(idx.parts_of(n, None)) & set(other):
                    own |= set(idx.parts_of(n, None))
        return sorted(idx.object_parts() - own)
    return idx.parts_of(name, part)
