"""The staged recipe's jobs on a local pool of workers and on Ray: they run side by side, their results equal
the sequential run's (seed 0 of every run here is compared with a sequential one), a failing job is isolated (its seed's later jobs skipped, the other seeds go on), and a
run whose parent or worker is killed resumes to the sequential result. (Each trains for real on a tiny budget,
through the console script only.)"""

from __future__ import annotations

import datetime
import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from cli_runner import command, one_error_line, poll_until, sicdsl

ROOT = Path(__file__).resolve().parents[1]
SPEC = str(ROOT / "specs" / "blocks.sic")
TINY = ("train", SPEC, "--retrain", "--budget", "400", "--rounds", "2", "--no-progress",
        "--recipe", "round_steps=200", "check_every=200", "stall_steps=100000", "handoff_episodes=2",
        "heldback_episodes=2", "max_heldback_episodes=4", "half_width=0.3", "max_measure_episodes=20",
        "--config", "eval_episodes=2", "hidden_sizes=16,16")
OPS = ("Reach", "LiftUp", "StackOn")


def _env() -> dict:
    return {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def _result(seed_dir: Path) -> dict:
    """Each skill's recipe state (rounds, checks, measurements) and actor weights."""
    from sicdsl.learning.ddpg_her import Policy

    out = {}
    for op in OPS:
        state = json.loads((seed_dir / "recipe" / f"{op}.json").read_text())
        weights = {k: v.numpy().tobytes() for k, v in Policy.load(seed_dir / op / "policy.pt").actor.state_dict().items()}
        out[op] = (state, weights)
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    """The sequential run (in one process) of seed 0."""
    where = tmp_path_factory.mktemp("sequential")
    r = subprocess.run([*command(), *TINY], cwd=where, capture_output=True, text=True, env=_env(), timeout=600)
    assert r.returncode == 1 and "missed the target" in r.stderr, r.stderr
    return _result(where / "runs" / "blocks" / "seed0")


def _journal(run: Path) -> list[tuple[datetime.datetime, str, str]]:
    rows = []
    for line in (run / "jobs.log").read_text().splitlines():
        stamp, event, what = line.split(" ", 2)
        rows.append((datetime.datetime.fromisoformat(stamp), event, what))
    return rows


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_a_failing_job_is_isolated_and_the_other_seeds_go_on(tmp_path, reference):
    pools = tmp_path / "runs" / "blocks" / "seed1" / "pools"
    pools.mkdir(parents=True)
    for name in ("round1.npz", "round1_heldback.npz"):  # seed 1's round-1 hand-offs: not a pool at all
        (pools / name).write_bytes(b"garbage")
    r = sicdsl(*TINY, "--seeds", "0", "1", "--jobs", "2", cwd=tmp_path, timeout=600)
    err = one_error_line(r)
    assert "seed 1: recording the hand-offs of round 1" in err and "truncated or corrupt" in err
    assert "seed 1: recording the hand-offs of round 1 failed" in r.stdout and "skipped: the rest of seed 1" in r.stdout
    assert _result(tmp_path / "runs" / "blocks" / "seed0") == reference  # seed 0 went on to its end
    state1 = json.loads((tmp_path / "runs" / "blocks" / "seed1" / "recipe.json").read_text())
    assert all(len(s["rounds"]) == 1 for s in state1["skills"].values())  # no round 1 for seed 1
    assert re.search(r"^0\s+StackOn", r.stdout, re.M) and not re.search(r"^1\s+StackOn", r.stdout, re.M)
    # the two workers ran jobs side by side (and were reused: at most two worker processes)
    rows = _journal(tmp_path / "runs" / "blocks")
    spans: dict[str, list] = {}
    for stamp, _, what in rows:
        spans.setdefault(what.split(" (")[0], []).append(stamp)
    spans = {k: v for k, v in spans.items() if len(v) == 2}
    overlapping = sum(a[0] < b[1] and b[0] < a[1] for i, a in enumerate(spans.values())
                      for b in list(spans.values())[i + 1:])
    assert overlapping >= 1, rows
    assert len({w.split("worker pid ")[1] for _, e, w in rows if e == "start" and "worker pid" in w}) <= 2


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["kill-9", "sigterm"])
def test_killing_the_parent_stops_its_workers_and_resume_finishes_the_run(tmp_path, reference, sig):
    run = tmp_path / "runs" / "blocks"
    proc = subprocess.Popen([*command(), *TINY, "--jobs", "2"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=_env())
    def round_1_trains() -> bool:
        log = run / "jobs.log"
        return log.exists() and bool(re.search(r"start seed 0: training \w+ in round 1", log.read_text()))

    try:
        if poll_until(proc, round_1_trains):  # kill it once round 1 trains
            os.kill(proc.pid, sig)
    finally:
        _, err = proc.communicate(timeout=180)
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL, "the run ended before round 1 trained"
    else:  # the workers are stopped as on Ctrl-C: one line, no library's warning about what it leaked
        assert proc.returncode == 143 and err.strip(), (proc.returncode, err)
        assert err.strip().splitlines()[-1] == "stopped (SIGTERM)", err
        assert "Warning" not in err and "Traceback" not in err, err
    pids = {int(w.split("worker pid ")[1].rstrip(")")) for _, e, w in _journal(run) if "worker pid" in w}
    end = time.time() + 120
    while time.time() < end and any(_alive(p) for p in pids):
        time.sleep(0.2)
    assert not any(_alive(p) for p in pids), "a worker outlived its parent"
    r = sicdsl(*TINY, "--jobs", "2", "--resume", cwd=tmp_path, timeout=600)
    assert "missed the target" in one_error_line(r)
    assert _result(run / "seed0") == reference


def test_a_killed_worker_fails_its_job_alone_and_a_retry_finishes_it(tmp_path, reference):
    run = tmp_path / "runs" / "blocks"
    proc = subprocess.Popen([*command(), *TINY, "--jobs", "2", "--retries", "1"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    def lift_round_1_worker() -> int | None:
        if not (run / "jobs.log").exists():
            return None
        return next((int(what.split("worker pid ")[1].rstrip(")")) for _, event, what in _journal(run)
                     if event == "start" and "training LiftUp in round 1" in what), None)

    killed = poll_until(proc, lift_round_1_worker)
    if killed is not None:
        os.kill(killed, signal.SIGKILL)
    out, err = proc.communicate(timeout=600)
    assert killed is not None, "LiftUp's round 1 never started"
    assert proc.returncode == 1 and "missed the target" in err, err
    assert "training LiftUp in round 1 failed (its worker process was killed" in out and "retry 1 of 1" in out
    assert _result(run / "seed0") == reference


def test_the_ray_backend_gives_the_sequential_results(tmp_path, reference):
    pytest.importorskip("ray", reason="the Ray backend needs the `ray` extra: pip install 'sicdsl[ray]'")
    r = sicdsl(*TINY, "--backend", "ray", "--jobs", "2", cwd=tmp_path, timeout=600)
    assert "missed the target" in one_error_line(r)
    assert _result(tmp_path / "runs" / "blocks" / "seed0") == reference
    assert any(w.endswith("(ray)") for _, e, w in _journal(tmp_path / "runs" / "blocks") if e == "start")


def test_jobs_that_cannot_fit_in_memory_are_refused_before_anything_runs(tmp_path):
    err = one_error_line(sicdsl(*TINY, "--jobs", "4000", cwd=tmp_path))
    assert "--jobs 4000 needs about" in err and "GiB are available" in err
    assert not (tmp_path / "runs").exists()
    assert "--jobs is a setting of the staged recipe" in one_error_line(
        sicdsl("train", SPEC, "--steps", "10", "--jobs", "2", cwd=tmp_path))
