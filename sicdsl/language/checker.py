"""Static checks of a resolved Domain: names, arity, types, bindings, groundings.

`check_spec(path)` returns a `sicdsl.checked.CheckedSpec` or raises `SpecError`
carrying every error and warning found in one pass.
"""

from __future__ import annotations

from itertools import product
from pathlib import Path

from sicdsl import checked, ir
from sicdsl.compat import REMOVED_IN, moved
from sicdsl.diagnostics import Diagnostic, SpecError, did_you_mean
from sicdsl.language import bodies, formulas, groundings
from sicdsl.language.resolve import resolve
from sicdsl.language.scenelimits import CONTROL_PERIOD, FINGER_RANGE, TABLE_HALF

# Attributes an expression may read, by the type of the object (T = body types).
VEC, NUM, BODY, BOOL, ANYT, FIXT = "vector", "number", "body", "bool", "any", "fixture"
GRIPPER_ATTRS = {"pos": VEC, "vel": VEC, "opening": NUM, "left_finger": BODY, "right_finger": BODY}
BODY_ATTRS = {"pos": VEC, "vel": VEC, "angvel": VEC, "goal": VEC, "bottom": VEC, "top": VEC,
              "up": VEC, "tilt": NUM, "half_size": NUM, "radius": NUM, "half_height": NUM, "mass": NUM}
VEC_ATTRS = {"x": NUM, "y": NUM, "z": NUM}
FUNCS = {  # name: (argument kinds, result); 'point' = vector or object
    "distance": (("point", "point"), NUM), "height": (("point",), NUM), "norm": ((VEC,), NUM),
    "contact": (("body", "body_or_any"), BOOL), "abs": ((NUM,), NUM), "min": ((NUM, NUM), NUM),
    "max": ((NUM, NUM), NUM), "dot": ((VEC, VEC), NUM), "inside": (("point", "tray"), BOOL),
}
TYPE_PROPS = {"half_size": NUM, "radius": NUM, "half_height": NUM, "half_extents": VEC, "wall": NUM, "mass": NUM,
              "friction": NUM, "color": VEC, "shape": "string", "fixed": "flag"}
# The attributes a body's shape gives it beyond BODY_ATTRS' common ones.
SHAPE_ATTRS = {"box": ("half_size",), "cylinder": ("radius", "half_height"), "sphere": ("radius",), "slab": (), "tray": ()}
# What a unit measures; a property or setting of one dimension refuses a number in another's unit.
UNIT_DIM = {"m": "length", "cm": "length", "mm": "length", "kg": "mass", "deg": "angle", "rad": "angle", "N": "force",
            "m/s": "speed"}
SETTINGS = {"episode_steps": NUM, "settle_steps": NUM, "settle_tolerance": NUM, "sampler_attempts": NUM}
# Settings that were accepted once but never read: naming one says why it went.
REMOVED_SETTINGS = {
    "table_height": "the tabletop is the plane z = 0 that every height is measured from",
    "control_hz": "the control rate is fixed at 25 Hz (20 physics steps of 2 ms), the rate every skill was trained at",
}
SHAPES = tuple(bodies.SHAPE_PROPS)


ENCODING_FIELDS = ("tol", "frame", "span", "spread", "ask")
TRAIN_FROM = ("plans", "preconditions")  # where an operator's initial states come from


class Checker:
    def __init__(self, domain: ir.Domain):
        self.d = domain
        self.diags: list[Diagnostic] = []
        self.grip = bodies.gripper(domain)  # its workspace bounds the regions of every task

    def err(self, msg: str, span: ir.Span, *notes: str):
        self.diags.append(Diagnostic("error", msg, span, list(notes)))

    def warn(self, msg: str, span: ir.Span, *notes: str):
        self.diags.append(Diagnostic("warning", msg, span, list(notes)))

    # ---- names -------------------------------------------------------------
    def known_types(self) -> list[str]:
        return list(dict.fromkeys([*ir.BUILTIN_TYPES, *self.d.types]))

    def check_type_name(self, name: str, span: ir.Span) -> bool:
        if name in ir.BUILTIN_TYPES or name in self.d.types:
            return True
        self.err(f"unknown type `{name}`{did_you_mean(name, self.known_types())}", span)
        return False

    def check_params(self, params: list[ir.Param], what: str) -> dict[str, str]:
        env: dict[str, str] = {}
        for p in params:
            if p.name in env:
                self.err(f"duplicate parameter `{p.name}` in {what}", p.span)
            if self.check_type_name(p.type, p.type_span):
                self.check_not_fixture(p.type, p.type_span)
            env[p.name] = p.type
        return env

    def fixed(self, typ: str) -> bool:
        return typ in self.d.types and bodies.is_fixed(self.d, typ)

    def check_not_fixture(self, typ: str, span: ir.Span) -> None:
        """A fixture is part of the scene, not something a skill is bound to or a planner reasons about."""
        if self.fixed(typ):
            use = f"inside(o.pos, {typ})" if bodies.geometry(self.d, typ).shape == "tray" else f"contact(o, {typ})"
            self.err(f"`{typ}` is a fixture (`fixed = true`): it is no parameter, but a grounding names its type, as in "
                     f"`{use}`", span)

    # ---- types and settings ---------------------------------------------------
    def check_types(self):
        for t in self.d.types.values():
            if t.name in ir.BUILTIN_TYPES:
                self.check_gripper_type(t)
                continue
            seen = set()
            for p in t.props:
                if p.name in seen:
                    self.err(f"property `{p.name}` is set twice in type `{t.name}`", p.span)
                seen.add(p.name)
                want = TYPE_PROPS.get(p.name)
                if want is None:
                    self.err(f"unknown property `{p.name}` of type `{t.name}`{did_you_mean(p.name, TYPE_PROPS)}", p.span,
                             f"properties: {', '.join(TYPE_PROPS)}")
                    continue
                self.check_prop_value(p, want)
            self.check_shape(t)

    def check_shape(self, t: ir.TypeDef) -> None:
        """The type's shape has the properties it needs and none of another shape's; slabs and trays are fixtures."""
        pr = bodies.prop_values(t)
        shape = pr.get("shape") if isinstance(pr.get("shape"), str) else "box"
        if shape not in bodies.SHAPE_PROPS:
            return  # reported by check_prop_value
        fixed = pr.get("fixed") == "true"
        span = next((p.span for p in t.props if p.name == "shape"), t.span)
        if not fixed and shape not in bodies.MOVABLE_SHAPES:
            self.err(f"a {shape} is a fixture's shape: declare `fixed = true` in type `{t.name}`, or use one of "
                     f"{', '.join(bodies.MOVABLE_SHAPES)}", span)
        needs = bodies.SHAPE_PROPS[shape]
        for p in t.props:
            if p.name in bodies.GEOMETRY_PROPS and p.name not in needs:
                self.err(f"`{p.name}` is not a property of a {shape}; a {shape} has {' and '.join(needs)}", p.span)
        names = {p.name for p in t.props}
        for n in needs:
            if n not in names:
                example = {"half_size": "half_size = 2.5 cm", "radius": "radius = 2 cm", "half_height": "half_height = 3 cm",
                           "half_extents": "half_extents = (10 cm, 8 cm, 2 cm)", "wall": "wall = 5 mm"}[n]
                what = {"half_size": "its body's half extent", "radius": "its radius",
                        "half_height": "half its height", "half_extents": "the half extents of its outer box",
                        "wall": "the thickness of its walls and floor"}[n]
                self.err(f"type `{t.name}` needs a `{n}` ({what}, e.g. `{example}`)", t.span)
        if shape == "tray" and isinstance(pr.get("half_extents"), tuple) and isinstance(pr.get("wall"), float):
            ext, wall = pr["half_extents"], pr["wall"]
            if len(ext) == 3 and wall > 0 and 2 * wall >= min(ext[0], ext[1], 2 * ext[2]):
                self.err(f"the walls of tray `{t.name}` ({wall * 100:g} cm) leave it no interior", t.span)

    def check_gripper_type(self, t: ir.TypeDef) -> None:
        """`type gripper { ... }`: the built-in gripper's physical properties, each with its unit."""
        seen = set()
        for p in t.props:
            if p.name in seen:
                self.err(f"property `{p.name}` is set twice in type `gripper`", p.span)
            seen.add(p.name)
            dim = bodies.GRIPPER_PROPS.get(p.name)
            if dim is None:
                self.err(f"unknown property `{p.name}` of the gripper{did_you_mean(p.name, bodies.GRIPPER_PROPS)}", p.span,
                         f"the gripper's properties: {', '.join(bodies.GRIPPER_PROPS)}")
                continue
            v = p.value
            if dim == "region":
                if not isinstance(v, ir.Box):
                    self.err("`workspace` is a region of the pinch point, e.g. "
                             "`(0 +- 35 cm, 0 +- 35 cm, 23 cm +- 22 cm)`", getattr(v, "span", p.span))
                    continue
                self.check_box(v, 3)
                for r in v.ranges:
                    self.check_unit(r.center, "length", "`workspace`")
                    self.check_unit(r.half, "length", "`workspace`")
                if len(v.ranges) == 3:
                    c, h = groundings.const_value(v.ranges[2].center), groundings.const_value(v.ranges[2].half)
                    if c is not None and h is not None and c - h < 0:
                        self.err("the workspace reaches below the tabletop (z = 0), where the fingers cannot go",
                                 v.ranges[2].span)
                    if any(groundings.const_value(r.half) == 0 for r in v.ranges):
                        self.err("the workspace needs room along every axis (a half-width above 0)", v.span)
                continue
            c = None if isinstance(v, (str, ir.Box)) else groundings.const_value(v)
            if c is None:
                unit = {"force": "N", "speed": "m/s", "length": "cm"}[dim]
                self.err(f"`{p.name}` must be a number (a {dim}, in {unit})", getattr(v, "span", p.span))
                continue
            if not self.check_unit(v, dim, f"`{p.name}`"):
                continue
            if c <= 0:
                self.err(f"`{p.name}` must be positive, got {c:g}", v.span)
            elif p.name == "finger_speed" and c * CONTROL_PERIOD > FINGER_RANGE + 1e-12:
                self.warn(f"at {c:g} m/s a finger crosses its whole travel ({FINGER_RANGE * 100:g} cm) within one "
                          f"control step ({CONTROL_PERIOD * 1000:g} ms); a faster finger moves no faster",
                          v.span)

    def check_unit(self, v, dim: str, what: str) -> bool:
        """`v`'s unit, if it has one, measures `dim` (a length, a force, a speed); else an error. A number without
        a unit is in SI units."""
        x = v.operand if isinstance(v, ir.Neg) else v
        if isinstance(x, ir.Num) and x.unit is not None and UNIT_DIM.get(x.unit) != dim:
            unit = {"force": "N", "speed": "m/s", "length": "m, cm or mm", "mass": "kg", "angle": "deg or rad"}[dim]
            self.err(f"{what} is a {dim} ({unit}), not `{x.text}`", x.span)
            return False
        return True

    def check_prop_value(self, p: ir.Prop, want: str):
        v = p.value
        if want == "flag":
            if not (isinstance(v, ir.Name) and v.id in ("true", "false")):
                self.err(f"`{p.name}` is `true` or `false`", getattr(v, "span", p.span))
            return
        if want == "string":
            if not isinstance(v, str):
                self.err(f"`{p.name}` must be a string", p.span)
            elif p.name == "shape" and v not in SHAPES:
                self.err(f"unknown shape \"{v}\"; supported: {', '.join(SHAPES)}", p.span)
            return
        if want == NUM:
            c = None if isinstance(v, (str, ir.Box)) else groundings.const_value(v)
            if c is None:
                self.err(f"`{p.name}` must be a number", getattr(v, "span", p.span))
            elif p.name in bodies.GEOMETRY_PROPS and not self.check_unit(v, "length", f"`{p.name}`"):
                pass
            elif p.name in ("half_size", "mass", "radius", "half_height", "wall") and c <= 0:
                self.err(f"`{p.name}` must be positive, got {c:g}", v.span)
            elif p.name == "friction" and c < 0:
                self.err("`friction` must not be negative", v.span)
            return
        if want == VEC:
            if not isinstance(v, ir.Vec) or any(groundings.const_value(x) is None for x in v.items):
                example = "(10 cm, 8 cm, 2 cm)" if p.name == "half_extents" else "(0.8, 0.2, 0.2, 1)"
                self.err(f"`{p.name}` must be a tuple of numbers, e.g. {example}", getattr(v, "span", p.span))
            elif p.name == "color" and (len(v.items) not in (3, 4) or not all(0 <= groundings.const_value(x) <= 1 for x in v.items)):
                self.err("`color` is (r, g, b) or (r, g, b, a) with each in [0, 1]", v.span)
            elif p.name == "half_extents" and (len(v.items) != 3 or not all(groundings.const_value(x) > 0 for x in v.items)):
                self.err("`half_extents` is three positive lengths (x, y, z)", v.span)

    def check_settings(self):
        for p in self.d.settings.values():
            if p.name in REMOVED_SETTINGS:
                self.err(f"`{p.name}` is not a setting: {REMOVED_SETTINGS[p.name]}", p.span)
            elif p.name not in SETTINGS:
                self.err(f"unknown setting `{p.name}`{did_you_mean(p.name, SETTINGS)}", p.span, f"settings: {', '.join(SETTINGS)}")
            elif isinstance(p.value, str) or groundings.const_value(p.value) is None:
                self.err(f"setting `{p.name}` must be a number", p.span)

    # ---- grounding expressions ------------------------------------------------
    def expr_type(self, e, env: dict[str, str]) -> str | None:
        """The kind of `e` (vector, number, body, bool, any) or None after reporting an error."""
        if isinstance(e, ir.Num):
            return NUM
        if isinstance(e, ir.Vec):
            for x in e.items:
                if self.expr_type(x, env) not in (NUM, None):
                    self.err("a vector holds numbers", x.span)
            if len(e.items) != 3:
                self.err(f"a position vector has 3 components, this one has {len(e.items)}", e.span)
            return VEC
        if isinstance(e, ir.Name):
            if e.id in ("any", "table"):
                return ANYT
            if e.id not in env and self.fixed(e.id):
                return FIXT  # a fixture type: any fixture of it in the scene
            if e.id not in env:
                self.err(f"unknown name `{e.id}`{did_you_mean(e.id, list(env))}", e.span,
                         "a grounding may use its predicate's parameters" + (f": {', '.join(env)}" if env else ""))
                return None
            return BODY
        if isinstance(e, ir.Attr):
            if isinstance(e.base, ir.Name) and e.base.id in env:
                attrs = GRIPPER_ATTRS if env[e.base.id] == "gripper" else self.body_attrs(env[e.base.id])
                if e.attr not in attrs:
                    self.err(f"`{env[e.base.id]}` has no attribute `{e.attr}`{did_you_mean(e.attr, attrs)}", e.span,
                             f"attributes of {env[e.base.id]}: {', '.join(attrs)}")
                    return None
                return attrs[e.attr]
            bt = self.expr_type(e.base, env)
            if bt is None:
                return None
            if bt == VEC:
                if e.attr not in VEC_ATTRS:
                    self.err(f"a vector has no component `{e.attr}`; use x, y or z", e.span)
                    return None
                return NUM
            self.err(f"cannot read `.{e.attr}` of a {bt}", e.span)
            return None
        if isinstance(e, ir.Call):
            if e.func not in FUNCS:
                self.err(f"unknown function `{e.func}`{did_you_mean(e.func, FUNCS)}", e.span, f"functions: {', '.join(FUNCS)}")
                for a in e.args:
                    self.expr_type(a, env)
                return None
            kinds, result = FUNCS[e.func]
            if len(e.args) != len(kinds):
                self.err(f"`{e.func}` takes {len(kinds)} argument{'s' * (len(kinds) != 1)}, got {len(e.args)}", e.span)
                return result
            for a, k in zip(e.args, kinds):
                t = self.expr_type(a, env)
                if t is None:
                    continue
                if k == "tray":
                    shape = bodies.geometry(self.d, a.id).shape if isinstance(a, ir.Name) and t == FIXT else ""
                    if shape != "tray":
                        self.err(f"the second argument of `inside` is a tray fixture's type (`fixed = true`, "
                                 f"`shape = \"tray\"`), not {'a ' + shape if shape else 'a ' + t}", a.span)
                    continue
                ok = {"point": (VEC, BODY), "body": (BODY,), "body_or_any": (BODY, ANYT, FIXT)}.get(k, (k,))
                if t not in ok or (t in (ANYT, FIXT) and k != "body_or_any"):
                    self.err(f"argument of `{e.func}` must be {'a position or an object' if k == 'point' else 'a body' if k.startswith('body') else 'a ' + k}, not {'`' + a.id + '`' if t == ANYT else 'a ' + t}", a.span)
                elif k == "point" and t == BODY and isinstance(a, ir.Attr):
                    self.err(f"`{groundings.term_text(a, {})}` is a body part; use a position such as `.pos`", a.span)
            return result
        if isinstance(e, (ir.BinOp, ir.Neg)):
            parts = [e.left, e.right] if isinstance(e, ir.BinOp) else [e.operand]
            ts = []
            for x in parts:  # a loop, not a comprehension: one Python frame per level of nesting
                ts.append(self.expr_type(x, env))
            if None in ts:
                return None
            if any(t not in (NUM, VEC) for t in ts):
                self.err("arithmetic needs numbers or vectors", e.span)
                return None
            if isinstance(e, ir.BinOp) and e.op in "+-" and ts[0] != ts[1]:
                self.err(f"cannot {'add' if e.op == '+' else 'subtract'} a {ts[1]} {'to' if e.op == '+' else 'from'} a {ts[0]}", e.span)
                return None
            if isinstance(e, ir.BinOp) and e.op == "/" and ts[1] == VEC:
                self.err("cannot divide by a vector", e.span)
                return None
            return VEC if VEC in ts else NUM
        if isinstance(e, ir.Compare):
            ts = [self.expr_type(e.left, env), self.expr_type(e.right, env)]
            for t, x in zip(ts, (e.left, e.right)):
                if t is not None and t != NUM:
                    self.err(f"a comparison needs numbers on both sides, this is a {t}", x.span,
                             "compare a distance, a height or a component: `distance(g.pos, o.pos) <= 5 cm`, `o.pos.z > 0`")
            for x in (e.left, e.right):
                if isinstance(x, ir.Num) and x.unit in ("kg",):
                    self.err(f"`{x.text}` is a mass, but the other side is a length", x.span)
            return BOOL
        if isinstance(e, ir.BoolOp):
            for x in (e.left, e.right):
                t = self.expr_type(x, env)
                if t is not None and t != BOOL:
                    self.err(f"`{e.op}` needs conditions on both sides, this is a {t}", x.span)
            return BOOL
        if isinstance(e, ir.Not):
            t = self.expr_type(e.operand, env)
            if t is not None and t != BOOL:
                self.err(f"`not` needs a condition, this is a {t}", e.operand.span)
            return BOOL
        raise AssertionError(e)

    def check_predicates(self):
        for p in self.d.predicates.values():
            env = self.check_params(p.params, f"predicate `{p.name}`")
            if p.grounding is None:
                if p.encoding:
                    self.err(f"symbolic predicate `{p.name}` has no grounding, so it has no goal encoding", p.encoding[0].span)
                continue
            before = len(self.errors())
            t = self.expr_type(p.grounding, env)
            if t is not None and t != BOOL:
                self.err(f"the grounding of `{p.name}` must be a condition, not a {t}", p.grounding.span)
            used = _names_in(p.grounding)
            for prm in p.params:
                if prm.name not in used:
                    self.warn(f"parameter `{prm.name}` of `{p.name}` is not used by its grounding", prm.span)
            if len(self.errors()) == before:
                cs = groundings.constraints(p.grounding)
                if cs is not None:
                    why = groundings.never_holds(cs)
                    if why:
                        self.err(f"the grounding of `{p.name}` can never hold: {why}", p.grounding.span)
            for e in p.encoding:
                if e.name not in ENCODING_FIELDS:
                    self.err(f"unknown goal-encoding field `{e.name}`{did_you_mean(e.name, ENCODING_FIELDS)}", e.span,
                             "fields: tol (tolerance), frame (relative | absolute), span (range above a height threshold), "
                             "spread (radius desired goals are drawn from inside a distance ball), "
                             "ask (the height or value a chain asks the skill for)")
                elif e.name == "frame" and e.value not in ("relative", "absolute"):
                    self.err("`frame` is \"relative\" or \"absolute\"", e.span)
                elif e.name in ("tol", "span") and (isinstance(e.value, str) or (groundings.const_value(e.value) or 0) <= 0):
                    self.err(f"`{e.name}` must be a positive length", e.span)
                elif e.name == "spread" and (isinstance(e.value, str) or groundings.const_value(e.value) is None
                                             or groundings.const_value(e.value) < 0):
                    self.err("`spread` must be a length of zero or more", e.span)
                elif e.name == "ask":
                    self.check_ask(p, e)

    def check_ask(self, p: ir.Predicate, e: ir.Prop) -> None:
        """`ask` names a point of the goal set of the predicate's one height or scalar condition."""
        v = None if isinstance(e.value, str) else groundings.const_value(e.value)
        if v is None:
            self.err("`ask` must be a constant (a height or a value)", e.span)
            return
        cs = groundings.constraints(p.grounding) if p.grounding is not None else None
        ones = [c for c in cs or [] if isinstance(c, (groundings.Height, groundings.Scalar))]
        if len(ones) != 1:
            self.err(f"`ask` needs a grounding with exactly one height or scalar condition; `{p.name}`'s has "
                     f"{len(ones)}", e.span)
            return
        c = ones[0]
        # as the encoding does: never ask a body's point below where it rests on the table
        half = self._rest_half(p, c) if isinstance(c, groundings.Height) else None
        lo, hi = groundings.desired_range(c, self._encoding_value(p, "tol"), self._encoding_value(p, "span"), half)
        if not lo - 1e-9 <= v <= hi + 1e-9:
            self.err(f"`ask` {v:g} m is outside the goal set `{p.name}`'s skills are trained on, [{lo:g} m, {hi:g} m] "
                     "(the condition shrunk by its tol, with its span above a threshold)", e.span)

    def _encoding_value(self, p: ir.Predicate, name: str) -> float | None:
        return next((groundings.const_value(q.value) for q in p.encoding if q.name == name and not isinstance(q.value, str)),
                    None)

    def _rest_half(self, p: ir.Predicate, c: groundings.Height) -> float | None:
        """The half size of the body whose point a height condition reads (where it rests on the table), if given."""
        t = self.d.types.get(next((q.type for q in p.params if q.name == c.p.var), ""))
        return next((groundings.const_value(q.value) for q in (t.props if t else []) if q.name == "half_size"), None)

    def check_goal_set(self, lit: ir.Literal) -> None:
        """An effect's height condition leaves its skill goals a body can reach: the condition shrunk by its tol,
        no lower than where the body's point rests on the table (as the encoding draws them)."""
        p = self.d.predicates[lit.atom.pred]
        if p.grounding is None:
            return
        tol, span = self._encoding_value(p, "tol"), self._encoding_value(p, "span")
        for c in groundings.constraints(p.grounding) or []:
            half = self._rest_half(p, c) if isinstance(c, groundings.Height) else None
            if half is None:
                continue
            lo, hi = groundings.desired_range(c, tol, span, half)
            free_lo, free_hi = groundings.desired_range(c, tol, span)
            if lo <= hi + 1e-12 or free_lo > free_hi or c.range.hi == groundings.INF:
                continue
            floor = groundings.rest_height(c, half)
            used = tol or groundings.DEFAULT_TOL["height"]
            self.err(f"effect `{lit}`: `{p.name}`'s goal set is out of reach: its skill would be asked for heights of "
                     f"{c.p} up to {100 * free_hi:.3g} cm ({100 * c.range.hi:.3g} cm less its tol, {100 * used:.3g} cm), "
                     f"under the {100 * floor:.3g} cm where it rests on the table",
                     lit.span, f"give `{p.name}` `with {{ tol = {100 * (c.range.hi - floor):.3g} cm }}` or less")

    def body_attrs(self, typ: str) -> dict[str, str]:
        """The attributes of an object of `typ`: the common ones, and its shape's properties (`o.half_size` of a
        box, `o.radius` of a cylinder or sphere, `o.half_height` of a cylinder)."""
        shape = bodies.geometry(self.d, typ).shape
        own = SHAPE_ATTRS.get(shape, ())
        return {k: v for k, v in BODY_ATTRS.items() if k not in ("half_size", "radius", "half_height") or k in own}

    # ---- formulas -----------------------------------------------------------
    def check_atom(self, a: ir.Atom, env: dict[str, str], where: str) -> bool:
        pred = self.d.predicates.get(a.pred)
        if pred is None:
            self.err(f"unknown predicate `{a.pred}`{did_you_mean(a.pred, self.d.predicates)}", a.span)
            return False
        if len(a.args) != len(pred.params):
            self.err(f"`{a.pred}` takes {len(pred.params)} argument{'s' * (len(pred.params) != 1)} "
                     f"({', '.join(p.name + ': ' + p.type for p in pred.params)}), got {len(a.args)}", a.span)
            return False
        ok = True
        for arg, span, prm in zip(a.args, a.arg_spans or [a.span] * len(a.args), pred.params):
            if arg not in env:
                self.err(f"`{arg}` is not bound {where}{did_you_mean(arg, list(env))}", span)
                ok = False
            elif env[arg] != prm.type:
                self.err(f"`{arg}` is a {env[arg]}, but `{a.pred}` expects a {prm.type} for `{prm.name}`", span)
                ok = False
        return ok

    def check_formula(self, f, env: dict[str, str], where: str):
        if isinstance(f, ir.Atom):
            self.check_atom(f, env, where)
        elif isinstance(f, ir.FNot):
            self.check_formula(f.operand, env, where)
        elif isinstance(f, (ir.FAnd, ir.FOr, ir.FImplies)):
            self.check_formula(f.left, env, where)
            self.check_formula(f.right, env, where)
        elif isinstance(f, ir.FQuant):
            if f.var in env:
                self.err(f"quantified variable `{f.var}` shadows `{f.var}`", f.span)
            if self.check_type_name(f.type, f.type_span):
                self.check_not_fixture(f.type, f.type_span)
                self.check_formula(f.body, {**env, f.var: f.type}, where)

    # ---- operators ------------------------------------------------------------
    def check_operators(self):
        for op in self.d.operators.values():
            env = self.check_params(op.params, f"operator `{op.name}`")
            grippers = [p for p in op.params if p.type == "gripper"]
            if not grippers:
                self.err(f"operator `{op.name}` has no gripper parameter; every skill moves a gripper", op.span)
            where = f"in operator `{op.name}` (parameters: {', '.join(env) or 'none'})"
            for f in op.pre:
                self.check_formula(f, env, where)
            if not op.eff:
                self.err(f"operator `{op.name}` has no effects, so its skill would have no goal", op.span)
            seen: dict[tuple, ir.Literal] = {}
            for lit in op.outcome():
                lit_env = env
                if lit.each is not None:
                    if lit.each.name in env:
                        self.err(f"quantified variable `{lit.each.name}` shadows `{lit.each.name}`", lit.each.span)
                    if not self.check_type_name(lit.each.type, lit.each.type_span):
                        continue
                    lit_env = {**env, lit.each.name: lit.each.type}
                if not self.check_atom(lit.atom, lit_env, where):
                    continue
                key = (lit.atom.pred, tuple(lit.atom.args), str(lit.each))
                if key in seen and seen[key].positive != lit.positive:
                    self.err(f"contradictory effects: `{seen[key]}` and `{lit}`", lit.span,
                             f"`{seen[key]}` is at line {seen[key].span.line}")
                elif key in seen and any(lit is s for s in op.side):
                    self.err(f"`{lit}` is already an effect of `{op.name}`; a side effect is one its skill is not trained for",
                             lit.span, f"`{seen[key]}` is at line {seen[key].span.line}")
                seen.setdefault(key, lit)
                if self.d.predicates[lit.atom.pred].symbolic:
                    self.err(f"operator `{op.name}` changes symbolic predicate `{lit.atom.pred}`; symbolic predicates are static "
                             "(given by tasks) because re-planning from a labelled state could never rebuild them", lit.span)
                elif lit.positive and any(lit is e for e in op.eff):
                    self.check_goal_set(lit)
            for t in op.train_on:
                if t not in self.d.tasks:
                    self.err(f"`{op.name}` trains on unknown task `{t}`{did_you_mean(t, self.d.tasks)}", op.clause_spans.get("train_on", op.span))
            if op.train_from is not None:
                span = op.clause_spans.get("train_from", op.span)
                if "train_from_repeat" in op.clause_spans:
                    self.err(f"operator `{op.name}` has more than one `train_from:` clause", op.clause_spans["train_from_repeat"])
                if op.train_from not in TRAIN_FROM:
                    self.err(f"`train_from: {op.train_from}`: expected one of {', '.join(TRAIN_FROM)}"
                             f"{did_you_mean(op.train_from, TRAIN_FROM)}", span)
            seen_slots: set[str] = set()
            for s in op.context:
                if s.name in seen_slots:
                    self.err(f"operator `{op.name}` has two context slots named `{s.name}`", s.span)
                seen_slots.add(s.name)
                if s.form == "nearest":
                    if self.check_type_name(s.type, s.span) and self.fixed(s.type):
                        self.err(f"`{s.type}` is a fixture: skills do not observe fixtures (they stand where the task "
                                 "puts them)", s.span)
                else:
                    pred = self.d.predicates.get(s.pred)
                    if pred is None:
                        self.err(f"unknown predicate `{s.pred}`{did_you_mean(s.pred, self.d.predicates)}", s.span)
                    elif len(s.args) != len(pred.params):
                        self.err(f"`{s.pred}` takes {len(pred.params)} arguments, got {len(s.args)}", s.span)
                    elif s.args.count("*") != 1:
                        self.err("a context slot names its object with exactly one `*`", s.span)
                    else:
                        for a in s.args:
                            if a != "*" and a not in env:
                                self.err(f"`{a}` is not a parameter of `{op.name}`", s.span)
                if s.max < 1:
                    self.err("a context slot needs `max` of at least 1", s.span)
            if op.frame is not None:
                self.check_frame(op, env)
            self.check_mutex(op, env)

    def check_frame(self, op: ir.Operator, env: dict) -> None:
        """`frame: o.goal`: a bound object's goal, the one point that stays put while the skill acts."""
        span = op.clause_spans.get("frame", op.span)
        if "frame_repeat" in op.clause_spans:
            self.err(f"operator `{op.name}` has more than one `frame:` clause", op.clause_spans["frame_repeat"])
        var, _, attr = op.frame.partition(".")
        if var not in env:
            self.err(f"`{var}` is not a parameter of `{op.name}`", span)
        elif env[var] == "gripper":
            self.err("the frame is a bound object's goal, not the gripper", span)
        elif attr != "goal":
            self.err(f"`frame: {var}.{attr}`: only `{var}.goal` can be a frame (a point that does not move while the skill "
                     "acts, so that positions relative to it still tell where things are)", span)

    def ground_constraints(self, atom: ir.Atom) -> list[groundings.Constraint] | None:
        pred = self.d.predicates.get(atom.pred)
        if pred is None or pred.grounding is None or len(pred.params) != len(atom.args):
            return None
        return groundings.constraints(pred.grounding, {p.name: a for p, a in zip(pred.params, atom.args)})

    def check_mutex(self, op: ir.Operator, env: dict[str, str]):
        """Warn where an operator adds a literal whose grounding excludes another it does not delete."""
        flat = [lit for lit in op.outcome() if lit.each is None]  # a universal side effect names no one object
        deleted = {(lit.atom.pred, tuple(lit.atom.args)) for lit in flat if not lit.positive}
        pre_neg = {(f.operand.pred, tuple(f.operand.args)) for f in op.pre if isinstance(f, ir.FNot) and isinstance(f.operand, ir.Atom)}
        for lit in flat:
            if not lit.positive:
                continue
            mine = self.ground_constraints(lit.atom)
            if not mine:
                continue
            for q in self.d.predicates.values():
                if q.grounding is None:
                    continue
                choices = [[v for v, t in env.items() if t == prm.type] for prm in q.params]
                for args in product(*choices):
                    if (q.name, args) == (lit.atom.pred, tuple(lit.atom.args)) or (q.name, args) in deleted or (q.name, args) in pre_neg:
                        continue
                    other = groundings.constraints(q.grounding, dict(zip([p.name for p in q.params], args)))
                    if not other:
                        continue
                    pair = groundings.mutually_exclusive(mine, other)
                    if pair:
                        qa = formulas.fact_str((q.name, tuple(args)))
                        self.warn(f"`{op.name}` adds `{lit.atom}` but does not delete `{qa}`, and their groundings exclude each other "
                                  f"({pair[0]} vs {pair[1]})", lit.span, f"add `not {qa}` to the effects of `{op.name}`")

    def check_reachability(self):
        """Warn about grounded preconditions no operator can re-establish once they are false."""
        added = {lit.atom.pred for op in self.d.operators.values() for lit in op.outcome() if lit.positive}
        for op in self.d.operators.values():
            for f in op.pre:
                if isinstance(f, ir.Atom) and f.pred in self.d.predicates and not self.d.predicates[f.pred].symbolic:
                    if f.pred not in added:
                        self.warn(f"`{op.name}` requires `{f}`, which no operator makes true; a state where it is false "
                                  "(after another skill, or in the band between thresholds) is a dead end", f.span)

    # ---- tasks ---------------------------------------------------------------
    def check_tasks(self):
        if self.d.operators and self.d.tasks and not self.d.training_tasks() and not any(op.train_on for op in self.d.operators.values()):
            first = next(iter(self.d.tasks.values()))
            self.warn("no task is marked `training` and no operator says `train_on`; skills have no initial states to train from", first.span)
        for t in self.d.tasks.values():
            env: dict[str, str] = {}
            for o in t.objects:
                if o.name in env:
                    self.err(f"duplicate object `{o.name}` in task `{t.name}`", o.span)
                if o.name in ("any", "table"):
                    self.err(f"`{o.name}` is a reserved name", o.span)
                self.check_type_name(o.type, o.type_span)
                env[o.name] = o.type
            grippers = [n for n, ty in env.items() if ty == "gripper"]
            if len(grippers) != 1:
                self.err(f"task `{t.name}` needs exactly one object of type `gripper`, it has {len(grippers)}", t.span)
            where = f"in task `{t.name}` (objects: {', '.join(env) or 'none'})"
            placeable = [n for n, ty in env.items() if ty != "gripper"]
            placed: dict[str, ir.Span] = {}

            def need(name: str, span: ir.Span, kind: str | None = None) -> bool:
                if name not in env:
                    self.err(f"unknown object `{name}` {where}{did_you_mean(name, list(env))}", span)
                    return False
                if kind == "body" and env[name] == "gripper":
                    self.err(f"`{name}` is the gripper; only objects with a body go on the table", span)
                    return False
                if kind == "gripper" and env[name] != "gripper":
                    self.err(f"`{name}` is a {env[name]}; `place X within (...)` places the gripper, put bodies `on table`", span)
                    return False
                return True

            centre_z: dict[str, float] = {}  # body -> height of its centre at the start, as placed
            carries: dict[str, str] = {}     # base -> the body resting on it
            for s in t.init:
                if isinstance(s, ir.PlaceFree):
                    if need(s.obj, s.span, "gripper"):
                        placed[s.obj] = s.span
                    self.check_box(s.box, 3)
                    self.check_length(s.clearance, "clearance")
                    continue
                if isinstance(s, (ir.PlaceOn, ir.PlaceAt)) and len(s.objects) > 1:
                    how = f"on `{s.base}`" if isinstance(s, ir.PlaceOn) else "at a position"
                    self.err(f"`place ... {how}` places one body, this line names {len(s.objects)}; write a line for each",
                             s.span)
                for n in s.objects:
                    if need(n, s.span, "body"):
                        if n in placed:
                            self.err(f"`{n}` is placed twice in task `{t.name}`", s.span)
                        placed[n] = s.span
                        if self.fixed(env[n]) and not isinstance(s, ir.PlaceAt):
                            self.err(f"`{n}` is a fixture: it stands at one position, `place {n} at (x, y)`", s.span)
                        elif self.fixed(env[n]) and s.yaw is not None:
                            self.err(f"`{n}` is a fixture and stands square to the table; it takes no `yaw`", s.yaw.span)
                if isinstance(s, ir.PlaceTable):
                    self.check_box(s.box, 2)
                    self.check_reach(s.box, "a body drawn there")
                    self.check_length(s.separation, "separation")
                    self.check_room(s, [env.get(n, "") for n in s.objects])
                    for n in s.objects:
                        centre_z[n] = self.half_size(env.get(n, ""))
                elif isinstance(s, ir.PlaceAt):
                    ty = env.get(s.objects[0], "")
                    geo = bodies.geometry(self.d, ty) if ty in self.d.types else None
                    ext = geo.half_extents if geo is not None and geo.half_extents else (self.footprint(ty),) * 2
                    self.check_position(s, (ext[0], ext[1]), fixture=self.fixed(ty))
                    centre_z[s.objects[0]] = self.half_size(env.get(s.objects[0], ""))
                else:
                    self.check_place_on(s, t, env, placed, centre_z, carries)
                self.check_yaw(s.yaw)
            for n in placeable:
                if n not in placed:
                    self.err(f"object `{n}` of task `{t.name}` has no initial placement; add it to a `place ...` line "
                             "(`on table within`, `on` another body or `at` a position)", t.clause_spans.get("init", t.span))
            goals: dict[str, ir.Span] = {}
            for s in t.layout:
                if isinstance(s, ir.LayoutSeparation):
                    self.check_length(s.value, "separation")
                    continue
                if not need(s.obj, s.span, "body"):
                    continue
                if self.fixed(env[s.obj]):
                    self.err(f"`{s.obj}` is a fixture: it does not move, so it has no goal position", s.span)
                    continue
                if s.obj in goals:
                    self.err(f"the goal of `{s.obj}` is set twice in task `{t.name}`", s.span)
                goals[s.obj] = s.span
                if isinstance(s, ir.LayoutTable):
                    self.check_box(s.box, 2)
                    self.check_reach(s.box, "a goal drawn there")
                else:
                    if need(s.base, s.base_span, "body") and s.base not in goals:
                        self.err(f"the goal of `{s.obj}` is placed relative to `{s.base}`, whose goal is set later or not at all", s.base_span,
                                 "set the base's goal first, as in `a on table within (...)` then `b = a + (0, 0, 5 cm)`")
                    if len(s.offset.items) != 3 or any(groundings.const_value(x) is None for x in s.offset.items):
                        self.err("a goal offset is a vector of three numbers", s.offset.span)
            for f in t.facts:
                if self.check_atom(f, env, where) and not self.d.predicates[f.pred].symbolic:
                    self.err(f"`{f.pred}` is grounded, so its truth comes from the scene; facts give only symbolic predicates", f.span)
            if not t.goal:
                self.err(f"task `{t.name}` has no goal", t.span)
            for f in t.goal:
                self.check_formula(f, env, where)
                for a in _atoms(f):
                    if a.pred == "in_goal" or self._reads_goal(a.pred):
                        for arg in a.args:
                            if arg in env and env[arg] != "gripper" and arg not in goals:
                                self.err(f"the goal mentions `{a}`, but `{arg}` has no goal position in the layout", a.span)

    def _reads_goal(self, pred: str) -> bool:
        p = self.d.predicates.get(pred)
        return p is not None and p.grounding is not None and any(
            isinstance(x, ir.Attr) and x.attr == "goal" for x in _walk(p.grounding))

    def half_size(self, typ: str) -> float:
        """The vertical half extent of a declared type's body (a box's `half_size`, a cylinder's `half_height`, a
        sphere's `radius`; 0 where the type or the property is missing: reported elsewhere)."""
        return bodies.geometry(self.d, typ).half_height if typ in self.d.types else 0.0

    def footprint(self, typ: str) -> float:
        """How far a type's body reaches horizontally from its centre."""
        return bodies.geometry(self.d, typ).radius if typ in self.d.types else 0.0

    def check_place_on(self, s: ir.PlaceOn, t: ir.Task, env: dict[str, str], placed: dict[str, ir.Span],
                       centre_z: dict[str, float], carries: dict[str, str]) -> None:
        """`place b on a`: a is another body placed on an earlier line and carries nothing else; b's centre stays
        over a's top face whatever the offset draws, and the stack stays within the gripper's reach."""
        n = s.objects[0]
        if s.base == n:
            self.err(f"`{n}` cannot be placed on itself", s.base_span)
            return
        if s.base not in env:
            self.err(f"unknown object `{s.base}` in task `{t.name}` (objects: {', '.join(env)})"
                     f"{did_you_mean(s.base, list(env))}", s.base_span)
            return
        if env[s.base] == "gripper":
            self.err(f"`{s.base}` is the gripper; a body rests on the table or on another body", s.base_span)
            return
        if s.base not in centre_z:
            self.err(f"`{n}` is placed on `{s.base}`, which is placed later or not at all", s.base_span,
                     f"place `{s.base}` on an earlier line: bodies are placed in order, bases first")
            return
        if s.base in carries:
            self.err(f"`{s.base}` already carries `{carries[s.base]}`; a body's top face holds one body", s.base_span)
            return
        base_geo = bodies.geometry(self.d, env[s.base]) if env[s.base] in self.d.types else None
        if base_geo is not None and not base_geo.supports and base_geo.shape in ("sphere", "tray"):
            why = "its top is a point" if base_geo.shape == "sphere" else "bodies go inside a tray, not on its rim"
            self.err(f"nothing can rest on `{s.base}`, a {base_geo.shape}: {why}", s.base_span)
            return
        carries[s.base] = n
        base_half, half = self.half_size(env[s.base]), self.half_size(env.get(n, ""))
        face = base_geo.top_half if base_geo is not None else 0.0
        if s.offset is not None:
            self.check_box(s.offset, 2)
            reach = [abs(groundings.const_value(r.center) or 0.0) + abs(groundings.const_value(r.half) or 0.0)
                     for r in s.offset.ranges]
            # a box's or slab's face reaches its half extent along each axis; a cylinder's, its radius in any direction
            far = (sum(x * x for x in reach) ** 0.5 if base_geo is not None and base_geo.shape == "cylinder"
                   else max(reach, default=0.0))
            if face > 0 and far > face + 1e-9:
                self.err(f"this offset can put `{n}`'s centre {far * 100:g} cm from `{s.base}`'s, off its top "
                         f"face ({face * 100:g} cm from the centre to the edge); `{n}` would fall", s.offset.span)
        z = centre_z[s.base] + base_half + half
        centre_z[n] = z
        top = self.grip.workspace_hi[2]
        if z > top + 1e-9 and centre_z[s.base] <= top + 1e-9:  # once per stack: at the first body out of reach
            self.err(f"the stack is too tall for the workspace: on `{s.base}`, `{n}`'s centre is {z * 100:g} cm above "
                     f"the table, and the gripper's pinch point reaches {top * 100:g} cm", s.span,
                     "a body the gripper cannot close on can never be moved; build a lower stack")

    def check_position(self, s: ir.PlaceAt, half: tuple[float, float], fixture: bool = False) -> None:
        """`place a at (x, y)`: two numbers, and the body's footprint on the table; a movable body within the
        gripper's reach (a fixture need not be: no skill picks it up)."""
        vals = [groundings.const_value(x) for x in s.pos.items]
        if len(vals) != 2 or any(v is None for v in vals):
            self.err("a position on the table is `(x, y)` with two numbers; the height follows from the body", s.pos.span)
            return
        if any(abs(v) + h > lim + 1e-9 for v, h, lim in zip(vals, half, TABLE_HALF)):
            self.err(f"({', '.join(f'{v * 100:g} cm' for v in vals)}) puts the body off the table, whose top spans "
                     f"±{TABLE_HALF[0] * 100:g} cm by ±{TABLE_HALF[1] * 100:g} cm", s.pos.span)
        elif not fixture and any(v < lo - 1e-9 or v > hi + 1e-9
                                 for v, lo, hi in zip(vals, self.grip.workspace_lo, self.grip.workspace_hi)):
            self.err(f"({', '.join(f'{v * 100:g} cm' for v in vals)}) is outside the gripper's workspace "
                     f"({self.grip.describe_workspace()}): no skill could reach the body", s.pos.span)

    def check_reach(self, box: ir.Box, what: str) -> None:
        """A table region against the pinch point's horizontal workspace: an error when the whole region lies
        outside it, a warning when part of it does (`what` placed there could not be picked up)."""
        if len(box.ranges) != 2:
            return
        spans = []
        for r, wlo, whi in zip(box.ranges, self.grip.workspace_lo, self.grip.workspace_hi):
            c, h = groundings.const_value(r.center), groundings.const_value(r.half)
            if c is None or h is None:
                return  # reported by check_box
            spans.append((c - abs(h), c + abs(h), wlo, whi))
        reach = f"the gripper's workspace ({self.grip.describe_workspace()})"
        if any(lo > whi + 1e-9 or up < wlo - 1e-9 for lo, up, wlo, whi in spans):
            self.err(f"this region lies outside {reach}: {what} could never be reached", box.span)
        elif any(lo < wlo - 1e-9 or up > whi + 1e-9 for lo, up, wlo, whi in spans):
            self.warn(f"this region reaches past {reach}: {what} may be out of the gripper's reach", box.span)

    def check_yaw(self, r: ir.Range | None) -> None:
        """`yaw C +- H`: an angle range (a number without a unit is in radians)."""
        if r is None:
            return
        for x in (r.center, r.half):
            if isinstance(x, ir.Num) and x.unit in ("m", "cm", "mm", "kg"):
                self.err(f"`yaw` is an angle (`deg` or `rad`), not `{x.text}`", x.span)
                return
            if isinstance(x, ir.Neg) and isinstance(x.operand, ir.Num) and x.operand.unit in ("m", "cm", "mm", "kg"):
                self.err(f"`yaw` is an angle (`deg` or `rad`), not `-{x.operand.text}`", x.span)
                return
        c, h = groundings.const_value(r.center), groundings.const_value(r.half)
        if c is None or h is None:
            self.err("a yaw range is `centre +- half-width` with numbers, e.g. `yaw 0 +- 45 deg`", r.span)
        elif h < 0:
            self.err("the half-width of a range must not be negative", r.half.span)

    def check_room(self, s: ir.PlaceTable, types: list[str]) -> None:
        """The region of `place a, b, ... on table within BOX separation D` must have room for its bodies D apart
        (and at least their sizes apart, as the sampler keeps them): an error when no arrangement exists.

        Two bodies need a region whose diagonal is at least D; for more, Oler's inequality bounds how many
        points at mutual distance D fit in a W x H rectangle: 2/sqrt(3) W H / D^2 + (W + H) / D + 1.
        """
        n = len(s.objects)
        if n < 2 or len(s.box.ranges) != 2:
            return
        halves = [groundings.const_value(r.half) for r in s.box.ranges]
        sep = groundings.const_value(s.separation) if s.separation is not None else 0.0
        if any(h is None or h < 0 for h in halves) or sep is None:
            return  # reported by check_box and check_length
        sizes = sorted(self.footprint(ty) for ty in types)
        d = max(sep, sizes[0] + sizes[1])
        if d <= 0:
            return
        w, h = 2 * halves[0], 2 * halves[1]
        fit = 1 if (w * w + h * h) ** 0.5 < d - 1e-9 else int(2 / 3 ** 0.5 * w * h / d ** 2 + (w + h) / d + 1 + 1e-9)
        if n > fit:
            self.err(f"this region has no room for {n} bodies {d * 100:g} cm apart: at most {fit} fit "
                     f"in {w * 100:g} cm by {h * 100:g} cm", s.box.span,
                     "widen the region or lower the `separation`")

    def check_box(self, box: ir.Box, dims: int):
        if len(box.ranges) != dims:
            self.err(f"this region needs {dims} ranges ({'x, y' if dims == 2 else 'x, y, z'}), got {len(box.ranges)}", box.span)
        for r in box.ranges:
            c, h = groundings.const_value(r.center), groundings.const_value(r.half)
            if c is None or h is None:
                self.err("a range is `centre +- half-width` with numbers", r.span)
            elif h < 0:
                self.err("the half-width of a range must not be negative", r.half.span)

    def check_length(self, e, what: str):
        if e is None:
            return
        v = groundings.const_value(e)
        if v is None or v < 0:
            self.err(f"`{what}` must be a non-negative length", e.span)

    # ---- spec tests ------------------------------------------------------------
    def check_tests(self):
        d = self.d
        ops, tasks = d.operators, d.tasks

        def need(table, name, what, span, where: str = "") -> bool:
            if name not in table:
                self.err(f"unknown {what} `{name}`{where}{did_you_mean(name, table)}", span)
                return False
            return True

        for t in d.tests.values():
            for c in t.checks:
                if isinstance(c, ir.PlanCheck):
                    if need(tasks, c.task, "task", c.span):
                        objs = {o.name for o in tasks[c.task].objects}
                        for a in c.starts + c.contains:
                            if need(ops, a.pred, "operator", a.span):
                                if len(a.args) != len(ops[a.pred].params):
                                    self.err(f"`{a.pred}` takes {len(ops[a.pred].params)} arguments, got {len(a.args)}", a.span)
                                for x, span in zip(a.args, a.arg_spans):
                                    if x not in objs:
                                        self.err(f"`{x}` is not an object of task `{c.task}`{did_you_mean(x, objs)}", span)
                    if c.none and (c.length is not None or c.starts or c.contains):
                        self.err("`none` (no plan) cannot be combined with length, starts or contains", c.span)
                elif isinstance(c, ir.SceneBlock):
                    if not need(tasks, c.task, "task", c.span):
                        continue
                    env = {o.name: o.type for o in tasks[c.task].objects}
                    for s in c.config:
                        if isinstance(s, (ir.Place, ir.GoalAt)):
                            need(env, s.obj, "object", s.span, f" in task `{c.task}`")
                            if len(s.pos.items) != 3 or any(groundings.const_value(x) is None for x in s.pos.items):
                                self.err("a position is a vector of three numbers", s.pos.span)
                        elif isinstance(s, ir.Opening):
                            v = groundings.const_value(s.value)
                            if v is None or v < 0:
                                self.err("`opening` is a non-negative length", s.span)
                        else:
                            for obj, part in ((s.a, s.a_part), (s.b, s.b_part)):
                                if obj == "table" and part is None:
                                    continue
                                if need(env, obj, "object", s.span, f" in task `{c.task}`") and part is not None:
                                    if env[obj] != "gripper" or part not in ("palm", "left_finger", "right_finger"):
                                        self.err(f"`{obj}.{part}` is not a body part; the gripper has palm, left_finger, right_finger", s.span)
                    for h in c.checks:
                        self.check_atom(h.literal.atom, env, f"in task `{c.task}` (objects: {', '.join(env)})")
                elif isinstance(c, (ir.SamplingCheck, ir.SkillCheck)):
                    need(ops, c.operator, "operator", c.span)
                elif isinstance(c, ir.ComposeCheck):
                    need(tasks, c.task, "task", c.span)
                    if c.skills not in ("auto", "trained", "scripted"):
                        self.err(f"`skills {c.skills}`: choose trained, scripted or auto", c.span)
                    if c.old_spelling is not None:
                        self.deprecated(f"compose {c.task}: handoff", f"compose {c.task}: measured", c.old_spelling)
                elif isinstance(c, ir.ChainCheck):
                    need(ops, c.first, "operator", c.span)
                    need(ops, c.second, "operator", c.span)
                    if c.old_spelling is not None:
                        self.deprecated(f"handoff {c.first} -> {c.second}", f"chain {c.first} -> {c.second}",
                                        c.old_spelling)
                if getattr(c, "episodes", 1) < 1:
                    self.err("`episodes` must be at least 1", c.span)

    def deprecated(self, old: str, new: str, span: ir.Span) -> None:
        """Warn about a deprecated spelling of a spec test (`handoff` for the composability checks)."""
        self.warn(f"`{old}` is deprecated and goes in sicdsl {REMOVED_IN}: write `{new}` (`sicdsl fmt` rewrites it)",
                  span, "a hand-off is now a start state recorded by `sicdsl handoff`; consecutive skills are "
                  "checked by `chain A -> B`, along a plan by `compose T: measured`")

    def errors(self) -> list[Diagnostic]:
        return [d for d in self.diags if d.severity == "error"]

    def check_not_empty(self) -> None:
        """Warn about a spec with no definitions (an empty file, only comments, only settings): it checks, but
        there is nothing to compile, plan or train, which is more likely a wrong file than the intent."""
        d = self.d
        if not (d.types or d.predicates or d.operators or d.tasks or d.tests):
            self.warn("spec defines nothing: no types, predicates, operators, tasks or tests",
                      ir.Span(path=d.path, line=1, col=1, end_line=1, end_col=1))

    def run(self) -> list[Diagnostic]:
        self.check_not_empty()
        self.check_settings()
        self.check_types()
        self.check_predicates()
        self.check_operators()
        self.check_reachability()
        self.check_tasks()
        self.check_tests()
        return self.diags


def _walk(e):
    yield e
    for f in ("base", "left", "right", "operand"):
        if hasattr(e, f) and getattr(e, f) is not None:
            yield from _walk(getattr(e, f))
    for f in ("args", "items"):
        for x in getattr(e, f, []) if not isinstance(e, ir.Atom) else []:
            yield from _walk(x)


def _names_in(e) -> set[str]:
    return {x.id for x in _walk(e) if isinstance(x, ir.Name)}


def _atoms(f):
    if isinstance(f, ir.Atom):
        yield f
    elif isinstance(f, ir.FNot):
        yield from _atoms(f.operand)
    elif isinstance(f, (ir.FAnd, ir.FOr, ir.FImplies)):
        yield from _atoms(f.left)
        yield from _atoms(f.right)
    elif isinstance(f, ir.FQuant):
        yield from _atoms(f.body)


def check_domain(domain: ir.Domain) -> list[Diagnostic]:
    return Checker(domain).run()


def check_spec(path: str | Path) -> checked.CheckedSpec:
    """Parse, resolve and check; raise SpecError (with warnings too) if any error was found."""
    domain, diags, sources = resolve(path)
    if not any(d.severity == "error" for d in diags):
        diags = diags + check_domain(domain)
    else:
        try:
            diags = diags + check_domain(domain)
        except Exception:  # a half-resolved domain may confuse later checks; resolution errors come first
            pass
    if any(d.severity == "error" for d in diags):
        raise SpecError(diags, sources)
    return checked.CheckedSpec(domain=domain, warnings=diags, sources=sources)


# `CheckedSpec` moved to the IR layer (`sicdsl.checked`); the old name resolves for one release, with a warning.
__getattr__ = moved(__name__, {"CheckedSpec": "sicdsl.checked"})
