"""Hand-off states: recording where chained skills are invoked, and training episodes that start there."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from compilers.dmc.handoff import HandoffError, capture, load_pool, restore, save_pool
from compilers.dmc.tasks import SceneRuntime, effect_literals
from sicdsl.chaining.handoff import collect_handoffs
from sicdsl.chaining.scripted import blocks_skills
from sicdsl.cli import main
from sicdsl.language import formulas as F
from sicdsl.runtime.dmc import skill_task

TASK = "InTowerOfTwo"


@pytest.fixture(scope="module")
def pool(checked):
    """Hand-off states of three closed-loop episodes of the scripted skills."""
    states, stats = collect_handoffs(checked, blocks_skills(), [TASK], episodes=3, first_seed=1)
    return states, stats


def test_collected_states_satisfy_preconditions_and_not_effects(checked, pool):
    states, stats = pool
    ops = {h.operator for h in states}
    assert ops == {"Reach", "LiftUp", "StackOn"}
    assert sum(stats["recorded"].values()) == len(states)
    rt = SceneRuntime(checked, TASK)
    for h in states:
        restore(rt, h)
        op = checked.domain.operators[h.operator]
        b = F.binding_of(op, h.action)
        state = rt.state()
        assert F.applicable(op, b, state, rt.objs), h.source
        assert F.unmet(effect_literals(op, b), state), h.source
    # the second cube's Reach starts right after StackOn placed the first: close to a placed cube, never
    # the 15 cm clearance of the init sampler
    later = [h for h in states if h.action == ("Reach", "grip", "b")]
    assert later
    restore(rt, later[0])
    assert ("in_goal", ("a",)) in rt.state()
    assert ("away_from", ("grip", "a")) not in rt.state()


def test_restore_reproduces_the_trajectory(checked, pool):
    """Restoring a recorded state and stepping gives the same trajectory as stepping from where it was taken."""
    states, _ = pool
    h = next(s for s in states if s.operator == "StackOn")
    a, b = SceneRuntime(checked, TASK), SceneRuntime(checked, TASK)
    restore(a, h)
    restore(b, h)
    np.testing.assert_array_equal(capture(a, h.action).state, h.state)
    np.testing.assert_array_equal(a.goals, h.goals)
    rng = np.random.default_rng(0)
    for _ in range(15):
        u = rng.uniform(-1, 1, 4)
        for rt in (a, b):
            rt.apply_action(u)
            rt.physics.step(20)
    np.testing.assert_array_equal(a.physics.data.qpos, b.physics.data.qpos)
    assert a.state() == b.state()


def test_pool_round_trip_and_errors(checked, pool, tmp_path):
    states, _ = pool
    p = save_pool(tmp_path / "pool.npz", states, checked.spec_hash(), {"note": "test"})
    header, back = load_pool(p)
    assert header["info"] == {"note": "test"} and header["spec_hash"] == checked.spec_hash()
    assert [(h.task, h.action, h.source, h.scene) for h in back] == [(h.task, h.action, h.source, h.scene) for h in states]
    assert all(h.scene == SceneRuntime(checked, TASK).scene_hash for h in back)
    umask = os.umask(0)
    os.umask(umask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask  # an ordinary file, not mkstemp's owner-only one
    for x, y in zip(back, states):
        np.testing.assert_array_equal(x.state, y.state)
        np.testing.assert_array_equal(x.goals, y.goals)
    with pytest.raises(HandoffError, match="does not exist"):
        load_pool(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2])
    with pytest.raises(HandoffError, match="truncated or corrupt"):
        load_pool(bad)
    other = tmp_path / "other.npz"
    np.savez(other, header=np.frombuffer(json.dumps({"format": "x"}).encode(), dtype=np.uint8))
    with pytest.raises(HandoffError, match="not a sicdsl hand-off pool"):
        load_pool(other)


def test_restore_refuses_another_scene(checked, pool, tmp_path):
    states, _ = pool
    with pytest.raises(HandoffError, match="does not fit the scene"):
        restore(SceneRuntime(checked, "InTowerOfThree"), states[0])
    # a spec that only changes an operator compiles the same scene: its skills can use the pool
    other = tmp_path / "frame.sic"
    other.write_text(f'import "{checked.path}"\nextend operator StackOn(g: gripper, o: cube) {{\n  frame: o.goal\n}}\n')
    from sicdsl.language.checker import check_spec

    c2 = check_spec(other)
    assert c2.spec_hash() != checked.spec_hash()
    skill_task(c2, "StackOn", handoff=states, handoff_fraction=1.0).initialize_episode()
    # a changed scene (heavier cubes) is refused with the cause
    heavy = tmp_path / "heavy.sic"
    heavy.write_text(f'import "{checked.path}"\nextend type cube {{\n  mass = 0.5 kg\n}}\n')
    with pytest.raises(HandoffError, match="another scene"):
        skill_task(check_spec(heavy), "StackOn", handoff=states, handoff_fraction=1.0)


@pytest.mark.parametrize("fraction", [0.0, 1.0])
def test_skill_task_starts_from_the_pool(checked, pool, fraction):
    states, _ = pool
    mine = [h for h in states if h.operator == "StackOn"]
    t = skill_task(checked, "StackOn", random=np.random.RandomState(3), handoff=states, handoff_fraction=fraction)
    assert len(t.handoff) == len(mine)  # other operators' states are not this skill's
    recorded = {h.state.tobytes() for h in mine}
    for _ in range(6):
        t.initialize_episode()
        m, d = t.physics.model.ptr, t.physics.data.ptr
        now = capture(t.rt, ("StackOn", "grip", "a")).state.tobytes()
        assert (now in recorded) == (fraction == 1.0)
        if fraction == 1.0:
            # the binding is the recorded action's, and the goal is that cube's goal position
            assert t.start.action in {h.action for h in mine}
            cube = t.start.action[2]
            np.testing.assert_allclose(t.desired[:3], t.rt.goals[t.rt.idx.entity[cube]])
        del m, d


def test_skill_task_rejects_bad_fraction(checked):
    with pytest.raises(ValueError, match="handoff_fraction"):
        skill_task(checked, "Reach", handoff=[], handoff_fraction=1.5)


def test_cli_errors_name_the_cause(tmp_path, capsys, blocks_path):
    rc = main(["train", str(blocks_path), "--skills", "Reach", "--steps", "10", "--out", str(tmp_path / "r"),
               "--handoff", str(tmp_path / "nope.npz"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 1 and "hand-off pool" in err and "does not exist" in err and "Traceback" not in err
    rc = main(["train", str(blocks_path), "--skills", "Reach", "--steps", "10", "--out", str(tmp_path / "r"),
               "--handoff-fraction", "2", "--no-progress"])
    assert rc == 1 and "--handoff-fraction" in capsys.readouterr().err


def test_cli_handoff_then_train(tmp_path, capsys, blocks_path, checked):
    """`sicdsl handoff` on the shipped skills writes a pool; `sicdsl train --handoff` records it in the manifest."""
    pool_path = tmp_path / "pool.npz"
    assert main(["handoff", str(blocks_path), "--out", str(pool_path), "--episodes", "1", "--open-loop"]) == 0
    header, states = load_pool(pool_path)
    assert states and header["info"]["tasks"] == [TASK] and header["info"]["mode"] == "open"
    assert all(h.task == TASK for h in states)
    out = tmp_path / "run"
    rc = main(["train", str(blocks_path), "--skills", "Reach", "--steps", "100", "--out", str(out), "--handoff",
               str(pool_path), "--handoff-fraction", "1.0", "--no-progress", "--config", "eval_episodes=2",
               "eval_every=100"])
    assert rc == 0, capsys.readouterr().err
    m = json.loads((out / "Reach" / "manifest.json").read_text())
    assert m["handoff"]["states"] == sum(h.operator == "Reach" for h in states)
    assert m["handoff"]["fraction"] == 1.0 and m["handoff"]["tasks"] == [TASK]
