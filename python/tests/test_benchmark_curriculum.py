"""mpe2's ``benchmark_data`` and the ``curriculum`` of simple_spread and simple_tag, live against
the installed mpe2 (1.1.1; 1.2.0 has the same code for both, so its modules are checked against
it too): the infos of every step in both APIs, the episodes at each curriculum stage, and the
stage methods. mpe2 itself never leaves stage 0 (see ``repaired``): its stages are checked
with that one property repaired, and stage 0 against mpe2 as it is."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from conftest import close_rewards, ours, theirs

# (our module, mpe2 1.1.1's module, arguments)
CASES = [
    ("simple_v3", "simple_v3", {}),
    ("simple_adversary_v3", "simple_adversary_v3", {"N": 3}),
    ("simple_crypto_v3", "simple_crypto_v3", {}),
    ("simple_push_v3", "simple_push_v3", {}),
    ("simple_reference_v3", "simple_reference_v3", {}),
    ("simple_speaker_listener_v4", "simple_speaker_listener_v4", {}),
    ("simple_spread_v3", "simple_spread_v3", {}),
    ("simple_spread_v4", "simple_spread_v3", {"N": 4}),
    ("simple_tag_v3", "simple_tag_v3", {"num_good": 2, "num_adversaries": 3}),
    ("simple_tag_v4", "simple_tag_v3", {}),
    ("simple_world_comm_v3", "simple_world_comm_v3", {}),
    ("collect_treasure_v1", "collect_treasure_v1", {}),
    ("simple_formation_v2", "simple_formation_v1", {}),
    ("simple_line_v2", "simple_line_v1", {}),
]


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def assert_same_data(x, y, what) -> None:
    """Benchmark data as mpe2 returns it: tuples, float64 arrays, floats, ints, None or {}."""
    if isinstance(y, tuple):
        assert isinstance(x, tuple) and len(x) == len(y), (what, x, y)
        for k, (a, b) in enumerate(zip(x, y)):
            assert_same_data(a, b, (what, k))
    elif isinstance(y, np.ndarray):
        assert isinstance(x, np.ndarray) and x.shape == y.shape, (what, x, y)
        assert np.array_equal(x, y), (what, x, y)
    elif isinstance(y, (float, np.floating)):
        assert isinstance(x, np.float64) and close_rewards(float(x), float(y)), (what, x, y)
    elif y is None or isinstance(y, dict):
        assert x == y, (what, x, y)
    else:
        assert isinstance(x, int) and not isinstance(x, bool) and x == y, (what, x, y)


def actions(env, rng, continuous):
    if continuous:
        return {a: rng.uniform(0, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}
    return {a: int(rng.integers(env.action_space(a).n)) for a in env.agents}


@pytest.mark.parametrize("continuous", [False, True])
@pytest.mark.parametrize("mine, reference, kwargs", CASES)
def test_parallel_infos_hold_mpe2s_benchmark_data(mine, reference, kwargs, continuous):
    a = getattr(ours(mine), "parallel_env")(benchmark_data=True, continuous_actions=continuous, **kwargs)
    b = theirs(reference).parallel_env(benchmark_data=True, continuous_actions=continuous, **kwargs)
    assert a.unwrapped.benchmark_data is True
    rng = np.random.default_rng(7)
    nonempty = 0
    for seed in (3, None):
        _, ia = a.reset(seed=seed if seed is not None else 11)
        _, ib = b.reset(seed=seed if seed is not None else 11)
        assert ia == ib == {x: {} for x in b.possible_agents}
        while b.agents:
            act = actions(b, rng, continuous)
            *_, ia = a.step(act)
            *_, ib = b.step(act)
            assert list(ia) == list(ib)
            for agent in ib:
                assert list(ia[agent]) == list(ib[agent]) == ["benchmark_data"]
                assert_same_data(ia[agent]["benchmark_data"], ib[agent]["benchmark_data"], (mine, agent))
                nonempty += ib[agent]["benchmark_data"] != {}
        assert not a.agents
    # The scenarios with benchmark functions gave data (the others give {} as mpe2 does).
    assert (nonempty > 0) == (reference.rsplit("_v", 1)[0] not in ("simple", "simple_push", "simple_reference", "simple_formation", "simple_line"))


@pytest.mark.parametrize("mine, reference, kwargs", [CASES[1], CASES[2], CASES[6], CASES[11]])
def test_aec_infos_hold_mpe2s_benchmark_data(mine, reference, kwargs):
    a = ours(mine).env(benchmark_data=True, **kwargs)
    b = theirs(reference).env(benchmark_data=True, **kwargs)
    a.reset(seed=5)
    b.reset(seed=5)
    rng = np.random.default_rng(1)
    for agent in b.agent_iter():
        assert a.agent_selection == agent
        *_, term, trunc, info_b = b.last()
        *_, _, _, info_a = a.last()
        assert list(info_a) == list(info_b)
        if info_b:
            assert_same_data(info_a["benchmark_data"], info_b["benchmark_data"], (mine, agent))
        action = None if term or trunc else int(rng.integers(b.action_space(agent).n))
        a.step(action)
        b.step(action)
    assert not a.agents


def test_benchmark_data_is_mpe2s_and_a_bool():
    with pytest.raises(ValueError, match="benchmark_data=True needs flavour='mpe2'"):
        ours("simple_spread_v3").parallel_env(benchmark_data=True, flavour="openai")
    with pytest.raises(ValueError, match="benchmark_data=1 is not supported"):
        ours("simple_spread_v3").parallel_env(benchmark_data=1)
    env = ours("simple_spread_v3").parallel_env(benchmark_data=False)
    env.reset(seed=0)
    *_, infos = env.step({a: 0 for a in env.agents})
    assert infos == {a: {} for a in env.possible_agents}


def rollout(env, seed, rng, steps=25):
    """Rewards and observations of `steps` random Discrete steps from `reset(seed)`."""
    obs, _ = env.reset(seed=seed)
    rewards, observations = [], [np.concatenate([obs[a] for a in env.possible_agents])]
    for _ in range(steps):
        obs, rew, *_ = env.step({a: int(rng.integers(5)) for a in env.agents})
        rewards.append([rew[a] for a in env.possible_agents])
        observations.append(np.concatenate([obs[a] for a in env.possible_agents]))
    return np.array(rewards), np.array(observations)


# (our module, mpe2 1.1.1's, arguments, stages)
CURRICULA = [
    ("simple_spread_v3", "simple_spread_v3", {"N": 6}, 2),
    ("simple_spread_v4", "simple_spread_v3", {"N": 6}, 2),
    ("simple_tag_v3", "simple_tag_v3", {}, 3),
    ("simple_tag_v4", "simple_tag_v3", {"num_good": 2}, 3),
]


def repaired(env, monkeypatch):
    """mpe2's environment with its curriculum stage made assignable. In mpe2 1.1.1 and 1.2.0,
    BaseScenario's ``curriculum_stage`` property has a setter that discards the value, so the
    scenarios' ``self.curriculum_stage += 1`` does nothing and every episode is at stage 0; a
    plain class attribute on the scenario class lets the scenario's own code keep its stage."""
    monkeypatch.setattr(type(env.unwrapped.scenario), "curriculum_stage", 0, raising=False)
    return env


def test_mpe2_itself_never_leaves_stage_0():
    """What mpe2 does unrepaired: ``advance_curriculum()`` is a no-op, so its episodes with
    ``curriculum=True`` are always our stage 0's."""
    for mine, reference, kwargs, _ in (CURRICULA[0], CURRICULA[2]):
        b = theirs(reference).parallel_env(curriculum=True, **kwargs)
        b.unwrapped.advance_curriculum()
        b.unwrapped.set_curriculum_stage(1)
        assert b.unwrapped.curriculum_stage == 0
        a = ours(mine).parallel_env(curriculum=True, **kwargs)
        ra, oa = rollout(a, 4, np.random.default_rng(4))
        rb, ob = rollout(b, 4, np.random.default_rng(4))
        assert np.array_equal(oa, ob) and np.allclose(ra, rb, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("mine, reference, kwargs, stages", CURRICULA)
def test_curriculum_stages_give_mpe2s_episodes(mine, reference, kwargs, stages, monkeypatch):
    a = ours(mine).parallel_env(curriculum=True, **kwargs)
    b = repaired(theirs(reference).parallel_env(curriculum=True, **kwargs), monkeypatch)
    plain = ours(mine).parallel_env(**kwargs)
    assert a.unwrapped.curriculum_stage == b.unwrapped.curriculum_stage == 0
    for stage in range(stages):
        easier = False
        for seed in range(5):
            ra, oa = rollout(a, seed, np.random.default_rng(seed))
            rb, ob = rollout(b, seed, np.random.default_rng(seed))
            rp, op = rollout(plain, seed, np.random.default_rng(seed))
            assert np.array_equal(oa, ob), (stage, seed)
            assert np.allclose(ra, rb, rtol=1e-12, atol=1e-12), (stage, seed)
            if stage == stages - 1:
                # The last stage is the task without a curriculum.
                assert np.array_equal(oa, op) and np.array_equal(ra, rp)
            elif mine.startswith("simple_spread"):
                # Stage 0 has no collision penalty: the rewards are never lower, and higher
                # wherever agents collide.
                assert np.array_equal(oa, op) and (ra >= rp).all()
                easier |= bool((ra > rp).any())
            else:
                easier |= not np.array_equal(oa, op)  # slower prey move elsewhere
        assert easier or stage == stages - 1, stage
        a.unwrapped.advance_curriculum()
        b.unwrapped.advance_curriculum()
        assert a.unwrapped.curriculum_stage == b.unwrapped.curriculum_stage == min(stage + 1, stages - 1)
    for stage in (5, -3, 1, np.int64(0), 2**70):
        a.unwrapped.set_curriculum_stage(stage)
        b.unwrapped.set_curriculum_stage(int(stage))
        assert a.unwrapped.curriculum_stage == b.unwrapped.curriculum_stage
    with pytest.raises(TypeError, match="stage must be an int"):
        a.unwrapped.set_curriculum_stage(0.5)
    # Without curriculum=True, the stage changes nothing.
    plain.unwrapped.set_curriculum_stage(0)
    r0, o0 = rollout(plain, 1, np.random.default_rng(1))
    plain.unwrapped.set_curriculum_stage(stages - 1)
    r1, o1 = rollout(plain, 1, np.random.default_rng(1))
    assert np.array_equal(r0, r1) and np.array_equal(o0, o1)


def test_curriculum_in_the_aec_api_and_where_it_does_not_exist():
    env = ours("simple_spread_v4").env(curriculum=True)
    env.unwrapped.advance_curriculum()
    env.reset(seed=0)  # the stage is kept across resets
    assert env.unwrapped.curriculum_stage == 1
    assert not hasattr(ours("simple_adversary_v3").parallel_env().unwrapped, "advance_curriculum")
    with pytest.raises(ValueError, match="takes no argument `curriculum`"):
        ours("simple_spread_v3").parallel_env(curriculum=True, flavour="openai")
    from pcmarl.mpe import VecEnv

    with pytest.raises(ValueError, match="VecEnv has no curriculum stages"):
        VecEnv("simple_spread", 2, curriculum=True)
