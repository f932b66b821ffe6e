"""The vendored fixtures (crates/mpe/tests/fixtures-*) replayed through the Python API."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from conftest import ROOT, close_rewards, ours

def listed(directory: str) -> list[str]:
    """The case files a fixture directory's index.json lists (as `mpe verify` takes them)."""
    d = os.path.join(ROOT, "crates", "mpe", "tests", directory)
    with open(os.path.join(d, "index.json")) as f:
        return [os.path.join(d, c["file"]) for c in json.load(f)["cases"]]


#: The module of each scenario whose name is not `<scenario>_v3` (mpe2 1.2.0's three new
#: scenarios and the speaker-listener).
MODULES = {
    "simple_speaker_listener": "simple_speaker_listener_v4",
    "collect_treasure": "collect_treasure_v1",
    "simple_formation": "simple_formation_v2",
    "simple_line": "simple_line_v2",
}

FILES = listed("fixtures-mpe2") + listed("fixtures-openai")


def test_fixtures_are_there():
    assert len(FILES) >= 83


def same_state(env, state, agents_only, what):
    """Positions, velocities and comm states: of every entity, or of the agents only where the
    fixture lists only them (as the Rust replay decides, by the fixture's length: landmarks
    that move, such as collect_treasure's respawning treasures, are listed every step)."""
    pos, vel, comm = env._native.world()
    n = len(state["p_pos"])
    assert n in (len(env.possible_agents), len(pos)), what
    assert agents_only or n == len(pos), what
    assert np.array_equal(np.array(pos[:n]), np.array(state["p_pos"], dtype=np.float64)), what
    assert np.array_equal(np.array(vel[:n]), np.array(state["p_vel"], dtype=np.float64)), what
    for got, want in zip(comm, state["c"]):
        assert np.array_equal(np.array(got), np.array(want, dtype=np.float64)), what


def same_obs(obs, want, agents, what):
    assert list(obs) == agents
    for a, w in zip(agents, want):
        assert obs[a].dtype == np.float32
        assert np.array_equal(obs[a], np.array(w, dtype=np.float64).astype(np.float32)), (what, a)


@pytest.mark.parametrize("path", FILES, ids=[os.path.basename(f)[:-5] for f in FILES])
def test_fixture_replays(path):
    with open(path) as f:
        case = json.load(f)
    assert case["format"] == "mpe-fixture/1"
    assert case["episodes"] and all(e["steps"] for e in case["episodes"])
    flavour = case.get("flavour", "mpe2")
    # The mpe2 module the case was recorded with (1.2's names for its partial observability).
    module = case["env_module"] if flavour == "mpe2" else None
    module = module or MODULES.get(case["scenario"], case["scenario"] + "_v3")
    kwargs = dict(case.get("kwargs", {}))
    if flavour == "openai":
        kwargs.setdefault("max_cycles", None)
    env = ours(module).parallel_env(flavour=flavour, **kwargs)
    agents = case["agents"]
    assert env.possible_agents == agents
    for ep, episode in enumerate(case["episodes"]):
        reset = episode["reset"]
        if flavour == "openai":
            env.reset()
            st, sc = reset["state"], reset["scenario"]
            goal_b = sc.get("goal_b")
            env._native.set_world(
                [tuple(p) for p in st["p_pos"]],
                [tuple(v) for v in st["p_vel"]],
                st["c"],
                goal_landmark=sc.get("goal_landmark") if not isinstance(goal_b, int) else goal_b,
                key_landmark=sc.get("key_landmark"),
                goal_b=goal_b if isinstance(goal_b, list) else [],
            )
            obs = env._native.observations()
        else:
            obs, _ = env.reset(seed=episode["reset_seed"])
        same_state(env, reset["state"], False, f"episode {ep} reset")
        same_obs(obs, reset["obs"], agents, f"episode {ep} reset")
        if "colors" in reset["scenario"]:
            for got, want in zip(env._native.colors(), reset["scenario"]["colors"]):
                assert np.array_equal(np.array(got), np.array(want, dtype=np.float64))
        for step in episode["steps"]:
            what = f"episode {ep} step {step['t']}"
            if case["action_mode"] == "continuous":
                actions = {a: np.array(x, dtype=np.float32) for a, x in zip(agents, step["actions"])}
            else:
                actions = {a: int(x) for a, x in zip(agents, step["actions"])}
            obs, rew, term, trunc, _ = env.step(actions)
            same_state(env, step["state"], True, what)
            if step.get("obs") is not None:
                same_obs(obs, step["obs"], agents, what)
            for a, w in zip(agents, step["rewards"]):
                assert close_rewards(rew[a], w), (what, a, rew[a], w)
            assert [trunc[a] for a in agents] == step["truncations"], what
            assert [term[a] for a in agents] == step["terminations"], what
