"""`below = mean goal_on(o, *)`: one context slot showing the mean of several objects, and porting skills to it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import sicdsl
from compilers.dmc.state import GRIPPER_OBS, OBJECT_OBS
from sicdsl.language.checker import check_spec
from sicdsl.language.formatter import format_spec
from sicdsl.language.parser import parse_text
from sicdsl.learning.ddpg_her import Normalizer, Policy, build_mlp
from sicdsl.learning.porting import PortError, drop_observation_features, mean_slot_features
from sicdsl.planning import skill_starts, unfilled_context_slots

SPECS = __import__("pathlib").Path(__file__).resolve().parents[1] / "specs"


@pytest.fixture(scope="module")
def framed():
    return check_spec(SPECS / "blocks_goalframe.sic")


def test_mean_slot_parses_formats_and_replaces_the_slot_of_its_name(framed, checked):
    text = 'operator Op(g: gripper, o: cube) {\n  context {\n    below = mean goal_on(o, *)\n  }\n}\n'
    slot = parse_text(text).items[0].context[0]
    assert (slot.name, slot.form, slot.pred, slot.args, slot.max) == ("below", "mean", "goal_on", ["o", "*"], 1)
    assert "below = mean goal_on(o, *)" in format_spec(parse_text(text), text)
    # blocks.sic's `below = goal_on(o, *) max 2` is replaced in place, not joined by a second `below`
    assert [(s.name, s.form) for s in checked.domain.operators["StackOn"].context] == [("below", "related")]
    assert [(s.name, s.form) for s in framed.domain.operators["StackOn"].context] == [("below", "mean")]


def _pyramid_top(spec, checked):
    env = sicdsl.make_env(spec, skill="StackOn", seed=0, checked=checked, skill_tasks=["InPyramid"])
    env.task.starts = [st for st in env.task.starts if st.action == ("StackOn", "grip", "c")]
    return env


def test_the_pyramid_top_sees_the_middle_of_its_bases_below_its_goal(framed, checked):
    env, plain = _pyramid_top(SPECS / "blocks_goalframe.sic", framed), _pyramid_top(SPECS / "blocks.sic", checked)
    o, _ = env.reset(seed=1)
    p, _ = plain.reset(seed=1)  # the same sampler stream: the same scene
    assert env.task.view.obs_dim == GRIPPER_OBS + 2 * OBJECT_OBS  # c, then one slot for both bases
    rt = env.task.rt
    goal = rt.goals[rt.idx.entity["c"]]
    k = GRIPPER_OBS + OBJECT_OBS
    a, b = p["observation"][k:k + OBJECT_OBS], p["observation"][k + OBJECT_OBS:k + 2 * OBJECT_OBS]
    assert a.any() and b.any()  # blocks.sic shows the two bases in two slots
    mean = o["observation"][k:k + OBJECT_OBS]
    np.testing.assert_allclose(mean[:3], (a[:3] + b[:3]) / 2 - goal, atol=1e-9)  # positions in the goal's frame
    np.testing.assert_allclose(mean[3:], (a[3:] + b[3:]) / 2, atol=1e-9)
    assert mean[:3] == pytest.approx([0.0, 0.0, -0.05], abs=0.012)  # where a tower top's one base is


def test_a_mean_slot_on_a_tower_is_its_one_cube_and_is_filled(framed):
    env = sicdsl.make_env(SPECS / "blocks_goalframe.sic", skill="StackOn", seed=0, checked=framed)
    env.task.starts = [env.task.starts[-1]]
    o, _ = env.reset(seed=2)
    rt, k = env.task.rt, GRIPPER_OBS + OBJECT_OBS
    goal = rt.goals[rt.idx.entity["b"]]
    base = rt.snap().points[rt.idx.entity["a"]]
    np.testing.assert_allclose(o["observation"][k:k + 3], base - goal, atol=1e-9)
    assert unfilled_context_slots(framed, "StackOn", skill_starts(framed, "StackOn")) == []


def _policy(obs_dim: int, goal_dim: int, constant: list[int], seed: int = 0) -> Policy:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    o_norm, g_norm = Normalizer(obs_dim), Normalizer(goal_dim)
    x = rng.normal(size=(100, obs_dim))
    x[:, constant] = 0.0  # never varied in "training"
    o_norm.update(x)
    g_norm.update(rng.normal(size=(100, goal_dim)))
    actor = build_mlp(obs_dim + goal_dim, (16, 16), 4, tanh=True)
    return Policy(actor, o_norm, g_norm, -np.ones(4), np.ones(4), (16, 16), {"obs_dim": obs_dim})


def test_dropping_features_the_policy_never_saw_vary_keeps_its_actions():
    drop = [5, 6, 7]
    pol = _policy(10, 3, drop)
    ported = drop_observation_features(pol, drop)
    assert (ported.obs_dim, ported.metadata["obs_dim"]) == (7, 7)
    rng = np.random.default_rng(1)
    obs, goal = rng.normal(size=(50, 10)), rng.normal(size=(50, 3))  # the dropped features hold anything here
    keep = [i for i in range(10) if i not in drop]
    np.testing.assert_allclose(ported.act_unit(obs[:, keep], goal), pol.act_unit(obs, goal), atol=1e-6)


def test_dropping_a_feature_that_varied_is_refused():
    pol = _policy(10, 3, [5, 6])
    with pytest.raises(PortError, match=r"features \[7\] varied in training"):
        drop_observation_features(pol, [5, 6, 7])


def test_mean_slot_features_are_the_old_slots_after_the_first(framed, checked):
    # StackOn observes the gripper, o, then `below`: blocks.sic's second `below` object came after the first
    assert mean_slot_features(framed, "StackOn", "below", 2) == list(range(GRIPPER_OBS + 2 * OBJECT_OBS, GRIPPER_OBS + 3 * OBJECT_OBS))
    with pytest.raises(PortError, match="no `mean` context slot"):
        mean_slot_features(checked, "StackOn", "below", 2)


def test_porting_a_skill_directory_restamps_it_and_refuses_twice(framed, tmp_path):
    import json

    from sicdsl.learning.porting import port_skill_dir
    from sicdsl.learning.skillset import skill_dims, skill_hash

    drop = mean_slot_features(framed, "StackOn", "below", 2)
    goal_dim = skill_dims(framed, "StackOn")["goal_dim"]
    pol = _policy(GRIPPER_OBS + 3 * OBJECT_OBS, goal_dim, drop)  # blocks.sic's layout: o and two `below` slots
    pol.metadata.update(operator="StackOn", skill_hash="old")
    d = tmp_path / "StackOn"
    d.mkdir()
    pol.save(d / "policy.pt")
    (d / "manifest.json").write_text(json.dumps({"operator": "StackOn", "t80": 55000, "skill_hash": "old"}))
    m = port_skill_dir(d, framed, "StackOn", drop, "python examples/port_mean_slot.py ...")
    ported = Policy.load(d / "policy.pt")
    assert ported.obs_dim == skill_dims(framed, "StackOn")["obs_dim"]
    assert m["skill_hash"] == ported.metadata["skill_hash"] == skill_hash(framed, "StackOn")
    assert m["t80"] == 55000 and m["ported"][0]["from"]["skill_hash"] == "old"  # the training record stays
    with pytest.raises(PortError, match="nothing to port"):
        port_skill_dir(d, framed, "StackOn", drop, "again")


def test_a_ported_training_run_resumes_under_the_new_spec(framed, checked, tmp_path):
    """A run of blocks.sic's StackOn (two `below` slots, the second never filled) ported whole to the
    goal-frame spec's mean slot: actor, critic and replay lose those features and `--resume` continues it."""
    import json

    from sicdsl.learning.checkpoint import load_arrays, load_torch
    from sicdsl.learning.porting import port_checkpoint_dir
    from sicdsl.learning.skillset import skill_dims, skill_hash, train_skill

    small = ["hidden_sizes=(32, 32)", "n_envs=1", "eval_every=0", "checkpoint_every=0", "batch_size=16"]
    old, new = tmp_path / "old", tmp_path / "new"
    train_skill(checked, str(SPECS / "blocks.sic"), "StackOn", 100, 0, old, small, resume=False, progress=False)
    drop = mean_slot_features(framed, "StackOn", "below", 2)
    m = port_checkpoint_dir(old / "StackOn", new / "StackOn", framed, "StackOn", drop, "test")
    dims = skill_dims(framed, "StackOn")
    state = load_torch(new / "StackOn" / "checkpoint.pt")
    assert state["actor"]["0.weight"].shape[1] == dims["obs_dim"] + dims["goal_dim"]
    assert state["critic"]["0.weight"].shape[1] == dims["obs_dim"] + dims["goal_dim"] + 4
    assert state["critic_opt"]["state"][0]["exp_avg"].shape == state["critic"]["0.weight"].shape
    assert load_arrays(new / "StackOn" / state["replay_file"])["o"].shape[-1] == dims["obs_dim"]
    assert m["skill_hash"] == skill_hash(framed, "StackOn") and m["ported"][0]["run"] == str(old / "StackOn")
    # the ported actor acts as the old one on every state the old run stored
    before, after = Policy.load(old / "StackOn" / "policy.pt"), Policy.load(new / "StackOn" / "policy.pt")
    o = load_arrays(old / "StackOn" / state["replay_file"])["o"][0, :10].astype(np.float64)
    g = np.zeros((10, dims["goal_dim"]))
    keep = [i for i in range(o.shape[1]) if i not in drop]
    np.testing.assert_allclose(after.act_unit(o[:, keep], g), before.act_unit(o, g), atol=1e-6)
    out = train_skill(framed, str(SPECS / "blocks_goalframe.sic"), "StackOn", 200, 0, new, small, resume=True, progress=False)
    assert out["steps"] >= 200 and out["ported"] == m["ported"]
    assert json.loads((new / "StackOn" / "manifest.json").read_text())["history"][0]["steps"] >= 100
    with pytest.raises(PortError, match="already holds a checkpoint"):
        port_checkpoint_dir(old / "StackOn", new / "StackOn", framed, "StackOn", drop, "again")
