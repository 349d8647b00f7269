"""Deprecated: the spec-test models live in `sicdsl.ir` (`ir.TestBlock`, `ir.PlanCheck`, ...).

Spec tests are part of a spec's IR, which the parser builds and the checker and
formatter read; keeping their models here made the language layer import the
spec-test runner's package. The old names still resolve, with a
DeprecationWarning, so that code importing them keeps working for one release.
`HandoffCheck` is `ir.ChainCheck` now (a hand-off is a recorded start state of
`sicdsl handoff`; the check of two consecutive skills is `chain A -> B`).
"""

from __future__ import annotations

from sicdsl.compat import moved

# every name this module defined or re-exported, each now in sicdsl.ir
_MOVED = ("PlanCheck", "Place", "GoalAt", "Opening", "Touching", "ConfigStmt", "GroundingCheck", "SceneBlock",
          "SamplingCheck", "ComposeCheck", "SkillCheck", "Check", "TestBlock",
          "Atom", "Expr", "Literal", "Node", "Vec")
_RENAMED = {"HandoffCheck": "ChainCheck"}

__getattr__ = moved(__name__, {**{name: "sicdsl.ir" for name in _MOVED},
                               **{old: f"sicdsl.ir:{new}" for old, new in _RENAMED.items()}})
