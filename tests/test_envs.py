"""Skill and task environments: Gymnasium adapter, dm-control task classes, SB3 HER, rendering."""

from __future__ import annotations

import numpy as np
import pytest
import sicdsl
from compilers.dmc.tasks import EvalTask, SkillTask, environment
from sicdsl.language import formulas as F
from sicdsl.planning import skill_starts, unfilled_context_slots
from sicdsl.runtime.dmc import task_classes

OPERATORS = ("Reach", "LiftUp", "StackOn")


@pytest.fixture(scope="module")
def envs(checked, blocks_path):
    cache: dict = {}

    def get(skill=None, task=None):
        key = (skill, task)
        if key not in cache:
            cache[key] = sicdsl.make_env(blocks_path, skill=skill, task=task, seed=0, checked=checked)
        return cache[key]

    return get


# ---- Gymnasium -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kw", [{"skill": op} for op in OPERATORS] + [{"task": "InTowerOfThree"}, {"task": "InPyramid"}],
                         ids=lambda kw: next(iter(kw.values())))
def test_gymnasium_check_env(checked, blocks_path, kw):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    env = sicdsl.make_env(blocks_path, seed=0, checked=checked, **kw)
    assert isinstance(env, gym.Env)
    check_env(env, skip_render_check=True)


@pytest.mark.parametrize("kw", [{"skill": "LiftUp"}, {"task": "InTowerOfThree"}], ids=["skill", "task"])
def test_reset_and_step_infos(envs, kw):
    from dm_control.mujoco import Physics

    env = envs(**kw)
    obs, info = env.reset(seed=3)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    for k, v in obs.items():
        assert env.observation_space[k].contains(v), k
    assert isinstance(env.physics, Physics)
    for _ in range(3):
        assert isinstance(info["is_success"], bool)
        fl = info["fluents"]
        assert all(isinstance(f, str) for f in fl) and fl == sorted(fl)
        assert fl == sorted(f"{p}({', '.join(a)})" for p, a in env.runtime.labeller.true_fluents(env.runtime.snap()))
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert reward in (0.0, -1.0) and terminated is False
        assert reward == (0.0 if info["is_success"] else -1.0)
    np.testing.assert_array_equal(env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info), reward)


def test_fluents_in_info_copy_and_pickle_as_the_sorted_list(envs):
    """Infos travel through pipes (SubprocVecEnv) and are deep-copied by SB3's HER buffer: as plain lists."""
    import copy
    import pickle

    env = envs(skill="Reach")
    env.reset(seed=5)
    _, _, _, _, info = env.step(np.zeros(4, dtype=np.float32))
    expect = env.runtime.labeller.names(env.runtime.snap())
    for clone in (pickle.loads(pickle.dumps(info)), copy.deepcopy(info)):
        assert type(clone["fluents"]) is list and clone["fluents"] == expect
    assert len(pickle.dumps(info)) < 2000  # the strings, not the labeller and snapshot behind them
    assert list(info["fluents"]) == expect and len(info["fluents"]) == len(expect)


def test_skill_env_truncates_at_its_time_budget(envs, checked):
    from compilers.dmc.tasks import episode_steps

    env = envs(skill="Reach")
    assert env.episode_length == episode_steps(checked, checked.domain.operators["Reach"]) == 50
    env.reset(seed=0)
    truncated, n = False, 0
    while not truncated:
        *_, truncated, _ = env.step(np.zeros(4, dtype=np.float32))
        n += 1
    assert n == 50


def test_fluents_can_be_left_out(checked, blocks_path):
    env = sicdsl.make_env(blocks_path, skill="Reach", seed=0, checked=checked, fluents_in_info=False)
    _, info = env.reset(seed=0)
    assert "fluents" not in info and "is_success" in info


def test_make_env_argument_errors(checked, blocks_path):
    with pytest.raises(ValueError):
        sicdsl.make_env(blocks_path, checked=checked)
    with pytest.raises(KeyError, match="LiftUp"):
        sicdsl.make_env(blocks_path, skill="LiftUP", checked=checked)
    with pytest.raises(KeyError, match="InTowerOfThree"):
        sicdsl.make_env(blocks_path, task="InTowerOfThre", checked=checked)


def test_seeded_resets_are_reproducible(envs):
    env = envs(skill="StackOn")
    o1, i1 = env.reset(seed=42)
    o2, i2 = env.reset(seed=42)
    for k in o1:
        np.testing.assert_array_equal(o1[k], o2[k])
    assert i1 == i2


# ---- task success --------------------------------------------------------------------------------------------
def _goal_holds(env):
    rt = env.runtime
    return all(F.holds(f, rt.state(), {}, rt.objs) for f in rt.task.goal)


@pytest.mark.parametrize("task", ["InTowerOfThree", "InPyramid"])
def test_task_success_equals_the_goal_formula(envs, task):
    env = envs(task=task)
    _, info = env.reset(seed=1)
    assert info["is_success"] is False and _goal_holds(env) is False
    rt = env.runtime
    # a solved task: realise its goal literals in the episode's scene
    lits = env.task.goal_literals
    assert {lit[0] for lit in lits} == {"in_goal"} and len(lits) == 3
    pl = rt.sampler.realise(rt.physics, lits, np.random.default_rng(0), scene=rt.placement, what=task)
    rt.set_goals(pl)
    obs, reward, _, _, info = env.step(np.array([0, 0, 0, 1.0], dtype=np.float32))  # hold still, open
    assert _goal_holds(env) is True
    assert info["is_success"] is True and reward == 0.0
    assert {f"in_goal({o})" for o in "abc"} <= set(info["fluents"])
    # knock the top cube off its goal: the formula and the success flag go false together
    top = "c"
    adr = rt.idx.free_qpos[rt.idx.entity[top] - 1]
    with rt.physics.reset_context():
        rt.physics.data.qpos[adr:adr + 3] = pl.goals[top] + np.array([0.12, 0.0, -pl.goals[top][2] + 0.025])
    obs, reward, _, _, info = env.step(np.array([0, 0, 0, 1.0], dtype=np.float32))
    assert _goal_holds(env) is False and info["is_success"] is False and reward == -1.0
    assert f"in_goal({top})" not in info["fluents"]


# ---- dm-control ----------------------------------------------------------------------------------------------
def test_task_classes(checked):
    from dm_control.suite import base

    classes = task_classes(checked)
    assert {"ReachSkill", "LiftUpSkill", "StackOnSkill", "InTowerOfTwoTask", "InTowerOfThreeTask", "InPyramidTask",
            "InTwoTowerTask"} <= set(classes)
    assert issubclass(classes["ReachSkill"], SkillTask) and issubclass(classes["InPyramidTask"], EvalTask)
    for name in ("LiftUpSkill", "InTowerOfThreeTask"):
        t = classes[name](random=0)
        assert isinstance(t, base.Task)
        assert classes[name].__name__ == name


@pytest.mark.parametrize("name", ["ReachSkill", "StackOnSkill", "InTowerOfThreeTask"])
def test_dm_env_environment_runs(checked, name):
    import dm_env

    task = task_classes(checked)[name](random=np.random.RandomState(0))
    env = environment(task, 5)
    spec = env.action_spec()
    assert spec.shape == (4,)
    np.testing.assert_array_equal(spec.minimum, -1.0)
    np.testing.assert_array_equal(spec.maximum, 1.0)
    ts = env.reset()
    assert ts.step_type == dm_env.StepType.FIRST
    assert set(ts.observation) == {"observation", "achieved_goal", "desired_goal"}
    assert set(env.observation_spec()) == set(ts.observation)
    n = 0
    while not ts.last():
        ts = env.step(np.random.uniform(-1, 1, 4))
        n += 1
        assert ts.reward in (0.0, -1.0)
        assert ts.observation["observation"].shape == env.observation_spec()["observation"].shape
    assert n == 5
    assert env.physics.timestep() == pytest.approx(0.002)
    assert env.control_timestep() == pytest.approx(0.04)


def test_dm_env_and_gymnasium_agree(checked, blocks_path):
    """The same task class, seed and actions give the same observations via dm_env and via Gymnasium."""
    cls = task_classes(checked)["LiftUpSkill"]
    env = environment(cls(random=np.random.RandomState(9)), 4)
    gym_env = sicdsl.make_env(blocks_path, skill="LiftUp", checked=checked)
    ts = env.reset()
    gym_env.task.reseed(9)
    obs, _ = gym_env.reset()
    rng = np.random.default_rng(0)
    for _ in range(3):
        np.testing.assert_allclose(obs["observation"], ts.observation["observation"], atol=1e-9)
        np.testing.assert_allclose(obs["desired_goal"], ts.observation["desired_goal"], atol=1e-12)
        a = rng.uniform(-1, 1, 4)
        ts = env.step(a)
        obs, *_ = gym_env.step(a)


# ---- Stable-Baselines3 ---------------------------------------------------------------------------------------
def test_sb3_ddpg_with_her_runs(envs):
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import DDPG, HerReplayBuffer

    torch.set_num_threads(1)
    env = envs(skill="Reach")
    model = DDPG("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
                 replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
                 learning_starts=100, batch_size=32, buffer_size=2000, train_freq=1, gradient_steps=1,
                 policy_kwargs=dict(net_arch=[16, 16]), seed=0, verbose=0, device="cpu")
    model.learn(total_timesteps=300)
    assert model.num_timesteps >= 300
    assert model.replay_buffer.size() > 0
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (4,) and np.all(np.abs(action) <= 1.0)
    # HER's relabelled rewards come from the env's compute_reward with batch inputs
    batch = model.replay_buffer.sample(16, env=model._vec_normalize_env)
    assert set(np.unique(batch.rewards.numpy())) <= {0.0, -1.0}


# ---- rendering -----------------------------------------------------------------------------------------------
def test_render_cli_writes_a_png(tmp_path, blocks_path, envs):
    try:
        envs(task="InPyramid").physics.render(height=24, width=32)
    except Exception as e:  # no EGL / OSMesa here
        pytest.skip(f"no offscreen GL backend: {e}")
    from sicdsl.cli import main

    out = tmp_path / "tmp.png"
    try:
        rc = main(["render", str(blocks_path), "--task", "InPyramid", "--out", str(out)])
    except SystemExit as e:  # a CLI may exit instead of returning
        rc = e.code
    assert rc in (0, None)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    import imageio.v3 as iio

    img = iio.imread(out)
    assert img.shape[:2] == (480, 640) and img.std() > 5  # not a blank image


# ---- a widened training mixture: one skill, several scenes ---------------------------------------------------
@pytest.fixture(scope="module")
def wide_spec(tmp_path_factory, blocks_path):
    import shutil

    d = tmp_path_factory.mktemp("wide")
    shutil.copy(blocks_path, d / "blocks.sic")
    p = d / "wide.sic"
    p.write_text('import "blocks.sic"\n'
                 "extend operator Reach(g: gripper, o: cube) { train_on: InTowerOfTwo, InTowerOfThree }\n"
                 "extend operator LiftUp(g: gripper, o: cube) { config { episode_steps = 30 } }\n")
    return p


def test_widened_mixture_serves_every_scene_with_one_observation_size(wide_spec):
    from sicdsl.language.checker import check_spec

    checked = check_spec(wide_spec)
    env = sicdsl.make_env(wide_spec, skill="Reach", checked=checked)
    scenes = set()
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        scenes.add(env.task.start.task)
        assert obs["observation"].shape == (40,)  # gripper + cube + one context cube, in either scene
        p0 = obs["observation"][:3].copy()
        obs, *_ = env.step(np.array([0, 0, 1.0, 1.0], dtype=np.float32))
        assert obs["observation"][2] > p0[2] + 0.005  # the scene observed is the scene stepped
    assert scenes == {"InTowerOfTwo", "InTowerOfThree"}
    assert sicdsl.make_env(wide_spec, skill="LiftUp", checked=checked).episode_length == 30


def test_dm_env_steps_the_scene_of_the_episode(wide_spec):
    """dm_env with a skill trained on two tasks' scenes: each episode steps the physics it observes."""
    from sicdsl.language.checker import check_spec

    cls = task_classes(check_spec(wide_spec))["ReachSkill"]
    task = cls(random=np.random.RandomState(0))
    env = environment(task, 3)
    scenes = set()
    for _ in range(12):
        ts = env.reset()
        scenes.add(task.start.task)
        assert env.physics is task.physics
        p0 = ts.observation["observation"][:3].copy()
        ts = env.step(np.array([0, 0, 1.0, 1.0]))
        assert ts.observation["observation"][2] > p0[2] + 0.005
    assert scenes == {"InTowerOfTwo", "InTowerOfThree"}


def test_skill_starts_along_other_tasks_plans(checked, blocks_path):
    """`skill_tasks` samples a skill's starts along an evaluation task's plan: StackOn of the top cube of a
    three-cube tower starts with the two cubes below placed, and its goal is 12.5 cm up."""
    env = sicdsl.make_env(blocks_path, skill="StackOn", seed=0, checked=checked, skill_tasks=["InTowerOfThree"])
    starts = env.task.starts
    assert [st.action for st in starts] == [("StackOn", "grip", o) for o in ("a", "b", "c")]
    assert {st.task for st in starts} == {"InTowerOfThree"}
    env.task.starts = [starts[2]]
    obs, _ = env.reset(seed=1)
    rt = env.task.rt
    assert rt.task.name == "InTowerOfThree"
    state = rt.state()
    assert {("in_goal", ("a",)), ("in_goal", ("b",)), ("grasped", ("grip", "c"))} <= state
    assert obs["desired_goal"][2] == pytest.approx(0.125)
    default = sicdsl.make_env(blocks_path, skill="StackOn", seed=0, checked=checked)
    assert {st.task for st in default.task.starts} == {"InTowerOfTwo"}


def test_context_slots_no_training_start_fills_are_named(checked):
    """StackOn's `below ... max 2`: InTowerOfTwo never puts two cubes under a goal, InPyramid does."""
    assert unfilled_context_slots(checked, "StackOn", skill_starts(checked, "StackOn")) == ["below[2]"]
    assert unfilled_context_slots(checked, "StackOn", skill_starts(checked, "StackOn", ["InPyramid"])) == []
    assert unfilled_context_slots(checked, "Reach", skill_starts(checked, "Reach")) == []  # `near` has the other cube
