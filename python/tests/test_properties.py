"""Property-based tests of the input checks: any value of a user-sized input either works or
raises a clear ValueError / TypeError / MemoryError, never wraps around and never takes the
interpreter down."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pcmarl.mpe import VecEnv, simple_spread_v3, simple_v3

# Few examples, no deadline (the first call builds), and no example database left in the checkout.
FEW = settings(max_examples=25, deadline=None, database=None)

#: Integers around every boundary the checks have, and far beyond them.
SEEDS = st.one_of(
    st.integers(min_value=-3, max_value=3),
    st.integers(min_value=2**64 - 4, max_value=2**64 + 3),
    st.integers(min_value=-(2**80), max_value=2**80),
)


@FEW
@given(seed=SEEDS, num_envs=st.integers(min_value=1, max_value=4))
def test_any_seed_either_resets_every_environment_as_seed_plus_k_or_raises(seed, num_envs):
    vec = VecEnv("simple", num_envs, continuous_actions=True)
    if seed < 0 or seed + num_envs - 1 >= 2**64:
        with pytest.raises(ValueError, match="seed"):
            vec.reset(seed=seed)
        return
    obs, _ = vec.reset(seed=seed)
    env = simple_v3.parallel_env(continuous_actions=True)
    for k in range(num_envs):
        o, _ = env.reset(seed=seed + k)
        assert np.array_equal(obs[k, 0], o["agent_0"]), k


@FEW
@given(
    width=st.one_of(st.integers(min_value=-2, max_value=64), st.integers(min_value=4090, max_value=4100), st.integers()),
    height=st.one_of(st.integers(min_value=-2, max_value=64), st.integers()),
)
def test_any_frame_size_either_renders_or_raises_value_error(width, height):
    env = simple_spread_v3.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    env.width, env.height = width, height
    if 1 <= width <= 4096 and 1 <= height <= 4096:
        assert env.render().shape == (height, width, 3)
    else:
        with pytest.raises(ValueError, match="is out of range; valid: 1..=4096 pixels"):
            env.render()


@FEW
@given(num_envs=st.one_of(st.integers(min_value=-2, max_value=3), st.integers(min_value=10**8, max_value=2**64 - 1)))
def test_any_num_envs_either_builds_or_raises(num_envs):
    if num_envs < 1:
        with pytest.raises(ValueError, match="num_envs must be at least 1"):
            VecEnv("simple_spread", num_envs)
    elif num_envs <= 3:
        assert VecEnv("simple_spread", num_envs).reset(seed=0)[0].shape[0] == num_envs
    else:
        with pytest.raises(MemoryError, match=f"a VecEnv of {num_envs} simple_spread environments needs about"):
            VecEnv("simple_spread", num_envs)


@FEW
@given(
    index=st.one_of(st.integers(min_value=-2, max_value=6), st.integers(min_value=-(2**70), max_value=2**70)),
    dtype=st.sampled_from([np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64]),
)
def test_any_discrete_index_either_steps_or_names_the_value(index, dtype):
    info = np.iinfo(dtype)
    if not info.min <= index <= info.max:
        return  # not representable in this dtype
    vec = VecEnv("simple_spread", 2, seed=0)
    vec.reset()
    acts = np.zeros((2, 3), dtype)
    acts[1, 2] = index
    if 0 <= index < 5:
        vec.step(acts)
    else:
        with pytest.raises(ValueError) as e:
            vec.step(acts)
        assert str(e.value) == (
            f"action {index} for agent_2 in environment 1 is out of range: its action space is "
            "Discrete(5), valid indices 0..=4"
        )
    env = simple_spread_v3.parallel_env()
    env.reset(seed=0)
    step = {a: 0 for a in env.agents}
    step["agent_0"] = index
    if 0 <= index < 5:
        env.step(step)
    else:
        with pytest.raises(ValueError, match=rf"^action {index} for agent_0 is out of range"):
            env.step(step)
