"""PettingZoo's own test suite on every scenario, in both action modes."""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)
from pettingzoo.test.state_test import state_test
from pettingzoo.utils.conversions import aec_to_parallel, parallel_to_aec

from conftest import MODULES, ours

MODES = [False, True]


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


@pytest.mark.parametrize("continuous", MODES, ids=["discrete", "continuous"])
@pytest.mark.parametrize("module", MODULES)
def test_parallel_api(module, continuous):
    parallel_api_test(ours(module).parallel_env(continuous_actions=continuous), num_cycles=60)


@pytest.mark.parametrize("continuous", MODES, ids=["discrete", "continuous"])
@pytest.mark.parametrize("module", MODULES)
def test_aec_api(module, continuous):
    api_test(ours(module).env(continuous_actions=continuous), num_cycles=60)


@pytest.mark.parametrize("continuous", MODES, ids=["discrete", "continuous"])
@pytest.mark.parametrize("module", MODULES)
def test_seed(module, continuous):
    mod = ours(module)
    seed_test(functools.partial(mod.env, continuous_actions=continuous), num_cycles=30)
    parallel_seed_test(
        functools.partial(mod.parallel_env, continuous_actions=continuous), num_cycles=30
    )


@pytest.mark.parametrize("module", MODULES)
def test_max_cycles(module):
    max_cycles_test(ours(module))


@pytest.mark.parametrize("module", MODULES)
def test_render(module):
    render_test(ours(module).env)


@pytest.mark.parametrize("continuous", MODES, ids=["discrete", "continuous"])
@pytest.mark.parametrize("module", MODULES)
def test_state(module, continuous):
    mod = ours(module)
    state_test(mod.env(continuous_actions=continuous), mod.parallel_env(continuous_actions=continuous))


@pytest.mark.parametrize("module", ["simple_spread_v3", "simple_world_comm_v3"])
def test_conversion_wrappers(module):
    mod = ours(module)
    # The parallel environment through PettingZoo's parallel -> AEC conversion passes the AEC test,
    # and the AEC environment through AEC -> parallel the parallel one.
    api_test(parallel_to_aec(mod.parallel_env()), num_cycles=30)
    parallel_api_test(aec_to_parallel(mod.env()), num_cycles=30)


def test_openai_flavour_passes_the_api_tests():
    mod = ours("simple_tag_v3")
    parallel_api_test(mod.parallel_env(flavour="openai"), num_cycles=30)
    api_test(mod.env(flavour="openai"), num_cycles=30)
    seed_test(functools.partial(mod.env, flavour="openai"), num_cycles=30)


def test_subclasses():
    from pettingzoo import AECEnv, ParallelEnv

    mod = ours("simple_spread_v3")
    assert isinstance(mod.parallel_env(), ParallelEnv)
    assert isinstance(mod.env().unwrapped, AECEnv)
    assert isinstance(mod.raw_env(), AECEnv)


def test_rgb_array_frame():
    env = ours("simple_tag_v3").parallel_env(render_mode="rgb_array")
    env.reset(seed=1)
    frame = env.render()
    assert frame.shape == (700, 700, 3) and frame.dtype == np.uint8
    assert (frame != 255).any() and (frame == 255).any()
    env.close()
    assert ours("simple_v3").parallel_env().render() is None


def test_supersuit_wrappers():
    import supersuit as ss

    env = ours("simple_world_comm_v3").parallel_env(continuous_actions=True)
    env = ss.pad_action_space_v0(ss.pad_observations_v0(env))
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=0, base_class="gymnasium")
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (12, 34)
    for _ in range(30):
        obs, rew, term, trunc, _ = vec.step(np.stack([vec.action_space.sample() for _ in range(vec.num_envs)]))
    assert rew.shape == (12,)
    aec = ss.clip_reward_v0(ss.frame_stack_v1(ours("simple_spread_v3").env(), 3), lower_bound=-1, upper_bound=1)
    api_test(aec, num_cycles=30)


def test_pickle_rebuilds_from_arguments():
    import pickle

    env = pickle.loads(pickle.dumps(ours("simple_spread_v3").parallel_env(N=4, continuous_actions=True)))
    assert env.possible_agents == [f"agent_{i}" for i in range(4)]
    assert env.continuous_actions
    aec = pickle.loads(pickle.dumps(ours("simple_tag_v3").env(num_adversaries=2)))
    assert aec.possible_agents == ["adversary_0", "adversary_1", "agent_0"]


def test_native_stubs_match_the_module():
    import ast
    import os

    from pcmarl import _native

    tree = ast.parse(open(os.path.join(os.path.dirname(_native.__file__), "_native.pyi")).read())
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            assert hasattr(_native, node.name), node.name
        if isinstance(node, ast.ClassDef):
            cls = getattr(_native, node.name)
            for item in node.body:
                if isinstance(item, ast.FunctionDef) and not item.name.startswith("__"):
                    assert hasattr(cls, item.name), f"{node.name}.{item.name}"
