"""Plans of nominal problems, kept on disk and keyed by the hash of the compiled PDDL.

A training plan is what a skill's initial set and its hash are read from; computing it again for every
`sicdsl eval`, `train` or spec test costs a Fast Downward run (about 0.3 s of driver and translator start-up)
for the same answer. The key covers everything the answer depends on: the domain and problem PDDL, the
search configuration and the installed Fast Downward's version, so a spec edit that changes the compiled
problem misses the cache and one that does not (a comment, a new test block) hits it.

The directory is `$SICDSL_CACHE_DIR`, else `$XDG_CACHE_HOME/sicdsl`, else `~/.cache/sicdsl`, under `plans/`.
An unreadable or corrupt entry is planned again and rewritten; a cache that cannot be written is skipped.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from pathlib import Path
from typing import Literal

from compilers.pddl import domain_pddl, problem_pddl
from sicdsl import ir
from sicdsl.fileio import atomic_write
from sicdsl.planning.fast_downward import CONFIGS, Action, plan_task

Mode = Literal["satisficing", "optimal"]


def cache_dir() -> Path:
    """Where plans are kept (see the module docstring)."""
    if os.environ.get("SICDSL_CACHE_DIR"):
        return Path(os.environ["SICDSL_CACHE_DIR"]) / "plans"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "sicdsl" / "plans"


@functools.lru_cache(maxsize=1)
def _planner_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("up-fast-downward")
    except metadata.PackageNotFoundError:
        return "unknown"


def plan_key(domain: ir.Domain, task_name: str, mode: Mode = "satisficing") -> str:
    """The hash of what a nominal plan depends on: the compiled PDDL, the search and the planner's version."""
    text = "\n".join([_planner_version(), CONFIGS[mode][0], CONFIGS[mode][1][-1], domain_pddl(domain),
                      problem_pddl(domain, domain.tasks[task_name])])
    return hashlib.sha256(text.encode()).hexdigest()[:32]


_MEMORY: dict[str, list[Action]] = {}


def cached_plan(domain: ir.Domain, task_name: str, mode: Mode = "satisficing") -> list[Action]:
    """The plan of `task_name` from its nominal initial state, planned once per compiled problem."""
    key = plan_key(domain, task_name, mode)
    if key in _MEMORY:
        return list(_MEMORY[key])
    path = cache_dir() / f"{key}.json"
    plan = _read(path)
    if plan is None:
        plan = plan_task(domain, task_name, mode=mode).plan
        text = json.dumps({"task": task_name, "mode": mode, "plan": [list(a) for a in plan]}).encode()
        try:
            atomic_write(path, lambda f: f.write(text))
        except OSError:
            pass  # a read-only or full cache directory costs a re-plan next time, nothing else
    _MEMORY[key] = plan
    return list(plan)


def _read(path: Path) -> list[Action] | None:
    try:
        plan = json.loads(path.read_text())["plan"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(plan, list) or not all(isinstance(a, list) and a and all(isinstance(x, str) for x in a) for a in plan):
        return None  # not what this module writes: plan again
    return [tuple(a) for a in plan]
