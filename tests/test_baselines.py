"""The monolithic baselines (LR, CB, BP): their rewards on constructed states, the landmarks and stages read off
the training plan, CB's stage curriculum, the object slots, and training and evaluation end to end."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from compilers.dmc.curriculum import ReverseCurriculum
from compilers.dmc.monolithic import (
    MonolithicError,
    SlotLayout,
    Stage,
    StageCurriculum,
    slot_layout,
)
from compilers.dmc.tasks import EvalTask
from sicdsl.language.checker import check_spec
from sicdsl.language.formulas import literal_str
from sicdsl.learning.baselines import (
    METHODS,
    BaselineError,
    baseline_config,
    baseline_envs,
    baseline_plan,
    evaluate_baseline,
    load_baseline,
    train_baseline,
    trainer_config,
)
from sicdsl.learning.ddpg_her import DDPGHERConfig, Normalizer
from sicdsl.learning.skillset import SkillSetError, start_curriculum
from sicdsl.runtime.monolithic import (
    curriculum_stages,
    make_monolithic_env,
    monolithic_episode_steps,
    plan_landmarks,
    task_stage,
)

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "specs" / "blocks.sic"
TASK = "InTowerOfTwo"
TINY = ["hidden_sizes=(16,16)", "batch_size=32", "n_envs=1", "episode_length=20", "eval_episodes=2", "eval_every=0",
        "curriculum_check_every=40", "curriculum_window=2", "curriculum_advance=0", "checkpoint_seconds=0"]


@pytest.fixture(scope="module")
def checked():
    return check_spec(SPEC)


@pytest.fixture(scope="module")
def landmarks(checked):
    return plan_landmarks(checked, TASK)


# ---- constructed states ----------------------------------------------------------------------------------
def _set(task, grip, bodies: dict[str, list[float]]) -> None:
    """Put the gripper's pinch point and each body (upright, at rest) where given, then let the task read it."""
    rt, idx = task.rt, task.rt.idx
    d = rt.physics.data
    d.qvel[:] = 0.0
    d.qpos[idx.grip_qpos] = grip
    for name, xyz in bodies.items():
        a = idx.free_qpos[idx.names.index(name) - 1]
        d.qpos[a:a + 3] = xyz
        d.qpos[a + 3:a + 7] = [1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(rt.physics.model.ptr, rt.physics.data.ptr)
    task.after_step()  # what a control step ends with: the snapshot is read and LR's landmarks are marked


def _goal(task, name: str) -> np.ndarray:
    return task.rt.goals[task.rt.idx.entity[name]].copy()


FAR = [0.3, -0.3, 0.3]  # the gripper far from every body (more than 15 cm), touching nothing


def test_landmarks_are_the_plans_effects_less_what_holds_before_it(landmarks):
    # blocks' plan: Reach, LiftUp, StackOn of a, then of b; released(grip) and not grasped(grip, x) hold before it
    assert [literal_str(lit) for lit in landmarks] == [
        "close_to(grip, a)", "not away_from(grip, a)", "in_air(a)", "grasped(grip, a)", "not released(grip)",
        "in_goal(a)", "close_to(grip, b)", "not away_from(grip, b)", "in_air(b)", "grasped(grip, b)", "in_goal(b)"]


def test_lr_counts_landmarks_achieved_so_far_also_once_undone(checked, landmarks):
    env = make_monolithic_env(checked, TASK, slot_layout(checked, len(landmarks)), "landmarks", seed=0, landmarks=landmarks)
    env.reset(seed=0)
    t = env.task
    far_b = [0.2, -0.25, 0.025]
    _set(t, FAR, {"a": [-0.2, 0.2, 0.025], "b": far_b})
    assert t.get_reward() == 0.0  # nothing achieved: every landmark fails here
    _set(t, [-0.2, 0.2, 0.095], {"a": [-0.2, 0.2, 0.025], "b": far_b})  # 7 cm above a: close_to and not away_from
    assert t.get_reward() == 2.0
    _set(t, FAR, {"a": _goal(t, "a"), "b": far_b})  # gripper gone (both undone), a in its goal: +in_goal(a)
    assert t.get_reward() == 3.0
    assert {literal_str(lit) for lit in t.landmarks_achieved} == {"close_to(grip, a)", "not away_from(grip, a)", "in_goal(a)"}
    _set(t, FAR, {"a": [-0.2, 0.2, 0.025], "b": far_b})  # a moved out again: still counted
    assert t.get_reward() == 3.0
    env.reset(seed=1)  # a new episode forgets them
    _set(env.task, FAR, {"a": [-0.2, 0.2, 0.025], "b": far_b})
    assert env.task.get_reward() == 0.0


def test_bp_reward_is_bodies_in_goal_minus_all(checked):
    env = make_monolithic_env(checked, TASK, slot_layout(checked), "incremental", seed=0, shuffle_slots=True)
    env.reset(seed=4)
    t = env.task
    ga, gb = _goal(t, "a"), _goal(t, "b")
    off = np.array([0.1, 0.0, 0.0])
    _set(t, FAR, {"a": ga + off, "b": ga + off + [0, 0.1, 0]})
    assert t.get_reward() == -2.0
    _set(t, FAR, {"a": ga, "b": ga + off})
    assert t.get_reward() == -1.0
    _set(t, FAR, {"a": ga, "b": gb})
    assert t.get_reward() == 0.0
    _set(t, FAR, {"a": ga + [0.0, 0.015, 0.0], "b": gb})  # 1.5 cm off: within the goal encoding's 2 cm
    assert t.get_reward() == 0.0
    _set(t, FAR, {"a": ga + [0.0, 0.03, 0.0], "b": gb})  # 3 cm off: out (though in_goal's 5 cm still holds under L)
    assert t.get_reward() == -1.0 and env._observe()[2]["is_success"]


def test_cb_binary_reward_asks_for_its_stages_goal(checked):
    stages = curriculum_stages(checked, TASK)
    cur = StageCurriculum(len(stages), advance=0.8, window=2, check_every=100)
    env = make_monolithic_env(checked, TASK, slot_layout(checked), "binary", seed=0, stages=stages, curriculum=cur,
                              shuffle_slots=True)
    env.reset(seed=2)
    t = env.task
    ga, gb = _goal(t, "a"), _goal(t, "b")
    aside = ga + [0.1, 0.0, 0.0]
    _set(t, FAR, {"a": ga, "b": aside})  # stage 1 wants a only
    assert t.get_reward() == 0.0 and t.success()
    cur.level = 2
    env.reset(seed=2)
    _set(env.task, FAR, {"a": ga, "b": aside})  # the whole task wants b too
    assert env.task.get_reward() == -1.0 and not env.task.success()
    _set(env.task, FAR, {"a": ga, "b": gb})
    assert env.task.get_reward() == 0.0 and env.task.success()


def test_vector_rewards_by_hand():
    lay = SlotLayout(3, (("abs_ball", 3, 0.02),), n_landmarks=2)
    # slots: [wanted, x, y, z] x 3, then two landmark flags
    desired = np.array([1, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0, 0, 1, 1], float)
    achieved = np.array([1, 0.01, 0, 0, 1, 1, 1.5, 1, 0, 0, 0, 0, 1, 0], float)
    assert lay.reward("binary", achieved, desired) == -1.0
    assert lay.reward("incremental", achieved, desired) == -1.0
    assert lay.reward("landmarks", achieved, desired) == 1.0
    both = np.stack([achieved, desired])  # vectorised over a leading axis, as HER's relabelled batches need
    np.testing.assert_array_equal(lay.reward("incremental", both, np.stack([desired, desired])), [-1.0, 0.0])


# ---- stages and their curriculum ---------------------------------------------------------------------------
def test_cb_stages_from_the_plans_prefixes(checked):
    stages = curriculum_stages(checked, TASK)
    assert [(s.name, s.goal) for s in stages] == [("first goal", (0,)), ("last goal", (0, 1)), ("whole task", (0, 1))]
    assert stages[0].start is None and stages[2].start is None
    second = stages[1].start  # where Reach(b) starts in the plan: a placed, b not
    assert second.step == 3 and second.action == ("Reach", "grip", "b")
    assert ("in_goal", ("a",), True) in second.literals and ("in_goal", ("b",), True) not in second.literals
    # the waypoints: the plan's states strictly inside each stage (Reach a, LiftUp a, StackOn a, Reach b, ...)
    assert [[w.step for w in s.waypoints] for s in stages] == [[1, 2], [4, 5], [1, 2, 3, 4, 5]]
    assert [w.action[0] for w in stages[1].waypoints] == ["LiftUp", "StackOn"]
    assert [w.step for w in task_stage(checked, TASK).waypoints] == [1, 2, 3, 4, 5]  # LR's and BP's one stage


def test_each_stage_can_run_the_time_its_span_of_the_plan_gives(checked, tmp_path):
    from sicdsl.learning.ddpg_her import Trainer

    stages = curriculum_stages(checked, TASK)  # six 50-step operators: Reach, LiftUp, StackOn a, then b
    assert [s.span_steps for s in stages] == [150, 150, None]  # the whole task: its own 300
    assert [s.episode_steps for s in stages] == [None] * 3  # every stage runs the task's episode unless asked
    plan = baseline_plan(checked, "cb")
    assert plan.for_config(DDPGHERConfig()) is plan  # the default: 'task'
    overrides = [o for o in TINY if not o.startswith("episode_length")] + ["stage_episodes=plan", "curriculum_window=1"]
    cfg = trainer_config(plan, overrides, 0)
    cur = StageCurriculum(3, advance=0.0, window=1, check_every=40)
    envs = baseline_envs(checked, plan, cfg, 0, cur)
    env = envs.train()
    for level, steps in ((0, 150), (1, 150), (2, 300)):
        cur.level = level
        assert env.unwrapped.next_episode_length == steps and env.episode_length == 300
        env.reset(seed=level)
        truncated = [env.step(np.zeros(4))[3] for _ in range(steps)]
        assert truncated[-1] and not any(truncated[:-1])
    cur.level = 0
    meta = plan.for_config(cfg).metadata(checked)
    assert [s.get("episode_steps") for s in meta["stages"]] == [150, 150, None]
    with Trainer(envs.train, cfg, tmp_path, meta, progress=False, eval_env_fn=envs.evaluate, curriculum=cur,
                 curriculum_env_fn=envs.check) as tr:
        tr.train(450)  # advance 0: each check moves on a stage, so the episodes run 150, 150, then 300 steps
        assert tr.buffer.length[:tr.buffer.n_stored].tolist() == [150, 150, 300] and tr.env_steps == 600
    with pytest.raises(BaselineError, match="stage_episodes=plan sets the episode length of a curriculum"):
        trainer_config(baseline_plan(checked, "lr"), ["stage_episodes=plan"], 0)
    with pytest.raises(BaselineError, match="episode_length=20 makes every episode that long"):
        trainer_config(plan, ["stage_episodes=plan", "episode_length=20"], 0)
    with pytest.raises(MonolithicError, match="asks for episodes of 400 steps"):
        make_monolithic_env(checked, TASK, slot_layout(checked), "binary", stages=[Stage("long", None, (0,), episode_steps=400)])
    with pytest.raises(SkillSetError, match="stage_episodes=plan"):
        start_curriculum(DDPGHERConfig(stage_episodes="plan"))
    with pytest.raises(ValueError, match="stage_episodes must be"):
        DDPGHERConfig(stage_episodes="stage")


def test_stage_curriculum_advances_as_declared():
    cur = StageCurriculum(3, advance=0.8, window=5, check_every=100)
    assert not cur.judge([1, 1, 1, 0, 0], 100) and cur.level == 0  # 0.6 < 0.8
    assert cur.judge([1, 1, 1, 1, 0], 200) and cur.level == 1       # 0.8 advances
    assert cur.judge([1] * 5, 300) and cur.level == 2 and cur.at_top
    assert not cur.judge([1] * 5, 400) and cur.level == 2           # never past the last stage
    assert [h["env_steps"] for h in cur.history] == [0, 200, 300]
    again = StageCurriculum(3, advance=0.8, window=5, check_every=100)
    again.load_state_dict(cur.state_dict())
    assert (again.level, again.checks, again.history) == (2, 4, cur.history)


def test_episodes_start_where_the_stage_says(checked):
    stages = curriculum_stages(checked, TASK)
    cur = StageCurriculum(len(stages), advance=0.8, window=2, check_every=100)
    env = make_monolithic_env(checked, TASK, slot_layout(checked), "binary", seed=0, stages=stages, curriculum=cur)
    lay = env.task.layout
    for level, wanted, a_placed in ((0, [1, 0], False), (1, [1, 1], True), (2, [1, 1], False)):
        cur.level = level
        ob, _ = env.reset(seed=5)
        assert env.task.stage is stages[level]
        assert list(ob["desired_goal"][0:2 * lay.slot_goal:lay.slot_goal]) == wanted
        assert (("in_goal", ("a",)) in env.task.rt.state()) == a_placed


def test_starts_along_the_plan_come_from_the_stages_waypoints(checked):
    stages = curriculum_stages(checked, TASK)
    cur = StageCurriculum(len(stages), advance=0.8, window=2, check_every=100)
    lay = slot_layout(checked)
    env = make_monolithic_env(checked, TASK, lay, "binary", seed=0, stages=stages, curriculum=cur, waypoint_fraction=1.0)
    held = 0
    for k in range(6):  # stage 1's waypoints: a reached (LiftUp's start), a held in the air (StackOn's)
        env.reset(seed=k)
        state = env.task.rt.state()
        assert env.task.from_waypoint and not env.task.success() and ("in_goal", ("a",)) not in state
        held += ("grasped", ("grip", "a")) in state
    assert 0 < held < 6
    cur.level = 1  # stage 2's: a placed, and b reached or held
    for k in range(4):
        env.reset(seed=k)
        assert env.task.from_waypoint and ("in_goal", ("a",)) in env.task.rt.state()
    half = make_monolithic_env(checked, TASK, lay, "binary", seed=0, stages=stages, curriculum=cur, waypoint_fraction=0.5)
    drawn = []
    for k in range(40):
        half.reset(seed=k)
        drawn.append(half.task.from_waypoint)
    assert 10 < sum(drawn) < 30


def test_waypoint_starts_move_as_a_reverse_curriculums_levels(checked, monkeypatch):
    stages = curriculum_stages(checked, TASK)
    first = [Stage("held", None, (0,), (stages[0].waypoints[1],))]  # a held in the air, where StackOn(a) starts
    lay = slot_layout(checked)
    kept = {}
    for horizons in ((), (50,)):
        env = make_monolithic_env(checked, TASK, lay, "binary", seed=0, stages=first, waypoint_fraction=1.0,
                                  waypoint_horizons=horizons)
        held = 0
        for k in range(10):
            env.reset(seed=k)
            held += ("grasped", ("grip", "a")) in env.task.rt.state()
        kept[horizons] = held
    assert kept[()] == 10  # the waypoint itself: a held every time
    assert kept[(50,)] < 8  # up to 50 random steps (or none, one choice of two) let go of it
    # how far: one of the horizons, or not moved (one more choice), then 1 .. K steps
    env = make_monolithic_env(checked, TASK, lay, "binary", seed=0, stages=first, waypoint_fraction=1.0,
                              waypoint_horizons=(2, 5))
    moves: list[int] = []
    monkeypatch.setattr(env.task, "_random_steps", lambda k, rng: moves.append(k))
    for k in range(60):
        env.reset(seed=k)
    assert set(moves) <= {1, 2, 3, 4, 5} and 5 in moves and 25 <= len(moves) <= 55  # 2 of 3 moved: 40 expected
    assert ReverseCurriculum(0.5, 2, 1.5, 50, 0.8, 10, 100).horizons() == [2, 3, 4, 6, 9, 14, 21, 32, 48, 50]


def test_lr_from_a_waypoint_counts_the_landmarks_the_plan_passed_before_it(checked, landmarks):
    lay = slot_layout(checked, len(landmarks))
    whole = task_stage(checked, TASK)
    at = {w.step: w for w in whole.waypoints}
    grasped_a = ("grasped", ("grip", "a"), True)  # holds in the plan only between LiftUp(a) and StackOn(a)
    for step, credited in ((1, False), (4, True)):  # LiftUp(a)'s start: not yet; LiftUp(b)'s: passed
        env = make_monolithic_env(checked, TASK, lay, "landmarks", seed=0, landmarks=landmarks, waypoint_fraction=1.0,
                                  stages=[Stage("one", None, whole.goal, (at[step],))])
        ob, _ = env.reset(seed=3)
        state = env.task.rt.state()
        assert ("grasped", ("grip", "a")) not in state
        assert (grasped_a in env.task.landmarks_achieved) == credited
        assert env.task.get_reward() == len(env.task.landmarks_achieved)
    plain = make_monolithic_env(checked, TASK, lay, "landmarks", seed=0, landmarks=landmarks)
    plain.reset(seed=3)
    assert plain.task.landmarks_achieved == []  # from the task's scene: nothing passed


def test_without_waypoints_a_seed_gives_the_chains_scene(checked):
    chain = EvalTask(checked, TASK)
    env = make_monolithic_env(checked, TASK, slot_layout(checked), "binary", stages=[task_stage(checked, TASK)])
    for seed in (1, 4):
        env.task.reseed(seed)
        env.task.initialize_episode()
        chain.reseed(seed)
        chain.initialize_episode()
        np.testing.assert_allclose(env.task.snapshot().points, chain.snapshot().points)
        np.testing.assert_allclose(env.task.rt.goals, chain.rt.goals)


def test_a_baseline_trains_along_the_plan_and_checks_from_the_stage(checked):
    plan = baseline_plan(checked, "cb")
    cfg = trainer_config(plan, ["start_curriculum=plan", "curriculum_fraction=0.25"], 0)
    envs = baseline_envs(checked, plan, cfg, 0)
    train, check, evaluate = envs.train().task, envs.check().task, envs.evaluate().task
    assert (train.waypoint_fraction, check.waypoint_fraction, evaluate.waypoint_fraction) == (0.25, 0.0, 0.0)
    assert train.waypoint_horizons == [2, 3, 4, 6, 9, 14, 21, 32, 48, 50] and train.shuffle_slots and check.shuffle_slots
    assert baseline_envs(checked, plan, trainer_config(plan, [], 0), 0).train().task.waypoint_fraction == 0.0
    with pytest.raises(BaselineError, match="'none' .* or 'plan'"):
        trainer_config(plan, ["start_curriculum=reverse"], 0)  # a skill's curriculum
    with pytest.raises(BaselineError, match="growth must be at least 1"):
        trainer_config(plan, ["start_curriculum=plan", "curriculum_growth=0.5"], 0)
    with pytest.raises(SkillSetError, match="monolithic baseline"):
        start_curriculum(DDPGHERConfig(start_curriculum="plan"))  # a skill starts along the plan already


# ---- object slots ------------------------------------------------------------------------------------------
def test_shuffled_slots_make_every_slot_visible_to_the_normaliser(checked):
    lay = slot_layout(checked)
    assert (lay.n_slots, lay.obs_dim, lay.goal_dim) == (4, 74, 16)  # InTwoTower has four cubes
    seen = {}
    for shuffle in (False, True):
        env = make_monolithic_env(checked, TASK, lay, "binary", seed=0, shuffle_slots=shuffle)
        norm = Normalizer(lay.obs_dim)
        for k in range(12):
            ob, _ = env.reset(seed=k)
            norm.update(ob["observation"][None])
        pos = [10 + s * lay.slot_obs + 1 for s in range(lay.n_slots)]  # each slot's x position
        seen[shuffle] = norm.inv_std[pos] > 0
    assert list(seen[False]) == [True, True, False, False]  # zero-padding: slots 3 and 4 read 0 whatever they hold
    assert all(seen[True])


def test_evaluation_scene_is_the_chains_and_shows_every_cube(checked):
    lay = slot_layout(checked)
    env = make_monolithic_env(checked, "InTwoTower", lay, "binary")
    chain = EvalTask(checked, "InTwoTower")
    for seed in (0, 7):
        env.task.reseed(seed)
        env.task.initialize_episode()
        chain.reseed(seed)
        chain.initialize_episode()
        np.testing.assert_allclose(env.task.snapshot().points[1:5], chain.snapshot().points[1:5])
        ob = env.task.get_observation()
        assert [ob["observation"][10 + s * lay.slot_obs] for s in range(4)] == [1.0] * 4
    assert env.task.episode_steps == monolithic_episode_steps(checked, "InTwoTower") == 12 * 50


def test_training_slots_are_the_training_tasks_bodies_each_in_its_own_slot(checked):
    lay = slot_layout(checked, rule="training", task=TASK)
    assert (lay.n_slots, lay.obs_dim, lay.goal_dim, lay.shuffled) == (2, 42, 8, False)  # 10 + 2 x 16: the paper's input
    assert slot_layout(checked).shuffled  # the default rule shuffles
    plan = baseline_plan(checked, "cb", slots="training")
    assert plan.layout == lay and plan.metadata(checked)["layout"]["rule"] == "training"
    assert plan.metadata(checked)["signature"] != baseline_plan(checked, "cb").metadata(checked)["signature"]
    envs = baseline_envs(checked, plan, trainer_config(plan, [], 0), 0)
    env = envs.train()
    a = next(i for i, n in enumerate(env.task.body_names) if n == "a")
    for k in range(8):  # every training episode: body k in slot k, the slots full
        ob, _ = env.reset(seed=k)
        assert env.task.slots == [0, 1]
        assert [ob["observation"][10 + s * lay.slot_obs] for s in range(2)] == [1.0, 1.0]
        np.testing.assert_allclose(ob["observation"][10 + a * lay.slot_obs + 1:10 + a * lay.slot_obs + 4],
                                   env.task.snapshot().points[1 + a], atol=1e-6)
    with pytest.raises(MonolithicError, match="needs the training task"):
        slot_layout(checked, rule="training")
    with pytest.raises(BaselineError, match="unknown slot rule"):
        baseline_plan(checked, "cb", slots="all")


def test_a_spec_whose_goals_are_encoded_differently_has_no_slot_layout(tmp_path):
    spec = tmp_path / "mixed.sic"  # c's goal in InTowerOfThree adds a height slice that a's and b's lack
    spec.write_text(f'import "{SPEC}"\nextend task InTowerOfThree {{\n  goal: in_air(c)\n}}\n')
    with pytest.raises(MonolithicError, match="one encoding for every body"):
        slot_layout(check_spec(spec))


def test_unknown_reward_is_refused():
    with pytest.raises(MonolithicError, match="unknown monolithic reward"):
        SlotLayout(2, (("abs_ball", 3, 0.02),)).reward("dense", np.zeros(8), np.zeros(8))


# ---- training and evaluation end to end ---------------------------------------------------------------------
def test_method_configs():
    assert baseline_config("lr").relabel_strategy == "none" and not baseline_config("lr").clip_target_q
    assert baseline_config("cb").relabel_strategy == "future" and baseline_config("cb").clip_target_q
    assert baseline_config("bp").relabel_strategy == "future" and not baseline_config("bp").clip_target_q
    with pytest.raises(BaselineError):
        baseline_config("sic")


def test_the_targets_average_after_a_skills_rollout_batch_of_updates(checked):
    plan = baseline_plan(checked, "cb")  # InTowerOfTwo: six operators of 50 steps, one 300-step episode
    assert plan.episode_length == 300 and plan.operator_steps == 50
    assert trainer_config(plan, [], 0).target_cycle_steps == 2 * 50  # the skills' 40 updates per average
    assert trainer_config(plan, ["n_envs=1"], 0).target_cycle_steps == 50
    assert trainer_config(plan, ["target_cycle_steps=0"], 0).target_cycle_steps == 0  # once per rollout batch
    assert trainer_config(plan, ["target_update=update"], 0).target_cycle_steps == 0  # after every update anyway


@pytest.mark.parametrize("method", METHODS)
def test_train_and_evaluate_end_to_end(checked, tmp_path, method):
    out = tmp_path / method
    man = train_baseline(checked, str(SPEC), method, 200, 0, out, TINY, resume=False, progress=False)
    assert man["method"] == method and man["task"] == TASK and man["steps"] == 200
    assert man["config"]["target_cycle_steps"] == 1 * 50  # TINY's one env x blocks.sic's 50-step operators
    assert (out / "policy.pt").exists() and (out / "manifest.json").exists()
    if method == "cb":  # advance 0: every check (every 40 steps) moves on, up to the last of the three stages
        assert man["curriculum"]["level"] == 2 and [h["env_steps"] for h in man["curriculum"]["history"]] == [0, 40, 80]
    if method == "lr":
        assert len(man["landmarks"]) == 11
    b = load_baseline(out, checked)
    assert b.method == method and b.policy.obs_dim == 74
    results = evaluate_baseline(checked, b, "InTwoTower", 2, seed=3, episode_length=10)
    assert len(results) == 2 and all(isinstance(r, bool) for r in results)
    again = train_baseline(checked, str(SPEC), method, 300, 0, out, TINY, resume=True, progress=False)
    assert again["steps"] == 300 and again["history"][0]["steps"] == 200


def test_the_trainer_trains_along_the_plan_and_checks_and_evaluates_from_the_stage(checked, tmp_path, monkeypatch):
    import sicdsl.learning.ddpg_her as ddpg_her

    got = {}

    class Stop(Exception):
        pass

    class Seen:  # stands in for the trainer: what it would build its envs with
        def __init__(self, env_fn, cfg, out, meta, eval_env_fn=None, curriculum_env_fn=None, **kw):
            got.update(train=env_fn, evaluate=eval_env_fn, check=curriculum_env_fn)

        def __enter__(self):
            raise Stop

        def __exit__(self, *exc):
            return False

    monkeypatch.setattr(ddpg_her, "Trainer", Seen)
    with pytest.raises(Stop):
        train_baseline(checked, str(SPEC), "cb", 100, 0, tmp_path, TINY + ["start_curriculum=plan"], resume=False,
                       progress=False)
    fractions = {role: fn().task.waypoint_fraction for role, fn in got.items()}
    assert fractions == {"train": 0.5, "evaluate": 0.0, "check": 0.0}
    assert got["check"]().task.curriculum is not None and got["evaluate"]().task.curriculum is None


def test_a_baseline_trained_along_the_plan_records_it(checked, tmp_path):
    man = train_baseline(checked, str(SPEC), "bp", 100, 0, tmp_path / "bp", TINY + ["start_curriculum=plan"],
                         resume=False, progress=False)
    assert man["steps"] == 100 and man["config"]["start_curriculum"] == "plan"
    assert man["stages"][0]["waypoint_steps"] == [1, 2, 3, 4, 5]


def test_a_baseline_of_training_slots_evaluates_where_its_slots_fit_and_resumes_with_them(checked, tmp_path):
    from sicdsl.learning.baselines import resolve_slots, trained_slots
    from sicdsl.learning.checkpoint import CheckpointError

    out = tmp_path / "cb" / "seed0"
    train_baseline(checked, str(SPEC), "cb", 100, 0, out, TINY, resume=False, progress=False, slots="training")
    b = load_baseline(out, checked)
    assert (b.layout.n_slots, b.layout.rule, b.policy.obs_dim, trained_slots(out)) == (2, "training", 42, "training")
    assert len(evaluate_baseline(checked, b, TASK, 1, episode_length=5)) == 1
    with pytest.raises(BaselineError, match="`InPyramid` has 3 bodies, but baseline .* sees 2"):
        evaluate_baseline(checked, b, "InPyramid", 1, episode_length=5)
    # the folder's rule: taken where --slots is not given, refused where another is, for a resume or a new seed
    assert resolve_slots(out.parent, [0], None, resume=True, overwrite=False) == "training"
    assert resolve_slots(out.parent, [1], None, resume=False, overwrite=False) == "training"
    with pytest.raises(BaselineError, match="resume it with --slots training"):
        resolve_slots(out.parent, [0], "largest", resume=True, overwrite=False)
    with pytest.raises(BaselineError, match="train with --slots training"):
        resolve_slots(out.parent, [1], "largest", resume=False, overwrite=False)
    assert resolve_slots(out.parent, [0], "largest", resume=False, overwrite=True) == "largest"  # replaced: no conflict
    with pytest.raises(CheckpointError, match="signature"):  # the trainer refuses it too, without the flag's name
        train_baseline(checked, str(SPEC), "cb", 200, 0, out, TINY, resume=True, progress=False)
    man = train_baseline(checked, str(SPEC), "cb", 200, 0, out, TINY, resume=True, progress=False, slots="training")
    assert man["steps"] == 200 and man["layout"]["rule"] == "training"


def test_object_slots_are_each_tasks_own_bodies_read_by_shared_networks(checked):
    lay = slot_layout(checked, rule="objects", task=TASK)
    assert (lay.n_slots, lay.obs_dim, lay.goal_dim, lay.shuffled) == (2, 42, 8, False)
    assert lay.object_input == {"obs_head": 10, "obs_slot": 16, "goal_slot": 4, "goal_tail": 0}
    assert slot_layout(checked).object_input is None and slot_layout(checked, rule="training", task=TASK).object_input is None
    assert all(lay.fits(n) for n in (1, 2, 3, 4, 9)) and not lay.fits(0)
    four = lay.for_bodies(4)
    assert (four.n_slots, four.obs_dim, four.rule) == (4, 74, "objects") and slot_layout(checked).for_bodies(2).n_slots == 4
    env = make_monolithic_env(checked, "InTwoTower", four, "binary")
    assert env.object_input == lay.object_input
    env.task.reseed(0)
    env.task.initialize_episode()
    ob = env.task.get_observation()
    assert [ob["observation"][10 + s * 16] for s in range(4)] == [1.0] * 4 and ob["desired_goal"].shape == (16,)
    lr = baseline_plan(checked, "lr", slots="objects")
    assert lr.layout.object_input["goal_tail"] == len(lr.landmarks) == 11
    with pytest.raises(MonolithicError, match="slot rule `objects` needs the training task"):
        slot_layout(checked, rule="objects")


def test_a_baseline_of_object_slots_trains_with_shared_networks_and_evaluates_on_every_task(checked, tmp_path):
    from sicdsl.learning.baselines import resolve_slots, trained_slots
    from sicdsl.learning.ddpg_her import ObjectNet, SlotNormalizer

    out = tmp_path / "lr" / "seed0"
    man = train_baseline(checked, str(SPEC), "lr", 100, 0, out, TINY, resume=False, progress=False, slots="objects")
    assert man["layout"]["rule"] == "objects" and man["layout"]["n_slots"] == 2
    b = load_baseline(out, checked)
    assert isinstance(b.policy.actor, ObjectNet) and isinstance(b.policy.o_norm, SlotNormalizer)
    assert (b.layout.rule, b.policy.obs_dim, trained_slots(out)) == ("objects", 42, "objects")
    for task in checked.domain.tasks:  # two to four cubes, each in its own slot
        assert len(evaluate_baseline(checked, b, task, 1, seed=2, episode_length=5)) == 1
    assert resolve_slots(out.parent, [0], None, resume=True, overwrite=False) == "objects"
    with pytest.raises(BaselineError, match="resume it with --slots objects"):
        resolve_slots(out.parent, [0], "largest", resume=True, overwrite=False)
    again = train_baseline(checked, str(SPEC), "lr", 200, 0, out, TINY, resume=True, progress=False, slots="objects")
    assert again["steps"] == 200 and again["history"][0]["steps"] == 100


def test_a_training_slots_policy_is_refused_on_a_task_with_fewer_bodies(checked, tmp_path):
    out = tmp_path / "cb"  # trained on InPyramid's three cubes, every slot always full
    train_baseline(checked, str(SPEC), "cb", 50, 0, out, TINY, resume=False, progress=False, task="InPyramid",
                   slots="training")
    b = load_baseline(out, checked)
    assert b.layout.n_slots == 3
    with pytest.raises(BaselineError, match="`InTowerOfTwo` has 2 bodies, but baseline .* all its 3 slots full"):
        evaluate_baseline(checked, b, TASK, 1, episode_length=5)
    assert len(evaluate_baseline(checked, b, "InTowerOfThree", 1, episode_length=5)) == 1


def test_a_run_from_before_the_slot_rule_loads_and_resumes_as_largest(checked, tmp_path):
    import torch

    from sicdsl.learning.baselines import resolve_slots, trained_slots

    out = tmp_path / "bp" / "seed0"
    train_baseline(checked, str(SPEC), "bp", 100, 0, out, TINY, resume=False, progress=False)
    for name in ("policy.pt", "checkpoint.pt"):  # as a run trained before the rule existed recorded its layout
        state = torch.load(out / name, weights_only=True)
        assert state["metadata"]["layout"].pop("rule") == "largest"
        torch.save(state, out / name)
    assert trained_slots(out) == "largest" and load_baseline(out, checked).layout.rule == "largest"
    assert resolve_slots(out.parent, [0], None, resume=True, overwrite=False) == "largest"
    with pytest.raises(BaselineError, match="trained with --slots largest"):
        resolve_slots(out.parent, [0], "training", resume=True, overwrite=False)
    assert train_baseline(checked, str(SPEC), "bp", 200, 0, out, TINY, resume=True, progress=False)["steps"] == 200


def test_load_baseline_refuses_what_is_no_baseline(tmp_path, checked):
    with pytest.raises(BaselineError, match="no trained baseline"):
        load_baseline(tmp_path, checked)
