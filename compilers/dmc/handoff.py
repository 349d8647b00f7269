"""Hand-off states: the physical states a skill is invoked from when it runs inside a chain.

A skill trained only on L⁻¹ samples of its preconditions meets other states in a chain: Reach after StackOn
starts with the fingers open right above the cube just placed, never 15 cm clear of every cube as the init
sampler puts it. A hand-off pool records, for every skill invocation of chained episodes, the full MuJoCo
integration state (`mj_getState`), the goal positions and the ground action, so that training can start
episodes from them (`SkillTask(..., handoff=...)`, `sicdsl train --handoff POOL`).

The pool is one `.npz` (no pickles): a JSON header (format, the spec hash it was collected with, and per
record its task, the hash of that task's compiled scene, the action and where it came from) and one state
and goal array per record. A state fits any spec whose task compiles to the same scene (a spec that only
changes an operator, say), so restoring checks the scene hash, not the spec hash.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from sicdsl.errors import SicError
from sicdsl.fileio import atomic_write

POOL_FORMAT = "sicdsl-handoff-1"
STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


class HandoffError(SicError):
    """A hand-off pool that cannot be read or does not fit the spec."""


@dataclass
class HandoffState:
    """One skill invocation: the scene's task, the ground action, and the physics and goals at that instant."""

    task: str
    action: tuple[str, ...]
    state: np.ndarray  # mj_getState(..., mjSTATE_INTEGRATION)
    goals: np.ndarray  # (E, 3) goal position of every entity, nan for the gripper
    source: str = ""   # e.g. "InTowerOfTwo episode seed 100003, 58 env steps in"
    scene: str = ""    # SceneRuntime.scene_hash of the task's compiled scene

    @property
    def operator(self) -> str:
        return self.action[0]


def capture(rt, action: tuple[str, ...], source: str = "") -> HandoffState:
    """The state of scene runtime `rt` as `action`'s skill is about to act."""
    m, d = rt.physics.model.ptr, rt.physics.data.ptr
    state = np.empty(mujoco.mj_stateSize(m, STATE_SPEC))
    mujoco.mj_getState(m, d, state, STATE_SPEC)
    return HandoffState(rt.task.name, tuple(action), state, np.array(rt.goals, dtype=float), source, rt.scene_hash)


def restore(rt, hs: HandoffState) -> None:
    """Put scene runtime `rt` (of the same task) into hand-off state `hs`, goals included."""
    m = rt.physics.model.ptr
    size = mujoco.mj_stateSize(m, STATE_SPEC)
    if (hs.task != rt.task.name or hs.state.shape != (size,) or hs.goals.shape != rt.goals.shape
            or (hs.scene and hs.scene != rt.scene_hash)):
        raise HandoffError(f"hand-off state from {hs.source or hs.task} does not fit the scene of task `{rt.task.name}`"
                           + (" (its scene changed since the pool was collected; collect it again)" if hs.task == rt.task.name else ""))
    with rt.physics.reset_context():
        mujoco.mj_setState(m, rt.physics.data.ptr, hs.state, STATE_SPEC)
        rt.goals = hs.goals.copy()
        for b, site in zip(rt.idx.bodies, rt.idx.goal_sites):
            g = hs.goals[rt.idx.entity[b.name]]
            if np.all(np.isfinite(g)):
                m.site_pos[site] = g
    rt.placement = None


def save_pool(path: str | os.PathLike, states: list[HandoffState], spec_hash: str, info: dict | None = None) -> Path:
    """Write a pool atomically (`atomic_write`: a temporary file renamed over `path`)."""
    path = Path(path)
    header = {"format": POOL_FORMAT, "spec_hash": spec_hash, "info": info or {},
              "records": [{"task": s.task, "action": list(s.action), "source": s.source, "scene": s.scene} for s in states]}
    arrays = {"header": np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)}
    for i, s in enumerate(states):
        arrays[f"state_{i}"] = s.state
        arrays[f"goals_{i}"] = s.goals
    atomic_write(path, lambda f: np.savez_compressed(f, **arrays))
    return path


def load_pool(path: str | os.PathLike) -> tuple[dict, list[HandoffState]]:
    """(header, states) of a pool; HandoffError naming the file and the cause for a missing, empty or corrupt one."""
    path = Path(path)
    again = "collect it again with `sicdsl handoff`"
    if not path.exists():
        raise HandoffError(f"hand-off pool {path} does not exist (collect one with `sicdsl handoff`)")
    if path.is_dir():
        raise HandoffError(f"hand-off pool {path} is a directory; give the .npz file `sicdsl handoff --out` wrote")
    if path.stat().st_size == 0:
        raise HandoffError(f"hand-off pool {path} is empty (0 bytes); {again}")
    try:
        with np.load(path, allow_pickle=False) as z:
            if not hasattr(z, "files") or "header" not in z.files:
                raise HandoffError(f"{path} is not a sicdsl hand-off pool; {again}")
            header = json.loads(bytes(z["header"]).decode())
            if not isinstance(header, dict) or header.get("format") != POOL_FORMAT:
                raise HandoffError(f"{path} is not a sicdsl hand-off pool (format {header.get('format')!r}); {again}")
            states = [HandoffState(r["task"], tuple(r["action"]), np.array(z[f"state_{i}"]), np.array(z[f"goals_{i}"]),
                                   r.get("source", ""), r.get("scene", "")) for i, r in enumerate(header["records"])]
    except HandoffError:
        raise
    except Exception:  # noqa: BLE001 - zip, zlib, JSON and numpy each fail in their own words; one sentence for all
        raise HandoffError(f"hand-off pool {path} is truncated or corrupt; {again}") from None
    if not states:
        raise HandoffError(f"hand-off pool {path} holds no state; {again} with more episodes")
    return header, states


__all__ = ["HandoffState", "HandoffError", "capture", "restore", "save_pool", "load_pool", "POOL_FORMAT"]
