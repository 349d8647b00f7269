"""Planning: Fast Downward on the compiled PDDL, and the states along training plans.

`fast_downward` runs the planner; `cache` keeps the plans of nominal problems on disk, keyed by the hash of
the compiled PDDL, so that a check that needs a training plan (a skill hash) does not run the planner twice;
`starts` reads a skill's initial set off its training tasks' plans.
"""

from sicdsl.planning.cache import cached_plan
from sicdsl.planning.fast_downward import (
                                           CONFIGS,
                                           LAMA_FIRST,
                                           Action,
                                           PlanningError,
                                           PlanResult,
                                           driver,
                                           plan_task,
                                           run_fast_downward,
)
from sicdsl.planning.starts import NoStartsError, SkillStart, skill_starts, unfilled_context_slots

__all__ = ["Action", "CONFIGS", "LAMA_FIRST", "NoStartsError", "PlanResult", "PlanningError", "SkillStart", "cached_plan",
           "driver", "plan_task", "run_fast_downward", "skill_starts", "unfilled_context_slots"]
