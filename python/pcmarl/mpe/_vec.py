"""A vectorised batch of MPE environments, stepped in Rust from numpy arrays."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector import VectorEnv as GymVectorEnv
from gymnasium.vector.utils import batch_space

from pcmarl import _native
from pcmarl.mpe._env import FLAVOURS, checked_seed, native_args

__all__ = ["VecEnv"]


def scenario_of(name: str) -> str:
    """The scenario a ``VecEnv`` name stands for: a scenario name (``"simple_spread"``) or mpe2's
    module name of it, of either generation (``"simple_spread_v4"``, ``"simple_spread_v3"``);
    anything else is a ``ValueError``."""
    # The package imports this module first.
    from pcmarl.mpe import mpe_environments, mpe_environments_1_1

    if not isinstance(name, str):
        raise TypeError(f"scenario must be a str, got {type(name).__name__}")
    scenarios = _native.scenarios()
    every = {**mpe_environments, **mpe_environments_1_1}
    modules = [m.__name__.rsplit(".", 1)[1] for m in every.values()]
    if name in scenarios:
        return name
    if name in modules:
        return name.rsplit("_v", 1)[0]
    raise ValueError(
        f"unknown scenario `{name}`; valid scenarios: {', '.join(scenarios)}, or mpe2's module "
        f"names {', '.join(modules)}"
    )


#: The keys ``VecEnv.reset`` takes in ``options``.
RESET_OPTIONS = ("reset_mask",)


class BatchSpace(spaces.Box):
    """The ``Box`` of a batch's arrays (``VecEnv.observation_space`` / ``action_space``), also
    callable as PettingZoo's per-agent method: ``space(agent)`` is that agent's space of a single
    environment."""

    def __init__(self, box: spaces.Box, agent_spaces: dict[str, spaces.Space]) -> None:
        super().__init__(box.low, box.high, box.shape, box.dtype)
        self.agent_spaces = agent_spaces

    def __call__(self, agent: str) -> spaces.Space:
        return self.agent_spaces[agent]


class VecEnv(GymVectorEnv):
    """``num_envs`` copies of one scenario, stepped together with the interpreter released.

    ``VecEnv(scenario, num_envs, flavour="mpe2", seed=None, threads=1, layout="padded",
    **scenario_args)``; ``scenario`` is a scenario name (``"simple_spread"``) or mpe2's module
    name (``"simple_spread_v3"``); ``scenario_args`` are the module's arguments (``N``,
    ``local_ratio``, ``max_cycles``, ``continuous_actions``, …).

    Arrays (B = ``num_envs``, A = agents):

    - observations: float32 ``(B, A, D)`` with ``D`` the largest observation length; agents
      with shorter observations (simple_adversary, simple_crypto, simple_push, simple_reference,
      simple_speaker_listener, simple_tag, simple_world_comm) are zero-padded at the end, and
      ``obs_dims[i]`` gives each agent's true length. With ``layout="flat"``: ``(B, sum(obs_dims))``,
      every agent's observation concatenated in agent order (what ``state()`` returns).
    - actions: ``Discrete`` scenarios take integer indices ``(B, A)``; continuous ones take float32
      (or float64, converted) ``(B, A, K)``, ``K`` the largest action length (padding ignored), or
      ``(B, sum(action_dims))`` with ``layout="flat"``.
    - rewards float64 ``(B, A)``; terminations and truncations bool ``(B, A)``.

    ``step`` returns ``(obs, rewards, terminations, truncations, infos)``. An environment whose
    episode ended restarts at once (gymnasium's same-step auto-reset): its row of ``obs`` is the
    new episode's first observation and, on those steps, ``infos["final_obs"]`` holds the
    observation every environment reached by the step (the last one of each ended episode, the
    same as ``obs`` for the others) with ``infos["_final_obs"]`` the bool mask of ended episodes.

    Seeding: ``reset(seed=s)`` resets environment ``k`` exactly as a single environment's
    ``reset(seed=s + k)``; every later (automatic) reset of an environment continues its own
    random stream, as a single environment's ``reset()`` without a seed. So environment ``k`` of
    a seeded ``VecEnv`` equals ``parallel_env(...)`` reset with ``seed=s + k`` and then reset
    without a seed after each episode. ``seed`` given to the constructor is used by the first
    ``reset()`` that gives none. Seeds are 64-bit: ``s + num_envs - 1`` must be below 2**64
    (``ValueError`` otherwise; nothing wraps around).

    Memory: a batch that would not fit in the memory left to the process is refused with a
    ``MemoryError`` giving the estimate, before it is built. A ``VecEnv`` is used from one thread
    at a time; a call while another thread is inside ``step`` raises ``RuntimeError``.

    ``threads > 1`` steps the batch on that many threads: the calling thread and ``threads − 1``
    workers started with the ``VecEnv`` and kept for its lifetime (idle ones sleep). Each thread
    steps a contiguous slice of the batch; results do not depend on the thread count. Worth it
    from a few hundred environments.

    Gymnasium's vector conventions, for a multi-agent batch (the class is a
    ``gymnasium.vector.VectorEnv``):

    - ``single_observation_space`` / ``single_action_space``: one environment's spaces, a
      ``gymnasium.spaces.Dict`` keyed by agent name in agent order (each agent's ``Box`` or
      ``Discrete``, as the PettingZoo environments').
    - ``observation_space`` / ``action_space``: the arrays ``reset``/``step`` return and take,
      made with gymnasium's ``batch_space`` from one environment's row of the array: a float32
      ``Box`` of shape ``observation_shape`` (padding entries bounded to 0, so ``contains`` checks
      they are zero); for actions a float32 ``Box`` of shape ``action_shape`` in [0, 1], or, for
      ``Discrete`` scenarios, the int64 ``Box`` of shape ``(B, A)`` that ``batch_space`` makes of
      a ``MultiDiscrete`` (agent ``i``'s entries in 0..n_i - 1). Both are also callable as the
      PettingZoo methods: ``observation_space(agent)`` and ``action_space(agent)`` give one
      agent's space of a single environment (as do ``observation_spaces[agent]`` and
      ``action_spaces[agent]``).
    - ``metadata["autoreset_mode"]`` is ``AutoresetMode.SAME_STEP``. On steps where episodes end,
      besides ``final_obs``/``_final_obs`` above (one array, where gymnasium's own vector envs give
      an object array of per-environment observations), ``infos["final_info"]`` is the ended
      episodes' last infos batched as gymnasium does and ``infos["_final_info"]`` their mask; a
      ``VecEnv`` reports no per-environment infos, so ``final_info`` is ``{}`` and the mask is what
      tells. ``metadata["render_modes"]`` is empty: a ``VecEnv`` does not render (render a
      ``parallel_env`` reset with the same seed).
    - ``reset(seed=..., options=...)``: ``seed`` is ``None``, an int (environment ``k`` gets
      ``seed + k``) or a sequence of ``num_envs`` seeds, each an int or ``None`` (that environment
      continues its own stream). ``options={"reset_mask": mask}``, ``mask`` a bool numpy array of
      shape ``(num_envs,)`` with at least one ``True``, resets only the marked environments (each
      with its seed from ``seed`` as above; the others' seeds are ignored); the others keep their
      state and their rows of the returned observations are their current observations. The first
      ``reset`` resets every environment. Any other ``options`` key is a ``ValueError``.
    """

    metadata: dict[str, Any] = {
        "autoreset_mode": AutoresetMode.SAME_STEP,
        "render_modes": [],
    }

    def __init__(
        self,
        scenario: str,
        num_envs: int,
        flavour: str = "mpe2",
        seed: int | None = None,
        threads: int = 1,
        layout: str = "padded",
        **scenario_args: Any,
    ) -> None:
        base = scenario_of(scenario)
        if flavour not in FLAVOURS:
            raise ValueError(f"unknown flavour `{flavour}`; valid flavours: mpe2, openai")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise TypeError(f"num_envs must be an int, got {type(num_envs).__name__}")
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)):
            raise TypeError(f"threads must be an int, got {type(threads).__name__}")
        if num_envs < 1:
            raise ValueError("num_envs must be at least 1")
        if not 1 <= threads <= 1024:
            raise ValueError(f"threads must be in 1..=1024, got {threads}")
        if scenario_args.get("curriculum"):
            raise ValueError(
                "VecEnv has no curriculum stages (a batch would stay at stage 0, the easiest); "
                "use the module's parallel_env(curriculum=True), which has advance_curriculum()"
            )
        self._env = _native.VecEnv(
            base,
            int(num_envs),
            flavour,
            native_args(base, flavour, scenario_args),
            int(threads),
            layout,
        )
        self.scenario = base
        self.flavour = flavour
        self.num_envs = int(num_envs)
        self.layout = layout
        self.threads = int(threads)
        self.agents: list[str] = list(self._env.agents)
        self.possible_agents = self.agents
        self.num_agents = len(self.agents)
        self.obs_dims: list[int] = list(self._env.obs_dims)
        self.continuous_actions: bool = self._env.continuous
        self.max_cycles: int | None = self._env.max_cycles
        self.observation_spaces = {
            a: spaces.Box(-np.float32(np.inf), np.float32(np.inf), (d,), np.float32)
            for a, d in zip(self.agents, self.obs_dims)
        }
        self.action_spaces: dict[str, spaces.Space] = {
            a: spaces.Box(0, 1, (n,)) if kind == "box" else spaces.Discrete(n)
            for a, (kind, n) in zip(self.agents, self._env.action_spaces)
        }
        self.action_dims: list[int] = [
            n if kind == "box" else 1 for kind, n in self._env.action_spaces
        ]
        #: Shape of the observation array.
        self.observation_shape: tuple[int, ...] = tuple(self._env.observation_shape)
        #: Shape of the action array ``step`` takes.
        self.action_shape: tuple[int, ...] = tuple(self._env.action_shape)
        self.single_observation_space = spaces.Dict(self.observation_spaces, sort_keys=False)
        self.single_action_space = spaces.Dict(self.action_spaces, sort_keys=False)
        self.observation_space = BatchSpace(
            batch_space(self._observation_row(), self.num_envs), self.observation_spaces
        )
        self.action_space = BatchSpace(
            batch_space(self._action_row(), self.num_envs), self.action_spaces
        )
        self._seed = checked_seed(seed, self.num_envs)
        self._started = False

    def _observation_row(self) -> spaces.Box:
        """One environment's row of the observation array (padding bounded to 0)."""
        if self.layout == "flat":
            d = sum(self.obs_dims)
            return spaces.Box(-np.float32(np.inf), np.float32(np.inf), (d,), np.float32)
        low = np.zeros(self.observation_shape[1:], np.float32)
        for i, d in enumerate(self.obs_dims):
            low[i, :d] = -np.inf
        return spaces.Box(low, -low, dtype=np.float32)

    def _action_row(self) -> spaces.Space:
        """One environment's row of the action array: a ``MultiDiscrete`` of the agents'
        ``Discrete`` sizes, or a ``Box`` in [0, 1] (padding included)."""
        if not self.continuous_actions:
            return spaces.MultiDiscrete([s.n for s in self.action_spaces.values()], np.int64)
        return spaces.Box(0, 1, self.action_shape[1:], np.float32)

    def _reset_mask(self, options: Any) -> np.ndarray | None:
        """The checked ``reset_mask`` of ``reset``'s options (``None`` without one)."""
        if options is None:
            return None
        if not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
        unknown = [k for k in options if k not in RESET_OPTIONS]
        if unknown:
            raise ValueError(
                f"unknown reset option {', '.join(map(repr, unknown))}; valid options: "
                f"{', '.join(map(repr, RESET_OPTIONS))}"
            )
        if "reset_mask" not in options:
            return None
        mask = options["reset_mask"]
        if not isinstance(mask, np.ndarray):
            raise TypeError(
                f"options['reset_mask'] must be a numpy array, got {type(mask).__name__}"
            )
        if mask.shape != (self.num_envs,):
            raise ValueError(
                f"options['reset_mask'] must have shape ({self.num_envs},), got {mask.shape}"
            )
        if mask.dtype != np.bool_:
            raise TypeError(f"options['reset_mask'] must have dtype bool, got {mask.dtype}")
        if not mask.any():
            raise ValueError("options['reset_mask'] must mark at least one environment (True)")
        if not self._started and not mask.all():
            raise ValueError(
                "the first reset() resets every environment: call it without a reset_mask"
            )
        return np.ascontiguousarray(mask)

    def _seeds(self, seed: Any) -> list[int | None]:
        """A sequence of one seed (or ``None``) per environment, checked."""
        if len(seed) != self.num_envs:
            raise ValueError(
                f"a list of seeds must have one per environment (num_envs = {self.num_envs}), "
                f"got {len(seed)}"
            )
        out = []
        for k, s in enumerate(seed):
            try:
                out.append(checked_seed(s))
            except (TypeError, ValueError) as e:
                raise type(e)(f"seed[{k}]: {e}") from None
        return out

    def reset(
        self, seed: int | Sequence[int | None] | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        """Resets every environment, or those ``options["reset_mask"]`` marks; ``seed`` is
        ``None``, an int (environment ``k`` gets ``seed + k``) or one seed (or ``None``) per
        environment (see the class docstring). Returns ``(observations, infos)``."""
        mask = self._reset_mask(options)
        if seed is None and not self._started:
            seed = self._seed
        if isinstance(seed, (Sequence, np.ndarray)) and not isinstance(seed, (str, bytes)):
            obs = self._env.reset(seeds=self._seeds(seed), mask=mask)
        else:
            obs = self._env.reset(checked_seed(seed, self.num_envs), mask=mask)
        self._started = True
        return obs, {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Steps every environment; returns ``(obs, rewards, terminations, truncations,
        infos)`` (see the class docstring)."""
        if not self._started:
            raise ValueError("call reset() before step()")
        obs, rew, term, trunc, final, ended = self._env.step(actions)
        if final is None:
            return obs, rew, term, trunc, {}
        infos = {
            "final_obs": final,
            "_final_obs": ended,
            "final_info": {},
            "_final_info": ended.copy(),
        }
        return obs, rew, term, trunc, infos

    def sample_actions(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """Uniformly random actions for every environment, in the layout ``step`` takes."""
        rng = np.random.default_rng() if rng is None else rng
        if not self.continuous_actions:
            n = np.array([s.n for s in self.action_spaces.values()])
            return (rng.random((self.num_envs, self.num_agents)) * n).astype(np.int64)
        return rng.random(self.action_shape, dtype=np.float32)

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release (``close()`` only marks the batch closed)."""

    def __len__(self) -> int:
        return self.num_envs

    def __reduce_ex__(self, protocol: Any) -> Any:
        raise TypeError(
            "a VecEnv cannot be pickled or copied (its environments live in Rust); make a new "
            "one with the same arguments"
        )

    def __repr__(self) -> str:
        return (
            f"VecEnv({self.scenario!r}, num_envs={self.num_envs}, flavour={self.flavour!r}, "
            f"layout={self.layout!r}, threads={self.threads})"
        )
