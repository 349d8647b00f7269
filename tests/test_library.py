"""The skill library: a skill is keyed by its MDP, found by that key from any spec, and a difference is named."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cli_runner import absolute_paths, sicdsl
from sicdsl.language.checker import check_spec
from sicdsl.learning.checkpoint import _with_legacy_hash, resume_keys
from sicdsl.learning.identity import content_hash, first_difference, skill_content
from sicdsl.learning.skillset import PACKAGE_SKILLS, SkillSetError, find_skill_sets, skill_record

ROOT = Path(__file__).resolve().parents[1]
BEST = ROOT / "specs" / "blocks_goalframe_no_reach_retreat.sic"
EXTRA_TASK = """
task InTowerOfFour {
  objects {
    grip: gripper
    a, b, c, d: cube
  }
  init {
    place a, b, c, d on table within (0 +- 20 cm, 0 +- 20 cm) separation 8 cm
    place grip within (0 +- 10 cm, 0 +- 10 cm, 25 cm +- 5 cm) clearance 15 cm
  }
  layout {
    a on table within (0 +- 15 cm, 0 +- 15 cm)
    b = a + (0, 0, 5 cm)
    c = b + (0, 0, 5 cm)
    d = c + (0, 0, 5 cm)
    separation 8 cm
  }
  facts { goal_on(b, a), goal_on(c, b), goal_on(d, c) }
  goal: in_goal(a), in_goal(b), in_goal(c), in_goal(d)
}
"""


@pytest.fixture
def importing(tmp_path) -> Path:
    spec = tmp_path / "four.sic"
    spec.write_text(f'import "{BEST}"\n' + EXTRA_TASK)
    return spec


def test_a_spec_that_only_adds_a_task_defines_the_same_skills(importing):
    base, mine = check_spec(BEST), check_spec(importing)
    for op in base.domain.operators:
        assert skill_content(mine, op) == skill_content(base, op), op


def test_a_skill_hash_has_no_plan_positions(tmp_path):
    """An operator that lengthens the training plan (a Retreat before each LiftUp) moves StackOn's starts to
    other steps, and StackOn stays the same skill."""
    putdown = check_spec(ROOT / "specs" / "blocks_goalframe_no_reach_putdown.sic")
    retreat = check_spec(BEST)
    assert content_hash(skill_content(retreat, "StackOn")) == content_hash(skill_content(putdown, "StackOn"))
    assert content_hash(skill_content(retreat, "LiftUp")) != content_hash(skill_content(putdown, "LiftUp"))


def test_a_difference_is_named_field_by_field(tmp_path):
    small = tmp_path / "small.sic"
    small.write_text(f'import "{BEST}"\nextend type cube {{\n  half_size = 2 cm\n}}\n')
    why = first_difference(skill_content(check_spec(BEST), "StackOn"), skill_content(check_spec(small), "StackOn"))
    assert why == "type cube: `half_size = 0.025` in the skill, `half_size = 0.02` here"
    asked = tmp_path / "asked.sic"
    asked.write_text(f'import "{BEST}"\nextend predicate in_air(o: cube) with {{ ask = 12 cm }}\n')
    assert first_difference(skill_content(check_spec(BEST), "LiftUp"), skill_content(check_spec(asked), "LiftUp")) is None


def test_the_shipped_skills_are_found_by_hash_from_an_importing_spec(importing):
    sets = find_skill_sets(check_spec(importing))
    assert list(sets) == [f"seed{k}" for k in range(5)]
    for paths in sets.values():
        assert {p.parent.parent.name for p in paths.values()} == {BEST.stem}  # the set that serves every operator


def test_skills_of_another_mdp_are_not_found_and_the_operators_are_named(tmp_path):
    small = tmp_path / "small.sic"
    small.write_text(f'import "{BEST}"\nextend type cube {{\n  half_size = 2 cm\n}}\n')
    with pytest.raises(SkillSetError, match=r"no trained skill matches `LiftUp`, `StackOn`, `PutDown`, `Retreat`"):
        find_skill_sets(check_spec(small))


def test_eval_of_an_importing_spec_needs_no_flag(importing):
    r = sicdsl("eval", str(importing), "--task", "InTowerOfFour", "--episodes", "1", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "note: skills found by their skill hash" in r.stderr
    assert "seed4:" in r.stdout


def test_shipped_manifests_are_stamped_and_portable():
    """The re-stamp script would change nothing, and no shipped manifest holds an absolute path."""
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "restamp_skills.py"), "--check"], capture_output=True,
                       text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr

    for m in PACKAGE_SKILLS.rglob("manifest.json"):
        assert absolute_paths(json.loads(m.read_text())) == [], m
    for m in PACKAGE_SKILLS.glob("*/seed*/*/manifest.json"):
        record = skill_record(m.parent)
        assert record["skill_hash"] == content_hash(record["skill_content"]), m


def test_a_checkpoint_of_the_previous_hash_resumes_under_it():
    current = {"skill_hash": "new", "skill_format": "sicdsl-skill-2", "legacy_skill_hash": "old"}
    saved = _with_legacy_hash({"skill_hash": "old"})
    keys = resume_keys(saved, current)
    assert "legacy_skill_hash" in keys and saved["legacy_skill_hash"] == current["legacy_skill_hash"]
    assert "skill_hash" in resume_keys({"skill_hash": "x", "skill_format": "sicdsl-skill-2"}, current)


def test_sicdsl_skills_lists_what_serves_a_spec(importing):
    r = sicdsl("skills", "--spec", str(importing))
    assert r.returncode == 0, r.stderr
    rows = [ln.split() for ln in r.stdout.splitlines()[1:-1]]
    serving = {row[0] for row in rows if row[-1] == "yes"}
    assert {f"{BEST.stem}/seed0/{op}" for op in ("LiftUp", "StackOn", "PutDown", "Retreat")} <= serving
    assert not any(row[0].startswith("blocks/") for row in rows if row[-1] == "yes")


def test_order_of_named_fields_means_nothing_but_every_digit_counts(tmp_path):
    base = check_spec(ROOT / "specs" / "blocks.sic")
    reordered = tmp_path / "reordered.sic"
    reordered.write_text('import "%s"\nreplace predicate in_goal(o: cube) := distance(o.pos, o.goal) <= 5 cm '
                         'with { spread = 0 cm  tol = 2 cm }\n' % (ROOT / "specs" / "blocks.sic"))
    assert skill_content(check_spec(reordered), "StackOn") == skill_content(base, "StackOn")
    nudged = tmp_path / "nudged.sic"
    nudged.write_text('import "%s"\nextend type cube {\n  half_size = 2.5000001 cm\n}\n' % (ROOT / "specs" / "blocks.sic"))
    assert "half_size" in first_difference(skill_content(base, "StackOn"), skill_content(check_spec(nudged), "StackOn"))


def test_a_skill_recorded_with_the_previous_hash_serves_by_it():
    from sicdsl.learning.skillset import legacy_skill_hash, serves, skill_hash

    checked = check_spec(ROOT / "specs" / "blocks.sic")
    wanted = (skill_hash(checked, "Reach"), legacy_skill_hash(checked, "Reach"))
    assert serves({"skill_hash": wanted[1]}, wanted)  # written before skill hashes had a format
    assert not serves({"skill_hash": wanted[0]}, wanted)
    assert serves({"skill_hash": wanted[0], "skill_format": "sicdsl-skill-3"}, wanted)
    assert not serves({"skill_hash": wanted[1], "skill_format": "sicdsl-skill-3"}, wanted)
