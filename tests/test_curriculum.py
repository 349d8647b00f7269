"""The reverse start curriculum: starts a few random steps from where the operator has just succeeded, moved
further as the skill succeeds from them, drawn the same for the same seed, and resumed exactly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from compilers.dmc.curriculum import ReverseCurriculum, after_literals

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "specs" / "blocks_goalframe_no_reach_retreat.sic"  # LiftUp starts wherever the gripper is


def _curriculum(**kw) -> ReverseCurriculum:
    args = dict(fraction=1.0, first_steps=2, growth=1.5, max_steps=50, advance=0.8, window=5, check_every=1000)
    return ReverseCurriculum(**{**args, **kw})


# ---- the level and its rule ---------------------------------------------------------------------------

def test_after_literals_apply_the_effects_to_the_start():
    start = [("in_goal", ("a",), False), ("grasped", ("g", "a"), False), ("grasped", ("g", "b"), False)]
    effects = [("in_air", ("a",), True), ("grasped", ("g", "a"), True), ("released", ("g",), False)]
    assert after_literals(start, effects) == [("in_goal", ("a",), False), ("grasped", ("g", "b"), False), *effects]


def test_horizon_grows_by_at_least_one_step_per_level_up_to_its_top():
    cur = _curriculum()
    horizons = [cur.horizon_of(k) for k in range(12)]
    assert horizons[:9] == [2, 3, 4, 6, 9, 14, 21, 32, 48] and horizons[9:] == [50] * 3
    assert _curriculum(growth=1.0, first_steps=3, max_steps=6).horizon_of(2) == 5


def test_level_rises_when_a_check_reaches_the_advance_rate():
    cur = _curriculum(advance=0.8)
    assert not cur.judge([True, True, True, False, False], env_steps=1000)  # 0.6
    assert cur.level == 0 and cur.last == 0.6
    assert cur.judge([True, True, True, True, False], env_steps=2000)  # 0.8
    assert cur.level == 1 and cur.horizon == 3
    assert cur.history[-1] == {"level": 1, "horizon": 3, "env_steps": 2000, "checks": 2}
    assert not cur.judge([], env_steps=3000) and cur.level == 1


def test_level_stops_rising_at_the_top():
    cur = _curriculum(advance=0.0, max_steps=4)
    for k in range(10):
        cur.judge([True], env_steps=k)
    assert cur.at_top and cur.horizon == 4 and cur.level == 2 and cur.checks == 10


def test_draws_take_the_fraction_and_stay_within_the_horizon():
    cur = _curriculum(fraction=0.3, level=3)
    rng = np.random.RandomState(0)
    draws = [cur.draw(rng) for _ in range(2000)]
    picked = [d for d in draws if d is not None]
    assert 0.25 < len(picked) / len(draws) < 0.35
    assert {d.steps for d in picked} == set(range(1, cur.horizon + 1)) and {d.level for d in picked} == {3}
    checks = cur.for_checks()
    assert all(checks.draw(rng) is not None for _ in range(200))  # the checks start every episode from it
    assert all(d is None for d in (_curriculum(fraction=0.0).draw(rng) for _ in range(200)))


def test_state_round_trips_and_refuses_another_format():
    cur = _curriculum(advance=0.0)
    for k in range(3):
        cur.judge([True, False], env_steps=k)
    other = _curriculum(advance=0.0)
    other.load_state_dict(json.loads(json.dumps(cur.state_dict())))
    assert other == cur
    with pytest.raises(ValueError, match="not a reverse curriculum state"):
        other.load_state_dict({"format": "something else"})


def test_bad_settings_are_refused():
    for kw in ({"fraction": 1.5}, {"first_steps": 0}, {"max_steps": 1}, {"growth": 0.5}, {"window": 0},
               {"check_every": 0}, {"advance": 2.0}):
        with pytest.raises(ValueError):
            _curriculum(**kw)


# ---- starts in a compiled skill task ------------------------------------------------------------------

@pytest.fixture(scope="module")
def checked():
    import sicdsl

    return sicdsl.check(SPEC)


def _starts(checked, curriculum, seeds) -> list[dict]:
    """Per reset: the gripper's distance to the operator's object, and the observation."""
    import sicdsl

    env = sicdsl.make_env(SPEC, skill="LiftUp", seed=0, checked=checked, curriculum=curriculum, fluents_in_info=False)
    out = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        task = env.task
        s = task.snapshot()
        obj = task.rt.idx.entity[task.start.binding["o"]]
        out.append({"distance": float(np.linalg.norm(s.points[0] - s.points[obj])), "obs": obs,
                    "curriculum": task.curriculum_start})
    return out


def test_first_level_starts_near_the_goal_and_widen_as_the_level_rises(checked):
    seeds = range(24)
    own = [s["distance"] for s in _starts(checked, None, seeds)]
    first = [s["distance"] for s in _starts(checked, _curriculum(), seeds)]
    later = [s["distance"] for s in _starts(checked, _curriculum(level=7), seeds)]
    assert min(own) >= 0.15  # LiftUp's own starts: the gripper at least 15 cm from the cube (away_from)
    assert np.median(first) < 0.05  # a step or two from holding the cube
    assert np.median(first) < np.median(later) and np.mean(later) > 2 * np.mean(first)


def test_starts_are_deterministic_per_seed(checked):
    a, b = _starts(checked, _curriculum(fraction=0.5), range(8)), _starts(checked, _curriculum(fraction=0.5), range(8))
    for x, y in zip(a, b):
        assert x["curriculum"] == y["curriculum"]
        for k in x["obs"]:
            np.testing.assert_array_equal(x["obs"][k], y["obs"][k])
    assert {s["curriculum"] is None for s in a} == {True, False}  # both kinds of start at fraction 0.5
    other = _starts(checked, _curriculum(fraction=0.5), range(8, 16))
    assert any(not np.array_equal(x["obs"]["observation"], y["obs"]["observation"]) for x, y in zip(a, other))


def test_a_task_env_takes_no_curriculum(checked):
    import sicdsl
    from sicdsl.errors import InvalidArgumentError

    with pytest.raises(InvalidArgumentError, match="skill's env"):
        sicdsl.make_env(SPEC, task="InTowerOfTwo", checked=checked, curriculum=_curriculum())


# ---- training: the curriculum is in the checkpoint --------------------------------------------------------

SMALL = ["hidden_sizes=32", "batch_size=32", "eval_every=0", "eval_episodes=2", "checkpoint_seconds=0",
         "curriculum_check_every=100", "curriculum_window=2", "curriculum_advance=0", "curriculum_fraction=1"]


def _train(checked, out: Path, steps: int, resume: bool) -> dict:
    from sicdsl.learning.skillset import train_skill

    return train_skill(checked, str(SPEC), "LiftUp", steps, 0, out, SMALL, resume=resume, progress=False,
                       curriculum="reverse")


def _weights(out: Path) -> dict:
    import torch

    return torch.load(out / "LiftUp" / "policy.pt", weights_only=False)["actor"]


def test_a_resumed_run_continues_the_curriculum_exactly(checked, tmp_path):
    import torch

    whole = _train(checked, tmp_path / "whole", 400, resume=False)
    _train(checked, tmp_path / "split", 200, resume=False)
    split = _train(checked, tmp_path / "split", 400, resume=True)
    assert whole["curriculum"] == split["curriculum"]
    # a check every 100 env steps, each raising the level (advance 0); 200 steps on, the split run's level was
    # read back from its checkpoint, not begun again
    assert whole["curriculum"]["level"] == 4 and [h["env_steps"] for h in whole["curriculum"]["history"]] == [
        0, 100, 200, 300, 400]
    for name, v in _weights(tmp_path / "whole").items():
        torch.testing.assert_close(_weights(tmp_path / "split")[name], v, rtol=0, atol=0, msg=name)


def test_a_run_trained_without_the_curriculum_resumes_with_it(checked, tmp_path, capsys):
    from sicdsl.learning.skillset import train_skill

    train_skill(checked, str(SPEC), "LiftUp", 200, 0, tmp_path, SMALL, resume=False, progress=False)
    capsys.readouterr()
    m = _train(checked, tmp_path, 400, resume=True)
    # the caller (the staged recipe) switched it on: train.log says so, the terminal gets no warning about it
    err, log = capsys.readouterr().err, (tmp_path / "LiftUp" / "train.log").read_text()
    assert "holds no start curriculum" not in err and "changed config fields" not in err
    assert "holds no start curriculum" in log and "start_curriculum: 'none' -> 'reverse'" in log
    assert m["config"]["start_curriculum"] == "reverse" and m["history"][0]["steps"] == 200
    assert [h["env_steps"] for h in m["curriculum"]["history"]] == [0, 300, 400]  # checked from where it resumed


def test_a_resume_that_the_user_gives_the_curriculum_warns(checked, tmp_path, capsys):
    from sicdsl.learning.skillset import train_skill

    train_skill(checked, str(SPEC), "LiftUp", 200, 0, tmp_path, SMALL, resume=False, progress=False)
    capsys.readouterr()
    train_skill(checked, str(SPEC), "LiftUp", 300, 0, tmp_path, SMALL + ["start_curriculum=reverse"], resume=True,
                progress=False)
    err = capsys.readouterr().err
    assert "holds no start curriculum" in err and "changed config fields: start_curriculum: 'none' -> 'reverse'" in err


def test_training_episodes_use_the_curriculum_and_evaluation_does_not(checked, tmp_path):
    import sicdsl
    from compilers.dmc.curriculum import CurriculumChecks
    from sicdsl.learning.ddpg_her import DDPGHERConfig, Trainer

    cur = _curriculum(check_every=100, window=2)

    def env(curriculum=None):
        return sicdsl.make_env(SPEC, skill="LiftUp", checked=checked, curriculum=curriculum, fluents_in_info=False)

    cfg = DDPGHERConfig(hidden_sizes=(32,), batch_size=32, eval_every=100, eval_episodes=2, checkpoint_seconds=0)
    with Trainer(lambda: env(cur), cfg, tmp_path / "run", {}, progress=False, eval_env_fn=env, curriculum=cur,
                 curriculum_env_fn=lambda: env(cur.for_checks())) as tr:
        tr.train(200)
        assert all(e.task.curriculum is cur for e in tr.envs)
        assert all(e.task.curriculum is None for e in tr._eval_env_list())
        assert all(isinstance(e.task.curriculum, CurriculumChecks) for e in tr._curriculum_env_list())
        assert cur.checks == 2 and tr.env_steps == 200  # the checks' episodes are not training steps
    with pytest.raises(ValueError, match="curriculum_env_fn"):
        Trainer(lambda: env(cur), cfg, tmp_path / "other", {}, progress=False, curriculum=cur)


def test_the_curriculum_is_off_by_default_and_a_bad_name_is_refused():
    from sicdsl.learning.ddpg_her import DDPGHERConfig
    from sicdsl.learning.skillset import SkillSetError, start_curriculum

    assert DDPGHERConfig().start_curriculum == "none" and start_curriculum(DDPGHERConfig()) is None
    cur = start_curriculum(DDPGHERConfig(start_curriculum="reverse", curriculum_first_steps=3))
    assert isinstance(cur, ReverseCurriculum) and cur.horizon == 3 and cur.level == 0
    with pytest.raises(SkillSetError, match="unknown start curriculum `forward`"):
        start_curriculum(DDPGHERConfig(start_curriculum="forward"))
    with pytest.raises(SkillSetError, match="curriculum fraction"):
        start_curriculum(DDPGHERConfig(start_curriculum="reverse", curriculum_fraction=2.0))


def test_an_operator_turns_the_curriculum_on_in_its_spec(tmp_path):
    import sicdsl
    from sicdsl.learning.ddpg_her import DDPGHERConfig
    from sicdsl.learning.skillset import spec_config, start_curriculum

    spec = tmp_path / "lift.sic"
    spec.write_text(f'import "{SPEC}"\n'
                    "extend operator LiftUp(g: gripper, o: cube) {\n"
                    '  config { start_curriculum = "reverse"  curriculum_window = 20 }\n'
                    "}\n")
    checked = sicdsl.check(spec)
    cur = start_curriculum(spec_config(checked, "LiftUp", DDPGHERConfig()))
    assert isinstance(cur, ReverseCurriculum) and cur.window == 20
    assert start_curriculum(spec_config(checked, "StackOn", DDPGHERConfig())) is None
