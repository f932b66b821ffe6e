"""pcmarl.Trainer: training the Rust learner from Python on PettingZoo environments.

The round trip through mpe2's own simple_spread is the test of the drop-in and the Trainer at
once: stepped from Python, stepped in Rust through ``pcmarl.mpe``, and ``pcmarl train`` give the
same networks, optimiser states and replay buffer bit for bit (its rewards involve no ``exp``).
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo import ParallelEnv

import pcmarl
from mpe2 import simple_spread_v3 as mpe2_spread  # noqa: E402
from pcmarl.mpe import simple_spread_v3 as our_spread

ROOT = Path(__file__).resolve().parents[2]

# Small and fast: learning starts after batch · 25 = 1,600 steps (64 episodes).
SMALL = dict(episodes=100, batch=64, buffer=2000, checkpoint_every=20, threads=1, seed=3)
SPREAD_ARGS = dict(N=3, local_ratio=0.5, max_cycles=25, continuous_actions=True)


def pcmarl_bin() -> str:
    explicit = os.environ.get("PCMARL_BIN")
    if explicit:
        return explicit
    for profile in ("debug", "release"):
        p = ROOT / "target" / profile / "pcmarl"
        if p.is_file():
            return str(p)
    raise AssertionError("no pcmarl binary: build it with `cargo build -p pcmarl` or set PCMARL_BIN")


def tensors(path: Path) -> tuple[dict[str, bytes], dict]:
    """The tensors of a safetensors file by name, and its metadata."""
    data = path.read_bytes()
    n = struct.unpack("<Q", data[:8])[0]
    header = json.loads(data[8 : 8 + n])
    meta = json.loads(header.pop("__metadata__")["pcmarl"])
    body = data[8 + n :]
    return {k: body[v["data_offsets"][0] : v["data_offsets"][1]] for k, v in header.items()}, meta


def returns_columns(path: Path) -> list[str]:
    """The rows of episodes.csv without the columns after the returns."""
    lines = path.read_text().splitlines()
    width = sum(1 for c in lines[0].split(",") if c == "episode" or c.startswith("return_"))
    return [",".join(line.split(",")[:width]) for line in lines]


def test_mpe2_round_trip_is_bit_identical(tmp_path: Path) -> None:
    foreign = pcmarl.Trainer(mpe2_spread.parallel_env(**SPREAD_ARGS), "maddpg-3pc", **SMALL)
    assert not foreign.stepped_in_rust
    foreign.train(out=tmp_path / "mpe2", progress=False)
    ours = pcmarl.Trainer(our_spread.parallel_env(**SPREAD_ARGS), "maddpg-3pc", **SMALL)
    assert ours.stepped_in_rust
    ours.train(out=tmp_path / "ours", progress=False)
    # pcmarl train with the config the Trainer recorded.
    config = tmp_path / "cli.toml"
    config.write_text(ours.config_toml)
    subprocess.run(
        [pcmarl_bin(), "train", "--config", str(config), "--out", str(tmp_path / "cli")],
        check=True, capture_output=True,
    )
    cli = tmp_path / "cli"
    # The Trainer on pcmarl.mpe is pcmarl train: the same files byte for byte.
    for name in ("episodes.csv", "checkpoint.safetensors", "config.toml"):
        assert (cli / name).read_bytes() == (tmp_path / "ours" / name).read_bytes(), name
    # mpe2 stepped from Python: the same returns, networks, optimisers and replay buffer.
    assert returns_columns(tmp_path / "mpe2" / "episodes.csv") == returns_columns(cli / "episodes.csv")
    (a, meta_a), (b, meta_b) = tensors(tmp_path / "mpe2" / "checkpoint.safetensors"), tensors(cli / "checkpoint.safetensors")
    assert set(a) == set(b) and len(a) > 100
    assert [k for k in a if k != "digest.blake3" and a[k] != b[k]] == []
    for key in ("learner_rng", "critic_updates", "adam_steps", "global_step", "replay_pos"):
        assert meta_a[key] == meta_b[key], key
    assert meta_a["external"]["state"] is not None and "env" not in meta_a
    # Update rounds ran: the networks moved.
    assert meta_a["critic_updates"][0] > 0


def test_resume_after_a_stop_ends_with_the_files_of_a_run_never_stopped(tmp_path: Path) -> None:
    keys = dict(SMALL, episodes=90)
    pcmarl.Trainer(mpe2_spread.parallel_env(**SPREAD_ARGS), **keys).train(out=tmp_path / "whole", progress=False)
    seen: list[int] = []

    def stop_at_50(info: dict) -> bool:
        seen.append(info["episode"])
        return info["episode"] < 49

    first = pcmarl.Trainer(mpe2_spread.parallel_env(**SPREAD_ARGS), **keys).train(
        out=tmp_path / "cut", progress=False, callback=stop_at_50
    )
    assert (first.status, first.episodes) == ("interrupted", 50)
    assert seen == list(range(50))
    # A fresh environment object: its random state comes from the checkpoint.
    # On two threads (it started on one): the thread count changes no result.
    done = pcmarl.Trainer.resume(
        tmp_path / "cut", mpe2_spread.parallel_env(**SPREAD_ARGS), progress=False, threads=2
    )
    assert done.status == "finished" and done.summary["episodes"] == 90
    for name in ("episodes.csv", "checkpoint.safetensors", "config.toml"):
        assert (tmp_path / "cut" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name


def test_discrete_actions_reach_the_environment_as_indices(tmp_path: Path) -> None:
    env = mpe2_spread.parallel_env(N=2, max_cycles=25)  # Discrete(5) actions
    trainer = pcmarl.Trainer(env, "maddpg", **dict(SMALL, episodes=70))
    trainer.train(out=tmp_path / "run", progress=False)
    policy = trainer.policy
    obs, _ = env.reset(seed=1)
    actions = policy.act(obs)
    assert set(actions) == set(env.agents)
    assert all(isinstance(a, int) and 0 <= a < 5 for a in actions.values())
    assert policy.act(obs) == actions  # deterministic: the mode
    env.step(actions)
    loaded = pcmarl.load_policy(tmp_path / "run")
    assert loaded.act(obs) == actions and loaded.episodes_trained == 70

    # Sampled actions: Gumbel-max draws from softmax(logits), so each index comes up about as
    # often as its probability; a seed fixes the draws.
    sampled = [pcmarl.load_policy(tmp_path / "run", seed=s) for s in (5, 5, 6)]
    draws = [[p.act(obs, deterministic=False) for _ in range(4000)] for p in sampled]
    assert draws[0] == draws[1] and draws[0] != draws[2]
    buffer = np.concatenate([np.asarray(obs[a], dtype=np.float32) for a in loaded.agents])
    probabilities = loaded._native.act(buffer, True)
    for k, agent in enumerate(loaded.agents):
        counts = np.bincount([d[agent] for d in draws[0]], minlength=5) / 4000
        p = probabilities[5 * k : 5 * k + 5]
        assert np.isclose(p.sum(), 1.0, atol=1e-5) and np.abs(counts - p).max() < 0.03, (counts, p)
    with pytest.raises(ValueError, match="seed must be an integer"):
        pcmarl.load_policy(tmp_path / "run", seed=-1)


class Reach(ParallelEnv):
    """Agents on a line, each walking to its own target with Discrete(3) actions (stay, left,
    right); the episode terminates once every agent is within 0.1 of its target."""

    metadata = {"name": "reach_v0"}

    def __init__(self, n: int = 2, leave_at: int | None = None, nan_at: int | None = None) -> None:
        self.possible_agents = [f"walker_{i}" for i in range(n)]
        self.agents = self.possible_agents[:]
        self.leave_at, self.nan_at = leave_at, nan_at
        self.np_random = np.random.default_rng(0)

    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-2.0, 2.0, (2,), np.float32)

    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(3)

    def _obs(self) -> dict:
        return {a: np.array([self.x[i] - self.t[i], self.t[i]], np.float32) for i, a in enumerate(self.agents)}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        n = len(self.possible_agents)
        self.agents = self.possible_agents[:]
        self.x = self.np_random.uniform(-1, 1, n)
        self.t = self.np_random.uniform(-1, 1, n)
        self.steps = 0
        obs = self._obs()
        if self.nan_at == 0:
            obs[self.agents[0]][0] = np.nan
        return obs, {a: {} for a in self.agents}

    def step(self, actions: dict):
        self.steps += 1
        for i, a in enumerate(self.agents):
            move = {0: 0.0, 1: -0.2, 2: 0.2}[int(actions[a])]
            self.x[i] = np.clip(self.x[i] + move, -1, 1)
        dist = np.abs(self.x - self.t)
        done = bool(np.all(dist < 0.1))
        obs = self._obs()
        rewards = {a: -float(dist[i]) for i, a in enumerate(self.agents)}
        terminations = {a: done for a in self.agents}
        truncations = {a: False for a in self.agents}
        if self.leave_at is not None and self.steps == self.leave_at:
            terminations[self.agents[-1]] = True
        return obs, rewards, terminations, truncations, {a: {} for a in self.agents}


def test_an_environment_with_terminations_learns(tmp_path: Path) -> None:
    keys = dict(batch=128, hidden=[32, 32], update_every=4, buffer=50_000, seed=7, threads=1, checkpoint_every=1000)
    rows: list[dict] = []
    trainer = pcmarl.Trainer(Reach(), "maddpg-3pc", **keys)
    trainer.train(episodes=400, out=tmp_path / "reach", progress=False, callback=rows.append)
    returns = [r["return"] for r in rows]
    lengths = [r["steps"] for r in rows]
    first, last = np.mean(returns[:50]), np.mean(returns[-50:])
    # Measured on seed 7: first 50 episodes ≈ −34 (random walks rarely reach both targets;
    # 24 steps on average), last 50 ≈ −3.8 in 6.5 steps.
    assert first < -20 and last > -8, (first, last)
    assert np.mean(lengths[-50:]) < 12 and any(r["terminated"] for r in rows[-50:])
    log = (tmp_path / "reach" / "episodes.csv").read_text().splitlines()
    assert log[0].endswith(",steps") and int(log[-1].split(",")[-1]) == lengths[-1]


def test_teams_take_their_algorithms_by_name_prefix(tmp_path: Path) -> None:
    from mpe2 import simple_tag_v3

    env = simple_tag_v3.parallel_env(num_good=1, num_adversaries=2, num_obstacles=1, max_cycles=25, continuous_actions=True)
    trainer = pcmarl.Trainer(env, "maddpg-3pc", good="ddpg", **dict(SMALL, episodes=3))
    trainer.train(out=tmp_path / "tag", progress=False)
    header = (tmp_path / "tag" / "episodes.csv").read_text().splitlines()[0]
    assert "return_adversaries" in header and "return_good" in header
    _, meta = tensors(tmp_path / "tag" / "checkpoint.safetensors")
    assert meta["adversary"] == [True, True, False]
    # The prey (DDPG) has one critic, the predators three.
    names, _ = tensors(tmp_path / "tag" / "checkpoint.safetensors")
    assert "learner.agent0.critic2.l0.w" in names and "learner.agent2.critic0.l0.w" in names
    assert "learner.agent2.critic1.l0.w" not in names


def test_keys_are_checked_by_the_config_validator(tmp_path: Path) -> None:
    env = mpe2_spread.parallel_env(**SPREAD_ARGS)
    with pytest.raises(TypeError, match="unknown field `lrr`"):
        pcmarl.Trainer(env, lrr=0.1)
    with pytest.raises(ValueError, match="lr"):
        pcmarl.Trainer(env, lr=-1.0)
    with pytest.raises(ValueError, match="critics"):
        pcmarl.Trainer(env, "maddpg-pc", critics=0)
    with pytest.raises(TypeError, match="scenario"):
        pcmarl.Trainer(env, scenario="simple_tag")
    with pytest.raises(ValueError, match="eval_every"):
        pcmarl.Trainer(env, eval_every=10)
    assert not any(tmp_path.iterdir())
    with pytest.raises(ValueError, match="threads"):
        pcmarl.Trainer(env, threads=2000).train(out=tmp_path / "run", progress=False)
    with pytest.raises(ValueError, match=r"`threads` must be a whole number"):
        pcmarl.Trainer.resume(tmp_path / "run", env, progress=False, threads=-1)
    assert not (tmp_path / "run").exists()


class DictObs(Reach):
    def observation_space(self, agent: str) -> spaces.Dict:
        return spaces.Dict({"x": spaces.Box(-1, 1, (1,))})


def test_bad_environments_get_clear_errors_and_leave_nothing(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="walker_0.*Dict.*flatten"):
        pcmarl.Trainer(DictObs())
    out = tmp_path / "nan"
    with pytest.raises(ValueError, match="walker_0 holds NaN"):
        pcmarl.Trainer(Reach(nan_at=0), **SMALL).train(out=out, progress=False)
    assert not out.exists(), "a failed start writes nothing"
    with pytest.raises(ValueError, match="walker_1 only: agents that leave mid-episode"):
        pcmarl.Trainer(Reach(leave_at=3), **SMALL).train(out=tmp_path / "leave", progress=False)
    # The exception of a callback is raised as it was.
    class Boom(Exception):
        pass

    def boom(info: dict) -> None:
        raise Boom("from the callback")

    with pytest.raises(Boom):
        pcmarl.Trainer(Reach(), **SMALL).train(out=tmp_path / "boom", progress=False, callback=boom)
    # A directory that holds a run is not trained over.
    with pytest.raises(RuntimeError, match="already holds a run"):
        pcmarl.Trainer(Reach(), **SMALL).train(out=tmp_path / "boom", progress=False)


class ReachBox(Reach):
    """Reach with continuous moves: a Box(−2, 2) action, the agent moving by 0.1·a."""

    metadata = {"name": "reach_box_v0"}

    def action_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-2.0, 2.0, (1,), np.float32)

    def step(self, actions: dict):
        for a in self.agents:
            assert actions[a].shape == (1,) and np.all(np.abs(actions[a]) <= 2.0), actions[a]
        self.steps += 1
        for i, a in enumerate(self.agents):
            self.x[i] = np.clip(self.x[i] + 0.1 * float(actions[a][0]), -1, 1)
        dist = np.abs(self.x - self.t)
        done = bool(np.all(dist < 0.1))
        rewards = {a: -float(dist[i]) for i, a in enumerate(self.agents)}
        return (self._obs(), rewards, {a: done for a in self.agents},
                {a: False for a in self.agents}, {a: {} for a in self.agents})


def test_a_box_action_environment_learns_with_the_tanh_actor(tmp_path: Path) -> None:
    keys = dict(batch=128, hidden=[32, 32], update_every=4, buffer=50_000, seed=7, threads=1, checkpoint_every=1000)
    rows: list[dict] = []
    trainer = pcmarl.Trainer(ReachBox(), "maddpg-3pc", **keys)
    trainer.train(episodes=300, out=tmp_path / "box", progress=False, callback=rows.append)
    returns = [r["return"] for r in rows]
    first, last = np.mean(returns[:50]), np.mean(returns[-50:])
    # Measured on seed 7: first 50 episodes ≈ −39 (25 steps on average), last 50 ≈ −3.3 in
    # 5.3 steps.
    assert first < -20 and last > -8, (first, last)
    _, meta = tensors(tmp_path / "box" / "checkpoint.safetensors")
    assert [s["action"] for s in json.loads(meta["external"]["spaces"])] == ["box", "box"]
    policy = trainer.policy
    env = ReachBox()
    obs, _ = env.reset(seed=11)
    actions = policy.act(obs)
    assert all(a.dtype == np.float32 and a.shape == (1,) and abs(a[0]) <= 2.0 for a in actions.values())
    env.step(actions)


def test_ctrl_c_checkpoints_raises_keyboard_interrupt_and_resumes_exactly(tmp_path: Path) -> None:
    import signal

    keys = dict(SMALL, episodes=80)
    pcmarl.Trainer(Reach(), **keys).train(out=tmp_path / "whole", progress=False)

    def interrupt_at_30(info: dict) -> None:
        if info["episode"] == 30:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(KeyboardInterrupt, match="after 32 episodes|after 31 episodes"):
        pcmarl.Trainer(Reach(), **keys).train(out=tmp_path / "cut", progress=False, callback=interrupt_at_30)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler, "the handler is restored"
    _, meta = tensors(tmp_path / "cut" / "checkpoint.safetensors")
    assert meta["episodes_done"] in (31, 32)
    pcmarl.Trainer.resume(tmp_path / "cut", Reach(), progress=False)
    for name in ("episodes.csv", "checkpoint.safetensors"):
        assert (tmp_path / "cut" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name


def test_the_callback_sees_the_critic_diagnostics(tmp_path: Path) -> None:
    rows: list[dict] = []
    pcmarl.Trainer(Reach(), "maddpg-3pc", diagnostics=True, diagnostics_every=20, **dict(SMALL, episodes=100)).train(
        out=tmp_path / "d", progress=False, callback=rows.append
    )
    assert "diagnostics" not in rows[0], "no update yet"
    d = rows[-1]["diagnostics"]
    assert set(d) == {"walker_0", "walker_1"}
    w = d["walker_0"]
    assert len(w["critic_losses"]) == 3 and len(w["q_means"]) == 3 and w["update"] > 0
    assert w["disagreement"] > 0 and np.isclose(w["q_mean"], np.mean(w["q_means"]))
    # The same values as the run's rounds.csv, row by row (its `episode`: the one just played).
    lines = (tmp_path / "d" / "rounds.csv").read_text().splitlines()
    header = lines[0].split(",")
    csv_rows = [dict(zip(header, line.split(","))) for line in lines[1:]]
    ours = [r for r in csv_rows if r["agent"] == "walker_0"]
    assert len(ours) >= 2
    for row in ours:
        seen = rows[int(row["episode"])]["diagnostics"]["walker_0"]
        assert int(row["update"]) == seen["update"]
        assert float(row["disagreement"]) == seen["disagreement"]
        assert float(row["critic1_loss"]) == seen["critic_losses"][1]
