"""What each slot rule of a monolithic baseline costs per env step: its networks' updates and its acting.

For each rule (`largest`: plain MLPs over the largest task's shuffled slots; `training`: plain MLPs over the
training task's fixed slots; `objects`: networks shared across objects, sicdsl/learning/ddpg_her.py
`ObjectNet`) it builds the baseline's trainer on the training task as `sicdsl train --method M --slots RULE`
does, fills its replay with rollouts, then times, alternating the rules in each of `--repeats` rounds (these
machines are noisy: compare the rules within one run, as ratios):

- `updates_per_s`: `Trainer.update` (replay sampling, relabelling, normalisation, critic and actor updates);
- `rollout_env_steps_per_s`: exploring rollouts (env steps and the policy's acting, no updates);
- `train_env_steps_per_s`: both at the config's `updates_per_step` (1 / (1/rollout + ratio/updates));
- `*_vs_largest`: each rule's medians over the default rule's.

Prints one JSON object (and writes it to `--out`). Run it with nothing else on the machine.

    python bench/baseline_inputs.py --spec specs/blocks_goalframe_no_reach_retreat.sic --method cb \\
        --repeats 3 --updates 300 --out bench/results/baseline_inputs.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

from compilers.dmc.monolithic import SLOT_RULES  # noqa: E402
from sicdsl.commands.common import load_checked  # noqa: E402
from sicdsl.learning.baselines import baseline_envs, baseline_plan, trainer_config  # noqa: E402
from sicdsl.learning.ddpg_her import Trainer  # noqa: E402


def _build(checked, method: str, rule: str, config: list[str], tmp: Path) -> Trainer:
    plan = baseline_plan(checked, method, None, rule)
    cfg = trainer_config(plan, ["eval_every=0", "checkpoint_seconds=0", "checkpoint_every=0", *config], 0)
    envs = baseline_envs(checked, plan, cfg, 0)
    return Trainer(envs.train, cfg, tmp / rule, plan.metadata(checked), progress=False)


def _updates(trainer: Trainer, n: int) -> float:
    t0 = time.perf_counter()
    trainer.update(n)
    return n / (time.perf_counter() - t0)


def _rollouts(trainer: Trainer, batches: int) -> float:
    steps = batches * trainer.cfg.n_envs * trainer.T
    t0 = time.perf_counter()
    for i in range(batches):
        seeds = [10_000 + i * trainer.cfg.n_envs + k for k in range(trainer.cfg.n_envs)]
        trainer._run_episodes(trainer.envs, seeds, explore=True)
    return steps / (time.perf_counter() - t0)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default="specs/blocks_goalframe_no_reach_retreat.sic")
    ap.add_argument("--method", default="cb", choices=["lr", "cb", "bp"])
    ap.add_argument("--rules", nargs="+", default=list(SLOT_RULES), choices=list(SLOT_RULES))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--updates", type=int, default=300, help="updates timed per rule and round")
    ap.add_argument("--rollout-batches", type=int, default=2, help="rollout batches timed per rule and round")
    ap.add_argument("--config", nargs="*", default=[], help="trainer config overrides KEY=VALUE")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    checked = load_checked(Path(args.spec))
    results: dict[str, dict[str, list[float]]] = {r: {"updates_per_s": [], "rollout_env_steps_per_s": []}
                                                   for r in args.rules}
    with tempfile.TemporaryDirectory() as d:
        trainers = {r: _build(checked, args.method, r, args.config, Path(d)) for r in args.rules}
        try:
            dims = {r: {"obs_dim": t.obs_dim, "goal_dim": t.goal_dim, "network": type(t.actor).__name__,
                        "parameters": sum(p.numel() for p in [*t.actor.parameters(), *t.critic.parameters()])}
                    for r, t in trainers.items()}
            for t in trainers.values():  # replay to sample from, and the first calls' costs out of the way
                t._rollout_batch()
                t.update(10)
            for _ in range(args.repeats):
                for r, t in trainers.items():
                    results[r]["updates_per_s"].append(_updates(t, args.updates))
                    results[r]["rollout_env_steps_per_s"].append(_rollouts(t, args.rollout_batches))
            ratio = next(iter(trainers.values())).cfg.updates_per_step
        finally:
            for t in trainers.values():
                t.close()
    out: dict = {"command": "python bench/baseline_inputs.py " + " ".join(argv if argv is not None else sys.argv[1:]),
                 "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()), "machine": platform.processor() or
                 platform.machine(), "cpus": os.cpu_count(), "torch": torch.__version__, "method": args.method,
                 "updates_per_step": ratio, "rules": {}}
    for r, m in results.items():
        upd, roll = statistics.median(m["updates_per_s"]), statistics.median(m["rollout_env_steps_per_s"])
        out["rules"][r] = {**dims[r], "updates_per_s": round(upd, 1), "rollout_env_steps_per_s": round(roll, 1),
                           "train_env_steps_per_s": round(1.0 / (1.0 / roll + ratio / upd), 1),
                           "samples": {k: [round(v, 1) for v in vs] for k, vs in m.items()}}
    if "largest" in out["rules"]:
        base = out["rules"]["largest"]
        for r, v in out["rules"].items():
            for k in ("updates_per_s", "rollout_env_steps_per_s", "train_env_steps_per_s"):
                v[f"{k}_vs_largest"] = round(v[k] / base[k], 3)
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return out


if __name__ == "__main__":
    main()
