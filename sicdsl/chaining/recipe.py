"""The staged recipe: train a whole skill set that chains, in rounds decided by measured success.

Round 0 trains every skill from L⁻¹ samples of its initial set. Each round ends by chaining the skills as
they stand on the training tasks (closed loop) and recording where each operator is invoked: the hand-off
states. Part of them trains the next round, the rest is held back. Every skill is then measured, from fresh
L⁻¹ samples and from the held-back hand-off states, each to a Wilson 95 % interval of ± `half_width` (no wider
than the failure rate its target allows: ±1 point for 99 %, `RecipeConfig.precision`); a skill
at the target on both is done, the others train on in the next round with `handoff_fraction` of their
episodes starting from the hand-off states. Round k of a skill thus uses hand-offs recorded with the round
k−1 skills of every operator (plans repeat operators: the dependencies are between (operator, round)).
A skill that is done is measured again after every later round (its hand-offs change when the skills before
it do) and trains on if it dropped under the target.

Skills at their own target can still chain worse than it: their failures compound along a plan. The episodes
that record the hand-offs also measure the chains, so the set has a target of its own (`chain_target`, over
the episodes solved, or those solved at the first try: `chain_measure`): when a
training task's chains fall short of it, the skills blamed for a large share of its failed episodes have their
targets raised (their measured failure rate halved, up to `max_target`) and train on in the next round. Once
every training task's chains meet it, they judge the hand-offs: a skill is then done when it meets its target
from samples, whatever its success from hand-off states, which over-represent the episodes that failed (an
episode that retries a skill hands it over again and again, from the states it fails from). A run ends when
every skill meets its target and the chains theirs, or when the rounds or budgets run out.

Within a round a skill trains in chunks of `check_every` env steps; after each chunk a quick check (which
gives up after 20 episodes when the interval lies under the target) decides whether it stops: at the target,
at its round's steps, at its budget, or when its success has stalled for `stall_steps`.

The work of one seed is a sequence of stages, each a set of independent jobs (`Job`): round k's training of
each skill that trains on, the recording of the next hand-offs, the measurement of each skill. `SeedRun`
decides the stages; `run_job` does one job, in this process or in a worker (`sicdsl/chaining/jobs.py` runs
them on a local pool or on Ray). A job of one skill writes only that skill's files (its run folder and
`recipe/<operator>.json`, which keeps its rounds and caches its measurements), so jobs of several skills and
seeds run side by side. Every job is idempotent: a training chunk resumes from its checkpoint, a pool that
exists on disk is complete (written atomically), a measurement is cached by the skill's env steps and its
starts. A run killed anywhere (kill -9 too) and started again with `--resume` takes the same decisions and
ends with the same skills as one that was never interrupted, whatever the number of workers.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Literal

from compilers.dmc.handoff import HandoffState, load_pool, save_pool
from sicdsl.chaining.handoff import DEFAULT_FIRST_SEED, collect_handoffs
from sicdsl.checked import CheckedSpec
from sicdsl.errors import SicError
from sicdsl.fileio import atomic_write
from sicdsl.learning.measure import Measurement, episodes_needed, measure_skill
from sicdsl.learning.schedule import RecipeConfig

STATE_NAME = "recipe.json"
STATE_FORMAT = "sicdsl-recipe-1"
SKILL_STATES = "recipe"
OVERWRITING = "recipe.overwriting"
"""Present while an --overwrite run clears the previous run's states (see SeedRun)."""
POOLS = "pools"
HELDBACK_BATCH = 25
"""Held-back episodes recorded at a time when an operator has too few held-back states to measure."""


class RecipeError(SicError):
    """A staged run that cannot go on (its state file is of another run, a skill to chain is missing)."""


@dataclass
class SkillResult:
    """Where one skill of the set stands."""

    operator: str
    steps: int = 0
    started: bool = False
    """Whether this run has begun training it (a run it replaces with --overwrite does not count)."""
    replaces: bool = False
    """Whether its folder held a run that this one replaces (--overwrite): its first chunk trains afresh over it,
    also in a resumed run (`--resume` alone does not overwrite)."""
    status: str = "pending"
    """'pending' (trains in the next round), 'met' (at the target on both starts), 'missed' (out of budget or
    rounds below the target)."""
    rounds: list[dict] = field(default_factory=list)
    """One entry per round it trained in: round, start and end steps, why it stopped, its checks."""
    samples: dict | None = None
    """The last full measurement from fresh L⁻¹ samples (Measurement.to_json)."""
    handoffs: dict | None = None
    """The last full measurement from held-back hand-off states, None where the chains never invoked it."""
    measurements: dict = field(default_factory=dict)
    """Measurements by (env steps, starts, precision): a repeated one is read, not run again."""
    curriculum: dict | None = None
    """When and why the reverse start curriculum went on ({"at": env steps, "why": ...}), None while off."""
    raised: list[dict] = field(default_factory=list)
    """Its target raised by the chains' rule: {"round": k (decided on round k's hand-offs), "target", "why"}."""
    met_base: bool = False
    """Whether its last measurement met its own target (the spec's or the command's, before any raise)."""
    judged_by_chains: bool = False
    """Whether it was last done although under its target from hand-offs, the chains being at theirs."""


@dataclass(frozen=True)
class Job:
    """One unit of a seed's work: train a skill within a round, record a round's hand-offs, measure a skill."""

    kind: Literal["train", "record", "measure"]
    seed: int
    round: int
    operator: str | None = None

    def __str__(self) -> str:
        what = {"train": f"training {self.operator} in round {self.round}",
                "record": f"recording the hand-offs of round {self.round}",
                "measure": f"measuring {self.operator} after round {self.round - 1}"}[self.kind]
        return f"seed {self.seed}: {what}"


@dataclass(frozen=True)
class RunSpec:
    """What a job needs to know of its run (plain data: it travels to worker processes and Ray nodes)."""

    spec_path: str
    seed: int
    out: str
    """The seed's folder: OUT/seed<N>."""
    operators: tuple[str, ...]
    """The operators this run trains."""
    library: tuple[tuple[str, str], ...]
    """(operator, skill folder) of the other operators' skills, which the chains use."""
    config: tuple[tuple[str, object], ...]
    """The RecipeConfig fields."""
    overrides: tuple[str, ...] = ()
    """Trainer config overrides (KEY=VALUE)."""
    progress: bool = False
    overwrite: bool = False

    @property
    def recipe_config(self) -> RecipeConfig:
        return RecipeConfig(**dict(self.config))


def _round_seed(k: int) -> int:
    """First episode seed of the chains that record round k's hand-off states (held-back ones from +5000)."""
    return DEFAULT_FIRST_SEED + 10_000 * k


def pool_paths(seed_dir: Path, k: int) -> tuple[Path, Path]:
    """(training, held-back) pools of round k: recorded with the skills at the end of round k − 1."""
    return seed_dir / POOLS / f"round{k}.npz", seed_dir / POOLS / f"round{k}_heldback.npz"


def _save_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(data, indent=1, sort_keys=True, default=str).encode()
    atomic_write(path, lambda f: f.write(text))


def recipe_owns(seed_dir: Path, op: str) -> bool:
    """Whether the staged recipe in `seed_dir` has taken `op`'s folder (its skill state says so): it started
    training it, or a run started with --overwrite replaces what the folder holds; RecipeError naming the file for
    a corrupt state."""
    if (seed_dir / OVERWRITING).exists():  # an --overwrite run killed while it cleared the states: all its own
        return True
    data = _read_json(seed_dir / SKILL_STATES / f"{op}.json", "skill state of the staged recipe")
    return data is not None and (data.get("started") is True or data.get("replaces") is True)


def _discard_run(run_dir: Path) -> None:
    """Delete everything the run in `run_dir` that an --overwrite run replaces left there (checkpoint, replay,
    policy, manifest, logs), before the recipe marks the skill started: a resume must neither continue the
    replaced run as the recipe's nor read its steps or history off its manifest."""
    from sicdsl.learning.runlog import LOCK_NAME, RunLock

    if not run_dir.is_dir() or not any(p.name != LOCK_NAME for p in run_dir.iterdir()):
        return
    lock = RunLock(run_dir)  # refuses a folder another training is writing
    try:
        for p in run_dir.iterdir():
            if p.name == LOCK_NAME:
                continue
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink(missing_ok=True)
    finally:
        lock.release()


def _read_json(path: Path, what: str) -> dict | None:
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        raise RecipeError(f"{path} is not a readable {what}; pass --overwrite to start the set again (the skills' "
                          "runs are replaced)") from None
    if not isinstance(data, dict):
        raise RecipeError(f"{path} is not a {what}; pass --overwrite to start the set again")
    return data


# ---- the jobs ---------------------------------------------------------------------------------------------------
class SkillWork:
    """The jobs of one seed's run, done in this process: each reads and writes only its own files."""

    def __init__(self, checked: CheckedSpec, run: RunSpec, log: Callable[[str], None] | None = None):
        from sicdsl.learning.skillset import spec_recipe_config

        self.checked, self.run = checked, run
        self.out = Path(run.out)
        self.cfg = run.recipe_config
        self.per_skill = {op: spec_recipe_config(checked, op, self.cfg) for op in run.operators}
        self.log = log or print
        self._envs: dict = {}
        # a pool's header, its states (whole, and per operator) and its hash, read once per job
        self._pool_headers: dict[Path, dict] = {}
        self._pool_cache: dict[tuple[Path, str | None], list[HandoffState]] = {}
        self._pool_ids: dict[Path, str] = {}

    # ---- per-skill state
    def state_path(self, op: str) -> Path:
        return self.out / SKILL_STATES / f"{op}.json"

    def skill(self, op: str) -> dict:
        data = _read_json(self.state_path(op), "skill state of the staged recipe")
        if data is None:
            return dataclasses.asdict(SkillResult(op))
        return data

    def _save_skill(self, rec: dict) -> None:
        _save_json(self.state_path(rec["operator"]), rec)

    def target(self, op: str, rec: dict, before: int | None = None) -> float:
        """The target `op` trains to: its own, or the last the chains' rule raised it to (before round `before`)."""
        raised = [e for e in rec.get("raised") or [] if before is None or e["round"] < before]
        return max([self.per_skill[op].target] + [e["target"] for e in raised])

    def _steps(self, op: str, rec: dict) -> int:
        from sicdsl.learning.skillset import read_manifest

        if not rec.get("started"):  # a run this recipe has not started (or replaces) has no steps yet
            return 0
        return int((read_manifest(self.out / op / "manifest.json") or {}).get("steps") or 0)

    def do(self, job: Job) -> dict:
        """Do `job`; returns the skill's state (train, measure) or the chains' success (record)."""
        if job.kind == "train":
            return self.train_round(job.operator, job.round)
        if job.kind == "record":
            return self.record_pools(job.round)
        return self.measure_after(job.operator, job.round)

    # ---- training within a round
    def train_round(self, op: str, k: int) -> dict:
        """Train `op` within round `k` until its target, its round's steps, its budget, or a stall."""
        from sicdsl.learning.skillset import train_skill

        c, rec = self.per_skill[op], self.skill(op)
        target = self.target(op, rec, before=k + 1)
        rounds = rec["rounds"]
        if not rounds or rounds[-1]["round"] != k:
            rounds.append({"round": k, "start": self._steps(op, rec), "end": None, "stopped": None, "checks": []})
            self._save_skill(rec)
        entry = rounds[-1]
        if entry["stopped"]:
            return rec
        train_pool, held_pool = pool_paths(self.out, k) if k else (None, None)
        train_states = self._states(train_pool, op) if train_pool else []
        # chains at their target judge the hand-offs: only the samples' check decides then
        held_states = self._states(held_pool, op) if held_pool and not self.chains_met(k) else []
        cap = min(c.budget, entry["start"] + c.round_steps)
        best, best_at = -1.0, entry["start"]
        for chk in entry["checks"]:  # a resumed round remembers its progress
            if chk["samples"] > best + c.stall_gain:
                best, best_at = chk["samples"], chk["steps"]
        steps = self._steps(op, rec)
        stopped = None
        while stopped is None:
            checked_at = entry["checks"][-1]["steps"] if entry["checks"] else entry["start"]
            if steps > checked_at:  # the chunk just trained (also one trained before a kill) is checked first
                quick = self._measure(op, rec, None, target, give_up=True)
                quick_h = (self._measure(op, rec, held_pool, target, give_up=True)
                           if held_states and quick.meets(target) else None)
                entry["checks"].append({"steps": steps, "samples": round(quick.rate, 4),
                                        "handoffs": None if quick_h is None else round(quick_h.rate, 4)})
                rec["steps"] = steps
                self.log(f"[seed {self.run.seed}] round {k} {op}: {steps} steps, from samples {quick}"
                         + (f", from hand-offs {quick_h}" if quick_h is not None else ""))
                if quick.meets(target) and (not held_states or (quick_h is not None and quick_h.meets(target))):
                    stopped = "target"
                elif self._switch_on_curriculum(rec, entry, k, quick, steps, c):
                    best, best_at = quick.rate, steps  # the stall is measured afresh with the new starts
                elif quick.rate > best + c.stall_gain:
                    best, best_at = quick.rate, steps
                elif steps - best_at >= c.stall_steps:
                    stopped = "stalled"
                self._save_skill(rec)
                continue
            if steps >= cap:
                stopped = "budget" if steps >= c.budget else "round steps"
                break
            started = rec.get("started", False)
            replaces = (self.run.overwrite or rec.get("replaces", False)) and not started
            if not started:  # saved before it trains: a run killed in its first chunk resumes it
                if replaces:
                    _discard_run(self.out / op)
                rec["started"] = True
                self._save_skill(rec)
            train_skill(self.checked, self.run.spec_path, op, min(cap, (steps // c.check_every + 1) * c.check_every),
                        self.run.seed, self.out, list(self.run.overrides), resume=started, progress=self.run.progress,
                        handoff=train_pool if train_states else None, handoff_fraction=c.handoff_fraction,
                        overwrite=replaces, leg=f"round {k}",
                        curriculum="reverse" if rec.get("curriculum") else None)
            before, steps = steps, self._steps(op, rec)
            if steps <= before:  # its manifest did not move: training it again would loop
                raise RecipeError(f"training {op} in round {k} did not advance its manifest past {before} env steps "
                                  f"({self.out / op / 'manifest.json'}); check its train.log")
        entry.update(end=steps, stopped=stopped)
        rec["steps"] = steps
        self._save_skill(rec)
        return rec

    def _switch_on_curriculum(self, rec: dict, entry: dict, k: int, quick: Measurement, steps: int,
                              c: RecipeConfig) -> bool:
        """Whether the reverse start curriculum goes on now: in round 0, for a skill still at 0 % from its
        samples after `curriculum_after` steps, unless it is on already."""
        if rec.get("curriculum") or k != 0 or not c.curriculum_after:
            return False
        if quick.successes or steps - entry["start"] < c.curriculum_after:
            return False
        rec["curriculum"] = {"at": steps, "why": "no success from its samples"}
        self.log(f"[seed {self.run.seed}] round {k} {rec['operator']}: no success from its samples after {steps} "
                 "steps; part of its episodes start from the reverse start curriculum from now on")
        return True

    # ---- hand-off pools
    def _states(self, path: Path, op: str | None = None) -> list[HandoffState]:
        if (path, None) not in self._pool_cache:
            self._pool_headers[path], self._pool_cache[path, None] = load_pool(path)
        if (path, op) not in self._pool_cache:
            self._pool_cache[path, op] = [h for h in self._pool_cache[path, None] if h.operator == op]
        return self._pool_cache[path, op]

    def _pool_info(self, path: Path) -> dict:
        """The `info` of a pool's header (read with its states, once per job)."""
        self._states(path)
        return self._pool_headers[path].get("info") or {}

    def _chained_skills(self) -> dict:
        from sicdsl.learning.skillset import load_skills

        library = dict(self.run.library)
        paths = {op: (self.out / op if op in self.run.operators else Path(library[op]))
                 for op in self.checked.domain.operators}
        missing = [op for op, p in paths.items() if not (p / "policy.pt").exists()]
        if missing:
            raise RecipeError(f"chaining the skills needs a skill for {', '.join(missing)}: no trained skill serves it; "
                              "train it too (leave out --skills)")
        return load_skills(paths, self.checked)

    def _tasks(self) -> list[str]:
        d = self.checked.domain
        return sorted({t for op in d.operators for t in d.training_tasks_of(op)})

    def record_pools(self, k: int) -> dict:
        """Record round k's hand-off states with the skills as they stand (skipped when both pools exist and
        count what the chains' measure needs); returns how the skills chained in them (`chain_stats`)."""
        train_path, held_path = pool_paths(self.out, k)
        stale = [p for p in (train_path, held_path) if p.exists() and not self._counts_first_tries(p)]
        if train_path.exists() and held_path.exists() and not stale:
            return self.chain_stats(k)
        cfg, tasks = self.cfg, self._tasks()
        if not tasks:
            raise RecipeError("the spec marks no task `training`: the skills cannot be chained to record hand-offs")
        skills = self._chained_skills()
        if stale:  # round k has not trained yet: pools recorded again now serve it as the old ones would have
            self.log(f"[seed {self.run.seed}] round {k}'s hand-offs were recorded without counting the chains' "
                     "first tries; recording them again")
        record_train = not train_path.exists() or train_path in stale
        record_held = not held_path.exists() or held_path in stale
        what = " + ".join([f"{cfg.handoff_episodes}"] * record_train + [f"{cfg.heldback_episodes} held-back"] * record_held)
        self.log(f"[seed {self.run.seed}] recording the hand-offs of round {k}: {what} closed-loop episodes per task "
                 f"({', '.join(tasks)})")
        if record_train:
            states, stats = collect_handoffs(self.checked, skills, tasks, cfg.handoff_episodes, "closed",
                                             first_seed=_round_seed(k),
                                             log=lambda line: self.log(f"[seed {self.run.seed}] {line}"))
            save_pool(train_path, states, self.checked.spec_hash(), {"round": k, **stats})
            self._forget(train_path)
        if not record_held:
            return self.chain_stats(k)
        held: list[HandoffState] = []
        done = 0
        need = {}  # held-back states each operator's measurement needs at the target in force for round k
        for op in self.run.operators:
            t = self.target(op, self.skill(op), before=k)
            need[op] = episodes_needed(max(0.5, min(t, 0.99)), self.per_skill[op].precision(t))
        chains: dict = _no_chains()
        while True:
            batch = cfg.heldback_episodes if done == 0 else min(HELDBACK_BATCH, cfg.max_heldback_episodes - done)
            states, stats = collect_handoffs(self.checked, skills, tasks, batch, "closed",
                                             first_seed=_round_seed(k) + 5_000 + done)
            chains = _add_chains(chains, stats)
            held += states
            done += batch
            counts = {op: sum(h.operator == op for h in held) for op in self.checked.domain.operators}
            short = [op for op in self.run.operators if 0 < counts[op] < need[op]]
            if not short or done >= cfg.max_heldback_episodes:
                break
        save_pool(held_path, held, self.checked.spec_hash(),
                  {"round": k, "held_back": True, "episodes": done, "chains": chains})
        self._forget(held_path)
        self.log(f"[seed {self.run.seed}] round {k} hand-offs: " + ", ".join(
            f"{op} {len(self._states(train_path, op))} to train, {counts[op]} held back" for op in self.run.operators))
        return self.chain_stats(k)

    def _forget(self, path: Path) -> None:
        """Drop what was read of the pool at `path`: it was written again."""
        self._pool_headers.pop(path, None)
        self._pool_ids.pop(path, None)
        self._pool_cache = {key: v for key, v in self._pool_cache.items() if key[0] != path}

    def _counts_first_tries(self, path: Path) -> bool:
        """Whether the pool at `path` counts what the chains' measure needs: pools of older releases lack the
        first tries, which only a chain target counted at the first try uses."""
        if not self.cfg.chain_target or self.cfg.chain_measure != "first_try":
            return True
        info = self._pool_info(path)
        return "first_try_wins" in ((info.get("chains") or {}) if info.get("held_back") else info)

    def chain_stats(self, k: int) -> dict:
        """How the skills chained in the episodes that recorded round k's hand-offs, training and held-back
        together, as `chain_measure` counts them: {"success": {task: rate}, "episodes": {task: n},
        "failed_by": {task: {operator: episodes}}}, and both measures' rates ("solved", "first_try"; the first
        try's rates are missing from pools recorded before they were counted)."""
        train_path, held_path = pool_paths(self.out, k)
        train = self._pool_info(train_path)
        held = self._pool_info(held_path).get("chains") or {}
        total = _add_chains(_add_chains(_no_chains(), train), held)
        episodes = dict(sorted(total["episodes"].items()))
        rates = {m: {t: round(total[w][t] / n, 4) for t, n in episodes.items() if n and t in total[w]}
                 for m, w in (("solved", "wins"), ("first_try", "first_try_wins"))}
        first = self.cfg.chain_measure == "first_try" and len(rates["first_try"]) == len(rates["solved"])
        return {"success": rates["first_try" if first else "solved"], "episodes": episodes,
                "failed_by": total["first_try_failed_by" if first else "failed_by"],
                "measure": "first_try" if first else "solved", **rates}

    def chains_met(self, k: int) -> bool:
        """Whether every training task's chains in round k's recording meet `chain_target` (never when it is 0,
        nor before the first recording)."""
        t = self.cfg.chain_target
        if not t or k < 1:
            return False
        success = self.chain_stats(k)["success"]
        return bool(success) and all(rate >= t - 1e-12 for rate in success.values())

    def _raise(self, op: str, rec: dict, k: int, samples: Measurement, held: Measurement | None) -> dict | None:
        """The chains' rule after round k − 1: a raised target for `op` when a training task's chains in round
        k's recording fall short of `chain_target` and `op` is blamed for a large share of its failed episodes;
        None otherwise (or when its target cannot rise further)."""
        cfg = self.cfg
        if not cfg.chain_target or self._steps(op, rec) >= self.per_skill[op].budget:  # it cannot train on
            return None
        chains = self.chain_stats(k)
        why = None
        for task, rate in chains["success"].items():
            blamed = chains["failed_by"].get(task) or {}
            if rate >= cfg.chain_target - 1e-12 or not blamed.get(op):
                continue
            if blamed[op] >= max(1.0, 0.5 * max(blamed.values())):
                how = "at the first try " if chains.get("measure") == "first_try" else ""
                why = (f"{task} chained {100 * rate:.0f}% {how}(target {100 * cfg.chain_target:.0f}%), {op} failing "
                       f"{blamed[op]} of its {sum(blamed.values())} blamed failures in "
                       f"{chains['episodes'][task]} episodes")
                break
        if why is None:
            return None
        rate = min(samples.rate, held.rate if held is not None else 1.0)
        new = round(min(cfg.max_target, 1 - (1 - rate) / 2), 4)
        if new <= self.target(op, rec, before=k) + 1e-9:
            return None
        return {"round": k, "target": new, "why": why}

    # ---- measurements
    def _measure(self, op: str, rec: dict, pool: Path | None, target: float, give_up: bool) -> Measurement:
        """A cached measurement of `op`'s skill as it stands, from samples (no pool) or held-back states, to the
        precision `target` asks for (`RecipeConfig.precision`); one that gives up does so once the interval lies
        under `target`."""
        from sicdsl.learning.skillset import load_skills

        steps = self._steps(op, rec)
        if pool is not None and pool not in self._pool_ids:
            self._pool_ids[pool] = hashlib.sha256(pool.read_bytes()).hexdigest()[:16]
        pool_id = "" if pool is None else self._pool_ids[pool]
        half = self.per_skill[op].precision(target)
        key = f"{steps}|{pool_id}|{half}|{target if give_up else 'full'}"
        cached = rec["measurements"].get(key)
        if cached is not None:
            return Measurement.from_json(cached)
        policy = load_skills({op: self.out / op}, self.checked)[op]
        states = self._states(pool, op) if pool is not None else None
        m = measure_skill(self.checked, op, policy, handoff=states, half_width=half, target=target,
                          give_up=give_up, max_episodes=self.cfg.max_measure_episodes, env_cache=self._envs)
        rec["measurements"][key] = m.to_json()
        self._save_skill(rec)
        return m

    def measure_after(self, op: str, k: int) -> dict:
        """Measure `op` after round k − 1 from samples and from round k's held-back hand-offs; set its status."""
        _, held_path = pool_paths(self.out, k)
        c, rec = self.per_skill[op], self.skill(op)
        has_held = bool(self._states(held_path, op))

        def measured(t: float) -> tuple[Measurement, Measurement | None]:
            return (self._measure(op, rec, None, t, give_up=False),
                    self._measure(op, rec, held_path, t, give_up=False) if has_held else None)

        # measured to the precision of the target it trained to; a target raised now may ask for more
        # decided afresh from this round's files when the job runs again (after a kill), never raised twice
        rec["raised"] = [e for e in rec.get("raised") or [] if e["round"] < k]
        trained_to = self.target(op, rec)
        samples, held = measured(trained_to)
        raised = self._raise(op, rec, k, samples, held)
        rec["raised"] += [raised] if raised else []
        target = self.target(op, rec)
        if c.precision(target) < c.precision(trained_to) - 1e-12:
            samples, held = measured(target)
        rec["samples"], rec["handoffs"] = samples.to_json(), held.to_json() if held else None

        chains_met = self.chains_met(k)

        def meets(t: float) -> bool:
            return samples.meets(t) and (held is None or held.meets(t) or chains_met)

        rec["met_base"] = meets(c.target)
        rec["judged_by_chains"] = bool(held is not None and chains_met and not held.meets(target))
        if meets(target):
            rec["status"] = "met"
        elif self._steps(op, rec) >= c.budget:
            rec["status"] = "met" if rec["met_base"] else "missed"
        else:
            rec["status"] = "pending"
        self._save_skill(rec)
        self.log(f"[seed {self.run.seed}] after round {k - 1} {op}: from samples {samples}, from hand-offs "
                 f"{held if held is not None else 'none recorded'}: {rec['status']}"
                 + (f"; target raised to {100 * raised['target']:.1f}%: {raised['why']}" if raised else ""))
        return rec


def _no_chains() -> dict:
    return {"episodes": {}, "wins": {}, "failed_by": {}, "first_try_wins": {}, "first_try_failed_by": {}}


def _add_blame(blamed: dict, stats: dict, key: str, task: str) -> None:
    """Add the episodes `stats[key][task]` blames on each operator to `blamed`."""
    for op, m in ((stats.get(key) or {}).get(task) or {}).items():
        blamed[op] = blamed.get(op, 0) + m


def _add_chains(total: dict, stats: dict) -> dict:
    """`total` with the chain statistics of `stats` (collect_handoffs' or a pool's) added, task by task. A task
    whose first tries one of them lacks (a pool recorded before they were counted) has none in the sum."""
    out = {k: {t: dict(v) if isinstance(v, dict) else v for t, v in total.get(k, {}).items()} for k in _no_chains()}
    for task, n in (stats.get("episodes") or {}).items():
        wins = (stats.get("wins") or {}).get(task)
        if wins is None:  # a pool recorded before wins were kept
            wins = round((stats.get("success") or {}).get(task, 0.0) * n)
        first = (stats.get("first_try_wins") or {}).get(task)
        if first is None or (out["episodes"].get(task) and task not in out["first_try_wins"]):
            out["first_try_wins"].pop(task, None)
            out["first_try_failed_by"].pop(task, None)
        else:
            out["first_try_wins"][task] = out["first_try_wins"].get(task, 0) + first
            _add_blame(out["first_try_failed_by"].setdefault(task, {}), stats, "first_try_failed_by", task)
        out["episodes"][task] = out["episodes"].get(task, 0) + n
        out["wins"][task] = out["wins"].get(task, 0) + wins
        _add_blame(out["failed_by"].setdefault(task, {}), stats, "failed_by", task)
    for k in ("failed_by", "first_try_failed_by"):
        out[k] = {t: dict(sorted(v.items())) for t, v in sorted(out[k].items())}
    return out


_CHECKED: dict[str, CheckedSpec] = {}


def run_job(run: RunSpec, job: Job) -> dict:
    """Do one job of a staged run (in a worker: the spec is checked once per process)."""
    if run.spec_path not in _CHECKED:
        from sicdsl.language.checker import check_spec

        _CHECKED[run.spec_path] = check_spec(run.spec_path)
    return SkillWork(_CHECKED[run.spec_path], run).do(job)


# ---- the stages of one seed ---------------------------------------------------------------------------------------
class SeedRun:
    """The stages of one seed's staged run: which jobs come next, and what their results decide.

    Stages of round k: train each pending skill; record round k+1's hand-offs; measure every skill; decide
    (the pending skills train on in round k+1, or the run ends). A resumed run starts at its round's training
    stage: the jobs already done return at once.
    """

    def __init__(self, checked: CheckedSpec, run: RunSpec, log: Callable[[str], None] | None = None):
        self.checked, self.run, self.log = checked, run, log or print
        self.out = Path(run.out)
        self.cfg = run.recipe_config
        self.work = SkillWork(checked, run, self.log)
        self.failed: tuple[Job, str] | None = None
        marker = self.out / OVERWRITING
        if run.overwrite or marker.exists():  # the previous run's decisions go; its runs are replaced at their
            # first chunk. The marker makes a kill in the middle of this redo it on --resume, rather than leave
            # some of the previous run's skill states to be resumed as this run's.
            self.out.mkdir(parents=True, exist_ok=True)
            marker.touch()
            for p in (self.out / STATE_NAME, self.out / SKILL_STATES, self.out / POOLS):
                if p.is_dir():
                    shutil.rmtree(p)
                elif p.exists():
                    p.unlink()
            for op in run.operators:  # recorded, so that a resume replaces them too
                if (self.out / op).is_dir() and any((self.out / op).iterdir()):
                    self.work._save_skill(dataclasses.asdict(SkillResult(op, replaces=True)))
            marker.unlink()
        fresh = not (self.out / STATE_NAME).exists()
        self.state = self._load_state()
        self.state.pop("finished", None)  # a resumed run is finished again when it ends (--rounds 8 goes on)
        self.skills = {op: self.work.skill(op) for op in run.operators}
        if fresh:
            self.state["trains"] = {"0": [op for op in run.operators if self.skills[op]["status"] == "pending"]}
        self.stage, self._waiting = "train", set()
        self._pending_jobs = self._stage_jobs()

    def _load_state(self) -> dict:
        fresh = {"format": STATE_FORMAT, "spec_hash": self.checked.spec_hash(), "seed": self.run.seed,
                 "operators": list(self.run.operators), "config": dict(self.run.config), "round": 0, "chains": {}}
        state = _read_json(self.out / STATE_NAME, "recipe state")
        if state is None:
            return fresh
        if state.get("format") != STATE_FORMAT:
            raise RecipeError(f"{self.out / STATE_NAME} is not a sicdsl recipe state; pass --overwrite to start again")
        if state.get("seed") != self.run.seed or sorted(state.get("operators", [])) != sorted(self.run.operators):
            raise RecipeError(f"{self.out} holds the staged run of seed {state.get('seed')} for "
                              f"{', '.join(state.get('operators', []))}, not of seed {self.run.seed} for "
                              f"{', '.join(self.run.operators)}; resume it with the same --skills, or use another --out")
        if state.get("spec_hash") != self.checked.spec_hash():
            self.log(f"note: {self.run.spec_path} changed since {self.out} was started; the skills' own checks "
                     "decide whether their runs continue")
            state["spec_hash"] = self.checked.spec_hash()
        now, before = dict(self.run.config), state.get("config") or {}
        defaults = dataclasses.asdict(RecipeConfig())  # a field the run predates had its default
        changed = [f"{k} {before.get(k, defaults.get(k))} -> {v}" for k, v in now.items()
                   if before.get(k, defaults.get(k)) != v]
        if changed:  # a resumed run decides with the settings it was resumed with (--rounds 8, --chain-target 99%)
            self.log(f"note: the recipe's settings changed since {self.out} was started: {', '.join(changed)}")
            state.setdefault("config_changes", []).append(changed)
            state["config"] = now
        return state

    def _save(self) -> None:
        self.state["skills"] = {op: {k: v for k, v in rec.items() if k != "measurements"}
                                for op, rec in self.skills.items()}
        _save_json(self.out / STATE_NAME, self.state)

    @property
    def round(self) -> int:
        return self.state["round"]

    @property
    def finished(self) -> bool:
        return self.stage == "done" or self.failed is not None

    def _stage_jobs(self) -> list[Job]:
        k, seed = self.round, self.run.seed
        if self.stage == "train":
            listed = (self.state.get("trains") or {}).get(str(k))  # decided when the round was entered
            ops = listed if listed is not None else [op for op in self.run.operators
                                                     if self.skills[op]["status"] == "pending"]
            return [Job("train", seed, k, op) for op in ops]
        if self.stage == "record":
            return [Job("record", seed, k + 1)]
        if self.stage == "measure":
            return [Job("measure", seed, k + 1, op) for op in self.run.operators]
        return []

    def ready(self) -> list[Job]:
        """The jobs that can start now (each returned once)."""
        if self.finished:
            return []
        jobs, self._pending_jobs = self._pending_jobs, []
        if jobs and not (self.out / STATE_NAME).exists():  # saved before its first job runs: a run killed
            self._save()  # in its first training is resumed; one refused before any job was handed out is not kept
        self._waiting |= set(jobs)
        return jobs

    def done(self, job: Job, result: dict) -> None:
        """Take a finished job's result; when its stage is complete, move to the next."""
        self._waiting.discard(job)
        if job.kind == "record":
            self.state["chains"][str(job.round)] = result["success"]
            self.state.setdefault("chain_episodes", {})[str(job.round)] = result["episodes"]
            self.state.setdefault("chain_failures", {})[str(job.round)] = result["failed_by"]
            self.state.setdefault("chain_rates", {})[str(job.round)] = {m: result.get(m) or {}
                                                                        for m in ("solved", "first_try")}
            self.state.setdefault("chain_measures", {})[str(job.round)] = result.get("measure", "solved")
        else:
            self.skills[job.operator] = result
        self._save()
        while not self._waiting and not self.finished:
            self._advance()
            if self._pending_jobs or self.finished:
                break

    def fail(self, job: Job, error: str) -> None:
        """A job failed (after its retries): this seed's later jobs are skipped."""
        self._waiting.discard(job)
        self.failed = (job, error)

    def _advance(self) -> None:
        if self.stage == "train":
            self.stage = "record"
        elif self.stage == "record":
            self.stage = "measure"
        elif self.stage == "measure":
            k = self.round
            pending = [op for op in self.run.operators if self.skills[op]["status"] == "pending"]
            if not pending or k + 1 >= self.cfg.max_rounds:
                for op in pending:  # out of rounds: judged by its own target (a raised one only serves the chains)
                    self.skills[op]["status"] = "met" if self.skills[op].get("met_base") else "missed"
                    self.work._save_skill(self.skills[op])
                self.stage = "done"
                self.state["finished"] = True
                self._save()
                self._stamp_manifests()
                return
            # the round's trainees are kept with it: a run killed while the next round's measurements change
            # statuses resumes training exactly these
            self.state.setdefault("trains", {})[str(k + 1)] = pending
            self.state["round"] = k + 1
            self._save()
            self.stage = "train"
            self.log(f"[seed {self.run.seed}] round {k + 1}: {', '.join(pending)} train on from the hand-off states "
                     f"of the round {k} skills")
        self._pending_jobs = self._stage_jobs()

    def start(self) -> None:
        """Skip the stages with no jobs (a train stage with every skill done) before the first `ready`."""
        if not self._pending_jobs:
            while not self._pending_jobs and not self.finished:
                self._advance()

    def results(self) -> dict[str, SkillResult]:
        return {op: SkillResult(**self.skills[op]) for op in self.run.operators}

    def _last_recorded(self, key: str) -> dict:
        """The entry of the last recorded round in state[key] (rounds are its keys), sorted by task."""
        recorded = self.state.get(key) or {}
        return dict(sorted(recorded[max(recorded, key=int)].items())) if recorded else {}

    def chains(self) -> dict[str, float]:
        """The training tasks' success as the chains' measure counts it (`chain_measure`; `chain_rates` has both),
        when the hand-offs were last recorded: with the final skills once the run is done (what the skills' own
        measurements do not show: their failures compound)."""
        return self._last_recorded("chains")

    def chain_rates(self) -> dict[str, dict[str, float]]:
        """Both measures of the chains when the hand-offs were last recorded: {"solved": {task: rate},
        "first_try": {task: rate}} (empty for a run recorded before they were kept)."""
        return self._last_recorded("chain_rates")

    def chain_measure(self) -> str:
        """The measure `chains()` counts by: the configured one, or `solved` where the last recording's pools
        predate the first tries."""
        recorded = self.state.get("chain_measures") or {}
        return recorded[max(recorded, key=int)] if recorded else self.cfg.chain_measure

    def chain_episodes(self) -> dict[str, int]:
        """Episodes per task behind `chains()`."""
        return self._last_recorded("chain_episodes")

    def short_chains(self) -> dict[str, float]:
        """The training tasks whose last chains lie under the chain target (none when it is 0)."""
        t = self.cfg.chain_target
        return {task: rate for task, rate in self.chains().items() if t and rate < t - 1e-12}

    def _stamp_manifests(self) -> None:
        """Write each skill's measured success and the recipe's verdict into its manifest."""
        from sicdsl.learning.skillset import read_manifest

        for op in self.run.operators:
            path = self.out / op / "manifest.json"
            manifest = read_manifest(path)
            if manifest is None:
                continue
            rec = self.skills[op]
            manifest["measured"] = {"target": self.work.per_skill[op].target, "raised": rec.get("raised") or [],
                                    "status": rec["status"],
                                    "samples": rec["samples"], "handoffs": rec["handoffs"],
                                    "rounds": [{k: r[k] for k in ("round", "start", "end", "stopped")} for r in rec["rounds"]]}
            text = json.dumps(manifest, indent=1, default=str).encode()
            atomic_write(path, lambda f, t=text: f.write(t))


def summary_table(results: dict[int, dict[str, SkillResult]], targets: dict[str, float]) -> str:
    """One row per seed and skill: steps, rounds, target (with the raises the chains' rule made), success from
    samples and from hand-offs, verdict on its own target."""
    def fmt(m: dict | None) -> str:
        return str(Measurement.from_json(m)) if m else "-"

    def pct(x: float) -> str:
        return f"{100 * x:.1f}".rstrip("0").rstrip(".") + "%"

    rows = [("seed", "skill", "steps", "rounds", "target", "from samples", "from hand-offs", "result")]
    for seed, per_op in results.items():
        for op, r in per_op.items():
            verdict = "at target" if r.status == "met" else f"MISSED {pct(targets[op])}"
            if r.status == "met" and r.judged_by_chains:
                verdict += " (hand-offs judged by the chains)"
            target = pct(targets[op]) + "".join(f" > {pct(e['target'])}" for e in r.raised)  # raised for the chains
            rows.append((str(seed), op, str(r.steps), str(len(r.rounds)), target, fmt(r.samples), fmt(r.handoffs),
                         verdict))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows)


__all__ = ["Job", "RunSpec", "SkillWork", "SeedRun", "SkillResult", "RecipeError", "run_job", "summary_table",
           "pool_paths", "recipe_owns", "STATE_NAME"]
