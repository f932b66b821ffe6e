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
