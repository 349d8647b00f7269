"""Evaluation results over skill sets: aggregation, the summary table, the progressive-completion plot."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from sicdsl.chaining.executor import EpisodeResult, summarize
from sicdsl.language.formulas import action_str


def aggregate(task: str, spec: str, skills: str, mode: str, stop: str, hold_steps: int, episodes: int,
              per_seed_results: dict[str, list[EpisodeResult]]) -> dict:
    """One evaluation: per skill set its summary and episodes, and the mean ± std over skill sets."""
    per_seed = {name: {"summary": summarize(results), "episodes": [r.to_json() for r in results]}
                for name, results in per_seed_results.items()}
    rates = np.array([v["summary"]["success_rate"] for v in per_seed.values()])
    prog = [v["summary"]["progressive_completion"] for v in per_seed.values()]
    longest = max(len(p) for p in prog)
    prog_m = np.array([list(p) + [np.nan] * (longest - len(p)) for p in prog], dtype=float)
    return {
        "task": task, "spec": spec, "skills": skills, "mode": mode, "stop": stop, "hold_steps": hold_steps,
        "episodes_per_seed": episodes, "seeds": list(per_seed), "success_mean": float(rates.mean()),
        "success_std": float(rates.std()), "progressive_completion_mean": np.nanmean(prog_m, axis=0).tolist(),
        "progressive_completion_std": np.nanstd(prog_m, axis=0).tolist(), "per_seed": per_seed,
    }


def seed_line(name: str, summary: dict) -> str:
    """One skill set's result in a line: success, re-plans, and what failed, by skill."""
    n = summary["episodes"]
    replans = summary["replans_per_episode"]
    failed = ", ".join(f"{k} {v}" for k, v in sorted(summary["failure_census"].items())) or "none"
    return (f"{name}: success {summary['success_rate'] * 100:.1f}% over {n} episode{'s' * (n != 1)}, "
            f"{replans:.2f} re-plans per episode, failures: {failed}")


def failed_skills(result: dict) -> Counter:
    """How often each skill failed, over every skill set of an evaluation."""
    out: Counter = Counter()
    for v in result["per_seed"].values():
        out.update(v["summary"]["failed_skills"])
    return out


def summary_table(result: dict) -> str:
    """The table printed at the end of `sicdsl eval`: task, mode, success mean ± std, re-plans, failures by skill."""
    replans = np.mean([v["summary"]["replans_per_episode"] for v in result["per_seed"].values()])
    by_skill = ", ".join(f"{k} {v}" for k, v in sorted(failed_skills(result).items())) or "none"
    rows = [("task", "mode", "success", "sets x episodes", "re-plans/episode", "failed skills"),
            (result["task"], result["mode"], f"{result['success_mean'] * 100:.1f} ± {result['success_std'] * 100:.1f}%",
             f"{len(result['per_seed'])} x {result['episodes_per_seed']}", f"{replans:.2f}", by_skill)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)


def plot_progressive(result: dict, path: Path) -> Path:
    """Fig. 5 of the paper: the fraction of episodes that completed each step of the first plan."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = next(iter(result["per_seed"].values()))["episodes"][0]["plan"]
    labels = [action_str([a[0], *(a[2:] if len(a) > 2 else a[1:])]) for a in first]
    m = np.array(result["progressive_completion_mean"])
    s = np.array(result["progressive_completion_std"])
    x = np.arange(len(m))
    fig, ax = plt.subplots(figsize=(max(6, 0.7 * len(m)), 3.5))
    ax.plot(x, m, "o-", label="progressive completion")
    ax.fill_between(x, m - s, m + s, alpha=0.25)
    ax.axhline(result["success_mean"], ls=":", color="tab:orange", label="full task")
    ax.set_xticks(x[: len(labels)], labels[: len(x)], rotation=45, ha="right", fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("completion rate")
    ax.set_title(f"{result['task']} ({result['mode']})")
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
