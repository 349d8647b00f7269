"""What defines a skill: the content its hash is taken of, and the first difference between two skills.

A skill is the goal-conditioned MDP of one operator. Its content is, each written as the canonical spec text
`sicdsl fmt` prints (so that a difference reads like the spec):

- `operator`: the operator without its side effects (they are the planner's, not the skill's) and without the
  training settings of its `config { }` (how a skill is trained is not what it is; `episode_steps` stays);
- `predicates`: the predicates its preconditions, effects, context slots and starts use, without `ask` (what a
  chain asks for, not what training draws from);
- `types`: the types of every object in the scenes it runs in;
- `settings`: the settings (episode length, settle window, sampler);
- `scenes`: each scene it runs in, as its task's objects, initial scene, goal layout and facts (not the task's
  goal: the skill does not see it);
- `starts`: its starts, each as its scene, its ground action and the literals it realises, as often as the
  sampler draws it, without their positions in the plans.

Two specs that agree on all of it define the same skill, whatever else they hold (another operator, another
task, an operator that only lengthens the plans); the skill hash is the hash of this content, so a trained
skill is found by it from any spec. What one differs in is named field by field.
"""

from __future__ import annotations

import hashlib
import json
import re

from sicdsl import ir
from sicdsl.checked import CheckedSpec
from sicdsl.language import formulas
from sicdsl.language.formatter import format_spec
from sicdsl.planning.starts import SkillStart, skill_starts

CONTENT_FORMAT = "sicdsl-skill-3"
FIELDS = ("operator", "predicates", "types", "settings", "scenes", "starts")


_POSITIONS = ("span", "arg_spans", "type_span", "base_span", "text")
_BY_NAME = ("props", "encoding", "config")  # read by name, never by position: their order means nothing


def _without_positions(item):
    """`item` as if written nowhere, in SI units to full precision, its named fields in name order: the canonical
    text then depends on what it says, not on how or in which order it was written."""

    def strip(x):
        if isinstance(x, dict):
            out = {k: ({c: ir.NOSPAN.model_dump() for c in v} if k == "clause_spans" else strip(v))
                   for k, v in x.items() if k not in _POSITIONS}
            if out.get("kind") == "num":
                out["text"] = repr(float(out["value"]))
            for k in _BY_NAME:
                if isinstance(out.get(k), list) and all(isinstance(v, dict) and "name" in v for v in out[k]):
                    out[k] = sorted(out[k], key=lambda v: v["name"])
            return out
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    return type(item).model_validate(strip(item.model_dump()))


def _text(*items) -> str:
    return format_spec(ir.SpecFile(path="skill", items=[_without_positions(i) for i in items]), "").strip()


def skill_content(checked: CheckedSpec, op_name: str, starts: list[SkillStart] | None = None) -> dict:
    """The content that defines operator `op_name`'s skill (see the module docstring)."""
    domain = checked.domain
    op = domain.operators[op_name]
    starts = starts if starts is not None else skill_starts(checked, op_name)
    tasks = sorted({st.task for st in starts})
    # side effects are the planner's; of the config only the episode length defines the MDP (the trainer's and
    # the recipe's settings say how a skill is trained, not what it is)
    op_text = _text(op.model_copy(update={"side": [], "config": [p for p in op.config if p.name == "episode_steps"]}))
    used = {lit[0] for st in starts for lit in st.literals} | {lit.atom.pred for lit in op.eff}
    used |= {slot.pred for slot in op.context if slot.pred}
    used |= {name for name in domain.predicates if re.search(rf"\b{re.escape(name)}\(", op_text)}
    types = {o.type for t in tasks for o in domain.tasks[t].objects} | {p.type for p in op.params}
    settings = sorted(domain.settings.values(), key=lambda p: p.name)
    return {
        "format": CONTENT_FORMAT,
        "operator": op_text,
        "predicates": {n: _text(domain.predicates[n].model_copy(update={
            "encoding": [e for e in domain.predicates[n].encoding if e.name != "ask"]}))
            for n in sorted(used) if n in domain.predicates},
        "types": {n: _text(domain.types[n]) for n in sorted(types) if n in domain.types},
        "settings": _text(ir.Settings(props=settings)) if settings else "",
        "scenes": {t: _text(domain.tasks[t].model_copy(update={"goal": [], "training": False, "config": []}))
                   for t in tasks},
        "starts": sorted(f"{st.task}: {formulas.action_str(st.action)}: " +
                         ", ".join(sorted(map(formulas.literal_str, st.literals))) for st in starts),
    }


def content_hash(content: dict) -> str:
    """The skill hash: 16 hex digits of the SHA-256 of the content's canonical JSON."""
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]


def skill_hash(checked: CheckedSpec, op_name: str, starts: list[SkillStart] | None = None) -> str:
    """The hash of what defines operator `op_name`'s skill in `checked` (its MDP, no plan positions)."""
    return content_hash(skill_content(checked, op_name, starts))


_KIND = {"predicates": "predicate", "types": "type", "scenes": "scene of task"}


def first_difference(skill: dict, here: dict) -> str | None:
    """Where a skill's recorded content first differs from the content a spec defines, in words, e.g.
    "type cube: `half_size = 2.5 cm` in the skill, `half_size = 2 cm` here"; None when they agree."""
    for field in FIELDS:
        a, b = skill.get(field), here.get(field)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            for name in sorted(set(a) | set(b)):
                if a.get(name) != b.get(name):
                    what = f"{_KIND[field]} {name}"
                    if name not in b:
                        return f"{what}: in the skill, not here"
                    if name not in a:
                        return f"{what}: here, not in the skill"
                    return f"{what}: {_line_difference(a[name], b[name])}"
        if field == "starts" and isinstance(a, list) and isinstance(b, list):
            from collections import Counter

            only_skill, only_here = sorted((Counter(a) - Counter(b)).elements()), sorted((Counter(b) - Counter(a)).elements())
            if only_skill:
                return f"starts: `{only_skill[0]}` in the skill{' once more' if only_skill[0] in b else ''}, not here"
            if only_here:
                return f"starts: `{only_here[0]}` here{' once more' if only_here[0] in a else ''}, not in the skill"
            return "starts: their order"
        if isinstance(a, str) and isinstance(b, str):
            return f"{field}: {_line_difference(a, b)}"
        return f"{field}: differs"
    if skill.get("format") != here.get("format"):
        return f"format: {skill.get('format')} in the skill, {here.get('format')} here"
    return None


def _line_difference(a: str, b: str) -> str:
    """The first line where two canonical texts part, trailing commas aside (a condition added after the
    last one moves the comma, which is not the difference); a line of the same key (`half_size = ...`) on
    both sides is one change, wherever it stands."""
    import difflib

    la = [x.strip().rstrip(",") for x in a.splitlines()]
    lb = [x.strip().rstrip(",") for x in b.splitlines()]
    removed = [x for x in la if x not in lb]
    added = [y for y in lb if y not in la]
    for x in removed:
        key = _key(x)
        same = next((y for y in added if key and _key(y) == key), None)
        if same is not None:
            return f"`{x}` in the skill, `{same}` here"
    for tag, i1, _, j1, _ in difflib.SequenceMatcher(a=la, b=lb, autojunk=False).get_opcodes():
        if tag == "replace":
            return f"`{la[i1]}` in the skill, `{lb[j1]}` here"
        if tag == "delete":
            return f"`{la[i1]}` in the skill, not here"
        if tag == "insert":
            return f"`{lb[j1]}` here, not in the skill"
    return "only in layout"


def _key(line: str) -> str:
    """What a line sets: `half_size` of `half_size = 2 cm`, `predicate in_air` of its definition."""
    head = line.split(" = ", 1)[0] if " = " in line else line.split("(", 1)[0]
    return head if head != line else ""


__all__ = ["CONTENT_FORMAT", "content_hash", "first_difference", "skill_content", "skill_hash"]
