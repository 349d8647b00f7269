"""Planning with Fast Downward, the binary shipped in the `up-fast-downward` wheel.

The driver is called directly on the PDDL that compilers/pddl writes (no
network, no build). `mode="satisficing"` runs LAMA's first iteration (see LAMA_FIRST);
`mode="optimal"` runs A* with the blind heuristic, which is admissible and,
unlike LM-cut, accepts the axioms the translator makes of quantified
preconditions.
"""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from compilers.pddl import domain_pddl, problem_pddl
from sicdsl import ir
from sicdsl.errors import SicError
from sicdsl.language.formulas import Fact, literal_str

Action = tuple[str, ...]


class PlanningError(SicError):
    """The planner found no plan, or could not run."""


@dataclass
class PlanResult:
    task: str
    plan: list[Action]
    planner: str
    seconds: float

    def to_json(self) -> dict:
        return {"task": self.task, "plan": [list(a) for a in self.plan], "planner": self.planner, "seconds": round(self.seconds, 4)}


# LAMA's first iteration (the driver's `lama-first` alias) with one change: the
# heuristics over-approximate negated derived variables (`axioms=approximate_negative`).
# The translator turns a quantified precondition such as
# `forall c: cube. (close_to(g, c) -> in_goal(c))` into axioms, and the default
# (`approximate_negative_cycles`) negates them exactly, which multiplies out into
# 2^n rules for n cubes: a 20-cube tower never got past the heuristic's setup.
LAMA_FIRST = (
    "let(hlm, eval_modify_costs(landmark_sum(lm_factory=lm_reasonable_orders_hps(lm_rhw()),pref=false,"
    "axioms=approximate_negative),cost_type=one),"
    "let(hff, eval_modify_costs(ff(axioms=approximate_negative),cost_type=one),"
    "lazy_greedy([hff,hlm],preferred=[hff,hlm],cost_type=one,reopen_closed=false)))"
)
CONFIGS = {
    "satisficing": ("fast-downward lama-first", ["--search", LAMA_FIRST]),
    "optimal": ("fast-downward astar(blind())", ["--search", "astar(blind())"]),
}


def driver() -> Path:
    # find_spec locates the package without importing it: importing up_fast_downward
    # imports unified_planning, which takes about 2 s
    spec = importlib.util.find_spec("up_fast_downward")
    if spec is None or not spec.submodule_search_locations:
        raise PlanningError("Fast Downward is not installed (pip install up-fast-downward)")
    return Path(list(spec.submodule_search_locations)[0], "downward", "fast-downward.py")


def run_fast_downward(domain_text: str, problem_text: str, mode: Literal["satisficing", "optimal"] = "satisficing",
                      timeout: float = 60.0) -> tuple[list[tuple[str, ...]] | None, str]:
    """Plan; returns (lower-cased actions or None if unsolvable, planner log)."""
    _, args = CONFIGS[mode]
    with tempfile.TemporaryDirectory(prefix="sicdsl-fd-") as tmp:
        d, p, plan = Path(tmp, "domain.pddl"), Path(tmp, "problem.pddl"), Path(tmp, "plan")
        d.write_text(domain_text)
        p.write_text(problem_text)
        cmd = [sys.executable, str(driver()), "--plan-file", str(plan), "--log-level", "warning"]
        # the driver takes an alias before the files and search options after them
        cmd += args + [str(d), str(p)] if args[0] == "--alias" else [str(d), str(p)] + args
        try:
            proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise PlanningError(f"Fast Downward found no plan within {timeout:g} s") from None
        log = proc.stdout + proc.stderr
        if plan.exists():
            actions = []
            for line in plan.read_text().splitlines():
                line = line.strip()
                if line.startswith("(") and line.endswith(")"):
                    actions.append(tuple(line[1:-1].split()))
            return actions, log
        # exit codes 11/12: the task is (provably) unsolvable / search ended without a plan
        if proc.returncode in (11, 12):
            return None, log
        raise PlanningError(f"Fast Downward failed (exit {proc.returncode}): {_last_error(log)}")


def _last_error(log: str) -> str:
    lines = [ln for ln in log.splitlines() if ln.strip()]
    errs = [ln for ln in lines if re.search(r"error|Error|failed", ln)]
    return (errs or lines or ["no output"])[-1]


def plan_task(domain: ir.Domain, task_name: str, init: set[Fact] | None = None,
              mode: Literal["satisficing", "optimal"] = "satisficing", timeout: float = 60.0) -> PlanResult:
    """Plan `task_name` from its nominal initial state, or from `init` (e.g. L(s) of a physical state)."""
    task = domain.tasks[task_name]
    t0 = time.perf_counter()
    actions, _ = run_fast_downward(domain_pddl(domain), problem_pddl(domain, task, init), mode, timeout)
    seconds = time.perf_counter() - t0
    if actions is None:
        from sicdsl.language.nominal import nominal_facts

        state = (set(init) | {(a.pred, tuple(a.args)) for a in task.facts}) if init is not None else nominal_facts(domain, task)
        unmet = [f for f in _goal_literals(task) if (f[1] in state) != f[0]]
        what = ", ".join(literal_str((p, a, pos)) for pos, (p, a) in unmet) or "the goal as a whole"
        raise PlanningError(f"task `{task_name}` has no plan: no sequence of operators reaches {what} from its initial state")
    names = {op.name.lower(): op.name for op in domain.operators.values()}
    objs = {o.name.lower(): o.name for o in task.objects}
    plan = [(names.get(a[0], a[0]),) + tuple(objs.get(x, x) for x in a[1:]) for a in actions]
    return PlanResult(task=task_name, plan=plan, planner=CONFIGS[mode][0], seconds=seconds)


def _goal_literals(task: ir.Task):
    for f in task.goal:
        if isinstance(f, ir.Atom):
            yield True, (f.pred, tuple(f.args))
        elif isinstance(f, ir.FNot) and isinstance(f.operand, ir.Atom):
            yield False, (f.operand.pred, tuple(f.operand.args))
