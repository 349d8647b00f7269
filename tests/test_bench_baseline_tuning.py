"""bench/baseline_tuning.py (a grid of baseline runs summarised and one cell chosen, finished cells left alone),
bench/baseline_waypoints.py (a baseline's success from every start along its plan) and bench/baselines.py's
tasks that a policy has no slots for."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tuning(name: str = "baseline_tuning"):
    spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(root: Path, name: str, evals: list[float], trains: list[float], level: int | None = None,
         settings: tuple[float, float] | None = None) -> None:
    """A cell's run folder as a training leaves it; `settings` (lr, ratio) default to those its name says."""
    d = root / name / "seed0"
    d.mkdir(parents=True)
    rows = ["env_steps,episodes,updates,eval_success,train_success,critic_loss,actor_loss,wall_s"]
    rows += [f"{20000 * (i + 1)},0,0,{e},{t},0,0,{i}" for i, (e, t) in enumerate(zip(evals, trains))]
    (d / "progress.csv").write_text("\n".join(rows) + "\n")
    if settings is None and name.startswith("lr"):
        lr, ratio = name[2:].split("_ups")
        settings = (float(lr), float(ratio))
    lr, ratio = settings or (0.0, 0.0)
    m = {"steps": 20000 * len(evals), "wall_s": 1.0, "config": {"actor_lr": lr, "critic_lr": lr, "updates_per_step": ratio}}
    if level is not None:
        m["curriculum"] = {"level": level, "history": [{"level": 0, "env_steps": 0}]}
    (d / "manifest.json").write_text(json.dumps(m))


def _grid(t, root: Path, lrs: list[str], ratios: list[str], steps: int = 60000) -> tuple[int, dict]:
    out = root / "grid.json"
    code = t.main(["--spec", "S", "--method", "cb", "--runs", str(root), "--no-train", "--steps", str(steps),
                   "--lr", *lrs, "--ratio", *ratios, "--out", str(out)])
    return code, json.loads(out.read_text())


def test_the_grid_is_read_and_the_best_cell_chosen_by_its_order(tmp_path):
    t = _tuning()
    _run(tmp_path, t.cell_name(3e-4, 0.4), [0.0, 0.0, 0.0], [0.0, 0.02, 0.04], level=1)
    _run(tmp_path, t.cell_name(1e-3, 0.4), [0.0, 0.0, 0.0], [0.2, 0.2, 0.2], level=0)
    _run(tmp_path, t.cell_name(3e-3, 0.4), [0.0, 0.0, 0.0], [0.1, 0.1, 0.1], level=0)
    code, r = _grid(t, tmp_path, ["3e-4", "1e-3", "3e-3"], ["0.4"])
    assert code == 0 and r["chosen"] == "lr0.0003_ups0.4"  # the stage reached before the training success
    cell = r["grid"]["lr0.0003_ups0.4"]
    assert (cell["stage_reached"], cell["train_success_last3"], cell["last_eval"], cell["steps"]) == (2, 0.02, 0.0, 60000)
    _run(tmp_path, t.cell_name(1e-3, 0.8), [0.0, 0.5, 0.0], [0.0, 0.0, 0.0])  # the best evaluation before the stage
    code, r = _grid(t, tmp_path, ["3e-4", "1e-3", "3e-3"], ["0.4", "0.8"])
    assert r["chosen"] == "lr0.001_ups0.8" and code == 1 and r["failed"] == ["lr0.0003_ups0.8", "lr0.003_ups0.8"]
    _run(tmp_path, t.cell_name(1e-3, 0.2), [0.1, 0.1, 0.1], [0.0, 0.0, 0.0])  # the last evaluation before the best
    assert _grid(t, tmp_path, ["1e-3"], ["0.2", "0.4", "0.8"])[1]["chosen"] == "lr0.001_ups0.2"


def test_unfinished_mismatched_failed_and_tied_cells_are_not_chosen(tmp_path):
    t = _tuning()
    _run(tmp_path, t.cell_name(1e-3, 0.4), [0.0, 0.0], [0.0, 0.0])
    _run(tmp_path, t.cell_name(3e-3, 0.4), [0.0, 0.0], [0.0, 0.0])
    code, r = _grid(t, tmp_path, ["1e-3", "3e-3"], ["0.4"], steps=40000)
    assert code == 0 and r["chosen"] is None and r["tied"] == ["lr0.001_ups0.4", "lr0.003_ups0.4"]  # all zeros
    _run(tmp_path, t.cell_name(3e-4, 0.4), [0.9], [0.9])  # better, but trained 20k of the 40k asked
    _run(tmp_path, t.cell_name(3e-4, 0.8), [0.9, 0.9], [0.9, 0.9], settings=(1e-3, 0.8))  # another cell's settings
    code, r = _grid(t, tmp_path, ["3e-4", "1e-3", "3e-3"], ["0.4", "0.8"], steps=40000)
    assert not r["grid"]["lr0.0003_ups0.4"]["ranked"] and not r["grid"]["lr0.0003_ups0.8"]["ranked"]
    assert r["chosen"] is None and code == 1 and r["failed"] == ["lr0.001_ups0.8", "lr0.003_ups0.8"]  # no run


def test_a_finished_cell_is_not_trained_again_and_a_failed_one_is_named(tmp_path, monkeypatch):
    t = _tuning()
    _run(tmp_path, "done", [0.0], [0.0])  # its manifest says 20 000 steps
    calls, codes = [], iter([0, 1])
    monkeypatch.setattr(t.subprocess, "run", lambda cmd, **kw: calls.append(cmd) or type("R", (), {"returncode": next(codes)})())
    assert t.train_cell("S", "cb", tmp_path / "done", 0, 20000, ["eval_every=20000"]) == 0 and calls == []
    assert t.train_cell("S", "cb", tmp_path / "done", 0, 40000, t.cell_overrides(1e-3, 0.4, ["start_curriculum=plan"])) == 0
    assert len(calls) == 1 and "--resume" in calls[0]
    assert calls[0][calls[0].index("--config") + 1:] == ["actor_lr=0.001", "critic_lr=0.001", "updates_per_step=0.4",
                                                          "eval_every=20000", "start_curriculum=plan"]
    _run(tmp_path, t.cell_name(3e-4, 0.2), [0.0], [0.0])  # trained 20k; asked 40k, its training fails
    assert t.main(["--spec", "S", "--method", "cb", "--runs", str(tmp_path), "--steps", "40000", "--lr", "3e-4",
                   "--ratio", "0.2", "--jobs", "1", "--out", str(tmp_path / "g.json")]) == 1
    assert json.loads((tmp_path / "g.json").read_text())["failed"] == ["lr0.0003_ups0.2"]
    assert (tmp_path / "lr0.0003_ups0.2.log").exists()  # each cell its own log (its name has dots)
    with pytest.raises(SystemExit):
        t.main(["--spec", "S", "--method", "sic", "--runs", str(tmp_path)])


def test_where_nothing_else_moves_the_cells_are_ranked_by_how_far_they_get_from_the_scene(tmp_path, monkeypatch):
    t = _tuning()
    for lr in (3e-4, 1e-3, 3e-3):
        _run(tmp_path, t.cell_name(lr, 0.4), [0.0, 0.0], [0.0, 0.0])  # no evaluation or training episode succeeded
    scene = {"lr0.0003_ups0.4": (0.0, 0.6), "lr0.001_ups0.4": (0.5, 0.2), "lr0.003_ups0.4": (0.0, 0.9)}
    asked = []
    monkeypatch.setattr(t, "from_scene", lambda spec, run, seed, n: asked.append((run.name, n)) or dict(
        zip(("goal_held", "landmarks_new"), scene[run.name]), goal_formulas=2))
    code, r = _grid(t, tmp_path, ["3e-4", "1e-3", "3e-3"], ["0.4"], steps=40000)
    assert code == 0 and r["chosen"] == "lr0.001_ups0.4"  # a goal formula held at the end before more landmarks
    assert sorted(asked) == [(n, 20) for n in sorted(scene)]
    scene["lr0.001_ups0.4"] = (0.0, 0.2)
    assert _grid(t, tmp_path, ["3e-4", "1e-3", "3e-3"], ["0.4"], steps=40000)[1]["chosen"] == "lr0.003_ups0.4"
    _run(tmp_path, t.cell_name(3e-4, 0.8), [0.0, 0.0], [0.01, 0.01])  # a training episode succeeded: ahead of all
    scene["lr0.0003_ups0.8"] = (0.0, 0.0)
    assert _grid(t, tmp_path, ["3e-4", "3e-3"], ["0.4", "0.8"], steps=40000)[1]["chosen"] == "lr0.0003_ups0.8"


def test_the_scene_measure_runs_a_cells_policy_on_the_whole_task(tmp_path):
    from sicdsl.language.checker import check_spec
    from sicdsl.learning.baselines import train_baseline

    t = _tuning()
    spec = ROOT / "specs" / "blocks.sic"
    tiny = ["hidden_sizes=(16,16)", "batch_size=32", "n_envs=1", "eval_every=0", "eval_episodes=1", "checkpoint_seconds=0"]
    assert t.from_scene(str(spec), tmp_path / "lr", 0, 2) is None  # no policy yet
    train_baseline(check_spec(spec), str(spec), "lr", 50, 0, tmp_path / "lr" / "seed0", tiny, resume=False, progress=False)
    r = t.from_scene(str(spec), tmp_path / "lr", 0, 2)
    assert r["episodes"] == 2 and r["goal_formulas"] == 2 and r["landmarks_total"] == 11  # blocks.sic's InTowerOfTwo
    assert 0 <= r["goal_held"] <= 2 and 0 <= r["landmarks_new"] <= 11 and r["success"] in (0.0, 0.5, 1.0)
    assert t.from_scene(str(spec), tmp_path / "lr", 0, 0) is None


def test_waypoints_runs_the_policy_from_every_stages_start_and_waypoint(tmp_path):
    from sicdsl.language.checker import check_spec
    from sicdsl.learning.baselines import train_baseline

    spec = ROOT / "specs" / "blocks.sic"
    tiny = ["hidden_sizes=(16,16)", "batch_size=32", "n_envs=1", "eval_every=0", "eval_episodes=1",
            "curriculum_check_every=1000", "checkpoint_seconds=0"]
    train_baseline(check_spec(spec), str(spec), "cb", 50, 0, tmp_path / "cb", tiny, resume=False, progress=False)
    out = tmp_path / "w.json"
    assert _tuning("baseline_waypoints").main(["--spec", str(spec), "--policy", str(tmp_path / "cb"), "--episodes", "1",
                                               "--out", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [(r["stage"], r["start"].split(" (")[0]) for r in rows] == [
        (1, "own start"), (1, "waypoint 1"), (1, "waypoint 2"), (2, "own start"), (2, "waypoint 4"), (2, "waypoint 5"),
        (3, "own start")] + [(3, f"waypoint {k}") for k in range(1, 6)]
    assert [r["from_waypoint"] for r in rows] == [0 if r["start"] == "own start" else 1 for r in rows]
    for r in rows:  # how far each episode got: the stage goal's formulas at the end, the plan's landmarks reached
        assert r["goal_formulas"] == (1 if r["stage"] == 1 else 2) and 0 <= r["goal_held"] <= r["goal_formulas"]
        assert r["landmarks_total"] == len(r["landmark_rate"]) == 11  # blocks.sic's InTowerOfTwo plan
        assert 0 <= r["landmarks_new"] <= r["landmarks"] == sum(r["landmark_rate"].values())
    last = next(r for r in rows if r["start"].startswith("waypoint 5"))  # StackOn(b): a placed, b held
    assert last["landmark_rate"]["in_goal(a)"] == 1.0 and last["landmarks"] >= 4


def test_baselines_table_leaves_out_the_tasks_a_training_slots_policy_has_no_slots_for(tmp_path):
    from sicdsl.language.checker import check_spec
    from sicdsl.learning.baselines import train_baseline

    spec = ROOT / "specs" / "blocks.sic"
    tiny = ["hidden_sizes=(16,16)", "batch_size=32", "n_envs=1", "eval_every=0", "eval_episodes=1",
            "curriculum_check_every=1000", "checkpoint_seconds=0"]
    train_baseline(check_spec(spec), str(spec), "cb", 50, 0, tmp_path / "cb" / "seed0", tiny, resume=False,
                   progress=False, slots="training")
    out = tmp_path / "b.json"
    assert _tuning("baselines").main(["--spec", str(spec), "--runs", str(tmp_path), "--methods", "cb",
                                      "--sic", str(ROOT / "sicdsl" / "skills" / "blocks"), "--episodes", "1",
                                      "--table3", str(tmp_path / "none.json"), "--out", str(out),
                                      "--plot", str(tmp_path / "b.png")]) == 0
    cb = json.loads(out.read_text())["baselines"]["cb"]
    assert cb["slots"] == "training" and "--slots training" in cb["command"]
    assert cb["tasks"]["InTowerOfTwo"]["episodes"] == 1 and cb["tasks"]["InTowerOfTwo"]["success"] in (0.0, 100.0)
    assert {t: r.get("not_evaluated") for t, r in cb["tasks"].items() if t != "InTowerOfTwo"} == {
        "InPyramid": "3 bodies, the policy has 2 slots (--slots training)",
        "InTowerOfThree": "3 bodies, the policy has 2 slots (--slots training)",
        "InTwoTower": "4 bodies, the policy has 2 slots (--slots training)"}
