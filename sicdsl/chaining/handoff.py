"""Collecting hand-off states: run chained episodes and record where each skill is invoked.

Every invocation whose operator's preconditions hold under L in the observed state (and whose effects do
not all hold already) becomes a `HandoffState`; `sicdsl train --handoff POOL` then starts part of a skill's
training episodes from them. Episode seeds start at 100000 by default, away from the evaluation's (0..),
so a pool never holds the scenes Table III is measured on.
"""

from __future__ import annotations

from collections import Counter
from typing import Callable, Literal

from compilers.dmc.handoff import HandoffState, capture
from compilers.dmc.tasks import effect_literals
from sicdsl.chaining.executor import Executor
from sicdsl.checked import CheckedSpec
from sicdsl.language import formulas

DEFAULT_FIRST_SEED = 100_000


def collect_handoffs(checked: CheckedSpec, skills: dict, tasks: list[str], episodes: int, mode: Literal["open", "closed"] = "closed",
                     first_seed: int = DEFAULT_FIRST_SEED, operators: list[str] | None = None,
                     log: Callable[[str], None] | None = None, on_episode: Callable[[], None] | None = None,
                     **executor_kw) -> tuple[list[HandoffState], dict]:
    """(states, stats): the hand-off states of `episodes` chained episodes of each task; `on_episode` is called
    after each episode (a progress bar's update)."""
    d = checked.domain
    wanted = set(operators or d.operators)
    states: list[HandoffState] = []
    stats = {"episodes": {}, "success": {}, "recorded": Counter(), "skipped_preconditions": Counter(),
             "skipped_effects_hold": Counter()}
    for task in tasks:
        ex: Executor | None = None
        where = {"episode": 0}

        def hook(action: tuple[str, ...]) -> None:
            op = d.operators[action[0]]
            if op.name not in wanted:
                return
            rt = ex.rt
            state = rt.state()
            b = formulas.binding_of(op, action)
            if not formulas.applicable(op, b, state, rt.objs):
                stats["skipped_preconditions"][op.name] += 1
                return
            if not formulas.unmet(effect_literals(op, b), state):
                stats["skipped_effects_hold"][op.name] += 1
                return
            states.append(capture(rt, action, f"{task} episode seed {where['episode']}, {ex.env_steps} env steps in"))
            stats["recorded"][op.name] += 1

        ex = Executor(checked, task, skills, mode=mode, start_hook=hook, **executor_kw)
        wins = 0
        for k in range(episodes):
            where["episode"] = first_seed + k
            wins += ex.run(first_seed + k).success
            if on_episode is not None:
                on_episode()
        stats["episodes"][task] = episodes
        stats["success"][task] = wins / max(1, episodes)
        if log:
            log(f"{task}: {episodes} {mode}-loop episodes, {wins / max(1, episodes) * 100:.0f}% solved, "
                f"{len(states)} hand-off states so far")
    stats = {k: dict(v) if isinstance(v, Counter) else v for k, v in stats.items()}
    return states, stats


__all__ = ["collect_handoffs", "DEFAULT_FIRST_SEED"]
