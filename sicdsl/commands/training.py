"""`sicdsl train` and `sicdsl handoff`: train one skill per operator, record where chains hand over."""

from __future__ import annotations

import json
import sys
from pathlib import Path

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


def train(spec: Path, /, skills: list[str] | None = None, steps: int = 100_000, seed: int = 0,
          out: Path = Path("runs/skills"), resume: bool = False, overwrite: bool = False, retrain: bool = False,
          config: list[str] | None = None,
          progress: bool = True, handoff: Path | None = None, handoff_fraction: float = 0.5) -> int:
    """Train one DDPG+HER skill per operator on the spec's training task(s).

    Args:
        spec: The .sic file.
        skills: Operators to train (default: every operator of the spec that no trained skill of this seed serves).
        steps: Environment steps per skill.
        seed: Training seed (networks, exploration, scenes).
        out: Run directory; each skill goes to OUT/<Operator>/.
        resume: Continue each skill from its last checkpoint (after an interruption, even kill -9).
        overwrite: Replace a trained run in OUT instead of refusing to touch it.
        retrain: Train every operator, also those a shipped skill of this seed already serves (same skill hash).
        config: Training config overrides, KEY=VALUE (fields of DDPGHERConfig, e.g. batch_size=512).
        progress: Show a progress bar per skill.
        handoff: A hand-off pool (`sicdsl handoff`): part of the episodes start where chained skills invoked the operator.
        handoff_fraction: Fraction of episodes that start from the hand-off pool (the rest from L⁻¹ samples).
    """
    from sicdsl.learning.checkpoint import CHECKPOINT_NAME
    from sicdsl.learning.runlog import RunLock, claim_run_dir
    from sicdsl.learning.skillset import train_skill

    at_least("--steps", steps, 1)
    valid_seed("--seed", seed)
    in_range("--handoff-fraction", handoff_fraction, 0.0, 1.0)
    if resume and overwrite:
        raise UserError("--resume and --overwrite exclude each other: --resume continues a run, --overwrite replaces it")
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; give a directory for the run")
    checked = load_checked(spec)
    names = require_operators(checked, skills or list(checked.domain.operators))
    if not skills and not resume and not retrain:  # a skill that exists for this MDP and seed is not trained again
        from sicdsl.learning.skillset import PACKAGE_SKILLS, matching_skills

        for n in list(names):
            found = matching_skills(checked, n, f"seed{seed}")
            if found:
                names.remove(n)
                print(f"{n}: skipped: the shipped skill {found[0].relative_to(PACKAGE_SKILLS)} serves it (same skill "
                      "hash); pass --retrain to train it anyway")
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
            manifests[n] = train_skill(checked, str(spec), n, steps, seed, out, config or [], resume, progress,
                                       handoff=handoff, handoff_fraction=handoff_fraction, overwrite=overwrite)
            m = manifests[n]
            t80 = "not reached" if m.get("t80") is None else f"{m['t80']} steps"
            print(f"{n}: final success {m.get('final_success')}, t80 {t80}, {m.get('steps')} steps, {m.get('wall_s', 0):.0f} s")
            _record_in_set_manifest(out, spec, seed, n, m)  # after each skill: a later refusal or kill keeps it
    finally:
        lock.release()
    return 0


def _record_in_set_manifest(out: Path, spec: Path, seed: int, op: str, manifest: dict) -> None:
    """Enter one trained skill into OUT/manifest.json (unchanged when its run trained nothing)."""
    from sicdsl.fileio import atomic_write
    from sicdsl.learning.skillset import portable_path, read_manifest

    if manifest.get("nothing_to_do"):
        return
    top = out / "manifest.json"
    prev = read_manifest(top) or {}
    prev.setdefault("skills", {})[op] = {k: manifest.get(k) for k in ("final_success", "t80", "steps", "seed", "spec_hash")}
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
