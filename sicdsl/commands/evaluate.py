"""`sicdsl eval`: chain the skills on a task over many episodes and skill sets, and report."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Literal

from sicdsl.commands.common import at_least, load_checked, load_skill_sets, require_task, valid_seed
from sicdsl.errors import UserError


def eval_(spec: Path, /, task: str, skills: Path | None = None, episodes: int = 20, open_loop: bool = False,
          json_out: Path | None = None, seed: int = 0, max_replans: int | None = None, plot: bool = True,
          stop: Literal["goal", "effects"] = "goal", hold_steps: int | None = None, progress: bool = True,
          jobs: int = 1, allow_mismatch: bool = False, policy: Path | None = None) -> int:
    """Evaluate chained skills on a task: success (mean ± std over training seeds), progressive completion, failures.

    Args:
        spec: The .sic file.
        task: The task to evaluate.
        skills: A skill set, or a directory of seed<N>/ skill sets (default: the shipped skills of the spec).
        episodes: Episodes per skill set.
        open_loop: Follow the first plan without re-planning (the paper's SIC).
        json_out: Write everything as JSON to this file (a Fig. 5-style plot is written beside it).
        seed: First episode seed; episode k uses seed + k.
        max_replans: Re-plans allowed per episode in closed loop (default: 3 per body of the task).
        plot: Write the progressive-completion plot next to the JSON.
        stop: When a skill stops early: `goal` once it reaches the goal it was asked for (never looser than its effects), `effects` as soon as its effect fluents hold.
        hold_steps: Steps a skill keeps control with its effects holding before the executor holds still (default: the spec's settle_steps; 1 hands over at once).
        progress: Show a progress bar over the episodes (only on a terminal).
        jobs: Worker processes the episodes are spread over (one core each); the results are those of the sequential run.
        allow_mismatch: Use --skills whose skill hash is not this spec's operator's (a warning names the difference).
        policy: Evaluate a monolithic baseline (`sicdsl train --method lr|cb|bp`) instead of chained skills: its run
            folder, or a folder of seed<N>/ runs; the same episode seeds as the skills get.
    """
    from tqdm import tqdm

    from sicdsl.chaining.executor import Executor, hold_window, summarize
    from sicdsl.chaining.report import aggregate, plot_progressive, seed_line, summary_table

    at_least("--episodes", episodes, 1)
    valid_seed("--seed", seed)
    at_least("--hold-steps", hold_steps, 1)
    at_least("--max-replans", max_replans, 0)
    at_least("--jobs", jobs, 1)
    checked = load_checked(spec)
    require_task(checked, task)
    if policy is not None:
        if skills is not None:
            raise UserError("give --skills (chained skills) or --policy (a monolithic baseline), not both")
        return _eval_baseline(checked, policy, task, episodes, seed, json_out)
    executor_kw = {"mode": "open" if open_loop else "closed", "max_replans": max_replans, "stop": stop,
                   "hold_steps": hold_steps}
    pool = None
    if jobs > 1:
        from sicdsl.chaining.parallel import run_episodes, start_workers, stop_workers

        pool = start_workers(spec, task, executor_kw, jobs)  # they start up while the skills are checked here
    try:
        skill_sets = load_skill_sets(spec, checked, skills, every_seed=True, with_paths=True, allow_mismatch=allow_mismatch)
    except BaseException:
        if pool is not None:
            stop_workers(pool)
        raise
    bar = tqdm(total=len(skill_sets) * episodes, desc=f"eval {task}", unit="episode", file=sys.stderr,
               disable=not (progress and sys.stderr.isatty()), leave=False)
    seeds = [seed + k for k in range(episodes)]
    hold = hold_window(checked, hold_steps)
    results: dict[str, list] = {}
    if pool is not None:
        sets = {d.name: paths for d, (paths, _) in skill_sets.items()}
        results = run_episodes(pool, sets, seeds, jobs, on_episodes=lambda _, n: bar.update(n))
        bar.clear()
        for name, rs in results.items():
            print(seed_line(name, summarize(rs)))
    else:
        ex = None
        for d, (_, policies) in skill_sets.items():
            if ex is None:
                ex = Executor(checked, task, policies, **executor_kw)
            ex.use_skills(policies)
            results[d.name] = []
            for s in seeds:
                results[d.name].append(ex.run(s))
                bar.update(1)
            bar.clear()
            print(seed_line(d.name, summarize(results[d.name])))
    bar.close()
    source = str(skills) if skills is not None else "shipped"
    result = aggregate(task, str(spec), source, "open-loop" if open_loop else "closed-loop", stop, hold, episodes, results)
    print(summary_table(result))
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(result, indent=1))
        print(json_out)
        if plot:
            print(plot_progressive(result, json_out.with_suffix(".png")))
    return 0


def _eval_baseline(checked, policy: Path, task: str, episodes: int, seed: int, json_out: Path | None) -> int:
    """Success of a monolithic baseline (each seed<N>/ run of `policy`, or `policy` itself) on `task`."""
    import statistics

    from sicdsl.learning.baselines import NAMES, evaluate_baseline, load_baseline, refuse_unfit
    from sicdsl.runtime.monolithic import monolithic_episode_steps

    if not policy.is_dir():
        raise UserError(f"--policy {policy} is not a directory; give a baseline's run folder (sicdsl train --method ...)")
    runs = sorted((p for p in policy.iterdir() if p.is_dir() and (p / "policy.pt").exists() and p.name.startswith("seed")),
                  key=lambda p: (len(p.name), p.name)) or [policy]
    rates, per_run = [], {}
    bases = [load_baseline(run, checked) for run in runs]
    for base in bases:  # every run fits the task, before any evaluates
        refuse_unfit(checked, base, task)
    for run, base in zip(runs, bases):
        wins = evaluate_baseline(checked, base, task, episodes, seed=seed)
        rates.append(sum(wins) / len(wins))
        per_run[run.name] = {"method": base.method, "trained_on": base.task, "success": rates[-1],
                             "episodes": [bool(w) for w in wins]}
        print(f"{run.name}: {NAMES[base.method]} (trained on {base.task}): {sum(wins)}/{len(wins)} = "
              f"{100 * rates[-1]:.0f}%")
    steps = monolithic_episode_steps(checked, task)
    spread = f" ± {100 * statistics.pstdev(rates):.1f}" if len(rates) > 1 else ""
    print(f"{task}: {100 * statistics.mean(rates):.1f}%{spread} over {len(rates)} run(s), {episodes} episodes each "
          f"(seeds {seed}..{seed + episodes - 1}), episodes of {steps} steps")
    if json_out is not None:
        json_out.write_text(json.dumps({"task": task, "episodes": episodes, "first_seed": seed, "episode_steps": steps,
                                        "mean": statistics.mean(rates), "runs": per_run}, indent=1))
    return 0
