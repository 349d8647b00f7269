"""`sicdsl eval --jobs N` spreads episodes over worker processes and gives the sequential run's results."""

from __future__ import annotations

import json
from pathlib import Path

from cli_runner import one_error_line, sicdsl
from sicdsl.chaining.parallel import chunks

ROOT = Path(__file__).resolve().parents[1]
SPEC = str(ROOT / "specs" / "blocks.sic")


def test_chunks_cover_every_seed_once_in_order():
    seeds = list(range(100, 111))
    for jobs in (1, 2, 3, 8, 20):
        got = chunks(seeds, jobs)
        assert [s for c in got for s in c] == seeds
        assert len(got) <= jobs * 2 and max(map(len, got)) - min(map(len, got)) <= 1


def test_two_workers_give_the_sequential_results_in_the_same_order(tmp_path):
    """The shipped blocks skills, two episodes per seed set, closed loop: the JSON is byte for byte the same."""
    out = {}
    for jobs in ("1", "2"):
        out[jobs] = tmp_path / f"jobs{jobs}.json"
        r = sicdsl("eval", SPEC, "--task", "InTowerOfTwo", "--episodes", "2", "--no-progress", "--no-plot",
                   "--json-out", str(out[jobs]), "--jobs", jobs, timeout=600)
        assert r.returncode == 0, r.stderr
    assert out["1"].read_bytes() == out["2"].read_bytes()
    data = json.loads(out["2"].read_text())
    assert [e["seed"] for e in data["per_seed"]["seed0"]["episodes"]] == [0, 1]


def test_jobs_must_be_positive():
    assert "--jobs" in one_error_line(sicdsl("eval", SPEC, "--task", "InTowerOfTwo", "--jobs", "0"))


def test_a_failure_after_the_workers_started_is_one_line_and_quick(tmp_path):
    import time

    t = time.perf_counter()
    err = one_error_line(sicdsl("eval", SPEC, "--task", "InTowerOfTwo", "--skills", str(tmp_path / "none"), "--jobs", "2"))
    assert "does not exist" in err
    assert time.perf_counter() - t < 30
