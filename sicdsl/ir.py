"""The typed intermediate representation of a spec (pydantic v2 models).

Every node carries the `Span` it came from, so later stages (checker, compilers,
samplers) can point back at the source. `structure()` drops spans, for
comparing the IR of two texts (the formatter's round-trip test) and hashing.
A spec's own tests (`test NAME { ... }`) are IR too: the parser builds them and
the checker, the formatter and the spec-test runner read them.
"""

from __future__ import annotations

import typing
from typing import Annotated, Any, Union

from pydantic import BaseModel, ConfigDict, Field


class Span(BaseModel):
    """Where a node sits in its source file (1-based line and column)."""

    model_config = ConfigDict(frozen=True)
    path: str = "<spec>"
    line: int = 0
    col: int = 0
    end_line: int = 0
    end_col: int = 0


NOSPAN = Span()


class Node(BaseModel):
    model_config = ConfigDict(frozen=True)
    span: Span = NOSPAN


# ---- grounding expressions ---------------------------------------------------


class Num(Node):
    """A numeric literal; `value` is in SI units (m, kg, rad), `unit` as written."""

    kind: typing.Literal["num"] = "num"
    value: float
    unit: str | None = None
    text: str = ""


class Vec(Node):
    kind: typing.Literal["vec"] = "vec"
    items: list["Expr"]


class Name(Node):
    kind: typing.Literal["name"] = "name"
    id: str


class Attr(Node):
    kind: typing.Literal["attr"] = "attr"
    base: "Expr"
    attr: str


class Call(Node):
    kind: typing.Literal["call"] = "call"
    func: str
    args: list["Expr"]


class BinOp(Node):
    kind: typing.Literal["binop"] = "binop"
    op: typing.Literal["+", "-", "*", "/"]
    left: "Expr"
    right: "Expr"


class Neg(Node):
    kind: typing.Literal["neg"] = "neg"
    operand: "Expr"


class Compare(Node):
    kind: typing.Literal["compare"] = "compare"
    op: typing.Literal["<=", ">=", "<", ">", "==", "!="]
    left: "Expr"
    right: "Expr"


class BoolOp(Node):
    kind: typing.Literal["boolop"] = "boolop"
    op: typing.Literal["and", "or"]
    left: "Expr"
    right: "Expr"


class Not(Node):
    kind: typing.Literal["not"] = "not"
    operand: "Expr"


Expr = Annotated[
    Union[Num, Vec, Name, Attr, Call, BinOp, Neg, Compare, BoolOp, Not],
    Field(discriminator="kind"),
]


def const_value(e: Any) -> float | None:
    """The value of a constant numeric expression (numbers, unary minus and + - * /), or None.

    A pure function of the IR, here so that every layer (settings, the checker, the compilers) reads
    constants the same way without depending on the language layer.
    """
    if isinstance(e, Num):
        return e.value
    if isinstance(e, Neg):
        v = const_value(e.operand)
        return None if v is None else -v
    if isinstance(e, BinOp):
        a, b = const_value(e.left), const_value(e.right)
        if a is None or b is None:
            return None
        if e.op == "/" and b == 0:
            return None
        return {"+": a + b, "-": a - b, "*": a * b, "/": a / b if b else 0.0}[e.op]
    return None


# ---- formulas over fluents (the planner's level) ------------------------------


class Atom(Node):
    kind: typing.Literal["atom"] = "atom"
    pred: str
    args: list[str]
    arg_spans: list[Span] = []

    def __str__(self) -> str:
        return f"{self.pred}({', '.join(self.args)})"


class FNot(Node):
    kind: typing.Literal["fnot"] = "fnot"
    operand: "Formula"


class FAnd(Node):
    kind: typing.Literal["fand"] = "fand"
    left: "Formula"
    right: "Formula"


class FOr(Node):
    kind: typing.Literal["for"] = "for"
    left: "Formula"
    right: "Formula"


class FImplies(Node):
    kind: typing.Literal["fimplies"] = "fimplies"
    left: "Formula"
    right: "Formula"


class FQuant(Node):
    kind: typing.Literal["fquant"] = "fquant"
    quant: typing.Literal["forall", "exists"]
    var: str
    type: str
    body: "Formula"
    type_span: Span = NOSPAN


Formula = Annotated[
    Union[Atom, FNot, FAnd, FOr, FImplies, FQuant], Field(discriminator="kind")
]


class Literal(Node):
    """An atom or its negation: what effects (and flat preconditions) are made of."""

    atom: Atom
    positive: bool = True
    # `forall c: cube. lit`: the literal for every object of a type (side effects only, a PDDL universal effect)
    each: Param | None = None

    def __str__(self) -> str:
        text = str(self.atom) if self.positive else f"not {self.atom}"
        return f"forall {self.each.name}: {self.each.type}. {text}" if self.each is not None else text


# ---- definitions -----------------------------------------------------------


Mode = typing.Literal["define", "replace", "extend"]


class Prop(Node):
    """`name = value`: a physical property, a setting or a config field."""

    name: str
    value: Union[Expr, "Box", str]  # a region only for the gripper's `workspace`


class TypeDef(Node):
    name: str
    props: list[Prop] = []
    mode: Mode = "define"


class Param(Node):
    name: str
    type: str
    type_span: Span = NOSPAN


class Predicate(Node):
    """A fluent. With a grounding it is geometric (evaluated by L); without, symbolic."""

    name: str
    params: list[Param] = []
    grounding: Expr | None = None
    encoding: list[Prop] = []
    mode: Mode = "define"

    @property
    def symbolic(self) -> bool:
        return self.grounding is None


class ContextSlot(Node):
    """Extra observation slots of a skill: `nearest TYPE` or `pred(o, *)` objects, zero-padded, or (form
    "mean") one slot holding the mean of what every `pred(o, *)` object would show, e.g. the middle of a
    pyramid top's two bases, where a tower's top has its one base."""

    name: str
    form: typing.Literal["nearest", "related", "mean"]
    type: str = ""
    pred: str = ""
    args: list[str] = []  # '*' marks the slot's object
    max: int = 1


class Operator(Node):
    name: str
    params: list[Param] = []
    pre: list[Formula] = []
    eff: list[Literal] = []
    # side effects: literals the action leaves true or false that are not the skill's goal (it is not trained
    # for them); the planner and the executor's expectations count on them, the skill's reward does not
    side: list[Literal] = []
    train_on: list[str] = []
    context: list[ContextSlot] = []
    config: list[Prop] = []
    frame: str | None = None  # "o.goal": the skill's observation and goal positions are relative to this point
    # where its initial states come from: "plans" (None: the states where training plans apply it) or
    # "preconditions" (every state along them where it is applicable: recovery operators no plan uses)
    train_from: str | None = None
    mode: Mode = "define"
    clause_spans: dict[str, Span] = {}

    def signature(self) -> str:
        return f"{self.name}({', '.join(f'{p.name}: {p.type}' for p in self.params)})"

    def outcome(self) -> list[Literal]:
        """Every literal the planner expects after the action: its effects, then its side effects."""
        return self.eff + self.side


class Range(Node):
    center: Expr
    half: Expr


class Box(Node):
    ranges: list[Range]


class PlaceTable(Node):
    """`place a, b on table within (X +- DX, Y +- DY) [separation D] [yaw C +- H]`."""

    kind: typing.Literal["place_table"] = "place_table"
    objects: list[str]
    box: Box
    separation: Expr | None = None
    yaw: Range | None = None  # turn about the vertical, uniform in the range; None: not turned


class PlaceOn(Node):
    """`place b on a [offset (DX +- HX, DY +- HY)] [yaw C +- H]`: b rests on a's top face, its centre
    offset from a's by a draw from the offset box (default: right above it). `a` is placed on an earlier line."""

    kind: typing.Literal["place_on"] = "place_on"
    objects: list[str]
    base: str
    base_span: Span = NOSPAN
    offset: Box | None = None
    yaw: Range | None = None


class PlaceAt(Node):
    """`place a at (X, Y) [yaw C +- H]`: a rests on the table with its centre at a fixed (X, Y)."""

    kind: typing.Literal["place_at"] = "place_at"
    objects: list[str]
    pos: Vec
    yaw: Range | None = None


class PlaceFree(Node):
    kind: typing.Literal["place_free"] = "place_free"
    obj: str
    box: Box
    clearance: Expr | None = None


InitStmt = Annotated[Union[PlaceTable, PlaceOn, PlaceAt, PlaceFree], Field(discriminator="kind")]
# the statements that place bodies (every statement but the gripper's `place grip within`)
BodyPlacement = Union[PlaceTable, PlaceOn, PlaceAt]


class LayoutTable(Node):
    kind: typing.Literal["layout_table"] = "layout_table"
    obj: str
    box: Box


class LayoutOffset(Node):
    kind: typing.Literal["layout_offset"] = "layout_offset"
    obj: str
    base: str
    offset: Vec
    base_span: Span = NOSPAN


class LayoutSeparation(Node):
    kind: typing.Literal["layout_separation"] = "layout_separation"
    value: Expr


LayoutStmt = Annotated[
    Union[LayoutTable, LayoutOffset, LayoutSeparation], Field(discriminator="kind")
]


class ObjectDecl(Node):
    name: str
    type: str
    type_span: Span = NOSPAN


class Task(Node):
    name: str
    training: bool = False
    objects: list[ObjectDecl] = []
    init: list[InitStmt] = []
    layout: list[LayoutStmt] = []
    facts: list[Atom] = []
    goal: list[Formula] = []
    config: list[Prop] = []
    mode: Mode = "define"
    clause_spans: dict[str, Span] = {}


# ---- spec tests: `test NAME { ... }` blocks and the checks inside them --------------


class PlanCheck(Node):
    """`plan T: length N, starts A B, contains C` or `plan T: none`."""

    kind: typing.Literal["plan"] = "plan"
    task: str
    none: bool = False
    length: int | None = None
    starts: list[Atom] = []
    contains: list[Atom] = []
    optimal: bool = False


class Place(Node):
    """`a at (x, y, z)`: an object's position (the gripper's pinch point, a body's centre)."""

    kind: typing.Literal["at"] = "at"
    obj: str
    pos: Vec


class GoalAt(Node):
    """`goal a at (x, y, z)`: where an object's goal position is in a written configuration."""

    kind: typing.Literal["goal_at"] = "goal_at"
    obj: str
    pos: Vec


class Opening(Node):
    """`opening 5 cm`: the gripper's opening in a written configuration."""

    kind: typing.Literal["opening"] = "opening"
    value: Expr


class Touching(Node):
    """`touching grip.left_finger, a`: these two bodies are in contact (only these pairs are)."""

    kind: typing.Literal["touching"] = "touching"
    a: str
    a_part: str | None = None
    b: str
    b_part: str | None = None


ConfigStmt = Annotated[Union[Place, GoalAt, Opening, Touching], Field(discriminator="kind")]


class GroundingCheck(Node):
    """In a written configuration, a (possibly negated) ground literal holds."""

    kind: typing.Literal["holds"] = "holds"
    literal: Literal


class SceneBlock(Node):
    """`scene TASK { config... }` followed by `holds` checks, which are evaluated in that configuration."""

    kind: typing.Literal["scene"] = "scene"
    task: str
    config: list[ConfigStmt] = []
    checks: list[GroundingCheck] = []


class SamplingCheck(Node):
    """`sample OP: rate >= 90%, episodes 50`: L⁻¹ realises OP's initial set, every state satisfies its preconditions."""

    kind: typing.Literal["sample"] = "sample"
    operator: str
    rate: float = 1.0
    episodes: int = 50


class ComposeCheck(Node):
    """`compose T: static` or `compose T: measured >= 90%, episodes 20[, skills scripted|trained]`.

    `measured`: run the skills along T's plan and measure the rate at which each one's goal set lands in the
    next one's initial set (the measured composability); otherwise check it on the plan's symbolic states.
    """

    kind: typing.Literal["compose"] = "compose"
    task: str
    measured: bool = False
    rate: float = 1.0
    episodes: int = 20
    skills: typing.Literal["auto", "trained", "scripted"] = "auto"
    # where the deprecated spelling `compose T: handoff ...` was written (its `handoff`), else None
    old_spelling: Span | None = None


class SkillCheck(Node):
    """`skill OP: success >= 90%, episodes 20` (needs trained skills)."""

    kind: typing.Literal["skill"] = "skill"
    operator: str
    rate: float = 0.9
    episodes: int = 20


class ChainCheck(Node):
    """`chain A -> B: success >= 80%, episodes 20`: how often B's preconditions hold where A's trained skill
    ended, where A is followed by B in a training task's plan (needs trained skills)."""

    kind: typing.Literal["chain"] = "chain"
    first: str
    second: str
    rate: float = 0.8
    episodes: int = 20
    # where the deprecated spelling `handoff A -> B: ...` was written (its `handoff`), else None
    old_spelling: Span | None = None


Check = Annotated[Union[PlanCheck, SceneBlock, SamplingCheck, ComposeCheck, SkillCheck, ChainCheck],
                  Field(discriminator="kind")]


class TestBlock(Node):
    """`test NAME { ... }`: the spec's own tests, run by `sicdsl test` and the pytest plugin."""

    __test__ = False  # not a pytest test class, though its name starts with `Test`

    name: str
    checks: list[Check] = []
    mode: Mode = "define"


class Import(Node):
    path: str


class Drop(Node):
    what: typing.Literal["type", "predicate", "operator", "task", "test"]
    name: str


Definition = Union[TypeDef, Predicate, Operator, Task]


class Settings(Node):
    """`settings { name = value ... }`: domain-wide numbers (episode length, table height...)."""

    props: list[Prop] = []


# What a file holds at the top level, in source order.
Item = Union[Import, Drop, Settings, TypeDef, Predicate, Operator, Task, TestBlock]


class Comment(BaseModel):
    line: int
    col: int
    text: str


class SpecFile(BaseModel):
    """One parsed file, items in source order (imports and drops included)."""

    path: str
    domain: str | None = None
    domain_span: Span = NOSPAN
    items: list[Item] = []
    comments: list[Comment] = []


class Domain(BaseModel):
    """A spec after its imports, replacements, extensions and drops are applied."""

    name: str
    path: str
    types: dict[str, TypeDef] = {}
    predicates: dict[str, Predicate] = {}
    operators: dict[str, Operator] = {}
    tasks: dict[str, Task] = {}
    tests: dict[str, TestBlock] = {}
    settings: dict[str, Prop] = {}
    files: list[str] = []

    def training_tasks(self) -> list[str]:
        return [t.name for t in self.tasks.values() if t.training]

    def training_tasks_of(self, op_name: str) -> list[str]:
        """The tasks operator `op_name` trains on: its `train_on`, else the tasks marked `training`."""
        return self.operators[op_name].train_on or self.training_tasks()


BUILTIN_TYPES = ("gripper",)


# Fields added after skills were shipped, left out of the structure while unset, so that the spec and skill
# hashes of specs that do not use them (and so the runs and manifests keyed by them) stay what they were.
_LATER_OPTIONAL = ("frame", "train_from", "side", "each", "yaw", "offset")
# Fields that say where a node was written or how, not what it means.
_NOT_STRUCTURE = ("span", "arg_spans", "type_span", "base_span", "text", "clause_spans", "old_spelling")
# Spec-test names changed after skills were shipped, by the node's `kind`: (the kind, {field: name}) the
# structure gives them, the names the spec hashes were taken under, so that those hashes (which the shipped
# skills are keyed by) stay what they were. The composability checks were called hand-off checks: the kind
# "chain" (`chain A -> B`) was "handoff", the field `measured` of `compose T: measured` was `handoff`.
_HASHED_AS: dict[str, tuple[str, dict[str, str]]] = {
    "compose": ("compose", {"measured": "handoff"}),
    "chain": ("handoff", {}),
}


def structure(model: BaseModel) -> Any:
    """The model as plain data without spans, for comparing two parses (and hashing a spec or a skill).

    Renamed spec-test kinds and fields appear under the names they had when the shipped specs were hashed
    (`_HASHED_AS`), so a spelling's rename changes no spec hash.
    """

    def strip(x: Any) -> Any:
        # loops, not comprehensions: one Python frame per level of the IR, which expressions nest deeply
        if isinstance(x, dict):
            out: dict[str, Any] = {}
            kind = x.get("kind")
            hashed_as = _HASHED_AS.get(kind) if type(kind) is str else None
            for k, v in x.items():
                if k in _NOT_STRUCTURE or (k in _LATER_OPTIONAL and v in (None, [])):
                    continue
                if hashed_as is not None:
                    if k == "kind":
                        v = hashed_as[0]
                    k = hashed_as[1].get(k, k)
                out[k] = strip(v)
            return out
        if isinstance(x, list):
            items = []
            for v in x:
                items.append(strip(v))
            return items
        return x

    return strip(model.model_dump())


for _m in list(globals().values()):
    if isinstance(_m, type) and issubclass(_m, BaseModel) and _m is not BaseModel:
        _m.model_rebuild()
