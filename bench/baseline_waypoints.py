"""Where along the training plan a monolithic baseline succeeds: from each stage's start and from each waypoint.

    .venv/bin/python bench/baseline_waypoints.py --spec specs/blocks_goalframe_no_reach_retreat.sic \
        --policy RUNS/cb/seed0 [--episodes 20] [--out bench/results/baseline_waypoints.json]

A baseline that never solves its training task in evaluation may still solve the last part of it: this runs the
deterministic policy of `--policy` (a run folder of `sicdsl train --method lr|cb|bp`) for the task's monolithic
episode on every stage of its method's plan (CB: its three; LR and BP: the whole task; the task's episode on
every stage, also for a CB policy trained with `stage_episodes=plan`, so that policies compare on one clock),
once from the stage's own start and once from each waypoint as it is (not moved by random steps), `--episodes` episodes each (reset seeds
0 .. episodes-1, the bodies in shuffled slots as in training), and counts an episode a success when the stage's
goal holds under L at its last step (the training's success; `sicdsl eval` also opens the gripper and lets the
scene settle first). A waypoint that L⁻¹ cannot realise gives its episode the stage's start, as in training:
each row counts the episodes that did start from its waypoint. Writes JSON to --out and prints one line per
start.

Where a policy never succeeds, each row also says how far it gets: the mean number of the stage goal's formulas
that hold at the last step (`goal_held`, of `goal_formulas`), and the mean number of the training plan's
landmarks (LR's, for every method: the plan's effect literals that do not hold at its start, sicdsl/runtime/
monolithic.py) that held at some step of the episode (`landmarks`, of `landmarks_total`; `landmarks_new`: those of them that
did not hold at its first step, what the policy achieved), with how often each landmark was reached
(`landmark_rate`). Both are read under L at every step, not by the policy's reward.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")


def success_from(checked, baseline, task: str, stage, episodes: int, episode_length: int, landmarks: list) -> dict:
    """Success of `baseline` on `stage` from its own start (`stage.waypoints` empty) or from its one waypoint, how
    many episodes started from that waypoint, and how far the episodes got (module docstring)."""
    from sicdsl.language import formulas
    from sicdsl.language.formulas import literal_str
    from sicdsl.learning.baselines import REWARD_OF
    from sicdsl.runtime.monolithic import make_monolithic_env

    env = make_monolithic_env(checked, task, baseline.layout, REWARD_OF[baseline.method], seed=0, stages=[stage],
                              waypoint_fraction=1.0 if stage.waypoints else 0.0,
                              shuffle_slots=baseline.layout.shuffled,
                              episode_length=episode_length)
    t = env.task
    wins = started = held = 0
    reached = np.zeros(len(landmarks))
    n_reached = n_new = 0
    for k in range(episodes):
        ob, _ = env.reset(seed=k)
        started += t.from_waypoint
        seen = np.zeros(len(landmarks), bool)
        for step in range(t.episode_steps + 1):
            state = t.rt.state(t.snapshot())
            now = np.array([((lit[0], lit[1]) in state) == lit[2] for lit in landmarks], bool)
            if step == 0:
                at_start = now
            seen |= now
            if step == t.episode_steps:
                break
            ob, _, _, _, info = env.step(baseline.policy.act(ob))
        wins += bool(info["is_success"])
        held += sum(formulas.holds(t.rt.task.goal[i], state, {}, t.rt.objs) for i in stage.goal)
        reached += seen
        n_reached += int(seen.sum())
        n_new += int((seen & ~at_start).sum())
    return {"success": wins / episodes, "from_waypoint": started, "goal_held": held / episodes,
            "goal_formulas": len(stage.goal), "landmarks": n_reached / episodes,
            "landmarks_new": n_new / episodes, "landmarks_total": len(landmarks),
            "landmark_rate": {literal_str(lit): reached[j] / episodes for j, lit in enumerate(landmarks)}}


def main(argv: list[str] | None = None) -> int:
    from compilers.dmc.monolithic import Stage
    from sicdsl.language.checker import check_spec
    from sicdsl.learning.baselines import baseline_plan, load_baseline
    from sicdsl.runtime.monolithic import plan_landmarks

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spec", required=True)
    ap.add_argument("--policy", type=Path, required=True)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "baseline_waypoints.json")
    args = ap.parse_args(argv)
    checked = check_spec(args.spec)
    b = load_baseline(args.policy, checked)
    plan = baseline_plan(checked, b.method, b.task, b.layout.rule)
    landmarks = plan_landmarks(checked, plan.task)
    rows = []
    for i, stage in enumerate(plan.stages):
        starts = [("own start", Stage(stage.name, stage.start, stage.goal))]
        starts += [(f"waypoint {w.step} ({' '.join(w.action)})", Stage(stage.name, stage.start, stage.goal, (w,)))
                   for w in stage.waypoints]
        for what, st in starts:
            r = success_from(checked, b, plan.task, st, args.episodes, plan.episode_length, landmarks)
            rate, started = r["success"], r["from_waypoint"]
            rows.append({"stage": i + 1, "stage_name": stage.name, "start": what, **r})
            fell_back = f" ({args.episodes - started} episodes from the stage's start)" if st.waypoints and \
                started < args.episodes else ""
            print(f"stage {i + 1} ({stage.name}), {what}: {100 * rate:.0f} %{fell_back}; goal formulas held "
                  f"{r['goal_held']:.2f}/{r['goal_formulas']}, landmarks reached {r['landmarks']:.1f}/"
                  f"{r['landmarks_total']} ({r['landmarks_new']:.1f} not held at the start)", flush=True)
    out = {"spec": args.spec, "method": b.method, "task": plan.task, "episodes": args.episodes, "rows": rows,
           "command": f"python bench/baseline_waypoints.py --spec {args.spec} --policy RUNS/{b.method}/"
                      f"{args.policy.name} --episodes {args.episodes}"}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
