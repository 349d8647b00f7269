"""Throughput of the DDPG+HER trainer against a bare PyTorch update loop.

Prints one JSON object:
- ``bare_updates_per_s``: a bare loop doing the same network updates (same MLPs, fused Adam, same
  losses, polyak target update every ``--cycle`` updates) on preallocated random tensors;
- ``trainer_updates_per_s``: ``Trainer.update`` (replay sampling with HER relabelling, reward
  recomputation, normalisation and the same network updates) on a buffer filled by rollouts;
- ``ratio`` = trainer / bare (target >= 0.9), and ``ratio_cpu`` from process CPU time, which stays
  meaningful when other processes share the cores (``other_processes_cpu_fraction`` > 0);
- ``train_env_steps_per_s``: env steps per second of ``Trainer.train`` (rollouts + updates at the
  configured ``updates_per_step``; periodic evaluation and checkpoints off), plus the rollout-only
  and raw random-action env rates for context;
- ``target_update_us``: one polyak target update of the trainer's networks with ``torch._foreach_lerp_``
  (what the trainer uses) and with a loop of the public ``Tensor.lerp_``, timed side by side.
The bare loop runs under the same process settings as the trainer (torch threads, flush-denormal).
All of these per torch thread count in ``--threads``; repeats alternate bare and trainer runs and
report the median.

    python bench/train_throughput.py                                  # toy point-reach env
    python bench/train_throughput.py --env-fn mypkg.envs:make_reach   # any goal env factory
"""

from __future__ import annotations

import argparse
import copy
import importlib
import json
import os
import pathlib
import platform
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

from sicdsl.learning.ddpg_her import DDPGHERConfig, Trainer, build_mlp  # noqa: E402


class ForeignLoad:
    """CPU time used by *other* processes while a block runs (Linux /proc/stat), as a fraction of all cores.

    Anything well above 0 means the timings are skewed by a busy machine.
    """

    @staticmethod
    def _busy_s() -> float | None:
        try:
            with open("/proc/stat") as f:
                ticks = [int(v) for v in f.readline().split()[1:]]
        except OSError:
            return None
        return (sum(ticks) - ticks[3] - ticks[4]) / os.sysconf("SC_CLK_TCK")

    def __enter__(self):
        self.busy, self.own, self.wall = self._busy_s(), sum(os.times()[:2]), time.perf_counter()
        return self

    def __exit__(self, *exc):
        busy = self._busy_s()
        wall = time.perf_counter() - self.wall
        own = sum(os.times()[:2]) - self.own
        self.fraction = None if busy is None or self.busy is None else \
            round(max(0.0, (busy - self.busy - own) / (wall * (os.cpu_count() or 1))), 3)


def load_env_fn(spec: str):
    module, _, attr = spec.partition(":")
    if not attr:
        raise SystemExit(f"--env-fn must be module:callable, got {spec!r}")
    return getattr(importlib.import_module(module), attr)


def bare_loop(D: int, A: int, cfg: DDPGHERConfig, n: int, cycle: int) -> float:
    """Updates/s of the same network updates on random tensors."""
    hidden = tuple(cfg.hidden_sizes)
    actor, critic = build_mlp(D, hidden, A, tanh=True), build_mlp(D + A, hidden, 1)
    actor_t, critic_t = copy.deepcopy(actor), copy.deepcopy(critic)
    for p in [*actor_t.parameters(), *critic_t.parameters()]:
        p.requires_grad_(False)
    a_opt = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr, fused=True)
    c_opt = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr, fused=True)
    a_params = list(actor.parameters())
    main, targ = a_params + list(critic.parameters()), list(actor_t.parameters()) + list(critic_t.parameters())
    B = cfg.batch_size
    x, x2 = torch.randn(B, D), torch.randn(B, D)
    xa = torch.cat([x, torch.rand(B, A) * 2 - 1], 1)
    r = -(torch.rand(B, 1) < 0.8).float()
    lo = -1.0 / (1.0 - cfg.gamma)

    def step():
        with torch.no_grad():
            y = (r + cfg.gamma * critic_t(torch.cat([x2, actor_t(x2)], 1))).clamp_(lo, 0.0)
        c_loss = (critic(xa) - y).pow(2).mean()
        c_opt.zero_grad(set_to_none=True)
        c_loss.backward()
        c_opt.step()
        pi = actor(x)
        a_loss = -critic(torch.cat([x, pi], 1)).mean() + cfg.action_l2 * pi.pow(2).mean()
        a_opt.zero_grad(set_to_none=True)
        a_loss.backward(inputs=a_params)
        a_opt.step()

    for _ in range(10):
        step()
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(n):
        step()
        if (i + 1) % cycle == 0:
            with torch.no_grad():
                torch._foreach_lerp_(targ, main, 1.0 - cfg.polyak)
    return n / (time.perf_counter() - t0), n / (time.process_time() - c0)


def trainer_updates(trainer: Trainer, n: int, cycle: int) -> float:
    trainer.update(10)
    t0, c0 = time.perf_counter(), time.process_time()
    done = 0
    while done < n:
        k = min(cycle, n - done)
        trainer.update(k)
        done += k
    return n / (time.perf_counter() - t0), n / (time.process_time() - c0)


def target_update_us(trainer: Trainer, n: int, repeats: int) -> dict:
    """Microseconds per polyak update: ``torch._foreach_lerp_`` against a loop of ``Tensor.lerp_`` (alternating)."""
    targ, main, w = trainer._targ_params, trainer._main_params, 1.0 - trainer.cfg.polyak

    def foreach():
        torch._foreach_lerp_(targ, main, w)

    def loop():
        for t, p in zip(targ, main):
            t.lerp_(p, w)

    times: dict[str, list[float]] = {"foreach_lerp": [], "tensor_lerp_loop": []}
    with torch.no_grad():
        for _ in range(repeats):
            for name, fn in (("foreach_lerp", foreach), ("tensor_lerp_loop", loop)):
                t0 = time.perf_counter()
                for _ in range(n):
                    fn()
                times[name].append((time.perf_counter() - t0) / n * 1e6)
    return {k: round(statistics.median(v), 2) for k, v in times.items()}


def fill_buffer(trainer: Trainer, episodes: int) -> None:
    while trainer.buffer.n_stored < episodes:
        seeds = [10_000 + trainer.buffer.n_stored + i for i in range(len(trainer.envs))]
        o, ag, g, a, _ = trainer._run_episodes(trainer.envs, seeds, explore=True)
        trainer._store(o, ag, g, a)


def raw_env_rate(env_fn, steps: int) -> float:
    env = env_fn()
    rng = np.random.default_rng(0)
    T = getattr(getattr(env, "spec", None), "max_episode_steps", None) or getattr(env.unwrapped, "episode_length", 50)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for i in range(steps):
        env.step(rng.uniform(env.action_space.low, env.action_space.high).astype(env.action_space.dtype))
        if (i + 1) % T == 0:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env-fn", default="toy_goal_env:make_point_reach", help="module:callable returning a goal env")
    ap.add_argument("--threads", default="1,2", help="comma-separated torch thread counts to measure")
    ap.add_argument("--updates", type=int, default=400, help="updates per timing repeat")
    ap.add_argument("--repeats", type=int, default=3, help="alternating bare/trainer repeats (median reported)")
    ap.add_argument("--train-steps", type=int, default=3000, help="env steps of Trainer.train to time")
    ap.add_argument("--hidden", default="256,256,256", help="hidden sizes")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--updates-per-step", type=float, default=0.4)
    args = ap.parse_args(argv)

    env_fn = load_env_fn(args.env_fn)
    hidden = tuple(int(h) for h in args.hidden.split(","))
    load_before = os.getloadavg()
    result: dict = {
        "env_fn": args.env_fn, "hidden_sizes": list(hidden), "batch_size": args.batch, "n_envs": args.n_envs,
        "updates_per_step": args.updates_per_step, "torch": torch.__version__, "cpus": os.cpu_count(),
        "python": platform.python_version(), "loadavg_before": [round(x, 2) for x in load_before],
        "raw_env_steps_per_s": round(raw_env_rate(env_fn, 2000), 1), "per_threads": {},
    }
    total_load = ForeignLoad().__enter__()
    for threads in (int(t) for t in args.threads.split(",")):
        load = ForeignLoad().__enter__()
        cfg = DDPGHERConfig(hidden_sizes=hidden, batch_size=args.batch, n_envs=args.n_envs, torch_threads=threads,
                            updates_per_step=args.updates_per_step, eval_every=0, checkpoint_every=0,
                            checkpoint_seconds=0, seed=0)
        with tempfile.TemporaryDirectory() as tmp:
            tr = Trainer(env_fn, cfg, pathlib.Path(tmp) / "u", {}, progress=False)
            cycle = max(1, int(round(args.updates_per_step * args.n_envs * tr.T)))
            fill_buffer(tr, 40)
            D, A = tr.obs_dim + tr.goal_dim, tr.act_dim
            bare, mine = [], []
            for _ in range(args.repeats):
                bare.append(bare_loop(D, A, cfg, args.updates, cycle))
                mine.append(trainer_updates(tr, args.updates, cycle))
            lerp = target_update_us(tr, 500, args.repeats)
            tr.close()
            print(f"threads={threads}: bare {bare}, trainer {mine} (wall/s, cpu/s)", file=sys.stderr)

            tr = Trainer(env_fn, cfg, pathlib.Path(tmp) / "r", {}, progress=False)
            t0 = time.perf_counter()
            for i in range(10):  # rollout-only rate (policy inference + env + storage)
                o, ag, g, a, _ = tr._run_episodes(tr.envs, [i * 100 + j for j in range(len(tr.envs))], explore=True)
                tr._store(o, ag, g, a)
            rollout_rate = 10 * len(tr.envs) * tr.T / (time.perf_counter() - t0)
            tr.close()

            tr = Trainer(env_fn, cfg, pathlib.Path(tmp) / "t", {}, progress=False)
            t0 = time.perf_counter()
            s = tr.train(args.train_steps)
            train_rate = s["env_steps"] / (time.perf_counter() - t0)  # includes the final eval + checkpoint
            tr.close()
        load.__exit__()
        b, m = statistics.median(x[0] for x in bare), statistics.median(x[0] for x in mine)
        bc, mc = statistics.median(x[1] for x in bare), statistics.median(x[1] for x in mine)
        result["per_threads"][str(threads)] = {
            "bare_updates_per_s": round(b, 1), "trainer_updates_per_s": round(m, 1), "ratio": round(m / b, 3),
            # Per second of this process's CPU time: robust to other processes time-slicing the cores
            # (for threads > 1 it also counts spin-waiting, so compare it within one thread count only).
            "bare_updates_per_cpu_s": round(bc, 1), "trainer_updates_per_cpu_s": round(mc, 1),
            "ratio_cpu": round(mc / bc, 3),
            "train_env_steps_per_s": round(train_rate, 1), "rollout_env_steps_per_s": round(rollout_rate, 1),
            "train_env_steps": s["env_steps"], "train_updates": s["updates"],
            "target_update_us": lerp,
            "other_processes_cpu_fraction": load.fraction,
        }
    best = max(result["per_threads"], key=lambda k: result["per_threads"][k]["train_env_steps_per_s"])
    result["fastest_threads"] = int(best)
    result.update({k: result["per_threads"][best][k] for k in
                   ("bare_updates_per_s", "trainer_updates_per_s", "ratio", "ratio_cpu", "train_env_steps_per_s")})
    total_load.__exit__()
    result["loadavg_after"] = [round(x, 2) for x in os.getloadavg()]
    result["other_processes_cpu_fraction"] = total_load.fraction
    if total_load.fraction is not None and total_load.fraction > 0.05:
        result["warning"] = "other processes used CPU during the benchmark; timings are skewed"
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
