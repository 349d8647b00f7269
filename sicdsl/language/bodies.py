"""What a spec's types say about bodies and the gripper, read once for the checker, L⁻¹ and the scene builder.

A declared type is a body of one shape (`box`, `cylinder`, `sphere`, and for fixtures `slab` and `tray`); the
built-in `gripper` takes a few physical properties (`type gripper { finger_force = 20 N }`). Every property has
a default, today's constant, so that a spec that says nothing compiles the scene every shipped skill was
trained in, bit for bit. This module is the one place that turns the props into numbers: the checker holds
the spec's regions against the gripper's workspace, and `compilers/dmc` builds actuators, geoms and the
action's scale from the same values. It lives in the language layer because the checker may not import the
simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

from sicdsl import ir
from sicdsl.language.scenelimits import (
    CONTROL_PERIOD,
    FINGER_FORCE,
    FINGER_RANGE,
    MAX_STEP,
    WORKSPACE_HI,
    WORKSPACE_LO,
)

# Shapes of movable bodies and the properties each needs; fixtures may also be slabs (walls, shelves) and trays.
SHAPE_PROPS: dict[str, tuple[str, ...]] = {
    "box": ("half_size",),
    "cylinder": ("radius", "half_height"),
    "sphere": ("radius",),
    "slab": ("half_extents",),
    "tray": ("half_extents", "wall"),
}
MOVABLE_SHAPES = ("box", "cylinder", "sphere")
FIXTURE_SHAPES = ("box", "slab", "tray")
# The geometric properties, every one a positive length (half_extents: three of them).
GEOMETRY_PROPS = ("half_size", "radius", "half_height", "half_extents", "wall")


@dataclass(frozen=True)
class Geometry:
    """The extent of a type's body, as the checker, L⁻¹ and the scene read it.

    `half_height` is the vertical half extent (a box's `half_size`, a cylinder's `half_height`, a sphere's
    `radius`, a slab's or tray's third half extent): `o.top` and `o.bottom` are the centre plus and minus it.
    `radius` is the horizontal reach of its footprint from the centre that other bodies keep clear of (a
    box's half size, a cylinder's or sphere's radius). `top_half` is how far from the centre a body resting
    on it may sit (0: nothing rests on it, a sphere)."""

    shape: str
    half_height: float
    radius: float
    top_half: float
    fixed: bool = False
    half_extents: tuple[float, float, float] | None = None  # slab and tray: the outer box
    wall: float = 0.0  # tray: wall and floor thickness

    @property
    def supports(self) -> bool:
        """Can another body rest on its top face? A sphere's top is a point."""
        return self.top_half > 0

    def interior(self) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """A tray's interior, relative to its centre: (half extents x, y) inside the walls and (z from, z to),
        from the tray's bottom to its rim (its floor included, so that a body resting on the floor, sunk into it
        by the contact's give, is inside). None for other shapes."""
        if self.shape != "tray" or self.half_extents is None:
            return None
        hx, hy, hz = self.half_extents
        return (hx - self.wall, hy - self.wall), (-hz, hz)


def prop_values(t: ir.TypeDef | None) -> dict[str, object]:
    """A type's properties as numbers, tuples of numbers or strings (what the checker accepted)."""
    out: dict[str, object] = {}
    for p in t.props if t else []:
        v = p.value
        if isinstance(v, str):
            out[p.name] = v
        elif isinstance(v, ir.Vec):
            out[p.name] = tuple(float(ir.const_value(x) or 0.0) for x in v.items)
        elif isinstance(v, ir.Box):
            out[p.name] = v
        elif isinstance(v, ir.Name):
            out[p.name] = v.id
        else:
            c = ir.const_value(v)
            out[p.name] = float(c) if c is not None else None
    return out


def is_fixed(domain: ir.Domain, typ: str) -> bool:
    """Is `typ` declared `fixed = true` (a static body: no joint, no skill moves it)?"""
    return prop_values(domain.types.get(typ)).get("fixed") == "true"


def geometry(domain: ir.Domain, typ: str) -> Geometry:
    """The body of a type (zeros where a property is missing or bad: the checker reports those)."""
    pr = prop_values(domain.types.get(typ))
    shape = pr.get("shape") if isinstance(pr.get("shape"), str) else "box"
    fixed = pr.get("fixed") == "true"
    num = lambda k: pr[k] if isinstance(pr.get(k), float) and pr[k] > 0 else 0.0  # noqa: E731
    if shape == "cylinder":
        r = num("radius")
        return Geometry("cylinder", num("half_height"), r, r, fixed)
    if shape == "sphere":
        r = num("radius")
        return Geometry("sphere", r, r, 0.0, fixed)
    if shape in ("slab", "tray"):
        ext = pr.get("half_extents")
        ext = tuple(ext) if isinstance(ext, tuple) and len(ext) == 3 else (0.0, 0.0, 0.0)
        wall = num("wall") if shape == "tray" else 0.0
        # a tray carries nothing on its rim (bodies go inside); a slab carries bodies on its top face
        return Geometry(shape, ext[2], max(ext[0], ext[1]), min(ext[0], ext[1]) if shape == "slab" else 0.0,
                        fixed, ext, wall)
    h = num("half_size")
    return Geometry("box", h, h, h, fixed)


@dataclass(frozen=True)
class Gripper:
    """The gripper of a spec: its workspace and how one control step moves it.

    `workspace_lo`/`workspace_hi` bound the pinch point (z above the tabletop); `max_step` is how far the
    pinch point's target moves per control step at |action| = 1; `finger_step` is how far each finger's
    target moves per control step at a grip command of ±1 (finger speed × control period, at most the
    finger's travel); `finger_force` is the force limit of each finger's actuator."""

    workspace_lo: tuple[float, float, float] = WORKSPACE_LO
    workspace_hi: tuple[float, float, float] = WORKSPACE_HI
    max_step: float = MAX_STEP
    finger_step: float = FINGER_RANGE
    finger_force: float = FINGER_FORCE

    @property
    def finger_speed(self) -> float:
        """The fingers' target speed at full command, m/s."""
        return self.finger_step / CONTROL_PERIOD

    def describe_workspace(self) -> str:
        """`±35 cm by ±35 cm` for a centred workspace, else the two ranges."""
        parts = []
        for lo, hi in zip(self.workspace_lo[:2], self.workspace_hi[:2]):
            parts.append(f"±{hi * 100:g} cm" if abs(lo + hi) < 1e-12 else f"{lo * 100:g} to {hi * 100:g} cm")
        return " by ".join(parts)


# The gripper's properties and what each one is (a dimension the checker holds its unit against).
GRIPPER_PROPS = {"finger_force": "force", "finger_speed": "speed", "max_step": "length", "workspace": "region"}


def gripper(domain: ir.Domain) -> Gripper:
    """The spec's gripper: `type gripper { ... }` over today's defaults. A property not given keeps today's
    constant itself, not a value recomputed from it, so the default scene and actions are bit for bit today's."""
    t = domain.types.get("gripper")
    if t is None:
        return Gripper()
    pr = prop_values(t)
    kw: dict[str, object] = {}
    pos = lambda k: pr[k] if isinstance(pr.get(k), float) and pr[k] > 0 else None  # noqa: E731
    if pos("finger_force") is not None:
        kw["finger_force"] = pos("finger_force")
    if pos("finger_speed") is not None:
        kw["finger_step"] = min(pos("finger_speed") * CONTROL_PERIOD, FINGER_RANGE)
    if pos("max_step") is not None:
        kw["max_step"] = pos("max_step")
    box = pr.get("workspace")
    if isinstance(box, ir.Box) and len(box.ranges) == 3:
        cs = [(ir.const_value(r.center), ir.const_value(r.half)) for r in box.ranges]
        if all(c is not None and h is not None and h > 0 for c, h in cs):
            kw["workspace_lo"] = tuple(float(c - h) for c, h in cs)
            kw["workspace_hi"] = tuple(float(c + h) for c, h in cs)
    return Gripper(**kw)  # type: ignore[arg-type]


__all__ = ["Geometry", "Gripper", "geometry", "gripper", "is_fixed", "prop_values", "SHAPE_PROPS", "GRIPPER_PROPS",
           "MOVABLE_SHAPES", "FIXTURE_SHAPES", "GEOMETRY_PROPS"]
