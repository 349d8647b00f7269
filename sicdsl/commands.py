"""Subcommands that need MuJoCo or torch: render, train, eval, run, test.

Kept apart from cli.py so that `sicdsl check` never imports them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Literal

import tyro

os.environ.setdefault("MUJOCO_GL", "egl")


def render(spec: Path, /, task: str, out: Path = Path("scene.png"), seed: int = 0, width: int = 640, height: int = 480,
           camera: str = "overview") -> int:
    """Render a task's initial scene (with its goal markers) to a PNG, offscreen.

    Args:
        spec: The .sic file.
        task: The task whose scene to render.
        out: The PNG to write.
        seed: Seed of the scene sampler.
        width: Image width in pixels.
        height: Image height in pixels.
        camera: Camera: overview or side.
    """
    import imageio.v3 as iio

    from sicdsl.cli import _load, _task
    from sicdsl.runtime.env import make_env

    checked = _load(spec)
    env = make_env(spec, task=_task(checked, task), seed=seed, checked=checked)
    env.reset(seed=seed)
    iio.imwrite(out, env.render(width=width, height=height, camera=camera))
    print(out)
    return 0


def train(spec: Path, /, skills: list[str] | None = None, steps: int = 100_000, seed: int = 0,
          out: Path = Path("runs/skills"), resume: bool = False, config: list[str] | None = None,
          progress: bool = True, handoff: Path | None = None, handoff_fraction: float = 0.5) -> int:
    """Train one DDPG+HER skill per operator on the spec's training task(s).

    Args:
        spec: The .sic file.
        skills: Operators to train (default: every operator of the spec).
        steps: Environment steps per skill.
        seed: Training seed (networks, exploration, scenes).
        out: Run directory; each skill goes to OUT/<Operator>/.
        resume: Continue each skill from its last checkpoint (after an interruption, even kill -9).
        config: Training config overrides, KEY=VALUE (fields of DDPGHERConfig, e.g. batch_size=512).
        progress: Show a progress bar per skill.
        handoff: A hand-off pool (`sicdsl handoff`): part of the episodes start where chained skills invoked the operator.
        handoff_fraction: Fraction of episodes that start from the hand-off pool (the rest from L⁻¹ samples).
    """
    import json

    from sicdsl.cli import UserError, _load
    from sicdsl.diagnostics import did_you_mean
    from sicdsl.learning.skillset import train_skill

    checked = _load(spec)
    names = skills or list(checked.domain.operators)
    for n in names:
        if n not in checked.domain.operators:
            raise UserError(f"unknown operator `{n}`{did_you_mean(n, checked.domain.operators)} "
                            f"(operators: {', '.join(checked.domain.operators)})")
    if not 0.0 <= handoff_fraction <= 1.0:
        raise UserError(f"--handoff-fraction must be in [0, 1], not {handoff_fraction}")
    out.mkdir(parents=True, exist_ok=True)
    manifests = {}
    for n in names:
        manifests[n] = train_skill(checked, str(spec), n, steps, seed, out, config or [], resume, progress,
                                   handoff=handoff, handoff_fraction=handoff_fraction)
        m = manifests[n]
        print(f"{n}: final success {m['final_success']}, t80 {m['t80']}, {m['steps']} steps, {m['wall_s']:.0f} s")
    top = out / "manifest.json"
    prev = json.loads(top.read_text()) if top.exists() else {}
    prev.setdefault("skills", {}).update({n: {k: m[k] for k in ("final_success", "t80", "steps", "seed", "spec_hash")}
                                          for n, m in manifests.items()})
    prev.update({"spec": str(spec), "seed": seed})
    top.write_text(json.dumps(prev, indent=1))
    return 0


def _resolve_skills(spec: Path, skills: Path | None) -> Path:
    from sicdsl.learning.skillset import default_skills_dir

    return skills if skills is not None else default_skills_dir(spec)


def eval_(spec: Path, /, task: str, skills: Path | None = None, episodes: int = 20, open_loop: bool = False,
          json_out: Path | None = None, seed: int = 0, max_replans: int | None = None, plot: bool = True,
          stop: Literal["goal", "effects"] = "goal", hold_steps: int | None = None) -> int:
    """Evaluate chained skills on a task: success (mean ± std over training seeds), progressive completion, failures.

    Args:
        spec: The .sic file.
        task: The task to evaluate.
        skills: A skill set, or a directory of seed<N>/ skill sets (default: the shipped skills of the spec).
        episodes: Episodes per skill set.
        open_loop: Follow the first plan without re-planning (the paper's SIC).
        json_out: Write everything as JSON to this file (a Fig. 5-style plot is written beside it).
        seed: First episode seed; episode k uses seed + k.
        max_replans: Re-plans allowed per episode in closed loop (default: 3 per body of the task, 6 for InTowerOfTwo).
        plot: Write the progressive-completion plot next to the JSON.
        stop: When a skill stops early: `goal` once it reaches the goal it was asked for (never looser than its effects), `effects` as soon as its effect fluents hold.
        hold_steps: Steps a skill keeps control with its effects holding before the executor holds still (default: the spec's settle_steps; 1 hands over at once).
    """
    import json

    import numpy as np

    from sicdsl.chaining.executor import Executor, summarize
    from sicdsl.cli import UserError, _load, _task
    from sicdsl.learning.skillset import load_skill_set, seed_dirs

    if episodes < 1:
        raise UserError(f"--episodes must be at least 1, not {episodes}")
    if hold_steps is not None and hold_steps < 1:
        raise UserError(f"--hold-steps must be at least 1, not {hold_steps}")
    checked = _load(spec)
    _task(checked, task)
    root = _resolve_skills(spec, skills)
    skill_sets = {d: load_skill_set(d, checked) for d in seed_dirs(root)}  # every seed's skills valid before running
    per_seed = {}
    for d, policies in skill_sets.items():
        ex = Executor(checked, task, policies, mode="open" if open_loop else "closed", max_replans=max_replans, stop=stop,
                      hold_steps=hold_steps)
        results = [ex.run(seed + k) for k in range(episodes)]
        per_seed[d.name] = {"summary": summarize(results), "episodes": [r.to_json() for r in results]}
        s = per_seed[d.name]["summary"]
        print(f"{d.name}: success {s['success_rate'] * 100:.1f}% over {episodes} episodes, "
              f"{s['replans_per_episode']:.2f} re-plans/episode, failures {s['failure_census']}")
    rates = np.array([v["summary"]["success_rate"] for v in per_seed.values()])
    prog = np.array([v["summary"]["progressive_completion"] for v in per_seed.values()], dtype=object)
    longest = max(len(p) for p in prog)
    prog_m = np.array([list(p) + [np.nan] * (longest - len(p)) for p in prog], dtype=float)
    result = {
        "task": task, "spec": str(spec), "skills": str(root), "mode": "open-loop" if open_loop else "closed-loop",
        "stop": stop, "hold_steps": ex.runner.hold_steps,
        "episodes_per_seed": episodes, "seeds": list(per_seed), "success_mean": float(rates.mean()),
        "success_std": float(rates.std()), "progressive_completion_mean": np.nanmean(prog_m, axis=0).tolist(),
        "progressive_completion_std": np.nanstd(prog_m, axis=0).tolist(), "per_seed": per_seed,
    }
    print(f"{task} ({result['mode']}): {result['success_mean'] * 100:.1f} ± {result['success_std'] * 100:.1f}% "
          f"over {len(per_seed)} skill set(s) x {episodes} episodes")
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(result, indent=1))
        print(json_out)
        if plot:
            print(_plot_progressive(result, json_out.with_suffix(".png")))
    return 0


def handoff(spec: Path, /, out: Path, skills: Path | None = None, tasks: list[str] | None = None, episodes: int = 50,
            open_loop: bool = False, seed: int = 100_000, operators: list[str] | None = None) -> int:
    """Record hand-off states: where chained skills invoke each operator, for `sicdsl train --handoff`.

    Args:
        spec: The .sic file.
        out: The pool to write (.npz).
        skills: The skill set that is chained (default: the shipped skills, default seed; a seed<N>/ directory picks one).
        tasks: Tasks to run (default: the operators' training tasks, so the evaluation tasks stay unseen).
        episodes: Episodes per task.
        open_loop: Follow the first plan (default: closed loop, which also records the states re-planning starts from).
        seed: First episode seed (default 100000, away from the evaluation's 0..).
        operators: Record only these operators (default: all).
    """
    from compilers.dmc.handoff import save_pool
    from sicdsl.chaining.handoff import collect_handoffs
    from sicdsl.cli import UserError, _load, _task
    from sicdsl.learning.skillset import default_seed_dir, load_skill_set

    if episodes < 1:
        raise UserError(f"--episodes must be at least 1, not {episodes}")
    checked = _load(spec)
    d = checked.domain
    for op in operators or []:
        if op not in d.operators:
            from sicdsl.diagnostics import did_you_mean

            raise UserError(f"unknown operator `{op}`{did_you_mean(op, d.operators)}")
    if not tasks:
        tasks = sorted({t for op in (operators or d.operators) for t in d.training_tasks_of(op)})
        if not tasks:
            raise UserError("the spec marks no task `training`; name the tasks with --tasks")
    for t in tasks:
        _task(checked, t)
    root = _resolve_skills(spec, skills)
    src = default_seed_dir(root)  # the default seed of a seed<N>/ directory, else the directory itself
    policies = load_skill_set(src, checked)
    print(f"skills: {src}")
    states, stats = collect_handoffs(checked, policies, tasks, episodes, mode="open" if open_loop else "closed",
                                     first_seed=seed, operators=operators, log=print)
    if not states:
        raise UserError("no hand-off state was recorded (no skill was invoked with its preconditions holding)")
    info = {"skills": str(src), "tasks": tasks, "episodes": episodes, "mode": "open" if open_loop else "closed",
            "first_seed": seed, **stats}
    save_pool(out, states, checked.spec_hash(), info)
    print(f"recorded {stats['recorded']} (skipped, preconditions not observed: {stats['skipped_preconditions']})")
    print(out)
    return 0


def _plot_progressive(result: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    first = next(iter(result["per_seed"].values()))["episodes"][0]["plan"]
    labels = [f"{a[0]}({', '.join(a[2:] if len(a) > 2 else a[1:])})" for a in first]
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


def run(spec: Path, /, task: str, skills: Path | None = None, seed: int = 0, video: Path | None = None,
        open_loop: bool = False, fps: int = 10, width: int = 320, height: int = 240,
        stop: Literal["goal", "effects"] = "goal") -> int:
    """Plan a task, chain the (shipped) skills, print each skill's outcome, and write a video of the episode.

    Args:
        spec: The .sic file.
        task: The task to run.
        skills: A skill set or a directory of seeds (default: the shipped skills, default seed).
        seed: Episode seed.
        video: Output video, .gif or .mp4 (default: ./<task>.gif).
        open_loop: Do not re-plan.
        fps: Frames per second of the video (one frame per control step at 25).
        width: Video width.
        height: Video height.
        stop: When a skill stops early: `goal` (reached what it was asked for) or `effects` (its fluents hold).
    """
    import imageio.v3 as iio

    from compilers.dmc.tasks import CONTROL_DT
    from sicdsl.chaining.executor import Executor
    from sicdsl.cli import UserError, _load, _task
    from sicdsl.learning.skillset import default_seed_dir, load_skill_set

    checked = _load(spec)
    _task(checked, task)
    root = _resolve_skills(spec, skills)
    d = default_seed_dir(root)  # the default seed of a seed<N>/ directory, else the directory itself
    policies = load_skill_set(d, checked)
    video = video or Path(f"{task}.gif")
    if video.suffix.lower() not in (".gif", ".mp4"):
        raise UserError(f"video {video} must end in .gif or .mp4")
    if fps < 1:
        raise UserError(f"--fps must be at least 1, not {fps}")
    frames = []
    every = max(1, round(1 / (CONTROL_DT * fps)))  # control steps per frame
    frame_s = every * CONTROL_DT  # simulated time per frame: the video plays in real time
    count = [0]

    def grab(physics):
        if count[0] % every == 0:
            frames.append(physics.render(height=height, width=width, camera_id="overview"))
        count[0] += 1

    print(f"skills: {d}")
    ex = Executor(checked, task, policies, mode="open" if open_loop else "closed", frame_hook=grab, log=print, stop=stop)
    r = ex.run(seed)
    print(f"{task}: {'SUCCESS' if r.success else 'FAILURE'}" + (f" ({r.failure})" if r.failure else "") +
          f", {r.env_steps} env steps, {len(r.replans)} re-plans")
    video.parent.mkdir(parents=True, exist_ok=True)
    if video.suffix.lower() == ".gif":
        iio.imwrite(video, frames, duration=1000 * frame_s, loop=0)
    else:
        try:
            iio.imwrite(video, frames, fps=1 / frame_s)
        except Exception as e:  # noqa: BLE001 - imageio raises several kinds when no ffmpeg plugin is installed
            raise UserError(f"cannot write {video}: {e}; use a .gif or `pip install imageio-ffmpeg`") from None
    print(f"video: {video.resolve()}")
    return 0


def test(spec: Path, /, k: Annotated[str | None, tyro.conf.arg(aliases=("-k",))] = None, skills: Path | None = None, junit: Path | None = None) -> int:
    """Run the spec's `test` blocks: plans, grounding thresholds, samplers, composability, skills.

    Args:
        spec: The .sic file.
        k: Run only tests whose name contains this pattern (shell wildcards allowed).
        skills: Trained skills for `skill`/`handoff` checks (default: the spec's shipped skills, if any).
        junit: Also write a JUnit XML report here.
    """
    from sicdsl.cli import _load
    from sicdsl.spectest.runner import run_tests

    checked = _load(spec, quiet=True)
    return run_tests(checked, pattern=k, skills_dir=skills, junit=junit)
