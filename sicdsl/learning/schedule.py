"""The staged recipe's settings: how long a skill trains, when it stops, and where its starts come from.

`sicdsl train SPEC` (without `--steps`) trains every operator's skill in rounds (`sicdsl/chaining/recipe.py`);
this dataclass is the one place its defaults live. An operator's `config { }` block in the spec may set the
per-skill fields (`target`, `budget`, `round_steps`, `check_every`, `stall_steps`, `handoff_fraction`) beside
the trainer's (`DDPGHERConfig`); the command line sets them for every skill (`--target`, `--budget`, ...).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

#: Named trainer settings for `sicdsl train --algorithm NAME`: `key=value` overrides of `DDPGHERConfig` that
#: come before `--config` (so `--config` still overrides them). `default` is the trainer's own defaults;
#: `paper` is OpenAI baselines' DDPG+HER for Fetch, as the paper trained and the shipped skills were trained.
ALGORITHMS: dict[str, tuple[str, ...]] = {
    "default": (),
    "paper": ("hidden_sizes=256,256,256",),
}


@dataclass
class RecipeConfig:
    """Settings of the staged recipe (defaults chosen so that the blocks specs' sets train on one core)."""

    target: float = 0.95
    """Success a skill must reach, both from fresh L⁻¹ samples and from held-back hand-off states."""
    budget: int = 800_000
    """Most env steps one skill trains in all rounds together; a skill that misses the target within it is
    shipped with its measured success, named in the summary, and the command exits non-zero."""
    round_steps: int = 300_000
    """Most env steps a skill trains within one round before the hand-offs are recorded again."""
    check_every: int = 10_000
    """Env steps between two success checks of a training skill (a check that is clearly under the target
    stops after 20 episodes)."""
    stall_steps: int = 60_000
    """A skill whose checked success has not risen by `stall_gain` within this many env steps of a round ends
    the round early: its starts teach it nothing yet, and the next round's hand-off states may."""
    stall_gain: float = 0.05
    """The rise in checked success that counts as progress for `stall_steps`."""
    curriculum_after: int = 20_000
    """A skill still at 0 % from its samples (a quick check of 20 episodes) after this many env steps of round 0
    switches on the reverse start curriculum (`DDPGHERConfig.start_curriculum`: part of its episodes start a few
    random steps from a state where its operator has just succeeded, moved further as it succeeds from them) and
    trains on in the same round; 0 never switches it on. A skill that learns at all from its samples keeps them:
    for one whose goal survives random steps (a cube placed and released) such starts would teach little."""
    handoff_fraction: float = 0.5
    """Fraction of a skill's episodes that start from the round's hand-off states (the rest from L⁻¹)."""
    handoff_episodes: int = 100
    """Chained closed-loop episodes per training task that record a round's hand-off states for training."""
    heldback_episodes: int = 50
    """Further chained episodes per training task whose hand-off states are held back, for measuring only."""
    max_heldback_episodes: int = 200
    """Most held-back episodes per training task: an operator with fewer held-back states than its measurement
    needs gets more episodes recorded, up to this many."""
    half_width: float = 0.05
    """Precision of every success measurement: episodes run until the Wilson 95 % interval is at most ± this, and
    at most ± the failure rate its target allows (`precision`): a target of 99 % is measured to ±1 point."""
    chain_target: float = 0.99
    """Success the chains of every training task must reach (as `chain_measure` counts it, over the closed-loop
    episodes that record a round's hand-offs and the held-back ones). Skills at their own target can still chain
    worse: their failures compound along a plan, and a longer task than the training one compounds them more (the best spec's set at
    96 % on its two-cube training task chained 84-86 % on the four-cube tasks; at 100 %, 92-98 %). When a task's chains fall short, each skill blamed for a large share of its failed
    episodes (at least half as many as the most blamed one: `sicdsl.chaining.handoff.failed_by`, or
    `first_try_failed_by` under the first-try measure) has its
    target raised so as to halve its measured failure rate, up to `max_target`, and trains on in the next
    round. Once they meet it, they judge the hand-offs (`sicdsl/chaining/recipe.py`). A set whose chains end
    under this target exits non-zero, like a skill that misses its target. 0 judges the skills alone."""
    chain_measure: str = "solved"
    """What counts as a chained episode solved for `chain_target`: `solved`, solved at all, re-planning included,
    or `first_try`, solved with every skill achieving its effects when first asked and no re-plan that a failure
    caused (`sicdsl.chaining.handoff.solved_first_try`: what an open-loop chain of the same skills solves; a failed
    invocation is blamed on its skill even where re-planning recovered the episode). Re-planning hides a skill
    that fails in chains, and a longer task meets its failures more often; but the first try is not the default:
    raising the blamed skill's target has not lifted it to 99 % (the best spec's three seeds ended at 84-92 % at
    the first try after one to four more rounds, BENCHMARKS), so a run under it trains longer and ends short of
    its chain target. Both counts are recorded and printed whichever decides."""
    max_target: float = 0.99
    """The highest target the chains' rule raises a skill's to."""
    max_rounds: int = 6
    """Most rounds (round 0 from L⁻¹ samples, then rounds with hand-off states)."""
    max_measure_episodes: int = 600
    """Most episodes of one measurement (enough for ±5 points at any success rate, ±1 at 99 % and over)."""

    def __post_init__(self) -> None:
        if self.chain_measure not in CHAIN_MEASURES:
            raise ValueError(f"chain_measure must be one of {', '.join(CHAIN_MEASURES)}, not `{self.chain_measure}`")

    def precision(self, target: float) -> float:
        """The half-width a measurement against `target` runs to: `half_width`, and at most 1 − `target` (not
        under `MIN_HALF_WIDTH`). At ±5 points a target of 99 % is met by 35 of 35 episodes, which a skill failing
        3 % of its episodes passes a third of the time; at ±1 it takes about 200 of 200, and a skill at 97 %
        falls under the target's interval within about 100 episodes. One between 97.5 and 99 % is measured to
        `max_measure_episodes` (600 episodes, some 30 s of a 50-step skill), quick checks included: the price
        of a raised target. Held-back hand-off states are recorded for the precision of each operator's target
        (up to `max_heldback_episodes`); each runs once, so a smaller pool stops the measurement short of it."""
        return min(self.half_width, max(round(1.0 - target, 10), MIN_HALF_WIDTH))


MIN_HALF_WIDTH = 0.01
"""The finest precision a target asks for (`RecipeConfig.precision`): ±1 point, some 200-450 episodes."""

CHAIN_MEASURES = ("first_try", "solved")
"""The values of `RecipeConfig.chain_measure`."""


PER_SKILL = ("target", "budget", "round_steps", "check_every", "stall_steps", "stall_gain", "curriculum_after",
             "handoff_fraction")
"""The fields an operator's `config { }` block may set for its own skill."""

RECIPE_FIELDS = frozenset(f.name for f in fields(RecipeConfig))

__all__ = ["RecipeConfig", "PER_SKILL", "RECIPE_FIELDS", "CHAIN_MEASURES", "MIN_HALF_WIDTH"]
