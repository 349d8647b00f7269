"""The gripper's workspace against the scene: a body pushed out of the pinch point's reach ends an episode with
that cause, and the checker compares the task's regions with the workspace (tests/malformed for its messages)."""

from __future__ import annotations

import numpy as np
import pytest
from test_executor import move_cube

from sicdsl.chaining.executor import Executor, summarize
from sicdsl.chaining.scripted import blocks_skills

TASK = "InTowerOfTwo"
SEED = 1  # a scene that starts with neither cube in its goal


class PushOut(Executor):
    """Moves body `victim` to `where` right after the first skill ran."""

    def __init__(self, *args, victim: str, where, **kw):
        super().__init__(*args, **kw)
        self.victim, self.where, self.pushed = victim, np.asarray(where, dtype=float), False

    def run_skill(self, action):
        out = super().run_skill(action)
        if not self.pushed:
            move_cube(self.rt, self.victim, self.where)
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
    move_cube(rt, "b", (0.34, 0.0, 0.025))
    assert rt.out_of_reach() == [] and rt.off_table() == []
    move_cube(rt, "b", (0.0, -0.36, 0.025))
    assert rt.out_of_reach() == ["b"] and rt.off_table() == []


def test_a_body_under_the_pinch_point_is_within_reach_past_the_workspace_edge(runtimes):
    # a cube held at the workspace's edge has its centre a little past it; the gripper is over it all the same
    rt = runtimes(TASK)
    rt.sampler.apply(rt.physics, rt.sampler.sample_scene(np.random.default_rng(0)))
    edge = rt._hi[1]
    d = rt.physics.data.ptr
    d.qpos[rt.idx.grip_qpos] = (0.0, edge, 0.1)
    move_cube(rt, "a", (0.0, 0.0, 0.025))
    move_cube(rt, "b", (0.0, edge + 0.01, 0.1))  # 1 cm past the edge, under the pinch point (move_cube recomputes)
    assert rt.out_of_reach() == []
    move_cube(rt, "b", (0.0, edge + 0.04, 0.025))  # 4 cm past it: beyond the cube's 2.5 cm footprint
    assert rt.out_of_reach() == ["b"]
