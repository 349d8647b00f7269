"""Shared fixtures of the simulation-layer tests: the checked blocks spec, compiled
scenes, and helpers that put a scene in a hand-built physical state."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = ROOT / "specs" / "blocks.sic"


@pytest.fixture
def spec_dir(tmp_path: Path):
    """tmp_path holding a copy of blocks.sic; returns write(name, text) -> path of the written spec."""
    (tmp_path / "blocks.sic").write_text(BLOCKS.read_text())

    def write(name: str, text: str) -> Path:
        p = tmp_path / name
        p.write_text(text)
        return p

    return write


@pytest.fixture(scope="session")
def blocks_path() -> Path:
    return BLOCKS


@pytest.fixture(scope="session")
def checked():
    from sicdsl.language.checker import check_spec

    return check_spec(BLOCKS)


@pytest.fixture(scope="session")
def runtimes(checked):
    """One compiled scene per task, built once (tests set the whole state they read)."""
    from compilers.dmc.tasks import SceneRuntime

    cache: dict = {}

    def get(task: str):
        if task not in cache:
            cache[task] = SceneRuntime(checked, task)
        return cache[task]

    return get


@pytest.fixture
def rt2(runtimes):
    """The InTowerOfTwo scene (gripper `grip`, cubes `a`, `b`) with goals far from everything."""
    rt = runtimes("InTowerOfTwo")
    rt.goals[:] = np.nan
    rt.goals[rt.idx.entity["a"]] = (0.25, 0.25, 0.025)
    rt.goals[rt.idx.entity["b"]] = (0.25, 0.25, 0.075)
    return rt


def set_state(rt, grip, cubes: dict, fingers=(0.05, 0.05), finger_ctrl=None, quats: dict | None = None) -> None:
    """Put the scene in a state: pinch point at `grip`, finger openings, cube centres; controls hold it."""
    idx = rt.idx
    with rt.physics.reset_context():
        d = rt.physics.data.ptr
        d.qpos[idx.grip_qpos] = grip
        d.qpos[idx.finger_qpos] = fingers
        for b, adr in zip(idx.bodies, idx.free_qpos):
            d.qpos[adr:adr + 3] = cubes[b.name]
            d.qpos[adr + 3:adr + 7] = (quats or {}).get(b.name, (1.0, 0.0, 0.0, 0.0))
        d.qvel[:] = 0.0
        d.ctrl[idx.ctrl_xyz] = grip
        d.ctrl[idx.ctrl_fingers] = fingers if finger_ctrl is None else finger_ctrl


def step(rt, n: int) -> None:
    """`n` control steps with the controls held."""
    for _ in range(n):
        rt.physics.step(20)


def labels(rt) -> set[str]:
    return set(rt.labeller.names(rt.snap()))
