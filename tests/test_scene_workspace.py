"""The gripper's workspace against the scene: a body pushed out of the pinch point's reach ends an episode with
that cause, and the checker compares the task's regions with the workspace (tests/malformed for its messages)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sicdsl.chaining.executor import Executor, summarize
from sicdsl.chaining.scripted import blocks_skills

TASK = "InTowerOfTwo"
SEED = 1  # a scene that starts with neither cube in its goal


def _move(rt, name: str, pos) -> None:
    """Teleport body `name` (upright, at rest) and recompute positions and contacts."""
    i = [b.name for b in rt.idx.bodies].index(name)
    qa, va = rt.idx.free_qpos[i], rt.idx.free_qvel[i]
    d = rt.physics.data.ptr
    d.qpos[qa:qa + 3] = pos
    d.qpos[qa + 3:qa + 7] = (1.0, 0.0, 0.0, 0.0)
    d.qvel[va:va + 6] = 0.0
    mujoco.mj_forward(rt.physics.model.ptr, d)


class PushOut(Executor):
    """Moves body `victim` to `where` right after the first skill ran."""

    def __init__(self, *args, victim: str, where, **kw):
        super().__init__(*args, **kw)
        self.victim, self.where, self.pushed = victim, np.asarray(where, dtype=float), False

    def run_skill(self, action):
        out = super().run_skill(action)
        if not self.pushed:
            _move(self.rt, self.victim, self.where)
            self.pushed = True
        return out


@pytest.mark.parametrize("mode", ["open", "closed"])
def test_a_needed_cube_outside_the_workspace_ends_the_episode_with_that_cause(checked, mode):
    # on the table (±45 cm) but past the pinch point's ±35 cm: no skill can be brought over it
    ex = PushOut(checked, TASK, blocks_skills(), mode=mode, victim="b", where=(0.40, 0.0, 0.025))
    r = ex.run(SEED)
    assert ex.pushed and not r.success
    assert r.failure == "b left the gripper's workspace during Reach(grip, a)"
    assert len(r.outcomes) == 1
    assert summarize([r])["failure_census"] == {"left the gripper's workspace": 1}


def test_out_of_reach_is_the_workspace_edge_not_the_table_edge(runtimes):
    rt = runtimes(TASK)
    rt.sampler.apply(rt.physics, rt.sampler.sample_scene(np.random.default_rng(0)))
    _move(rt, "b", (0.34, 0.0, 0.025))
    assert rt.out_of_reach() == [] and rt.off_table() == []
    _move(rt, "b", (0.0, -0.36, 0.025))
    assert rt.out_of_reach() == ["b"] and rt.off_table() == []
