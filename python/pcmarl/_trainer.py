"""Training from Python: :class:`Trainer` and :func:`load_policy` (see ``docs/python-training.md``).

The learner and the run directory are the command line's (``pcmarl train``): the same config
keys, validated by the same code with the same messages, the same files, the same guarantees
(one writer, atomic files, verified checkpoints, exact resume, signals). The environment is any
PettingZoo ``ParallelEnv`` with a fixed set of agents; a ``pcmarl.mpe`` environment with
continuous actions is recognised and stepped in Rust with no Python per step.
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
from gymnasium import spaces

from pcmarl import _native

# Packages whose Box actions are the particle environments' soft actions (a point of the
# simplex given to the world as forces), trained with the Gumbel-softmax actor as the papers do.
_PARTICLE_PACKAGES = ("mpe2", "pettingzoo.mpe", "pcmarl.mpe")


@dataclass(frozen=True)
class TrainResult:
    """How a :meth:`Trainer.train` call ended.

    ``status`` is ``"finished"``, ``"already_finished"`` or ``"interrupted"`` (a signal, or a
    callback that returned ``False``: the run checkpointed and :meth:`Trainer.resume` continues
    it); ``summary`` is the run's ``summary.json`` as a dict once it finished.
    """

    status: str
    episodes: int
    out: str
    summary: dict | None = None
    signal: int | None = None


def _particle_kind(env: Any) -> bool:
    module = type(getattr(env, "unwrapped", env)).__module__
    return any(module == p or module.startswith(p + ".") for p in _PARTICLE_PACKAGES)


def _describe(env: Any) -> str:
    base = getattr(env, "unwrapped", env)
    cls = type(base)
    name = getattr(base, "metadata", {}).get("name")
    text = f"{cls.__module__}.{cls.__qualname__}"
    return f"{text} ({name})" if name and name != cls.__qualname__ else text


def _agent_specs(env: Any) -> tuple[list[tuple], str]:
    """Each agent's (name, observation size, action kind, action size, low, high) and the
    spaces as JSON, or the error of a space the Trainer does not support."""
    agents = list(getattr(env, "possible_agents", None) or [])
    if not agents:
        raise TypeError(
            f"{_describe(env)} has no possible_agents: the Trainer takes a PettingZoo "
            "ParallelEnv (use pettingzoo.utils.conversions.aec_to_parallel for an AEC one)"
        )
    if not (hasattr(env, "step") and hasattr(env, "reset")):
        raise TypeError(f"{_describe(env)} is not a PettingZoo ParallelEnv (no step/reset)")
    particle = _particle_kind(env)
    specs, described = [], []
    for agent in agents:
        if not isinstance(agent, str):
            raise TypeError(f"agent {agent!r} is not named by a str; the Trainer needs str names")
        obs = env.observation_space(agent)
        if not isinstance(obs, spaces.Box):
            raise TypeError(
                f"the observation space of {agent} is {type(obs).__name__}: the Trainer takes "
                "Box observations (flattened); flatten a Dict/Tuple space first, e.g. with "
                "gymnasium.spaces.flatten_space and a wrapper that applies gymnasium.spaces.flatten"
            )
        obs_dim = math.prod(int(d) for d in obs.shape)  # exact: no int64 wrap for huge shapes
        if obs_dim < 1:
            raise ValueError(f"the observation space of {agent} is empty (shape {obs.shape})")
        act = env.action_space(agent)
        if isinstance(act, spaces.Discrete):
            n = int(act.n)
            if n < 1:
                raise ValueError(f"the action space of {agent} is Discrete({n}): it has no action")
            start = int(getattr(act, "start", 0))
            specs.append((agent, obs_dim, "discrete", n, [float(start)], [float(start + n - 1)]))
            described.append({"agent": agent, "obs": list(obs.shape), "action": "discrete", "n": n, "start": start})
        elif isinstance(act, spaces.Box):
            if len(act.shape) != 1:
                raise TypeError(
                    f"the action space of {agent} has shape {act.shape}: the Trainer takes "
                    "1-dimensional Box actions"
                )
            low = np.asarray(act.low, dtype=np.float64).tolist()
            high = np.asarray(act.high, dtype=np.float64).tolist()
            if not all(math.isfinite(x) for x in low + high):
                raise ValueError(
                    f"the action space of {agent} has infinite bounds: a Box action needs finite "
                    "low and high (the actor's tanh output is mapped onto them)"
                )
            if any(lo >= hi for lo, hi in zip(low, high)):
                raise ValueError(f"the action space of {agent} has low >= high in some entry")
            kind = "simplex" if particle else "box"
            if kind == "simplex" and (min(low) < 0.0 or max(high) > 1.0):
                kind = "box"
            specs.append((agent, obs_dim, kind, int(act.shape[0]), low, high))
            described.append({"agent": agent, "obs": list(obs.shape), "action": kind, "n": int(act.shape[0]),
                              "low": low, "high": high, "dtype": str(act.dtype)})
        else:
            raise TypeError(
                f"the action space of {agent} is {type(act).__name__}: the Trainer takes "
                "Discrete(n) and 1-dimensional Box actions"
            )
    return specs, json.dumps(described, sort_keys=True)


def _random_state(env: Any) -> str | None:
    """The environment's random state between episodes, as JSON: its ``np_random`` generator
    (PettingZoo's and gymnasium's convention), or ``None`` where it has none."""
    base = getattr(env, "unwrapped", env)
    rng = getattr(base, "np_random", None)
    if isinstance(rng, np.random.Generator):
        return json.dumps({"generator": rng.bit_generator.state})
    if isinstance(rng, np.random.RandomState):
        name, keys, pos, has_gauss, gauss = rng.get_state()
        return json.dumps({"random_state": [name, keys.tolist(), pos, has_gauss, gauss]})
    return None


def _set_random_state(env: Any, state: str | None) -> None:
    base = getattr(env, "unwrapped", env)
    if state is None:
        return
    data = json.loads(state)
    rng = getattr(base, "np_random", None)
    if "generator" in data:
        if not isinstance(rng, np.random.Generator):
            # Not seeded yet (no reset since it was built): give it one to restore into.
            base.reset(seed=0)
            rng = getattr(base, "np_random", None)
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"{_describe(env)} has no np_random generator to restore the run's state into")
        rng.bit_generator.state = data["generator"]
    else:
        name, keys, pos, has_gauss, gauss = data["random_state"]
        rng.set_state((name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, gauss))


class _Helpers:
    """What the Rust side calls back (only at checkpoints and on resume)."""

    _random_state = staticmethod(_random_state)
    _set_random_state = staticmethod(_set_random_state)


def _particle_keys(env: Any) -> dict[str, Any] | None:
    """The config keys of a ``pcmarl.mpe`` parallel environment that the Rust loop can step
    itself with the same results as stepping it from Python, or ``None``."""
    from pcmarl.mpe._env import MPEParallelEnv

    base = env
    if not isinstance(base, MPEParallelEnv) or not base.continuous_actions:
        return None
    kwargs = dict(getattr(base, "_ezpickle_kwargs", {}))
    if kwargs.get("terminate_on_success") or kwargs.get("curriculum"):
        # Episodes that end early, or whose stage a callback may change, are stepped from Python.
        return None
    # `benchmark_data` fills only the infos, which the Rust loop does not read.
    dropped = ("max_cycles", "continuous_actions", "terminate_on_success", "curriculum", "benchmark_data")
    args = {k: v for k, v in kwargs.items() if k not in dropped and v is not None}
    if base.flavour == "openai" and args.get("local_ratio") == 0.5:
        del args["local_ratio"]
    return {"scenario": base.scenario_name, "flavour": base.flavour, "scenario_args": args,
            "_max_cycles": base.max_cycles}


class _StopOnSignals:
    """While training on the main thread: SIGINT/SIGTERM ask the run to checkpoint and stop
    after its episode (a second one is a plain ``KeyboardInterrupt``)."""

    def __enter__(self) -> "_StopOnSignals":
        self.saved: dict[int, Any] = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.saved[sig] = signal.getsignal(sig)
                signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        _native.request_stop(signum)
        signal.signal(signum, signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL)

    def __exit__(self, *exc: Any) -> None:
        for sig, handler in self.saved.items():
            signal.signal(sig, handler)


class Trainer:
    """MADDPG-PC, MADDPG, DDPG or MATD3 on a PettingZoo ``ParallelEnv``.

    ``Trainer(env, algorithm="maddpg-3pc", lr=0.01, batch=1024, ...)``: the keyword arguments
    are the config keys of ``pcmarl train`` (``docs/config.md``), checked at once by the same
    validator. Discrete actions use the Gumbel-softmax actor and the environment receives the
    index of the largest entry of its soft action; Box actions a tanh actor with Gaussian
    exploration noise, mapped onto the space's bounds (a particle environment's Box actions,
    from ``mpe2`` or ``pcmarl.mpe``, are its soft actions: the Gumbel-softmax actor). Agents
    whose names start with ``adversary_prefix`` (default ``"adversary"``) take the
    ``adversaries`` algorithm, the others ``good``.
    """

    def __init__(self, env: Any, algorithm: str = "maddpg-3pc", **keys: Any) -> None:
        if "environment" in keys:
            raise TypeError(
                "Trainer() got the key `environment`: the Trainer records the environment it is given itself"
            )
        for key in ("scenario", "flavour", "scenario_args", "agents"):
            if key in keys:
                raise TypeError(
                    f"Trainer() got the key `{key}`, which describes a particle environment: "
                    "the Trainer trains on the environment it is given (build a pcmarl.mpe one "
                    "with the arguments you want)"
                )
        self.env = env
        self.keys: dict[str, Any] = {"algorithm": algorithm, **keys}
        self._particle = _particle_keys(env)
        if self._particle is not None and self._particle["_max_cycles"] < self.keys.get("episode_len", 25):
            self._particle = None
        self._out: str | None = None
        if self._particle is not None:
            particle = {k: v for k, v in self._particle.items() if not k.startswith("_")}
            self.config_toml = _native.check_particle({**particle, **self.keys})
        else:
            self._specs, self._spaces = _agent_specs(env)
            self.config_toml = _native.check_external(self.keys, _describe(env), self._specs)

    @property
    def stepped_in_rust(self) -> bool:
        """Whether the environment is a ``pcmarl.mpe`` one that the Rust loop steps itself."""
        return self._particle is not None

    def train(
        self,
        episodes: int | None = None,
        out: str | os.PathLike | None = None,
        *,
        progress: bool = True,
        callback: Callable[[dict], Any] | None = None,
    ) -> TrainResult:
        """Trains a new run into ``out`` (a new or empty directory). ``callback(info)`` runs
        after every episode with ``episode``, ``return``, ``agent_returns``, ``steps``,
        ``terminated`` and, when the run's diagnostics are on (``diagnostics=True`` or
        ``tensorboard=True``), ``diagnostics``: per agent, the critic ensemble's diagnostics of
        its last update (the columns of ``rounds.csv``); returning ``False`` stops the run
        after a checkpoint."""
        keys = dict(self.keys)
        if episodes is not None:
            keys["episodes"] = episodes
        if out is None:
            label = str(keys.get("algorithm", "run")).replace("/", "_")
            out = os.path.join("runs", f"{label}-seed{keys.get('seed', 1)}")
        out = os.fspath(out)
        result = self._run(keys, out, False, progress, callback)
        self._out = out
        return result

    @classmethod
    def resume(
        cls,
        out: str | os.PathLike,
        env: Any,
        *,
        progress: bool = True,
        callback: Callable[[dict], Any] | None = None,
        threads: int | None = None,
    ) -> TrainResult:
        """Continues the run in ``out`` on ``env`` (an environment like the one it started
        with) from its last checkpoint; it ends with the same files as a run never stopped.
        ``threads`` is the update rounds' thread count (default and 0: every core), which
        changes no result, so a run may resume on another than it started with."""
        out = os.fspath(out)
        trainer = cls.__new__(cls)
        trainer.env = env
        trainer._out = out
        trainer.keys = {}
        trainer._particle = _particle_keys(env)
        config_path = os.path.join(out, "config.toml")
        if trainer._particle is not None and os.path.isfile(config_path):
            with open(config_path, encoding="utf-8") as f:
                # A run on an own environment goes on through Python even on a pcmarl.mpe one.
                if any(line.startswith("environment =") for line in f):
                    trainer._particle = None
        if trainer._particle is None:
            trainer._specs, trainer._spaces = _agent_specs(env)
        keys = {} if threads is None else {"threads": threads}
        result = trainer._run(keys, out, True, progress, callback)
        return result

    def _run(self, keys: dict, out: str, resume: bool, progress: bool, callback: Any) -> TrainResult:
        with _StopOnSignals():
            if self._particle is not None:
                particle = {k: v for k, v in self._particle.items() if not k.startswith("_")}
                agents = list(self.env.possible_agents)
                d = _native.train_particle({**particle, **keys}, agents, out, resume, progress, callback)
            else:
                d = _native.train_external(
                    self.env, keys, _describe(self.env), self._specs, self._spaces,
                    _Helpers, out, resume, progress, callback,
                )
        summary = json.loads(d["summary"]) if "summary" in d else None
        result = TrainResult(d["status"], d["episodes"], out, summary, d.get("signal"))
        if result.status == "interrupted" and result.signal == signal.SIGINT:
            raise KeyboardInterrupt(
                f"training stopped after {result.episodes} episodes with a checkpoint; "
                f"continue it with pcmarl.Trainer.resume({out!r}, env)"
            )
        return result

    @property
    def policy(self) -> "Policy":
        """The trained policy (the run's last checkpoint)."""
        if self._out is None:
            raise ValueError("the Trainer has not trained yet: call train() first")
        return load_policy(self._out)


class Policy:
    """The actors of a run's checkpoint, acting on a dict of observations.

    ``policy.act(observations)`` returns a dict of actions the environment takes: an ``int``
    for a ``Discrete`` action (the largest entry of the soft action), the soft action for a
    particle environment's Box, the tanh actor's output mapped onto ``[low, high]`` for a Box.
    ``deterministic=False`` acts as in training (Gumbel-softmax samples, so a ``Discrete``
    action is drawn from ``softmax(logits)``; the Box actor with its Gaussian exploration
    noise). The samples come from a stream seeded with ``seed`` (the same seed, the same
    actions), or without one from the random state the checkpoint saved.
    """

    def __init__(self, path: str | os.PathLike, seed: int | None = None) -> None:
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**64):
            raise ValueError(f"seed must be an integer from 0 to 2**64 - 1, got {seed!r}")
        self._native = _native.Policy(os.fspath(path), seed)
        self.agents: list[str] = list(self._native.agents)
        self.episodes_trained: int = self._native.episodes_trained
        spaces_json = self._native.spaces
        if spaces_json is None:
            # A particle environment's run: soft actions, given as vectors.
            self._spaces = [{"agent": a, "action": "simplex", "n": n} for a, n in zip(self.agents, self._native.action_dims)]
        else:
            self._spaces = json.loads(spaces_json)
        self._obs_dims = list(self._native.obs_dims)
        self._buffer = np.zeros(sum(self._obs_dims), dtype=np.float32)

    def act(self, observations: Mapping[str, Any], deterministic: bool = True) -> dict[str, Any]:
        at = 0
        for agent, dim in zip(self.agents, self._obs_dims):
            if agent not in observations:
                raise ValueError(f"no observation for {agent}; the policy acts for {', '.join(self.agents)}")
            o = np.asarray(observations[agent], dtype=np.float32).reshape(-1)
            if o.size != dim:
                raise ValueError(f"the observation of {agent} has {o.size} values; the policy expects {dim}")
            self._buffer[at : at + dim] = o
            at += dim
        out = self._native.act(self._buffer, deterministic)
        actions: dict[str, Any] = {}
        at = 0
        for spec in self._spaces:
            n = spec["n"]
            a = out[at : at + n]
            at += n
            kind = spec["action"]
            if kind == "discrete":
                actions[spec["agent"]] = int(np.argmax(a)) + spec.get("start", 0)
            elif kind == "box":
                low, high = np.asarray(spec["low"]), np.asarray(spec["high"])
                actions[spec["agent"]] = (low + 0.5 * (a + 1.0) * (high - low)).astype(spec.get("dtype", "float32"))
            else:
                actions[spec["agent"]] = a.copy()
        return actions

    def __call__(self, observations: Mapping[str, Any], deterministic: bool = True) -> dict[str, Any]:
        return self.act(observations, deterministic)


def load_policy(path: str | os.PathLike, seed: int | None = None) -> Policy:
    """The policy of the run directory (or checkpoint file) ``path``; ``seed`` seeds its
    sampled actions (``act(..., deterministic=False)``)."""
    return Policy(path, seed)
