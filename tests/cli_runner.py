"""Running `sicdsl` as a user does, both ways it can be started: the console script and `python -m sicdsl.cli`.

CLI test modules use `sicdsl(...)` with the autouse fixture `both_entry_points`, so each of their tests runs
once per entry point (a module run as `__main__` once imported its own errors a second time).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENTRY_POINTS = ("console-script", "python-m")
_current = {"entry": "console-script"}


def command() -> list[str]:
    exe = Path(sys.executable).with_name("sicdsl")
    if _current["entry"] == "console-script" and exe.exists():
        return [str(exe)]
    return [sys.executable, "-m", "sicdsl.cli"]


def sicdsl(*args: str, cwd: Path = ROOT, timeout: float = 240, env: dict | None = None) -> subprocess.CompletedProcess:
    full = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), **(env or {})}
    full.pop("SICDSL_DEBUG", None)
    return subprocess.run(command() + list(args), capture_output=True, text=True, cwd=cwd, timeout=timeout, env=full)


@pytest.fixture(params=ENTRY_POINTS, autouse=True)
def both_entry_points(request):
    _current["entry"] = request.param
    yield request.param
    _current["entry"] = "console-script"


def one_error_line(r: subprocess.CompletedProcess) -> str:
    """The single `error:` line of a failed command that exits 1 without a traceback or internal error."""
    assert r.returncode == 1, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, r.stderr
    return errors[0]


def absolute_paths(record) -> list[str]:
    """Every word of every string in a JSON record (a manifest) that is an absolute path."""
    if isinstance(record, dict):
        return [w for v in record.values() for w in absolute_paths(v)]
    if isinstance(record, list):
        return [w for v in record for w in absolute_paths(v)]
    return [w for w in record.split() if w.startswith("/")] if isinstance(record, str) else []


def poll_until(proc: subprocess.Popen, found, timeout: float = 300, every: float = 0.02):
    """The first truthy value of `found()` while `proc` runs (polled every `every` s); None when `proc` ended or
    `timeout` passed first. For tests that kill a run at a chosen moment."""
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        got = found()
        if got:
            return got
        time.sleep(every)
    return None
