"""Live equivalence with the real mpe2 (1.1.1): every scenario, both action modes, random actions,
several seeds, whole episodes, seeded and unseeded resets."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from conftest import MODULES, assert_same_spaces, close_rewards, ours, theirs

SEEDS = [0, 1, 2, 42, 2024, 31337, 2**31 - 1, 2**32 + 7]
MODES = [False, True]


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def random_actions(env, rng, continuous, agents):
    if continuous:
        # Some components fall outside [0, 1]: mpe2 clips them, and so does the Rust MPE.
        return {
            a: rng.uniform(-0.25, 1.25, env.action_space(a).shape).astype(np.float32)
            for a in agents
        }
    out = {}
    for k, a in enumerate(agents):
        i = rng.integers(env.action_space(a).n)
        out[a] = int(i) if k % 2 else i  # Python ints and numpy integers
    return out


def assert_same_dicts(x, y, what):
    assert list(x.keys()) == list(y.keys()), (what, list(x), list(y))
    for k in y:
        if isinstance(y[k], np.ndarray):
            assert x[k].dtype == y[k].dtype and x[k].shape == y[k].shape, (what, k)
            assert np.array_equal(x[k], y[k]), (what, k, x[k], y[k])
        elif isinstance(y[k], float):
            assert isinstance(x[k], float) and close_rewards(x[k], y[k]), (what, k, x[k], y[k])
        else:
            assert x[k] == y[k] and type(x[k]) is type(y[k]), (what, k, x[k], y[k])


def run_parallel_pair(a, b, continuous, seeds, rng, episodes=2):
    assert a.possible_agents == b.possible_agents
    assert_same_spaces(a, b, b.possible_agents)
    assert a.state_space == b.state_space and a.state_space.dtype == b.state_space.dtype
    steps = 0
    for seed in seeds:
        for ep in range(episodes):
            s = seed if ep == 0 else None
            oa, ia = a.reset(seed=s)
            ob, ib = b.reset(seed=s)
            assert_same_dicts(oa, ob, "reset obs")
            assert ia == ib
            assert a.agents == b.agents
            assert np.array_equal(a.state(), b.state()) and a.state().dtype == b.state().dtype
            while b.agents:
                acts = random_actions(b, rng, continuous, b.agents)
                ra = a.step(acts)
                rb = b.step(acts)
                for x, y, what in zip(ra, rb, ["obs", "rewards", "terminations", "truncations", "infos"]):
                    assert_same_dicts(x, y, f"{what} at seed {seed} episode {ep}")
                assert a.agents == b.agents
                assert np.array_equal(a.state(), b.state())
                steps += 1
    return steps


@pytest.mark.parametrize("continuous", MODES, ids=["discrete", "continuous"])
@pytest.mark.parametrize("module", MODULES)
def test_parallel_env_equals_mpe2(module, continuous):
    a = ours(module).parallel_env(continuous_actions=continuous)
    b = theirs(module).parallel_env(continuous_actions=continuous)
    rng = np.random.default_rng(MODULES.index(module) * 2 + continuous)
    steps = run_parallel_pair(a, b, continuous, SEEDS, rng, episodes=3)
    assert steps == len(SEEDS) * 3 * 25


VARIANTS = [
    ("simple_spread_v3", dict(N=5, local_ratio=0.25, max_cycles=40)),
    ("simple_spread_v3", dict(N=1, local_ratio=1.0)),
    ("simple_adversary_v3", dict(N=4)),
    ("simple_tag_v3", dict(num_good=2, num_adversaries=4, num_obstacles=0)),
    ("simple_reference_v3", dict(local_ratio=0.0, max_cycles=30)),
    ("simple_world_comm_v3", dict(num_good=3, num_adversaries=2, num_obstacles=2, num_food=3, num_forests=1)),
    ("simple_push_v3", dict(max_cycles=7)),
    # mpe2 1.1.1's partial observability: the nearest agents and landmarks, zero-padded
    ("simple_spread_v3", dict(num_agent_neighbors=1, num_landmark_neighbors=2)),
    ("simple_spread_v3", dict(N=4, num_agent_neighbors=5)),
    ("simple_tag_v3", dict(num_agent_neighbors=2, num_landmark_neighbors=1)),
    ("simple_adversary_v3", dict(N=3, num_agent_neighbors=1, num_landmark_neighbors=2)),
]


@pytest.mark.parametrize("continuous", MODES, ids=["discrete", "continuous"])
@pytest.mark.parametrize("module,kwargs", VARIANTS, ids=[f"{m}-{i}" for i, (m, _) in enumerate(VARIANTS)])
def test_constructor_arguments_equal_mpe2(module, kwargs, continuous):
    a = ours(module).parallel_env(continuous_actions=continuous, **kwargs)
    b = theirs(module).parallel_env(continuous_actions=continuous, **kwargs)
    run_parallel_pair(a, b, continuous, [3, 11], np.random.default_rng(5))


@pytest.mark.parametrize("continuous", MODES, ids=["discrete", "continuous"])
@pytest.mark.parametrize("module", MODULES)
def test_aec_env_equals_mpe2(module, continuous):
    a = ours(module).env(continuous_actions=continuous)
    b = theirs(module).env(continuous_actions=continuous)
    assert a.possible_agents == b.possible_agents
    assert_same_spaces(a, b, b.possible_agents)
    rng = np.random.default_rng(7)
    for seed in [5, 99]:
        a.reset(seed=seed)
        b.reset(seed=seed)
        for agent_a, agent_b in zip(a.agent_iter(), b.agent_iter()):
            assert agent_a == agent_b
            oa, ra, ta, ua, ia = a.last()
            ob, rb, tb, ub, ib = b.last()
            assert oa.dtype == ob.dtype and np.array_equal(oa, ob)
            assert close_rewards(ra, rb) and (ta, ua, ia) == (tb, ub, ib)
            assert a.rewards.keys() == b.rewards.keys()
            assert all(close_rewards(a.rewards[k], b.rewards[k]) for k in b.rewards)
            if tb or ub:
                act = None
            else:
                act = random_actions(b, rng, continuous, [agent_b])[agent_b]
            a.step(act)
            b.step(act)
            assert a.agents == b.agents
        assert not a.agents and not b.agents


def test_render_equals_mpe2_in_shape_and_background():
    a = ours("simple_spread_v3").parallel_env(render_mode="rgb_array")
    b = theirs("simple_spread_v3").parallel_env(render_mode="rgb_array")
    a.reset(seed=0)
    b.reset(seed=0)
    fa, fb = a.render(), b.render()
    assert fa.shape == fb.shape and fa.dtype == fb.dtype
    # The same corner pixels (background) and roughly the same inked area.
    assert (fa[0, 0] == fb[0, 0]).all()
    ink_a, ink_b = (fa != 255).any(-1).mean(), (fb != 255).any(-1).mean()
    assert abs(ink_a - ink_b) < 0.5 * ink_b
    a.close()
    b.close()
