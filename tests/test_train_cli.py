"""`sicdsl train` as a user runs it: nothing trained is lost, every notice reaches the terminal, manifests
hold no path of the training machine."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cli_runner import absolute_paths, both_entry_points, one_error_line, sicdsl  # noqa: F401 - the fixture runs every test both ways

ROOT = Path(__file__).resolve().parents[1]
SPEC = str(ROOT / "specs" / "blocks.sic")
TRAIN = ("train", SPEC, "--skills", "Reach", "--no-progress", "--config", "eval_episodes=2")


def _files(run: Path) -> dict[str, bytes]:
    return {str(p.relative_to(run)): p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file() and p.name != "train.lock"}


def test_a_trained_run_is_never_overwritten_without_the_flag(tmp_path):
    r = sicdsl(*TRAIN, "--steps", "100", "--out", "run", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    before = _files(tmp_path / "run")
    err = one_error_line(sicdsl(*TRAIN, "--steps", "100", "--out", "run", cwd=tmp_path))
    assert "--overwrite" in err and "--resume" in err
    assert _files(tmp_path / "run") == before
    r = sicdsl(*TRAIN, "--steps", "100", "--out", "run", "--overwrite", cwd=tmp_path)
    assert r.returncode == 0, r.stderr


def test_a_resume_with_nothing_to_do_says_so_and_changes_nothing(tmp_path):
    assert sicdsl(*TRAIN, "--steps", "100", "--out", "run", cwd=tmp_path).returncode == 0
    before = _files(tmp_path / "run")
    r = sicdsl(*TRAIN, "--steps", "100", "--out", "run", "--resume", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "nothing to do" in r.stderr
    assert _files(tmp_path / "run") == before


def test_a_resume_without_a_checkpoint_says_so_on_the_terminal(tmp_path):
    r = sicdsl(*TRAIN, "--steps", "50", "--out", "fresh", "--resume", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert any(ln.startswith("warning: resume requested, but there is no checkpoint") for ln in r.stderr.splitlines())


def test_manifests_record_paths_relative_to_their_run_folder(tmp_path):
    r = sicdsl(*TRAIN, "--steps", "50", "--out", str(tmp_path / "abs"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for m in (tmp_path / "abs" / "manifest.json", tmp_path / "abs" / "Reach" / "manifest.json"):
        assert absolute_paths(json.loads(m.read_text())) == [], m
    run = tmp_path / "abs" / "Reach"
    manifest = json.loads((run / "manifest.json").read_text())
    assert (run / manifest["spec"]).resolve() == Path(SPEC).resolve()
    assert manifest["command"].startswith("sicdsl train ") and manifest["command"].split()[-2:] == ["--out", ".."]


def test_two_trainings_on_one_out_are_refused(tmp_path):
    from sicdsl.learning.runlog import RunLock

    (tmp_path / "run").mkdir()
    held = RunLock(tmp_path / "run")  # another training holds the folder
    try:
        err = one_error_line(sicdsl(*TRAIN, "--steps", "50", "--out", "run", cwd=tmp_path))
        assert "in use by another training" in err
    finally:
        held.release()
    assert not (tmp_path / "run" / "Reach").exists()


def test_a_refusal_comes_before_any_skill_trains(tmp_path):
    assert sicdsl(*TRAIN, "--steps", "50", "--out", "run", cwd=tmp_path).returncode == 0
    r = sicdsl("train", SPEC, "--skills", "LiftUp", "Reach", "--steps", "50", "--out", "run", "--no-progress", cwd=tmp_path)
    assert "--overwrite" in one_error_line(r) and "Reach" in r.stderr
    assert not (tmp_path / "run" / "LiftUp").exists()


def test_the_recipe_does_not_resume_a_training_it_did_not_start(tmp_path):
    """A `--steps` training in a seed folder is no run the staged recipe can continue: refused up front, naming
    --overwrite, with nothing changed (the job would have refused it after the other skills had trained)."""
    assert sicdsl(*TRAIN, "--steps", "50", "--out", "run/seed0", cwd=tmp_path).returncode == 0
    before = _files(tmp_path / "run")
    r = sicdsl("train", SPEC, "--skills", "Reach", "--resume", "--out", "run", "--no-progress", cwd=tmp_path)
    err = one_error_line(r)
    assert "the staged recipe did not start" in err and "--overwrite" in err
    assert _files(tmp_path / "run") == before


def test_a_corrupt_skill_state_of_the_recipe_is_named_on_resume(tmp_path):
    run = tmp_path / "run" / "seed0"
    (run / "Reach").mkdir(parents=True)
    (run / "Reach" / "checkpoint.pt").write_bytes(b"x")
    (run / "recipe").mkdir()
    (run / "recipe" / "Reach.json").write_text("{ cut")
    err = one_error_line(sicdsl("train", SPEC, "--skills", "Reach", "--resume", "--out", "run", "--no-progress",
                                cwd=tmp_path))
    assert "Reach.json is not a readable skill state" in err and "--overwrite" in err


def test_operators_a_skill_of_this_seed_already_serves_are_not_trained_again(tmp_path):
    r = sicdsl("train", SPEC, "--steps", "50", "--out", "run", "--no-progress", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    skipped = [ln for ln in r.stdout.splitlines() if "skipped: the skill seed0/" in ln and "of shipped blocks serves it" in ln]
    assert len(skipped) == 3 and all("--retrain" in ln for ln in skipped)
    assert "nothing to train" in r.stdout and not (tmp_path / "run").exists()
    best = str(ROOT / "specs" / "blocks_goalframe_no_reach_retreat.sic")  # its LiftUp is shipped for it, not trained for it
    r = sicdsl("train", best, "--steps", "50", "--out", "run", "--no-progress", "--config", "eval_episodes=2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "LiftUp: skipped" not in r.stdout and (tmp_path / "run" / "LiftUp" / "policy.pt").exists()
    assert not (tmp_path / "run" / "StackOn").exists()


def test_the_paper_algorithm_trains_baselines_networks_and_a_resume_keeps_to_its_own(tmp_path, both_entry_points):
    if both_entry_points != "console-script":
        pytest.skip("trains for real: once is enough")
    r = sicdsl(*TRAIN, "--steps", "50", "--out", "paper", "--algorithm", "paper", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    manifest = json.loads((tmp_path / "paper" / "Reach" / "manifest.json").read_text())
    assert list(manifest["config"]["hidden_sizes"]) == [256, 256, 256] and "--algorithm paper" in manifest["command"]
    err = one_error_line(sicdsl(*TRAIN, "--steps", "100", "--out", "paper", "--resume", cwd=tmp_path))
    assert "hidden_sizes = [256, 256, 256]" in err and "resume with --algorithm paper" in err
    r = sicdsl(*TRAIN, "--steps", "100", "--out", "paper", "--resume", "--algorithm", "paper", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = sicdsl(*TRAIN, "--steps", "50", "--out", "default", cwd=tmp_path)
    manifest = json.loads((tmp_path / "default" / "Reach" / "manifest.json").read_text())
    assert list(manifest["config"]["hidden_sizes"]) == [128, 128, 128]


def test_a_recorded_command_rewrites_paths_only(tmp_path, monkeypatch):
    from sicdsl.learning.skillset import portable_command

    monkeypatch.chdir(tmp_path)
    for d in ("runs/paper/Reach", "Reach", "pools"):
        (tmp_path / d).mkdir(parents=True, exist_ok=True)
    (tmp_path / "pools" / "p.npz").write_bytes(b"")
    (tmp_path / "s.sic").write_text("domain d\n")
    argv = ["/x/bin/sicdsl", "train", "s.sic", "--skills", "Reach", "--algorithm", "paper", "--out", "runs/paper",
            "--handoff=pools/p.npz", "--handoff-fraction", "0.5"]
    cmd = portable_command(argv, tmp_path / "runs" / "paper" / "Reach")
    assert cmd == ("sicdsl train ../../../s.sic --skills Reach --algorithm paper --out .. "
                   "--handoff=../../../pools/p.npz --handoff-fraction 0.5")
    (tmp_path / "myspec").write_text("domain d\n")  # a spec by any name
    cmd = portable_command(["/x/bin/sicdsl", "train", "--steps", "5", "myspec", "--out=runs/paper"],
                           tmp_path / "runs" / "paper" / "Reach")
    assert cmd == "sicdsl train --steps 5 ../../../myspec --out=.."


def test_a_run_stopped_between_its_checkpoint_and_its_manifest_is_recorded_by_the_resume(tmp_path):
    """A stop that lands after the last checkpoint but before the manifest (a signal delivered as training ends)
    leaves a manifest naming fewer steps than the run has: the resume, with nothing left to train, records it.
    The staged recipe reads a skill's steps from its manifest, so a stale one made it train the chunk forever."""
    assert sicdsl(*TRAIN, "--steps", "100", "--out", "run", cwd=tmp_path).returncode == 0
    manifest = tmp_path / "run" / "Reach" / "manifest.json"
    before = manifest.read_text()
    assert sicdsl(*TRAIN, "--steps", "200", "--out", "run", "--resume", cwd=tmp_path).returncode == 0
    assert json.loads(manifest.read_text())["steps"] == 200
    manifest.write_text(before)  # as if the stop came before the manifest was written
    r = sicdsl(*TRAIN, "--steps", "200", "--out", "run", "--resume", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(manifest.read_text())["steps"] == 200
    r = sicdsl(*TRAIN, "--steps", "200", "--out", "run", "--resume", cwd=tmp_path)  # now nothing to do: it stands
    assert r.returncode == 0 and json.loads(manifest.read_text())["steps"] == 200
