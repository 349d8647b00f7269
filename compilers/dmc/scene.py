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
from sicdsl.language import groundings
from sicdsl.language.scenelimits import TABLE_HALF, WORKSPACE_HI, WORKSPACE_LO

TIMESTEP = 0.002          # s, physics step
N_SUBSTEPS = 20           # physics steps per control step: 25 Hz control
MAX_DISPLACEMENT = 0.05   # m per control step at |action| = 1
FINGER_RANGE = 0.05       # m, travel of each finger from the centre line
FINGER_HALF = (0.012, 0.005, 0.025)  # finger pad half extents (x, thickness, height)
PALM_HALF = (0.02, 0.065, 0.01)
GRIP_KP, GRIP_DAMPING = 3000.0, 60.0  # reaches ~4.7 cm of a 5 cm step in one control step, no overshoot
FINGER_KP, FINGER_DAMPING = 200.0, 4.0


@dataclass(frozen=True)
class BodySpec:
    name: str
    type: str
    half_size: float
    mass: float
    friction: float
    color: tuple[float, float, float, float]


def type_props(domain: ir.Domain, typ: str) -> dict[str, object]:
    t = domain.types[typ]
    out: dict[str, object] = {}
    for p in t.props:
        if isinstance(p.value, ir.Vec):
            out[p.name] = tuple(float(groundings.const_value(x)) for x in p.value.items)
        elif isinstance(p.value, str):
            out[p.name] = p.value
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


def body_specs(domain: ir.Domain, task: ir.Task) -> list[BodySpec]:
    specs = []
    seen: dict[str, int] = {}
    for o in task.objects:
        if o.type == "gripper":
            continue
        pr = type_props(domain, o.type)
        color = tuple(pr.get("color", (0.8, 0.3, 0.2, 1.0)))
        if len(color) == 3:
            color = color + (1.0,)
        color = _shade(color, seen.get(o.type, 0))
        seen[o.type] = seen.get(o.type, 0) + 1
        specs.append(BodySpec(o.name, o.type, float(pr["half_size"]), float(pr.get("mass", 0.1)),
                              float(pr.get("friction", 1.0)), color))  # type: ignore[arg-type]
    return specs


def gripper_name(task: ir.Task) -> str:
    return next(o.name for o in task.objects if o.type == "gripper")


def build_scene(domain: ir.Domain, task: ir.Task) -> mjcf.RootElement:
    """The MJCF model of `task`'s scene."""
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
                 range=(WORKSPACE_LO[i], WORKSPACE_HI[i]), limited=True)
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
                          ctrlrange=(WORKSPACE_LO["xyz".index(name)], WORKSPACE_HI["xyz".index(name)]), ctrllimited=True)
    for side in ("left", "right"):
        root.actuator.add("position", name=f"{g}_{side}_finger", joint=f"{g}_{side}_finger", kp=FINGER_KP,
                          ctrlrange=(0, FINGER_RANGE), ctrllimited=True, forcerange=(-6, 6), forcelimited=True)

    for k, b in enumerate(body_specs(domain, task)):
        x = -0.3 + 0.6 * k / max(1, len(task.objects))
        body = wb.add("body", name=b.name, pos=(x, 0.35, b.half_size))
        body.add("freejoint", name=b.name)
        body.add("geom", name=b.name, type="box", size=(b.half_size,) * 3, mass=b.mass,
                 friction=(b.friction, 0.005, 0.0001), rgba=b.color, condim=4)
        wb.add("site", name=f"goal_{b.name}", type="box", pos=(x, 0.35, b.half_size + 0.3), size=(b.half_size,) * 3,
               rgba=b.color[:3] + (0.25,), group=1)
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
