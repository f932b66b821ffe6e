"""Bad input raises ValueError / TypeError carrying the Rust message; panics never abort."""

from __future__ import annotations

import numpy as np
import pytest

from pcmarl import _native
from pcmarl.mpe import VecEnv, simple_spread_v3, simple_tag_v3, simple_world_comm_v3


def cont_env():
    env = simple_spread_v3.parallel_env(continuous_actions=True)
    env.reset(seed=0)
    return env


def good_actions(env):
    return {a: np.full(env.action_space(a).shape, 0.5, dtype=np.float32) for a in env.agents}


def test_wrong_action_length():
    env = cont_env()
    acts = good_actions(env)
    acts["agent_1"] = np.zeros(4, dtype=np.float32)
    with pytest.raises(ValueError, match="action for agent_1 has length 4, expected 5"):
        env.step(acts)
    # Nothing changed: a good step still works and is step 1.
    env.step(good_actions(env))
    assert env._native.steps == 1


def test_wrong_action_dtype_and_type():
    env = cont_env()
    acts = good_actions(env)
    acts["agent_0"] = np.array(["a"] * 5)
    with pytest.raises(TypeError, match="agent_0 must be a float array"):
        env.step(acts)
    acts["agent_0"] = "hello"
    with pytest.raises(TypeError, match="agent_0 must be a float array"):
        env.step(acts)
    acts["agent_0"] = np.zeros((5, 1), dtype=np.float32)
    with pytest.raises(ValueError, match="1-dimensional"):
        env.step(acts)
    with pytest.raises(TypeError, match="must be a dict"):
        env.step([0, 1, 2])


def test_nan_action():
    env = cont_env()
    acts = good_actions(env)
    acts["agent_2"][3] = np.nan
    with pytest.raises(ValueError, match="non-finite value NaN at index 3"):
        env.step(acts)


def test_discrete_action_errors():
    env = simple_spread_v3.parallel_env()
    env.reset(seed=0)
    acts = {a: 0 for a in env.agents}
    acts["agent_0"] = 5
    with pytest.raises(ValueError, match=r"action 5 for agent_0 is out of range: its action space is Discrete\(5\)"):
        env.step(acts)
    acts["agent_0"] = -1
    with pytest.raises(ValueError, match="out of range"):
        env.step(acts)
    acts["agent_0"] = 1.0
    with pytest.raises(TypeError, match=r"must be an integer \(its action space is Discrete\(5\)\)"):
        env.step(acts)
    acts["agent_0"] = np.float32(1)
    with pytest.raises(TypeError, match="must be an integer"):
        env.step(acts)
    acts["agent_0"] = None
    with pytest.raises(TypeError, match="must be an integer"):
        env.step(acts)


def test_unknown_and_missing_agent_names():
    env = cont_env()
    acts = good_actions(env)
    acts["agent_7"] = acts.pop("agent_2")
    with pytest.raises(ValueError, match=r"unknown: \['agent_7'\], missing: \[agent_2\]"):
        env.step(acts)
    acts = good_actions(env)
    acts["extra"] = acts["agent_0"]
    with pytest.raises(ValueError, match="must name every agent exactly once"):
        env.step(acts)


def test_stepping_a_finished_episode():
    env = simple_spread_v3.parallel_env(max_cycles=2)
    env.reset(seed=0)
    for _ in range(2):
        env.step({a: 0 for a in env.possible_agents})
    assert env.agents == []
    with pytest.raises(ValueError, match=r"the episode has ended \(step 2 of max_cycles 2\); call reset\(\) before step\(\)"):
        env.step({a: 0 for a in env.possible_agents})
    env.reset()
    env.step({a: 0 for a in env.possible_agents})


def test_aec_errors():
    env = simple_tag_v3.env(max_cycles=1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="out of range"):
        env.step(99)
    with pytest.raises(TypeError, match="must be an integer"):
        env.step(np.zeros(5, dtype=np.float32))
    for agent in env.agent_iter():
        env.step(None if env.truncations[agent] else 0)
    assert env.agents == []
    with pytest.raises(ValueError, match="the episode has ended"):
        env.step(0)


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match=r"bad value for `N`: 0 is out of range; valid: 1..=1000"):
        simple_spread_v3.parallel_env(N=0)
    with pytest.raises(ValueError, match="local_ratio"):
        simple_spread_v3.parallel_env(local_ratio=1.5)
    with pytest.raises(TypeError, match="N must be an int"):
        simple_spread_v3.parallel_env(N=2.5)
    with pytest.raises(ValueError, match="max_cycles"):
        simple_spread_v3.parallel_env(max_cycles=0)
    with pytest.raises(ValueError, match="num_agent_neighbors`: 0; valid: a positive integer"):
        simple_spread_v3.parallel_env(num_agent_neighbors=0)
    with pytest.raises(TypeError, match="num_landmark_neighbors must be an int or None"):
        simple_spread_v3.parallel_env(num_landmark_neighbors=True)
    with pytest.raises(ValueError, match="needs flavour='mpe2'"):
        simple_spread_v3.parallel_env(num_agent_neighbors=2, flavour="openai")
    with pytest.raises(ValueError, match="unknown flavour `gym`"):
        simple_spread_v3.parallel_env(flavour="gym")
    with pytest.raises(ValueError, match="always takes action vectors"):
        simple_spread_v3.parallel_env(flavour="openai", continuous_actions=False)
    with pytest.raises(ValueError, match="takes no argument `local_ratio`"):
        simple_spread_v3.parallel_env(flavour="openai", local_ratio=0.3)
    with pytest.raises(ValueError, match="num_forests"):
        simple_world_comm_v3.parallel_env(num_forests=65)
    with pytest.raises(ValueError, match="render_mode"):
        simple_spread_v3.parallel_env(render_mode="ansi")
    with pytest.raises(ValueError, match="unknown scenario `simple_nothing`"):
        _native.Env("simple_nothing")
    with pytest.raises(TypeError, match="seed must be an int"):
        simple_spread_v3.parallel_env().reset(seed=1.5)
    with pytest.raises(ValueError, match="non-negative"):
        simple_spread_v3.parallel_env().reset(seed=-1)


def test_vec_env_errors():
    v = VecEnv("simple_spread", 3, seed=0, continuous_actions=True)
    with pytest.raises(ValueError, match="reset"):
        v.step(np.zeros((3, 3, 5), np.float32))
    v.reset()
    with pytest.raises(ValueError, match=r"actions must have shape \[3, 3, 5\]"):
        v.step(np.zeros((3, 3, 4), np.float32))
    with pytest.raises(TypeError, match="float32"):
        v.step(np.zeros((3, 3, 5), np.int64))
    with pytest.raises(TypeError, match="float32"):
        v.step([[0.0] * 5] * 9)
    bad = np.zeros((3, 3, 5), np.float32)
    bad[2, 1, 4] = np.inf
    with pytest.raises(ValueError, match="agent_1 in environment 2 has a non-finite value inf at index 4"):
        v.step(bad)
    d = VecEnv("simple_spread", 2, seed=0)
    d.reset()
    with pytest.raises(ValueError, match=r"agent_2 in environment 1 is out of range"):
        d.step(np.array([[0, 1, 2], [0, 1, 5]]))
    with pytest.raises(ValueError, match=r"^action -1 for agent_1 in environment 1 is out of range: its action space is Discrete\(5\), valid indices 0..=4$"):
        d.step(np.array([[0, 1, 2], [0, -1, 0]]))
    with pytest.raises(TypeError, match="integer"):
        d.step(np.zeros((2, 3), np.float32))
    with pytest.raises(ValueError, match=r"shape \[2, 3\]"):
        d.step(np.zeros((2, 4), np.int64))
    with pytest.raises(ValueError, match="unknown scenario"):
        VecEnv("simple_nothing", 2)
    with pytest.raises(ValueError, match="num_envs"):
        VecEnv("simple_spread", 0)
    with pytest.raises(ValueError, match="unknown layout"):
        VecEnv("simple_spread", 2, layout="ragged")
    with pytest.raises(ValueError, match=r"threads must be in 1..=1024, got 1025"):
        VecEnv("simple_spread", 2, threads=1025)
    with pytest.raises(ValueError, match="bad value for `radius`"):
        VecEnv("simple_spread", 2, radius=-1.0)
    with pytest.raises(TypeError, match="takes no argument `num_food`"):
        VecEnv("simple_spread", 2, num_food=3)


def test_a_panic_becomes_a_runtime_error():
    with pytest.raises(RuntimeError, match="internal error in the Rust MPE: boom"):
        _native._panic_for_test("boom")
    with pytest.raises(RuntimeError, match="internal error in the Rust MPE: worker boom"):
        _native._panic_detached_for_test("worker boom")
    # The interpreter and the module keep working.
    env = cont_env()
    env.step(good_actions(env))


def test_a_huge_vec_env_is_refused_before_it_is_built():
    """num_envs = 10**9 raises MemoryError with the estimate at once (it used to abort)."""
    import time

    t0 = time.perf_counter()
    with pytest.raises(MemoryError, match=r"^a VecEnv of 1000000000 simple_spread environments needs about [0-9.]+ TiB \([0-9.]+ KiB each\) but about .* of memory is available; lower num_envs \(about [0-9]+ fit\)$"):
        VecEnv("simple_spread", 10**9)
    assert time.perf_counter() - t0 < 1.0


def test_a_vec_env_under_an_address_space_limit_raises_memory_error():
    """Under `ulimit -v` (3 GB) a batch that would not fit raises MemoryError in a subprocess that
    exits normally, instead of an abort (exit 134)."""
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent(
        """
        import resource
        from pcmarl.mpe import VecEnv
        resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))
        try:
            VecEnv("simple_spread", 10**7)
        except MemoryError as e:
            print("MemoryError", e)
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("MemoryError a VecEnv of 10000000 simple_spread"), out.stdout


def test_vec_env_seeds_never_wrap():
    """Environment k is reset with seed + k: a seed whose last environment passes 2**64 is
    refused, where it used to wrap to the world of seed 0."""
    v = VecEnv("simple_spread", 2, continuous_actions=True)
    with pytest.raises(ValueError, match=r"^seed 18446744073709551615 is too large for num_envs = 2: .* use a seed of at most 2\*\*64 - 2$"):
        v.reset(seed=2**64 - 1)
    obs, _ = v.reset(seed=2**64 - 2)
    single = simple_spread_v3.parallel_env(continuous_actions=True)
    o, _ = single.reset(seed=2**64 - 1)
    assert np.array_equal(obs[1, 0], o["agent_0"])
    with pytest.raises(ValueError, match="too large for num_envs = 3"):
        VecEnv("simple_spread", 3, seed=2**64 - 2)
    with pytest.raises(ValueError, match=r"^seed must be non-negative \(0 to 2\*\*64 - 1\), got -1$"):
        v.reset(seed=-1)
    with pytest.raises(ValueError, match=r"^seed must be below 2\*\*64 \(seeds are 64-bit\), got 18446744073709551616$"):
        single.reset(seed=2**64)
    # The native class refuses a wrapping seed too.
    with pytest.raises(ValueError, match="too large for num_envs = 2"):
        v._env.reset(2**64 - 1)


def test_frame_sizes_are_checked_before_drawing():
    """A huge frame raises ValueError (it used to abort the interpreter on a failed allocation)."""
    env = simple_spread_v3.parallel_env(render_mode="rgb_array")
    env.reset(seed=1)
    for name, value in (("width", 100000), ("height", -5), ("width", 0), ("height", 2**70)):
        setattr(env, name, value)
        with pytest.raises(ValueError, match=rf"^{name} = {value} is out of range; valid: 1..=4096 pixels$"):
            env.render()
        setattr(env, name, 700)
    env.width = 7.5
    with pytest.raises(TypeError, match="width must be an integer number of pixels, got float"):
        env.render()
    env.width, env.height = 4096, 1
    assert env.render().shape == (1, 4096, 3)
    assert _native.MAX_FRAME_SIDE == 4096


def test_discrete_indices_out_of_range_name_the_value_given():
    """One message with the real value: no wrap of uint64 2**63 to a negative index, no nesting."""
    d = VecEnv("simple_spread", 2, seed=0)
    d.reset()
    acts = np.zeros((2, 3), np.uint64)
    acts[0, 2] = 2**63
    with pytest.raises(ValueError) as e:
        d.step(acts)
    assert str(e.value) == (
        "action 9223372036854775808 for agent_2 in environment 0 is out of range: "
        "its action space is Discrete(5), valid indices 0..=4"
    )
    acts = np.zeros((2, 3), np.int8)
    acts[1, 0] = -128
    with pytest.raises(ValueError, match=r"^action -128 for agent_0 in environment 1 is out of range"):
        d.step(acts)
    # Unsigned and narrow arrays in range are read as they are.
    d.step(np.full((2, 3), 4, np.uint8))
    env = simple_spread_v3.parallel_env()
    env.reset(seed=0)
    for big in (2**70, -(2**70), np.uint64(2**63)):
        acts = {a: 0 for a in env.agents}
        acts["agent_1"] = big
        with pytest.raises(ValueError, match=rf"^action {big} for agent_1 is out of range: its action space is Discrete\(5\)"):
            env.step(acts)


def test_vec_env_names_are_exact():
    with pytest.raises(ValueError, match=r"^unknown scenario `simple_spread_v9`; valid scenarios: (.*, )?simple, .*, or mpe2's module names (.*, )?simple_v3, .*simple_speaker_listener_v4"):
        VecEnv("simple_spread_v9", 2)
    with pytest.raises(ValueError, match="unknown scenario `simple_speaker_listener_v3`"):
        VecEnv("simple_speaker_listener_v3", 2)
    with pytest.raises(TypeError, match="scenario must be a str"):
        VecEnv(3, 2)
    assert VecEnv("simple_speaker_listener_v4", 1).scenario == "simple_speaker_listener"


def test_a_vec_env_refuses_to_be_copied():
    import copy
    import pickle

    v = VecEnv("simple_spread", 2, seed=0)
    for how in (pickle.dumps, copy.deepcopy, copy.copy):
        with pytest.raises(TypeError, match=r"^a VecEnv cannot be pickled or copied \(its environments live in Rust\)"):
            how(v)


def test_stepping_before_reset_raises_as_mpe2_does():
    """mpe2's environments refuse a step before reset (AttributeError for the parallel and raw
    ones, PettingZoo's AssertionError behind the order-enforcing wrapper): so do these, with
    ResetNeeded (a ValueError and an AttributeError) where mpe2 raises AttributeError."""
    from pcmarl.mpe import ResetNeeded

    msg = r"^call reset\(\) before step\(\): this environment has not been reset"
    p = simple_spread_v3.parallel_env()
    with pytest.raises(ResetNeeded, match=msg):
        p.step({a: 0 for a in p.possible_agents})
    assert issubclass(ResetNeeded, ValueError) and issubclass(ResetNeeded, AttributeError)
    with pytest.raises(ResetNeeded, match=msg):
        simple_spread_v3.raw_env().step(0)
    with pytest.raises(AssertionError, match=r"reset\(\) needs to be called before step"):
        simple_spread_v3.env().step(0)
    p.reset(seed=0)
    p.step({a: 0 for a in p.possible_agents})


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
@pytest.mark.parametrize("kind", ["parallel_env", "env", "raw_env"])
def test_a_copy_made_mid_episode_must_be_reset_as_in_mpe2(kind, how):
    """A pickled or deep-copied env is rebuilt from its constructor arguments (mpe2's EzPickle):
    stepping it raises until it is reset, as mpe2's copy does; after reset it steps."""
    import copy
    import pickle

    from pcmarl.mpe import ResetNeeded

    def copied(e):
        return copy.deepcopy(e) if how == "deepcopy" else pickle.loads(pickle.dumps(e))

    def step(e):
        if kind == "parallel_env":
            e.step({a: 0 for a in e.possible_agents})
        else:
            e.step(0)

    env = getattr(simple_spread_v3, kind)()
    env.reset(seed=3)
    step(env)
    c = copied(env)
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before step\(\)"):
        step(c)
    c.reset(seed=3)
    step(c)
    # The original goes on undisturbed.
    step(env)
