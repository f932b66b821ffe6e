#!/usr/bin/env python3
"""Generate conformance fixtures for a Rust re-implementation of MPE.

The reference is the Python package ``mpe2`` (Farama's Multi-agent Particle
Environment, formerly ``pettingzoo.mpe``).  Each *case* runs one scenario
through the PettingZoo parallel API and writes one JSON file holding the full
world state after reset and after every step, the actions fed in, and the
observations / rewards / terminations / truncations that came out.

It produces the ``mpe2`` set vendored in ``crates/mpe/tests/fixtures-mpe2``;
``docs/fixtures.md`` explains how to regenerate it for a new mpe2 version and
``docs/environment.md`` describes the behaviour the files record.  The nine
original scenarios were recorded from mpe2 1.1.1; collect_treasure,
simple_formation and simple_line (module names of mpe2 1.2), and the partial
observability cases (``po-``), from mpe2 1.2.0 with ``--only``.

Usage (from the repository root)
--------------------------------
    python3 -m venv /tmp/mpe2-venv
    /tmp/mpe2-venv/bin/pip install "mpe2==1.1.1"
    /tmp/mpe2-venv/bin/python tools/gen_mpe_fixtures.py \
        --out /tmp/fixtures-mpe2-new --seeds 0,1,2 --steps 50 \
        --skip collect_treasure --skip simple_formation --skip simple_line --skip po-

    (--seeds 0,1,2 --steps 50, without --lean and with --obs-every 1, is the
    plan of the vendored set; its three mpe2-only scenarios come from a second
    run with mpe2 1.2.0 and --only collect_treasure --only simple_formation
    --only simple_line into the same folder: docs/fixtures.md.)

    --out DIR        output folder (created); one <case_id>.json per case,
                     plus index.json (manifest), rng_numpy_pcg64.json and
                     README.md
    --seeds A,B,C    reset seeds.  A and B: continuous-action cases of every
                     scenario (B skipped with --lean); C: discrete-action
                     cases and multi-episode cases; A: agent-count variants;
                     B: biased-action cases.  Missing B / C default to A+1 /
                     last+2.
    --steps N        steps per case.  Single-episode cases use max_cycles=N so
                     the last recorded step is the truncation step.
                     Multi-episode cases keep the default max_cycles=25 and run
                     ceil(N/25) episodes of 25 steps (first reset seeded, later
                     resets unseeded, i.e. the RNG stream continues).
    --only NAME      only cases whose id contains NAME (repeatable); the other
                     entries of an existing index.json in --out are kept
    --skip NAME      leave out the cases whose id contains NAME (repeatable)
    --lean           one continuous-action seed per scenario instead of two,
                     and no biased num_adversaries=4 simple_tag case
    --obs-every K    record step observations only when t % K == 0 and at the
                     last step of each episode (null elsewhere; they are still
                     computed and checked).  Default 1 (every step).  --lean
                     with --obs-every 4 keeps a 100-step set near 3 MB.

Determinism
-----------
* Scenario noise (u_noise / c_noise) is left as the scenarios set it (None in
  all twelve), so dynamics are a pure function of state and actions.
* Actions come from the script's own numpy Generator, seeded from
  (reset seed, crc32(case id)); they are recorded, so a consumer never needs
  to reproduce that generator.
* Continuous actions are drawn uniformly from the grid k/1024, k = 0..1024
  (values exact in float32 and float64, with short decimal forms) and passed
  to the env as float64 arrays, so mpe2 computes the force in float64 (see
  docs/environment.md about float32 input).  Biased policies snap to the same
  grid.
  Discrete actions are Python ints.
* Observations are recorded as the float32 vectors the API returns, written
  in shortest float32 round-trip form (parse as f64 and cast to f32, or parse
  as f32, to get the exact bits).  While writing, each one is checked to be
  exactly the scenario's float64 observation cast to float32.
* State, rewards and actions are float64 written with Python's repr
  (shortest round-trip form), so they read back bit-identical.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import platform
import sys
import zlib

import numpy as np

FORMAT = "mpe-fixture/1"

# --------------------------------------------------------------------------
# case plan
# --------------------------------------------------------------------------

SCENARIOS = {
    # name: (module, default kwargs recorded in every case)
    "simple": ("simple_v3", {}),
    "simple_adversary": ("simple_adversary_v3", {"N": 2}),
    "simple_crypto": ("simple_crypto_v3", {}),
    "simple_push": ("simple_push_v3", {}),
    "simple_reference": ("simple_reference_v3", {"local_ratio": 0.5}),
    "simple_speaker_listener": ("simple_speaker_listener_v4", {}),
    "simple_spread": ("simple_spread_v3", {"N": 3, "local_ratio": 0.5}),
    "simple_tag": (
        "simple_tag_v3",
        {"num_good": 1, "num_adversaries": 3, "num_obstacles": 2},
    ),
    "simple_world_comm": (
        "simple_world_comm_v3",
        {
            "num_good": 2,
            "num_adversaries": 4,
            "num_obstacles": 1,
            "num_food": 2,
            "num_forests": 2,
        },
    ),
    # mpe2-only scenarios, module names of mpe2 1.2
    "collect_treasure": (
        "collect_treasure_v1",
        {
            "num_collectors": 6,
            "num_deposits": 2,
            "num_treasures": 6,
            "num_agent_neighbors": None,
            "num_landmark_neighbors": None,
            "radius": None,
            "knn_mode": "compact",
        },
    ),
    "simple_formation": ("simple_formation_v2", {"N": 4, "terminate_on_success": False}),
    "simple_line": ("simple_line_v2", {"N": 4, "terminate_on_success": False}),
}

# Scenarios whose landmarks move (collect_treasure's treasures are picked up and
# respawn): their step records hold every entity's state and the hidden state.
MOVING_LANDMARKS = ("collect_treasure",)

ORDER = [
    "simple_spread",
    "simple_tag",
    "simple_adversary",
    "simple",
    "simple_crypto",
    "simple_push",
    "simple_reference",
    "simple_speaker_listener",
    "simple_world_comm",
]

# mpe2's additions, recorded from mpe2 1.2.0: one continuous and one discrete
# uniform case each (their second seed drives the biased policies)
MPE2_ONLY = ["collect_treasure", "simple_formation", "simple_line"]

# mpe2 1.2's partial observability (num_agent_neighbors, num_landmark_neighbors,
# radius, knn_mode), recorded from mpe2 1.2.0 with --only po-: 25 steps each, in
# the modules of 1.2 (simple_spread and simple_tag renamed to _v4 there).
MODULES_1_2 = {"simple_spread": "simple_spread_v4", "simple_tag": "simple_tag_v4"}
PO_CASES = {
    "simple_spread": [
        ("compact", {"num_agent_neighbors": 1, "num_landmark_neighbors": 2, "radius": 1.2}),
        ("masked", {"num_agent_neighbors": 1, "num_landmark_neighbors": 2, "radius": 1.2}),
        ("radius", {"radius": 1.0}),
        ("wide", {"num_agent_neighbors": 4, "num_landmark_neighbors": 5}),
    ],
    "simple_tag": [
        ("compact", {"num_agent_neighbors": 2, "num_landmark_neighbors": 1, "radius": 1.2}),
        ("masked", {"num_agent_neighbors": 2, "num_landmark_neighbors": 1, "radius": 1.2}),
        ("radius", {"radius": 1.0}),
    ],
    "simple_adversary": [
        ("compact", {"num_agent_neighbors": 1, "num_landmark_neighbors": 1, "radius": 1.2}),
        ("masked", {"num_agent_neighbors": 1, "num_landmark_neighbors": 1, "radius": 1.2}),
        ("radius", {"radius": 1.0}),
    ],
    "simple_push": [
        ("compact", {"num_agent_neighbors": 1, "num_landmark_neighbors": 1, "radius": 1.0}),
        ("masked", {"num_landmark_neighbors": 1, "radius": 1.0}),
    ],
    "simple_world_comm": [
        ("compact", {"num_agent_neighbors": 3, "num_landmark_neighbors": 3, "radius": 1.2}),
        ("masked", {"num_agent_neighbors": 3, "num_landmark_neighbors": 3, "radius": 1.2}),
        ("agents", {"num_agent_neighbors": 2}),
        ("radius", {"radius": 1.0}),
    ],
    "collect_treasure": [
        ("compact", {"num_agent_neighbors": 3, "num_landmark_neighbors": 2, "radius": 1.0}),
        ("masked", {"num_agent_neighbors": 3, "num_landmark_neighbors": 2, "radius": 1.0}),
        ("masked-radius", {"radius": 0.8}),
        ("wide", {"num_agent_neighbors": 9}),
    ],
}

# collect_treasure's observations are long (86 and 84 values): its cases run
# 25 steps per episode whatever --steps says, to keep the files small.
SHORT_STEPS = {"collect_treasure": 25}


def build_plan(seeds, steps, lean=False):
    s0 = seeds[0]
    s1 = seeds[1] if len(seeds) > 1 else seeds[0] + 1
    s2 = seeds[2] if len(seeds) > 2 else seeds[-1] + 2
    plan = []

    def add(scn, mode, seed, extra=None, policy="uniform", tag="", episodes=1, ep_steps=None,
            success_at_limit=False, module=None, name_extra=True):
        kw = dict(SCENARIOS[scn][1])
        kw.update(extra or {})
        parts = [scn]
        for k, v in (extra or {}).items() if name_extra else ():
            parts.append(f"{k}{v}")
        parts += [mode, policy] if policy != "uniform" else [mode]
        if tag:
            parts.append(tag)
        parts.append(f"s{seed}")
        plan.append(dict(case_id="__".join(parts), scenario=scn, kwargs=kw, mode=mode,
                         seed=seed, policy=policy, episodes=episodes,
                         steps=ep_steps or SHORT_STEPS.get(scn, steps),
                         success_at_limit=success_at_limit,
                         module=module or SCENARIOS[scn][0]))

    for scn in ORDER:
        add(scn, "cont", s0)
        if not lean:
            add(scn, "cont", s1)
        add(scn, "disc", s2)
    # agent-count variants (the MADDPG paper varies the number of agents)
    for n in (2, 4, 5):
        add("simple_spread", "cont", s0, {"N": n})
    for n in (2, 4, 5):
        add("simple_tag", "cont", s0, {"num_adversaries": n})
    for n in (3, 4, 5):
        add("simple_adversary", "cont", s0, {"N": n})
    # biased actions: agents driven together (collisions) / prey driven
    # outward while predators chase (catches + boundary penalty)
    add("simple_spread", "cont", s1, policy="converge")
    add("simple_push", "cont", s1, policy="converge")
    add("simple_tag", "cont", s1, policy="chase_out")
    add("simple_tag", "disc", s1, policy="chase_out")
    if not lean:
        add("simple_tag", "cont", s1, {"num_adversaries": 4}, policy="chase_out")
    add("simple_world_comm", "cont", s1, policy="chase_out")
    # multi-episode cases: default max_cycles=25, truncation, unseeded reset
    n_ep = max(1, math.ceil(steps / 25))
    for scn in ("simple_spread", "simple_tag", "simple_adversary"):
        add(scn, "cont", s2, tag=f"ep{n_ep}x25", episodes=n_ep, ep_steps=25)
    # mpe2-only scenarios: uniform actions; other counts; collectors that pick up and deliver
    # (respawns, and in two episodes the respawn generator copied at each
    # reset); agents driven onto their targets until terminate_on_success ends
    # the episode, once exactly on the last cycle (termination, not truncation)
    for scn in MPE2_ONLY:
        add(scn, "cont", s0)
        add(scn, "disc", s2)
    add("collect_treasure", "cont", s0,
        {"num_collectors": 3, "num_deposits": 3, "num_treasures": 4})
    for mode in ("cont", "disc"):
        add("collect_treasure", mode, s1, policy="collect")
    add("collect_treasure", "cont", s2, policy="collect", tag="ep2x25", episodes=2, ep_steps=25)
    for scn, counts in (("simple_formation", (3, 9)), ("simple_line", (1, 2, 9))):
        for n in counts:
            add(scn, "cont", s0, {"N": n})
        for mode in ("cont", "disc"):
            add(scn, mode, s1, {"terminate_on_success": True}, policy="to_targets")
        add(scn, "cont", s2, {"terminate_on_success": True}, policy="to_targets",
            tag="at_limit", success_at_limit=True)
        add(scn, "cont", s2, tag="ep2x25", episodes=2, ep_steps=25)
    # partial observability (mpe2 1.2): every layout and filter, continuous and discrete
    for scn, cases in PO_CASES.items():
        for k, (name, extra) in enumerate(cases):
            mode, seed = ("cont", s0) if k % 2 == 0 else ("disc", s1)
            layout = {"knn_mode": "masked" if name.startswith("masked") else "compact"}
            add(scn, mode, seed, dict(extra, **layout), tag=f"po-{name}", ep_steps=25,
                module=MODULES_1_2.get(scn), name_extra=False)
    return plan


# --------------------------------------------------------------------------
# utilities
# --------------------------------------------------------------------------


class F32(float):
    """A float32 value; written in shortest float32 round-trip form."""


def fl(x):
    return float(x)


def dumps(o):
    """Compact JSON; float64 as repr, F32 as shortest float32 form."""
    if isinstance(o, F32):
        t = str(np.float32(o))
        return t if t not in ("inf", "-inf", "nan") else "null"
    if isinstance(o, bool) or o is None:
        return json.dumps(o)
    if isinstance(o, float):
        return repr(o)
    if isinstance(o, (int, str)):
        return json.dumps(o)
    if isinstance(o, dict):
        return "{" + ",".join(json.dumps(str(k)) + ":" + dumps(v) for k, v in o.items()) + "}"
    if isinstance(o, (list, tuple)):
        return "[" + ",".join(dumps(v) for v in o) + "]"
    raise TypeError(type(o))


def vec(a):
    return [float(v) for v in np.asarray(a, dtype=np.float64).ravel()]


def entity_kind(world, e):
    return "agent" if any(e is a for a in world.agents) else "landmark"


def index_of(seq, obj):
    for i, x in enumerate(seq):
        if x is obj:
            return i
    return None


def static_entities(scn, world):
    out = []
    food = getattr(world, "food", [])
    forests = getattr(world, "forests", [])
    for e in world.entities:
        d = {
            "name": e.name,
            "kind": entity_kind(world, e),
            "size": fl(e.size),
            "mass": fl(e.mass),
            "movable": bool(e.movable),
            "collide": bool(e.collide),
            "accel": None if e.accel is None else fl(e.accel),
            "max_speed": None if e.max_speed is None else fl(e.max_speed),
        }
        if d["kind"] == "agent":
            d["silent"] = bool(e.silent)
            d["u_noise"] = e.u_noise
            d["c_noise"] = e.c_noise
            d["u_range"] = fl(e.u_range)
            for flag in ("adversary", "leader", "speaker", "collector"):
                if hasattr(e, flag):
                    d[flag] = bool(getattr(e, flag))
        else:
            if index_of(food, e) is not None:
                d["role"] = "food"
            elif index_of(forests, e) is not None:
                d["role"] = "forest"
            elif scn == "simple_world_comm":
                d["role"] = "obstacle"
        out.append(d)
    return out


def world_state(world, agents_only=False):
    ents = world.agents if agents_only else world.entities
    return {
        "p_pos": [vec(e.state.p_pos) for e in ents],
        "p_vel": [vec(e.state.p_vel) for e in ents],
        "c": [vec(a.state.c) for a in world.agents],
    }


def hidden_state(scn, world):
    """Scenario state drawn at reset that is not in p_pos/p_vel/c."""
    h = {"colors": [vec(e.color) for e in world.entities]}
    A, L = world.agents, world.landmarks
    if scn in ("simple_adversary", "simple_push", "simple_crypto"):
        h["goal_landmark"] = index_of(L, A[0].goal_a)
        assert all(a.goal_a is A[0].goal_a for a in A)
    if scn == "simple_crypto":
        key = A[2].key
        h["key_landmark"] = next(i for i, l in enumerate(L) if l.color is key)
    if scn == "simple_reference":
        h["goal_a"] = [index_of(A, a.goal_a) for a in A]
        h["goal_b"] = [index_of(L, a.goal_b) for a in A]
    if scn == "simple_speaker_listener":
        h["goal_a"] = index_of(A, A[0].goal_a)
        h["goal_b"] = index_of(L, A[0].goal_b)
    if scn == "collect_treasure":
        h["holding"] = [a.holding for a in A if a.collector]
        h["treasure_alive"] = [bool(lm.alive) for lm in L]
        h["treasure_types"] = [int(lm.type) for lm in L]
    return h


def api_obs(env, world, obs):
    """Observation per agent (agent order) as float32, checked against the
    scenario's float64 vector cast to float32."""
    scen = env.unwrapped.scenario
    out = []
    for a in world.agents:
        got = np.asarray(obs[a.name])
        assert got.dtype == np.float32, got.dtype
        want = np.asarray(scen.observation(a, world), dtype=np.float64).astype(np.float32)
        assert np.array_equal(got, want), (a.name, got, want)
        out.append([F32(v) for v in got])
    return out


def grid(a):
    """Round to the grid k/1024 (exact in float32 and float64, short repr)."""
    return np.round(np.asarray(a, dtype=np.float64) * 1024.0) / 1024.0


# --------------------------------------------------------------------------
# action policies
# --------------------------------------------------------------------------


def prey_list(world):
    return [a for a in world.agents if not getattr(a, "adversary", False)]


def nearest(p, entities):
    return min(entities, key=lambda e: np.sum((e.state.p_pos - p) ** 2), default=None)


def collect_goal(agent, world):
    """collect_treasure: where an agent heads under the ``collect`` policy."""
    p = agent.state.p_pos
    collectors = [a for a in world.agents if a.collector]
    if agent.collector:
        if agent.holding is None:
            lm = nearest(p, [lm for lm in world.landmarks if lm.alive])
            return None if lm is None else lm.state.p_pos
        return next(a for a in world.agents if not a.collector and a.d_i == agent.holding).state.p_pos
    carrier = nearest(p, [c for c in collectors if c.holding == agent.d_i])
    if carrier is not None:
        return carrier.state.p_pos
    return np.mean([c.state.p_pos for c in collectors], axis=0)


def assigned_targets(env, world):
    """simple_formation / simple_line: each agent's target under the matching
    the scenario computes (recomputed here, for the ``to_targets`` policy)."""
    from scipy.optimize import linear_sum_assignment

    scen = env.unwrapped.scenario
    if hasattr(scen, "_expected_positions"):
        expected = scen._expected_positions
    else:
        n = len(world.agents)
        lm = world.landmarks[0].state.p_pos
        angles = [math.atan2(*(a.state.p_pos - lm)[::-1]) % (2 * math.pi) for a in world.agents]
        theta = min(angles)
        expected = [lm + scen.TARGET_RADIUS * np.array([math.cos(theta + i * 2 * math.pi / n),
                                                        math.sin(theta + i * 2 * math.pi / n)])
                    for i in range(n)]
    dists = np.array([[np.linalg.norm(a.state.p_pos - t) for t in expected] for a in world.agents])
    _, cols = linear_sum_assignment(dists)
    return {a.name: expected[c] for a, c in zip(world.agents, cols)}


def desired_direction(policy, agent, world, env=None):
    """Unit vector an agent should push toward under a biased policy."""
    p = agent.state.p_pos
    movers = [a for a in world.agents if a.movable and a is not agent]
    if policy == "collect":
        goal = collect_goal(agent, world)
        if goal is None:
            return None
        d = goal - p
    elif policy == "converge":
        if not movers:
            return None
        d = np.mean([a.state.p_pos for a in movers], axis=0) - p
    elif policy == "chase_out":
        if getattr(agent, "adversary", False):
            prey = [a for a in world.agents if not getattr(a, "adversary", False)]
            if not prey:
                return None
            d = min(prey, key=lambda a: np.sum((a.state.p_pos - p) ** 2)).state.p_pos - p
        elif getattr(world, "food", None) and agent is prey_list(world)[0]:
            # world_comm: the first good agent forages (food contact reward)
            d = min(world.food, key=lambda f: np.sum((f.state.p_pos - p) ** 2)).state.p_pos - p
        else:
            d = p.copy() if np.any(p != 0) else np.array([1.0, 0.0])
    else:
        return None
    n = math.hypot(d[0], d[1])
    return None if n == 0 else d / n


def to_target_force(agent, target):
    """A force that brings the agent to rest on its target (a damped
    proportional controller), as the movement entries [0, -x, +x, -y, +y]."""
    f = 10.0 * (target - agent.state.p_pos) - 5.0 * agent.state.p_vel
    s = 5.0 if agent.accel is None else agent.accel
    f = np.clip(f / s, -1.0, 1.0)
    return np.array([0.0, max(-f[0], 0), max(f[0], 0), max(-f[1], 0), max(f[1], 0)])


def make_action(policy, mode, agent, world, space, rng, env=None):
    mdim = 5 if agent.movable else 0
    if policy == "to_targets":
        target = assigned_targets(env, world)[agent.name]
        if mode == "cont":
            a = grid(to_target_force(agent, target))
            return a, vec(a)
        err = target - agent.state.p_pos
        ahead = err - 0.3 * agent.state.p_vel  # where it stops if it coasts
        k = int(np.argmax(np.abs(ahead)))
        move = 0 if abs(ahead[k]) < 0.04 else (2 if ahead[k] > 0 else 1) + 2 * k
        return move, move
    if mode == "cont":
        dim = space.shape[0]
        a = rng.integers(0, 1025, dim) / 1024.0  # uniform on the grid k/1024
        d = desired_direction(policy, agent, world) if mdim else None
        if d is not None:
            strength = 1.0
            if policy == "chase_out" and not getattr(agent, "adversary", False):
                strength = 0.3  # slow prey so that predators catch up
                if getattr(world, "food", None) and agent is prey_list(world)[0]:
                    f = min(math.dist(x.state.p_pos, agent.state.p_pos) for x in world.food)
                    strength = min(1.0, 3.0 * f)
            base = np.array([0.0, max(-d[0], 0), max(d[0], 0), max(-d[1], 0), max(d[1], 0)])
            noise = 0.2 if strength == 1.0 else 0.06
            a[:5] = np.clip(strength * base + noise * rng.random(5), 0.0, 1.0)
        a = grid(a)
        return a, vec(a)
    n = int(space.n)
    idx = int(rng.integers(n))
    d = desired_direction(policy, agent, world) if mdim else None
    if d is not None and rng.random() < 0.85:
        if abs(d[0]) >= abs(d[1]):
            move = 2 if d[0] > 0 else 1
        else:
            move = 4 if d[1] > 0 else 3
        if policy == "chase_out" and not getattr(agent, "adversary", False) and rng.random() < 0.6:
            move = 0  # prey pauses often so that predators catch up
        idx = move + 5 * (idx // 5)
    return idx, idx


# --------------------------------------------------------------------------
# running one case
# --------------------------------------------------------------------------


def run_case(case, obs_every=1):
    from pettingzoo.utils.env_logger import EnvLogger

    EnvLogger.suppress_output()  # float64 actions trigger a (harmless) clip warning
    scn = case["scenario"]
    module = importlib.import_module("mpe2." + case["module"])
    kwargs = dict(case["kwargs"])
    if case["episodes"] == 1:
        kwargs["max_cycles"] = case["steps"]
    else:
        kwargs["max_cycles"] = 25
    kwargs["continuous_actions"] = case["mode"] == "cont"
    env = module.parallel_env(**kwargs)
    world = env.unwrapped.world
    rng = np.random.default_rng([case["seed"], zlib.crc32(case["case_id"].encode())])

    out = {
        "format": FORMAT,
        "case_id": case["case_id"],
        "scenario": scn,
        "env_module": case["module"],
        "kwargs": kwargs,
        "action_mode": "continuous" if kwargs["continuous_actions"] else "discrete",
        "policy": case["policy"],
        "obs_every": obs_every,
        "versions": {
            "mpe2": importlib.import_module("mpe2").__version__,
            "pettingzoo": importlib.import_module("pettingzoo").__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
        },
        "world": {
            "dim_p": world.dim_p,
            "dim_c": world.dim_c,
            "dim_color": world.dim_color,
            "dt": fl(world.dt),
            "damping": fl(world.damping),
            "contact_force": fl(world.contact_force),
            "contact_margin": fl(world.contact_margin),
        },
        "agents": list(env.possible_agents),
        "entities": static_entities(scn, world),
        "action_spaces": {},
        "obs_dims": {},
        "episodes": [],
    }
    for ag in env.possible_agents:
        sp = env.action_space(ag)
        if kwargs["continuous_actions"]:
            out["action_spaces"][ag] = {"kind": "box", "low": 0.0, "high": 1.0, "shape": list(sp.shape)}
        else:
            out["action_spaces"][ag] = {"kind": "discrete", "n": int(sp.n)}
        out["obs_dims"][ag] = int(env.observation_space(ag).shape[0])

    cov = {k: 0 for k in ("contact_agent_agent", "contact_agent_landmark", "prey_caught",
                          "boundary_penalty", "any_coord_beyond_0.9", "food_touch", "in_forest")}
    extra_cov = {
        "collect_treasure": ("treasure_pickup", "treasure_delivery", "treasure_respawn"),
        "simple_formation": ("agent_on_target", "terminated"),
        "simple_line": ("agent_on_target", "terminated"),
    }
    cov.update({k: 0 for k in extra_cov.get(scn, ())})
    moving = scn in MOVING_LANDMARKS
    ent_static = out["entities"]
    for ep in range(case["episodes"]):
        seed = case["seed"] if ep == 0 else None
        obs, infos = env.reset(seed=seed)
        episode = {
            "reset_seed": seed,
            "reset": {"state": world_state(world), "scenario": hidden_state(scn, world),
                      "obs": api_obs(env, world, obs)},
            "steps": [],
        }
        lm_state = [(e.state.p_pos.copy(), e.state.p_vel.copy()) for e in world.landmarks]
        for t in range(case["steps"]):
            actions, rec = {}, []
            alive_before = [bool(getattr(lm, "alive", True)) for lm in world.landmarks]
            for a in world.agents:
                act, r = make_action(case["policy"], case["mode"], a, world,
                                     env.action_space(a.name), rng, env)
                actions[a.name] = act
                rec.append(r)
            obs, rew, term, trunc, infos = env.step(actions)
            names = [a.name for a in world.agents]
            o = api_obs(env, world, obs)  # always checked
            ended = any(term.values()) or any(trunc.values())
            keep = (t + 1) % obs_every == 0 or t + 1 == case["steps"] or ended
            record = {
                "t": t + 1,
                "actions": rec,
                "obs": o if keep else None,
                "rewards": [float(rew[k]) for k in names],
                "terminations": [bool(term[k]) for k in names],
                "truncations": [bool(trunc[k]) for k in names],
                "state": world_state(world, agents_only=not moving),
            }
            if moving:
                record["scenario"] = hidden_state(scn, world)
            else:
                # landmarks never move in these scenarios: per-step state lists agents only
                for e, (p0, v0) in zip(world.landmarks, lm_state):
                    assert np.array_equal(e.state.p_pos, p0) and np.array_equal(e.state.p_vel, v0)
            episode["steps"].append(record)
            # coverage bookkeeping
            ents = world.entities
            hit = set()
            for i in range(len(ents)):
                for j in range(i + 1, len(ents)):
                    ei, ej = ent_static[i], ent_static[j]
                    dist = math.dist(ents[i].state.p_pos, ents[j].state.p_pos)
                    if dist >= ei["size"] + ej["size"]:
                        continue
                    if ei["collide"] and ej["collide"]:
                        hit.add("contact_agent_agent" if ej["kind"] == "agent" else "contact_agent_landmark")
                    if ei["kind"] == ej["kind"] == "agent" and ei.get("adversary") != ej.get("adversary") \
                            and scn in ("simple_tag", "simple_world_comm"):
                        hit.add("prey_caught")
                    if ei["kind"] == "agent" and ej.get("role") == "food" and not ei.get("adversary"):
                        hit.add("food_touch")
                    if ei["kind"] == "agent" and ej.get("role") == "forest":
                        hit.add("in_forest")
            for i, a in enumerate(world.agents):
                if any(abs(x) > 0.9 for x in a.state.p_pos):
                    hit.add("any_coord_beyond_0.9")
                    if scn in ("simple_tag", "simple_world_comm") and not a.adversary:
                        hit.add("boundary_penalty")
            scen = env.unwrapped.scenario
            if scn == "collect_treasure":
                if scen._cached_global_collecting:
                    hit.add("treasure_pickup")
                if scen._cached_global_deposit:
                    hit.add("treasure_delivery")
                if any(not a and lm.alive for a, lm in zip(alive_before, world.landmarks)):
                    hit.add("treasure_respawn")
            if scn in ("simple_formation", "simple_line"):
                if np.any(scen._delta_dists < scen.DIST_THRESHOLD):
                    hit.add("agent_on_target")
                if any(term.values()):
                    hit.add("terminated")
            for k in hit:
                cov[k] += 1
            if ended:
                assert t + 1 == case["steps"] or any(term.values()), "ended early"
                break
        out["episodes"].append(episode)
    out["coverage"] = cov
    env.close()
    return out


# --------------------------------------------------------------------------
# RNG reference stream (numpy SeedSequence -> PCG64 -> Generator)
# --------------------------------------------------------------------------


def rng_fixture(seeds):
    res = {"format": "mpe-rng-fixture/1", "numpy": np.__version__, "seeds": []}
    for s in sorted(set(list(seeds) + [0, 1, 42, 2**32 + 5])):
        ss = np.random.SeedSequence(s)
        pcg = np.random.PCG64(ss)
        st = pcg.state["state"]
        words64 = np.random.SeedSequence(s).generate_state(4, np.uint64)
        raw = np.random.PCG64(np.random.SeedSequence(s))
        u64 = [hex(int(x)) for x in raw.random_raw(8)]
        g = np.random.Generator(np.random.PCG64(np.random.SeedSequence(s)))
        doubles = [float(x) for x in g.random(4)]
        # a mixed sequence like the scenario resets use
        g = np.random.Generator(np.random.PCG64(np.random.SeedSequence(s)))
        seq = []
        for call, args in [("integers", 3), ("integers", 2), ("uniform", (-1.0, 1.0, 2)),
                           ("integers", 3), ("uniform", (-0.9, 0.9, 2)), ("integers", 2),
                           ("integers", 5), ("uniform", (-1.0, 1.0, 2))]:
            if call == "integers":
                seq.append({"call": "integers", "n": args, "value": int(g.integers(args))})
            else:
                lo, hi, k = args
                seq.append({"call": "uniform", "low": lo, "high": hi, "size": k,
                            "value": [float(x) for x in g.uniform(lo, hi, k)]})
        res["seeds"].append({
            "seed": s,
            "seedseq_pool_u32": [int(x) for x in ss.pool],
            "generate_state_u64": [hex(int(x)) for x in words64],
            "pcg64_state_after_seeding": {"state": hex(st["state"]), "inc": hex(st["inc"])},
            "next_uint64": u64,
            "next_double": doubles,
            "mixed_sequence": seq,
        })
    return res


README = """\
# MPE conformance fixtures

Generated by `tools/gen_mpe_fixtures.py` from the Python reference `mpe2`;
versions are in each file's `versions`. Behaviour is described in
`docs/environment.md`; `docs/fixtures.md` says how to regenerate this set.
One JSON file per case; `index.json` lists the cases with coverage counts;
`rng_numpy_pcg64.json` checks a numpy-compatible RNG.

Case file (`format: "mpe-fixture/1"`), top level:
- `scenario`, `env_module`, `kwargs` (all constructor arguments, explicit),
  `action_mode` (`continuous` | `discrete`), `policy` (how the generator chose
  actions: `uniform`, `converge`, `chase_out`; not needed for replay),
  `obs_every` (step observations kept every K steps, else null).
- `world`: dim_p, dim_c, dim_color, dt, damping, contact_force, contact_margin.
- `agents`: names in world/API order; every per-agent list below uses it.
- `entities`: static properties in world order (agents, then landmarks):
  name, kind, size, mass, movable, collide, accel, max_speed; agents also
  silent, u_noise, c_noise, u_range and adversary/leader/speaker/collector
  flags; simple_world_comm landmarks carry `role` obstacle | food | forest.
- `action_spaces` per agent (`box` with shape, or `discrete` with n), `obs_dims`.
- `episodes`: list of {`reset_seed`, `reset`, `steps`}. `reset_seed` null
  means reset() without a seed (the RNG stream continues).
  - `reset.state`: `p_pos`, `p_vel` ([x, y] per entity, entities order) and
    `c` (comm vector per agent).
  - `reset.scenario`: hidden state drawn at reset: `colors` (per entity) and,
    where the scenario has them, `goal_landmark`, `key_landmark`, `goal_a`,
    `goal_b` (indices into agents / landmarks); collect_treasure: `holding`
    (per collector: a treasure type or null), `treasure_alive`,
    `treasure_types` (per treasure).
  - `reset.obs` and `steps[i].obs`: per agent, float32 observation (the API
    output); null on steps not kept (see `obs_every`).
  - `steps[i]`: `t` (1-based step in the episode), `actions` (per agent: float
    list for continuous, int for discrete), `obs`, `rewards`, `terminations`,
    `truncations` (per agent), `state` (`p_pos`, `p_vel` per agent only,
    since landmarks never move; `c` per agent). collect_treasure, whose
    treasures are picked up and respawn, records `p_pos`, `p_vel` of every
    entity and the step's `scenario` (as `reset.scenario`). An episode ended
    by `terminate_on_success` has fewer steps than `max_cycles`.
- `coverage`: number of steps with agent-agent contact, agent-landmark
  contact, prey caught, boundary penalty, any coordinate beyond 0.9, food
  touched, agent in a forest; collect_treasure adds treasure pickups,
  deliveries and respawns, simple_formation and simple_line an agent within
  0.05 of its target and termination.

Number encoding: float64 values (state, rewards, actions) use shortest
round-trip decimal form and parse back bit-identical. Observations use the
shortest float32 form: parse as f32 (or as f64, then cast to f32). Continuous
actions lie on the grid k/1024 and were fed to the env as float64.
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--only", action="append", default=[])
    ap.add_argument("--skip", action="append", default=[])
    ap.add_argument("--obs-every", type=int, default=1,
                    help="record step observations only every K steps (and at the last step)")
    ap.add_argument("--lean", action="store_true",
                    help="one continuous-action seed per scenario instead of two")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    assert seeds, "need at least one seed"
    os.makedirs(args.out, exist_ok=True)
    plan = build_plan(seeds, args.steps, lean=args.lean)
    if args.only:
        plan = [c for c in plan if any(o in c["case_id"] for o in args.only)]
    plan = [c for c in plan if not any(o in c["case_id"] for o in args.skip)]
    index = []
    total = 0
    for case in plan:
        if case["success_at_limit"]:
            # Find the step at which terminate_on_success ends the episode, then
            # record the case again with max_cycles set to it: mpe2 1.2 reports a
            # success on the last cycle as termination, not truncation.
            probe = run_case(case, obs_every=args.obs_every)
            steps = probe["episodes"][0]["steps"]
            assert steps[-1]["terminations"][0], f"{case['case_id']}: no success in {case['steps']} steps"
            case = dict(case, steps=len(steps))
        data = run_case(case, obs_every=args.obs_every)
        text = dumps(data)
        path = os.path.join(args.out, case["case_id"] + ".json")
        with open(path, "w") as f:
            f.write(text + "\n")
        total += len(text) + 1
        index.append({"case_id": case["case_id"], "file": case["case_id"] + ".json",
                      "scenario": data["scenario"], "kwargs": data["kwargs"],
                      "action_mode": data["action_mode"], "policy": data["policy"],
                      "episodes": len(data["episodes"]),
                      "steps_per_episode": case["steps"], "coverage": data["coverage"]})
        print(f"{case['case_id']:60s} {len(text)/1024:8.1f} KiB  {data['coverage']}", file=sys.stderr)
    rng = json.dumps(rng_fixture(seeds), indent=1)
    with open(os.path.join(args.out, "rng_numpy_pcg64.json"), "w") as f:
        f.write(rng + "\n")
    header = {"format": FORMAT, "seeds": seeds, "steps": args.steps, "lean": args.lean,
              "obs_every": args.obs_every}
    index_path = os.path.join(args.out, "index.json")
    if args.only and os.path.exists(index_path):
        # Keep the cases of the existing index (and its plan), replacing the
        # ones recorded again; new cases come last.
        with open(index_path) as f:
            old = json.load(f)
        fresh = {c["case_id"]: c for c in index}
        merged = [fresh.pop(c["case_id"], c) for c in old["cases"]]
        index = merged + list(fresh.values())
        header = {k: v for k, v in old.items() if k != "cases"}
    with open(index_path, "w") as f:
        json.dump(dict(header, cases=index), f, indent=1)
        f.write("\n")
    with open(os.path.join(args.out, "README.md"), "w") as f:
        f.write(README)
    print(f"{len(plan)} cases, {total/1024/1024:.2f} MiB", file=sys.stderr)


if __name__ == "__main__":
    main()
