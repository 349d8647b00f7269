"""The typed intermediate representation of a spec (pydantic v2 models).

Every node carries the `Span` it came from, so later stages (checker, compilers,
samplers) can point back at the source. `structure()` drops spans, for
comparing the IR of two texts (the formatter's round-trip test).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal as L, Union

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

    kind: L["num"] = "num"
    value: float
    unit: str | None = None
    text: str = ""


class Vec(Node):
    kind: L["vec"] = "vec"
    items: list["Expr"]


class Name(Node):
    kind: L["name"] = "name"
    id: str


class Attr(Node):
    kind: L["attr"] = "attr"
    base: "Expr"
    attr: str


class Call(Node):
    kind: L["call"] = "call"
    func: str
    args: list["Expr"]


class BinOp(Node):
    kind: L["binop"] = "binop"
    op: L["+", "-", "*", "/"]
    left: "Expr"
    right: "Expr"


class Neg(Node):
    kind: L["neg"] = "neg"
    operand: "Expr"


class Compare(Node):
    kind: L["compare"] = "compare"
    op: L["<=", ">=", "<", ">", "==", "!="]
    left: "Expr"
    right: "Expr"


class BoolOp(Node):
    kind: L["boolop"] = "boolop"
    op: L["and", "or"]
    left: "Expr"
    right: "Expr"


class Not(Node):
    kind: L["not"] = "not"
    operand: "Expr"


Expr = Annotated[
    Union[Num, Vec, Name, Attr, Call, BinOp, Neg, Compare, BoolOp, Not],
    Field(discriminator="kind"),
]


# ---- formulas over fluents (the planner's level) ------------------------------


class Atom(Node):
    kind: L["atom"] = "atom"
    pred: str
    args: list[str]
    arg_spans: list[Span] = []

    def __str__(self) -> str:
        return f"{self.pred}({', '.join(self.args)})"


class FNot(Node):
    kind: L["fnot"] = "fnot"
    operand: "Formula"


class FAnd(Node):
    kind: L["fand"] = "fand"
    left: "Formula"
    right: "Formula"


class FOr(Node):
    kind: L["for"] = "for"
    left: "Formula"
    right: "Formula"


class FImplies(Node):
    kind: L["fimplies"] = "fimplies"
    left: "Formula"
    right: "Formula"


class FQuant(Node):
    kind: L["fquant"] = "fquant"
    quant: L["forall", "exists"]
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


Mode = L["define", "replace", "extend"]


class Prop(Node):
    """`name = value`: a physical property, a setting or a config field."""

    name: str
    value: Union[Expr, str]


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
    form: L["nearest", "related", "mean"]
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
    kind: L["place_table"] = "place_table"
    objects: list[str]
    box: Box
    separation: Expr | None = None


class PlaceFree(Node):
    kind: L["place_free"] = "place_free"
    obj: str
    box: Box
    clearance: Expr | None = None


InitStmt = Annotated[Union[PlaceTable, PlaceFree], Field(discriminator="kind")]


class LayoutTable(Node):
    kind: L["layout_table"] = "layout_table"
    obj: str
    box: Box


class LayoutOffset(Node):
    kind: L["layout_offset"] = "layout_offset"
    obj: str
    base: str
    offset: Vec
    base_span: Span = NOSPAN


class LayoutSeparation(Node):
    kind: L["layout_separation"] = "layout_separation"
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


class Import(Node):
    path: str


class Drop(Node):
    what: L["type", "predicate", "operator", "task", "test"]
    name: str


Definition = Union[TypeDef, Predicate, Operator, Task]


class Comment(BaseModel):
    line: int
    col: int
    text: str


class SpecFile(BaseModel):
    """One parsed file, items in source order (imports and drops included)."""

    path: str
    domain: str | None = None
    domain_span: Span = NOSPAN
    items: list[Any] = []  # Import, Drop, Settings, TypeDef, Predicate, Operator, Task, spectest TestBlock
    comments: list[Comment] = []


class Settings(Node):
    props: list[Prop] = []


class Domain(BaseModel):
    """A spec after its imports, replacements, extensions and drops are applied."""

    name: str
    path: str
    types: dict[str, TypeDef] = {}
    predicates: dict[str, Predicate] = {}
    operators: dict[str, Operator] = {}
    tasks: dict[str, Task] = {}
    tests: dict[str, Any] = {}  # spectest.model.TestBlock by name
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
_LATER_OPTIONAL = ("frame", "train_from", "side", "each")


def structure(model: BaseModel) -> Any:
    """The model as plain data without spans, for comparing two parses (and hashing a spec or a skill)."""

    def strip(x: Any) -> Any:
        if isinstance(x, dict):
            return {
                k: strip(v)
                for k, v in x.items()
                if k not in ("span", "arg_spans", "type_span", "base_span", "text", "clause_spans")
                and not (k in _LATER_OPTIONAL and v in (None, []))
            }
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    return strip(model.model_dump())


for _m in list(globals().values()):
    if isinstance(_m, type) and issubclass(_m, BaseModel) and _m is not BaseModel:
        _m.model_rebuild()
