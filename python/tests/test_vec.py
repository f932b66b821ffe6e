"""The vectorised API: layouts, auto-reset, seeding, equality with single environments, threads."""

from __future__ import annotations

import threading
import warnings

import numpy as np
import pytest

from pcmarl.mpe import VecEnv

from conftest import MODULES, SCENARIO, close_rewards, ours, theirs


def single_actions(vec, acts, k):
    """Environment k's actions of a batch, as the single environment's dict."""
    out = {}
    for i, a in enumerate(vec.agents):
        if vec.continuous_actions:
            if vec.layout == "flat":
                off = sum(vec.action_dims[:i])
                out[a] = acts[k, off:off + vec.action_dims[i]]
            else:
                out[a] = acts[k, i, : vec.action_dims[i]]
        else:
            out[a] = int(acts[k, i])
    return out


def single_obs(vec, obs, k):
    out = {}
    off = 0
    for i, (a, d) in enumerate(zip(vec.agents, vec.obs_dims)):
        if vec.layout == "flat":
            out[a] = obs[k, off:off + d]
            off += d
        else:
            out[a] = obs[k, i, :d]
            assert not obs[k, i, d:].any(), "padding must be zero"
    return out


def check_against_singles(vec, singles, seed, steps, rng):
    obs, infos = vec.reset(seed=seed)
    assert obs.shape == vec.observation_shape and obs.dtype == np.float32
    for k, env in enumerate(singles):
        o, _ = env.reset(seed=seed + k)
        for a, x in single_obs(vec, obs, k).items():
            assert np.array_equal(x, o[a])
    return step_against_singles(vec, singles, steps, rng)


def step_against_singles(vec, singles, steps, rng):
    """Steps the batch and the single environments alike (a single environment restarts without
    a seed when its episode ends), checking they agree; returns how many episodes ended."""
    ended_seen = 0
    for t in range(steps):
        acts = vec.sample_actions(rng)
        obs, rew, term, trunc, infos = vec.step(acts)
        assert rew.shape == (vec.num_envs, vec.num_agents) and rew.dtype == np.float64
        assert term.dtype == np.bool_ and trunc.shape == rew.shape
        for k, env in enumerate(singles):
            o, r, te, tr, _ = env.step(single_actions(vec, acts, k))
            reached = infos["final_obs"] if "final_obs" in infos else obs
            for a, x in single_obs(vec, reached, k).items():
                assert np.array_equal(x, o[a]), (t, k, a)
            for i, a in enumerate(vec.agents):
                assert close_rewards(rew[k, i], r[a])
                assert term[k, i] == te[a] and trunc[k, i] == tr[a]
            if not env.agents:
                ended_seen += 1
                assert infos["_final_obs"][k]
                o, _ = env.reset()
                for a, x in single_obs(vec, obs, k).items():
                    assert np.array_equal(x, o[a])
            else:
                assert "_final_obs" not in infos or not infos["_final_obs"][k]
    return ended_seen


@pytest.mark.parametrize("layout", ["padded", "flat"])
@pytest.mark.parametrize("continuous", [False, True], ids=["discrete", "continuous"])
@pytest.mark.parametrize("module", MODULES)
def test_sub_environments_equal_single_environments(module, continuous, layout):
    vec = VecEnv(SCENARIO[module], 3, continuous_actions=continuous, layout=layout, max_cycles=10)
    singles = [ours(module).parallel_env(continuous_actions=continuous, max_cycles=10) for _ in range(3)]
    ended = check_against_singles(vec, singles, 100, 25, np.random.default_rng(1))
    assert ended == 2 * 3


def test_sub_environments_equal_mpe2():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vec = VecEnv("simple_tag_v3", 2, continuous_actions=True)
        singles = [theirs("simple_tag_v3").parallel_env(continuous_actions=True) for _ in range(2)]
        assert check_against_singles(vec, singles, 7, 60, np.random.default_rng(2)) == 2 * 2


def test_padded_layout_of_heterogeneous_observations():
    vec = VecEnv("simple_world_comm", 2, seed=0)
    obs, _ = vec.reset()
    assert vec.obs_dims == [34, 34, 34, 34, 28, 28]
    assert obs.shape == (2, 6, 34)
    assert not obs[:, 4:, 28:].any()
    flat = VecEnv("simple_world_comm", 2, seed=0, layout="flat")
    fobs, _ = flat.reset()
    assert fobs.shape == (2, sum(vec.obs_dims))
    env = ours("simple_world_comm_v3").parallel_env()
    env.reset(seed=1)
    assert np.array_equal(fobs[1], env.state())


def test_seeded_vec_envs_are_deterministic_and_threads_change_nothing():
    runs = []
    for threads in (1, 2, 3):
        vec = VecEnv("simple_spread", 7, seed=5, threads=threads, continuous_actions=True, max_cycles=6)
        obs, _ = vec.reset()
        rng = np.random.default_rng(0)
        trace = [obs]
        for _ in range(14):
            o, r, te, tr, info = vec.step(vec.sample_actions(rng))
            trace += [o, r, te, tr] + ([info["final_obs"]] if info else [])
        runs.append(trace)
    for other in runs[1:]:
        assert len(other) == len(runs[0])
        assert all(np.array_equal(x, y) for x, y in zip(runs[0], other))


def test_openai_flavour_vec_env():
    vec = VecEnv("simple_spread", 4, flavour="openai", seed=0, max_cycles=25)
    obs, _ = vec.reset()
    env = ours("simple_spread_v3").parallel_env(flavour="openai")
    o, _ = env.reset(seed=2)
    assert np.array_equal(obs[2], np.stack([o[a] for a in env.agents]))
    assert vec.continuous_actions and vec.agents == ["agent 0", "agent 1", "agent 2"]


def test_float64_actions_are_read_as_float32():
    vec = VecEnv("simple_spread", 2, seed=0, continuous_actions=True)
    vec2 = VecEnv("simple_spread", 2, seed=0, continuous_actions=True)
    vec.reset()
    vec2.reset()
    a = np.random.default_rng(0).random((2, 3, 5))
    o1 = vec.step(a)[0]
    o2 = vec2.step(a.astype(np.float32))[0]
    assert np.array_equal(o1, o2)


def test_stepping_from_threads():
    """Two VecEnvs stepped from two Python threads (the interpreter is released while stepping)
    give the same results as stepping them one after the other."""
    def run(out):
        vec = VecEnv("simple_tag", 64, seed=3, continuous_actions=True)
        vec.reset()
        rng = np.random.default_rng(4)
        for _ in range(30):
            o = vec.step(vec.sample_actions(rng))[0]
        out.append(o)

    seq = []
    run(seq)
    par = []
    ts = [threading.Thread(target=run, args=(par,)) for _ in range(2)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert len(par) == 2 and all(np.array_equal(p, seq[0]) for p in par)


def test_the_interpreter_is_released_while_stepping():
    """While one thread is inside VecEnv.step, another thread runs Python code: some timestamp of
    the main thread falls in the middle half of a step (impossible if the step held the GIL)."""
    import bisect
    import time

    vec = VecEnv("simple_tag", 2048, seed=0, continuous_actions=True)
    vec.reset()
    acts = vec.sample_actions(np.random.default_rng(0))
    windows, stamps = [], []
    done = threading.Event()

    def work():
        for _ in range(20):
            t0 = time.perf_counter()
            vec._env.step(acts)
            windows.append((t0, time.perf_counter()))
        done.set()

    t = threading.Thread(target=work)
    t.start()
    while not done.is_set():
        stamps.append(time.perf_counter())
    t.join()
    inside = 0
    for a, b in windows:
        lo, hi = a + 0.25 * (b - a), b - 0.25 * (b - a)
        k = bisect.bisect_right(stamps, lo)
        inside += k < len(stamps) and stamps[k] < hi
    assert inside >= 1, windows


def test_a_vec_env_used_by_two_threads_at_once_says_so():
    """While one thread is inside step (here held there by an action object whose dtype waits),
    a call from another thread raises RuntimeError saying what is wrong, not PyO3's bare
    "Already borrowed"; afterwards the VecEnv works."""
    vec = VecEnv("simple_spread", 2, seed=0)
    vec.reset()
    inside, release = threading.Event(), threading.Event()

    class Held:
        """Not an array: step asks for its dtype, which waits until released."""

        @property
        def dtype(self):
            inside.set()
            release.wait(10)
            return np.dtype(np.int64)

    errors = []

    def hold():
        try:
            vec.step(Held())
        except Exception as e:  # the held call fails on its own (Held is no array)
            errors.append(e)

    t = threading.Thread(target=hold)
    t.start()
    assert inside.wait(10)
    try:
        for call in (lambda: vec.step(np.zeros((2, 3), np.int64)), lambda: vec.reset(seed=1)):
            with pytest.raises(RuntimeError) as e:
                call()
            assert str(e.value) == (
                "this VecEnv is being used by another thread; a VecEnv is not shared between "
                "threads: make one per thread"
            )
    finally:
        release.set()
        t.join()
    assert len(errors) == 1
    vec.step(np.zeros((2, 3), np.int64))


@pytest.mark.parametrize("layout", ["padded", "flat"])
@pytest.mark.parametrize("continuous", [False, True], ids=["discrete", "continuous"])
def test_gymnasium_vector_conventions(continuous, layout):
    """Spaces, metadata, SAME_STEP infos, seed lists, partial resets and refused options, as
    gymnasium's vector environments have them (simple_world_comm: agents of different
    observation and action lengths)."""
    import gymnasium
    from gymnasium.vector import AutoresetMode

    vec = VecEnv("simple_world_comm", 3, continuous_actions=continuous, layout=layout, max_cycles=4)
    assert isinstance(vec, gymnasium.vector.VectorEnv)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert "render_modes" in vec.metadata
    # One environment's spaces: Dicts keyed by agent name, in agent order.
    for single, per_agent, method in (
        (vec.single_observation_space, vec.observation_spaces, vec.observation_space),
        (vec.single_action_space, vec.action_spaces, vec.action_space),
    ):
        assert isinstance(single, gymnasium.spaces.Dict)
        assert list(single.keys()) == vec.agents
        for a in vec.agents:
            assert single[a] == per_agent[a] == method(a)
    single = ours("simple_world_comm_v3").parallel_env(continuous_actions=continuous)
    for a in vec.agents:
        assert vec.observation_space(a) == single.observation_space(a)
        assert vec.action_space(a) == single.action_space(a)
    # The batched spaces describe the arrays.
    assert vec.observation_space.shape == vec.observation_shape
    assert vec.observation_space.dtype == np.float32
    assert vec.action_space.shape == vec.action_shape
    assert vec.action_space.dtype == (np.float32 if continuous else np.int64)
    obs, infos = vec.reset(seed=0)
    assert infos == {} and vec.observation_space.contains(obs)
    vec.action_space.seed(0)
    ended = 0
    for _ in range(9):
        acts = vec.action_space.sample()
        assert vec.action_space.contains(vec.sample_actions(np.random.default_rng(0)))
        obs, rew, term, trunc, infos = vec.step(acts)
        assert vec.observation_space.contains(obs)
        done = term.any(axis=1) | trunc.any(axis=1)
        if done.any():
            ended += 1
            assert vec.observation_space.contains(infos["final_obs"])
            assert infos["final_info"] == {}
            assert np.array_equal(infos["_final_info"], done)
            assert np.array_equal(infos["_final_obs"], done)
        else:
            assert infos == {}
    assert ended == 2
    # Seeds: a list of one per environment (None: continue the stream), or an int (seed + k).
    ref, _ = vec.reset(seed=7)
    obs, _ = vec.reset(seed=[7, None, np.uint64(9)])
    assert np.array_equal(obs[0], ref[0])
    env = ours("simple_world_comm_v3").parallel_env(continuous_actions=continuous)
    env.reset(seed=8)
    for k, o in ((1, env.reset()[0]), (2, env.reset(seed=9)[0])):
        for a, x in single_obs(vec, obs, k).items():
            assert np.array_equal(x, o[a]), (k, a)
    # A partial reset: only the marked environments restart.
    obs, _ = vec.step(vec.action_space.sample())[:2]
    again, infos = vec.reset(seed=7, options={"reset_mask": np.array([False, True, False])})
    assert infos == {}
    assert np.array_equal(again[[0, 2]], obs[[0, 2]])
    assert np.array_equal(again[1], ref[1])
    # Refused: unknown options, bad masks, seed lists of the wrong length.
    with pytest.raises(ValueError, match=r"^unknown reset option 'mask'; valid options: 'reset_mask'$"):
        vec.reset(options={"mask": np.ones(3, bool)})
    with pytest.raises(ValueError, match=r"unknown reset option 'foo'"):
        vec.reset(options={"reset_mask": np.ones(3, bool), "foo": 1})
    with pytest.raises(TypeError, match="must be a dict"):
        vec.reset(options=[("reset_mask", np.ones(3, bool))])
    with pytest.raises(TypeError, match=r"reset_mask'\] must be a numpy array, got list"):
        vec.reset(options={"reset_mask": [True, False, True]})
    with pytest.raises(ValueError, match=r"must have shape \(3,\), got \(2,\)"):
        vec.reset(options={"reset_mask": np.ones(2, bool)})
    with pytest.raises(ValueError, match=r"must have shape \(3,\), got \(3, 1\)"):
        vec.reset(options={"reset_mask": np.ones((3, 1), bool)})
    with pytest.raises(TypeError, match="must have dtype bool, got int64"):
        vec.reset(options={"reset_mask": np.ones(3, np.int64)})
    with pytest.raises(ValueError, match="at least one environment"):
        vec.reset(options={"reset_mask": np.zeros(3, bool)})
    with pytest.raises(ValueError, match=r"one per environment \(num_envs = 3\), got 2"):
        vec.reset(seed=[1, 2])
    with pytest.raises(TypeError, match=r"^seed\[1\]: seed must be an int or None, got float$"):
        vec.reset(seed=[1, 2.0, 3])
    with pytest.raises(ValueError, match=r"^seed\[2\]: seed must be non-negative"):
        vec.reset(seed=[1, 2, -3])
    fresh = VecEnv("simple_world_comm", 3)
    with pytest.raises(ValueError, match="first reset"):
        fresh.reset(options={"reset_mask": np.array([True, False, True])})
    fresh.reset(options={"reset_mask": np.ones(3, bool)})
    # The native class checks too.
    with pytest.raises(ValueError, match=r"mask must have one entry per environment \(3\), got 2"):
        vec._env.reset(mask=np.ones(2, bool))
    with pytest.raises(ValueError, match="not both"):
        vec._env.reset(seed=1, seeds=[1, 2, 3])


@pytest.mark.parametrize("continuous", [False, True], ids=["discrete", "continuous"])
@pytest.mark.parametrize("module", ["simple_tag_v3", "simple_speaker_listener_v4"])
def test_partially_reset_environments_equal_single_environments(module, continuous):
    """Environment k reset alone (with a seed or continuing its stream) equals a single
    environment reset alike, bit for bit, and the others go on undisturbed, through later
    episodes too."""
    vec = VecEnv(SCENARIO[module], 3, continuous_actions=continuous, max_cycles=7)
    singles = [ours(module).parallel_env(continuous_actions=continuous, max_cycles=7) for _ in range(3)]
    rng = np.random.default_rng(3)
    check_against_singles(vec, singles, 20, 5, rng)
    for mask, seed in (
        ([False, True, False], [None, 42, None]),
        ([True, False, True], 100),
        ([False, False, True], None),
        ([True, True, False], [5, None, 6]),
    ):
        before = vec._env.reset(mask=np.zeros(3, bool))  # nothing reset: the current rows
        obs, _ = vec.reset(seed=seed, options={"reset_mask": np.array(mask)})
        for k, env in enumerate(singles):
            if mask[k]:
                s = seed[k] if isinstance(seed, list) else None if seed is None else seed + k
                o, _ = env.reset(seed=s)
                for a, x in single_obs(vec, obs, k).items():
                    assert np.array_equal(x, o[a]), (mask, k, a)
                assert not np.array_equal(obs[k], before[k])
            else:
                assert np.array_equal(obs[k], before[k])
        assert step_against_singles(vec, singles, 11, rng) >= 3
