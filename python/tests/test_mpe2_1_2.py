"""Live equivalence with mpe2 1.2.0, whose module names and options differ from 1.1.1's (the
version the rest of the suite compares against). python/test.sh installs 1.2.0 on its own path
(``MPE2_1_2_PATH``); each check runs in a subprocess that imports mpe2 from there."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import pcmarl.mpe as ours

PATH = os.environ.get("MPE2_1_2_PATH")

pytestmark = pytest.mark.skipif(
    not PATH, reason="MPE2_1_2_PATH is not set (python/test.sh installs mpe2 1.2.0 and sets it)"
)

RECORD = r"""
import json, sys
import numpy as np
import mpe2, mpe2.all_modules as am
assert mpe2.__version__ == "1.2.0", mpe2.__version__
name, kwargs, seed, steps = json.loads(sys.argv[1])
module = am.mpe_environments["mpe/" + name]
env = module.parallel_env(**kwargs)
obs, _ = env.reset(seed=seed)
rng = np.random.default_rng(seed)
out = {"keys": sorted(am.mpe_environments), "obs": [], "rew": [], "actions": []}
out["dims"] = {a: env.observation_space(a).shape[0] for a in env.possible_agents}
out["obs"].append({a: o.tolist() for a, o in obs.items()})
for _ in range(steps):
    if not env.agents:
        break
    acts = {a: int(rng.integers(env.action_space(a).n)) for a in env.agents}
    out["actions"].append(acts)
    obs, rew, term, trunc, _ = env.step(acts)
    out["obs"].append({a: o.tolist() for a, o in obs.items()})
    out["rew"].append(rew)
print(json.dumps(out))
"""


def theirs(name: str, kwargs: dict, seed: int, steps: int) -> dict:
    env = dict(os.environ, PYTHONPATH=PATH + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run(
        [sys.executable, "-c", RECORD, json.dumps([name, kwargs, seed, steps])],
        capture_output=True, text=True, env=env, check=False, cwd=PATH,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.parametrize(
    "name, kwargs",
    [
        ("simple_spread_v4", {}),
        ("simple_spread_v4", {"N": 4, "local_ratio": 0.25}),
        ("simple_tag_v4", {}),
        ("simple_tag_v4", {"num_good": 2, "num_obstacles": 1}),
        ("simple_push_v3", {"radius": None, "knn_mode": "compact"}),
        ("simple_world_comm_v3", {}),
        ("simple_adversary_v3", {"N": 3}),
        ("collect_treasure_v1", {}),
        ("collect_treasure_v1", {"num_collectors": 3, "num_deposits": 3, "num_treasures": 4}),
        ("simple_formation_v2", {}),
        ("simple_formation_v2", {"N": 3, "terminate_on_success": True, "max_cycles": 40}),
        ("simple_line_v2", {"N": 2, "terminate_on_success": True}),
        # partial observability: caps, radius, both layouts, in every scenario that has it
        ("simple_spread_v4", {"num_agent_neighbors": 1, "radius": 0.9, "knn_mode": "masked"}),
        ("simple_spread_v4", {"N": 5, "num_landmark_neighbors": 2, "radius": 1.1}),
        ("simple_tag_v4", {"num_agent_neighbors": 2, "radius": 1.0}),
        ("simple_tag_v4", {"num_good": 2, "radius": 0.8, "knn_mode": "masked"}),
        ("simple_push_v3", {"num_landmark_neighbors": 1, "radius": 0.7}),
        ("simple_push_v3", {"num_agent_neighbors": 1, "radius": 0.7, "knn_mode": "masked"}),
        ("simple_world_comm_v3", {"num_agent_neighbors": 2, "num_landmark_neighbors": 4}),
        ("simple_world_comm_v3", {"radius": 0.9}),
        ("simple_world_comm_v3", {"num_landmark_neighbors": 2, "knn_mode": "masked"}),
        ("simple_adversary_v3", {"N": 3, "num_agent_neighbors": 2, "radius": 1.0}),
        ("simple_adversary_v3", {"radius": 1.0, "knn_mode": "masked"}),
        ("collect_treasure_v1", {"num_agent_neighbors": 2, "num_landmark_neighbors": 3, "radius": 1.2}),
        ("collect_treasure_v1", {"num_landmark_neighbors": 2, "knn_mode": "masked"}),
    ],
)
def test_the_1_2_modules_equal_mpe2_1_2(name, kwargs):
    ref = theirs(name, kwargs, seed=3, steps=30)
    env = getattr(ours, name).parallel_env(**kwargs)
    assert {a: env.observation_space(a).shape[0] for a in env.possible_agents} == ref["dims"]
    obs, _ = env.reset(seed=3)
    for t, want in enumerate(ref["obs"]):
        if t > 0:
            obs, rew, _, _, _ = env.step(ref["actions"][t - 1])
            for a, r in ref["rew"][t - 1].items():
                assert rew[a] == pytest.approx(r, rel=1e-12, abs=1e-12), (name, t, a)
        for a, o in want.items():
            assert np.array_equal(obs[a], np.asarray(o, dtype=np.float32)), (name, t, a)


def test_the_1_2_names_are_there():
    ref = theirs("simple_v3", {}, seed=0, steps=0)
    ours_keys = set(ours.mpe_environments)
    assert ours_keys == set(ref["keys"])


def test_partial_observability_is_checked_as_mpe2_checks_it():
    for kwargs, error, match in [
        ({"radius": 0}, ValueError, "bad value for `radius`: 0; valid: a positive finite number"),
        ({"radius": float("nan")}, ValueError, "bad value for `radius`: nan"),
        ({"radius": "1"}, TypeError, "radius must be a number or None, got str"),
        ({"knn_mode": "knn"}, ValueError, "bad value for `knn_mode`: 'knn'"),
        ({"num_agent_neighbors": 1.5}, TypeError, "num_agent_neighbors must be an int"),
        ({"num_landmark_neighbors": -2}, ValueError, "valid: a positive integer or None"),
        # a cap sizes the observation: bounded as the entity counts are
        ({"num_agent_neighbors": 10**6}, ValueError, r"1000000 is out of range; valid: 1..=1000"),
        ({"num_agent_neighbors": 10**30}, ValueError, "not a positive integer or None"),
    ]:
        with pytest.raises(error, match=match):
            ours.simple_spread_v4.parallel_env(**kwargs)
    with pytest.raises(TypeError):
        ours.simple_spread_v3.parallel_env(radius=None)  # 1.1.1's module has 1.1.1's arguments
    # The observation spaces follow the slots: 4 + 2·2 landmarks + 4·1 other agent.
    env = ours.simple_spread_v4.parallel_env(num_agent_neighbors=1, num_landmark_neighbors=2)
    assert env.observation_space("agent_0").shape == (12,)


def test_every_module_is_registered_with_pettingzoo():
    import pettingzoo

    for key in list(ours.mpe_environments) + list(ours.mpe_environments_1_1):
        env_id = "pcmarl/" + key.split("/", 1)[1]
        for api in ("aec", "parallel"):
            env = pettingzoo.make(api, env_id)
            env.reset(seed=0)
            assert env.agents, (api, env_id)
