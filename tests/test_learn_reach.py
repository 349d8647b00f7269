"""One real learning run: DDPG+HER learns the blocks Reach skill on the compiled MuJoCo env.

The run is seeded (1 torch thread, MuJoCo is deterministic), takes about a minute on 2 idle
cores, and must reach 80% deterministic evaluation success within 6000 env steps.
"""

import json

from sicdsl.cli import main


def test_reach_learns_to_80_percent(tmp_path):
    out = tmp_path / "run"
    rc = main(["train", "specs/blocks.sic", "--skills", "Reach", "--steps", "6000", "--seed", "0", "--out", str(out),
               "--no-progress", "--config", "eval_every=3000"])
    assert rc == 0
    manifest = json.loads((out / "Reach" / "manifest.json").read_text())
    assert manifest["steps"] >= 6000 and manifest["seed"] == 0
    assert manifest["final_success"] >= 0.8, manifest
    assert (out / "Reach" / "policy.pt").exists() and (out / "Reach" / "learning_curve.png").exists()
