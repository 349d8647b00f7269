"""bench/table3.py --combine: one-seed Table III files as one row of mean ± std over their seeds."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _table3():
    spec = importlib.util.spec_from_file_location("table3", ROOT / "bench" / "table3.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _cell(rate: float, seed: str, failures: dict) -> dict:
    return {"success_mean": rate, "success_std": 0.0, "seeds": [seed], "progressive_completion_mean": [1.0, rate / 100],
            "replans_per_episode": 0.5, "failure_census": failures, "failed_skills": {"StackOn": sum(failures.values())},
            "failed_fluents": {}, "env_steps_per_episode": 200.0}


def _file(tmp_path: Path, seed: str, open_rates: list[float], closed_rates: list[float]) -> Path:
    t3 = _table3()
    table = {f"set, {seed} (open loop)": {t: _cell(r, seed, {"did not achieve": int(100 - r)})
                                          for t, r in zip(t3.TASKS, open_rates)},
             f"set, {seed}, closed loop": {t: _cell(r, seed, {}) for t, r in zip(t3.TASKS, closed_rates)}}
    path = tmp_path / f"{seed}.json"
    path.write_text(json.dumps({"episodes_per_seed": 100, "paper": {}, "table": table, "command": "x"}))
    return path


def test_combined_rows_are_the_mean_and_std_over_the_seeds_with_the_censuses_summed(tmp_path):
    t3 = _table3()
    a = _file(tmp_path, "seed0", [100, 90, 80, 70], [100, 100, 90, 90])
    b = _file(tmp_path, "seed1", [96, 80, 80, 60], [98, 96, 94, 90])
    out = t3.combine([a, b], "both")
    assert out["episodes_per_seed"] == 100 and set(out["table"]) == {"both (open loop)", "both, closed loop"}
    pyramid = out["table"]["both (open loop)"]["InPyramid"]
    assert pyramid["success_mean"] == 85.0 and pyramid["success_std"] == 5.0 and pyramid["per_seed"] == [90, 80]
    assert pyramid["seeds"] == ["seed0", "seed1"] and pyramid["failure_census"] == {"did not achieve": 30}
    assert pyramid["progressive_completion_mean"] == [1.0, 0.85]
    assert out["table"]["both, closed loop"]["InTowerOfTwo"]["success_mean"] == 99.0


def test_combining_a_seed_twice_or_other_episode_counts_is_refused(tmp_path):
    t3 = _table3()
    a = _file(tmp_path, "seed0", [100] * 4, [100] * 4)
    with pytest.raises(SystemExit, match="a seed appears twice"):
        t3.combine([a, a], "twice")
    b = _file(tmp_path, "seed1", [100] * 4, [100] * 4)
    data = json.loads(b.read_text())
    b.write_text(json.dumps({**data, "episodes_per_seed": 20}))
    with pytest.raises(SystemExit, match="different --episodes"):
        t3.combine([a, b], "mixed")
    data["table"]["set, seed1 (open loop)"]["InTowerOfTwo"]["seeds"] = ["seed1", "seed2"]  # a folder's mean
    b.write_text(json.dumps(data))
    with pytest.raises(SystemExit, match="not one seed's measurement"):
        t3.combine([a, b], "folder")
