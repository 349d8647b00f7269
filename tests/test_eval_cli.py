"""`sicdsl eval` and `sicdsl run`, run as a user runs them, on a tiny untrained skill set.

The skill set holds, for two "training seeds", one DDPG+HER `Policy` per operator with a randomly
initialised actor of the right dimensions and the metadata `sicdsl train` writes: everything the
commands read, without training. Episodes are few and short.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_runner import both_entry_points, one_error_line, sicdsl  # noqa: F401 - the fixture runs every test both ways

ROOT = Path(__file__).resolve().parents[1]
SPEC = "specs/blocks.sic"
TASK = "InTowerOfTwo"
HIDDEN = (16,)


class TinySkillSet:
    """Writes random-actor policies: DIR/seed<N>/<Operator>/policy.pt and DIR/manifest.json."""

    def __init__(self, checked):
        from sicdsl.learning.skillset import skill_metadata

        self.checked = checked
        self.meta = {op: skill_metadata(checked, op) for op in checked.domain.operators}

    def policy(self, op: str, seed: int, obs_dim: int | None = None):
        import torch

        from sicdsl.learning.ddpg_her import Normalizer, Policy, build_mlp

        meta = dict(self.meta[op])
        if obs_dim is not None:
            meta["obs_dim"] = obs_dim
        torch.manual_seed(seed)
        actor = build_mlp(meta["obs_dim"] + meta["goal_dim"], HIDDEN, 4, tanh=True)
        return Policy(actor, Normalizer(meta["obs_dim"]), Normalizer(meta["goal_dim"]), -np.ones(4), np.ones(4),
                      HIDDEN, meta)

    def write(self, root: Path, seeds=(0, 1), default: str = "seed1") -> Path:
        for seed in seeds:
            for op in self.checked.domain.operators:
                self.policy(op, seed).save(root / f"seed{seed}" / op / "policy.pt")
        (root / "manifest.json").write_text(json.dumps({"default_seed": default}))
        return root


@pytest.fixture(scope="module")
def tiny(checked):
    return TinySkillSet(checked)


@pytest.fixture(scope="module")
def skills(tiny, tmp_path_factory) -> Path:
    return tiny.write(tmp_path_factory.mktemp("skills"))


def test_tiny_skill_set_loads(skills, checked):
    from sicdsl.learning.skillset import default_seed_dir, load_skill_set, seed_dirs

    assert [d.name for d in seed_dirs(skills)] == ["seed0", "seed1"]
    assert default_seed_dir(skills).name == "seed1"
    pols = load_skill_set(skills / "seed0", checked)
    assert set(pols) == set(checked.domain.operators)
    for op, p in pols.items():
        assert p.metadata["signature"] == checked.domain.operators[op].signature()


EPISODE_KEYS = {"task", "seed", "success", "plan", "outcomes", "replans", "failure", "env_steps", "completed_subtasks"}


def _check_result(d: dict, mode: str, episodes: int) -> None:
    assert d["task"] == TASK and d["mode"] == mode
    assert d["seeds"] == ["seed0", "seed1"]
    assert 0.0 <= d["success_mean"] <= 1.0 and d["success_std"] >= 0.0
    pc = d["progressive_completion_mean"]
    assert isinstance(pc, list) and pc and all(0.0 <= x <= 1.0 for x in pc)
    assert all(a >= b for a, b in zip(pc, pc[1:]))
    assert set(d["per_seed"]) == {"seed0", "seed1"}
    for name, v in d["per_seed"].items():
        eps = v["episodes"]
        assert len(eps) == episodes
        assert [e["seed"] for e in eps] == list(range(episodes))  # every skill set sees the same scenes
        for e in eps:
            assert EPISODE_KEYS <= set(e)
            assert e["plan"] and all(a[0] in ("Reach", "LiftUp", "StackOn") for a in e["plan"])
            assert e["outcomes"] and isinstance(e["replans"], list)
            assert e["env_steps"] > 0
            assert e["success"] == (e["failure"] is None)
        s = v["summary"]
        assert s["episodes"] == episodes
        assert sum(s["failure_census"].values()) == sum(not e["success"] for e in eps)
    rates = [v["summary"]["success_rate"] for v in d["per_seed"].values()]
    assert np.isclose(d["success_mean"], np.mean(rates)) and np.isclose(d["success_std"], np.std(rates))


def test_eval_closed_loop_writes_json_and_plot(skills, tmp_path):
    out = tmp_path / "res" / "out.json"
    r = sicdsl("eval", SPEC, "--task", TASK, "--skills", str(skills), "--episodes", "2", "--max-replans", "1",
               "--json-out", str(out))
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    d = json.loads(out.read_text())
    _check_result(d, "closed-loop", 2)
    # random skills fail their first skill, and the closed loop re-plans (once, as allowed) with the reason
    for v in d["per_seed"].values():
        for e in v["episodes"]:
            assert not e["success"]
            assert len(e["replans"]) == 1 and "missed" in e["replans"][0]["reason"]
            assert e["failure"].startswith("re-plan budget (1) exhausted")
    png = out.with_suffix(".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert str(out) in r.stdout and str(png) in r.stdout
    assert "seed0:" in r.stdout and "seed1:" in r.stdout


def test_eval_open_loop(skills, tmp_path):
    out = tmp_path / "open.json"
    r = sicdsl("eval", SPEC, "--task", TASK, "--skills", str(skills), "--episodes", "1", "--open-loop",
               "--json-out", str(out))
    assert r.returncode == 0, r.stderr
    d = json.loads(out.read_text())
    _check_result(d, "open-loop", 1)
    for v in d["per_seed"].values():
        for e in v["episodes"]:
            assert e["replans"] == []
            assert len(e["outcomes"]) == 1 and not e["outcomes"][0]["success"]
            assert "did not achieve" in e["failure"]
            assert e["completed_subtasks"] == 0
        assert v["summary"]["failure_census"] == {"did not achieve": 1}
    assert out.with_suffix(".png").exists()


def _gl_available() -> bool:
    probe = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); r = mujoco.Renderer(m, 8, 8); "
             "d = mujoco.MjData(m); mujoco.mj_forward(m, d); r.update_scene(d); r.render()")
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    try:
        return subprocess.run([sys.executable, "-c", probe], capture_output=True, timeout=60, env=env).returncode == 0
    except subprocess.TimeoutExpired:
        return False


def test_run_writes_gif_and_prints_its_path(skills, tmp_path):
    if not _gl_available():
        pytest.skip("no OpenGL for offscreen rendering")
    from PIL import Image

    video = tmp_path / "tmp" / "x.gif"
    # 2 frames per second (a frame every 12 control steps) keeps the software renderer's work small
    r = sicdsl("run", SPEC, "--task", TASK, "--skills", str(skills), "--video", str(video), "--fps", "2",
               "--width", "64", "--height", "48")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == f"skills: {skills / 'seed1'}"  # the manifest's default seed
    assert lines[1].startswith("plan: Reach(grip, ")
    assert any(line.startswith("  Reach(grip, ") and "FAILED" in line for line in lines)
    assert lines[-2].startswith(f"{TASK}: FAILURE (")
    assert lines[-1] == f"video: {video.resolve()}"
    assert video.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    env_steps = int(lines[-2].split(" env steps")[0].rsplit(" ", 1)[1])
    with Image.open(video) as im:
        total_ms = 0
        for k in range(im.n_frames):
            im.seek(k)
            total_ms += im.info["duration"]
        assert im.size == (64, 48)
    # the video plays in real time: 40 ms of simulation per control step, to within a frame
    assert abs(total_ms - 40 * env_steps) <= 12 * 40 + 20, (total_ms, env_steps)



def test_missing_operator_is_one_line_error(tiny, tmp_path):
    root = tiny.write(tmp_path / "skills")
    (root / "seed1" / "LiftUp" / "policy.pt").unlink()
    r = sicdsl("eval", SPEC, "--task", TASK, "--skills", str(root), "--episodes", "1")
    err = one_error_line(r)
    assert "LiftUp" in err and "seed1" in err
    assert "seed0:" not in r.stdout  # checked before any episode runs
    r = sicdsl("run", SPEC, "--task", TASK, "--skills", str(root), "--video", str(tmp_path / "x.gif"))
    err = one_error_line(r)
    assert "LiftUp" in err
    assert not (tmp_path / "x.gif").exists()


def test_wrong_obs_dims_is_one_line_error(tiny, tmp_path):
    root = tmp_path / "flat"  # a single skill set, no seed<N>/ directories
    for op in tiny.checked.domain.operators:
        wrong = tiny.meta[op]["obs_dim"] - 3 if op == "StackOn" else None
        tiny.policy(op, 0, obs_dim=wrong).save(root / op / "policy.pt")
    r = sicdsl("eval", SPEC, "--task", TASK, "--skills", str(root), "--episodes", "1")
    err = one_error_line(r)
    assert "StackOn" in err and "obs_dim" in err
    assert str(tiny.meta["StackOn"]["obs_dim"] - 3) in err and str(tiny.meta["StackOn"]["obs_dim"]) in err


def test_bad_arguments_are_one_line_errors(skills, tmp_path):
    r = sicdsl("eval", SPEC, "--task", "NoSuchTask", "--skills", str(skills))
    assert "NoSuchTask" in one_error_line(r)
    r = sicdsl("eval", SPEC, "--task", TASK, "--skills", str(tmp_path / "nowhere"))
    assert "does not exist" in one_error_line(r)
    r = sicdsl("eval", SPEC, "--task", TASK, "--skills", str(skills), "--episodes", "0")
    assert "--episodes" in one_error_line(r)
    r = sicdsl("eval", SPEC, "--task", TASK, "--skills", str(skills), "--hold-steps", "0")
    assert "--hold-steps" in one_error_line(r)

