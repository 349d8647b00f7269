"""Training one skill per operator, and finding and loading trained skill sets.

A skill set is a directory with one sub-directory per operator holding
`policy.pt` (actor + normalisers) and `manifest.json` (command, seed, steps,
spec hash, measured success). A directory of several seeds holds `seed<N>/`
skill sets and a `manifest.json` that names the default seed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import shlex
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from compilers.dmc.layout import goal_layout, observation_size
from compilers.dmc.skillspec import SkillStart, effect_literals
from sicdsl import ir
from sicdsl.checked import CheckedSpec
from sicdsl.errors import SicError
from sicdsl.fileio import atomic_write
from sicdsl.learning.identity import CONTENT_FORMAT, content_hash, skill_content, skill_hash
from sicdsl.planning.starts import NoStartsError, skill_starts, unfilled_context_slots

if TYPE_CHECKING:
    from compilers.dmc.curriculum import ReverseCurriculum
    from sicdsl.learning.ddpg_her import DDPGHERConfig

PACKAGE_SKILLS = Path(__file__).resolve().parents[1] / "skills"


class SkillSetError(SicError):
    pass


def _without_ask(pred: ir.Predicate) -> ir.Predicate:
    return pred.model_copy(update={"encoding": [e for e in pred.encoding if e.name != "ask"]})


def legacy_skill_hash(checked: CheckedSpec, op_name: str, starts=None) -> str:
    """The skill hash of releases up to 0.1, which also covered each start's position in its plan (so an
    operator that lengthens a training plan changed it); kept to resume runs and re-stamp skills recorded
    with it."""
    d = checked.domain
    op = d.operators[op_name]
    starts = starts if starts is not None else skill_starts(checked, op_name)
    op_s = ir.structure(op.model_copy(update={"side": []}))  # side effects are the planner's, not the MDP's
    tasks = sorted({st.task for st in starts})
    used = {pr for st in starts for pr, _, _ in st.literals} | {lit.atom.pred for lit in op.eff}
    text = repr(op_s) + "".join(repr(ir.structure(d.tasks[t])) for t in tasks)
    used |= {n for n in d.predicates if re.search(rf"\b{re.escape(n)}\b", text)}
    payload = {
        "operator": op_s,
        # `ask` is what a chain asks for, not what training draws from: it changes no skill
        "predicates": {n: ir.structure(_without_ask(d.predicates[n])) for n in sorted(used) if n in d.predicates},
        "types": {n: ir.structure(t) for n, t in sorted(d.types.items())},
        "settings": {n: ir.structure(p) for n, p in sorted(d.settings.items())},
        "tasks": {t: ir.structure(d.tasks[t]) for t in tasks},
        "starts": [(st.task, st.step, list(st.action), sorted(map(repr, st.literals))) for st in starts],
    }
    return hashlib.sha256(repr(payload).encode()).hexdigest()[:16]


def skill_dims(checked: CheckedSpec, op_name: str, starts: list[SkillStart] | None = None) -> dict:
    """The skill's observation and goal sizes and its goal encoding (what a trained policy must match), from
    the operator and the goal encodings alone: no plan, no scene. (`starts` is accepted and not needed.)"""
    op = checked.domain.operators[op_name]
    layout = goal_layout(checked.domain, effect_literals(op, {p.name: p.name for p in op.params}))
    return {"obs_dim": observation_size(op), "goal_dim": layout[-1]["slice"][1] if layout else 0,
            "goal_encoding": [{k: v for k, v in d.items() if k != "literal"} for d in layout]}


def skill_metadata(checked: CheckedSpec, op_name: str, starts=None) -> dict:
    """What a run records and a resume compares: hashes (and the content the skill hash is taken of, so that a
    mismatch can be named), operator, signature and dimensions."""
    op = checked.domain.operators[op_name]
    starts = starts if starts is not None else skill_starts(checked, op_name)
    content = skill_content(checked, op_name, starts)
    return {"spec_hash": checked.spec_hash(), "skill_hash": content_hash(content), "skill_format": CONTENT_FORMAT,
            "skill_content": content, "legacy_skill_hash": legacy_skill_hash(checked, op_name, starts),
            "operator": op_name, "signature": op.signature(), **skill_dims(checked, op_name, starts)}


def parse_overrides(items: list[str], base) -> object:
    """Apply `key=value` strings to a config dataclass, with a clear error for unknown keys or bad values."""
    changes = {}
    for it in items:
        if "=" not in it:
            raise SkillSetError(f"config override `{it}` is not of the form key=value")
        k, v = it.split("=", 1)
        changes[k.strip()] = v.strip()
    return apply_config(base, changes, "the command line")


def apply_config(base, changes: dict, where: str, elsewhere: frozenset[str] = frozenset()):
    """`base` with `changes` (values as strings or numbers) applied; keys in `elsewhere` belong to another
    config and are skipped, any other unknown key is an error naming it."""
    import ast

    fields = {f.name: f for f in dataclasses.fields(base)}
    out = {}
    for k, v in changes.items():
        if k == "episode_steps" or (k in elsewhere and k not in fields):
            continue  # episode_steps is read by the env; `elsewhere` by the other config
        if k not in fields:
            from sicdsl.diagnostics import did_you_mean

            known = set(fields) | set(elsewhere)
            raise SkillSetError(f"unknown training config field `{k}` in {where}{did_you_mean(k, known)}")
        cur = getattr(base, k)
        try:
            if isinstance(v, str):
                if isinstance(cur, bool):
                    val = v.lower() in ("1", "true", "yes")
                elif isinstance(cur, (int, float)) and not isinstance(cur, bool):
                    val = type(cur)(float(v)) if isinstance(cur, int) and float(v).is_integer() else float(v)
                elif isinstance(cur, tuple):
                    val = tuple(int(x) for x in ast.literal_eval(v if v.startswith("(") else f"({v},)"))
                else:
                    val = v
            else:
                val = type(cur)(v) if cur is not None and not isinstance(cur, tuple) else v
        except (ValueError, SyntaxError):
            raise SkillSetError(f"bad value `{v}` for training config field `{k}` in {where}") from None
        out[k] = val
    try:
        return dataclasses.replace(base, **out)
    except ValueError as e:  # a value the config itself refuses (RecipeConfig.chain_measure)
        raise SkillSetError(f"{e} (in {where})") from None


def _config_block(checked: CheckedSpec, op_name: str) -> dict:
    from sicdsl.language import groundings

    op = checked.domain.operators[op_name]
    return {p.name: (p.value if isinstance(p.value, str) else groundings.const_value(p.value)) for p in op.config}


def spec_config(checked: CheckedSpec, op_name: str, base):
    """The operator's `config { ... }` block applied to trainer config `base` (the recipe's per-skill fields,
    `sicdsl/learning/schedule.py`, are left to `spec_recipe_config`)."""
    from sicdsl.learning.schedule import PER_SKILL

    return apply_config(base, _config_block(checked, op_name), f"operator `{op_name}`'s config", frozenset(PER_SKILL))


def spec_recipe_config(checked: CheckedSpec, op_name: str, base):
    """The recipe settings of one operator's skill: `base` with the per-skill fields its `config { }` sets."""
    from sicdsl.learning.schedule import PER_SKILL

    block = _config_block(checked, op_name)
    return apply_config(base, {k: v for k, v in block.items() if k in PER_SKILL}, f"operator `{op_name}`'s config")


def train_skill(checked: CheckedSpec, spec_path: str, op_name: str, steps: int, seed: int, out: Path, overrides: list[str],
                resume: bool, progress: bool = True, handoff: Path | None = None, handoff_fraction: float = 0.5,
                overwrite: bool = False, leg: str | None = None, curriculum: str | None = None) -> dict:
    """Train (or resume) one operator's skill into OUT/<operator>/ and write its manifest.

    With `handoff` (a pool from `sicdsl handoff`), `handoff_fraction` of the episodes start from the states
    where chained skills invoked this operator; the pool's hash and size go into the manifest. `leg` names a
    stage of the staged recipe (`round 1`): successive calls of one leg, with the same command and pool, are
    one entry of the manifest's history. `curriculum` ('reverse' or 'none') sets the trainer config's
    `start_curriculum` (otherwise the spec's `config { }` or `--config start_curriculum=reverse` decide; a
    resume that changes it is the caller's decision, so it goes to train.log, not to the terminal):
    with 'reverse', part of the episodes start from a reverse start curriculum (compilers/dmc/curriculum.py),
    whose level is kept in the checkpoint and recorded in the manifest; evaluation starts from L⁻¹ samples.
    """
    from sicdsl.learning.ddpg_her import DDPGHERConfig, Trainer
    from sicdsl.runtime.env import make_env

    cfg = spec_config(checked, op_name, DDPGHERConfig(seed=seed))
    cfg = parse_overrides(overrides, cfg)
    if curriculum is not None:
        cfg = dataclasses.replace(cfg, start_curriculum=curriculum)
    reverse = start_curriculum(cfg)
    starts = skill_starts(checked, op_name)
    meta = skill_metadata(checked, op_name, starts)
    env_seeds = iter(range(seed * 1000, seed * 1000 + 10_000))
    pool, handoff_info = None, None
    if handoff is not None:
        from compilers.dmc.handoff import load_pool

        _, states = load_pool(handoff)
        pool = [h for h in states if h.operator == op_name]
        if not pool:
            raise SkillSetError(f"hand-off pool {handoff} holds no state where `{op_name}` was invoked")
        handoff_info = {"pool": str(handoff), "pool_sha256": hashlib.sha256(Path(handoff).read_bytes()).hexdigest()[:16],
                        "states": len(pool), "fraction": handoff_fraction,
                        "tasks": sorted({h.task for h in pool})}

    unfilled = unfilled_context_slots(checked, op_name, starts)
    if unfilled and not resume:  # said once, when the run starts
        print(f"warning: {op_name}: context slot(s) {', '.join(unfilled)} are empty in every training start; the skill "
              "learns nothing about them (they read 0 to it wherever a task fills them)", file=sys.stderr)

    def env_fn():
        return make_env(spec_path, skill=op_name, seed=next(env_seeds), fluents_in_info=False, checked=checked,
                        handoff=pool, handoff_fraction=handoff_fraction, curriculum=reverse)

    def eval_env_fn():  # evaluation measures from the skill's own starts, never from the curriculum's
        return make_env(spec_path, skill=op_name, seed=next(env_seeds), fluents_in_info=False, checked=checked,
                        handoff=pool, handoff_fraction=handoff_fraction)

    def check_env_fn():  # the curriculum's checks: every episode from its current level
        return make_env(spec_path, skill=op_name, seed=next(env_seeds), fluents_in_info=False, checked=checked,
                        curriculum=reverse.for_checks())

    t0 = time.time()
    run_dir = out / op_name
    with Trainer(env_fn, cfg, run_dir, meta, resume=resume, progress=progress, name=op_name, overwrite=overwrite,
                 eval_env_fn=eval_env_fn if reverse is not None else None, curriculum=reverse,
                 curriculum_env_fn=check_env_fn if reverse is not None else None,
                 decided=("start_curriculum",) if curriculum is not None else ()) as trainer:
        summary = train_with_notices(trainer, steps)
    prev = run_dir / "manifest.json"
    recorded = read_manifest(prev) if summary.get("nothing_to_do") else None
    if recorded is not None and recorded.get("steps") == summary.get("env_steps"):
        return {**recorded, "nothing_to_do": True}  # a resume past its steps trains nothing: its record stands
    # (a run stopped between its last checkpoint and its manifest, which still names fewer steps, is recorded now)
    if handoff_info is not None:
        handoff_info["pool"] = portable_path(handoff, run_dir)
    manifest = {
        "operator": op_name, "signature": meta["signature"], "spec": portable_path(spec_path, run_dir),
        "spec_hash": meta["spec_hash"], "skill_hash": meta["skill_hash"], "skill_format": meta["skill_format"],
        "skill_content": meta["skill_content"],
        "command": portable_command(sys.argv, run_dir), "versions": versions(),
        "seed": seed, "steps": summary.get("env_steps"), "t80": summary.get("t80"),
        "final_success": summary.get("final_success"), "wall_s": summary.get("wall_s", time.time() - t0),
        "config": dataclasses.asdict(cfg), "obs_dim": meta["obs_dim"], "goal_dim": meta["goal_dim"],
    }
    history, ported = [], []
    old = read_manifest(prev) if resume else None
    if old is not None:
        history = old.get("history", [])
        same_leg = old.get("command") == manifest["command"] and old.get("handoff") == handoff_info
        if not (same_leg and leg is not None and old.get("leg") == leg):  # a leg that continues adds no entry
            history = history + [{k: old.get(k) for k in ("command", "steps", "t80", "final_success", "handoff", "leg")
                                  if k != "leg" or old.get(k) is not None}]
        ported = old.get("ported", [])
    if handoff_info is not None:
        manifest["handoff"] = handoff_info
    if reverse is not None:
        manifest["curriculum"] = {"kind": cfg.start_curriculum, **reverse.state_dict()}
    if leg is not None:
        manifest["leg"] = leg
    if history:
        manifest["history"] = history  # the earlier legs of a resumed run, oldest first
    if ported:
        manifest["ported"] = ported  # the run was carried over a spec edit (sicdsl/learning/porting.py)
    text = json.dumps(manifest, indent=1, default=str).encode()
    atomic_write(prev, lambda f: f.write(text))  # a kill mid-write leaves the previous manifest, not half of one
    return manifest


def start_curriculum(cfg: DDPGHERConfig) -> ReverseCurriculum | None:
    """The start curriculum trainer config `cfg` asks for (`start_curriculum`, `curriculum_*` fields): a fresh
    `ReverseCurriculum` for 'reverse', None for 'none'; SkillSetError for another name, a bad setting, or a
    monolithic baseline's curriculum setting (`start_curriculum=plan`, `stage_episodes=plan`)."""
    from compilers.dmc.curriculum import ReverseCurriculum

    if cfg.stage_episodes != "task":
        raise SkillSetError(f"stage_episodes={cfg.stage_episodes} sets the episode length of a curriculum-based "
                            "baseline's stages (--method cb); a skill's episode is its operator's")
    if cfg.start_curriculum == "none":
        return None
    if cfg.start_curriculum == "plan":
        raise SkillSetError("start_curriculum=plan starts a monolithic baseline's episodes along the training plan "
                            "(--method lr|cb|bp); a skill starts there already: 'none' or 'reverse'")
    if cfg.start_curriculum != "reverse":
        raise SkillSetError(f"unknown start curriculum `{cfg.start_curriculum}` (training config field "
                            "`start_curriculum`): 'none' or 'reverse'")
    try:
        return ReverseCurriculum(fraction=cfg.curriculum_fraction, first_steps=cfg.curriculum_first_steps,
                                 growth=cfg.curriculum_growth, max_steps=cfg.curriculum_max_steps,
                                 advance=cfg.curriculum_advance, window=cfg.curriculum_window,
                                 check_every=cfg.curriculum_check_every)
    except ValueError as e:
        raise SkillSetError(f"training config: {e}") from None


def train_with_notices(trainer, steps: int) -> dict:
    """`trainer.train(steps)`, with the trainer's notices on the terminal, not only in train.log: those of its
    start as warnings (a resume that found no checkpoint), the later ones as notes (nothing to do)."""
    for notice in trainer.notices:
        print(f"warning: {notice}", file=sys.stderr)
    seen = len(trainer.notices)
    summary = trainer.train(steps)
    for notice in trainer.notices[seen:]:
        print(f"note: {notice}", file=sys.stderr)
    return summary


def versions() -> dict:
    """The sicdsl commit (where a git checkout says), torch and MuJoCo versions a skill was trained with."""
    import subprocess
    from importlib import metadata

    import mujoco
    import torch

    try:
        version = metadata.version("sicdsl")
    except metadata.PackageNotFoundError:
        version = "unknown"
    out = {"sicdsl": version, "torch": torch.__version__, "mujoco": mujoco.__version__}
    try:
        root = Path(__file__).resolve().parents[2]
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                                text=True, timeout=10)
        if commit.returncode == 0:
            out["commit"] = commit.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def portable_path(path: str | Path, run_dir: Path) -> str:
    """`path` as the manifest in `run_dir` records it: relative to the run folder, so that no path of the
    training machine is written (the folder can be moved or shipped with what it refers to)."""
    return Path(os.path.relpath(Path(path).resolve(), run_dir.resolve())).as_posix()


#: Options of `sicdsl train` whose value is a path (its other values are names and numbers, even where a file
#: of that name exists: `--skills Reach` beside a folder `Reach`, `--algorithm paper` beside `--out paper`).
PATH_OPTIONS = frozenset({"--out", "--handoff"})


def portable_command(argv: list[str], run_dir: Path) -> str | None:
    """The `sicdsl` command line that trained a run, its paths (the spec and any other argument that names a
    file, the values of `PATH_OPTIONS`) relative to the run folder; None outside the CLI."""
    if not argv or "sicdsl" not in Path(argv[0]).name and not argv[0].endswith("cli.py"):
        return None
    args = list(argv[1:])
    out = []
    for i, a in enumerate(args):
        flag, eq, value = a.partition("=")
        if eq and flag in PATH_OPTIONS:
            out.append(f"{flag}={portable_path(value, run_dir)}")
            continue
        # the value of a path option, or a positional argument that names a file (the spec, whatever its name)
        is_path = (i > 0 and args[i - 1] in PATH_OPTIONS) or (not a.startswith("-") and Path(a).is_file())
        out.append(portable_path(a, run_dir) if is_path and Path(a).exists() else a)
    return " ".join(shlex.quote(a) for a in ["sicdsl", *out])


# ---- loading -------------------------------------------------------------------

def default_skills_dir(spec_path: str | Path) -> Path:
    d = PACKAGE_SKILLS / Path(spec_path).stem
    if not d.exists():
        raise SkillSetError(f"no shipped skills for spec `{Path(spec_path).name}` (looked in {d}); "
                            "train them with `sicdsl train` and pass --skills DIR")
    return d


def read_manifest(path: Path) -> dict | None:
    """A skill or skill-set manifest, None where there is none; SkillSetError naming the file when it is broken."""
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except UnicodeDecodeError:
        raise SkillSetError(f"manifest {path} is not UTF-8 text; restore it from the run it came from or delete it") from None
    except json.JSONDecodeError as e:
        raise SkillSetError(f"manifest {path} is not valid JSON (line {e.lineno}, column {e.colno}); restore it from "
                            "the run it came from or delete it") from None
    if not isinstance(data, dict):
        raise SkillSetError(f"manifest {path} holds a JSON {type(data).__name__}, not an object; restore it or delete it")
    return data


def seed_dirs(root: Path) -> list[Path]:
    """The skill sets under `root`: its seed<N>/ sub-directories, or `root` itself."""
    if not root.exists():
        raise SkillSetError(f"skills directory {root} does not exist")
    if not root.is_dir():
        raise SkillSetError(f"skills directory {root} is a file; give the directory that holds the skill set")
    read_manifest(root / "manifest.json")
    seeds = sorted((p for p in root.iterdir() if p.is_dir() and p.name.startswith("seed")), key=lambda p: p.name)
    return seeds or [root]


def default_seed_dir(root: Path) -> Path:
    """The seed a directory of seeds names as its default (its manifest's `default_seed`), else its first."""
    dirs = seed_dirs(root)
    name = (read_manifest(root / "manifest.json") or {}).get("default_seed")
    if name and (root / str(name)).is_dir():
        return root / str(name)
    return dirs[0]


def load_skill_set(directory: Path, checked: CheckedSpec, operators: list[str] | None = None) -> dict:
    """{operator: Policy} for the operators of `checked` (or those given) from `directory`/<operator>/,
    validated against the spec."""
    ops = operators or list(checked.domain.operators)
    if not directory.is_dir():
        raise SkillSetError(f"skill set {directory} is not a directory")
    read_manifest(directory / "manifest.json")
    return load_skills({op: directory / op for op in ops}, checked, where=str(directory))


def load_skills(paths: dict[str, Path], checked: CheckedSpec, where: str = "") -> dict:
    """{operator: Policy} from one skill folder per operator, validated against the spec.

    Chained skills act on one observation at a time, where torch's intra-op threads only add overhead
    (and contend with any other process for the cores), so this sets torch to one thread for the process.
    """
    import torch

    from sicdsl.learning.checkpoint import CheckpointError
    from sicdsl.learning.ddpg_her import Policy

    torch.set_num_threads(1)
    out = {}
    for op, skill_dir in paths.items():
        p = skill_dir / "policy.pt"
        read_manifest(skill_dir / "manifest.json")
        if not p.exists():
            raise SkillSetError(f"no trained skill for operator `{op}` in {where or skill_dir.parent} (missing {p})")
        try:
            pol = Policy.load(p)
        except CheckpointError as e:
            raise SkillSetError(str(e)) from None
        meta = pol.metadata
        want = skill_dims(checked, op)
        for k in ("obs_dim", "goal_dim"):
            if meta.get(k) is not None and meta[k] != want[k]:
                raise SkillSetError(f"skill {p} was trained with {k} {meta[k]}, but `{op}` in {checked.path} has {want[k]}")
        if meta.get("signature") and meta["signature"] != checked.domain.operators[op].signature():
            raise SkillSetError(f"skill {p} is for `{meta['signature']}`, not `{checked.domain.operators[op].signature()}`")
        out[op] = pol
    return out


def skill_record(skill_dir: Path) -> dict:
    """What a skill folder says of its skill: its manifest (hashes, content, provenance, measured success)."""
    return read_manifest(skill_dir / "manifest.json") or {}


def serves(record: dict, wanted: tuple[str | None, str | None]) -> bool:
    """Whether a skill serves the MDP of hashes `wanted` (skill hash, legacy skill hash): trained for it or
    shipped for it as measured; a skill recorded before skill hashes had a format is compared by the legacy one."""
    if record.get("skill_hash") is None:
        return False
    if not record.get("skill_format"):
        return wanted[1] is not None and record["skill_hash"] == wanted[1]
    return wanted[0] is not None and wanted[0] in (record["skill_hash"], (record.get("shipped_for") or {}).get("skill_hash"))


def wanted_hashes(checked: CheckedSpec, op_name: str) -> tuple[str | None, str | None]:
    """(skill hash, legacy skill hash) of an operator, (None, None) for one with no starts (no training task)."""
    try:
        starts = skill_starts(checked, op_name)
    except NoStartsError:
        return None, None
    return skill_hash(checked, op_name, starts), legacy_skill_hash(checked, op_name, starts)


DEFAULT_RUNS = Path("runs")
"""Where `sicdsl train SPEC` trains by default (runs/<spec name>/seed<N>/, relative to the working directory);
the library searches it beside the shipped skills."""


def run_roots() -> list[Path]:
    """The skill-set folders under the default run folder (those holding seed<N>/ folders)."""
    if not DEFAULT_RUNS.is_dir():
        return []
    return sorted(p for p in DEFAULT_RUNS.iterdir() if p.is_dir() and any(q.is_dir() and q.name.startswith("seed")
                                                                         for q in p.iterdir()))


def library_roots(checked: CheckedSpec | None = None) -> list[Path]:
    """Every skill-set folder the library searches, best first: the run folder named after the spec
    (runs/<spec name>/, what `sicdsl train SPEC` wrote), the shipped sets (the one named after the spec first,
    then those that serve more of its operators, then by name), then the other run folders by name."""
    runs = run_roots()
    shipped = sorted(p for p in PACKAGE_SKILLS.iterdir() if p.is_dir())
    if checked is None:
        return shipped + runs
    stem = Path(checked.path).stem
    ops = list(checked.domain.operators)
    wanted = {op: wanted_hashes(checked, op) for op in ops}

    def served(root: Path) -> int:
        return sum(any(serves(skill_record(d / op), wanted[op]) for d in seed_dirs(root)) for op in ops)

    own = [p for p in runs if p.name == stem]
    return own + sorted(shipped, key=lambda p: (p.name != stem, -served(p), p.name)) + [p for p in runs if p.name != stem]


def describe_root(root: Path) -> str:
    """A skill-set folder as a note names it: `shipped blocks` or its path."""
    try:
        return f"shipped {root.resolve().relative_to(PACKAGE_SKILLS)}"
    except ValueError:
        return str(root)


def matching_skills(checked: CheckedSpec, op_name: str, seed_name: str, roots: list[Path] | None = None) -> list[Path]:
    """The trained skills of seed `seed_name` (`seed<N>/<operator>/` in `roots`, default the library's:
    `library_roots`) that were trained for `op_name` of `checked` (its skill hash; a skill only shipped for it
    does not count)."""
    wanted = wanted_hashes(checked, op_name)[0]
    if wanted is None:
        return []
    roots = roots if roots is not None else library_roots(checked)
    found = [root / seed_name / op_name for root in roots]
    return [d for d in found if (d / "policy.pt").exists() and skill_record(d).get("skill_hash") == wanted]


def find_skill_sets(checked: CheckedSpec, roots: list[Path] | None = None) -> dict[str, dict[str, Path]]:
    """{seed name: {operator: skill folder}} of the complete sets of skills whose hashes match the spec's
    operators, found in `roots` (default: the library's, `library_roots`: the spec's own run folder, the shipped
    sets, the other run folders).

    A set of seed N takes, for each operator, the first matching `seed<N>/<operator>/` in the order of
    `roots`. The library's order puts the run folder named after the spec first, then the shipped sets (the one
    named after the spec, then those that serve more of the spec's operators: skills trained and measured
    together in one set's chains, then by name), then the other run folders. Only seeds with a skill for every
    operator are returned. Raises SkillSetError naming the operators with no match.
    """
    ops = list(checked.domain.operators)
    wanted = {op: wanted_hashes(checked, op) for op in ops}
    if roots is None:
        roots = library_roots(checked)
    found: dict[str, dict[str, Path]] = {}
    for root in roots:
        for seed_dir in seed_dirs(root) if root.is_dir() else []:
            for op in ops:
                skill_dir = seed_dir / op
                if op in found.get(seed_dir.name, {}) or not (skill_dir / "policy.pt").exists():
                    continue
                if serves(skill_record(skill_dir), wanted[op]):
                    found.setdefault(seed_dir.name, {})[op] = skill_dir
    def seed_order(name: str) -> tuple:
        return (0, int(name[4:])) if name[4:].isdigit() else (1, name)  # seed2 before seed10

    complete = {seed: {op: found[seed][op] for op in ops} for seed in sorted(found, key=seed_order)
                if set(found[seed]) == set(ops)}
    if not complete:
        have = {op for paths in found.values() for op in paths}
        missing = [op for op in ops if op not in have] or ops
        raise SkillSetError(f"no trained skill matches {', '.join(f'`{op}`' for op in missing)} of {checked.path} "
                            f"(skill hash {', '.join(str(wanted[op][0]) for op in missing)}); train with `sicdsl train` "
                            "and pass --skills DIR")
    return complete
