"""`frame: o.goal`: a skill that observes positions relative to the goal of the object it places."""

from __future__ import annotations

import numpy as np
import pytest

import sicdsl
from compilers.dmc.state import GRIPPER_OBS, OBJECT_OBS
from sicdsl.chaining.executor import SkillRunner
from sicdsl.language.checker import check_spec
from sicdsl.learning.skillset import skill_hash

SPECS = __import__("pathlib").Path(__file__).resolve().parents[1] / "specs"


@pytest.fixture(scope="module")
def framed():
    return check_spec(SPECS / "blocks_goalframe.sic")


def _top_start_env(spec, checked, tasks):
    env = sicdsl.make_env(spec, skill="StackOn", seed=0, checked=checked, skill_tasks=tasks)
    env.task.starts = [env.task.starts[-1]]  # the top cube of the tower
    return env


@pytest.mark.parametrize("tasks", [None, ["InTowerOfThree"]], ids=["two-tower top", "three-tower top"])
def test_positions_are_relative_to_the_goal(framed, checked, tasks):
    env = _top_start_env(SPECS / "blocks_goalframe.sic", framed, tasks)
    plain = _top_start_env(SPECS / "blocks.sic", checked, tasks)
    o, _ = env.reset(seed=4)
    p, _ = plain.reset(seed=4)  # the same sampler stream: the same scene
    rt = env.task.rt
    goal = rt.goals[rt.idx.entity[env.task.start.action[2]]]
    np.testing.assert_allclose(p["desired_goal"][:3], goal)
    np.testing.assert_allclose(o["desired_goal"][:3], 0.0)  # the goal is the origin, whatever its height
    np.testing.assert_allclose(o["achieved_goal"][:3], p["achieved_goal"][:3] - goal)
    np.testing.assert_array_equal(o["achieved_goal"][3:], p["achieved_goal"][3:])
    ob, pb = o["observation"], p["observation"]
    np.testing.assert_allclose(ob[0:3], pb[0:3] - goal)
    np.testing.assert_array_equal(ob[3:GRIPPER_OBS], pb[3:GRIPPER_OBS])
    for i in range(2):  # o, then `below` (the goal frame's one mean slot; blocks.sic's first of two)
        k = GRIPPER_OBS + OBJECT_OBS * i
        if not pb[k:k + OBJECT_OBS].any():
            assert not ob[k:k + OBJECT_OBS].any()  # an empty slot stays zeros
            continue
        np.testing.assert_allclose(ob[k:k + 3], pb[k:k + 3] - goal)
        np.testing.assert_array_equal(ob[k + 3:k + OBJECT_OBS], pb[k + 3:k + OBJECT_OBS])
    # rewards agree: the frame moves achieved and desired alike
    assert env.compute_reward(o["achieved_goal"], o["desired_goal"]) == plain.compute_reward(p["achieved_goal"], p["desired_goal"])


def test_the_below_cube_sits_where_it_does_on_a_two_cube_tower(framed):
    """In the goal's frame the cube below the top of a three-cube tower is 5 cm down, as on a two-cube tower."""
    for tasks in (None, ["InTowerOfThree"]):
        env = _top_start_env(SPECS / "blocks_goalframe.sic", framed, tasks)
        o, _ = env.reset(seed=2)
        k = GRIPPER_OBS + OBJECT_OBS  # first `below` slot
        assert o["observation"][k + 2] == pytest.approx(-0.05, abs=0.01)


def test_the_executor_asks_for_the_goal_in_the_frame(framed):
    env = _top_start_env(SPECS / "blocks_goalframe.sic", framed, ["InTowerOfThree"])
    env.reset(seed=3)
    seen = []

    class Hold:
        def act(self, obs):
            seen.append(obs)
            return np.array([0.0, 0.0, 0.0, 0.0])

    rt = env.task.rt
    expected = env.task.view.observation(rt, env.task.start.binding, rt.snap())
    runner = SkillRunner(framed, rt)
    runner.run_skill(env.task.start.action, Hold(), max_steps=2)
    np.testing.assert_allclose(seen[0]["desired_goal"][:3], 0.0)
    np.testing.assert_allclose(seen[0]["observation"], expected)  # what training showed the skill
    # the achieved position is the held cube's position in the frame, as its observation slot says
    np.testing.assert_allclose(seen[0]["achieved_goal"][:3], seen[0]["observation"][GRIPPER_OBS:GRIPPER_OBS + 3])


def test_frame_is_part_of_the_skill(checked, tmp_path):
    only_frame = tmp_path / "frame.sic"
    only_frame.write_text(f'import "{checked.path}"\nextend operator StackOn(g: gripper, o: cube) {{\n  frame: o.goal\n}}\n')
    framed = check_spec(only_frame)
    assert skill_hash(framed, "StackOn") != skill_hash(checked, "StackOn")
    for op in ("Reach", "LiftUp"):  # untouched operators keep their skills
        assert skill_hash(framed, op) == skill_hash(checked, op)


def test_goalframe_spec_lifts_higher(framed, checked):
    """blocks_goalframe.sic asks LiftUp for 7-17 cm (12 cm in a chain), level with a two-cube tower's top."""
    env = sicdsl.make_env(SPECS / "blocks_goalframe.sic", skill="LiftUp", seed=0, checked=framed)
    height = next(s for s in env.task.encoding.slices if s.kind == "height")
    assert (height.lo, height.hi) == pytest.approx((0.07, 0.17))
    assert skill_hash(framed, "Reach") == skill_hash(checked, "Reach")  # Reach's skills are shared


@pytest.mark.parametrize("stem", ["blocks", "blocks_goalframe", "blocks_recovery"])
def test_shipped_skills_match_the_spec(stem):
    """Every seed's shipped skills load, and each manifest's skill hash is today's spec's (a spec edit that
    changes a skill, or a change to how hashes are computed, without retraining or re-stamping fails here)."""
    import json

    from sicdsl.learning.skillset import PACKAGE_SKILLS, default_seed_dir, load_skill_set, seed_dirs

    framed = check_spec(SPECS / f"{stem}.sic")
    root = PACKAGE_SKILLS / stem
    dirs = seed_dirs(root)
    assert [d.name for d in dirs] == [f"seed{i}" for i in range(5)]
    assert default_seed_dir(root) in dirs
    recovery = {"Retreat", "PutDown"} if stem == "blocks_recovery" else set()
    for d in dirs:
        assert set(load_skill_set(d, framed)) == {"Reach", "LiftUp", "StackOn"} | recovery
        for op in ("Reach", "LiftUp", "StackOn", *sorted(recovery)):
            m = json.loads((d / op / "manifest.json").read_text())
            assert m["skill_hash"] == skill_hash(framed, op), (d.name, op)
            if op not in recovery:  # trained from the training task's hand-offs only
                assert m["handoff"]["tasks"] == ["InTowerOfTwo"]


@pytest.mark.parametrize("stem,base", [("blocks_no_reach", "blocks"), ("blocks_goalframe_no_reach", "blocks_goalframe_no_reach_putdown")])
def test_shipped_no_reach_skills_match_the_spec(stem, base):
    """A no-Reach spec ships, for every seed, its own LiftUp (trained half from the base spec's LiftUp hand-offs,
    a curriculum) and another spec's StackOn of the same seed, unchanged: blocks' for blocks_no_reach, the one
    trained on from blocks_goalframe's in blocks_goalframe_no_reach_putdown's chains for the goal-frame one."""
    import json

    from sicdsl.learning.skillset import PACKAGE_SKILLS, default_seed_dir, load_skill_set, seed_dirs

    no_reach = check_spec(SPECS / f"{stem}.sic")
    root = PACKAGE_SKILLS / stem
    dirs = seed_dirs(root)
    assert [d.name for d in dirs] == [f"seed{i}" for i in range(5)]
    assert default_seed_dir(root) in dirs
    for d in dirs:
        assert set(load_skill_set(d, no_reach)) == {"LiftUp", "StackOn"}
        m = json.loads((d / "LiftUp" / "manifest.json").read_text())
        assert m["skill_hash"] == skill_hash(no_reach, "LiftUp"), d.name
        assert m["handoff"]["tasks"] == ["InTowerOfTwo"] and m["steps"] >= 100_000
        blocks_stackon = PACKAGE_SKILLS / base / d.name / "StackOn" / "policy.pt"
        assert (d / "StackOn" / "policy.pt").read_bytes() == blocks_stackon.read_bytes()


def test_shipped_no_reach_putdown_skills():
    """blocks_goalframe_no_reach_putdown ships its own PutDown and blocks_goalframe_no_reach's other two skills."""
    import json

    from sicdsl.learning.skillset import PACKAGE_SKILLS, load_skill_set, seed_dirs

    spec = check_spec(SPECS / "blocks_goalframe_no_reach_putdown.sic")
    root = PACKAGE_SKILLS / "blocks_goalframe_no_reach_putdown"
    dirs = seed_dirs(root)
    assert [d.name for d in dirs] == [f"seed{i}" for i in range(5)]
    for d in dirs:
        assert set(load_skill_set(d, spec)) == {"LiftUp", "StackOn", "PutDown"}
        for op in ("LiftUp", "PutDown"):  # the same skill hash: LiftUp is shared, PutDown trained on this spec
            assert json.loads((d / op / "manifest.json").read_text())["skill_hash"] == skill_hash(spec, op), (d.name, op)
        base = PACKAGE_SKILLS / "blocks_goalframe_no_reach" / d.name
        for op in ("LiftUp", "StackOn"):
            assert (d / op / "policy.pt").read_bytes() == (base / op / "policy.pt").read_bytes()
        # StackOn: blocks_goalframe's 400k run, ported whole to the mean slot and trained on in this spec's chains
        m = json.loads((d / "StackOn" / "manifest.json").read_text())
        assert m["skill_hash"] == skill_hash(spec, "StackOn") and m["steps"] >= 500_000
        assert m["ported"][0]["run"].endswith(f"blocks_goalframe/{d.name}/StackOn") and [h["steps"] for h in m["history"]][2] == 400_000


def test_shipped_no_reach_retreat_skills():
    """blocks_goalframe_no_reach_retreat ships its own Retreat and blocks_goalframe_no_reach_putdown's other three."""
    import json

    from sicdsl.learning.skillset import PACKAGE_SKILLS, default_seed_dir, load_skill_set, seed_dirs

    spec = check_spec(SPECS / "blocks_goalframe_no_reach_retreat.sic")
    root = PACKAGE_SKILLS / "blocks_goalframe_no_reach_retreat"
    dirs = seed_dirs(root)
    assert [d.name for d in dirs] == [f"seed{i}" for i in range(5)]
    assert default_seed_dir(root) in dirs
    for d in dirs:
        assert set(load_skill_set(d, spec)) == {"LiftUp", "StackOn", "PutDown", "Retreat"}
        m = json.loads((d / "Retreat" / "manifest.json").read_text())
        assert m["skill_hash"] == skill_hash(spec, "Retreat") and m["spec"].endswith("blocks_goalframe_no_reach_retreat.sic")
        base = PACKAGE_SKILLS / "blocks_goalframe_no_reach_putdown" / d.name
        for op in ("LiftUp", "StackOn", "PutDown"):
            assert (d / op / "policy.pt").read_bytes() == (base / op / "policy.pt").read_bytes()
