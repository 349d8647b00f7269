"""`ask`: what a chain asks a skill for, set per predicate (`with { ask = 16 cm }`).

Training draws desired goals from the whole goal set; a chain asks for one point of it, by default the
middle. The ask must lie in the set, applies to a height or scalar condition only, and changes no skill.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from sicdsl.diagnostics import SpecError
from sicdsl.language.checker import check_spec

SPECS = Path(__file__).resolve().parents[1] / "specs"
BLOCKS = SPECS / "blocks.sic"


def spec(tmp_path: Path, text: str) -> Path:
    shutil.copy(BLOCKS, tmp_path / "blocks.sic")
    p = tmp_path / "ask.sic"
    p.write_text('import "blocks.sic"\n' + text)
    return p


def errors(tmp_path: Path, text: str) -> list[str]:
    with pytest.raises(SpecError) as e:
        check_spec(spec(tmp_path, text))
    return [d.message for d in e.value.diagnostics if d.severity == "error"]


def test_ask_inside_the_goal_set_checks(tmp_path):
    # blocks.sic: in_air is height >= 5 cm with { span = 3 cm }, tol 2 cm by default: the goal set is 7-10 cm
    d = check_spec(spec(tmp_path, "extend predicate in_air(o: cube) with { ask = 9 cm }\n")).domain
    enc = {q.name for q in d.predicates["in_air"].encoding}
    assert enc == {"span", "ask"}
    check_spec(spec(tmp_path, "predicate low(o: cube) := height(o.pos) <= 8 cm with { ask = 3 cm }\n"))


@pytest.mark.parametrize("text, message", [
    ("extend predicate in_air(o: cube) with { ask = 12 cm }\n", "`ask` 0.12 m is outside the goal set `in_air`'s skills are trained on, [0.07 m, 0.1 m]"),
    ("extend predicate in_air(o: cube) with { ask = 6 cm }\n", "outside the goal set"),
    ("extend predicate close_to(g: gripper, o: cube) with { ask = 2 cm }\n", "`ask` needs a grounding with exactly one height or scalar condition; `close_to`'s has 0"),
    ('extend predicate in_air(o: cube) with { ask = "high" }\n', "`ask` must be a constant"),
    # below 8 cm: 8 - tol - span reaches under the table, but a cube's centre rests at 2.5 cm at the lowest
    ("predicate low(o: cube) := height(o.pos) <= 8 cm with { ask = 1 cm }\n", "[0.025 m, 0.06 m]"),
])
def test_ask_outside_the_goal_set_or_on_another_form_is_an_error(tmp_path, text, message):
    assert any(message in m for m in errors(tmp_path, text)), errors(tmp_path, text)


def test_ask_changes_no_skill_hash(tmp_path):
    from sicdsl.learning.skillset import skill_hash

    base = check_spec(BLOCKS)
    asked = check_spec(spec(tmp_path, "extend predicate in_air(o: cube) with { ask = 9.5 cm }\n"))
    assert asked.spec_hash() != base.spec_hash()
    for op in ("Reach", "LiftUp", "StackOn"):
        assert skill_hash(asked, op) == skill_hash(base, op)


def test_a_chain_asks_for_the_ask_and_training_still_draws_the_whole_set(tmp_path):
    from compilers.dmc.encoding import EncodingError, GoalEncoding
    from compilers.dmc.tasks import SceneRuntime

    checked = check_spec(spec(tmp_path, "extend predicate in_air(o: cube) with { ask = 9.5 cm }\n"))
    rt = SceneRuntime(checked, "InTowerOfTwo")
    lits = [("in_air", ("a",), True), ("grasped", ("grip", "a"), True)]
    enc = GoalEncoding(checked.domain, lits, rt.idx)
    s = rt.snap()
    sl = enc.slices[0]
    assert sl.kind == "height" and sl.ask == pytest.approx(0.095)
    assert enc.nominal_desired(s)[sl.start] == pytest.approx(0.095)
    drawn = np.array([enc.sample_desired(s, np.random.default_rng(k))[sl.start] for k in range(200)])
    assert drawn.min() < 0.08 and drawn.max() > 0.09 and (0.07 - 1e-12 <= drawn).all() and (drawn <= 0.1 + 1e-12).all()
    # without an ask, the middle of 7-10 cm
    plain = GoalEncoding(check_spec(BLOCKS).domain, lits, rt.idx)
    assert plain.nominal_desired(s)[plain.slices[0].start] == pytest.approx(0.085)
    # a negated literal (PutDown's `not in_air`) is not asked for the positive condition's height
    neg = GoalEncoding(checked.domain, [("in_air", ("a",), False)], rt.idx)
    assert neg.slices[0].ask is None
    # the encoding refuses an ask outside the set too (a domain built without the checker)
    d = checked.domain.model_copy(deep=True)
    pred = d.predicates["in_air"]
    ask = next(q for q in pred.encoding if q.name == "ask")
    d.predicates["in_air"] = pred.model_copy(update={"encoding": [
        q if q.name != "ask" else ask.model_copy(update={"value": ask.value.model_copy(update={"value": 0.2})})
        for q in pred.encoding]})
    with pytest.raises(EncodingError, match="ask 0.2 is outside the goal set its skill is trained on"):
        GoalEncoding(d, lits, rt.idx)


def test_the_retreat_spec_asks_liftup_for_16_cm():
    from compilers.dmc.encoding import GoalEncoding
    from compilers.dmc.tasks import SceneRuntime

    checked = check_spec(SPECS / "blocks_goalframe_no_reach_retreat.sic")
    rt = SceneRuntime(checked, "InPyramid")
    enc = GoalEncoding(checked.domain, [("in_air", ("b",), True)], rt.idx)
    assert (enc.slices[0].lo, enc.slices[0].hi) == pytest.approx((0.07, 0.17))
    assert enc.nominal_desired(rt.snap())[0] == pytest.approx(0.16)
