"""Bad input outside the spec: corrupt hand-off pools and manifests, wrong paths, rendering without a display.

Each case ends in one sentence that names the file and what to do, raised as the project's error root
(`SicError`), or on the command line as exit 1 with one `error:` line; never a library's own text.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cli_runner import both_entry_points, one_error_line, sicdsl  # noqa: F401 - the fixture runs every test both ways
from compilers.dmc.handoff import HandoffError, load_pool, save_pool
from sicdsl.errors import SicError, UnknownNameError
from sicdsl.learning.skillset import SkillSetError, default_seed_dir, default_skills_dir, load_skill_set, seed_dirs

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "specs" / "blocks.sic"
LIBRARY_WORDS = ("Traceback", "BadZipFile", "allow_pickle", "EOFError", "zipfile", "pickle", "JSONDecodeError",
                 "Expecting value", "weights_only", "miniz")


def _clean(message: str) -> str:
    for word in LIBRARY_WORDS:
        assert word not in message, message
    assert "\n" not in message.strip(), message
    return message


@pytest.fixture(scope="module")
def good_pool(tmp_path_factory) -> Path:
    from compilers.dmc.handoff import capture
    from compilers.dmc.tasks import SceneRuntime
    from sicdsl.language.checker import check_spec

    rt = SceneRuntime(check_spec(SPEC), "InTowerOfTwo")
    path = tmp_path_factory.mktemp("pool") / "pool.npz"
    save_pool(path, [capture(rt, ("Reach", "grip", "a"), "test")], "hash")
    return path


@pytest.mark.parametrize("damage", ["truncated", "random bytes", "empty", "no records", "a directory", "npy, not npz"])
def test_a_damaged_pool_is_one_sentence(good_pool, tmp_path, damage):
    bad = tmp_path / "bad.npz"
    data = good_pool.read_bytes()
    if damage == "truncated":
        bad.write_bytes(data[: len(data) // 3])
    elif damage == "random bytes":
        bad.write_bytes(np.random.default_rng(0).bytes(4096))
    elif damage == "empty":
        bad.write_bytes(b"")
    elif damage == "no records":
        save_pool(bad, [], "hash")
    elif damage == "a directory":
        bad.mkdir()
    else:
        np.save(bad.with_suffix(".npy"), np.arange(3))
        bad.with_suffix(".npy").rename(bad)
    with pytest.raises(HandoffError) as e:
        load_pool(bad)
    assert str(bad) in _clean(str(e.value))
    assert "sicdsl handoff" in str(e.value) or "directory" in str(e.value)


def _copy_set(tmp_path: Path) -> Path:
    src = default_seed_dir(default_skills_dir(SPEC))
    dst = tmp_path / "skills"
    shutil.copytree(src, dst)
    return dst


@pytest.mark.parametrize("where", ["set", "operator"])
def test_a_broken_manifest_is_named_not_ignored(tmp_path, where, checked):
    skills = _copy_set(tmp_path)
    manifest = skills / "manifest.json" if where == "set" else skills / "LiftUp" / "manifest.json"
    manifest.write_text('{"default_seed": "seed0",')  # cut off mid-object
    with pytest.raises(SkillSetError) as e:
        if where == "set":
            seed_dirs(skills)
        else:
            load_skill_set(skills, checked)
    assert str(manifest) in _clean(str(e.value)) and "not valid JSON" in str(e.value)


def test_skills_that_are_a_file_are_refused(tmp_path, checked):
    f = tmp_path / "skills.txt"
    f.write_text("not a directory")
    with pytest.raises(SkillSetError, match="is a file"):
        seed_dirs(f)
    assert "is a file" in one_error_line(sicdsl("eval", str(SPEC), "--task", "InTowerOfTwo", "--skills", str(f)))


def test_the_python_api_raises_the_error_root():
    import sicdsl

    with pytest.raises(UnknownNameError) as e:
        sicdsl.make_env(SPEC, skill="Lift")
    assert isinstance(e.value, KeyError) and isinstance(e.value, SicError)
    assert str(e.value).startswith("no operator `Lift`") and "did you mean `LiftUp`" in str(e.value)
    with pytest.raises(ValueError):  # InvalidArgumentError is a ValueError too
        sicdsl.make_env(SPEC, skill="LiftUp", task="InTowerOfTwo")
    with pytest.raises(SicError):
        sicdsl.make_env(SPEC, skill="LiftUp", render_mode="human")


def test_render_mode_and_record_video_work_headless(tmp_path):
    """No variable set by the user: the package picks an offscreen backend before dm_control loads."""
    code = f"""
import os, gymnasium, sicdsl
assert "MUJOCO_GL" not in os.environ
env = sicdsl.make_env({str(SPEC)!r}, skill="LiftUp", seed=0, render_mode="rgb_array", width=64, height=48)
env = gymnasium.wrappers.RecordVideo(env, {str(tmp_path)!r}, episode_trigger=lambda k: True, disable_logger=True)
env.reset(seed=0)
frame = env.render()
assert frame.shape == (48, 64, 3) and frame.dtype.name == "uint8" and frame.std() > 0
for _ in range(5):
    env.step(env.action_space.sample())
env.close()
print(os.environ["MUJOCO_GL"])
"""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "PYOPENGL_PLATFORM")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    if r.returncode != 0 and "no OpenGL backend" in r.stderr:
        pytest.skip("this machine has neither EGL nor OSMesa")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() in ("egl", "osmesa")
    assert "DISPLAY" not in r.stderr and "GLFW" not in r.stderr
    assert list(tmp_path.glob("*.mp4"))


@pytest.mark.parametrize("backend", ["disable", "glfw"])
def test_rendering_without_a_usable_backend_is_one_sentence(backend):
    code = f"""
import sicdsl
from sicdsl.errors import SicError
env = sicdsl.make_env({str(SPEC)!r}, task="InTowerOfTwo", seed=0, render_mode="rgb_array")
env.reset(seed=0)
try:
    env.render()
except SicError as e:
    print("ERR", e)
"""
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["MUJOCO_GL"] = backend
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("ERR"))
    assert "MUJOCO_GL" in line and "libegl1" in line
    assert "Traceback" not in r.stderr and "FatalError" not in r.stderr


def test_eval_prints_a_summary_table_not_dict_reprs(tmp_path):
    from test_eval_cli import TinySkillSet
    from sicdsl.language.checker import check_spec

    root = TinySkillSet(check_spec(SPEC)).write(tmp_path / "skills", seeds=(0,), default="seed0")
    r = sicdsl("eval", str(SPEC), "--task", "InTowerOfTwo", "--skills", str(root), "--episodes", "1", "--max-replans", "0",
               "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "{" not in r.stdout and "None" not in r.stdout
    header = next(ln for ln in r.stdout.splitlines() if ln.startswith("task "))
    assert all(col in header for col in ("mode", "success", "re-plans/episode", "failed skills"))
    row = r.stdout.splitlines()[r.stdout.splitlines().index(header) + 1]
    assert row.startswith("InTowerOfTwo") and "closed-loop" in row and "%" in row and "Reach 1" in row


def test_a_manifest_must_be_a_json_object(tmp_path):
    """A manifest that parses but is not an object is named too."""
    from sicdsl.learning.skillset import read_manifest

    m = tmp_path / "manifest.json"
    m.write_text(json.dumps({"spec": "specs/blocks.sic"}))
    assert read_manifest(m) == {"spec": "specs/blocks.sic"}
    m.write_text("[1, 2]")
    with pytest.raises(SkillSetError, match="not an object"):
        read_manifest(m)


def test_another_specs_skills_are_refused_with_the_difference_named_unless_allowed():
    blocks_skills = default_seed_dir(default_skills_dir(SPEC))
    args = ("eval", "specs/blocks_no_reach.sic", "--task", "InTowerOfTwo", "--skills", str(blocks_skills),
            "--episodes", "1", "--no-progress")
    err = one_error_line(sicdsl(*args))
    assert "`LiftUp` of specs/blocks.sic" in err and "blocks_no_reach.sic" in err and "--allow-mismatch" in err
    assert "`pre: close_to(g, o)` in the skill" in err  # the field that differs
    r = sicdsl(*args, "--allow-mismatch")
    assert r.returncode == 0, r.stderr
    warnings = [ln for ln in r.stderr.splitlines() if ln.startswith("warning: skill ") and "`LiftUp`" in ln]
    assert len(warnings) == 1 and "blocks_no_reach.sic" in warnings[0], r.stderr
    same = sicdsl("eval", str(SPEC), "--task", "InTowerOfTwo", "--skills", str(blocks_skills), "--episodes", "1",
                  "--no-progress")
    assert same.returncode == 0 and "warning: skill" not in same.stderr


@pytest.mark.parametrize("args, flag", [
    (["eval", "specs/blocks.sic", "--task", "InTowerOfTwo", "--seed", "-1"], "--seed"),
    (["eval", "specs/blocks.sic", "--task", "InTowerOfTwo", "--max-replans", "-1"], "--max-replans"),
    (["run", "specs/blocks.sic", "--task", "InTowerOfTwo", "--fps", "0"], "--fps"),
    (["run", "specs/blocks.sic", "--task", "InTowerOfTwo", "--width", "0"], "--width"),
    (["render", "specs/blocks.sic", "--task", "InTowerOfTwo", "--height", "-2"], "--height"),
    (["train", "specs/blocks.sic", "--steps", "0"], "--steps"),
    (["train", "specs/blocks.sic", "--handoff-fraction", "1.5"], "--handoff-fraction"),
    (["train", "specs/blocks.sic", "--resume", "--overwrite"], "--overwrite"),
    (["handoff", "specs/blocks.sic", "--out", "p.npz", "--episodes", "0"], "--episodes"),
    (["train", "specs/blocks.sic", "--skills", "Lift"], "Lift"),
])
def test_every_count_and_name_flag_is_validated(args, flag, tmp_path):
    r = sicdsl(*[a if a != "specs/blocks.sic" else str(SPEC) for a in args], cwd=tmp_path)
    assert flag in _clean(one_error_line(r))
    assert list(tmp_path.iterdir()) == []  # nothing written on a refused command


def test_an_edited_spec_named_like_a_shipped_set_is_told_its_skills_differ(tmp_path):
    edited = tmp_path / "blocks.sic"
    edited.write_text(SPEC.read_text().replace("half_size = 2.5 cm", "half_size = 2 cm"))
    err = one_error_line(sicdsl("eval", str(edited), "--task", "InTowerOfTwo", "--episodes", "1"))
    assert "half_size" in err and "--allow-mismatch" in err
