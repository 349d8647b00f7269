"""Benchmark: check+compile blocks.sic in-process, and plan towers of N cubes with Fast Downward.

    .venv/bin/python bench/compile_plan.py [--reps 50] [--plan-reps 3] [--sizes 2,3,5,10,20]

Prints one JSON object:
  check_compile_ms: parse + resolve + check + domain/problem PDDL of specs/blocks.sic
      cold   the first call in a fresh process (imports done; Lark loads its cached tables here)
      median / min / max of --reps warm calls; cpu_median the median CPU time
      (time.process_time), which another process on the machine disturbs less
  import_ms: importing the language layer and the PDDL compiler (not part of the above)
  towers: for each N, a spec that imports blocks.sic and adds task TowerN (N cubes stacked,
      goal_on facts), written to a temp dir beside a copy of blocks.sic; plan_ms is the
      median wall time of --plan-reps satisficing plan_task calls (PDDL + Fast Downward
      translate + search), cpu_ms the median CPU time of this process and the planner
      processes together, with the plan length.
Targets: check+compile < 50 ms in-process; a 20-cube tower planned in < 2 s.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = ROOT / "specs" / "blocks.sic"


def tower_spec(n: int) -> str:
    """A task TowerN: n cubes on the table, their goals stacked on the first one's."""
    cubes = [f"c{i}" for i in range(n)]
    side = 15 + 4 * n  # room for n cubes 8 cm apart
    lines = [
        'import "blocks.sic"', "", f"task Tower{n} {{", "  objects {", "    grip: gripper", f"    {', '.join(cubes)}: cube", "  }",
        "  init {",
        f"    place {', '.join(cubes)} on table within (0 +- {side} cm, 0 +- {side} cm) separation 8 cm",
        "    place grip within (0 +- 10 cm, 0 +- 10 cm, 25 cm +- 5 cm) clearance 15 cm", "  }",
        "  layout {", f"    {cubes[0]} on table within (0 +- 15 cm, 0 +- 15 cm)",
        *[f"    {cubes[i]} = {cubes[i - 1]} + (0, 0, 5 cm)" for i in range(1, n)],
        "  }",
        "  facts { " + ", ".join(f"goal_on({cubes[i]}, {cubes[i - 1]})" for i in range(1, n)) + " }",
        "  goal: " + ", ".join(f"in_goal({c})" for c in cubes),
        "}",
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=50, help="warm check+compile repetitions")
    ap.add_argument("--plan-reps", type=int, default=3, help="planner calls per tower size")
    ap.add_argument("--sizes", default="2,3,5,10,20", help="tower sizes, comma separated")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))

    t0 = time.perf_counter()
    from compilers.pddl import domain_pddl, problem_pddl
    from sicdsl.language.checker import check_spec
    from sicdsl.planning import plan_task
    import_ms = (time.perf_counter() - t0) * 1e3

    def check_compile() -> int:
        d = check_spec(BLOCKS).domain
        return len(domain_pddl(d)) + sum(len(problem_pddl(d, t)) for t in d.tasks.values())

    t = time.perf_counter()
    check_compile()
    cold = (time.perf_counter() - t) * 1e3
    warm, warm_cpu = [], []
    for _ in range(args.reps):
        t, c = time.perf_counter(), time.process_time()
        check_compile()
        warm.append((time.perf_counter() - t) * 1e3)
        warm_cpu.append((time.process_time() - c) * 1e3)

    def cpu_all() -> float:  # this process and its finished children (the planner)
        me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime

    towers = {}
    with tempfile.TemporaryDirectory(prefix="sicdsl-bench-") as tmp:
        shutil.copy(BLOCKS, Path(tmp, "blocks.sic"))
        for n in [int(x) for x in args.sizes.split(",")]:
            spec = Path(tmp, f"tower{n}.sic")
            spec.write_text(tower_spec(n))
            domain = check_spec(spec).domain
            times, cpus, length = [], [], None
            for _ in range(args.plan_reps):
                t, c = time.perf_counter(), cpu_all()
                r = plan_task(domain, f"Tower{n}", mode="satisficing")
                times.append((time.perf_counter() - t) * 1e3)
                cpus.append((cpu_all() - c) * 1e3)
                length = len(r.plan)
            assert length == 3 * n, (n, length)
            towers[str(n)] = {"plan_ms": round(statistics.median(times), 1), "min_ms": round(min(times), 1),
                              "cpu_ms": round(statistics.median(cpus), 1), "plan_length": length, "planner": r.planner}

    print(json.dumps({
        "spec": str(BLOCKS.relative_to(ROOT)),
        "import_ms": round(import_ms, 1),
        "check_compile_ms": {"cold": round(cold, 2), "median": round(statistics.median(warm), 2),
                             "min": round(min(warm), 2), "max": round(max(warm), 2),
                             "cpu_median": round(statistics.median(warm_cpu), 2), "reps": args.reps},
        "towers": towers,
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "load_avg_1m": round(os.getloadavg()[0], 2),
    }, indent=2))


if __name__ == "__main__":
    main()
