"""The staged recipe: train a whole skill set that chains, in rounds decided by measured success.

Round 0 trains every skill from L⁻¹ samples of its initial set. Each round ends by chaining the skills as
they stand on the training tasks (closed loop) and recording where each operator is invoked: the hand-off
states. Part of them trains the next round, the rest is held back. Every skill is then measured, from fresh
L⁻¹ samples and from the held-back hand-off states, each to a Wilson 95 % interval of ± `half_width`; a skill
at the target on both is done, the others train on in the next round with `handoff_fraction` of their
episodes starting from the hand-off states. Round k of a skill thus uses hand-offs recorded with the round
k−1 skills of every operator (plans repeat operators: the dependencies are between (operator, round)).
A skill that is done is measured again after every later round (its hand-offs change when the skills before
it do) and trains on if it dropped under the target.

Within a round a skill trains in chunks of `check_every` env steps; after each chunk a quick check (which
gives up after 20 episodes when the interval lies under the target) decides whether it stops: at the target,
at its round's steps, at its budget, or when its success has stalled for `stall_steps`.

Everything a run decides is kept in SEED_DIR/recipe.json and every stage is idempotent: a training chunk
resumes from its checkpoint, a pool that exists on disk is complete (written atomically), a measurement is
cached by the skill's env steps and its starts. A run killed anywhere (kill -9 too) and started again with
`--resume` takes the same decisions and ends with the same skills as one that was never interrupted.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from compilers.dmc.handoff import HandoffState, load_pool, save_pool
from sicdsl.chaining.handoff import DEFAULT_FIRST_SEED, collect_handoffs
from sicdsl.checked import CheckedSpec
from sicdsl.errors import SicError
from sicdsl.fileio import atomic_write
from sicdsl.learning.measure import Measurement, episodes_needed, measure_skill
from sicdsl.learning.schedule import RecipeConfig

STATE_NAME = "recipe.json"
STATE_FORMAT = "sicdsl-recipe-1"
POOLS = "pools"
HELDBACK_BATCH = 25
"""Held-back episodes recorded at a time when an operator has too few held-back states to measure."""


class RecipeError(SicError):
    """A staged run that cannot go on (its state file is of another spec, a skill to chain is missing)."""


@dataclass
class SkillResult:
    """Where one skill of the set stands."""

    operator: str
    steps: int = 0
    started: bool = False
    """Whether this run has begun training it (a run it replaces with --overwrite does not count)."""
    status: str = "pending"
    """'pending' (trains in the next round), 'met' (at the target on both starts), 'missed' (out of budget or
    rounds below the target)."""
    rounds: list[dict] = field(default_factory=list)
    """One entry per round it trained in: round, start and end steps, why it stopped."""
    samples: dict | None = None
    """The last full measurement from fresh L⁻¹ samples (Measurement.to_json)."""
    handoffs: dict | None = None
    """The last full measurement from held-back hand-off states, None where the chains never invoked it."""


def _round_seed(k: int) -> int:
    """First episode seed of the chains that record round k's hand-off states (held-back ones from +5000)."""
    return DEFAULT_FIRST_SEED + 10_000 * k


class Recipe:
    """The staged training of one seed's skill set into `out` (OUT/<operator>/, pools/, recipe.json)."""

    def __init__(self, checked: CheckedSpec, spec_path: str, seed: int, out: Path, operators: list[str],
                 library: dict[str, Path], config: RecipeConfig, overrides: list[str] | None = None,
                 progress: bool = True, overwrite: bool = False, log: Callable[[str], None] | None = None):
        from sicdsl.learning.skillset import spec_recipe_config

        self.checked, self.spec_path, self.seed, self.out = checked, spec_path, seed, Path(out)
        self.operators, self.library, self.cfg = list(operators), dict(library), config
        self.per_skill = {op: spec_recipe_config(checked, op, config) for op in self.operators}
        self.overrides, self.progress, self.overwrite = list(overrides or []), progress, overwrite
        self.log = log or print
        self.state = self._load_state()
        self._envs: dict = {}
        self._pool_cache: dict[Path, list[HandoffState]] = {}

    # ---- state ----------------------------------------------------------------------------------------
    @property
    def state_path(self) -> Path:
        return self.out / STATE_NAME

    def _load_state(self) -> dict:
        fresh = {"format": STATE_FORMAT, "spec_hash": self.checked.spec_hash(), "seed": self.seed,
                 "operators": self.operators, "config": dataclasses.asdict(self.cfg), "round": 0,
                 "skills": {op: dataclasses.asdict(SkillResult(op)) for op in self.operators},
                 "chains": {}, "measurements": {}}
        if self.overwrite or not self.state_path.exists():
            return fresh
        try:
            state = json.loads(self.state_path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            raise RecipeError(f"{self.state_path} is not a readable recipe state; pass --overwrite to start the "
                              "set again (the skills' checkpoints are replaced)") from None
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
            raise RecipeError(f"{self.state_path} is not a sicdsl recipe state; pass --overwrite to start again")
        if state.get("seed") != self.seed or sorted(state.get("operators", [])) != sorted(self.operators):
            raise RecipeError(f"{self.out} holds the staged run of seed {state.get('seed')} for "
                              f"{', '.join(state.get('operators', []))}, not of seed {self.seed} for "
                              f"{', '.join(self.operators)}; resume it with the same --skills, or use another --out")
        if state.get("spec_hash") != self.checked.spec_hash():
            self.log(f"note: {self.spec_path} changed since {self.out} was started; the skills' own checks decide "
                     "whether their runs continue")
            state["spec_hash"] = self.checked.spec_hash()
        return state

    def _save(self) -> None:
        text = json.dumps(self.state, indent=1, sort_keys=True).encode()
        atomic_write(self.state_path, lambda f: f.write(text))

    def skill(self, op: str) -> dict:
        return self.state["skills"][op]

    # ---- the rounds -----------------------------------------------------------------------------------
    def run(self) -> dict[str, SkillResult]:
        """Train until every skill meets its target or is out of budget or rounds; the results per skill."""
        self.out.mkdir(parents=True, exist_ok=True)
        cfg = self.cfg
        while True:
            k = self.state["round"]
            pool = self.pool_paths(k) if k else None
            for op in self.operators:
                if self.skill(op)["status"] == "pending":
                    self._train_round(op, k, pool)
            self._record_pools(k + 1)
            self._measure_all(k + 1)
            pending = [op for op in self.operators if self.skill(op)["status"] == "pending"]
            if not pending or k + 1 >= cfg.max_rounds:
                for op in pending:
                    self.skill(op)["status"] = "missed"
                self.state["finished"] = True
                self._save()
                self._stamp_manifests()
                return {op: SkillResult(**self.skill(op)) for op in self.operators}
            self.state["round"] = k + 1
            self._save()
            self.log(f"[seed {self.seed}] round {k + 1}: {', '.join(pending)} train on from the hand-off states "
                     f"of the round {k} skills")

    def _steps(self, op: str) -> int:
        from sicdsl.learning.skillset import read_manifest

        if not self.skill(op).get("started"):  # a run this recipe has not started (or replaces) has no steps yet
            return 0
        return int((read_manifest(self.out / op / "manifest.json") or {}).get("steps") or 0)

    def _train_round(self, op: str, k: int, pool: tuple[Path, Path] | None) -> None:
        """Train `op` within round `k` until its target, its round's steps, its budget, or a stall."""
        from sicdsl.learning.skillset import train_skill

        c = self.per_skill[op]
        rec = self.skill(op)
        rounds = rec["rounds"]
        if not rounds or rounds[-1]["round"] != k:
            rounds.append({"round": k, "start": self._steps(op), "end": None, "stopped": None, "checks": []})
            self._save()
        entry = rounds[-1]
        if entry["stopped"]:
            return
        train_pool, held_pool = pool or (None, None)
        train_states = self._states(train_pool, op) if train_pool else []
        held_states = self._states(held_pool, op) if held_pool else []
        cap = min(c.budget, entry["start"] + c.round_steps)
        best, best_at = -1.0, entry["start"]
        for chk in entry["checks"]:  # a resumed round remembers its progress
            if chk["samples"] > best + c.stall_gain:
                best, best_at = chk["samples"], chk["steps"]
        steps = self._steps(op)
        stopped = None
        while stopped is None:
            checked_at = entry["checks"][-1]["steps"] if entry["checks"] else entry["start"]
            if steps > checked_at:  # the chunk just trained (also one trained before a kill) is checked first
                quick = self._measure(op, None, c, give_up=True)
                quick_h = (self._measure(op, held_pool, c, give_up=True)
                           if held_states and quick.meets(c.target) else None)
                entry["checks"].append({"steps": steps, "samples": round(quick.rate, 4),
                                        "handoffs": None if quick_h is None else round(quick_h.rate, 4)})
                rec["steps"] = steps
                self.log(f"[seed {self.seed}] round {k} {op}: {steps} steps, from samples {quick}"
                         + (f", from hand-offs {quick_h}" if quick_h is not None else ""))
                if quick.meets(c.target) and (not held_states or (quick_h is not None and quick_h.meets(c.target))):
                    stopped = "target"
                elif quick.rate > best + c.stall_gain:
                    best, best_at = quick.rate, steps
                elif steps - best_at >= c.stall_steps:
                    stopped = "stalled"
                self._save()
                continue
            if steps >= cap:
                stopped = "budget" if steps >= c.budget else "round steps"
                break
            started = rec.get("started", False)
            if not started:  # saved before it trains: a run killed in its first chunk resumes it
                rec["started"] = True
                self._save()
            train_skill(self.checked, self.spec_path, op, min(cap, (steps // c.check_every + 1) * c.check_every),
                        self.seed, self.out, self.overrides, resume=started, progress=self.progress,
                        handoff=train_pool if train_states else None, handoff_fraction=c.handoff_fraction,
                        overwrite=self.overwrite and not started, leg=f"round {k}")
            steps = self._steps(op)
        entry.update(end=steps, stopped=stopped)
        rec["steps"] = steps
        self._save()

    # ---- hand-off pools ---------------------------------------------------------------------------------
    def pool_paths(self, k: int) -> tuple[Path, Path]:
        """(training, held-back) pools of round k: recorded with the skills at the end of round k − 1."""
        return self.out / POOLS / f"round{k}.npz", self.out / POOLS / f"round{k}_heldback.npz"

    def _states(self, path: Path, op: str | None = None) -> list[HandoffState]:
        if path not in self._pool_cache:
            self._pool_cache[path] = load_pool(path)[1]
        states = self._pool_cache[path]
        return states if op is None else [h for h in states if h.operator == op]

    def _chained_skills(self) -> dict:
        from sicdsl.learning.skillset import load_skills

        paths = {op: (self.out / op if op in self.operators else self.library[op]) for op in self.checked.domain.operators}
        missing = [op for op, p in paths.items() if not (p / "policy.pt").exists()]
        if missing:
            raise RecipeError(f"chaining the skills needs a skill for {', '.join(missing)}: no trained skill serves it; "
                              "train it too (leave out --skills)")
        return load_skills(paths, self.checked)

    def _tasks(self) -> list[str]:
        d = self.checked.domain
        return sorted({t for op in d.operators for t in d.training_tasks_of(op)})

    def _record_pools(self, k: int) -> None:
        """Record round k's hand-off states with the skills as they stand (skipped when both pools exist)."""
        train_path, held_path = self.pool_paths(k)
        if train_path.exists() and held_path.exists():
            return
        cfg, tasks = self.cfg, self._tasks()
        if not tasks:
            raise RecipeError("the spec marks no task `training`: the skills cannot be chained to record hand-offs")
        skills = self._chained_skills()
        self.log(f"[seed {self.seed}] recording the hand-offs of round {k}: {cfg.handoff_episodes} + "
                 f"{cfg.heldback_episodes} held-back closed-loop episodes per task ({', '.join(tasks)})")
        if not train_path.exists():
            states, stats = collect_handoffs(self.checked, skills, tasks, cfg.handoff_episodes, "closed",
                                             first_seed=_round_seed(k), log=self.log)
            save_pool(train_path, states, self.checked.spec_hash(), {"round": k, **stats})
            self.state["chains"][str(k)] = stats["success"]
            self._save()
        held: list[HandoffState] = []
        done = 0
        need = episodes_needed(max(0.5, min(self.cfg.target, 0.99)), cfg.half_width)
        while True:
            batch = cfg.heldback_episodes if done == 0 else min(HELDBACK_BATCH, cfg.max_heldback_episodes - done)
            states, _ = collect_handoffs(self.checked, skills, tasks, batch, "closed",
                                         first_seed=_round_seed(k) + 5_000 + done)
            held += states
            done += batch
            counts = {op: sum(h.operator == op for h in held) for op in self.operators}
            short = [op for op, n in counts.items() if 0 < n < need]
            if not short or done >= cfg.max_heldback_episodes:
                break
        save_pool(held_path, held, self.checked.spec_hash(), {"round": k, "held_back": True, "episodes": done})
        self.log(f"[seed {self.seed}] round {k} hand-offs: " + ", ".join(
            f"{op} {len(self._states(train_path, op))} to train, {counts[op]} held back" for op in self.operators))

    # ---- measurements -------------------------------------------------------------------------------------
    def _measure(self, op: str, pool: Path | None, c: RecipeConfig, give_up: bool) -> Measurement:
        """A cached measurement of `op`'s skill as it stands, from samples (no pool) or held-back states."""
        from sicdsl.learning.skillset import load_skills

        steps = self._steps(op)
        pool_id = "" if pool is None else hashlib.sha256(pool.read_bytes()).hexdigest()[:16]
        key = f"{op}|{steps}|{pool_id}|{self.cfg.half_width}|{c.target if give_up else 'full'}"
        cached = self.state["measurements"].get(key)
        if cached is not None:
            return Measurement.from_json(cached)
        policy = load_skills({op: self.out / op}, self.checked)[op]
        states = self._states(pool, op) if pool is not None else None
        m = measure_skill(self.checked, op, policy, handoff=states, half_width=self.cfg.half_width, target=c.target,
                          give_up=give_up, max_episodes=self.cfg.max_measure_episodes, env_cache=self._envs)
        self.state["measurements"][key] = m.to_json()
        self._save()
        return m

    def _measure_all(self, k: int) -> None:
        """Measure every skill after round k − 1 from samples and from round k's held-back hand-offs."""
        _, held_path = self.pool_paths(k)
        for op in self.operators:
            c, rec = self.per_skill[op], self.skill(op)
            samples = self._measure(op, None, c, give_up=False)
            held = self._measure(op, held_path, c, give_up=False) if self._states(held_path, op) else None
            rec["samples"], rec["handoffs"] = samples.to_json(), held.to_json() if held else None
            met = samples.meets(c.target) and (held is None or held.meets(c.target))
            out_of_budget = self._steps(op) >= c.budget
            rec["status"] = "met" if met else ("missed" if out_of_budget else "pending")
            self.log(f"[seed {self.seed}] after round {k - 1} {op}: from samples {samples}, from hand-offs "
                     f"{held if held is not None else 'none recorded'}: {rec['status']}")
        self._save()

    def _stamp_manifests(self) -> None:
        """Write each skill's measured success and the recipe's verdict into its manifest."""
        from sicdsl.learning.skillset import read_manifest

        for op in self.operators:
            path = self.out / op / "manifest.json"
            manifest = read_manifest(path)
            if manifest is None:
                continue
            rec = self.skill(op)
            manifest["measured"] = {"target": self.per_skill[op].target, "status": rec["status"],
                                    "samples": rec["samples"], "handoffs": rec["handoffs"],
                                    "rounds": [{k: r[k] for k in ("round", "start", "end", "stopped")} for r in rec["rounds"]]}
            text = json.dumps(manifest, indent=1, default=str).encode()
            atomic_write(path, lambda f, t=text: f.write(t))


def summary_table(results: dict[int, dict[str, SkillResult]], targets: dict[str, float]) -> str:
    """One row per seed and skill: steps, rounds, success from samples and from hand-offs, verdict."""
    def fmt(m: dict | None) -> str:
        return str(Measurement.from_json(m)) if m else "-"

    rows = [("seed", "skill", "steps", "rounds", "from samples", "from hand-offs", "result")]
    for seed, per_op in results.items():
        for op, r in per_op.items():
            verdict = "at target" if r.status == "met" else f"MISSED {targets[op] * 100:.0f}%"
            rows.append((str(seed), op, str(r.steps), str(len(r.rounds)), fmt(r.samples), fmt(r.handoffs), verdict))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows)


__all__ = ["Recipe", "RecipeError", "SkillResult", "summary_table", "STATE_NAME"]

