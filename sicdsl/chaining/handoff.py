"""Collecting hand-off states: run chained episodes and record where each skill is invoked.

Every invocation whose operator's preconditions hold under L in the observed state (and whose effects do
not all hold already) becomes a `HandoffState`; `sicdsl train --handoff POOL` then starts part of a skill's
training episodes from them. Episode seeds start at 100000 by default, away from the evaluation's (0..),
so a pool never holds the scenes Table III is measured on.

The same episodes say how well the skills chain: each task's successes, and for every failed episode the
operators that failed it (`failed_by`). They are closed-loop episodes, and they also count the ones solved at
the first try, with every skill achieving its effects and no re-plan that a failure caused: the episodes an
open-loop chain of the same skills solves too (`first_try_failed_by` blames the others). The staged recipe
uses one of the two counts and its blame (`RecipeConfig.chain_measure`) to decide which skill trains on when
the chains fall short of their target although every skill meets its own.
"""

from __future__ import annotations

from collections import Counter
from typing import Callable, Literal

from compilers.dmc.handoff import HandoffState, capture
from compilers.dmc.tasks import effect_literals
from sicdsl.chaining.executor import EpisodeResult, Executor
from sicdsl.checked import CheckedSpec
from sicdsl.language import formulas

DEFAULT_FIRST_SEED = 100_000


def failed_by(result: EpisodeResult) -> list[str]:
    """The operators a failed episode is blamed on: those whose skill missed its effects in it; where none did
    (a cube fell, the goal did not last after settling), the operator of the last skill run, whose motion
    left the scene so. A successful episode, or one with no skill run (no plan), blames none."""
    if result.success or not result.outcomes:
        return []
    return _missed(result) or [result.outcomes[-1].action[0]]


def _missed(result: EpisodeResult) -> list[str]:
    """The operators whose skill missed its effects in the episode, sorted."""
    return sorted({o.action[0] for o in result.outcomes if not o.success})


FAILED_REPLANS = frozenset({"missed", "undone", "not held", "invalid"})
"""Re-plan kinds (`EpisodeResult.replans[i]["kind"]`) that a failure caused: a skill missed its effects, its
motion undid a goal, the goal did not last, or the rest of the plan no longer applies and the new plan is not
just the rest with steps left out (a skill's motion broke what the next one needs). The other kind, `dropped`,
is the monitor's bookkeeping: a skill did more than the plan expected (StackOn left the gripper far enough that
the planned Retreat is not needed), and an open-loop chain, running that step anyway, fares as well."""


def _failed_replans(result: EpisodeResult) -> list[dict]:
    return [r for r in result.replans if r.get("kind", "missed") in FAILED_REPLANS]  # no kind: recorded before


def solved_first_try(result: EpisodeResult) -> bool:
    """Whether the episode was solved with every skill achieving its effects when first asked and no re-plan
    that a failure caused (`FAILED_REPLANS`): what an open-loop chain of the same skills solves."""
    return result.success and all(o.success for o in result.outcomes) and not _failed_replans(result)


def first_try_failed_by(result: EpisodeResult) -> list[str]:
    """The operators an episode not solved at the first try is blamed on: those whose skill missed its effects
    in it (a miss the executor re-planned around too); where none did, the skill after which a failure first
    made the executor re-plan (its motion undid a goal, or the goal did not last), else `failed_by`'s last
    skill run."""
    if solved_first_try(result) or not result.outcomes:
        return []
    missed = _missed(result)
    if missed:
        return missed
    failed = _failed_replans(result)
    after = failed[0].get("after") if failed else None
    return [after[0]] if after else [result.outcomes[-1].action[0]]


def collect_handoffs(checked: CheckedSpec, skills: dict, tasks: list[str], episodes: int, mode: Literal["open", "closed"] = "closed",
                     first_seed: int = DEFAULT_FIRST_SEED, operators: list[str] | None = None,
                     log: Callable[[str], None] | None = None, on_episode: Callable[[], None] | None = None,
                     **executor_kw) -> tuple[list[HandoffState], dict]:
    """(states, stats): the hand-off states of `episodes` chained episodes of each task; `on_episode` is called
    after each episode (a progress bar's update). stats per task: `episodes`, `wins`, `success` and
    `failed_by` (failed episodes per operator blamed, `failed_by()`), `first_try_wins` and `first_try_failed_by`
    (episodes solved at the first try, `solved_first_try()`, and the others' blame: `first_try_failed_by()`)."""
    d = checked.domain
    wanted = set(operators or d.operators)
    states: list[HandoffState] = []
    stats = {"episodes": {}, "wins": {}, "success": {}, "failed_by": {}, "first_try_wins": {},
             "first_try_failed_by": {}, "recorded": Counter(),
             "skipped_preconditions": Counter(), "skipped_effects_hold": Counter()}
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
        wins, blamed, first_wins, first_blamed = 0, Counter(), 0, Counter()
        for k in range(episodes):
            where["episode"] = first_seed + k
            result = ex.run(first_seed + k)
            wins += result.success
            blamed.update(failed_by(result))
            first_wins += solved_first_try(result)
            first_blamed.update(first_try_failed_by(result))
            if on_episode is not None:
                on_episode()
        stats["episodes"][task] = episodes
        stats["wins"][task] = wins
        stats["failed_by"][task] = dict(sorted(blamed.items()))
        stats["success"][task] = wins / max(1, episodes)
        stats["first_try_wins"][task] = first_wins
        stats["first_try_failed_by"][task] = dict(sorted(first_blamed.items()))
        if log:
            log(f"{task}: {episodes} {mode}-loop episodes, {wins / max(1, episodes) * 100:.0f}% solved, "
                f"{first_wins / max(1, episodes) * 100:.0f}% at the first try, {len(states)} hand-off states so far")
    stats = {k: dict(v) if isinstance(v, Counter) else v for k, v in stats.items()}
    return states, stats


__all__ = ["collect_handoffs", "failed_by", "solved_first_try", "first_try_failed_by", "FAILED_REPLANS",
           "DEFAULT_FIRST_SEED"]
