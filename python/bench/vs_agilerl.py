"""pcmarl.Trainer beside AgileRL's MADDPG on mpe2's own simple_spread, in one run (a benchmark).

    python python/bench/vs_agilerl.py --agilerl-python VENV/bin/python [--episodes 2000] [--repeats 2]

AgileRL brings torch, jax and dozens of packages, so it lives in an environment of its own
(`python -m venv VENV && VENV/bin/pip install agilerl`); this script runs in one that has
pcmarl and starts AgileRL's part with `--agilerl-python`, alternating the two `--repeats`
times so that the shared machine's drift falls on both alike.

Both train MADDPG on `mpe2.simple_spread_v3.parallel_env(N=3, max_cycles=25,
continuous_actions=True)` — the same environment, stepped in Python (AgileRL pins mpe2 1.2,
whose `simple_spread_v4` is the same environment bit for bit) — with the paper's
hyper-parameters: learning rates 0.01 (actor and critic), γ 0.95, τ 0.01, batch 1024, an update
every 100 environment steps, learning from the 25,600th transition (pcmarl's `batch ·
episode_len`; AgileRL's `learning_delay`), one environment, one thread (`threads=1`;
`torch.set_num_threads(1)`). AgileRL's loop is its documented one (tutorials/pettingzoo:
`make_multi_agent_vect_envs`, `get_action`, `MultiAgentTransition`, `ReplayBuffer`, `learn`);
its networks are an encoder of one 64-unit layer to a 64-unit latent and a head of one 64-unit
layer (pcmarl: two hidden layers of 64). The algorithms differ in their exploration (pcmarl:
Gumbel-softmax actions on the particle environment's simplex; AgileRL: its Box actor with
Gaussian noise), not in the work per step or per update.

Prints each run's wall time and episodes per second, then the ratio of the medians.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ENV_ARGS = dict(N=3, max_cycles=25, continuous_actions=True)
EPISODE_LEN = 25
BATCH = 1024
UPDATE_EVERY = 100


def run_pcmarl(episodes: int, out: Path) -> dict:
    import pcmarl
    from mpe2 import simple_spread_v3

    keys = dict(lr=0.01, gamma=0.95, tau=0.01, batch=BATCH, update_every=UPDATE_EVERY, hidden=[64, 64])
    t = time.perf_counter()
    trainer = pcmarl.Trainer(simple_spread_v3.parallel_env(**ENV_ARGS), "maddpg", episodes=episodes, threads=1, seed=1, **keys)
    trainer.train(out=out, progress=False)
    wall = time.perf_counter() - t
    summary = json.loads((out / "summary.json").read_text())
    return dict(wall_s=wall, episodes=episodes, update_rounds=summary["update_rounds"], env_s=summary["timing"]["env_s"])


def run_agilerl(episodes: int) -> dict:
    import numpy as np
    import torch
    from agilerl.algorithms.maddpg import MADDPG
    from agilerl.components.data import MultiAgentTransition
    from agilerl.components.replay_buffer import ReplayBuffer
    from agilerl.utils.utils import make_multi_agent_vect_envs

    try:
        from mpe2 import simple_spread_v3
    except ImportError:  # mpe2 1.2 (agilerl's own pin) renamed it; the same environment
        from mpe2 import simple_spread_v4 as simple_spread_v3

    torch.set_num_threads(1)
    torch.manual_seed(1)
    t = time.perf_counter()
    env = make_multi_agent_vect_envs(env=lambda: simple_spread_v3.parallel_env(**ENV_ARGS), num_envs=1)
    agent = MADDPG(
        observation_spaces=[env.single_observation_space(a) for a in env.agents],
        action_spaces=[env.single_action_space(a) for a in env.agents],
        agent_ids=list(env.agents),
        net_config={"latent_dim": 64, "encoder_config": {"hidden_size": [64]}, "head_config": {"hidden_size": [64]}},
        batch_size=BATCH,
        lr_actor=0.01,
        lr_critic=0.01,
        learn_step=UPDATE_EVERY,
        gamma=0.95,
        tau=0.01,
        device="cpu",
    )
    agent.set_training_mode(True)
    memory = ReplayBuffer(1_000_000, device="cpu")
    obs, info = env.reset(seed=1)
    learns = 0
    steps = episodes * EPISODE_LEN
    for step in range(steps):
        action, raw_action = agent.get_action(obs=obs, infos=info)
        next_obs, reward, termination, truncation, info = env.step(action)
        transition = MultiAgentTransition(obs=obs, action=raw_action, reward=reward, next_obs=next_obs, done=termination)
        transition = transition.to_tensordict()
        transition.batch_size = [1]
        memory.add(transition)
        if step % UPDATE_EVERY == 0 and memory.counter > BATCH * EPISODE_LEN:
            agent.learn(memory.sample(BATCH))
            learns += 1
        obs = next_obs
        ended = [bool(np.any(d) or np.any(u)) for d, u in zip(termination.values(), truncation.values())]
        if any(ended):
            agent.reset_action_noise([0])
    env.close()
    return dict(wall_s=time.perf_counter() - t, episodes=episodes, update_rounds=learns)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--agilerl-python", help="the interpreter of an environment with agilerl and mpe2")
    ap.add_argument("--run", choices=["agilerl"], help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.run == "agilerl":
        print(json.dumps(run_agilerl(a.episodes)))
        return
    if not a.agilerl_python:
        ap.error("--agilerl-python is required (an environment with agilerl installed)")
    results: dict[str, list[dict]] = {"pcmarl": [], "agilerl": []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(a.repeats):
            results["pcmarl"].append(run_pcmarl(a.episodes, Path(tmp) / f"run{k}"))
            done = subprocess.run(
                [a.agilerl_python, __file__, "--run", "agilerl", "--episodes", str(a.episodes)],
                capture_output=True, text=True, check=True,
            )
            results["agilerl"].append(json.loads(done.stdout.strip().splitlines()[-1]))
    print(f"MADDPG on mpe2 simple_spread_v3 (N=3, continuous actions), {a.episodes} episodes, one thread, {a.repeats} alternations")
    print(f"{'trainer':8} {'wall s':>8} {'ep/s':>8} {'updates':>8}")
    for name, rows in results.items():
        for r in rows:
            print(f"{name:8} {r['wall_s']:8.2f} {r['episodes'] / r['wall_s']:8.1f} {r['update_rounds']:8d}")
    ours = statistics.median(r["wall_s"] for r in results["pcmarl"])
    theirs = statistics.median(r["wall_s"] for r in results["agilerl"])
    print(f"AgileRL / pcmarl wall time (medians): {theirs / ours:.2f}")


if __name__ == "__main__":
    main()
