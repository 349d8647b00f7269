"""The sizes of a skill's observation and goal vectors, with no scene: what a trained policy must match.

A loaded policy is checked against the operator it is bound to; these functions answer from the operator,
the predicates' groundings and their goal-encoding fields alone, so loading a skill set compiles no scene and
imports no simulator. `compilers/dmc/encoding.py` builds the goal vectors themselves on the same layout.
"""

from __future__ import annotations

from sicdsl import ir
from sicdsl.errors import SicError
from sicdsl.language import groundings
from sicdsl.language.formulas import literal_str

GRIPPER_OBS = 10  # pinch point position 3, its velocity 3, finger positions 2, finger velocities 2
OBJECT_OBS = 15   # position 3, rotation vector 3, linear velocity 3, angular velocity 3, position - gripper 3


class EncodingError(SicError):
    """An effect literal whose grounding has no goal encoding, or whose encoding fields contradict it."""


def observed_objects(op: ir.Operator) -> int:
    """How many objects a skill of `op` observes: its bound objects, plus each context slot's `max`."""
    return sum(1 for p in op.params if p.type != "gripper") + sum(s.max for s in op.context)


def observation_size(op: ir.Operator) -> int:
    """The length of a skill's observation vector."""
    return GRIPPER_OBS + OBJECT_OBS * observed_objects(op)


def _prop(pred: ir.Predicate, name: str):
    for p in pred.encoding:
        if p.name == name:
            return p.value if isinstance(p.value, str) else float(groundings.const_value(p.value))
    return None


def literal_constraints(domain: ir.Domain, literals: list[tuple[str, tuple[str, ...], bool]]):
    """(text, predicate, binding, constraints, positive) of each literal that gets a slice of the goal vector:
    a negated literal implied by a positive one (close_to excludes away_from) gets none."""
    cons = {}
    for pred_name, args, positive in literals:
        pred = domain.predicates[pred_name]
        cs = groundings.constraints(pred.grounding, {p.name: a for p, a in zip(pred.params, args)}) if pred.grounding else None
        cons[(pred_name, args, positive)] = (pred, cs)
    positives = [cs for (_, _, pos), (_, cs) in cons.items() if pos and cs]
    for (pred_name, args, positive), (pred, cs) in cons.items():
        text = literal_str((pred_name, args, positive))
        if cs is None:
            raise EncodingError(f"effect `{text}` has no goal encoding: the grounding of `{pred_name}` is not a conjunction "
                                "of distance, height, scalar and contact conditions")
        if not positive:
            if any(groundings.mutually_exclusive(p, cs) for p in positives):
                continue  # implied by a positive effect
            if len(cs) != 1 or groundings.negate(cs[0]) is None:
                raise EncodingError(f"effect `{text}` has no goal encoding: only the negation of a single condition can be encoded")
            cs = [groundings.negate(cs[0])]
        yield text, pred, {p.name: a for p, a in zip(pred.params, args)}, cs, positive


def slice_shape(text: str, c: groundings.Constraint, tol_o: float | None, frame_o: str | None) -> tuple[str, int, float]:
    """(kind, size, tolerance) of one constraint's slice: what the goal vector's layout depends on."""
    if isinstance(c, groundings.Distance):
        r = c.range
        a, b = c.a, c.b
        if a.attr == "goal" and b.attr != "goal":
            a, b = b, a
        frame = frame_o or ("absolute" if b.attr == "goal" else "relative")
        if r.hi != groundings.INF and r.lo <= 0:
            return ("abs_ball" if frame == "absolute" else "rel_ball"), 3, tol_o or min(0.05, r.hi)
        if r.hi == groundings.INF:
            return "rel_shell", 3, tol_o or 0.05
        raise EncodingError(f"effect `{text}`: a distance band ({r}) has no default goal encoding")
    if isinstance(c, groundings.Inside):
        raise EncodingError(f"effect `{text}` has no goal encoding: `inside` is a region, not a point a skill can be asked "
                            "for; make the skill's effect a goal position in the tray (`in_goal(o)` with a layout there) "
                            "and `inside` a side effect")
    if isinstance(c, (groundings.Height, groundings.Scalar)):
        return ("height" if isinstance(c, groundings.Height) else "scalar"), 1, tol_o or groundings.DEFAULT_TOL[
            "height" if isinstance(c, groundings.Height) else "scalar"]
    return "contact", 1, 0.5


def goal_layout(domain: ir.Domain, literals: list[tuple[str, tuple[str, ...], bool]]) -> list[dict]:
    """The goal vector's slices for `literals` (as `GoalEncoding.describe()` gives them), with no scene: what a
    trained policy's goal input must match."""
    out, start = [], 0
    for text, pred, _, cs, _ in literal_constraints(domain, literals):
        for c in cs:
            kind, dim, tol = slice_shape(text, c, _prop(pred, "tol"), _prop(pred, "frame"))
            out.append({"literal": text, "kind": kind, "slice": [start, start + dim], "tol": tol})
            start += dim
    return out


