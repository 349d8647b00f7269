"""Run-directory guarantees of the trainer: no silent overwrite, one training per directory, resumes that have
nothing to do change nothing, bad step counts and corrupt files are one clear sentence, and the replay buffer
is checkpointed as append-only segments that read back exactly."""

from __future__ import annotations

import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from toy_goal_env import EPISODE_LENGTH as T  # noqa: E402
from toy_goal_env import RUN_METADATA as META  # noqa: E402
from toy_goal_env import PointReachEnv  # noqa: E402

_TESTS = pathlib.Path(__file__).resolve().parent
_ROOT = _TESTS.parent

from sicdsl.errors import SicError  # noqa: E402
from sicdsl.learning.checkpoint import CheckpointError, Checkpointer, load_arrays, save_arrays  # noqa: E402
from sicdsl.learning.ddpg_her import DDPGHERConfig, HerReplayBuffer, Policy, Trainer  # noqa: E402
from sicdsl.learning.runlog import RunError, RunLock  # noqa: E402

LIBRARY_TEXT = ("weights_only", "miniz", "allow_pickle", "Traceback", "zip", "EOFError", "pickle", "Unpickl")


def make_trainer(out, resume=False, overwrite=False, **cfg):
    kw = dict(hidden_sizes=(16,), torch_threads=1, eval_every=100, eval_episodes=2, checkpoint_every=100,
              checkpoint_seconds=0, batch_size=32)
    kw.update(cfg)
    return Trainer(lambda: PointReachEnv(episode_length=T), DDPGHERConfig(**kw), out, dict(META), resume=resume,
                   progress=False, overwrite=overwrite)


def trained(out, steps=200, **cfg):
    tr = make_trainer(out, **cfg)
    tr.train(steps)
    tr.close()
    return out


def snapshot(directory: pathlib.Path) -> dict:
    """Every file under ``directory`` with its bytes and modification time."""
    return {str(p.relative_to(directory)): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(directory.rglob("*")) if p.is_file()}


def one_clear_line(exc: BaseException, path=None) -> str:
    msg = str(exc)
    assert "\n" not in msg and msg.strip() == msg and msg, msg
    words = re.sub(r"/\S+", "", msg)  # the paths named (test directories may spell anything)
    assert not any(t in words for t in LIBRARY_TEXT), msg
    if path is not None:
        assert str(path) in msg, msg
    return msg


# ------------------------------------------------------------------------------------------ overwrite
def test_a_trained_run_is_not_overwritten_without_overwrite(tmp_path):
    out = trained(tmp_path / "run")
    before = snapshot(out)
    with pytest.raises(RunError) as info:
        make_trainer(out)
    msg = one_clear_line(info.value, out)
    assert "holds a trained run" in msg and "--resume" in msg and "--overwrite" in msg
    assert snapshot(out) == before
    tr = make_trainer(out, overwrite=True)
    assert tr.env_steps == 0 and not (out / "checkpoint.pt").exists() and not (out / "policy.pt").exists()
    tr.close()


def test_resume_without_checkpoint_refuses_a_trained_policy_and_reports_a_fresh_start(tmp_path):
    out = trained(tmp_path / "run")
    (out / "checkpoint.pt").unlink()
    with pytest.raises(RunError, match="no checkpoint to resume; pass --overwrite"):
        make_trainer(out, resume=True)
    assert (out / "policy.pt").exists()
    tr = make_trainer(tmp_path / "empty", resume=True)
    assert len(tr.notices) == 1 and "no checkpoint" in tr.notices[0] and str(tmp_path / "empty") in tr.notices[0]
    tr.close()


# ------------------------------------------------------------------------------------------ lock
def test_two_trainings_on_one_directory_are_refused(tmp_path):
    out = tmp_path / "run"
    first = make_trainer(out)
    with pytest.raises(RunError) as info:
        make_trainer(out)
    msg = one_clear_line(info.value, out)
    assert "another training" in msg and f"pid {os.getpid()}" in msg
    first.close()
    assert not (out / "train.lock").exists()
    make_trainer(out).close()  # released


def test_the_lock_is_refused_across_processes_and_freed_when_the_holder_dies(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; sys.path.insert(0, sys.argv[2]); "
         "from sicdsl.learning.runlog import RunLock; lock = RunLock(sys.argv[1]); print('held', flush=True); "
         "time.sleep(60)", str(out), str(_ROOT)], stdout=subprocess.PIPE)
    try:
        assert holder.stdout.readline().strip() == b"held"
        with pytest.raises(RunError, match=f"another training \\(pid {holder.pid}\\)"):
            RunLock(out)
    finally:
        holder.kill()
        holder.wait()
    RunLock(out).release()  # the kernel dropped the dead holder's lock; its stale file is no obstacle


# ------------------------------------------------------------------------------------------ steps
@pytest.mark.parametrize("steps", [0, -5, 2.5])
def test_bad_step_counts_are_refused(tmp_path, steps):
    tr = make_trainer(tmp_path)
    with pytest.raises(RunError, match="positive whole number"):
        tr.train(steps)
    tr.close()
    assert isinstance(RunError("x"), SicError)


def test_a_resume_with_nothing_left_to_do_says_so_and_changes_no_file(tmp_path):
    out = trained(tmp_path / "run", steps=200)
    before = snapshot(out)
    for steps in (200, 100):
        tr = make_trainer(out, resume=True)
        summary = tr.train(steps)
        tr.close()
        assert summary["env_steps"] == 200 and summary["session_env_steps"] == 0 and summary["nothing_to_do"]
        assert any("nothing to do" in n and "200" in n for n in tr.notices), tr.notices
    assert snapshot(out) == before


# ------------------------------------------------------------------------------------------ corrupt files
def _damage(path: pathlib.Path, how: str) -> None:
    data = path.read_bytes()
    if how == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif how == "random":
        path.write_bytes(np.random.default_rng(0).bytes(max(64, len(data) // 3)))
    else:
        path.write_bytes(b"")


@pytest.mark.parametrize("how", ["truncate", "random", "empty"])
@pytest.mark.parametrize("target", ["checkpoint.pt", "replay index", "replay segment"])
def test_a_corrupt_checkpoint_file_is_one_sentence_naming_it(tmp_path, target, how):
    out = trained(tmp_path / "run")
    path = {"checkpoint.pt": out / "checkpoint.pt", "replay index": next(out.glob("replay_*.npz")),
            "replay segment": sorted((out / "replay").glob("*.npz"))[-1]}[target]
    _damage(path, how)
    with pytest.raises(CheckpointError) as info:
        make_trainer(out, resume=True)
    msg = one_clear_line(info.value, path)
    assert ("is empty" if how == "empty" else "corrupt or truncated") in msg
    assert "delete it or retrain" in msg


@pytest.mark.parametrize("how", ["truncate", "random", "empty"])
def test_a_corrupt_policy_file_is_one_sentence_naming_it(tmp_path, how):
    out = trained(tmp_path / "run", steps=100)
    _damage(out / "policy.pt", how)
    with pytest.raises(CheckpointError) as info:
        Policy.load(out / "policy.pt")
    msg = one_clear_line(info.value, out / "policy.pt")
    assert msg.startswith("policy file ") and "delete it or retrain" in msg


def test_a_pickle_that_is_not_weights_only_gets_no_unsafe_advice(tmp_path):
    path = tmp_path / "policy.pt"
    torch.save({"format": object()}, path)  # loadable only with weights_only=False
    with pytest.raises(CheckpointError) as info:
        Policy.load(path)
    one_clear_line(info.value, path)
    (tmp_path / "x.npz").write_bytes(b"")
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with open(tmp_path / "obj.npz", "wb") as f:
        np.savez(f, a=np.array([{"a": 1}], dtype=object))
    for name in ("x.npz", "obj.npz"):
        with pytest.raises(CheckpointError) as info:
            load_arrays(tmp_path / name)
        one_clear_line(info.value, tmp_path / name)


def test_a_missing_replay_segment_is_reported(tmp_path):
    out = trained(tmp_path / "run")
    seg = sorted((out / "replay").glob("*.npz"))[0]
    seg.unlink()
    with pytest.raises(CheckpointError) as info:
        make_trainer(out, resume=True)
    assert "missing" in one_clear_line(info.value, seg)


# ------------------------------------------------------------------------------------------ replay segments


def _store_random(buf: HerReplayBuffer, n: int, rng) -> None:
    od, gd, ad = buf.dims
    buf.store(rng.standard_normal((n, T + 1, od), np.float32), rng.standard_normal((n, T + 1, gd), np.float32),
              rng.standard_normal((n, T, gd), np.float32), rng.standard_normal((n, T, ad), np.float32))


def _state(env_steps: int) -> dict:
    return {"counters": {"env_steps": env_steps}, "metadata": {}, "dims": {}, "config": {}}


@pytest.mark.parametrize("capacity_episodes", [1000, 7])
def test_replay_segments_hold_only_new_episodes_and_read_back_exactly(tmp_path, capacity_episodes):
    rng = np.random.default_rng(0)
    buf = HerReplayBuffer(3, 2, 2, T, capacity_episodes * T, lambda a, g: np.zeros(len(a)), 0.8)
    ck = Checkpointer(tmp_path)
    seen = 0
    for step, n in enumerate([3, 2, 5, 1, 4, 6], start=1):
        _store_random(buf, n, rng)
        ck.save(_state(step), buf, {"policy": 1})
        segs = sorted((tmp_path / "replay").glob("*.npz"))
        newest = load_arrays(segs[-1])
        assert newest["o"].shape[0] == min(n, capacity_episodes)  # O(new data): only what was stored since
        seen += n
        back = load_arrays(tmp_path / f"replay_{step:012d}.npz")  # the index reads back as the whole buffer
        for key, arr in buf.state_arrays().items():
            np.testing.assert_array_equal(back[key], arr, err_msg=key)
        assert len(list(tmp_path.glob("replay_*.npz"))) == 1
        if capacity_episodes < seen:  # segments wholly overwritten by the ring are removed
            assert sum(load_arrays(s)["o"].shape[0] for s in segs) < seen
    # A resumed writer continues the segments: a fresh Checkpointer reads them, then appends.
    ck2 = Checkpointer(tmp_path)
    state, arrays, _ = ck2.load({}, {}, {})
    buf2 = HerReplayBuffer(3, 2, 2, T, capacity_episodes * T, lambda a, g: np.zeros(len(a)), 0.8)
    buf2.load_state_arrays(arrays)
    assert (buf2.n_added, buf2.ptr, buf2.n_stored) == (buf.n_added, buf.ptr, buf.n_stored)
    _store_random(buf2, 2, rng)
    ck2.save(_state(99), buf2, {"policy": 1})
    assert load_arrays(sorted((tmp_path / "replay").glob("*.npz"))[-1])["o"].shape[0] == 2
    back = load_arrays(tmp_path / "replay_000000000099.npz")
    np.testing.assert_array_equal(back["o"], buf2.state_arrays()["o"])


def test_a_whole_buffer_replay_file_still_resumes(tmp_path):
    """Checkpoints from before segments (and ported runs) hold the whole buffer in the replay file."""
    out = trained(tmp_path / "run", steps=200)
    state = torch.load(out / "checkpoint.pt", weights_only=True)
    whole = load_arrays(out / state["replay_file"])
    whole.pop("n_added")
    for p in [*out.glob("replay_*.npz"), *(out / "replay").glob("*.npz")]:
        p.unlink()
    save_arrays(out / state["replay_file"], whole)
    tr = make_trainer(out, resume=True)
    np.testing.assert_array_equal(tr.buffer.state_arrays()["o"], whole["o"])
    tr.train(300)
    tr.close()
    assert len(list((out / "replay").glob("*.npz"))) >= 1 and len(list(out.glob("replay_*.npz"))) == 1
