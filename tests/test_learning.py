"""Tests of the learning layer: HER relabelling, normaliser, checkpoints/resume, and a learning smoke test."""

from __future__ import annotations

import copy
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")

_TESTS = pathlib.Path(__file__).resolve().parent
_ROOT = _TESTS.parent
for _p in (str(_TESTS), str(_ROOT)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from toy_goal_env import PointReachEnv  # noqa: E402

from sicdsl.learning.checkpoint import CheckpointError  # noqa: E402
from sicdsl.learning.ddpg_her import (  # noqa: E402
    DDPGHERConfig,
    HerReplayBuffer,
    Normalizer,
    ObjectInput,
    ObjectNet,
    Policy,
    SlotNormalizer,
    Trainer,
    build_critic,
    her_indices,
    normalizer_from_state,
)

T = 25
META = {"spec_hash": "abc123", "operator": "Reach", "signature": "reach(grip,obj)", "obs_dim": 2, "goal_dim": 2}


def small_config(**overrides) -> DDPGHERConfig:
    kw = dict(hidden_sizes=(64, 64), torch_threads=1, eval_every=500, eval_episodes=20, checkpoint_every=0)
    kw.update(overrides)
    return DDPGHERConfig(**kw)


def make_env():
    return PointReachEnv(episode_length=T)


def make_trainer(out_dir, resume=False, metadata=META, env_fn=make_env, **cfg):
    return Trainer(env_fn, small_config(**cfg), out_dir, dict(metadata), resume=resume, progress=False)


# ------------------------------------------------------------------------------------------ HER
def _filled_buffer(n_episodes=40, rng_seed=0):
    env = make_env()
    rng = np.random.default_rng(rng_seed)
    buf = HerReplayBuffer(2, 2, 2, T, 10_000, lambda ag, g: env.compute_reward(ag, g, {}), future_p=0.8)
    # Distinct achieved goals everywhere so that a goal identifies the (episode, step) it came from.
    ag = rng.uniform(-1, 1, size=(n_episodes, T + 1, 2)).astype(np.float32)
    o = ag + 5.0  # observations differ from achieved goals
    g = np.repeat(rng.uniform(-1, 1, size=(n_episodes, 1, 2)).astype(np.float32), T, axis=1)
    a = rng.uniform(-1, 1, size=(n_episodes, T, 2)).astype(np.float32)
    buf.store(o, ag, g, a)
    return env, buf, (o, ag, g, a)


def test_her_relabelled_goals_are_future_achieved_goals_and_rewards_recomputed():
    env, buf, (o, ag, g, a) = _filled_buffer()
    idx = buf.sample_indices(20_000, np.random.default_rng(1))
    batch = buf.gather(idx)
    ep, t, relabel = idx.ep, idx.t, idx.relabel

    # Rewards are compute_reward(achieved_goal at t+1, the (relabelled) goal).
    np.testing.assert_array_equal(batch.next_achieved_goals, ag[ep, t + 1])
    np.testing.assert_array_equal(batch.rewards, env.compute_reward(ag[ep, t + 1], batch.goals, None))
    assert set(np.unique(batch.rewards).tolist()) == {-1.0, 0.0}
    np.testing.assert_array_equal(batch.observations, o[ep, t])
    np.testing.assert_array_equal(batch.next_observations, o[ep, t + 1])
    np.testing.assert_array_equal(batch.actions, a[ep, t])

    # Original goals kept where not relabelled.
    np.testing.assert_array_equal(batch.goals[~relabel], g[ep[~relabel], t[~relabel]])
    # Relabelled goals: found (by value, independently of the returned indices) among the achieved
    # goals of the same episode, only at steps t' >= t + 1.
    for i in np.flatnonzero(relabel)[:3000]:
        matches = np.flatnonzero(np.all(ag[ep[i]] == batch.goals[i], axis=1))
        assert matches.size == 1, "relabelled goal is not an achieved goal of the same episode"
        assert t[i] + 1 <= matches[0] <= T
    # The final achieved goal (index T) and the next one (t + 1) are both reachable.
    ft = idx.future_t[relabel]
    assert ft.max() == T and np.any(ft == t[relabel] + 1)

    assert abs(relabel.mean() - 0.8) < 0.02


def test_her_future_index_distribution_uniform_over_remaining_steps():
    rng = np.random.default_rng(0)
    ep, t, future_t, relabel = her_indices(3, 4, 200_000, 0.8, rng)
    assert ep.min() == 0 and ep.max() == 2
    for step in range(4):
        sel = future_t[t == step]
        values, counts = np.unique(sel, return_counts=True)
        assert values.tolist() == list(range(step + 1, 5))
        assert counts.min() / counts.max() > 0.9  # uniform over t+1..T


def _mixed_buffer(T_=5):
    """A buffer of T_-step episodes holding two of T_ steps and three of 2, every achieved goal distinct."""
    env = make_env()
    buf = HerReplayBuffer(2, 2, 2, T_, 10_000, lambda ag, g: env.compute_reward(ag, g, {}), future_p=0.8)
    rng = np.random.default_rng(3)
    episodes = []
    for n, L in ((2, T_), (3, 2)):
        ag = rng.uniform(-1, 1, size=(n, L + 1, 2)).astype(np.float32)
        g = rng.uniform(-1, 1, size=(n, L, 2)).astype(np.float32)
        a = rng.uniform(-1, 1, size=(n, L, 2)).astype(np.float32)
        buf.store(ag + 5.0, ag, g, a)
        episodes += [(ag[i] + 5.0, ag[i], g[i], a[i]) for i in range(n)]
    return env, buf, episodes


def test_episodes_of_different_lengths_are_sampled_by_their_own_steps():
    env, buf, episodes = _mixed_buffer()
    assert buf.length[:buf.n_stored].tolist() == [5, 5, 2, 2, 2] and len(buf) == 16
    assert not buf.o[2:5, 3:].any() and not buf.a[2:5, 2:].any()  # a short episode's rows past its end: zeros
    idx = buf.sample_indices(64_000, np.random.default_rng(4))
    L = buf.length[idx.ep]
    assert (idx.t < L).all() and (idx.future_t > idx.t).all() and (idx.future_t <= L).all()
    counts = np.bincount(idx.ep, minlength=5) / len(idx.ep)  # uniform over the 16 transitions, not the 5 episodes
    np.testing.assert_allclose(counts, [5 / 16, 5 / 16, 2 / 16, 2 / 16, 2 / 16], atol=0.01)
    for step in range(2):  # a short episode's future step: uniform over its own remaining steps
        short = (idx.ep >= 2) & (idx.t == step)
        assert np.unique(idx.future_t[short]).tolist() == list(range(step + 1, 3))
    batch = buf.gather(idx)
    for i in range(0, 64_000, 997):
        o, ag, g, a = episodes[idx.ep[i]]
        t = idx.t[i]
        np.testing.assert_array_equal(batch.observations[i], o[t])
        np.testing.assert_array_equal(batch.next_observations[i], o[t + 1])
        np.testing.assert_array_equal(batch.goals[i], ag[idx.future_t[i]] if idx.relabel[i] else g[t])
    gamma, n = 0.9, 3
    nb = buf.gather_n_step(idx, n, gamma)
    for i in range(0, 64_000, 997):  # n-step sums stop at the sample's own episode's end
        o, ag, _, _ = episodes[idx.ep[i]]
        t = idx.t[i]
        m = min(n, len(ag) - 1 - t)
        want = sum(gamma**k * env.compute_reward(ag[t + 1 + k], nb.goals[i], {}) for k in range(m))
        assert nb.rewards[i] == pytest.approx(float(want), abs=1e-6) and nb.discounts[i] == pytest.approx(gamma**m)
        np.testing.assert_array_equal(nb.next_observations[i], o[t + m])
    with pytest.raises(ValueError, match="does not fit"):
        buf.store(*(np.zeros((1, 7 + k, 2), np.float32) for k in (1, 1, 0, 0)))


def test_episodes_of_one_length_are_sampled_as_without_lengths():
    _, buf, _ = _filled_buffer()
    plain = her_indices(buf.n_stored, T, 512, 0.8, np.random.default_rng(9))
    for got, want in zip(buf.sample_indices(512, np.random.default_rng(9)), plain):
        np.testing.assert_array_equal(got, want)


def test_the_episodes_lengths_are_kept_in_the_buffers_state():
    env, buf, _ = _mixed_buffer()
    arrays = buf.state_arrays()
    again = HerReplayBuffer(2, 2, 2, 5, 10_000, buf.reward_fn, 0.8)
    again.load_state_arrays(arrays)
    assert again.length[:again.n_stored].tolist() == [5, 5, 2, 2, 2]
    old = {k: v for k, v in arrays.items() if k != "length"}  # a file from before lengths were kept: all T
    again.load_state_arrays(old)
    assert again.length[:again.n_stored].tolist() == [5] * 5
    with pytest.raises(ValueError, match="length"):
        again.load_state_arrays({**arrays, "length": np.array([5, 5, 2, 2, 9])})


class StagedReach(PointReachEnv):
    """Point reach whose next episode's length a schedule shared by its envs sets, as a curriculum's stages do."""

    def __init__(self, schedule: dict, **kw):
        super().__init__(**kw)
        self.schedule = schedule

    @property
    def next_episode_length(self) -> int:
        return self.schedule["length"]


@pytest.mark.parametrize("buffer_size", [1_000_000, 8 * T])  # the second: 8 places, short episodes replace long
def test_a_trainer_plays_the_length_its_envs_declare_and_resumes_exactly(tmp_path, buffer_size):
    phases = [(T, 200), (10, 240), (10, 300), (T, 400)]  # (episode length, train to env steps)

    def run(out, split: bool):
        schedule = {"length": T}
        new = lambda resume=False: make_trainer(out, resume=resume, env_fn=lambda: StagedReach(schedule, episode_length=T),  # noqa: E731
                                                checkpoint_seconds=0, buffer_size=buffer_size)
        tr, held = new(), []
        for length, steps in phases:
            schedule["length"] = length
            tr.train(steps)
            held.append(tr.buffer.length[:tr.buffer.n_stored].tolist())
            if split:  # the lengths come back from the checkpoint's segments
                tr.close()
                tr = new(resume=True)
                assert tr.buffer.length[:tr.buffer.n_stored].tolist() == held[-1]
        tr.close()
        return tr, held

    split, held = run(tmp_path / "split", True)
    whole, whole_held = run(tmp_path / "whole", False)
    assert held == whole_held and (split.env_steps, split.episodes) == (400, 8 + 4 + 6 + 4)
    if buffer_size < 1_000_000:
        assert held[1] == [10] * 4 + [T] * 4 and held[3] == [10] * 2 + [T] * 4 + [10] * 2  # a ring of 8 places
    else:
        assert held[3] == [T] * 8 + [10] * 10 + [T] * 4
    _state_equal(split.actor.state_dict(), whole.actor.state_dict())
    _state_equal(split.critic_targ.state_dict(), whole.critic_targ.state_dict())


def test_a_trainer_refuses_a_declared_length_past_its_buffers_and_keeps_a_configured_one(tmp_path):
    schedule = {"length": T + 1}
    long = make_trainer(tmp_path / "long", env_fn=lambda: StagedReach(schedule, episode_length=T))
    with pytest.raises(ValueError, match="at most the 25 steps"):
        long.train(100)
    long.close()
    schedule["length"] = 10
    fixed = make_trainer(tmp_path / "fixed", env_fn=lambda: StagedReach(schedule, episode_length=T), episode_length=T)
    fixed.train(50)  # a configured episode length is every episode's
    assert fixed.env_steps == 50 and fixed.buffer.length[:2].tolist() == [T, T]
    fixed.close()


def test_a_replay_index_of_the_fixed_length_format_loads_as_full_episodes(tmp_path):
    from sicdsl.learning import checkpoint as ck

    tr = make_trainer(tmp_path / "old", checkpoint_seconds=0)
    tr.train(100)
    tr.close()
    run = tmp_path / "old"
    index = max(run.glob("replay_*.npz"))
    arrays = dict(np.load(index))
    arrays["index_format"] = np.array(ck.REPLAY_INDEX_FORMAT_FIXED_LENGTH)
    np.savez(index, **arrays)
    for seg in (run / ck.SEGMENT_DIR).glob("*.npz"):  # a run from before: no lengths in its segments
        np.savez(seg, **{k: v for k, v in np.load(seg).items() if k != "length"})
    again = make_trainer(run, resume=True)
    assert again.buffer.length[:again.buffer.n_stored].tolist() == [T] * 4
    again.close()
    for seg in (run / ck.SEGMENT_DIR).glob("*.npz"):  # segments of the old format that hold lengths: read
        n = len(np.load(seg)["a"])
        np.savez(seg, **dict(np.load(seg)), length=np.full(n, 10))
    again = make_trainer(run, resume=True)
    assert again.buffer.length[:again.buffer.n_stored].tolist() == [10] * 4
    again.close()
    for seg in (run / ck.SEGMENT_DIR).glob("*.npz"):
        np.savez(seg, **{k: v for k, v in np.load(seg).items() if k != "length"})
    arrays["index_format"] = np.array(ck.REPLAY_INDEX_FORMAT)  # the new format's segments must hold them
    np.savez(index, **arrays)
    with pytest.raises(CheckpointError, match="corrupt|unreadable|cannot be read"):
        make_trainer(run, resume=True)


def test_no_relabelling_strategy_keeps_goals():
    env, buf, (o, ag, g, a) = _filled_buffer()
    buf.future_p = 0.0
    idx = buf.sample_indices(2000, np.random.default_rng(2))
    batch = buf.gather(idx)
    assert not idx.relabel.any()
    np.testing.assert_array_equal(batch.goals, g[idx.ep, idx.t])


# ------------------------------------------------------------------------------------------ normaliser
def test_normalizer_matches_numpy_on_streamed_data():
    rng = np.random.default_rng(0)
    norm = Normalizer(3, eps=0.01, clip=5.0, clip_obs=200.0)
    chunks = [rng.normal([1.0, -3.0, 50.0], [0.5, 2.0, 10.0], size=(n, 3)) for n in (1, 7, 100, 3, 1000, 2)]
    for c in chunks:
        norm.update(c)
    data = np.concatenate(chunks)
    assert norm.count == len(data)
    np.testing.assert_allclose(norm.mean64, data.mean(axis=0), rtol=1e-10)
    np.testing.assert_allclose(norm.std, data.std(axis=0), rtol=1e-10)
    x = rng.normal(size=(5, 3))
    expected = np.clip((x - data.mean(0)) / data.std(0), -5, 5)
    np.testing.assert_allclose(norm.normalize(x), expected, rtol=1e-5, atol=1e-5)


def test_normalizer_clipping_and_std_floor():
    norm = Normalizer(2, eps=0.01, clip=5.0, clip_obs=200.0)
    norm.update(np.array([[1e6, 0.0], [-1e6, 0.0]]))  # raw values are clipped to +-200 before the statistics
    np.testing.assert_allclose(norm.mean64, [0.0, 0.0])
    np.testing.assert_allclose(norm.std, [200.0, 0.01])
    out = norm.normalize(np.array([[1e9, 0.001], [-100.0, -1.0]]))
    # 1e9 -> 200 -> 1; the column that never varied reads 0 whatever its value (its weights never learned)
    np.testing.assert_allclose(out, [[1.0, 0.0], [-0.5, 0.0]], rtol=1e-6)
    tiny = Normalizer(1, eps=0.01, clip=5.0, clip_obs=200.0)
    tiny.update(np.array([[0.0], [2e-4]]))  # varied, but less than eps: std floored at eps, as in baselines
    np.testing.assert_allclose(tiny.normalize(np.array([[0.0101]])), [[1.0]], rtol=1e-5)
    # Writing into a strided view works (used for the preallocated update batch).
    buf = np.zeros((2, 4), np.float32)
    norm.normalize(np.array([[1e9, 0.001], [-100.0, -1.0]]), out=buf[:, 1:3])
    np.testing.assert_allclose(buf[:, 1:3], out)
    assert not buf[:, 0].any() and not buf[:, 3].any()


def test_normalizer_state_round_trip():
    norm = Normalizer(4)
    norm.update(np.random.default_rng(3).normal(size=(50, 4)))
    copy = Normalizer.from_state_dict(norm.state_dict())
    x = np.random.default_rng(4).normal(size=(6, 4))
    np.testing.assert_array_equal(copy.normalize(x), norm.normalize(x))


# ------------------------------------------------------------------------------------------ object slots
OBJ = ObjectInput(obs_head=3, obs_slot=4, goal_slot=2, goal_tail=1)


def _slot_rows(rng, n, k):
    """Rows of an input [head 3 | k x 4] and goals [k x 2 | tail 1] whose slots hold differently spread objects."""
    o = np.concatenate([rng.normal(0, 1, (n, 3))] + [rng.normal(s, 1 + s, (n, 4)) for s in range(k)], axis=1)
    g = np.concatenate([rng.normal(-s, 2, (n, 2)) for s in range(k)] + [rng.normal(0, 3, (n, 1))], axis=1)
    return o, g


def test_slot_normaliser_shares_each_slots_statistics_and_reads_any_number_of_slots():
    rng = np.random.default_rng(0)
    o_norm, g_norm = OBJ.normalizers(3 + 2 * 4, 0.01, 5.0, 200.0)
    assert (o_norm.size, g_norm.size, o_norm.n_slots) == (11, 5, 2)
    o, g = _slot_rows(rng, 400, 2)
    o_norm.update(o)
    g_norm.update(g)
    pooled = np.concatenate([o[:, 3:7], o[:, 7:11]])  # both slots' rows: one object's statistics
    np.testing.assert_allclose(o_norm.mean[3:7], pooled.mean(0), rtol=1e-6)
    np.testing.assert_allclose(o_norm.mean[7:11], pooled.mean(0), rtol=1e-6)
    np.testing.assert_allclose(o_norm.mean[:3], o[:, :3].mean(0), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(g_norm.mean[4], g[:, 4].mean(), rtol=1e-5)  # the tail keeps its own
    assert o_norm.count == 400 and g_norm.count == 400
    # four slots: each normalised as one of the two was, whichever slot holds it
    o4 = np.concatenate([o[:5, :3], o[:5, 7:11], o[:5, 3:7], o[:5, 7:11], o[:5, 3:7]], axis=1)
    n4, n2 = o_norm.normalize(o4), o_norm.normalize(o[:5])
    np.testing.assert_array_equal(n4[:, 3:7], n2[:, 7:11])
    np.testing.assert_array_equal(n4[:, 15:19], n2[:, 3:7])
    with pytest.raises(ValueError, match="is not 3 \\+ k x 4"):
        o_norm.normalize(np.zeros((1, 12)))
    again = normalizer_from_state(o_norm.state_dict())
    assert isinstance(again, SlotNormalizer) and isinstance(normalizer_from_state(Normalizer(3).state_dict()), Normalizer)
    np.testing.assert_array_equal(again.normalize(o4), n4)
    # the expanded statistics follow every update and load (a resume loads into a normaliser that has normalised)
    fresh, _ = OBJ.normalizers(11, 0.01, 5.0, 200.0)
    before = fresh.normalize(o4).copy()
    fresh.update(o[:50] * 3.0)
    assert not np.array_equal(fresh.normalize(o4), before)
    fresh.load_state_dict(o_norm.state_dict())
    np.testing.assert_array_equal(fresh.normalize(o4), n4)


def test_a_network_shared_across_objects_ignores_their_order_and_reads_any_number():
    torch.manual_seed(0)
    net = ObjectNet(OBJ, (16, 16, 16), 2, tanh=True)
    critic = build_critic(0, (16, 16, 16), 2, n_critics=3, objects=OBJ)
    rng = np.random.default_rng(1)
    for k in (1, 2, 4):
        o, g = _slot_rows(rng, 6, k)
        perm = rng.permutation(k)
        o_p = np.concatenate([o[:, :3]] + [o[:, 3 + 4 * j:7 + 4 * j] for j in perm], axis=1)
        g_p = np.concatenate([g[:, 2 * j:2 * j + 2] for j in perm] + [g[:, -1:]], axis=1)
        x, x_p = (torch.tensor(np.concatenate(p, axis=1), dtype=torch.float32) for p in ((o, g), (o_p, g_p)))
        with torch.no_grad():
            torch.testing.assert_close(net(x), net(x_p))
            assert net(x).shape == (6, 2) and net(x[0]).shape == (2,) and net(x.reshape(2, 3, -1)).shape == (2, 3, 2)
            a = torch.rand(6, 2)
            q, q_p = critic(torch.cat([x, a], 1)), critic(torch.cat([x_p, a], 1))
            assert q.shape == (3, 6, 1)
            torch.testing.assert_close(q, q_p)
    with torch.no_grad():  # a second object changes the output: every slot is read
        o, g = _slot_rows(rng, 1, 2)
        one = torch.tensor(np.concatenate([o[:, :7], g[:, :2], g[:, -1:]], 1), dtype=torch.float32)
        two = torch.tensor(np.concatenate([o, g], 1), dtype=torch.float32)
        assert not torch.allclose(net(one), net(two))
    with pytest.raises(ValueError, match="two or more hidden sizes"):
        ObjectNet(OBJ, (16,), 2)


def test_a_policy_shared_across_objects_saves_loads_and_acts_on_more_objects(tmp_path):
    rng = np.random.default_rng(2)
    o_norm, g_norm = OBJ.normalizers(11, 0.01, 5.0, 200.0)
    o, g = _slot_rows(rng, 100, 2)
    o_norm.update(o)
    g_norm.update(g)
    pol = Policy(ObjectNet(OBJ, (8, 8), 2, tanh=True), o_norm, g_norm, -np.ones(2), np.ones(2), (8, 8), {"m": 1}, OBJ)
    pol.save(tmp_path / "p.pt")
    back = Policy.load(tmp_path / "p.pt")
    assert back.objects == OBJ and (back.obs_dim, back.goal_dim) == (11, 5)
    for k in (2, 3):
        o, g = _slot_rows(rng, 4, k)
        np.testing.assert_array_equal(back.act({"observation": o, "desired_goal": g}),
                                      pol.act({"observation": o, "desired_goal": g}))
        assert back.act({"observation": o[0], "desired_goal": g[0]}).shape == (2,)
    o, _ = _slot_rows(rng, 1, 2)
    _, g = _slot_rows(rng, 1, 3)
    with pytest.raises(ValueError, match="2 object slots with a goal of 3"):
        back.act({"observation": o, "desired_goal": g})


# ------------------------------------------------------------------------------------------ checkpoints
def _state_equal(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)


def test_checkpoint_round_trip_restores_everything(tmp_path):
    tr = make_trainer(tmp_path)
    tr.train(500)
    obs, _ = make_env().reset(seed=123)
    action = tr.act(obs)
    tr.close()
    assert (tmp_path / "checkpoint.pt").exists() and (tmp_path / "policy.pt").exists()
    assert len(list(tmp_path.glob("replay_*.npz"))) == 1

    tr2 = make_trainer(tmp_path, resume=True)
    for key in ("actor", "critic", "actor_targ", "critic_targ"):
        _state_equal(getattr(tr, key).state_dict(), getattr(tr2, key).state_dict())
    assert tr2.critic_opt.state_dict()["state"].keys() == tr.critic_opt.state_dict()["state"].keys()
    for sa, sb in zip(tr.actor_opt.state_dict()["state"].values(), tr2.actor_opt.state_dict()["state"].values()):
        _state_equal(sa, sb)
    np.testing.assert_array_equal(tr2.o_norm.mean64, tr.o_norm.mean64)
    np.testing.assert_array_equal(tr2.g_norm.m2, tr.g_norm.m2)
    assert tr2.buffer.n_stored == tr.buffer.n_stored == 500 // T
    np.testing.assert_array_equal(tr2.buffer.o[: tr.buffer.n_stored], tr.buffer.o[: tr.buffer.n_stored])
    assert (tr2.env_steps, tr2.episodes, tr2.updates) == (tr.env_steps, tr.episodes, tr.updates) == (500, 20, 200)
    assert tr2.rng.bit_generator.state == tr.rng.bit_generator.state
    assert tr2.eval_history == tr.eval_history
    np.testing.assert_array_equal(tr2.act(obs), action)

    pol = Policy.load(tmp_path / "policy.pt")
    assert pol.metadata == META
    np.testing.assert_allclose(pol.act(obs), action, rtol=0, atol=0)
    assert pol.act(obs).shape == (2,) and np.all(np.abs(pol.act(obs)) <= 1.0)
    tr2.close()


def test_resume_continues_counters_and_matches_uninterrupted_run(tmp_path):
    a = make_trainer(tmp_path / "split")
    a.train(500)
    a.close()
    b = make_trainer(tmp_path / "split", resume=True)
    assert b.env_steps == 500
    summary = b.train(1000)
    assert (summary["env_steps"], summary["episodes"], summary["updates"]) == (1000, 40, 400)
    rows = (tmp_path / "split" / "progress.csv").read_text().splitlines()
    assert rows[0].startswith("env_steps,episodes,updates,eval_success")
    assert [int(r.split(",")[0]) for r in rows[1:]] == [500, 1000]
    b.close()

    c = make_trainer(tmp_path / "whole")
    c.train(1000)
    c.close()
    # Faithful resume: buffer, normalisers, optimiser and RNG states restored -> identical weights.
    _state_equal(b.actor.state_dict(), c.actor.state_dict())
    _state_equal(b.critic_targ.state_dict(), c.critic_targ.state_dict())
    assert [r["success"] for r in b.eval_history] == [r["success"] for r in c.eval_history]


@pytest.mark.parametrize("field,new_value", [("spec_hash", "zzz999"), ("operator", "LiftUp"), ("obs_dim", 7)])
def test_resume_with_different_metadata_raises_naming_the_field(tmp_path, field, new_value):
    tr = make_trainer(tmp_path)
    tr.train(50)
    tr.close()
    with pytest.raises(CheckpointError) as info:
        make_trainer(tmp_path, resume=True, metadata={**META, field: new_value})
    msg = str(info.value)
    assert repr(field) in msg and repr(META[field]) in msg and repr(new_value) in msg


def test_resume_goes_by_the_skill_hash_where_both_sides_have_one(tmp_path):
    with_skill = {**META, "skill_hash": "s1"}
    tr = make_trainer(tmp_path, metadata=with_skill)
    tr.train(50)
    tr.close()
    # another spec (say a new operator elsewhere), the same skill: resumes
    tr = make_trainer(tmp_path, resume=True, metadata={**with_skill, "spec_hash": "other"})
    assert tr.env_steps >= 50
    tr.close()
    # the skill itself changed: refused, naming the skill hash
    with pytest.raises(CheckpointError, match="'skill_hash' is 's1' in the checkpoint but 's2' now"):
        make_trainer(tmp_path, resume=True, metadata={**with_skill, "skill_hash": "s2"})


def test_resume_of_a_checkpoint_without_skill_hash_compares_spec_hashes(tmp_path):
    tr = make_trainer(tmp_path)  # META has no skill_hash, as checkpoints written before it existed
    tr.train(50)
    tr.close()
    make_trainer(tmp_path, resume=True, metadata={**META, "skill_hash": "s1"}).close()
    with pytest.raises(CheckpointError, match="'spec_hash'"):
        make_trainer(tmp_path, resume=True, metadata={**META, "skill_hash": "s1", "spec_hash": "other"})


def test_resume_without_checkpoint_starts_fresh_and_logs_it(tmp_path):
    tr = make_trainer(tmp_path, resume=True)
    assert (tr.env_steps, tr.episodes, tr.updates) == (0, 0, 0)
    tr.close()
    assert "no checkpoint" in (tmp_path / "train.log").read_text()


@pytest.mark.parametrize("damage", ["truncate", "garbage", "replay"])
def test_corrupt_checkpoint_raises(tmp_path, damage):
    tr = make_trainer(tmp_path)
    tr.train(100)
    tr.close()
    if damage == "replay":
        target = next(tmp_path.glob("replay_*.npz"))
    else:
        target = tmp_path / "checkpoint.pt"
    data = target.read_bytes()
    target.write_bytes(data[: len(data) // 2] if damage != "garbage" else b"\x00not a checkpoint" * 50)
    with pytest.raises(CheckpointError, match=r"checkpoint .* is corrupt or truncated"):
        make_trainer(tmp_path, resume=True)
    if damage != "replay":
        with pytest.raises(CheckpointError, match="corrupt or truncated"):
            Policy.load(target)
    assert Policy.load(tmp_path / "policy.pt").act_dim == 2  # policy.pt is a separate, intact file


_KILL_SCRIPT = """
import sys
sys.path[:0] = [{tests!r}, {root!r}]
from toy_goal_env import PointReachEnv
from sicdsl.learning.ddpg_her import Trainer, DDPGHERConfig
cfg = DDPGHERConfig(hidden_sizes=(32,), torch_threads=1, eval_every=0, checkpoint_every=100, eval_episodes=2)
Trainer(lambda: PointReachEnv(episode_length=25), cfg, {out!r}, {meta!r}, progress=False).train(10**9)
"""


def test_resume_after_kill_9(tmp_path):
    out = tmp_path / "run"
    script = _KILL_SCRIPT.format(tests=str(_TESTS), root=str(_ROOT), out=str(out), meta=META)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None and not (out / "checkpoint.pt").exists():
            time.sleep(0.05)
        time.sleep(1.0)  # let it run on through more checkpoints, so the kill lands mid-run
        assert proc.poll() is None, proc.stderr.read().decode()
        assert (out / "checkpoint.pt").exists()
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    tr = Trainer(make_env, DDPGHERConfig(hidden_sizes=(32,), torch_threads=1, eval_every=0, eval_episodes=2),
                 out, dict(META), resume=True, progress=False)
    start = tr.env_steps
    assert start >= 100 and start % 100 == 0 and tr.buffer.n_stored == start // T
    assert tr.updates == int(0.4 * start)
    assert len(list(out.glob("replay_*.npz"))) >= 1
    summary = tr.train(start + 100)
    assert summary["env_steps"] == start + 100 and summary["episodes"] == (start + 100) // T
    tr.close()


# ------------------------------------------------------------------------------------------ evaluation
class _SuccessPattern:
    """Wraps the toy env so that is_success follows a fixed pattern over the steps of an episode."""

    def __init__(self, final: bool):
        self.env, self.final = make_env(), final
        self.observation_space, self.action_space = self.env.observation_space, self.env.action_space
        self.unwrapped, self.spec = self.env, None

    def reset(self, seed=None):
        self.t = 0
        return self.env.reset(seed=seed)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.t += 1
        last = self.t == T
        return obs, r, term, trunc, {"is_success": float(self.final if last else not self.final)}

    def close(self):
        pass


@pytest.mark.parametrize("final", [False, True])
def test_evaluation_counts_success_at_final_step_only(tmp_path, final):
    tr = make_trainer(tmp_path, env_fn=lambda: _SuccessPattern(final))
    assert tr.evaluate(5) == float(final)
    tr.close()


def test_actions_rescaled_to_env_bounds(tmp_path):
    import gymnasium as gym

    seen = []

    class Wide(PointReachEnv):
        def __init__(self):
            super().__init__(episode_length=T)
            self.action_space = gym.spaces.Box(-3.0, 3.0, shape=(2,), dtype=np.float32)

        def step(self, action):
            seen.append(np.asarray(action).copy())
            return super().step(np.asarray(action) / 3.0)

    tr = make_trainer(tmp_path, env_fn=Wide)
    tr.train(100)
    tr.close()
    acts = np.array(seen)
    assert np.all(np.abs(acts) <= 3.0 + 1e-6) and np.abs(acts).max() > 1.5
    assert np.all(np.abs(tr.buffer.a[: tr.buffer.n_stored]) <= 1.0)


# ------------------------------------------------------------------------------------------ learning
def test_learns_point_reach(tmp_path):
    tr = make_trainer(tmp_path, seed=0)
    summary = tr.train(3000)
    tr.close()
    assert summary["final_success"] >= 0.8, summary["eval_history"]
    assert summary["t80"] is not None and summary["t80"] <= 3000
    # A random policy almost never succeeds on this env: the success is learnt, not luck.
    env, rng, random_wins = make_env(), np.random.default_rng(0), 0
    for i in range(20):
        env.reset(seed=i)
        for _ in range(T):
            info = env.step(rng.uniform(-1, 1, 2))[4]
        random_wins += info["is_success"]
    assert random_wins <= 4
    for name in ("progress.csv", "learning_curve.png", "policy.pt", "checkpoint.pt", "summary.json"):
        assert (tmp_path / name).stat().st_size > 0
    assert any((tmp_path / "tb").iterdir())
    pol = Policy.load(tmp_path / "policy.pt")
    env = make_env()
    wins = 0
    for i in range(20):
        obs, _ = env.reset(seed=10_000 + i)
        for _ in range(T):
            obs, _, _, _, info = env.step(pol.act(obs))
        wins += info["is_success"]
    assert wins >= 16


def test_update_batch_is_normalised_relabelled_sample(tmp_path):
    tr = make_trainer(tmp_path)
    tr.train(200)
    state = copy.deepcopy(tr.rng.bit_generator.state)
    tr._fill_batch()
    rng = np.random.default_rng()
    rng.bit_generator.state = state
    b = tr.buffer.sample(tr.cfg.batch_size, rng)
    x = np.concatenate([tr.o_norm.normalize(b.observations), tr.g_norm.normalize(b.goals)], axis=1)
    x2 = np.concatenate([tr.o_norm.normalize(b.next_observations), tr.g_norm.normalize(b.goals)], axis=1)
    np.testing.assert_allclose(tr._x.numpy(), x, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(tr._x2.numpy(), x2, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(tr._xa.numpy()[:, 4:], b.actions)
    np.testing.assert_array_equal(tr._r.numpy()[:, 0], b.rewards)
    assert np.abs(x).max() <= 5.0 and x.std() > 0.1
    tr.close()


def test_config_is_tyro_compatible():
    tyro = pytest.importorskip("tyro")
    cfg = tyro.cli(DDPGHERConfig, args=["--seed", "3", "--hidden-sizes", "64", "64", "--target-update", "update"])
    assert cfg.seed == 3 and cfg.hidden_sizes == (64, 64) and cfg.target_update == "update"
    assert cfg.updates_per_step == 0.4 and cfg.polyak == 0.95 and cfg.replay_k == 4


# ------------------------------------------------------------------------------------------ n-step, ensemble
def test_n_step_returns_sum_the_next_rewards_against_the_goal_and_bootstrap_after_them():
    env, buf, (o, ag, g, a) = _filled_buffer()
    gamma, n = 0.9, 3
    rng = np.random.default_rng(5)
    idx = buf.sample_indices(512, rng)
    b = buf.gather_n_step(idx, n, gamma)
    for i in range(0, 512, 7):
        ep, t = idx.ep[i], idx.t[i]
        m = min(n, T - t)
        want = sum(gamma**k * env.compute_reward(ag[ep, t + 1 + k], b.goals[i], {}) for k in range(m))
        assert b.rewards[i] == pytest.approx(float(want), abs=1e-6)
        assert b.discounts[i] == pytest.approx(gamma**m)
        np.testing.assert_array_equal(b.next_observations[i], o[ep, t + m])
    assert (T - idx.t < n).any()  # the episode's end truncated some sums
    one = buf.gather(idx)
    np.testing.assert_array_equal(buf.gather_n_step(idx, 1, gamma).rewards, one.rewards)


def test_n_step_one_and_one_critic_are_ddpg_bit_for_bit(tmp_path):
    a = make_trainer(tmp_path / "a")
    a.train(300)
    b = make_trainer(tmp_path / "b", n_step=1, n_critics=1, critic_subset=5)
    b.train(300)
    _state_equal(a.actor.state_dict(), b.actor.state_dict())
    a.close()
    b.close()


def test_critic_ensemble_targets_the_minimum_of_a_random_subset(tmp_path):
    from sicdsl.learning.ddpg_her import EnsembleMLP

    ens = EnsembleMLP(4, 6, (8,), 1)
    x = torch.randn(5, 6)
    out = ens(x)
    assert out.shape == (4, 5, 1)
    for k in range(4):  # member k is the MLP of its own weights
        h = torch.relu(x @ ens.weights[0][k] + ens.biases[0][k])
        torch.testing.assert_close(out[k], h @ ens.weights[1][k] + ens.biases[1][k])
    assert not torch.allclose(out[0], out[1])

    tr = make_trainer(tmp_path, n_critics=4, critic_subset=2, clip_target_q=False)
    tr.train(200)
    state = copy.deepcopy(tr.rng.bit_generator.state)
    calls = []
    real = tr.critic_targ.forward
    tr.critic_targ.forward = lambda inp: calls.append(real(inp)) or calls[-1]
    before = [p.detach().clone() for p in tr.critic.parameters()]
    tr.update(1)
    tr.critic_targ.forward = real
    rng = np.random.default_rng()
    rng.bit_generator.state = state
    tr.buffer.sample(tr.cfg.batch_size, rng)
    subset = rng.choice(4, 2, replace=False)
    q2 = calls[0][torch.from_numpy(subset)].amin(dim=0)
    assert calls[0].shape[0] == 4 and not torch.equal(q2, calls[0].amin(dim=0))
    assert all(not torch.equal(p, q) for p, q in zip(before, tr.critic.parameters()))  # every member trained
    tr.close()


@pytest.mark.parametrize("cfg", [dict(n_step=3), dict(n_critics=3, critic_subset=2)])
def test_options_learn_point_reach_and_resume_exactly(tmp_path, cfg):
    a = make_trainer(tmp_path / "split", **cfg)
    a.train(1500)
    a.close()
    b = make_trainer(tmp_path / "split", resume=True, **cfg)
    summary = b.train(3000)
    c = make_trainer(tmp_path / "whole", **cfg)
    c.train(3000)
    _state_equal(b.actor.state_dict(), c.actor.state_dict())
    _state_equal(b.critic_targ.state_dict(), c.critic_targ.state_dict())
    assert summary["final_success"] >= 0.8, summary["eval_history"]
    policy = Policy.load(tmp_path / "split" / "policy.pt")  # the actor alone: a plain policy file
    assert policy.act(make_env().reset(seed=0)[0]).shape == (2,)
    b.close()
    c.close()


def test_target_cycle_steps_average_the_targets_after_that_many_env_steps_of_updates(tmp_path, monkeypatch):
    a = make_trainer(tmp_path / "a")  # 2 envs x 25 steps x 0.4: 20 updates and one target average per batch
    a.train(300)
    b = make_trainer(tmp_path / "b", target_cycle_steps=2 * T)  # the same cycle, named
    b.train(300)
    _state_equal(a.critic_targ.state_dict(), b.critic_targ.state_dict())
    _state_equal(a.actor.state_dict(), b.actor.state_dict())
    # every round(0.4 * 15) = 6 updates, counted over the run: 120 updates in 6 batches of 20 make 20 averages
    # (a count restarting with each batch would make 18)
    c = make_trainer(tmp_path / "c", target_cycle_steps=15)
    averages = []
    real = torch._foreach_lerp_
    monkeypatch.setattr(torch, "_foreach_lerp_",
                        lambda targ, main, w: averages.append(targ is c._targ_params) or real(targ, main, w))
    c.train(300)
    monkeypatch.setattr(torch, "_foreach_lerp_", real)
    assert c.updates == 120 and averages == [True] * 20
    assert not torch.equal(next(iter(c.critic_targ.parameters())), next(iter(a.critic_targ.parameters())))
    # a resume continues the count: the split run ends with the uninterrupted run's weights
    d = make_trainer(tmp_path / "d", target_cycle_steps=15)
    d.train(150)
    d.close()
    e = make_trainer(tmp_path / "d", resume=True, target_cycle_steps=15)
    e.train(300)
    _state_equal(e.critic_targ.state_dict(), c.critic_targ.state_dict())
    for tr in (a, b, c, e):
        tr.close()
    with pytest.raises(ValueError, match="target_cycle_steps must be >= 0, not -1"):
        small_config(target_cycle_steps=-1)


def test_a_config_field_a_checkpoint_predates_is_compared_with_its_value_then(tmp_path):
    from sicdsl.learning.checkpoint import check_resumable

    tr = make_trainer(tmp_path)
    dims = tr._dims()
    tr.close()
    state = {"metadata": dict(META), "dims": dims, "config": {"hidden_sizes": [64, 64], "buffer_size": 1_000_000}}
    asked = {"hidden_sizes": (64, 64), "buffer_size": 1_000_000, "target_cycle_steps": 100}
    assert check_resumable(state, "ckpt", dict(META), dims, asked) == ["target_cycle_steps: 0 -> 100"]
    assert check_resumable(state, "ckpt", dict(META), dims, {**asked, "target_cycle_steps": 0}) == []


@pytest.mark.parametrize("cfg,word", [(dict(n_step=0), "n_step"), (dict(n_critics=2, critic_subset=3), "critic_subset")])
def test_bad_option_values_are_refused(tmp_path, cfg, word):
    with pytest.raises(ValueError, match=word):
        make_trainer(tmp_path, **cfg)


def test_resume_refuses_another_ensemble_size_and_takes_checkpoints_older_than_the_field(tmp_path):
    a = make_trainer(tmp_path, n_critics=3)
    a.train(100)
    a.close()
    with pytest.raises(CheckpointError, match=r"n_critics = 3, but this run asks for 1.*--config n_critics=3"):
        make_trainer(tmp_path, resume=True, n_critics=1)
    with pytest.raises(CheckpointError, match=r"--config hidden_sizes=64,64,"):
        make_trainer(tmp_path, resume=True, n_critics=3, hidden_sizes=(32, 32))
    b = make_trainer(tmp_path / "old")
    b.train(100)
    b.close()
    from sicdsl.learning.checkpoint import check_resumable

    state = {"metadata": dict(META), "dims": b._dims(), "config": {"hidden_sizes": [64, 64], "buffer_size": 1_000_000}}
    assert check_resumable(state, "ckpt", dict(META), b._dims(), {"hidden_sizes": (64, 64), "buffer_size": 1_000_000,
                                                                    "n_critics": 1}) == []
    with pytest.raises(CheckpointError, match="n_critics"):
        check_resumable(state, "ckpt", dict(META), b._dims(), {"hidden_sizes": (64, 64), "buffer_size": 1_000_000,
                                                              "n_critics": 5})
