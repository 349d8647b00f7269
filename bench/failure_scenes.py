"""What the scene looks like where a chain fails: for each failed episode of a task (open loop by default), the
skill that failed, the effects it missed, and the state it left, read off the physics: which bodies touch
which (a cube resting on another cube, the gripper pressed against a cube) and how far each body is tilted.

    .venv/bin/python bench/failure_scenes.py --spec SPEC --skills DIR --task InPyramid [--episodes 100] \
        [--closed-loop] [--label NAME] --out FILE

Episodes use seeds 0..N-1, the scenes `sicdsl eval` and bench/table3.py evaluate on, so the failures are
those of Table III's rows. The summary counts, per last action of a failed episode (the operator and its bound
objects as the task names them: the skill that failed, or the one after which the episode failed), how often its
effects held, how often its object was left touching another movable body, tilted by more than
`--tilt` degrees, and touched by the gripper, and how often another body ended off the table or out of the
gripper's reach.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

from table3 import _portable  # noqa: E402  (results record paths as table3's do)

from sicdsl.chaining.executor import Executor  # noqa: E402
from sicdsl.language.checker import check_spec  # noqa: E402
from sicdsl.learning.skillset import load_skills  # noqa: E402


def touching(physics, entities: set[str]) -> list[tuple[str, str]]:
    """Pairs of the scene's entities (the gripper with its fingers counted as one) in contact now, sorted."""
    m, d = physics.model, physics.data
    root = [m.body(int(m.body_rootid[i])).name for i in range(m.nbody)]
    pairs = set()
    for i in range(d.ncon):
        c = d.contact[i]
        a, b = root[m.geom_bodyid[c.geom1]], root[m.geom_bodyid[c.geom2]]
        if a != b and a in entities and b in entities:
            pairs.add(tuple(sorted((a, b))))
    return sorted(pairs)


def tilt_degrees(physics, body: str) -> float:
    """The smallest angle between one of the body's axes and the vertical: 0 for a box standing upright."""
    r = np.asarray(physics.named.data.xmat[body]).reshape(3, 3)
    return float(np.degrees(np.arccos(np.clip(np.abs(r[2]).max(), 0.0, 1.0))))


def failure_scene(ex: Executor, result) -> dict:
    """The last action `result` ran and the scene it left: the skill that failed, or the one after which a body
    fell, left the workspace, or the task's goal did not last (`achieved` then says its effects held)."""
    names = set(ex.rt.idx.names)
    grippers = set(ex.rt.objs.get("gripper", []))
    last = result.outcomes[-1] if result.outcomes else None
    action = last.action if last is not None else []
    objects = [x for x in action[1:] if x not in grippers]
    pairs = touching(ex.rt.physics, names)
    touches = {o: sorted(b for p in pairs if o in p for b in p if b != o) for o in objects}
    lost = sorted(set(ex.rt.off_table()) | set(ex.rt.out_of_reach()))
    return {"seed": result.seed, "action": action, "achieved": bool(last is not None and last.success),
            "missing": last.missing if last is not None else [],
            "failure": result.failure, "touching": [list(p) for p in pairs], "lost": lost,
            "tilt": {o: round(tilt_degrees(ex.rt.physics, o), 1) for o in objects}, "object_touches": touches}


def summarise(scenes: list[dict], tilt: float, grippers: set[str]) -> dict:
    """Per last action of a failed episode: episodes, its effects held, its object on another movable body,
    tilted, touched by the gripper; another body lost (off the table or out of reach); each effect missing."""
    out: dict[str, Counter] = {}
    for s in scenes:
        key = " ".join(s["action"]) or "(no skill ran)"
        c = out.setdefault(key, Counter())
        c["episodes"] += 1
        c["its effects held (the episode failed after it)"] += s["achieved"]
        for o, bodies in s["object_touches"].items():
            c["object on another body"] += any(b not in grippers for b in bodies)
            c["object touched by the gripper"] += any(b in grippers for b in bodies)
            c[f"object tilted over {tilt:g} degrees"] += s["tilt"][o] > tilt
        c["another body knocked off the table or out of reach"] += any(b not in s["action"] for b in s["lost"])
        for m in s["missing"]:
            c[f"missing {m}"] += 1
    return {k: dict(sorted(v.items())) for k, v in sorted(out.items(), key=lambda kv: -kv[1]["episodes"])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", required=True)
    ap.add_argument("--skills", required=True, help="a skill set: one folder per operator")
    ap.add_argument("--task", required=True)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--closed-loop", action="store_true")
    ap.add_argument("--tilt", type=float, default=15.0, help="degrees over which a body counts as tilted")
    ap.add_argument("--label", default="set")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    checked = check_spec(a.spec)
    skills = load_skills({op: Path(a.skills) / op for op in checked.domain.operators}, checked)
    ex = Executor(checked, a.task, skills, mode="closed" if a.closed_loop else "open")
    scenes, solved = [], 0
    for seed in range(a.episodes):
        r = ex.run(seed)
        solved += r.success
        if not r.success:
            scenes.append(failure_scene(ex, r))
    summary = summarise(scenes, a.tilt, set(ex.rt.objs.get("gripper", [])))
    result = {"label": a.label, "task": a.task, "mode": "closed" if a.closed_loop else "open", "episodes": a.episodes,
              "solved": solved, "failed": summary, "scenes": scenes,
              "command": "python bench/failure_scenes.py " + shlex.join(_portable(x) for x in sys.argv[1:])}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=1))
    print(json.dumps({k: result[k] for k in ("label", "task", "mode", "episodes", "solved", "failed")}, indent=1))


if __name__ == "__main__":
    main()
