"""`sicdsl train --method lr|cb|bp` and `sicdsl eval --policy` as a user runs them, on a tiny budget."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cli_runner import both_entry_points, one_error_line, sicdsl  # noqa: F401 - the fixture runs every test both ways

ROOT = Path(__file__).resolve().parents[1]
SPEC = str(ROOT / "specs" / "blocks.sic")
TINY = ("--steps", "300", "--no-progress", "--config", "eval_episodes=1", "hidden_sizes=16,16", "eval_every=0",
        "curriculum_check_every=100", "curriculum_window=1")


@pytest.mark.parametrize("method", ["cb"])  # every method trains end to end in tests/test_baselines.py
def test_a_baseline_trains_and_evaluates_on_every_task_from_the_spec(tmp_path, method, both_entry_points):
    if both_entry_points != "console-script":
        pytest.skip("trains for real: once is enough")
    r = sicdsl("train", SPEC, "--method", method, *TINY, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "episodes of 300 steps" in r.stdout  # InTowerOfTwo: the six planned operators' 50 steps each
    run = tmp_path / "runs" / f"blocks-{method}"
    manifest = json.loads((run / "seed0" / "manifest.json").read_text())
    assert manifest["method"] == method and manifest["steps"] >= 300 and manifest["task"] == "InTowerOfTwo"
    for task, steps in (("InTowerOfTwo", 300), ("InTowerOfThree", 450)):  # a third cube: the padded slots see it
        r = sicdsl("eval", SPEC, "--task", task, "--policy", str(run), "--episodes", "2", "--json-out",
                   str(tmp_path / f"{task}.json"), cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        result = json.loads((tmp_path / f"{task}.json").read_text())
        assert result["episode_steps"] == steps and len(result["runs"]["seed0"]["episodes"]) == 2


def test_a_training_slots_run_says_in_one_line_where_it_does_not_fit(tmp_path):
    r = sicdsl("train", SPEC, "--method", "cb", "--slots", "training", "--out", str(tmp_path / "cb"), "--steps", "50",
               "--no-progress", "--config", "hidden_sizes=16,16", "eval_every=0", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "2 fixed object slots (--slots training)" in r.stdout
    assert "resume it with --slots training" in one_error_line(
        sicdsl("train", SPEC, "--method", "cb", "--slots", "largest", "--resume", "--out", str(tmp_path / "cb"),
               "--steps", "60", cwd=tmp_path))
    assert "`InPyramid` has 3 bodies" in one_error_line(
        sicdsl("eval", SPEC, "--task", "InPyramid", "--policy", str(tmp_path / "cb"), "--episodes", "1", cwd=tmp_path))


def test_an_object_slots_run_evaluates_on_a_task_of_more_cubes(tmp_path):
    r = sicdsl("train", SPEC, "--method", "bp", "--slots", "objects", "--out", str(tmp_path / "bp"), "--steps", "50",
               "--no-progress", "--config", "hidden_sizes=16,16", "eval_every=0", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "one slot per body, networks shared across objects (--slots objects)" in r.stdout
    r = sicdsl("eval", SPEC, "--task", "InTwoTower", "--policy", str(tmp_path / "bp"), "--episodes", "1", "--json-out",
               str(tmp_path / "e.json"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert len(json.loads((tmp_path / "e.json").read_text())["runs"]["seed0"]["episodes"]) == 1
    assert "need two or more hidden layers" in one_error_line(
        sicdsl("train", SPEC, "--method", "bp", "--slots", "objects", "--out", str(tmp_path / "bp2"), "--steps", "50",
               "--config", "hidden_sizes=16", cwd=tmp_path))


def test_baseline_flags_that_do_not_apply_are_one_line(tmp_path):
    assert "--target is not a setting of a monolithic baseline" in one_error_line(
        sicdsl("train", SPEC, "--method", "bp", "--target", "90%", cwd=tmp_path))
    assert "--task names a baseline's training task" in one_error_line(
        sicdsl("train", SPEC, "--task", "InTowerOfTwo", cwd=tmp_path))
    assert "--policy" in one_error_line(sicdsl("eval", SPEC, "--task", "InTowerOfTwo", "--policy", str(tmp_path / "none"),
                                               cwd=tmp_path))
    # a start curriculum of the other kind: one line, before anything is made
    assert "'none' (every episode from its stage's start) or 'plan'" in one_error_line(
        sicdsl("train", SPEC, "--method", "cb", "--config", "start_curriculum=reverse", cwd=tmp_path))
    assert "a skill starts there already" in one_error_line(
        sicdsl("train", SPEC, "--retrain", "--config", "start_curriculum=plan", cwd=tmp_path))
    assert "--slots sizes a baseline's input" in one_error_line(
        sicdsl("train", SPEC, "--slots", "training", "--steps", "10", cwd=tmp_path))
    assert not (tmp_path / "runs").exists()


def test_a_cb_run_with_stage_episodes_says_each_stages_length_and_the_others_refuse_it(tmp_path):
    r = sicdsl("train", SPEC, "--method", "cb", "--out", str(tmp_path / "cb"), "--steps", "100", "--no-progress",
               "--config", "hidden_sizes=16,16", "eval_every=0", "n_envs=1", "stage_episodes=plan", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "episodes of 150 / 150 / 300 steps in its 3 stages (stage_episodes=plan)" in r.stdout
    manifest = json.loads((tmp_path / "cb" / "seed0" / "manifest.json").read_text())
    assert manifest["steps"] == 150 and [s.get("episode_steps") for s in manifest["stages"]] == [150, 150, None]
    assert "Landmark-Rewarding trains on one stage, the task" in one_error_line(
        sicdsl("train", SPEC, "--method", "lr", "--out", str(tmp_path / "lr"), "--steps", "50",
               "--config", "stage_episodes=plan", cwd=tmp_path))
    assert "a skill's episode is its operator's" in one_error_line(
        sicdsl("train", SPEC, "--skills", "Reach", "--out", str(tmp_path / "set"), "--steps", "50",
               "--config", "stage_episodes=plan", cwd=tmp_path))
