"""The staged recipe of `sicdsl train SPEC` on a tiny budget: rounds are entered, hand-offs recorded, a skill at
its target stops while the others train on, a missed target exits 1 with the skills kept, and a run killed
(-9) mid-round, while it trains or while it measures, resumes to exactly the result of one never interrupted.
(Each trains for real, so these run through the console script only; tests/test_train_cli.py covers both entry
points.)"""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import pytest
from cli_runner import absolute_paths, command, one_error_line, poll_until, sicdsl

from sicdsl.learning.measure import Measurement, episodes_needed, measure, wilson

ROOT = Path(__file__).resolve().parents[1]
TINY = ("--budget", "400", "--rounds", "2", "--no-progress",
        "--recipe", "round_steps=200", "check_every=200", "stall_steps=100000", "handoff_episodes=2",
        "heldback_episodes=2", "max_heldback_episodes=4", "half_width=0.3", "max_measure_episodes=20",
        "--config", "eval_episodes=2", "hidden_sizes=16,16")


def _spec(tmp_path: Path, reach_config: str = "") -> Path:
    """blocks.sic, with a `config { }` block on Reach."""
    text = (ROOT / "specs" / "blocks.sic").read_text()
    head = "operator Reach(g: gripper, o: cube) {"
    assert head in text
    spec = tmp_path / "blocks.sic"
    spec.write_text(text.replace(head, f"{head}\n  config {{ {reach_config} }}") if reach_config else text)
    return spec


def _state(run: Path) -> dict:
    return json.loads((run / "recipe.json").read_text())


# ---- the measurement ------------------------------------------------------------------------------------------
def test_wilson_interval_matches_hand_computed_values():
    lo, hi = wilson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-4)
    lo, hi = wilson(19, 20)
    assert (lo, hi) == (pytest.approx(0.7639, abs=1e-4), pytest.approx(0.9911, abs=1e-4))
    assert wilson(0, 0) == (0.0, 1.0)


def test_episodes_needed_gives_the_first_size_within_the_half_width():
    for p in (0.5, 0.8, 0.95, 1.0):
        n = episodes_needed(p, 0.05)
        lo, hi = wilson(round(p * n), n)
        assert (hi - lo) / 2 <= 0.05
        lo, hi = wilson(round(p * (n - 1)), n - 1)
        assert (hi - lo) / 2 > 0.05 or n > 64  # past 64 the search steps by 5 %
    assert episodes_needed(0.5, 0.05) > episodes_needed(0.95, 0.05) > episodes_needed(1.0, 0.05)


def test_measure_stops_when_precise_when_hopeless_or_when_the_starts_run_out():
    always = measure(lambda kw: True, ({"seed": i} for i in range(10_000)), "samples", half_width=0.05)
    assert always.stopped == "precise" and always.rate == 1.0 and always.half_width <= 0.05
    assert always.episodes == episodes_needed(1.0, 0.05) or always.episodes == 20
    never = measure(lambda kw: False, ({"seed": i} for i in range(10_000)), "samples", 0.05, target=0.95, give_up=True)
    assert never.stopped == "below" and never.episodes == 20
    few = measure(lambda kw: kw["seed"] % 2 == 0, ({"seed": i} for i in range(7)), "handoffs", 0.05)
    assert few.stopped == "exhausted" and (few.successes, few.episodes) == (4, 7)
    assert Measurement.from_json(few.to_json()) == few


def test_a_failed_episode_is_blamed_on_the_skills_that_missed_or_else_on_the_last_one_run():
    from sicdsl.chaining.executor import EpisodeResult, SkillOutcome
    from sicdsl.chaining.handoff import failed_by

    def episode(success: bool, *outcomes: tuple[str, bool]) -> EpisodeResult:
        return EpisodeResult("T", 0, success, [], [SkillOutcome([op, "g", "a"], ok, 10) for op, ok in outcomes], [],
                             None if success else "why", 10, 0)

    assert failed_by(episode(False, ("Reach", True), ("LiftUp", False), ("Reach", True), ("LiftUp", False))) == ["LiftUp"]
    assert failed_by(episode(False, ("Reach", False), ("StackOn", False))) == ["Reach", "StackOn"]
    assert failed_by(episode(False, ("Reach", True), ("StackOn", True))) == ["StackOn"]  # e.g. the goal did not last
    assert failed_by(episode(True, ("Reach", False), ("Reach", True))) == []  # recovered by re-planning
    assert failed_by(episode(False)) == []  # no plan: no skill ran


def test_an_episode_not_solved_at_the_first_try_is_blamed_on_every_skill_that_missed_also_when_recovered():
    from sicdsl.chaining.executor import EpisodeResult, SkillOutcome
    from sicdsl.chaining.handoff import first_try_failed_by, solved_first_try

    def episode(success: bool, *outcomes: tuple[str, bool], replans: int = 0) -> EpisodeResult:
        ran = [SkillOutcome([op, "g", "a"], ok, 10) for op, ok in outcomes]
        after = [o.action for o in ran if not o.success] or [ran[-1].action if ran else []]
        kind = "missed" if any(not o.success for o in ran) else "undone"
        return EpisodeResult("T", 0, success, [], ran, [{"after": after[0], "reason": "why", "kind": kind}] * replans,
                             None if success else "why", 10, 0)

    recovered = episode(True, ("LiftUp", True), ("StackOn", False), ("LiftUp", True), ("StackOn", True), replans=1)
    assert not solved_first_try(recovered) and first_try_failed_by(recovered) == ["StackOn"]
    clean = episode(True, ("LiftUp", True), ("StackOn", True))
    assert solved_first_try(clean) and first_try_failed_by(clean) == []
    # LiftUp knocked a placed cube off (a goal undone, no skill missing its effects): the executor re-planned
    # after it, and the recovery that followed succeeded
    undone = episode(True, ("LiftUp", True), ("StackOn", True), ("LiftUp", True), ("StackOn", True), ("Retreat", True))
    undone.replans = [{"after": ["LiftUp", "g", "b"], "reason": "goal undone: in_goal(a)", "kind": "undone"}]
    assert not solved_first_try(undone) and first_try_failed_by(undone) == ["LiftUp"]
    # StackOn left the gripper away from its cube, so the planned Retreat no longer applied: no skill failed
    # (an open-loop chain runs the Retreat anyway), and the episode counts as solved at the first try
    dropped = episode(True, ("LiftUp", True), ("StackOn", True), ("LiftUp", True), ("StackOn", True))
    dropped.replans = [{"after": ["StackOn", "g", "a"], "reason": "Retreat(g, a) no longer applies", "kind": "dropped"}]
    assert solved_first_try(dropped) and first_try_failed_by(dropped) == []
    # a skill's motion broke what the next one needs: the new plan is not the rest with steps left out
    broke = episode(True, ("LiftUp", True), ("StackOn", True), ("PutDown", True), ("LiftUp", True), ("StackOn", True))
    broke.replans = [{"after": ["StackOn", "g", "a"], "reason": "LiftUp(g, b) no longer applies", "kind": "invalid"}]
    assert not solved_first_try(broke) and first_try_failed_by(broke) == ["StackOn"]
    unknown = episode(True, ("LiftUp", True), ("StackOn", True))  # recorded before re-plans had a kind
    unknown.replans = [{"after": ["LiftUp", "g", "a"], "reason": "goal undone: in_goal(a)"}]
    assert not solved_first_try(unknown) and first_try_failed_by(unknown) == ["LiftUp"]
    assert first_try_failed_by(episode(False, ("Reach", False), ("StackOn", False))) == ["Reach", "StackOn"]
    assert first_try_failed_by(episode(False)) == [] and not solved_first_try(episode(False))


def test_chain_statistics_add_up_over_the_training_and_held_back_episodes():
    from sicdsl.chaining.recipe import _add_chains, _no_chains

    empty = _no_chains()
    train = {"episodes": {"T": 100}, "wins": {"T": 90}, "success": {"T": 0.9}, "failed_by": {"T": {"B": 6, "A": 4}},
             "first_try_wins": {"T": 80}, "first_try_failed_by": {"T": {"B": 15, "A": 5}}}
    held = {"episodes": {"T": 50}, "wins": {"T": 49}, "failed_by": {"T": {"B": 1}},
            "first_try_wins": {"T": 45}, "first_try_failed_by": {"T": {"B": 5}}}
    total = _add_chains(_add_chains(empty, train), held)
    assert total == {"episodes": {"T": 150}, "wins": {"T": 139}, "failed_by": {"T": {"A": 4, "B": 7}},
                     "first_try_wins": {"T": 125}, "first_try_failed_by": {"T": {"A": 5, "B": 20}}}
    assert empty == _no_chains()  # not changed in place
    # a pool recorded before wins and blame were kept: the wins from its rate, and no first tries for the task
    old_pool = {"episodes": {"T": 50}, "success": {"T": 0.96}}
    for total in (_add_chains(_add_chains(empty, train), old_pool), _add_chains(_add_chains(empty, old_pool), train)):
        assert total["episodes"] == {"T": 150} and total["wins"] == {"T": 138}
        assert total["first_try_wins"] == {} and total["first_try_failed_by"] == {}


@pytest.mark.parametrize("measure", ["first_try", "solved"])
def test_the_chains_are_counted_and_blamed_by_the_chosen_measure_and_old_pools_by_the_one_they_have(
        tmp_path, monkeypatch, measure):
    import dataclasses

    from sicdsl.chaining.recipe import RunSpec, SkillWork, pool_paths
    from sicdsl.language.checker import check_spec
    from sicdsl.learning.schedule import RecipeConfig

    spec = ROOT / "specs" / "blocks.sic"
    run = RunSpec(str(spec), 0, str(tmp_path), ("Reach", "LiftUp", "StackOn"), (),
                  tuple(dataclasses.asdict(RecipeConfig(chain_measure=measure)).items()))
    work = SkillWork(check_spec(str(spec)), run, log=lambda line: None)
    train = {"episodes": {"T": 100}, "wins": {"T": 99}, "failed_by": {"T": {"LiftUp": 1}},
             "first_try_wins": {"T": 80}, "first_try_failed_by": {"T": {"StackOn": 19, "LiftUp": 1}}}
    held = {"held_back": True, "chains": {"episodes": {"T": 100}, "wins": {"T": 100}, "failed_by": {"T": {}},
                                          "first_try_wins": {"T": 90}, "first_try_failed_by": {"T": {"StackOn": 10}}}}
    infos = dict(zip(pool_paths(tmp_path, 3), (train, held)))
    monkeypatch.setattr(SkillWork, "_pool_info", lambda self, path: infos[path])
    stats = work.chain_stats(3)
    assert stats["solved"] == {"T": 0.995} and stats["first_try"] == {"T": 0.85} and stats["measure"] == measure
    if measure == "first_try":
        assert stats["success"] == {"T": 0.85} and stats["failed_by"] == {"T": {"LiftUp": 1, "StackOn": 29}}
    else:
        assert stats["success"] == {"T": 0.995} and stats["failed_by"] == {"T": {"LiftUp": 1}}
    assert all(work._counts_first_tries(p) for p in infos)
    # a held-back pool of an older release: the first tries of neither count, the solved episodes decide
    held["chains"] = {k: held["chains"][k] for k in ("episodes", "wins", "failed_by")}
    stats = work.chain_stats(3)
    assert stats["measure"] == "solved" and stats["success"] == {"T": 0.995} and stats["first_try"] == {}
    assert work._counts_first_tries(pool_paths(tmp_path, 3)[1]) == (measure == "solved")


def test_an_overwrite_killed_while_it_cleared_the_old_states_clears_them_again_when_resumed(tmp_path):
    """The marker an --overwrite run leaves while it deletes the previous run's states makes a resume (without
    --overwrite) finish the job: no old `started` state survives to be resumed as the new run's."""
    import dataclasses

    from sicdsl.chaining.recipe import OVERWRITING, RunSpec, SeedRun, recipe_owns
    from sicdsl.language.checker import check_spec
    from sicdsl.learning.schedule import RecipeConfig

    spec = ROOT / "specs" / "blocks.sic"
    (tmp_path / "recipe").mkdir()
    old = {"operator": "Reach", "steps": 5000, "started": True, "status": "met", "rounds": []}
    (tmp_path / "recipe" / "Reach.json").write_text(json.dumps(old))
    (tmp_path / "Reach").mkdir()
    (tmp_path / "Reach" / "policy.pt").write_bytes(b"the previous run's")
    (tmp_path / OVERWRITING).touch()  # killed after recipe.json went, before the skill states did
    assert recipe_owns(tmp_path, "LiftUp")  # the up-front check of --resume takes every folder as the run's
    run = RunSpec(str(spec), 0, str(tmp_path), ("Reach", "LiftUp", "StackOn"), (),
                  tuple(dataclasses.asdict(RecipeConfig()).items()))
    SeedRun(check_spec(str(spec)), run, log=lambda line: None)
    state = json.loads((tmp_path / "recipe" / "Reach.json").read_text())
    assert state["replaces"] is True and state["started"] is False and state["status"] == "pending"
    assert not (tmp_path / OVERWRITING).exists() and not (tmp_path / "recipe" / "LiftUp.json").exists()


def test_a_chain_measure_that_does_not_exist_is_refused_with_the_ones_that_do(tmp_path):
    err = one_error_line(sicdsl("train", str(ROOT / "specs" / "blocks.sic"), "--recipe", "chain_measure=open",
                                "--out", "run", cwd=tmp_path))
    assert "chain_measure must be one of first_try, solved, not `open`" in err and not (tmp_path / "run").exists()


def _decide(tmp_path, monkeypatch, chains: dict, failed_by: dict, samples: float, handoffs: float):
    """A SkillWork with a chain target of 95 % whose measurements and chain statistics are given (no skill
    is run)."""
    import dataclasses

    from sicdsl.chaining.recipe import RunSpec, SkillWork
    from sicdsl.language.checker import check_spec
    from sicdsl.learning.schedule import RecipeConfig

    spec = ROOT / "specs" / "blocks.sic"
    run = RunSpec(str(spec), 0, str(tmp_path), ("Reach", "LiftUp", "StackOn"), (),
                  tuple(dataclasses.asdict(RecipeConfig(chain_target=0.95)).items()))
    work = SkillWork(check_spec(str(spec)), run, log=lambda line: None)
    monkeypatch.setattr(SkillWork, "_steps", lambda self, op, rec: 100_000)
    monkeypatch.setattr(SkillWork, "_states", lambda self, path, op=None: ["a held-back state"])
    monkeypatch.setattr(SkillWork, "_measure", lambda self, op, rec, pool, target, give_up: (
        Measurement(round(100 * samples), 100, "samples") if pool is None else
        Measurement(round(100 * handoffs), 100, "handoffs")))
    monkeypatch.setattr(SkillWork, "chain_stats", lambda self, k: {
        "success": chains, "episodes": {t: 300 for t in chains}, "failed_by": failed_by})
    return work


def test_short_chains_raise_the_target_of_the_skill_blamed_most_and_only_once_per_round(tmp_path, monkeypatch):
    work = _decide(tmp_path, monkeypatch, {"InTowerOfTwo": 0.90}, {"InTowerOfTwo": {"StackOn": 8, "LiftUp": 3}},
                   samples=0.98, handoffs=0.96)
    stack = work.measure_after("StackOn", 2)
    assert [(e["round"], e["target"]) for e in stack["raised"]] == [(2, 0.98)]  # failure rate 4 % halved
    assert "InTowerOfTwo chained 90%" in stack["raised"][0]["why"] and "8 of its 11" in stack["raised"][0]["why"]
    assert stack["status"] == "pending" and stack["met_base"] and work.target("StackOn", stack) == 0.98
    assert work.measure_after("StackOn", 2)["raised"] == stack["raised"]  # a job run again decides the same
    lift = work.measure_after("LiftUp", 2)  # 3 failures, under half of StackOn's 8: not blamed
    assert lift["raised"] == [] and lift["status"] == "met"
    # the raise stays in force in later rounds, also once the chains are at their target
    work = _decide(tmp_path, monkeypatch, {"InTowerOfTwo": 0.97}, {"InTowerOfTwo": {"StackOn": 9}}, 0.97, 0.99)
    stack = work.measure_after("StackOn", 3)
    assert [e["round"] for e in stack["raised"]] == [2] and stack["status"] == "pending"


def test_a_target_is_measured_to_the_failure_rate_it_allows_and_a_raise_measures_again(tmp_path, monkeypatch):
    import dataclasses

    from sicdsl.chaining import recipe
    from sicdsl.chaining.recipe import SkillWork
    from sicdsl.learning.schedule import RecipeConfig

    measure_as_it_is = SkillWork._measure
    cfg = RecipeConfig()
    assert cfg.precision(0.95) == 0.05 and cfg.precision(0.99) == pytest.approx(0.01)
    assert cfg.precision(0.98) == pytest.approx(0.02) and cfg.precision(1.0) == 0.01  # never finer than ±1
    assert RecipeConfig(half_width=0.02).precision(0.9) == 0.02
    work = _decide(tmp_path, monkeypatch, {"InTowerOfTwo": 0.90}, {"InTowerOfTwo": {"StackOn": 8}},
                   samples=0.98, handoffs=0.98)
    asked = []
    monkeypatch.setattr(SkillWork, "_measure", lambda self, op, rec, pool, target, give_up: (
        asked.append((pool is None, target)) or Measurement(98, 100, "samples" if pool is None else "handoffs")))
    stack = work.measure_after("StackOn", 2)
    assert stack["raised"][0]["target"] == 0.99  # 2 % failures halved
    assert asked == [(True, 0.95), (False, 0.95), (True, 0.99), (False, 0.99)]  # again, to ±1 point
    assert stack["status"] == "pending"
    asked.clear()  # a raise the precision already allows measures nothing again
    work.per_skill["StackOn"] = dataclasses.replace(work.per_skill["StackOn"], half_width=0.005)
    work.measure_after("StackOn", 2)
    assert asked == [(True, 0.95), (False, 0.95)]
    # the measurement itself runs to that precision, and is cached apart from the coarser one
    monkeypatch.undo()
    work = _decide(tmp_path, monkeypatch, {}, {}, 1.0, 1.0)
    monkeypatch.setattr(SkillWork, "_measure", measure_as_it_is)
    monkeypatch.setattr("sicdsl.learning.skillset.load_skills", lambda paths, checked: {"StackOn": None})
    ran = []
    monkeypatch.setattr(recipe, "measure_skill", lambda *a, half_width, **kw: (
        ran.append(half_width) or Measurement(200, 200, "samples", "precise")))
    rec = work.skill("StackOn")
    for target in (0.95, 0.99, 0.99):
        work._measure("StackOn", rec, None, target, give_up=False)
    assert ran == [0.05, 0.01] and len(rec["measurements"]) == 2
    assert "100000||0.05|full" in rec["measurements"]  # the defaults keep the keys of runs recorded before


@pytest.mark.parametrize("raised", [None, 0.99])
def test_held_back_episodes_are_recorded_for_the_precision_of_each_operators_target(tmp_path, monkeypatch, raised):
    """One StackOn state per held-back episode: 85 are needed at 95 % (±5), 445 at a raised 99 % (±1), where
    the cap of 200 episodes stops the recording."""
    from types import SimpleNamespace

    from sicdsl.chaining import recipe
    from sicdsl.chaining.recipe import SkillWork

    work = _decide(tmp_path, monkeypatch, {}, {}, 1.0, 1.0)
    if raised:
        rec = work.skill("StackOn")
        rec["raised"] = [{"round": 1, "target": raised, "why": "chains"}]
        work._save_skill(rec)
    batches = []
    monkeypatch.setattr(SkillWork, "_chained_skills", lambda self: {})
    monkeypatch.setattr(recipe, "save_pool", lambda path, states, spec_hash, info: path.parent.mkdir(
        parents=True, exist_ok=True) or path.write_bytes(b""))
    monkeypatch.setattr(SkillWork, "_forget", lambda self, path: None)
    monkeypatch.setattr(recipe, "collect_handoffs", lambda checked, skills, tasks, n, mode, first_seed, log=None: (
        batches.append(n) or [SimpleNamespace(operator="StackOn") for _ in range(n)],
        {"episodes": {tasks[0]: n}, "wins": {tasks[0]: n}, "failed_by": {}}))
    work.record_pools(2)
    assert batches[0] == 100  # the training pool
    held = batches[1:]
    assert sum(held) == (200 if raised else 100) and held[0] == 50 and set(held[1:]) == {25}


def test_chains_at_their_target_judge_the_hand_offs_but_not_the_samples(tmp_path, monkeypatch):
    work = _decide(tmp_path, monkeypatch, {"InTowerOfTwo": 0.96}, {"InTowerOfTwo": {"StackOn": 12}},
                   samples=0.97, handoffs=0.83)
    stack = work.measure_after("StackOn", 3)
    assert stack["status"] == "met" and stack["judged_by_chains"] and stack["raised"] == []
    work = _decide(tmp_path, monkeypatch, {"InTowerOfTwo": 0.96}, {}, samples=0.90, handoffs=1.0)
    assert work.measure_after("LiftUp", 3)["status"] == "pending"
    work = _decide(tmp_path, monkeypatch, {"InTowerOfTwo": 0.94}, {}, samples=0.97, handoffs=0.83)
    stack = work.measure_after("StackOn", 3)  # chains short (and StackOn not blamed): the hand-offs decide
    assert stack["status"] == "pending" and not stack["judged_by_chains"]


# ---- the command ----------------------------------------------------------------------------------------------
def test_a_resumed_run_records_again_the_last_pools_that_lack_the_first_tries_and_gets_the_same_states(tmp_path):
    """A run recorded before the chains' first tries were counted, resumed under the first-try measure, records
    its last round's hand-offs again: the same skills record the same states, now with the first tries."""
    import numpy as np

    from compilers.dmc.handoff import load_pool, save_pool

    spec = _spec(tmp_path)
    args = ("train", str(spec), "--retrain", "--chain-measure", "first_try", *TINY)  # the default chain target
    one_error_line(sicdsl(*args, cwd=tmp_path))  # the tiny skills miss their targets: exit 1, run finished
    run = tmp_path / "runs" / "blocks" / "seed0"
    last = max(_state(run)["chains"], key=int)
    before = {}
    for name in (f"round{last}.npz", f"round{last}_heldback.npz"):
        header, states = load_pool(run / "pools" / name)
        info = header["info"]
        for stats in (info, info.get("chains") or {}):  # as a pool of an older release reads
            stats.pop("first_try_wins", None)
            stats.pop("first_try_failed_by", None)
        save_pool(run / "pools" / name, states, header["spec_hash"], info)
        before[name] = states
    state = _state(run)
    state["chain_rates"].pop(last)
    (run / "recipe.json").write_text(json.dumps(state))
    r = sicdsl(*args, "--resume", cwd=tmp_path)
    one_error_line(r)
    assert f"round {last}'s hand-offs were recorded without counting the chains' first tries" in r.stdout
    for name, states in before.items():
        header, again = load_pool(run / "pools" / name)
        info = header["info"] if "heldback" not in name else header["info"]["chains"]
        assert set(info["first_try_wins"]) == {"InTowerOfTwo"}
        assert [h.action for h in again] == [h.action for h in states]
        assert all(np.array_equal(a.state, b.state) for a, b in zip(again, states))
    assert set(_state(run)["chain_rates"][last]["first_try"]) == {"InTowerOfTwo"}
    # only the held-back pool lacking them: only it is recorded again, and the log says so
    name = f"round{last}_heldback.npz"
    header, states = load_pool(run / "pools" / name)
    header["info"]["chains"].pop("first_try_wins")
    save_pool(run / "pools" / name, states, header["spec_hash"], header["info"])
    train_bytes = (run / "pools" / f"round{last}.npz").read_bytes()
    r = sicdsl(*args, "--resume", cwd=tmp_path)
    one_error_line(r)
    assert f"recording the hand-offs of round {last}: 2 held-back closed-loop episodes per task" in r.stdout
    assert (run / "pools" / f"round{last}.npz").read_bytes() == train_bytes
    assert "first_try_wins" in load_pool(run / "pools" / name)[0]["info"]["chains"]


def test_a_resumed_round_trains_the_skills_it_was_entered_with_whatever_the_statuses_say_now(tmp_path):
    """A run killed while the measurements after round 1 change statuses (LiftUp, met when round 1 was entered,
    dropped to pending) resumes round 1 with its own trainees: LiftUp trains in round 2, on round 2's hand-offs,
    as in the run never interrupted."""
    import dataclasses

    from sicdsl.chaining.recipe import RunSpec, SeedRun
    from sicdsl.language.checker import check_spec
    from sicdsl.learning.schedule import RecipeConfig

    spec = ROOT / "specs" / "blocks.sic"
    checked = check_spec(str(spec))
    run = RunSpec(str(spec), 0, str(tmp_path), ("Reach", "LiftUp", "StackOn"), (),
                  tuple(dataclasses.asdict(RecipeConfig()).items()))
    first = SeedRun(checked, run, log=lambda line: None)
    assert [j.operator for j in first.ready()] == ["Reach", "LiftUp", "StackOn"]  # round 0: every skill
    for op, status in (("Reach", "met"), ("LiftUp", "pending"), ("StackOn", "pending")):
        first.skills[op]["status"] = status
        first.work._save_skill(first.skills[op])
    first.state.update(round=1, trains={"0": ["Reach", "LiftUp", "StackOn"], "1": ["StackOn"]})
    first._save()
    resumed = SeedRun(checked, run, log=lambda line: None)
    assert [(j.kind, j.round, j.operator) for j in resumed.ready()] == [("train", 1, "StackOn")]


def test_a_skill_at_its_target_stops_while_the_others_enter_the_next_round(tmp_path):
    spec = _spec(tmp_path, "target = 0")  # Reach's own target: met by any skill at its first check
    r = sicdsl("train", str(spec), "--retrain", "--chain-target", "0", *TINY, cwd=tmp_path)  # the skills alone
    err = one_error_line(r)  # LiftUp and StackOn cannot reach 95% in 400 steps
    assert "missed the target" in err and "LiftUp (seed 0)" in err and "StackOn (seed 0)" in err and "Reach" not in err
    run = tmp_path / "runs" / "blocks" / "seed0"
    state = _state(run)
    reach, lift = state["skills"]["Reach"], state["skills"]["LiftUp"]
    assert [(e["round"], e["stopped"]) for e in reach["rounds"]] == [(0, "target")]
    assert reach["status"] == "met" and reach["steps"] == 200
    assert [(e["round"], e["stopped"]) for e in lift["rounds"]] == [(0, "round steps"), (1, "budget")]
    assert lift["status"] == "missed" and lift["steps"] == 400
    for k in (1, 2):  # each round ends with hand-offs recorded by chaining the skills as they stood
        assert (run / "pools" / f"round{k}.npz").is_file() and (run / "pools" / f"round{k}_heldback.npz").is_file()
    from compilers.dmc.handoff import load_pool

    header, states = load_pool(run / "pools" / "round1.npz")
    assert header["info"]["round"] == 1 and any(h.operator == "Reach" for h in states)
    # the summary table names every skill and its verdict
    rows = {ln.split()[1]: ln for ln in r.stdout.splitlines() if ln.startswith("0 ")}
    assert "at target" in rows["Reach"] and "MISSED 95%" in rows["LiftUp"]
    # and the chains of the training task with the final skills, as recorded after the last round
    last = max(state["chains"], key=int)
    chains, episodes = state["chains"][last], state["chain_episodes"][last]
    assert episodes["InTowerOfTwo"] >= 4  # the training episodes and the held-back ones
    rates = state["chain_rates"][last]
    solved, first = rates["solved"]["InTowerOfTwo"], rates["first_try"]["InTowerOfTwo"]
    assert first <= solved and chains["InTowerOfTwo"] == solved  # the chains' measure: solved by default
    assert (f"seed 0: the training tasks chained with the final skills, closed loop: "
            f"InTowerOfTwo {100 * solved:.0f}% solved, {100 * first:.0f}% at the first try "
            f"of {episodes['InTowerOfTwo']}") in r.stdout
    for op in ("Reach", "LiftUp", "StackOn"):
        manifest = json.loads((run / op / "manifest.json").read_text())
        assert manifest["measured"]["status"] == state["skills"][op]["status"]
        assert manifest["measured"]["samples"]["episodes"] >= 20
        assert absolute_paths(manifest) == [], op
    assert absolute_paths(state) == []
    # the second round continues LiftUp's run: its manifest keeps one history entry per round, not per chunk
    assert [h.get("leg") for h in json.loads((run / "LiftUp" / "manifest.json").read_text())["history"]] == ["round 0"]


def test_a_staged_run_is_refused_without_resume_and_finishes_with_it(tmp_path):
    spec = _spec(tmp_path, "target = 0")
    args = ("train", str(spec), "--retrain", "--skills", "Reach", "--chain-target", "0", *TINY)
    assert sicdsl(*args, cwd=tmp_path).returncode == 0
    run = tmp_path / "runs" / "blocks" / "seed0"
    before = (run / "recipe.json").read_bytes()
    assert "--resume" in one_error_line(sicdsl(*args, cwd=tmp_path))
    r = sicdsl(*args, "--resume", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (run / "recipe.json").read_bytes() == before  # decided already: nothing measured or trained again
    # the library finds what `sicdsl train SPEC` wrote into runs/<spec name>/ before the shipped skills
    r = sicdsl("eval", str(spec), "--task", "InTowerOfTwo", "--episodes", "1", "--no-progress", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    note = next(ln for ln in r.stderr.splitlines() if ln.startswith("note: skills found by their skill hash"))
    assert "Reach from runs/blocks" in note and "LiftUp from shipped blocks" in note


def test_chains_under_their_target_raise_the_target_of_the_skill_that_fails_them(tmp_path):
    # Reach meets its own target (0) at its first check, but a skill of 200 env steps fails the chains, which
    # the shipped LiftUp and StackOn serve: the chains' rule blames Reach and raises its target
    spec = _spec(tmp_path, "target = 0")
    r = sicdsl("train", str(spec), "--retrain", "--skills", "Reach", "--chain-target", "90%", *TINY, cwd=tmp_path)
    err = one_error_line(r)
    assert "every skill is at its target, but the chains fall short of theirs" in err
    assert "InTowerOfTwo" in err and "under 90% (seed 0)" in err
    run = tmp_path / "runs" / "blocks" / "seed0"
    state = _state(run)
    reach = state["skills"]["Reach"]
    failures = state["chain_failures"]["1"]["InTowerOfTwo"]
    assert failures.get("Reach", 0) >= 1 and state["chains"]["1"]["InTowerOfTwo"] < 0.9
    raised = reach["raised"][0]
    assert raised["round"] == 1 and 0 < raised["target"] <= 0.99 and "InTowerOfTwo chained" in raised["why"]
    # it trained on in round 1 although it met its own target, to its budget; its own verdict stays "met"
    assert [e["round"] for e in reach["rounds"]] == [0, 1] and reach["steps"] == 400
    assert reach["status"] == "met" and reach["met_base"]
    row = next(ln for ln in r.stdout.splitlines() if ln.startswith("0 ") and ln.split()[1] == "Reach")
    assert f"> {100 * raised['target']:.1f}".rstrip("0").rstrip(".") in row and "at target" in row
    manifest = json.loads((run / "Reach" / "manifest.json").read_text())
    assert manifest["measured"]["raised"] == reach["raised"]
    # resumed with other settings, the run decides with them and says so: chains no longer judged, it is done
    r = sicdsl("train", str(spec), "--retrain", "--skills", "Reach", "--chain-target", "0", *TINY, "--resume",
               cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "the recipe's settings changed since" in r.stdout and "chain_target 0.9 -> 0.0" in r.stdout
    assert _state(run)["config"]["chain_target"] == 0.0
    # a plain --resume keeps the settings the run has now (no note, nothing re-decided)
    before = (run / "recipe.json").read_bytes()
    r = sicdsl("train", str(spec), "--retrain", "--skills", "Reach", "--resume", "--no-progress", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "settings changed" not in r.stdout and (run / "recipe.json").read_bytes() == before


def test_recipe_flags_and_bad_targets_are_one_line(tmp_path):
    spec = str(ROOT / "specs" / "blocks.sic")
    assert "--target is a setting of the staged recipe" in one_error_line(
        sicdsl("train", spec, "--steps", "100", "--target", "90%", cwd=tmp_path))
    assert "--target expects a success rate" in one_error_line(sicdsl("train", spec, "--target", "most", cwd=tmp_path))
    assert "between 0% and 100%" in one_error_line(sicdsl("train", spec, "--target", "120%", cwd=tmp_path))
    assert "--chain-target must lie between" in one_error_line(
        sicdsl("train", spec, "--chain-target", "2", cwd=tmp_path))
    assert "--chain-target is a setting of the staged recipe" in one_error_line(
        sicdsl("train", spec, "--steps", "100", "--chain-target", "90%", cwd=tmp_path))
    assert "unknown training config field `rounds_steps`" in one_error_line(
        sicdsl("train", spec, "--recipe", "rounds_steps=5", cwd=tmp_path))
    assert not (tmp_path / "runs").exists()


def _weights(run: Path) -> dict:
    from sicdsl.learning.ddpg_her import Policy

    return {op: Policy.load(run / op / "policy.pt").actor.state_dict() for op in ("Reach", "LiftUp", "StackOn")
            if (run / op / "policy.pt").exists()}


def _recipe_args(spec: Path) -> list[str]:
    return [*command(), "train", str(spec), "--retrain", *TINY]


def _env() -> dict:
    return {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> tuple[Path, Path]:
    """The tiny recipe run once, never interrupted: (its spec, its seed folder)."""
    tmp = tmp_path_factory.mktemp("whole")
    spec = _spec(tmp)
    (tmp / "a").mkdir()
    whole = subprocess.run(_recipe_args(spec), cwd=tmp / "a", capture_output=True, text=True, env=_env(), timeout=600)
    assert whole.returncode == 1, whole.stderr
    return spec, tmp / "a" / "runs" / "blocks" / "seed0"


def _files(run: Path) -> tuple[dict, list[dict]] | None:
    """recipe.json and the skills' recipe/<op>.json of a running run (each written atomically), or None."""
    try:
        return _state(run), [json.loads(f.read_text()) for f in (run / "recipe").glob("*.json")]
    except (OSError, json.JSONDecodeError):
        return None


def _measuring_after_round_0(run: Path) -> bool:
    """A skill has been measured from round 1's held-back hand-offs while the run is still in round 0 (it enters
    round 1, and saves that, when the last measurement is done): the measure stage after round 0."""
    files = _files(run)
    return bool(files) and files[0]["round"] == 0 and any(
        key.split("|")[1] for rec in files[1] for key in rec.get("measurements", {}))


def _training_round_1(run: Path) -> bool:
    """A skill's round-1 training has begun and not ended."""
    files = _files(run)
    return bool(files) and any(e["round"] == 1 and e["end"] is None for rec in files[1] for e in rec["rounds"])


def _training_round_0(run: Path) -> bool:
    """The first skill's first chunk has checkpointed and its job has not ended (no job of the run has
    finished): with a chunk a round long, while it is checked."""
    try:
        recs = [json.loads(f.read_text()) for f in (run / "recipe").glob("*.json")]
    except (OSError, json.JSONDecodeError):
        return False
    return len(recs) == 1 and any(e["round"] == 0 and e["end"] is None
                                  and (run / rec["operator"] / "checkpoint.pt").exists()
                                  for rec in recs for e in rec["rounds"])


def _training_round_0_replacing(run: Path) -> bool:
    """Under --overwrite: the first skill the run started has checkpointed in its first job (the checkpoint of
    the run it replaces was deleted before it was marked started) and that job has not ended."""
    try:
        recs = [json.loads(f.read_text()) for f in (run / "recipe").glob("*.json")]
    except (OSError, json.JSONDecodeError):
        return False
    started = [rec for rec in recs if rec.get("started")]
    return len(started) == 1 and any(e["round"] == 0 and e["end"] is None for e in started[0]["rounds"]) \
        and (run / started[0]["operator"] / "checkpoint.pt").exists()


def _without_replaces(rec: dict) -> dict:
    return {k: v for k, v in rec.items() if k != "replaces"}


@pytest.mark.parametrize("stage", ["first training", "first training, no state", "first training, over --steps runs",
                                   "measuring", "training"])
def test_a_run_killed_mid_round_resumes_to_the_result_of_an_uninterrupted_one(uninterrupted, tmp_path, stage):
    """Killed (-9) in the first job (also with the run's state lost, as a sicdsl that saved it later left it, and
    in a run started with --overwrite over `--steps` trainings, which --resume alone must still replace), while
    the skills are measured after round 0, or while round 1 trains."""
    import torch

    spec, run_a = uninterrupted
    args = _recipe_args(spec)
    run_b = tmp_path / "runs" / "blocks" / "seed0"
    over = stage == "first training, over --steps runs"
    if over:
        steps = subprocess.run([*command(), "train", str(spec), "--retrain", "--steps", "100", "--out", str(run_b),
                                "--no-progress", "--config", "eval_episodes=2", "hidden_sizes=16,16"],
                               cwd=tmp_path, capture_output=True, text=True, env=_env(), timeout=600)
        assert steps.returncode == 0, steps.stderr
    proc = subprocess.Popen(args + (["--overwrite"] if over else []), cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=_env())
    moment = {"first training": _training_round_0, "first training, no state": _training_round_0,
              "first training, over --steps runs": _training_round_0_replacing,
              "measuring": _measuring_after_round_0, "training": _training_round_1}[stage]
    try:
        if poll_until(proc, lambda: moment(run_b)):
            os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL, f"the run ended before the moment of {stage!r}"
    # the run's state is saved when its first jobs are handed out: --resume finds it however early the kill came
    assert _state(run_b)["trains"]["0"] == ["Reach", "LiftUp", "StackOn"]
    if stage == "first training, no state":  # the skills the recipe started resume from their checkpoints
        (run_b / "recipe.json").unlink()
    if over:  # the skills not started yet still hold the runs they replace (100 steps: off the chunks' 200)
        assert [op for op in ("LiftUp", "StackOn") if (run_b / op / "checkpoint.pt").exists()] == ["LiftUp", "StackOn"]
    resumed = subprocess.run(args + ["--resume"], cwd=tmp_path, capture_output=True, text=True, env=_env(),
                             timeout=600)
    assert resumed.returncode == 1, resumed.stderr
    sa, sb = _state(run_a), _state(run_b)
    assert sa["chains"] == sb["chains"] and sa["trains"] == sb["trains"]
    assert {op: _without_replaces(r) for op, r in sa["skills"].items()} == \
        {op: _without_replaces(r) for op, r in sb["skills"].items()}
    for op in ("Reach", "LiftUp", "StackOn"):  # the measurements too, cached per skill
        ra, rb = (json.loads((run / "recipe" / f"{op}.json").read_text()) for run in (run_a, run_b))
        assert _without_replaces(ra) == _without_replaces(rb) and rb.get("replaces", False) == over
        ma, mb = (json.loads((run / op / "manifest.json").read_text()) for run in (run_a, run_b))
        assert ma["steps"] == mb["steps"]
        assert not any("--steps" in h.get("command", "") for h in mb.get("history", []))  # nothing of a replaced run
    wa, wb = _weights(run_a), _weights(run_b)
    assert wa.keys() == wb.keys()
    for op in wa:
        for name, value in wa[op].items():
            torch.testing.assert_close(wb[op][name], value, rtol=0, atol=0, msg=f"{op}.{name}")
    from compilers.dmc.handoff import load_pool

    for k in (1, 2):
        for name in (f"round{k}.npz", f"round{k}_heldback.npz"):
            (ha, pa), (hb, pb) = (load_pool(r / "pools" / name) for r in (run_a, run_b))
            assert ha == hb and len(pa) == len(pb) and all((x.state == y.state).all() for x, y in zip(pa, pb))


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_skill_with_no_success_from_its_samples_switches_on_the_start_curriculum(tmp_path, jobs):
    """The switch resumes the skill's training with another config: said on stdout, and in a worker process
    (--jobs 2) too the trainer's note of it goes to train.log alone (stderr holds the one error line)."""
    spec = _spec(tmp_path)
    args = list(TINY)
    args.insert(args.index("--recipe") + 1, "curriculum_after=200")
    args[args.index("--config") + 1:args.index("--config") + 1] = ["curriculum_check_every=100", "curriculum_window=1"]
    r = sicdsl("train", str(spec), "--retrain", "--skills", "LiftUp", "--jobs", jobs, *args, cwd=tmp_path)
    assert "missed the target" in one_error_line(r)
    assert "changed config fields" not in r.stderr and "WARNING:sicdsl" not in r.stderr, r.stderr
    run = tmp_path / "runs" / "blocks" / "seed0"
    lift = json.loads((run / "recipe" / "LiftUp.json").read_text())
    assert lift["curriculum"] == {"at": 200, "why": "no success from its samples"}
    assert "reverse start curriculum from now on" in r.stdout
    manifest = json.loads((run / "LiftUp" / "manifest.json").read_text())
    assert manifest["config"]["start_curriculum"] == "reverse" and "curriculum" in manifest
    first = json.loads((run / "LiftUp" / "manifest.json").read_text())["history"][0]
    assert first["leg"] == "round 0"


def test_a_finished_run_ships_into_a_skill_set_naming_its_spec_from_the_repository(uninterrupted, tmp_path):
    """examples/ship_skills.py --from copies a finished run's skills into a shipped set: the spec named as the
    package names it (not relative to the training machine's run folder), no absolute path, loadable; a skill
    shipped already is replaced only with --replace."""
    import sys

    from sicdsl.language.checker import check_spec
    from sicdsl.learning.identity import skill_hash
    from sicdsl.learning.skillset import default_seed_dir, load_skill_set

    _, run_a = uninterrupted
    root = tmp_path / "blocks"
    ship = [sys.executable, str(ROOT / "examples" / "ship_skills.py"), str(root), "--from", str(run_a.parent),
            "--spec", str(ROOT / "specs" / "blocks.sic"), "--seeds", "0"]
    r = subprocess.run(ship, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    checked = check_spec(ROOT / "specs" / "blocks.sic")
    for op in ("Reach", "LiftUp", "StackOn"):
        m = json.loads((root / "seed0" / op / "manifest.json").read_text())
        for leg in [m, *m["history"]]:  # each round's leg records its command
            assert "specs/blocks.sic" in leg["command"].split() and ".." not in leg["command"], leg["command"]
        assert m["spec"] == "specs/blocks.sic" and m["skill_hash"] == skill_hash(checked, op)
        assert absolute_paths(m) == [] and m["measured"]["status"] in ("met", "missed")
        assert (root / "seed0" / op / "policy.pt").read_bytes() == (run_a / op / "policy.pt").read_bytes()
    assert json.loads((root / "manifest.json").read_text())["default_seed"] == "seed0"
    assert set(load_skill_set(default_seed_dir(root), checked)) == {"Reach", "LiftUp", "StackOn"}
    elsewhere = [*ship[:2], str(tmp_path / "blocks_no_reach"), *ship[3:]]
    wrong = subprocess.run(elsewhere, capture_output=True, text=True, timeout=120)
    assert wrong.returncode == 1 and "is not the shipped set of blocks.sic" in wrong.stderr
    again = subprocess.run(ship, capture_output=True, text=True, timeout=120)
    assert again.returncode == 1 and "pass --replace" in again.stderr
    assert subprocess.run(ship + ["--replace"], capture_output=True, text=True, timeout=120).returncode == 0
    # a run trained from a copy of the spec that is gone since (a worktree removed): its commands name the spec too
    import shutil

    # (a leg trained with another spec that is still there keeps its word)
    gone = tmp_path / "gone_run"
    shutil.copytree(run_a.parent, gone)
    other = os.path.relpath(ROOT / "specs" / "blocks_goalframe.sic", gone / "seed0" / "Reach")
    for f in gone.glob("seed0/*/manifest.json"):
        m = json.loads(f.read_text())
        for leg in [m, *m["history"]]:
            leg["command"] = leg["command"].replace(m["spec"], "../../../../worktree/blocks.sic")
        m["history"].append({**m["history"][0], "command": f"sicdsl train --seeds 0 {other} --out ../.."})
        m["spec"] = "../../../../worktree/blocks.sic"
        f.write_text(json.dumps(m))
    r = subprocess.run([*ship[:4], str(gone), *ship[5:], "--replace"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for op in ("Reach", "LiftUp", "StackOn"):
        m = json.loads((root / "seed0" / op / "manifest.json").read_text())
        for leg in [m, *m["history"][:-1]]:
            assert leg["command"].split()[:3] == ["sicdsl", "train", "specs/blocks.sic"], leg["command"]
        assert m["history"][-1]["command"] == f"sicdsl train --seeds 0 {other} --out ../.."
