"""`sicdsl train` and `sicdsl handoff`: train one skill per operator, record where chains hand over."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Literal

from sicdsl.commands.common import (
    at_least,
    in_range,
    load_checked,
    load_skill_sets,
    require_operators,
    require_task,
    valid_seed,
)
from sicdsl.errors import UserError


def train(spec: Path, /, skills: list[str] | None = None, steps: int | None = None, seed: int | None = None,
          seeds: list[int] | None = None, out: Path | None = None, target: str | None = None,
          chain_target: str | None = None, chain_measure: Literal["first_try", "solved"] | None = None,
          budget: int | None = None, rounds: int | None = None, resume: bool = False, overwrite: bool = False,
          retrain: bool = False, config: list[str] | None = None, recipe: list[str] | None = None,
          progress: bool = True, handoff: Path | None = None, handoff_fraction: float | None = None,
          jobs: int = 1, threads_per_job: int | None = None, retries: int = 0,
          backend: Literal["local", "ray"] = "local", ray_address: str | None = None,
          method: Literal["sic", "lr", "cb", "bp"] = "sic", task: str | None = None,
          slots: Literal["largest", "training", "objects"] | None = None,
          algorithm: Literal["default", "paper"] = "default") -> int:
    """Train the spec's skill set: every operator's skill until it meets the target (the staged recipe).

    Without --steps or --handoff this runs the staged recipe: round 0 trains each skill from L⁻¹ samples; each
    round ends by chaining the skills on the training tasks and recording their hand-off states; a skill under
    the target (from fresh samples or from held-back hand-offs, each measured to ±5 points) trains on with part
    of its episodes from them. With --steps (or --handoff) it trains each skill once for that many steps.

    Args:
        spec: The .sic file.
        skills: Operators to train (default: every operator of the spec that no trained skill of the seed serves).
        steps: Train each skill once to this many env steps (no rounds, no measurements): the manual mode.
        seed: Training seed of the manual mode (networks, exploration, scenes); for the recipe, like --seeds S.
        seeds: Training seeds of the recipe, one skill set each, into OUT/seed<N>/ (default 0).
        out: Run directory (default runs/<spec name> for the recipe, runs/skills for --steps); each skill goes to
            OUT/<Operator>/ (the recipe: OUT/seed<N>/<Operator>/).
        target: Success each skill must reach from samples and from hand-offs (default 95%; `90%` or `0.9`).
        chain_target: Success the skills' chains must reach on every training task (default 99%; 0 judges the
            skills alone): when they fall short, the skills that fail them most train on to a raised target.
        chain_measure: What counts for --chain-target: `solved` (default), an episode solved, re-planning
            included; `first_try`, solved with every skill achieving its effects when first asked and no
            re-plan that a failure caused, as an open-loop chain solves it (the summary prints both).
        budget: Most env steps per skill in all rounds (default 800000); a skill that misses the target within it
            is kept with its measured success and the command exits 1.
        rounds: Most rounds of the recipe (default 6).
        resume: Continue an interrupted run (after kill -9 too): the recipe where it stopped, or each skill from
            its last checkpoint.
        overwrite: Replace a trained run in OUT instead of refusing to touch it.
        retrain: Train every operator, also those a shipped skill of this seed already serves (same skill hash).
        config: Trainer config overrides, KEY=VALUE (fields of DDPGHERConfig, e.g. batch_size=512).
        recipe: Recipe setting overrides, KEY=VALUE (fields of RecipeConfig, e.g. handoff_episodes=50).
        progress: Show a progress bar per training chunk.
        handoff: Manual mode: a hand-off pool (`sicdsl handoff`) part of the episodes start from.
        handoff_fraction: Fraction of episodes that start from hand-off states (default 0.5).
        jobs: Jobs run at a time (skills of a round, seeds), each in its own worker process (1: in this process).
        threads_per_job: Torch threads of each job (default: the cores shared out among --jobs; 1 with --jobs 1).
        retries: Times a failed job is tried again before its seed's later jobs are skipped.
        backend: Where jobs run: `local` worker processes, or `ray` tasks (pip install 'sicdsl[ray]').
        ray_address: An existing Ray cluster (`ray://host:10001` or `auto`); default: a local instance.
        method: `sic` (one skill per operator, the default) or a monolithic baseline of the paper: `lr`
            (Landmark-Rewarding), `cb` (Curriculum-Based), `bp` (Binary-Policy), one policy for the training task
            trained for --steps (default 600000) into OUT/seed<N>/ (default runs/<spec name>-<method>).
        task: The training task of a baseline (default: the spec's task marked `training`).
        slots: A baseline's object slots: `largest` (default; one per body of the spec's largest task, the
            bodies shuffled among them in training, so every task can be evaluated) or `training` (one fixed
            slot per body of the training task, the paper's input: evaluated on tasks of as many bodies only) or
            `objects` (one slot per body of each task, read by networks shared across objects: any task).
        algorithm: Trainer settings: `default` (DDPG+HER with 3×128 networks, the fastest in wall-clock measured
            here) or `paper` (OpenAI baselines' DDPG+HER exactly, 3×256, as the paper and the shipped skills were
            trained). Like --config, it overrides the spec's `config { }`; --config overrides it.
    """
    from sicdsl.learning.checkpoint import CHECKPOINT_NAME
    from sicdsl.learning.runlog import RunLock, claim_run_dir
    from sicdsl.learning.schedule import ALGORITHMS
    from sicdsl.learning.skillset import train_skill

    config = [*ALGORITHMS[algorithm], *(config or [])]
    at_least("--steps", steps, 1)
    at_least("--budget", budget, 1)
    at_least("--rounds", rounds, 1)
    for flag, value in (("--seed", seed), *(("--seeds", s) for s in seeds or [])):
        if value is not None:
            valid_seed(flag, value)
    if handoff_fraction is not None:
        in_range("--handoff-fraction", handoff_fraction, 0.0, 1.0)
    if resume and overwrite:
        raise UserError("--resume and --overwrite exclude each other: --resume continues a run, --overwrite replaces it")
    if method != "sic":
        return _train_baselines(spec, method, task, steps, seeds or [seed or 0], out, resume, overwrite,
                                config or [], progress, slots,
                                [f for f, v in (("--target", target), ("--chain-target", chain_target),
                                                ("--chain-measure", chain_measure),
                                                ("--budget", budget), ("--rounds", rounds), ("--recipe", recipe), ("--handoff", handoff), ("--skills", skills),
                                                ("--jobs", jobs > 1), ("--backend", backend != "local")) if v])
    if slots is not None:
        raise UserError("--slots sizes a baseline's input (with --method lr|cb|bp); a skill observes its own "
                        "operator's objects")
    if task is not None:
        raise UserError("--task names a baseline's training task (with --method lr|cb|bp); skills train on the tasks "
                        "the spec marks `training`")
    manual = steps is not None or handoff is not None
    at_least("--jobs", jobs, 1)
    at_least("--threads-per-job", threads_per_job, 1)
    at_least("--retries", retries, 0)
    if ray_address and backend != "ray":
        raise UserError("--ray-address is for --backend ray")
    if manual:
        recipe_flags = [f for f, v in (("--target", target), ("--chain-target", chain_target),
                                       ("--chain-measure", chain_measure),
                                       ("--budget", budget), ("--rounds", rounds),
                                       ("--seeds", seeds), ("--recipe", recipe), ("--jobs", jobs > 1),
                                       ("--backend", backend != "local"), ("--retries", retries)) if v]
        if recipe_flags:
            raise UserError(f"{recipe_flags[0]} is a setting of the staged recipe, which --steps/--handoff turn off; "
                            "leave out --steps (and --handoff) to train in rounds until the target")
    elif seed is not None and seeds:
        raise UserError("give the recipe's seeds with --seeds only (--seed S is the same as --seeds S)")
    out = out if out is not None else Path("runs") / ("skills" if manual else Path(spec).stem)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; give a directory for the run")
    checked = load_checked(spec)
    if not manual:
        return _train_recipe(spec, checked, skills, seeds or [seed or 0], out, target, chain_target, chain_measure,
                             budget, rounds,
                             resume, overwrite, retrain, config or [], recipe or [], progress, handoff_fraction,
                             jobs, threads_per_job, retries, backend, ray_address)
    seed = seed or 0
    names = require_operators(checked, skills or list(checked.domain.operators))
    if not skills and not resume and not retrain:  # a skill that exists for this MDP and seed is not trained again
        names = _unserved(checked, names, seed)
        if not names:
            print("nothing to train: every operator has a trained skill of this seed")
            return 0
    for n in names:  # refuse before training anything, so that no skill of the command trains in vain
        if (out / n).exists() and not (out / n).is_dir():
            raise UserError(f"{out / n} is a file; --out must hold a directory per operator")
        claim_run_dir(out / n, resume, overwrite, has_checkpoint=(out / n / CHECKPOINT_NAME).exists())
    out.mkdir(parents=True, exist_ok=True)
    lock = RunLock(out)  # one training per --out: the set's manifest below is read, updated and rewritten
    try:
        manifests = {}
        for n in names:
            manifests[n] = train_skill(checked, str(spec), n, steps or 100_000, seed, out, config or [], resume,
                                       progress, handoff=handoff,
                                       handoff_fraction=0.5 if handoff_fraction is None else handoff_fraction,
                                       overwrite=overwrite)
            m = manifests[n]
            t80 = "not reached" if m.get("t80") is None else f"{m['t80']} steps"
            print(f"{n}: final success {m.get('final_success')}, t80 {t80}, {m.get('steps')} steps, {m.get('wall_s', 0):.0f} s")
            _record_in_set_manifest(out, spec, seed, n, m)  # after each skill: a later refusal or kill keeps it
    finally:
        lock.release()
    return 0


def _unserved(checked, names: list[str], seed: int) -> list[str]:
    """The operators of `names` that no shipped skill of this seed serves (those it does are named)."""
    from sicdsl.learning.skillset import describe_root, matching_skills

    left = []
    for n in names:
        found = matching_skills(checked, n, f"seed{seed}")
        if found:
            where = describe_root(found[0].parent.parent)
            print(f"{n}: skipped: the skill {found[0].parent.name}/{n} of {where} serves it (same skill hash); pass "
                  "--retrain to train it anyway")
        else:
            left.append(n)
    return left


def parse_target(text: str | None, flag: str = "--target") -> float | None:
    """`95%`, `95 %` or `0.95` as a fraction; UserError (naming `flag`) otherwise."""
    if text is None:
        return None
    t = text.strip()
    try:
        value = float(t[:-1]) / 100 if t.endswith("%") else float(t)
    except ValueError:
        raise UserError(f"{flag} expects a success rate such as 95% or 0.95, not '{text}'") from None
    if not 0.0 <= value <= 1.0:
        raise UserError(f"{flag} must lie between 0% and 100%, not {text}")
    return value


def _train_recipe(spec: Path, checked, skills: list[str] | None, seeds: list[int], out: Path, target: str | None,
                  chain_target: str | None, chain_measure: str | None, budget: int | None, rounds: int | None,
                  resume: bool, overwrite: bool,
                  retrain: bool,                  config: list[str], recipe: list[str], progress: bool, handoff_fraction: float | None,
                  jobs: int = 1, threads_per_job: int | None = None, retries: int = 0, backend: str = "local",
                  ray_address: str | None = None) -> int:
    """The staged recipe for each seed into OUT/seed<N>/, its jobs run by the chosen scheduler, then one summary
    table."""
    from compilers.dmc.tasks import episode_steps
    from sicdsl.chaining.jobs import (
        JOB_MEMORY_BASE,
        InProcess,
        LocalPool,
        RayScheduler,
        check_memory,
        default_threads,
        replay_bytes,
    )
    from sicdsl.chaining.recipe import STATE_NAME, RunSpec, SeedRun, recipe_owns, summary_table
    from sicdsl.learning.checkpoint import CHECKPOINT_NAME
    from sicdsl.learning.ddpg_her import DDPGHERConfig
    from sicdsl.learning.runlog import RunLock, claim_run_dir
    from sicdsl.learning.schedule import RECIPE_FIELDS, RecipeConfig
    from sicdsl.learning.skillset import (
        matching_skills,
        parse_overrides,
        skill_dims,
        spec_config,
        spec_recipe_config,
        start_curriculum,
    )

    cfg = parse_overrides(recipe, RecipeConfig())
    changes = {k: v for k, v in (("target", parse_target(target)),
                                 ("chain_target", parse_target(chain_target, "--chain-target")),
                                 ("chain_measure", chain_measure),
                                 ("budget", budget), ("max_rounds", rounds),
                                 ("handoff_fraction", handoff_fraction)) if v is not None}
    cfg = dataclasses.replace(cfg, **changes)
    per_job = 0
    for name in checked.domain.operators:  # bad config blocks and overrides are found before anything trains
        trainer = parse_overrides(config, spec_config(checked, name, DDPGHERConfig()))
        start_curriculum(trainer)  # a start curriculum no skill can have
        spec_recipe_config(checked, name, cfg)
        dims = skill_dims(checked, name)
        T = episode_steps(checked, checked.domain.operators[name])
        per_job = max(per_job, JOB_MEMORY_BASE + replay_bytes(dims["obs_dim"], dims["goal_dim"], 4, T, trainer.buffer_size))
    workers = jobs if backend == "local" else None
    if workers and workers > 1:
        check_memory(workers, per_job, "a full replay buffer and the process")
    threads = threads_per_job or (default_threads(jobs) if jobs > 1 or backend == "ray" else None)
    overrides = list(config) + ([f"torch_threads={threads}"] if threads else [])
    asked = require_operators(checked, skills or list(checked.domain.operators))
    plans = {}
    for seed in seeds:
        seed_dir = out / f"seed{seed}"
        state = seed_dir / STATE_NAME
        if state.exists() and not (resume or overwrite):
            raise UserError(f"{seed_dir} holds a staged run; pass --resume to continue it or --overwrite to start it again")
        seed_cfg = cfg
        if resume and state.exists():  # a resumed run keeps its operators and settings; only flags given change them
            try:
                stored = json.loads(state.read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError):
                raise UserError(f"{state} is not a readable recipe state; pass --overwrite to start the set again "
                                "(the skills' runs are replaced)") from None
            names = stored.get("operators") or asked
            base = RecipeConfig(**{k: v for k, v in (stored.get("config") or {}).items() if k in RECIPE_FIELDS})
            seed_cfg = dataclasses.replace(parse_overrides(recipe, base), **changes)
        elif skills or retrain:
            names = asked
        else:
            names = _unserved(checked, asked, seed)
        if not overwrite and not (resume and state.exists()):
            for n in names:  # refuse before training anything, so that no skill of the command trains in vain
                run = seed_dir / n
                if run.exists() and not run.is_dir():
                    raise UserError(f"{run} is a file; --out must hold a directory per operator")
                # a run killed before its recipe state was first saved resumes the skills the recipe started,
                # and replaces those it was started with --overwrite to replace
                has_checkpoint = (run / CHECKPOINT_NAME).exists()
                owned = resume and recipe_owns(seed_dir, n)
                if resume and has_checkpoint and not owned:
                    raise UserError(f"{run} holds a training the staged recipe did not start (a `--steps` run?), "
                                    "so the recipe cannot resume it; pass --overwrite to train it again in the "
                                    "recipe, or give another --out")
                if not owned:
                    claim_run_dir(run, resume, overwrite, has_checkpoint=has_checkpoint)
        library = {}
        for op in checked.domain.operators:
            if op not in names:
                found = matching_skills(checked, op, f"seed{seed}")
                if not found:
                    raise UserError(f"`{op}` is not trained by this command and no shipped skill of seed {seed} serves it; "
                                    "the chains that record hand-offs need one: leave out --skills, or add it")
                library[op] = found[0]
        plans[seed] = (seed_dir, names, library, seed_cfg)
    runs, locks = [], []
    try:
        for seed, (seed_dir, names, library, seed_cfg) in plans.items():
            if not names:
                print(f"seed {seed}: nothing to train: every operator has a trained skill of this seed")
                continue
            seed_dir.mkdir(parents=True, exist_ok=True)
            locks.append(RunLock(seed_dir))
            print(f"seed {seed}: training {', '.join(names)} into {seed_dir}"
                  + (f" (chained with {', '.join(f'{op} from {p}' for op, p in library.items())})" if library else ""))
            run = RunSpec(str(spec), seed, str(seed_dir), tuple(names), tuple((op, str(p)) for op, p in library.items()),
                          tuple(dataclasses.asdict(seed_cfg).items()), tuple(overrides), progress and jobs == 1 and
                          backend == "local", overwrite)
            runs.append(SeedRun(checked, run))
        if not runs:
            return 0
        journal = out / "jobs.log"
        if backend == "ray":
            scheduler = RayScheduler(runs, threads or 1, ray_address, retries, jobs=jobs if jobs > 1 else None,
                                     journal=journal)
        elif jobs > 1:
            scheduler = LocalPool(runs, jobs, threads or 1, retries, journal=journal)
        else:
            scheduler = InProcess(runs, retries, journal=journal)
        failures = scheduler.run()
        for sr in runs:
            for op in sr.run.operators:
                _record_in_set_manifest(Path(sr.run.out), spec, sr.run.seed, op, _read(Path(sr.run.out) / op / "manifest.json"))
    finally:
        for lock in locks:
            lock.release()
    results = {sr.run.seed: sr.results() for sr in runs if sr.failed is None}
    targets = {op: c.target for sr in runs for op, c in sr.work.per_skill.items()}
    if results:
        print(summary_table(results, targets))
        for sr in runs:
            chains = sr.chains() if sr.failed is None else {}
            if chains:
                episodes, rates = sr.chain_episodes(), sr.chain_rates()
                measure = "at the first try" if sr.chain_measure() == "first_try" else "solved"
                goal = f" (target {100 * sr.cfg.chain_target:.0f}% {measure})" if sr.cfg.chain_target else ""

                def said(task: str, rate: float) -> str:
                    first = (rates.get("first_try") or {}).get(task)
                    solved = (rates.get("solved") or {}).get(task, rate)
                    return (f"{task} {100 * solved:.0f}% solved" + (f", {100 * first:.0f}% at the first try"
                                                                    if first is not None else "")
                            + f" of {episodes.get(task, sr.cfg.handoff_episodes)}")

                print(f"seed {sr.run.seed}: the training tasks chained with the final skills{goal}, closed loop: "
                      + ", ".join(said(task, rate) for task, rate in chains.items()))
    if failures:
        lines = "; ".join(f"{f.job}: {f.error.splitlines()[0]}" + (f" (log: {f.log})" if f.log else "") for f in failures)
        if any(f.bug for f in failures):
            raise RuntimeError(f"{len(failures)} job(s) failed: {lines}")
        raise UserError(f"{len(failures)} job(s) failed: {lines}; the other seeds' skills are kept; fix the cause and "
                        "run again with --resume")
    missed = [f"{op} (seed {seed})" for seed, per_op in results.items() for op, r in per_op.items() if r.status != "met"]
    if missed:
        raise UserError(f"{len(missed)} skill(s) missed the target: {', '.join(missed)}; they are kept with their measured "
                        "success in their manifests; continue with a larger --budget or --rounds and --resume")
    short = [f"{task} {100 * rate:.0f}% {'at the first try' if sr.chain_measure() == 'first_try' else 'solved'}, "
             f"under {100 * sr.cfg.chain_target:.0f}% (seed {sr.run.seed})"
             for sr in runs if sr.failed is None for task, rate in sr.short_chains().items()]
    if short:
        raise UserError(f"every skill is at its target, but the chains fall short of theirs: {', '.join(short)}; "
                        "the skills are kept; `sicdsl eval` shows what fails them, and a larger --rounds with --resume "
                        "goes on where a blamed skill's target can still rise (the summary's target column)")
    return 0


BASELINE_STEPS = 600_000
"""Default env steps of a baseline: about what one seed of the compared SIC sets used (blocks.sic 585k)."""


def _train_baselines(spec: Path, method: str, task: str | None, steps: int | None, seeds: list[int], out: Path | None,
                     resume: bool, overwrite: bool, config: list[str], progress: bool, slots: str | None,
                     refused: list[str]) -> int:
    """`sicdsl train SPEC --method lr|cb|bp`: one monolithic policy per seed into OUT/seed<N>/."""
    from sicdsl.learning.baselines import NAMES, baseline_plan, resolve_slots, train_baseline, trainer_config
    from sicdsl.learning.runlog import claim_run_dir

    if refused:
        raise UserError(f"{refused[0]} is not a setting of a monolithic baseline (--method {method}); it trains one "
                        "policy for --steps on the training task")
    if resume and overwrite:
        raise UserError("--resume and --overwrite exclude each other: --resume continues a run, --overwrite replaces it")
    for s in seeds:
        valid_seed("--seeds", s)
    checked = load_checked(spec)
    if task is not None:
        require_task(checked, task)
    steps = steps or BASELINE_STEPS
    out = out if out is not None else Path("runs") / f"{Path(spec).stem}-{method}"
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; give a directory for the run")
    slots = resolve_slots(out, seeds, slots, resume, overwrite)  # --slots, else what the folder's runs have
    plan = baseline_plan(checked, method, task, slots)  # a spec the baseline cannot be built for is refused here
    staged = plan.for_config(trainer_config(plan, config, seeds[0]))  # and a --config value the trainer cannot use
    for seed in seeds:  # refuse before anything trains
        run = out / f"seed{seed}"
        claim_run_dir(run, resume, overwrite, has_checkpoint=(run / "checkpoint.pt").exists())
    seen = {"largest": "", "training": f", {plan.layout.n_slots} fixed object slots (--slots training)",
            "objects": ", one slot per body, networks shared across objects (--slots objects)"}[slots]
    lengths = [st.episode_length(plan.episode_length) for st in staged.stages]
    episodes = f"episodes of {plan.episode_length} steps" if len(set(lengths)) == 1 else \
        f"episodes of {' / '.join(map(str, lengths))} steps in its {len(lengths)} stages (stage_episodes=plan)"
    print(f"{NAMES[method]} on {plan.task}: {episodes}, {steps} env steps per seed{seen}")
    for seed in seeds:
        run = out / f"seed{seed}"
        run.mkdir(parents=True, exist_ok=True)
        m = train_baseline(checked, str(spec), method, steps, seed, run, config, resume, progress, overwrite, task,
                           slots)
        t80 = "not reached" if m.get("t80") is None else f"{m['t80']} steps"
        print(f"seed {seed}: final success {m.get('final_success')}, t80 {t80}, {m.get('steps')} steps, "
              f"{m.get('wall_s', 0):.0f} s -> {run}")
    return 0


def _read(path: Path) -> dict:
    from sicdsl.learning.skillset import read_manifest

    return read_manifest(path) or {}


def _record_in_set_manifest(out: Path, spec: Path, seed: int, op: str, manifest: dict) -> None:
    """Enter one trained skill into OUT/manifest.json (unchanged when its run trained nothing)."""
    from sicdsl.fileio import atomic_write
    from sicdsl.learning.skillset import portable_path, read_manifest

    if manifest.get("nothing_to_do"):
        return
    top = out / "manifest.json"
    prev = read_manifest(top) or {}
    prev.setdefault("skills", {})[op] = {k: manifest.get(k) for k in ("final_success", "t80", "steps", "seed", "spec_hash", "measured")
                                       if k != "measured" or k in manifest}
    prev.update({"spec": portable_path(spec, out), "seed": seed})
    text = json.dumps(prev, indent=1).encode()
    atomic_write(top, lambda f: f.write(text))


def handoff(spec: Path, /, out: Path, skills: Path | None = None, tasks: list[str] | None = None, episodes: int = 50,
            open_loop: bool = False, seed: int = 100_000, operators: list[str] | None = None, progress: bool = True,
            allow_mismatch: bool = False) -> int:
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
        progress: Show a progress bar over the episodes (only on a terminal).
        allow_mismatch: Use --skills whose skill hash is not this spec's operator's (a warning names the difference).
    """
    from tqdm import tqdm

    from compilers.dmc.handoff import save_pool
    from sicdsl.chaining.handoff import collect_handoffs

    at_least("--episodes", episodes, 1)
    valid_seed("--seed", seed)
    if out.is_dir():  # found out before the episodes run, not when the pool is written
        raise UserError(f"--out {out} is a directory; give the .npz file to write")
    if out.parent.exists() and not out.parent.is_dir():
        raise UserError(f"--out {out}: {out.parent} is a file, not a directory")
    checked = load_checked(spec)
    d = checked.domain
    require_operators(checked, operators or [])
    if not tasks:
        tasks = sorted({t for op in (operators or d.operators) for t in d.training_tasks_of(op)})
        if not tasks:
            raise UserError("the spec marks no task `training`; name the tasks with --tasks")
    for t in tasks:
        require_task(checked, t)
    (src, policies), = load_skill_sets(spec, checked, skills, every_seed=False, allow_mismatch=allow_mismatch).items()
    print(f"skills: {src}")
    bar = tqdm(total=len(tasks) * episodes, desc="hand-offs", unit="episode", file=sys.stderr,
               disable=not (progress and sys.stderr.isatty()), leave=False)

    def log(line: str) -> None:
        bar.clear()
        print(line)

    with bar:
        states, stats = collect_handoffs(checked, policies, tasks, episodes, mode="open" if open_loop else "closed",
                                         first_seed=seed, operators=operators, log=log, on_episode=lambda: bar.update(1))
    if not states:
        raise UserError("no hand-off state was recorded (no skill was invoked with its preconditions holding)")
    info = {"skills": str(src), "tasks": tasks, "episodes": episodes, "mode": "open" if open_loop else "closed",
            "first_seed": seed, **stats}
    save_pool(out, states, checked.spec_hash(), info)
    print(f"recorded {stats['recorded']} (skipped, preconditions not observed: {stats['skipped_preconditions']})")
    print(out)
    return 0
