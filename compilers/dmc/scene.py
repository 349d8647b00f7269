"""Checked spec + task -> MJCF scene, built in code with `dm_control.mjcf`.

The scene: a table whose top is the plane z = 0, a floating two-finger
gripper (Fetch-like: x/y/z slide joints and two finger slides, all driven by
position actuators, gravity compensated), one free body per task object with
the size, mass, friction and colour of its type, and a transparent goal
marker (a site, so it has no physics) per object. Bodies, joints and sites are
named after the spec's objects: `a`, `goal_a`, `grip`, `grip_left_finger`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from dm_control import mjcf

from sicdsl import ir
from sicdsl.language import bodies, groundings
from sicdsl.language.scenelimits import (  # noqa: F401 - re-exported: the scene's constants
    FINGER_FORCE,
    FINGER_RANGE,
    N_SUBSTEPS,
    TABLE_HALF,
    TIMESTEP,
    WORKSPACE_HI,
    WORKSPACE_LO,
)
from sicdsl.language.scenelimits import MAX_STEP as MAX_DISPLACEMENT  # noqa: F401 - default step

FINGER_HALF = (0.012, 0.005, 0.025)  # finger pad half extents (x, thickness, height)
PALM_HALF = (0.02, 0.065, 0.01)
GRIP_KP, GRIP_DAMPING = 3000.0, 60.0  # reaches ~4.7 cm of a 5 cm step in one control step, no overshoot
FINGER_KP, FINGER_DAMPING = 200.0, 4.0


@dataclass(frozen=True)
class BodySpec:
    """One object's body. `half_size` is its vertical half extent (what `o.top` and `o.bottom` add to its centre),
    `radius` the reach of its footprint; `geometry` says its shape."""

    name: str
    type: str
    half_size: float
    mass: float
    friction: float
    color: tuple[float, float, float, float]
    geometry: bodies.Geometry | None = None

    @property
    def shape(self) -> str:
        return self.geometry.shape if self.geometry is not None else "box"

    @property
    def radius(self) -> float:
        return self.geometry.radius if self.geometry is not None else self.half_size


def type_props(domain: ir.Domain, typ: str) -> dict[str, object]:
    t = domain.types[typ]
    out: dict[str, object] = {}
    for p in t.props:
        if isinstance(p.value, ir.Vec):
            out[p.name] = tuple(float(groundings.const_value(x)) for x in p.value.items)
        elif isinstance(p.value, str):
            out[p.name] = p.value
        elif isinstance(p.value, (ir.Name, ir.Box)):  # `fixed = true`; the gripper's workspace
            out[p.name] = p.value.id if isinstance(p.value, ir.Name) else p.value
        else:
            out[p.name] = float(groundings.const_value(p.value))
    return out


def _shade(color: tuple[float, ...], k: int) -> tuple[float, ...]:
    """The k-th object of a type gets the type's colour with its hue turned, so objects can be told apart."""
    import colorsys

    if k == 0:
        return color
    h, lum, sat = colorsys.rgb_to_hls(*color[:3])
    r, g, b = colorsys.hls_to_rgb((h + 0.17 * k) % 1.0, lum, sat)
    return (r, g, b) + tuple(color[3:])


def body_specs(domain: ir.Domain, task: ir.Task, fixed: bool = False) -> list[BodySpec]:
    """The task's movable bodies in declaration order (with `fixed`, its fixtures instead)."""
    specs = []
    seen: dict[str, int] = {}
    for o in task.objects:
        if o.type == "gripper" or bodies.is_fixed(domain, o.type) != fixed:
            continue
        pr = type_props(domain, o.type)
        color = tuple(pr.get("color", (0.8, 0.3, 0.2, 1.0)))
        if len(color) == 3:
            color = color + (1.0,)
        color = _shade(color, seen.get(o.type, 0))
        seen[o.type] = seen.get(o.type, 0) + 1
        geo = bodies.geometry(domain, o.type)
        specs.append(BodySpec(o.name, o.type, geo.half_height, float(pr.get("mass", 0.1)),
                              float(pr.get("friction", 1.0)), color, geo))  # type: ignore[arg-type]
    return specs


def _geom_size(geo: bodies.Geometry) -> tuple[float, ...]:
    """MuJoCo's `size` of a movable body's geom: a box's three half extents, a cylinder's radius and half
    height, a sphere's radius."""
    if geo.shape == "cylinder":
        return (geo.radius, geo.half_height)
    if geo.shape == "sphere":
        return (geo.radius,)
    return (geo.half_height,) * 3


def fixture_position(task: ir.Task, name: str, half_height: float) -> tuple[float, float, float]:
    """Where `place F at (x, y)` puts fixture F: its centre above (x, y), its bottom on the table."""
    for s in task.init:
        if isinstance(s, ir.PlaceAt) and name in s.objects:
            x, y = (float(groundings.const_value(v) or 0.0) for v in s.pos.items[:2])
            return (x, y, half_height)
    return (0.0, 0.0, half_height)


def _add_fixture(wb, task: ir.Task, b: BodySpec) -> None:
    """A static body (no joint): a slab is one box geom; a tray a floor and four walls, named `F`, `F_wall1`..;
    every geom of a fixture counts as that fixture in contacts."""
    geo = b.geometry
    assert geo is not None
    body = wb.add("body", name=b.name, pos=fixture_position(task, b.name, geo.half_height))
    kw = dict(friction=(b.friction, 0.005, 0.0001), rgba=b.color, condim=4)
    hx, hy, hz = geo.half_extents or (geo.radius, geo.radius, geo.half_height)
    if geo.shape == "cylinder":
        body.add("geom", name=b.name, type="cylinder", size=(geo.radius, geo.half_height), **kw)
    elif geo.shape != "tray":
        body.add("geom", name=b.name, type="box", size=(hx, hy, hz), **kw)
    else:
        w = geo.wall
        body.add("geom", name=b.name, type="box", pos=(0, 0, -hz + w / 2), size=(hx, hy, w / 2), **kw)
        for k, (pos, size) in enumerate((((hx - w / 2, 0, 0), (w / 2, hy, hz)), ((-hx + w / 2, 0, 0), (w / 2, hy, hz)),
                                         ((0, hy - w / 2, 0), (hx - w, w / 2, hz)), ((0, -hy + w / 2, 0), (hx - w, w / 2, hz)))):
            body.add("geom", name=f"{b.name}_wall{k + 1}", type="box", pos=pos, size=size, **kw)


def gripper_name(task: ir.Task) -> str:
    return next(o.name for o in task.objects if o.type == "gripper")


def build_scene(domain: ir.Domain, task: ir.Task) -> mjcf.RootElement:
    """The MJCF model of `task`'s scene, its gripper as the spec's `type gripper` says (today's by default)."""
    gs = bodies.gripper(domain)
    lo, hi = gs.workspace_lo, gs.workspace_hi
    root = mjcf.RootElement(model=f"{domain.name}_{task.name}")
    root.option.timestep = TIMESTEP
    root.option.cone = "elliptic"
    root.option.impratio = 10  # stiffer friction: grasps hold without slip
    root.compiler.angle = "radian"
    root.visual.headlight.ambient = (0.4, 0.4, 0.4)
    getattr(root.visual, "global").offwidth = 640
    getattr(root.visual, "global").offheight = 480
    root.asset.add("texture", name="grid", type="2d", builtin="checker", rgb1=(0.2, 0.3, 0.4), rgb2=(0.1, 0.2, 0.3),
                   width=256, height=256)
    root.asset.add("material", name="grid", texture="grid", texrepeat=(8, 8), reflectance=0.1)
    wb = root.worldbody
    wb.add("light", name="top", pos=(0, 0, 1.5), dir=(0, 0, -1), diffuse=(0.7, 0.7, 0.7))
    wb.add("camera", name="overview", pos=(0.0, -0.62, 0.62), xyaxes=(1, 0, 0, 0, 0.72, 0.69))
    wb.add("camera", name="side", pos=(0.75, 0.0, 0.35), xyaxes=(0, 1, 0, -0.35, 0, 0.94))
    wb.add("geom", name="floor", type="plane", pos=(0, 0, -0.6), size=(2, 2, 0.1), material="grid")
    wb.add("geom", name="table", type="box", pos=(0, 0, -TABLE_HALF[2]), size=TABLE_HALF, rgba=(0.55, 0.45, 0.35, 1),
           friction=(1.0, 0.005, 0.0001))

    g = gripper_name(task)
    # at the origin, so the slide joints' positions are the pinch point's world coordinates
    grip = wb.add("body", name=g, pos=(0, 0, 0), gravcomp=1)
    for i, name in enumerate("xyz"):
        axis = tuple(float(i == k) for k in range(3))
        grip.add("joint", name=f"{g}_{name}", type="slide", axis=axis, damping=GRIP_DAMPING,
                 range=(lo[i], hi[i]), limited=True)
    grip.add("geom", name=f"{g}_palm", type="box", pos=(0, 0, FINGER_HALF[2] + PALM_HALF[2]), size=PALM_HALF,
             mass=0.3, rgba=(0.3, 0.3, 0.35, 1))
    grip.add("site", name=f"{g}_pinch", pos=(0, 0, 0), size=(0.006,), rgba=(1, 1, 0, 0.8))
    for side, sign in (("left", 1), ("right", -1)):
        f = grip.add("body", name=f"{g}_{side}_finger", pos=(0, 0, 0), gravcomp=1)
        f.add("joint", name=f"{g}_{side}_finger", type="slide", axis=(0, sign, 0), range=(0, FINGER_RANGE),
              limited=True, damping=FINGER_DAMPING)
        f.add("geom", name=f"{g}_{side}_finger", type="box", pos=(0, sign * FINGER_HALF[1], 0), size=FINGER_HALF,
              mass=0.05, friction=(1.5, 0.01, 0.0001), rgba=(0.4, 0.4, 0.45, 1), condim=4)
    root.contact.add("exclude", body1=f"{g}_left_finger", body2=f"{g}_right_finger")

    for name in "xyz":
        root.actuator.add("position", name=f"{g}_{name}", joint=f"{g}_{name}", kp=GRIP_KP,
                          ctrlrange=(lo["xyz".index(name)], hi["xyz".index(name)]), ctrllimited=True)
    for side in ("left", "right"):
        root.actuator.add("position", name=f"{g}_{side}_finger", joint=f"{g}_{side}_finger", kp=FINGER_KP,
                          ctrlrange=(0, FINGER_RANGE), ctrllimited=True, forcerange=(-gs.finger_force, gs.finger_force), forcelimited=True)

    for k, b in enumerate(body_specs(domain, task)):
        x = -0.3 + 0.6 * k / max(1, len(task.objects))
        body = wb.add("body", name=b.name, pos=(x, 0.35, b.half_size))
        body.add("freejoint", name=b.name)
        geo = b.geometry or bodies.Geometry("box", b.half_size, b.half_size, b.half_size)
        size = _geom_size(geo)
        # a sphere rolls: its rolling friction needs the full contact model (condim 6)
        body.add("geom", name=b.name, type=geo.shape, size=size, mass=b.mass,
                 friction=(b.friction, 0.005, 0.0001), rgba=b.color, condim=6 if geo.shape == "sphere" else 4)
        wb.add("site", name=f"goal_{b.name}", type=geo.shape, pos=(x, 0.35, b.half_size + 0.3), size=size,
               rgba=b.color[:3] + (0.25,), group=1)
    for b in body_specs(domain, task, fixed=True):
        _add_fixture(wb, task, b)
    return root


def write_scenes(domain: ir.Domain, out: str | os.PathLike) -> list[Path]:
    """One self-contained `<Task>.xml` per task under `out`, in the spec's task order: each loads in MuJoCo on
    its own (`mujoco.MjModel.from_xml_path`, or MuJoCo's viewer)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for t in domain.tasks.values():
        p = out / f"{t.name}.xml"
        p.write_text(build_scene(domain, t).to_xml_string())
        written.append(p)
    return written
