"""Success of every shipped skill on its own initial set, measured on more episodes than training's evaluation.

    .venv/bin/python bench/skill_success.py [--spec specs/blocks.sic] [--skills sicdsl/skills/blocks]
                                            [--episodes 50] [--tasks InTowerOfThree InPyramid ...]
                                            [--out bench/results/skill_success.json]

For each seed and operator: `--episodes` deterministic episodes from each element of the skill's initial set
(each state along the training plans where the operator applies, e.g. StackOn of the bottom cube onto the
table and of the top cube onto the bottom one), on episode seeds that training's evaluation never used.
`goal_success` is training's criterion (reward 0 at the last step: within the goal encoding's tolerance);
`effects_hold` is the executor's (the effect fluents hold by L at the last step). Prints JSON.

`--tasks` samples the starts along those tasks' plans instead (L⁻¹ of the states where each operator applies
in, e.g., InTowerOfThree: StackOn of the top cube onto a two-cube tower), to measure how each skill
generalises to the evaluation tasks' subtasks apart from the hand-offs.

`--handoff DIR` starts the episodes from the hand-off pools DIR/seed<N>.npz instead (`sicdsl handoff`; the
states where the seed's chained skills invoked each operator), per ground action: how a skill does where a
chain hands over to it (the pools are training data of the shipped skills, so this is no held-out figure).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from compilers.dmc.tasks import effect_literals  # noqa: E402
from sicdsl.language import formulas as F  # noqa: E402
from sicdsl.language.checker import check_spec  # noqa: E402
from sicdsl.learning.skillset import load_skill_set, seed_dirs  # noqa: E402
from sicdsl.runtime.env import make_env  # noqa: E402

FIRST_SEED = 50_000  # training evaluates on its own seed stream; these episodes are new to every skill


def run_episode(env, policy, seed: int | None = None) -> tuple[bool, bool]:
    """One episode from a reset: (training's goal reached at the last step, the effect fluents hold then)."""
    obs, info = env.reset(seed=seed)
    for _ in range(env.episode_length):
        obs, _, _, _, info = env.step(policy.act(obs))
    task = env.task
    return bool(info["is_success"]), not F.unmet(effect_literals(task.op, task.start.binding), task.rt.state())


def handoff_success(checked, op: str, policy, episodes: int, pool: Path) -> dict:
    from compilers.dmc.handoff import load_pool

    _, states = load_pool(pool)
    env = make_env(checked.path, skill=op, seed=0, fluents_in_info=False, checked=checked, handoff=states,
                   handoff_fraction=1.0)
    by_action: dict[str, list[tuple[bool, bool]]] = {}
    env.reset(seed=FIRST_SEED)
    for k in range(episodes):
        result = run_episode(env, policy)  # one seeded stream: each reset draws another pool state
        a = env.task.start.action
        by_action.setdefault(f"{a[0]}({', '.join(a[1:])})", []).append(result)
    per = {k: {"episodes": len(v), "goal_success": float(np.mean([g for g, _ in v])),
               "effects_hold": float(np.mean([e for _, e in v]))} for k, v in sorted(by_action.items())}
    every = [x for v in by_action.values() for x in v]
    return {"pool": str(pool), "per_action": per, "goal_success": float(np.mean([g for g, _ in every])),
            "effects_hold": float(np.mean([e for _, e in every]))}


def skill_success(checked, op: str, policy, episodes: int, tasks: list[str] | None = None) -> dict:
    env = make_env(checked.path, skill=op, seed=0, fluents_in_info=False, checked=checked, skill_tasks=tasks)
    task = env.task
    starts = list(task.starts)
    per_start = []
    for st in starts:
        task.starts = [st]
        goal, effects = zip(*(run_episode(env, policy, FIRST_SEED + k) for k in range(episodes)))
        per_start.append({"start": f"{st.task} step {st.step + 1}: {st.action[0]}({', '.join(st.action[1:])})",
                          "goal_success": float(np.mean(goal)), "effects_hold": float(np.mean(effects))})
    task.starts = starts
    return {"episodes_per_start": episodes, "per_start": per_start,
            "goal_success": statistics.mean(s["goal_success"] for s in per_start),
            "effects_hold": statistics.mean(s["effects_hold"] for s in per_start)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--spec", default="specs/blocks.sic")
    ap.add_argument("--skills", type=Path, default=ROOT / "sicdsl" / "skills" / "blocks")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--ops", nargs="*", default=None, help="operators (default: all)")
    ap.add_argument("--tasks", nargs="*", default=None, help="sample starts along these tasks' plans (default: training tasks)")
    ap.add_argument("--handoff", type=Path, default=None, help="start from the hand-off pools DIR/seed<N>.npz instead")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "skill_success.json")
    a = ap.parse_args()
    checked = check_spec(ROOT / a.spec)
    out: dict = {"spec": a.spec, "skills": str(a.skills.relative_to(ROOT) if a.skills.is_relative_to(ROOT) else a.skills),
                 "tasks": a.tasks or "training", "seeds": {}}
    for d in seed_dirs(a.skills):
        policies = load_skill_set(d, checked, a.ops)
        if a.handoff is not None:
            pool = a.handoff / f"{d.name}.npz"
            out["seeds"][d.name] = {op: handoff_success(checked, op, pol, a.episodes, pool) for op, pol in sorted(policies.items())}
        else:
            out["seeds"][d.name] = {op: skill_success(checked, op, pol, a.episodes, a.tasks) for op, pol in sorted(policies.items())}
        print(d.name, {op: round(v["goal_success"], 3) for op, v in out["seeds"][d.name].items()}, file=sys.stderr, flush=True)
    ops = sorted({op for s in out["seeds"].values() for op in s})
    out["summary"] = {op: {k: {"mean": round(statistics.mean(v), 3), "std": round(statistics.pstdev(v), 3),
                               "per_seed": [round(x, 3) for x in v]}
                           for k, v in (("goal_success", [s[op]["goal_success"] for s in out["seeds"].values() if op in s]),
                                        ("effects_hold", [s[op]["effects_hold"] for s in out["seeds"].values() if op in s]))}
                      for op in ops}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=1))
    print(json.dumps(out["summary"]))


if __name__ == "__main__":
    main()
