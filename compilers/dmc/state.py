"""Reading the physical state of a compiled scene: indices, snapshots, observations.

`SceneIndex` maps the spec's names to model ids once; `Snapshot` reads what
groundings and observations need from `physics.data` in a few vectorised
gathers per step.

Entities are numbered: 0 is the gripper, 1..n the task's bodies in declaration
order. Contact "parts" are the table, each body, and the gripper's palm, left
and right finger.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from compilers.dmc.layout import GRIPPER_OBS, OBJECT_OBS  # re-exported: the observation's layout
from compilers.dmc.scene import FINGER_RANGE, body_specs, fixture_position, gripper_name
from sicdsl import ir

POINT_ATTRS = ("pos", "goal", "bottom", "top")
GRIPPER_PARTS = ("palm", "left_finger", "right_finger")


class SceneIndex:
    """Model ids and qpos/qvel addresses of one task's scene, by spec name."""

    def __init__(self, physics, domain: ir.Domain, task: ir.Task):
        m = physics.model
        self.task = task
        self.grip = gripper_name(task)
        self.bodies = body_specs(domain, task)
        self.names = [self.grip] + [b.name for b in self.bodies]
        self.entity = {n: i for i, n in enumerate(self.names)}
        self.types = {o.name: o.type for o in task.objects}
        self.half = np.array([0.0] + [b.half_size for b in self.bodies])  # vertical half extents
        self.radius = np.array([0.0] + [b.radius for b in self.bodies])   # horizontal reach of each footprint
        # how each entity's rotation is observed (its shape); a scene of cubes alone needs none of it
        self.shapes: tuple[str, ...] = () if all(b.shape == "box" for b in self.bodies) else \
            ("gripper",) + tuple(b.shape for b in self.bodies)
        self.fixtures = body_specs(domain, task, fixed=True)  # static bodies: contact parts, never entities
        self.body_ids = np.array([m.name2id(b.name, "body") for b in self.bodies], dtype=int)
        self.pinch_site = m.name2id(f"{self.grip}_pinch", "site")
        self.goal_sites = np.array([m.name2id(f"goal_{b.name}", "site") for b in self.bodies], dtype=int)
        jadr = lambda j: int(m.jnt_qposadr[m.name2id(j, "joint")])  # noqa: E731
        vadr = lambda j: int(m.jnt_dofadr[m.name2id(j, "joint")])  # noqa: E731
        g = self.grip
        self.grip_qpos = np.array([jadr(f"{g}_{a}") for a in "xyz"])
        self.grip_qvel = np.array([vadr(f"{g}_{a}") for a in "xyz"])
        self.finger_qpos = np.array([jadr(f"{g}_{s}_finger") for s in ("left", "right")])
        self.finger_qvel = np.array([vadr(f"{g}_{s}_finger") for s in ("left", "right")])
        self.free_qpos = np.array([jadr(b.name) for b in self.bodies], dtype=int)
        self.free_qvel = np.array([vadr(b.name) for b in self.bodies], dtype=int)
        # contact parts
        self.parts = ["table"] + [b.name for b in self.bodies] + [f"{g}.{p}" for p in GRIPPER_PARTS] + \
            [f.name for f in self.fixtures]
        self.part = {p: i for i, p in enumerate(self.parts)}
        geom2part = np.full(m.ngeom, -1, dtype=int)
        geom2part[m.name2id("table", "geom")] = 0
        for b in self.bodies:
            geom2part[m.name2id(b.name, "geom")] = self.part[b.name]
        for p in GRIPPER_PARTS:
            geom2part[m.name2id(f"{g}_{p}", "geom")] = self.part[f"{g}.{p}"]
        for f in self.fixtures:  # every geom of a fixture (a tray's floor and walls) is the fixture
            geom2part[m.body_geomadr[m.name2id(f.name, "body")] + np.arange(m.body_geomnum[m.name2id(f.name, "body")])] = \
                self.part[f.name]
        self.fixture_types = {f.type for f in self.fixtures}
        # each tray fixture's interior in world coordinates, by type: (lo corner, hi corner), for `inside(o, T)`
        self.interiors: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        for f in self.fixtures:
            inner = f.geometry.interior() if f.geometry is not None else None
            if inner is not None:
                c = np.array(fixture_position(task, f.name, f.half_size))
                (hx, hy), (z0, z1) = inner
                self.interiors.setdefault(f.type, []).append((c + (-hx, -hy, z0), c + (hx, hy, z1)))
        self.n_object_parts = 1 + len(self.bodies) + len(GRIPPER_PARTS)
        self.n_parts = len(self.parts)
        geom2part[geom2part < 0] = self.n_parts
        self.geom2part = geom2part
        grip_body = m.name2id(g, "body")
        self.entity_bodies = np.concatenate([[grip_body], self.body_ids]).astype(int)
        self.half_up = np.zeros((len(self.names), 3))
        self.half_up[:, 2] = self.half
        self.vel_idx = np.concatenate([self.grip_qvel] + [adr + np.arange(3) for adr in self.free_qvel]).astype(int)
        self.ang_idx = np.concatenate([adr + 3 + np.arange(3) for adr in self.free_qvel] or [np.zeros(0)]).astype(int)
        n = len(self.bodies)
        self._pos_idx = np.arange(1, n + 1)
        self.actuators = {a: m.name2id(f"{g}_{a}", "actuator") for a in ("x", "y", "z", "left_finger", "right_finger")}
        self.ctrl_xyz = np.array([self.actuators[a] for a in "xyz"])
        self.ctrl_fingers = np.array([self.actuators["left_finger"], self.actuators["right_finger"]])

    def parts_of(self, var: str, part: str | None) -> list[int]:
        """Contact parts of an object (all of the gripper's parts for the gripper itself; for a fixture type's
        name, as in `contact(o, wall)`, every fixture of that type)."""
        if var not in self.part and var != self.grip:  # a fixture type (the checker allows no other name): none, if the
            return [self.part[f.name] for f in self.fixtures if f.type == var]  # task has no fixture of it
        if var == self.grip:
            return [self.part[f"{var}.{part}"]] if part else [self.part[f"{var}.{p}"] for p in GRIPPER_PARTS]
        return [self.part[var]]

    def object_parts(self) -> set[int]:
        """Parts that count as `any` object (everything but the table and the fixtures)."""
        return set(range(1, self.n_object_parts))


@dataclass
class Snapshot:
    """The quantities groundings and observations read, for one instant."""

    points: np.ndarray     # (4 * E, 3): pos, goal, bottom, top of every entity, attribute-major
    vel: np.ndarray        # (E, 3) linear velocities
    angvel: np.ndarray     # (E, 3) angular velocities (bodies; 0 for the gripper)
    quat: np.ndarray       # (E, 4)
    fingers: np.ndarray    # (2,) finger positions
    finger_vel: np.ndarray  # (2,)
    contacts: np.ndarray   # (P, P) bool
    n_entities: int
    shapes: tuple[str, ...] = ()  # each entity's shape, for its observed rotation; () when every body is a box

    def point(self, entity: int, attr: str) -> np.ndarray:
        return self.points[POINT_ATTRS.index(attr) * self.n_entities + entity]


def snapshot(physics, idx: SceneIndex, goals: np.ndarray) -> Snapshot:
    """Read a snapshot; `goals` is (E, 3) with the goal position of every entity (nan for the gripper).

    A handful of gathers with index arrays prepared by SceneIndex: this runs every control step.
    """
    d = physics.data.ptr
    pos = d.xpos[idx.entity_bodies]  # the pinch site sits at the gripper body's origin
    points = np.concatenate((pos, goals, pos - idx.half_up, pos + idx.half_up))
    qvel = d.qvel
    vel = qvel[idx.vel_idx].reshape(-1, 3)
    ang = np.zeros_like(vel)
    ang[1:] = qvel[idx.ang_idx].reshape(-1, 3)
    quat = d.xquat[idx.entity_bodies]
    n_parts = idx.n_parts
    contacts = np.zeros((n_parts + 1, n_parts + 1), dtype=bool)  # row/column n_parts collects geoms that are no part (the floor)
    if d.ncon:
        parts = idx.geom2part[d.contact.geom]
        contacts[parts[:, 0], parts[:, 1]] = True
        contacts[parts[:, 1], parts[:, 0]] = True
    return Snapshot(points, vel, ang, quat, d.qpos[idx.finger_qpos], qvel[idx.finger_qvel], contacts[:n_parts, :n_parts],
                    len(idx.names), idx.shapes)


def rotation_vectors(quat: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) -> rotation vectors (axis * angle), angle in [0, pi]."""
    q = np.where(quat[:, :1] < 0, -quat, quat)
    s = np.linalg.norm(q[:, 1:], axis=1)
    angle = 2.0 * np.arctan2(s, q[:, 0])
    scale = np.where(s > 1e-9, angle / np.maximum(s, 1e-12), 2.0)
    return q[:, 1:] * scale[:, None]


def _cube_symmetries() -> np.ndarray:
    """The 48 unit quaternions of the cube's 24 rotational symmetries (each rotation as q and -q)."""
    qs = []
    for i in range(4):  # (±1, 0, 0, 0) and permutations
        for sgn in (1.0, -1.0):
            q = np.zeros(4)
            q[i] = sgn
            qs.append(q)
    for signs in np.ndindex(2, 2, 2, 2):  # (±1/2, ±1/2, ±1/2, ±1/2)
        qs.append(0.5 * np.array([1.0 if b == 0 else -1.0 for b in signs]))
    r = 1.0 / np.sqrt(2.0)
    for i in range(4):  # (±1/√2, ±1/√2, 0, 0) and permutations
        for j in range(i + 1, 4):
            for si in (1.0, -1.0):
                for sj in (1.0, -1.0):
                    q = np.zeros(4)
                    q[i], q[j] = si * r, sj * r
                    qs.append(q)
    return np.array(qs)


CUBE_SYMMETRIES = _cube_symmetries()
_CONJ = np.array([1.0, -1.0, -1.0, -1.0])
_FAST_W = float(np.cos(np.pi / 8))  # |w| of a 45° turn; the smallest turn that is a symmetry is 90°


def canonical_cube_quat(q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """The orientation equivalent to `q` under the cube's symmetries that is closest to the identity.

    A cube turned 90° about a face axis is the same cube: a skill should not see it as rotated. Right
    multiplication rotates about the cube's own axes; the symmetry maximising |w| of the product is found
    with one 48x4 product, since w(q ⊗ s) = (q.w, -q.x, -q.y, -q.z) · s.
    """
    out = np.empty(4) if out is None else out
    if abs(q[0]) >= _FAST_W:  # turned less than 45°: every other symmetry is at least 45° farther
        out[:] = q
    else:
        w = CUBE_SYMMETRIES @ (q * _CONJ)
        mujoco.mju_mulQuat(out, q, CUBE_SYMMETRIES[int(np.argmax(np.abs(w)))])
    if out[0] < 0:
        out *= -1.0
    return out


def cylinder_rotation(q: np.ndarray, out: np.ndarray) -> np.ndarray:
    """A cylinder's observed rotation: the rotation vector of the shortest turn that takes the vertical to its
    axis, the axis taken in the direction closer to up. A cylinder turned about its axis, or end over end, is
    the same cylinder, so neither turn is observed; its tilt is."""
    w, x, y, z = q
    u = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])  # the body's z axis
    if u[2] < 0:
        u = -u
    s = float(np.hypot(u[0], u[1]))
    angle = float(np.arctan2(s, u[2]))
    if s < 1e-12:
        out[:] = 0.0
    else:
        out[:] = np.array([-u[1], u[0], 0.0]) * (angle / s)
    return out


def write_obs(s: Snapshot, entities: list[int], out: np.ndarray) -> np.ndarray:
    """Gripper (10) then 15 numbers per entity into `out`; an entity of -1 is an empty slot (zeros).

    A box's rotation is that of its orientation closest to upright under the cube's symmetries
    (`canonical_cube_quat`): a cube a skill placed turned by 90° looks like one that was never turned. A
    cylinder's is its tilt (`cylinder_rotation`), a sphere's is zero (every turn of it looks alike; its angular
    velocity is still observed), so every object takes the same 15 numbers.
    Slices of a preallocated array and mju_quat2Vel per body: cheaper than stacking arrays at this size.
    """
    out[0:3] = s.points[0]
    out[3:6] = s.vel[0]
    out[6:8] = s.fingers
    out[8:10] = s.finger_vel
    k = GRIPPER_OBS
    g = s.points[0]
    q = np.empty(4)
    for e in entities:
        if e < 0:
            out[k:k + OBJECT_OBS] = 0.0
        else:
            p = s.points[e]
            out[k:k + 3] = p
            shape = s.shapes[e] if s.shapes else "box"
            if shape == "box":
                mujoco.mju_quat2Vel(out[k + 3:k + 6], canonical_cube_quat(s.quat[e], q), 1.0)
            elif shape == "cylinder":
                cylinder_rotation(s.quat[e], out[k + 3:k + 6])
            else:
                out[k + 3:k + 6] = 0.0
            out[k + 6:k + 9] = s.vel[e]
            out[k + 9:k + 12] = s.angvel[e]
            out[k + 12:k + 15] = p - g
        k += OBJECT_OBS
    return out


__all__ = ["SceneIndex", "Snapshot", "snapshot", "write_obs", "rotation_vectors", "canonical_cube_quat", "cylinder_rotation",
           "CUBE_SYMMETRIES", "GRIPPER_OBS", "OBJECT_OBS",
           "FINGER_RANGE"]
