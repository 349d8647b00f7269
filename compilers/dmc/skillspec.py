"""What a compiled skill task is given, with no scene needed: its starts, and the objects its context slots hold.

The starts are read off the training plans by the planning layer (sicdsl/planning/starts.py) and passed to
`SkillTask`; the compiler itself plans nothing.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from sicdsl import ir
from sicdsl.language.formulas import Fact, GroundLiteral


@dataclass
class SkillStart:
    """One element of a skill's initial set: a state along a training task's plan (`step` -1: a recorded state)."""

    task: str
    step: int
    action: tuple[str, ...]
    binding: dict[str, str]
    state: frozenset
    literals: list[GroundLiteral]


def related_objects(slot: ir.ContextSlot, binding: dict[str, str], facts: Iterable[Fact]) -> list[str]:
    """The objects a `pred(o, *)` context slot holds: the `*` of every fact that matches it under `binding`."""
    found = []
    for pred, args in sorted(facts):
        if pred != slot.pred or len(args) != len(slot.args):
            continue
        star = None
        for want, got in zip(slot.args, args):
            if want == "*":
                star = got
            elif binding.get(want, want) != got:
                break
        else:
            if star is not None:
                found.append(star)
    return found


def effect_literals(op: ir.Operator, binding: dict[str, str]) -> list[GroundLiteral]:
    """The operator's effects (not its side effects) as ground literals under `binding`."""
    return [(lit.atom.pred, tuple(binding[a] for a in lit.atom.args), lit.positive) for lit in op.eff]
