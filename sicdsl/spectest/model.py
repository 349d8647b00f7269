"""The IR of spec tests: `test NAME { ... }` blocks and the checks inside them."""

from __future__ import annotations

from typing import Annotated, Literal as L, Union

from pydantic import Field

from sicdsl.ir import Atom, Expr, Literal, Node, Vec


class PlanCheck(Node):
    """`plan T: length N, starts A B, contains C` or `plan T: none`."""

    kind: L["plan"] = "plan"
    task: str
    none: bool = False
    length: int | None = None
    starts: list[Atom] = []
    contains: list[Atom] = []
    optimal: bool = False


class Place(Node):
    """`a at (x, y, z)`: an object's position (the gripper's pinch point, a body's centre)."""

    kind: L["at"] = "at"
    obj: str
    pos: Vec


class GoalAt(Node):
    kind: L["goal_at"] = "goal_at"
    obj: str
    pos: Vec


class Opening(Node):
    kind: L["opening"] = "opening"
    value: Expr


class Touching(Node):
    """`touching grip.left_finger, a`: these two bodies are in contact (only these pairs are)."""

    kind: L["touching"] = "touching"
    a: str
    a_part: str | None = None
    b: str
    b_part: str | None = None


ConfigStmt = Annotated[Union[Place, GoalAt, Opening, Touching], Field(discriminator="kind")]


class GroundingCheck(Node):
    """In a written configuration, a (possibly negated) ground literal holds."""

    kind: L["holds"] = "holds"
    literal: Literal


class SceneBlock(Node):
    """`in TASK { config... }` followed by `holds` checks, which are evaluated in that configuration."""

    kind: L["scene"] = "scene"
    task: str
    config: list[ConfigStmt] = []
    checks: list[GroundingCheck] = []


class SamplingCheck(Node):
    """`sample OP: rate >= 90%, episodes 50`: L⁻¹ realises OP's initial set, every state satisfies its preconditions."""

    kind: L["sample"] = "sample"
    operator: str
    rate: float = 1.0
    episodes: int = 50


class ComposeCheck(Node):
    """`compose T: static` or `compose T: handoff >= 90%, episodes 20[, skills scripted|trained]`."""

    kind: L["compose"] = "compose"
    task: str
    handoff: bool = False
    rate: float = 1.0
    episodes: int = 20
    skills: L["auto", "trained", "scripted"] = "auto"


class SkillCheck(Node):
    """`skill OP: success >= 90%, episodes 20` (needs trained skills)."""

    kind: L["skill"] = "skill"
    operator: str
    rate: float = 0.9
    episodes: int = 20


class HandoffCheck(Node):
    """`handoff A -> B: >= 80%, episodes 20` (needs trained skills)."""

    kind: L["handoff"] = "handoff"
    first: str
    second: str
    rate: float = 0.8
    episodes: int = 20


Check = Annotated[Union[PlanCheck, SceneBlock, SamplingCheck, ComposeCheck, SkillCheck, HandoffCheck],
                  Field(discriminator="kind")]


class TestBlock(Node):
    name: str
    checks: list[Check] = []
    mode: L["define", "replace", "extend"] = "define"


for _m in (PlanCheck, Place, GoalAt, Opening, Touching, GroundingCheck, SceneBlock, SamplingCheck, ComposeCheck,
           SkillCheck, HandoffCheck, TestBlock):
    _m.model_rebuild()
