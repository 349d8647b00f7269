"""Measuring a skill's success rate to a stated precision: Wilson 95 % intervals, episodes run until the
interval is narrow enough.

A skill is measured on two kinds of starts: fresh L⁻¹ samples of its initial set (episode seeds reserved for
measuring), and hand-off states held back from training (each state run once: the
simulation and the deterministic policy repeat an episode exactly, so running a state twice adds no
information). Episodes run one at a time until the Wilson interval's half-width is at most `half_width`, or
(with `target` and `give_up`) until its upper bound lies below the target, or the starts run out.

Stopping when the interval is narrow enough depends on the outcomes seen, which biases the estimate a little
(by well under the half-width at the sizes used here); the recorded interval is the plain Wilson interval of
the episodes run.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Callable, Iterable

MEASURE_FIRST_SEED = 900_000
"""L⁻¹ episodes for measuring use seeds from here on: away from the evaluation's (0..) and hand-off recording's
(100000..) episode seeds; training resets with 32-bit hashes, which meet this range about once in four million
episodes."""


def wilson(successes: int, n: int) -> tuple[float, float]:
    """The Wilson score interval (low, high) of `successes` out of `n` at 95 % (scipy's); (0, 1) for n = 0."""
    if n <= 0:
        return 0.0, 1.0
    from scipy.stats import binomtest

    ci = binomtest(int(successes), int(n)).proportion_ci(confidence_level=0.95, method="wilson")
    return max(0.0, float(ci.low)), min(1.0, float(ci.high))


def episodes_needed(p: float, half_width: float) -> int:
    """The fewest episodes whose Wilson interval at success rate `p` is at most ±`half_width`."""
    n = 1
    while True:
        lo, hi = wilson(round(p * n), n)
        if (hi - lo) / 2 <= half_width:
            return n
        n = n + 1 if n < 64 else int(n * 1.05) + 1


@dataclass
class Measurement:
    """Successes out of episodes on one kind of start, with its Wilson 95 % interval."""

    successes: int
    episodes: int
    starts: str
    """'samples' (L⁻¹ samples of the initial set) or 'handoffs' (held-back hand-off states)."""
    stopped: str = ""
    """Why measuring stopped: 'precise' (the interval is narrow enough), 'below' (its upper bound is under the
    target), 'exhausted' (no more starts), 'max' (the episode cap)."""

    @property
    def rate(self) -> float:
        return self.successes / self.episodes if self.episodes else 0.0

    @property
    def interval(self) -> tuple[float, float]:
        return wilson(self.successes, self.episodes)

    @property
    def half_width(self) -> float:
        lo, hi = self.interval
        return (hi - lo) / 2

    def meets(self, target: float) -> bool:
        """The rate is at least `target`: the stop rule judges the estimate, measured to its precision."""
        return self.episodes > 0 and self.rate >= target - 1e-12

    def to_json(self) -> dict:
        lo, hi = self.interval
        return {**asdict(self), "rate": round(self.rate, 4), "low": round(lo, 4), "high": round(hi, 4)}

    @classmethod
    def from_json(cls, d: dict) -> "Measurement":
        return cls(int(d["successes"]), int(d["episodes"]), str(d["starts"]), str(d.get("stopped", "")))

    def __str__(self) -> str:
        if not self.episodes:
            return "-"
        return f"{self.rate * 100:.0f}% ±{self.half_width * 100:.0f} (n={self.episodes})"


def run_episode(env, policy, reset_kwargs: dict) -> bool:
    """One deterministic episode of `policy` in skill env `env`; success at its final step."""
    obs, _ = env.reset(**reset_kwargs)
    info: dict[str, Any] = {}
    for _ in range(env.episode_length):
        obs, _, _, _, info = env.step(policy.act(obs))
    return bool(info.get("is_success", False))


def measure(run: Callable[[dict], bool], starts: Iterable[dict], kind: str, half_width: float = 0.05,
            target: float | None = None, give_up: bool = False, max_episodes: int = 1000,
            min_episodes: int = 20) -> Measurement:
    """Run `run(reset_kwargs)` over `starts` until the Wilson interval is at most ±`half_width` (after at least
    `min_episodes`), or, with `give_up`, until its upper bound is under `target`."""
    k = n = 0
    stopped = "exhausted"
    for kwargs in starts:
        k += bool(run(kwargs))
        n += 1
        if n >= min_episodes:
            lo, hi = wilson(k, n)
            if (hi - lo) / 2 <= half_width:
                stopped = "precise"
                break
            if give_up and target is not None and hi < target:
                stopped = "below"
                break
        if n >= max_episodes:
            stopped = "max"
            break
    return Measurement(k, n, kind, stopped)


def sample_starts(first_seed: int = MEASURE_FIRST_SEED) -> Iterable[dict]:
    """Reset arguments of fresh L⁻¹ episodes: one measuring seed each."""
    seed = first_seed
    while True:
        yield {"seed": seed}
        seed += 1


def handoff_starts(n_states: int, first_seed: int = MEASURE_FIRST_SEED) -> Iterable[dict]:
    """Reset arguments that start from each of `n_states` held-back hand-off states once."""
    for i in range(n_states):
        yield {"seed": first_seed + i, "options": {"handoff": i}}


def measure_skill(checked, op_name: str, policy, handoff: list | None = None, half_width: float = 0.05,
                  target: float | None = None, give_up: bool = False, max_episodes: int = 1000,
                  env_cache: dict | None = None) -> Measurement:
    """A skill's success from L⁻¹ samples (no `handoff`) or from each of the held-back `handoff` states once.

    `env_cache` keeps the compiled scenes between measurements of one operator and pool (the very list: the
    cache holds it, so that its id is never another list's)."""
    from sicdsl.runtime.env import make_env

    key = (op_name, id(handoff) if handoff else None)
    cached = (env_cache or {}).get(key)
    env = cached[0] if cached is not None and cached[1] is (handoff or None) else None
    if env is None:
        env = make_env(checked.path, skill=op_name, seed=MEASURE_FIRST_SEED, fluents_in_info=False, checked=checked,
                       handoff=handoff, handoff_fraction=1.0 if handoff else 0.0)
        if env_cache is not None:
            env_cache[key] = (env, handoff or None)
    if handoff:
        n = len(env.task.handoff)
        return measure(lambda kw: run_episode(env, policy, kw), handoff_starts(n), "handoffs", half_width, target,
                       give_up, max_episodes)
    return measure(lambda kw: run_episode(env, policy, kw), sample_starts(), "samples", half_width, target, give_up,
                   max_episodes)


__all__ = ["wilson", "episodes_needed", "Measurement", "measure", "measure_skill", "run_episode", "sample_starts",
           "handoff_starts", "MEASURE_FIRST_SEED"]

