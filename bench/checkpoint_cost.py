"""What checkpointing costs a long training: time per checkpoint against the training it interrupts.

Builds a Trainer for a skill (default: blocks.sic's StackOn, the default DDPG+HER config), measures its
training rate (env steps per second of ``Trainer.train`` with evaluation and checkpoints off), then fills
its replay buffer to ``--buffer-steps`` transitions and times, side by side in one run (alternating,
median of ``--repeats``):

- ``full_rewrite_s``: a checkpoint that rewrites the whole replay buffer (one ``.npz`` of every stored
  episode, then checkpoint.pt and policy.pt), as checkpoints were written before replay segments;
- ``segments_s``: ``Trainer.save_checkpoint`` (append-only replay segments): after the episodes that
  ``--interval`` seconds of training add at the measured rate, it writes only those, a small index,
  checkpoint.pt and policy.pt;
- ``load_*_s``: reading each layout back (a resume).

``fraction_*`` is the checkpoint time over the training time between two checkpoints at the default
schedule (every ``--interval`` seconds; ``checkpoint_every`` env steps adds a few more, also reported).
Writes JSON to ``bench/results/checkpoint_cost.json`` (``--out``).

    python bench/checkpoint_cost.py                       # StackOn, 500k transitions, 60 s interval
    python bench/checkpoint_cost.py --buffer-steps 100000 --train-steps 500
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import platform
import shutil
import statistics
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
for p in (str(ROOT), str(ROOT / "tests")):
    if p not in sys.path:
        sys.path.insert(0, p)

import numpy as np  # noqa: E402
import torch  # noqa: E402

from sicdsl.learning.checkpoint import CHECKPOINT_FORMAT, load_arrays, load_torch, save_arrays, save_torch  # noqa: E402
from sicdsl.learning.ddpg_her import DDPGHERConfig, Trainer  # noqa: E402


def stackon_env_fn(spec: str = "specs/blocks.sic", skill: str = "StackOn"):
    from sicdsl.runtime.env import make_env

    seeds = iter(range(10_000))
    return lambda: make_env(str(ROOT / spec), skill=skill, seed=next(seeds), fluents_in_info=False)


def full_rewrite_checkpoint(trainer: Trainer, directory: pathlib.Path) -> None:
    """The whole-buffer checkpoint: every stored episode in one .npz, then checkpoint.pt and policy.pt."""
    arrays = dict(trainer.buffer.state_arrays(), env_steps=np.array(trainer.env_steps, np.int64))
    name = f"replay_{trainer.env_steps:012d}.npz"
    save_arrays(directory / name, arrays)
    save_torch(dict(trainer.state_dict(), format=CHECKPOINT_FORMAT, replay_file=name), directory / "checkpoint.pt")
    save_torch(trainer.policy.state_dict(), directory / "policy.pt")
    for p in directory.glob("replay_*.npz"):
        if p.name != name:
            p.unlink()


def add_episodes(trainer: Trainer, n: int, rng: np.random.Generator) -> None:
    """Store ``n`` episodes of random data (what is stored does not change what a checkpoint costs)."""
    b, T = trainer.buffer, trainer.T
    od, gd, ad = b.dims
    chunk = 500
    while n > 0:
        k = min(chunk, n)
        b.store(rng.standard_normal((k, T + 1, od), np.float32), rng.standard_normal((k, T + 1, gd), np.float32),
                rng.standard_normal((k, T, gd), np.float32), rng.uniform(-1, 1, (k, T, ad)).astype(np.float32))
        trainer.env_steps += k * T
        trainer.episodes += k
        n -= k


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spec", default="specs/blocks.sic")
    ap.add_argument("--skill", default="StackOn")
    ap.add_argument("--buffer-steps", type=int, default=500_000, help="transitions in the replay buffer")
    ap.add_argument("--train-steps", type=int, default=2000, help="env steps of Trainer.train timed for the rate")
    ap.add_argument("--interval", type=float, default=DDPGHERConfig.checkpoint_seconds,
                    help="seconds of training between checkpoints")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--dir", default=None, help="where to write the checkpoints (default: a temporary directory)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "checkpoint_cost.json"))
    args = ap.parse_args(argv)

    cfg = DDPGHERConfig(eval_every=0, checkpoint_every=0, checkpoint_seconds=0, seed=0)
    work = pathlib.Path(tempfile.mkdtemp(prefix="checkpoint_cost.", dir=args.dir))
    command = " ".join(["python bench/checkpoint_cost.py", *(argv if argv is not None else sys.argv[1:])])
    result: dict = {"command": command, "spec": args.spec, "skill": args.skill, "torch": torch.__version__, "cpus": os.cpu_count(),
                    "python": platform.python_version(), "loadavg_before": [round(x, 2) for x in os.getloadavg()],
                    "config": {k: v for k, v in dataclasses.asdict(cfg).items()
                               if k in ("hidden_sizes", "batch_size", "n_envs", "updates_per_step", "buffer_size")}}
    try:
        tr = Trainer(stackon_env_fn(args.spec, args.skill), cfg, work / "new", {}, progress=False)
        t0 = time.perf_counter()
        tr.train(args.train_steps)
        rate = tr.env_steps / (time.perf_counter() - t0)
        T = tr.T
        rng = np.random.default_rng(0)
        target_eps = args.buffer_steps // T
        add_episodes(tr, target_eps - tr.buffer.n_stored, rng)
        tr.save_checkpoint()  # the segments of everything so far: written once in a run, not per checkpoint
        per_interval_eps = max(1, int(round(rate * args.interval / T)))
        old_dir = work / "old"
        old_dir.mkdir()
        full_rewrite_checkpoint(tr, old_dir)  # warm-up of the same size

        old_s, new_s = [], []
        for _ in range(args.repeats):
            add_episodes(tr, per_interval_eps, rng)
            t = time.perf_counter()
            full_rewrite_checkpoint(tr, old_dir)
            old_s.append(time.perf_counter() - t)
            t = time.perf_counter()
            tr.save_checkpoint()
            new_s.append(time.perf_counter() - t)
        load_old, load_new = [], []
        for _ in range(args.repeats):
            t = time.perf_counter()
            state = load_torch(old_dir / "checkpoint.pt")
            load_arrays(old_dir / state["replay_file"])
            load_old.append(time.perf_counter() - t)
            t = time.perf_counter()
            state = load_torch(tr.ckpt_path)
            load_arrays(tr.out_dir / state["replay_file"])
            load_new.append(time.perf_counter() - t)
        b = tr.buffer
        replay_mb = sum(getattr(b, k)[: b.n_stored].nbytes for k in ("o", "ag", "g", "a")) / 1e6
        seg_dir = tr.out_dir / "replay"
        tr.close()

        full, seg = statistics.median(old_s), statistics.median(new_s)
        step_ckpt_interval_s = DDPGHERConfig.checkpoint_every / rate
        result.update({
            "buffer_transitions": int(b.n_stored * T), "replay_mb": round(replay_mb, 1),
            "checkpoint_pt_mb": round(tr.ckpt_path.stat().st_size / 1e6, 2),
            "segments_on_disk": len(list(seg_dir.glob("*.npz"))),
            "train_env_steps_per_s": round(rate, 1), "env_step_ms": round(1000 / rate, 3),
            "interval_s": args.interval, "transitions_per_interval": per_interval_eps * T,
            "full_rewrite_s": round(full, 4), "segments_s": round(seg, 4),
            "full_rewrite_all_s": [round(x, 4) for x in old_s], "segments_all_s": [round(x, 4) for x in new_s],
            "speedup": round(full / seg, 1),
            "fraction_full_rewrite": round(full / (args.interval + full), 5),
            "fraction_segments": round(seg / (args.interval + seg), 5),
            # checkpoint_every (env steps) adds a checkpoint every this many seconds at the measured rate
            "step_checkpoint_every_s": round(step_ckpt_interval_s, 1),
            "fraction_segments_with_step_checkpoints": round(seg * (1 / args.interval + 1 / step_ckpt_interval_s), 5),
            "load_full_rewrite_s": round(statistics.median(load_old), 3),
            "load_segments_s": round(statistics.median(load_new), 3),
        })
    finally:
        shutil.rmtree(work, ignore_errors=True)
    result["loadavg_after"] = [round(x, 2) for x in os.getloadavg()]
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
