"""Initial scenes, goal layouts and L⁻¹: ground literals -> a physical state.

`SceneSampler.sample_scene` draws a task's init scene and goal layout by
rejection (separations, clearances). `realise` turns a set of ground literals
into a state. What it does is read off each literal's grounding constraints,
not its predicate's name:

- `distance(o.pos, o.goal) <= r`       -> o is put at its goal (objects in layout order, supports first)
- `contact(g.left_finger, o)` and `contact(g.right_finger, o)` -> a grasp: o between the pads, fingers closed
- `height(o.pos) >= h` for a grasped o   -> the gripper lifts it to h + 2..12 cm
- `distance(g.pos, o.pos) <= r`        -> the pinch point is put within 0.7 r of o, above its centre, fingers open
  (also for `not far_from(g, o)`, `distance(g.pos, o.pos) >= r` negated)
- everything else (other negations, far-from) is met by the init sampler's clearances and checked.

Then the scene settles with the gripper holding still, L labels it, and every
literal is checked; the attempt is retried within a budget, and a literal
that never held is named in the error with how often it held.
"""

from __future__ import annotations

import itertools
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from compilers.dmc.labelling import Labeller, fluent_str
from compilers.dmc.scene import FINGER_RANGE, MAX_DISPLACEMENT, N_SUBSTEPS, body_specs, fixture_position
from compilers.dmc.state import SceneIndex, snapshot
from sicdsl import ir
from sicdsl.errors import SicError
from sicdsl.language import bodies, groundings
from sicdsl.language.formulas import GroundLiteral, literal_str


class SamplerError(SicError):
    """A scene or a set of literals could not be realised within the budget."""


@dataclass
class Placement:
    positions: dict[str, np.ndarray]
    grip: np.ndarray
    fingers: float = FINGER_RANGE          # finger target per side (open)
    goals: dict[str, np.ndarray] = field(default_factory=dict)
    grasped: str | None = None
    quats: dict[str, np.ndarray] = field(default_factory=dict)  # bodies turned about the vertical (others upright)
    support: dict[str, str] = field(default_factory=dict)       # body -> the body it was placed on

    def copy(self) -> "Placement":
        """A copy whose positions, gripper, orientations and supports can be edited; goals are shared."""
        return Placement(positions={k: v.copy() for k, v in self.positions.items()}, grip=self.grip.copy(),
                         fingers=self.fingers, goals=self.goals, grasped=self.grasped,
                         quats={k: v.copy() for k, v in self.quats.items()}, support=dict(self.support))

    def carry(self, base: str, delta: np.ndarray) -> None:
        """Move every body resting on `base` (and on those, up the stack) by `delta`, as `base` was moved."""
        for top, under in self.support.items():
            if under == base and top in self.positions:
                self.positions[top] = self.positions[top] + delta
                self.carry(top, delta)


def _number(e) -> float:
    return float(groundings.const_value(e))


def _box_sample(rng: np.random.Generator, box: ir.Box) -> np.ndarray:
    return np.array([_number(r.center) + rng.uniform(-1, 1) * _number(r.half) for r in box.ranges])


def _yaw_quat(rng: np.random.Generator, r: ir.Range) -> np.ndarray:
    """A turn about the vertical drawn uniformly from the range, as a unit quaternion (w, x, y, z)."""
    yaw = _number(r.center) + rng.uniform(-1, 1) * _number(r.half)
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _rotate_xy(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """`v` (x, y) turned by the yaw of quaternion `q` about the vertical."""
    yaw = 2.0 * np.arctan2(q[3], q[0])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


class SceneSampler:
    def __init__(self, domain: ir.Domain, task: ir.Task, idx: SceneIndex, labeller: Labeller,
                 settle_steps: int = 10, settle_tolerance: float = 0.01, attempts: int = 50):
        self.domain, self.task, self.idx, self.L = domain, task, idx, labeller
        self.settle_steps = settle_steps
        self.settle_tolerance = settle_tolerance
        self.attempts = attempts
        self.half = {b.name: b.half_size for b in idx.bodies}  # vertical half extents: a resting centre's height
        self.radius = {b.name: b.radius for b in idx.bodies}  # horizontal reach from the centre
        self.shape = {b.name: b.shape for b in idx.bodies}
        # the radius a body's footprint keeps from others: its half size, or a box's half diagonal once turned
        self.footprint = dict(self.radius)
        for s in task.init:
            if not isinstance(s, ir.PlaceFree) and s.yaw is not None:
                for n in s.objects:
                    if self.shape.get(n) == "box":
                        self.footprint[n] = self.half[n] * np.sqrt(2.0)
        gs = bodies.gripper(domain)
        self.workspace = (np.array(gs.workspace_lo), np.array(gs.workspace_hi))
        # fixtures stand where the task put them; bodies are not drawn into their footprint (x, y, half x, half y)
        self.fixtures = []
        self.fixture_top: dict[str, np.ndarray] = {}  # fixture -> the centre of its top face (a shelf's)
        for b in body_specs(domain, task, fixed=True):
            x, y, z = fixture_position(task, b.name, b.half_size)
            ext = b.geometry.half_extents if b.geometry and b.geometry.half_extents else (b.radius, b.radius, 0.0)
            self.fixtures.append((x, y, ext[0], ext[1]))
            self.fixture_top[b.name] = np.array([x, y, z + b.half_size])
        self.layout_order = [s.obj for s in task.layout if not isinstance(s, ir.LayoutSeparation)]
        self.stats = Counter()  # realise(): attempts and accepted states, for the sampler benchmark

    # ---- task scene ---------------------------------------------------------
    def sample_scene(self, rng: np.random.Generator, tries: int = 2000) -> Placement:
        t = self.task
        last = "no placement was tried"
        for _ in range(tries):
            pos: dict[str, np.ndarray] = {}
            quats: dict[str, np.ndarray] = {}
            support: dict[str, str] = {}
            ok = True
            for s in t.init:
                if isinstance(s, ir.PlaceFree):
                    continue
                if isinstance(s, ir.PlaceTable):
                    sep = _number(s.separation) if s.separation is not None else 0.0
                    for n in s.objects:
                        for _k in range(200):
                            xy = _box_sample(rng, s.box)
                            p = np.array([xy[0], xy[1], self.half[n]])
                            near = [m for m, q in pos.items()
                                    if np.linalg.norm(q[:2] - p[:2]) < max(sep, self.footprint[n] + self.footprint[m])]
                            if not near and not self._on_fixture(p, n):
                                pos[n] = p
                                break
                        else:
                            ok, last = False, f"`{n}` could not be placed {sep * 100:g} cm from the other bodies in its region"
                            break
                        if s.yaw is not None:
                            quats[n] = _yaw_quat(rng, s.yaw)
                elif isinstance(s, ir.PlaceAt):
                    n = s.objects[0]
                    if n not in self.half:
                        continue  # a fixture: built into the scene where it stands
                    p = np.array([_number(s.pos.items[0]), _number(s.pos.items[1]), self.half[n]])
                    clash = [m for m, q in pos.items()
                             if np.linalg.norm(q[:2] - p[:2]) < self.footprint[n] + self.footprint[m]]
                    if clash:
                        ok, last = False, f"`{n}`, placed at a fixed position, overlaps `{clash[0]}`"
                    else:
                        pos[n] = p
                        if s.yaw is not None:
                            quats[n] = _yaw_quat(rng, s.yaw)
                else:  # resting on an earlier body's top face; the offset is in the base's frame
                    n, base = s.objects[0], s.base
                    off = _box_sample(rng, s.offset) if s.offset is not None else np.zeros(2)
                    if base in quats:
                        off = _rotate_xy(quats[base], off)
                    if base in self.fixture_top:  # on a fixture's top face (a shelf)
                        b = self.fixture_top[base]
                        pos[n] = np.array([b[0] + off[0], b[1] + off[1], b[2] + self.half[n]])
                    else:
                        b = pos[base]
                        pos[n] = np.array([b[0] + off[0], b[1] + off[1], b[2] + self.half[base] + self.half[n]])
                    support[n] = base
                    if s.yaw is not None:
                        quats[n] = _yaw_quat(rng, s.yaw)
                if not ok:
                    break
            if not ok:
                continue
            goals = self._layout(rng, pos)
            if isinstance(goals, str):
                last = goals
                continue
            grip = self._place_gripper(rng, pos)
            if isinstance(grip, str):
                last = grip
                continue
            return Placement(positions=pos, grip=grip, goals=goals, quats=quats, support=support)
        raise SamplerError(f"task `{t.name}`: could not sample its initial scene in {tries} tries; last failure: {last}")

    def _on_fixture(self, p: np.ndarray, n: str) -> bool:
        """Would body `n` centred at `p` overlap a fixture's footprint?"""
        r = self.footprint[n]
        return any(abs(p[0] - x) < hx + r and abs(p[1] - y) < hy + r for x, y, hx, hy in self.fixtures)

    def _layout(self, rng, pos) -> dict[str, np.ndarray] | str:
        goals: dict[str, np.ndarray] = {}
        sep = next((_number(s.value) for s in self.task.layout if isinstance(s, ir.LayoutSeparation)), 0.0)
        placed: dict[str, np.ndarray] = {}  # goals drawn `on table within` a box so far
        for s in self.task.layout:
            if isinstance(s, ir.LayoutTable):
                for _k in range(200):
                    xy = _box_sample(rng, s.box)
                    g = np.array([xy[0], xy[1], self.half[s.obj]])
                    # kept clear of every start, its own too (a task does not begin solved), and of the goals
                    # drawn before it (two towers' bases must not overlap, nor stand too close to let go of a cube)
                    clash = [m for m, q in itertools.chain(pos.items(), placed.items())
                             if np.linalg.norm(q[:2] - g[:2]) < max(sep, 2 * self.radius[m])]
                    if not clash:
                        goals[s.obj] = placed[s.obj] = g
                        break
                else:
                    return (f"the goal of `{s.obj}` could not be kept {sep * 100:g} cm from the other bodies' start "
                            "and the goals drawn before it")
            elif isinstance(s, ir.LayoutOffset):
                g = goals[s.base] + np.array([_number(x) for x in s.offset.items])
                if abs(g[2] - self.half[s.obj]) < 1e-6:  # on the table: keep it clear of other bodies' start
                    if any(np.linalg.norm(q[:2] - g[:2]) < max(sep, 2 * self.radius[m]) for m, q in pos.items()):
                        return f"the goal of `{s.obj}` lands on another body's start"
                goals[s.obj] = g
        return goals

    def _place_gripper(self, rng, pos: dict[str, np.ndarray]) -> np.ndarray | str:
        s = next((s for s in self.task.init if isinstance(s, ir.PlaceFree)), None)
        if s is None:
            return np.array([0.0, 0.0, 0.25])
        clear = _number(s.clearance) if s.clearance is not None else 0.0
        for _k in range(200):
            g = _box_sample(rng, s.box)
            g = np.clip(g, *self.workspace)
            if all(np.linalg.norm(g - q) >= clear for q in pos.values()):
                return g
        return f"the gripper could not be kept {clear * 100:g} cm from every body"

    # ---- applying a placement -------------------------------------------------
    def goals_array(self, goals: dict[str, np.ndarray]) -> np.ndarray:
        out = np.full((len(self.idx.names), 3), np.nan)
        for n, g in goals.items():
            out[self.idx.entity[n]] = g
        return out

    def apply(self, physics, pl: Placement) -> None:
        idx = self.idx
        with physics.reset_context():
            d = physics.data.ptr
            d.qpos[idx.grip_qpos] = pl.grip
            d.qpos[idx.finger_qpos] = pl.fingers
            for b, adr in zip(idx.bodies, idx.free_qpos):
                p = pl.positions[b.name]
                d.qpos[adr:adr + 3] = p
                d.qpos[adr + 3:adr + 7] = pl.quats.get(b.name, (1, 0, 0, 0))
            d.qvel[:] = 0
            d.ctrl[[idx.actuators[a] for a in "xyz"]] = pl.grip
            finger_ctrl = 0.0 if pl.grasped else pl.fingers
            d.ctrl[[idx.actuators["left_finger"], idx.actuators["right_finger"]]] = finger_ctrl
            m = physics.model.ptr
            for b, site in zip(idx.bodies, idx.goal_sites):
                if b.name in pl.goals:
                    m.site_pos[site] = pl.goals[b.name]

    def unsupported(self, physics, pl: Placement) -> list[str]:
        """The bodies placed on another (`place b on a`) that no longer touch it: read from the contacts L reads.
        A stack that toppled while settling is not the start the task describes."""
        if not pl.support:
            return []
        s = snapshot(physics, self.idx, self.goals_array(pl.goals))
        part = self.idx.part
        return [top for top, base in pl.support.items() if not s.contacts[part[top], part[base]]]

    def settle(self, physics, max_steps: int | None = None) -> int:
        """Step with the controls held until bodies are still (or the budget ends); returns control steps taken."""
        n = max_steps if max_steps is not None else 3 * self.settle_steps
        d = physics.data.ptr
        for k in range(n):
            physics.step(N_SUBSTEPS)
            if k + 1 >= self.settle_steps // 2 and np.abs(d.qvel).max() < self.settle_tolerance * 10:
                return k + 1
        return n

    # ---- L⁻¹ -----------------------------------------------------------------
    def _plan_literals(self, literals: list[GroundLiteral]):
        """Read what to build from the literals' grounding constraints."""
        at_goal: dict[str, float] = {}
        grasp: str | None = None
        lift: dict[str, float] = {}
        near: dict[str, float] = {}
        g = self.idx.grip
        for pred_name, args, positive in literals:
            pred = self.domain.predicates[pred_name]
            cs = groundings.constraints(pred.grounding, {p.name: a for p, a in zip(pred.params, args)}) or []
            if not positive:
                # `not away_from(g, o)`: a far condition negated is a bounded distance, built like close_to
                neg = groundings.negate(cs[0]) if len(cs) == 1 else None
                if not (isinstance(neg, groundings.Distance) and neg.range.hi != groundings.INF):
                    continue
                cs = [neg]
            fingers = {}
            for c in cs:
                if isinstance(c, groundings.Distance) and c.range.hi != groundings.INF:
                    pts = {c.a, c.b}
                    goal_pts = [p for p in pts if p.attr == "goal"]
                    if goal_pts and any(p.var == goal_pts[0].var and p.attr == "pos" for p in pts):
                        at_goal[goal_pts[0].var] = c.range.hi
                    elif any(p.var == g for p in pts):
                        other = next(p.var for p in pts if p.var != g)
                        near[other] = min(c.range.hi, near.get(other, groundings.INF))
                elif isinstance(c, groundings.Contact) and c.positive:
                    for x, y in ((c.a, c.b), (c.b, c.a)):
                        if x.var == g and x.part in ("left_finger", "right_finger") and y.part is None and y.var in self.half:
                            fingers.setdefault(y.var, set()).add(x.part)
                elif isinstance(c, groundings.Height) and c.range.lo != -groundings.INF and c.p.var in self.half:
                    lift[c.p.var] = c.range.lo + (self.half[c.p.var] if c.p.attr == "bottom" else -self.half[c.p.var] if c.p.attr == "top" else 0.0)
            for o, parts in fingers.items():
                if parts == {"left_finger", "right_finger"}:
                    grasp = o
        return at_goal, grasp, lift, near

    def realise(self, physics, literals: list[GroundLiteral], rng: np.random.Generator,
                scene: Placement | None = None, what: str = "") -> Placement:
        """Put `physics` in a settled state where every literal holds by L; SamplerError after the budget."""
        at_goal, grasp, lift, near = self._plan_literals(literals)
        held = Counter()
        tried = 0
        for _ in range(self.attempts):
            tried += 1
            self.stats["attempts"] += 1
            pl = scene if scene is not None and tried == 1 else self.sample_scene(rng)
            pl = pl.copy()
            pl.fingers, pl.grasped = FINGER_RANGE, None  # built afresh from the literals below
            if not self._build(pl, at_goal, grasp, lift, near, rng):
                continue
            self.apply(physics, pl)
            self.settle(physics)
            true = self.L.true_fluents(snapshot(physics, self.idx, self.goals_array(pl.goals)))
            ok = True
            for lit in literals:
                if ((lit[0], lit[1]) in true) == lit[2]:
                    held[lit] += 1
                else:
                    ok = False
            if ok:
                self.stats["accepted"] += 1
                return pl
        worst = min(literals, key=lambda lit: held[lit]) if literals else None
        where = f" for {what}" if what else ""
        if worst is None:
            raise SamplerError(f"could not build the scene{where} in {tried} attempts")
        raise SamplerError(f"could not realise `{literal_str(worst)}`{where}: it held in {held[worst]} of {tried} attempts "
                           f"(after settling {self.settle_steps} steps); check its grounding's thresholds against the scene")

    def _build(self, pl: Placement, at_goal, grasp, lift, near, rng) -> bool:
        """Edit the placement so the constraints read off the literals hold (before physics)."""
        for o in [o for o in self.layout_order if o in at_goal] + [o for o in at_goal if o not in self.layout_order]:
            if o not in pl.goals:
                return False
            # a body "at its goal" rests where a placing skill leaves it: anywhere in a disc of 0.4 r (at most
            # 2 cm) around the goal, so a skill that builds on it learns to cope with a base that is a little off
            rad, ang = min(0.4 * at_goal[o], 0.02) * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
            old = pl.positions[o]
            pl.positions[o] = pl.goals[o] + np.array([rad * np.cos(ang), rad * np.sin(ang), 0.0])
            pl.support.pop(o, None)
            pl.carry(o, pl.positions[o] - old)  # what rested on it goes along
        placed = set(at_goal)
        # bodies not at their goal must not sit where a placed body now is
        for o in list(pl.positions):
            p = pl.positions[o]
            if o in placed:
                continue
            for _k in range(50):
                if all(np.linalg.norm(p[:2] - pl.positions[m][:2]) >= 2.5 * self.radius[o] for m in placed):
                    break
                p = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15), self.half[o]])
            else:
                return False
            if p is not pl.positions[o]:
                pl.support.pop(o, None)  # moved to the table
                pl.carry(o, p - pl.positions[o])
            pl.positions[o] = p
        if grasp is not None:
            h = self.half[grasp]
            z = (lift[grasp] + rng.uniform(0.02, 0.12)) if grasp in lift else h + 0.002
            for _k in range(50):
                xy = rng.uniform(-0.15, 0.15, 2)
                p = np.array([xy[0], xy[1], z])
                if all(np.linalg.norm(p[:2] - q[:2]) >= 2.5 * h + 0.03 for m, q in pl.positions.items() if m != grasp):
                    break
            else:
                return False
            pl.positions[grasp] = p
            pl.grip = p.copy()
            pl.fingers = max(self.radius[grasp] - 0.001, 0.0)  # the pads close on its sides
            pl.grasped = grasp
        elif near:
            o, r = next(iter(near.items()))
            for _k in range(50):
                off = np.array([rng.uniform(-1, 1) * 0.6 * r, rng.uniform(-1, 1) * 0.25 * r, rng.uniform(0.05, 0.6) * r])
                if np.linalg.norm(off) <= 0.7 * r:
                    break
            pl.grip = np.clip(pl.positions[o] + off, *self.workspace)
            pl.fingers = FINGER_RANGE
        else:
            # keep the init sampler's clearance from the bodies as they are now
            s = next((s for s in self.task.init if isinstance(s, ir.PlaceFree)), None)
            if s is not None and s.clearance is not None:
                clear = _number(s.clearance)
                if any(np.linalg.norm(pl.grip - q) < clear for q in pl.positions.values()):
                    g = self._place_gripper(rng, pl.positions)
                    if isinstance(g, str):
                        return False
                    pl.grip = g
        return True


__all__ = ["SceneSampler", "SamplerError", "Placement", "MAX_DISPLACEMENT", "fluent_str"]
