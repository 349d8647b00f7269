"""Nothing trained is lost: trainings killed (-9) at random moments, stopped by SIGTERM or Ctrl-C, or short of
disk space resume to exactly the weights and progress rows of an uninterrupted run, losing at most the
checkpoint interval."""

from __future__ import annotations

import errno
import os
import pathlib
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from toy_goal_env import EPISODE_LENGTH as T  # noqa: E402
from toy_goal_env import RUN_METADATA as META  # noqa: E402
from toy_goal_env import PointReachEnv  # noqa: E402

_TESTS = pathlib.Path(__file__).resolve().parent
_ROOT = _TESTS.parent

from sicdsl.learning import checkpoint as checkpoint_mod  # noqa: E402
from sicdsl.learning import ddpg_her  # noqa: E402
from sicdsl.learning.checkpoint import CheckpointError, CheckpointSchedule  # noqa: E402
from sicdsl.learning.ddpg_her import DDPGHERConfig, Trainer  # noqa: E402

# What the trajectory depends on; the checkpoint settings are not part of it.
RUN = dict(hidden_sizes=(32,), torch_threads=1, eval_every=250, eval_episodes=2, batch_size=64)
INTERVAL = 1.0

_SCRIPT = """
import sys
sys.path[:0] = [{tests!r}, {root!r}]
from toy_goal_env import PointReachEnv
from sicdsl.learning.ddpg_her import Trainer, DDPGHERConfig
cfg = DDPGHERConfig(**{run!r}, checkpoint_every=0, checkpoint_seconds={interval!r})
tr = Trainer(lambda: PointReachEnv(episode_length={T}), cfg, {out!r}, {meta!r}, resume={resume!r}, progress=False)
tr.train({steps})
tr.close()
"""


def _trainer(out, resume=False, env_fn=None, **ckpt):
    cfg = DDPGHERConfig(**RUN, **{"checkpoint_every": 0, "checkpoint_seconds": 0, **ckpt})
    return Trainer(env_fn or (lambda: PointReachEnv(episode_length=T)), cfg, out, dict(META), resume=resume,
                   progress=False)


def _result(tr: Trainer) -> dict:
    """Final weights (all four networks and both optimisers) and progress rows without the wall-clock."""
    nets = {k: {n: v.clone() for n, v in getattr(tr, k).state_dict().items()}
            for k in ("actor", "critic", "actor_targ", "critic_targ")}
    opts = [[s[k].clone() for s in o.state_dict()["state"].values() for k in sorted(s)]
            for o in (tr.actor_opt, tr.critic_opt)]
    rows = [{k: v for k, v in r.items() if k != "wall_s"} for r in tr.csv_rows]
    csv = [line.rsplit(",", 1)[0] for line in (tr.out_dir / "progress.csv").read_text().splitlines()]
    return {"nets": nets, "opts": opts, "rows": rows, "csv": csv,
            "counters": (tr.env_steps, tr.episodes, tr.updates)}


def _assert_same(got: dict, want: dict) -> None:
    assert got["counters"] == want["counters"]
    assert got["rows"] == want["rows"]
    assert got["csv"] == want["csv"]
    for k, state in want["nets"].items():
        for n, v in state.items():
            torch.testing.assert_close(got["nets"][k][n], v, rtol=0, atol=0, msg=f"{k}.{n}")
    for a, b in zip(got["opts"], want["opts"]):
        for x, y in zip(a, b):
            torch.testing.assert_close(x, y, rtol=0, atol=0)


_REFERENCE: dict[int, dict] = {}


def reference(tmp_path_factory, steps: int) -> dict:
    """An uninterrupted run of ``steps`` (computed once per size)."""
    if steps not in _REFERENCE:
        tr = _trainer(tmp_path_factory.mktemp(f"ref{steps}"))
        tr.train(steps)
        _REFERENCE[steps] = _result(tr)
        tr.close()
    return _REFERENCE[steps]


def _spawn(out, steps, resume, interval=INTERVAL):
    script = _SCRIPT.format(tests=str(_TESTS), root=str(_ROOT), run=RUN, interval=interval, T=T, out=str(out),
                            meta=META, resume=resume, steps=steps)
    return subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _latest_index_steps(out: pathlib.Path) -> int:
    """env_steps in the name of the newest replay index (cheap to poll), -1 when there is none."""
    names = sorted(out.glob("replay_*.npz"))
    return int(names[-1].stem.split("_")[1]) if names else -1


def _checkpoint_steps(out: pathlib.Path) -> int:
    """env_steps of the committed checkpoint."""
    return int(torch.load(out / "checkpoint.pt", weights_only=True)["counters"]["env_steps"])


def _wait_for(cond, proc, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not cond():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def test_the_default_checkpoint_interval_is_a_minute():
    assert DDPGHERConfig().checkpoint_seconds == 60.0
    now = [0.0]
    sched = CheckpointSchedule(0, DDPGHERConfig().checkpoint_seconds, 0, clock=lambda: now[0])
    now[0] = 58.0
    assert not sched.due(1000, batch_s=1.0)
    now[0] = 59.2  # the next batch would end past the minute: checkpoint now
    assert sched.due(1000, batch_s=1.0)
    sched.done(1000)
    now[0] = 100.0
    assert not sched.due(2000, batch_s=1.0)
    steps = CheckpointSchedule(500, 0, 120)
    assert not steps.due(450) and steps.due(500) and steps.next_step == 500


def test_kill_9_at_random_moments_loses_at_most_the_interval_and_resumes_exactly(tmp_path, tmp_path_factory):
    total = 3000
    want = reference(tmp_path_factory, total)
    seed = int.from_bytes(os.urandom(4), "little")
    rnd = random.Random(seed)
    out = tmp_path / "run"
    previous, kills = -1, 0
    for resume, lo, hi in ((False, 0.15, 0.35), (True, 0.5, 0.7)):
        proc = _spawn(out, total, resume)
        try:
            # Past a random point of the run (and past the checkpoint it resumed from), then a random moment.
            target = int(total * rnd.uniform(lo, hi))
            _wait_for(lambda: _latest_index_steps(out) >= max(target, previous + 1), proc)
            time.sleep(rnd.uniform(0.05, 1.2 * INTERVAL))
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGKILL)
                killed_at = time.time()
                kills += 1
        finally:
            proc.kill()
            rc = proc.wait()
        if rc != -signal.SIGKILL:  # a fast machine finished the run first: the resume below has nothing to do
            assert rc == 0 and resume, proc.stderr.read().decode()
            break
        lost = killed_at - (out / "checkpoint.pt").stat().st_mtime
        assert lost <= INTERVAL + 1.0, f"{lost:.2f} s of training lost (seed {seed})"
        previous = _checkpoint_steps(out)
        assert 0 < previous <= total and previous % (2 * T) == 0, previous
        if previous == total:  # killed while writing the plot and summary, after the final checkpoint
            break
    assert kills >= 1
    tr = _trainer(out, resume=True)
    assert tr.env_steps == previous
    tr.train(total)
    _assert_same(_result(tr), want)
    tr.close()


def test_sigterm_writes_a_checkpoint_then_terminates(tmp_path, tmp_path_factory):
    total = 1500
    want = reference(tmp_path_factory, total)
    out = tmp_path / "run"
    proc = _spawn(out, total, False, interval=0)  # no checkpoint but the one SIGTERM asks for
    try:
        _wait_for(lambda: (out / "progress.csv").exists() and len((out / "progress.csv").read_text().splitlines()) >= 3,
                  proc)
        assert not (out / "checkpoint.pt").exists()
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=60)
    finally:
        proc.kill()
        proc.wait()
    assert rc == -signal.SIGTERM, proc.stderr.read().decode()
    steps = _checkpoint_steps(out)
    assert 0 < steps < total
    assert "SIGTERM" in (out / "train.log").read_text()
    tr = _trainer(out, resume=True)
    tr.train(total)
    _assert_same(_result(tr), want)
    tr.close()


class _SignalAt:
    """The toy env, sending a signal to this process at one step of training."""

    count = 0

    def __init__(self, at: int, sig: int):
        self.env, self.at, self.sig = PointReachEnv(episode_length=T), at, sig
        self.observation_space, self.action_space = self.env.observation_space, self.env.action_space
        self.unwrapped, self.spec = self.env, None

    def reset(self, seed=None):
        return self.env.reset(seed=seed)

    def step(self, action):
        _SignalAt.count += 1
        if _SignalAt.count == self.at:
            os.kill(os.getpid(), self.sig)
        return self.env.step(action)

    def close(self):
        pass


class _Terminated(Exception):
    pass


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_and_sigterm_checkpoint_the_current_episode_boundary(tmp_path, tmp_path_factory, sig):
    total = 1500
    want = reference(tmp_path_factory, total)
    _SignalAt.count = 0

    def terminated(signum, frame):
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, terminated)  # stands in for termination, which would end pytest
    try:
        tr = _trainer(tmp_path, env_fn=lambda: _SignalAt(387, sig))
        with pytest.raises(KeyboardInterrupt if sig == signal.SIGINT else _Terminated):
            tr.train(total)
        tr.close()
        assert signal.getsignal(sig) is (signal.default_int_handler if sig == signal.SIGINT else terminated)
    finally:
        signal.signal(signal.SIGTERM, previous)
    steps = _checkpoint_steps(tmp_path)
    # Step 387 of the env (counting the 50 steps of the evaluation at 250) falls in the batch ending at 350.
    assert steps == 350
    tr = _trainer(tmp_path, resume=True)
    tr.train(total)
    _assert_same(_result(tr), want)
    tr.close()


@pytest.mark.parametrize("failing", ["checkpoint.pt", "segment"])
def test_a_full_disk_keeps_the_previous_checkpoint(tmp_path, tmp_path_factory, monkeypatch, failing):
    total = 1000
    want = reference(tmp_path_factory, total)
    real = checkpoint_mod.atomic_write
    calls = {"n": 0}

    def full_disk(path, write):
        path = pathlib.Path(path)
        hit = path.name == "checkpoint.pt" if failing == "checkpoint.pt" else path.parent.name == "replay"
        if hit:
            calls["n"] += 1
            if calls["n"] == 3:  # the third checkpoint: half written, then the disk is full
                def half(f):
                    f.write(b"x" * 1000)
                    raise OSError(errno.ENOSPC, "No space left on device")
                return real(path, half)
        return real(path, write)

    monkeypatch.setattr(checkpoint_mod, "atomic_write", full_disk)
    tr = _trainer(tmp_path, checkpoint_every=200)
    with pytest.raises(CheckpointError) as info:
        tr.train(total)
    tr.close()
    msg = str(info.value)
    assert "\n" not in msg and "no space left" in msg and str(tmp_path) in msg and "--resume" in msg, msg
    monkeypatch.setattr(checkpoint_mod, "atomic_write", real)
    assert _checkpoint_steps(tmp_path) == 400
    assert not list(tmp_path.rglob("*.tmp"))
    segs = sorted((tmp_path / "replay").glob("*.npz"))
    assert segs[-1].name.endswith(f"{400 // T:012d}.npz")  # the failed checkpoint's segment is gone
    tr = _trainer(tmp_path, resume=True)
    assert tr.env_steps == 400
    tr.train(total)
    _assert_same(_result(tr), want)
    tr.close()


def test_checkpoints_at_wall_clock_moments_resume_exactly(tmp_path, tmp_path_factory, monkeypatch):
    """A time checkpoint falls between step multiples and evaluations; resuming from each one continues the
    same trajectory."""
    total = 1000
    want = reference(tmp_path_factory, total)
    saved = []
    real_save = Trainer.save_checkpoint

    def save_and_copy(self):
        path = real_save(self)
        snap = tmp_path / f"at{self.env_steps}"
        snap.mkdir()
        for p in self.out_dir.rglob("*"):
            if p.is_file() and p.name != "train.lock":
                dst = snap / p.relative_to(self.out_dir)
                dst.parent.mkdir(parents=True, exist_ok=True)
                dst.write_bytes(p.read_bytes())
        saved.append(snap)
        return path

    clock = iter(np.arange(0.0, 1e6, 0.37))  # each look at the clock: 0.37 s later

    class FakeClock(CheckpointSchedule):
        def __init__(self, *args):
            super().__init__(*args, clock=lambda: float(next(clock)))

    monkeypatch.setattr(Trainer, "save_checkpoint", save_and_copy)
    monkeypatch.setattr(ddpg_her, "CheckpointSchedule", FakeClock)
    tr = _trainer(tmp_path / "run", checkpoint_seconds=1.0)
    tr.train(total)
    tr.close()
    monkeypatch.undo()
    steps = [int(p.name[2:]) for p in saved]
    assert len(steps) >= 4 and any(s % RUN["eval_every"] for s in steps), steps
    for snap in saved[0:-1:2]:
        tr = _trainer(snap, resume=True)
        tr.train(total)
        _assert_same(_result(tr), want)
        tr.close()


def test_a_run_stopped_between_the_policy_and_the_checkpoint_ends_with_the_final_policy(tmp_path, tmp_path_factory,
                                                                                         monkeypatch):
    """The last checkpoint stops after the first of its two files (policy.pt and checkpoint.pt): the resume
    trains what is missing and leaves the policy of an uninterrupted run, never one checkpoint behind."""
    from sicdsl.learning.ddpg_her import Policy

    total = 1000
    want = reference(tmp_path_factory, total)
    real = checkpoint_mod.atomic_write
    calls = {"n": 0}

    def stop_at_last(path, write):
        if pathlib.Path(path).name in ("checkpoint.pt", "policy.pt"):
            calls["n"] += 1
            if calls["n"] == 10:  # the second of the two files of the fifth checkpoint, at 1000 steps
                raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, write)

    monkeypatch.setattr(checkpoint_mod, "atomic_write", stop_at_last)
    tr = _trainer(tmp_path, checkpoint_every=200)
    with pytest.raises(CheckpointError):
        tr.train(total)
    tr.close()
    monkeypatch.setattr(checkpoint_mod, "atomic_write", real)
    assert _checkpoint_steps(tmp_path) == 800
    tr = _trainer(tmp_path, resume=True)
    summary = tr.train(total)
    tr.close()
    assert not summary.get("nothing_to_do")
    actor = Policy.load(tmp_path / "policy.pt").actor.state_dict()
    for name, value in want["nets"]["actor"].items():
        torch.testing.assert_close(actor[name], value, rtol=0, atol=0, msg=name)
