"""PettingZoo environments backed by the Rust MPE.

:class:`MPEParallelEnv` is a :class:`pettingzoo.ParallelEnv` and :class:`MPEAECEnv` a
:class:`pettingzoo.AECEnv`; both reproduce mpe2 1.1.1 (``flavour="mpe2"``, the default) or the
original openai code (``flavour="openai"``). The scenario modules (``simple_spread_v3`` …) build
them with mpe2's constructor arguments.
"""

from __future__ import annotations

import functools
import inspect
import numbers
from typing import Any, Callable

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils import wrappers
from pettingzoo.utils.agent_selector import AgentSelector

from pcmarl import _native

__all__ = [
    "MPEParallelEnv",
    "MPEAECEnv",
    "ResetNeeded",
    "aec_constructor",
    "build",
    "checked_seed",
    "make_env",
    "native_args",
]

FLAVOURS = ("mpe2", "openai")

# mpe2's options beside the scenario's own arguments, with their defaults. `build` gives them to
# the environment away from their defaults (`terminate_on_success`, `curriculum`,
# `benchmark_data`, and the partial observability of `_SENSING`) and refuses values of the wrong
# kind.
_MPE2_OPTIONS = {
    "benchmark_data": False,
    "curriculum": False,
    "terminate_on_success": False,
    "num_agent_neighbors": None,
    "num_landmark_neighbors": None,
    "radius": None,
    "knn_mode": "compact",
}

# mpe2 1.2's partial observability (1.1.1 had the two neighbour counts).
_SENSING = ("num_agent_neighbors", "num_landmark_neighbors", "radius", "knn_mode")

_COUNT_ARGS = (
    "N",
    "num_good",
    "num_adversaries",
    "num_obstacles",
    "num_food",
    "num_forests",
    "num_collectors",
    "num_deposits",
    "num_treasures",
)


#: Modules that end an episode at its time limit before checking success (mpe2 1.1.1's order).
_LIMIT_FIRST = frozenset({"simple_formation_v1", "simple_line_v1", "simple_spread_v3", "simple_tag_v3"})


class ResetNeeded(ValueError, AttributeError):
    """``step()`` before the first ``reset()``. A ``ValueError``, as this package's other errors of
    order (stepping an ended episode), and an ``AttributeError``, the type mpe2 raises there."""


def checked_seed(seed: Any, num_envs: int = 1) -> int | None:
    """A reset seed: ``None``, or an int with ``seed + num_envs - 1`` below 2**64 (environment ``k``
    of a batch is reset with ``seed + k``; the Rust MPE's seeds are 64-bit)."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an int or None, got {type(seed).__name__}")
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"seed must be non-negative (0 to 2**64 - 1), got {seed}")
    if seed + num_envs > 2**64:
        if num_envs == 1:
            raise ValueError(f"seed must be below 2**64 (seeds are 64-bit), got {seed}")
        raise ValueError(
            f"seed {seed} is too large for num_envs = {num_envs}: environment k is reset with "
            f"seed + k, which must stay below 2**64; use a seed of at most 2**64 - {num_envs}"
        )
    return seed


def check_unsupported(extra: dict[str, Any]) -> None:
    """Refuse mpe2 options this package does not implement (at their defaults they are fine)."""
    for key, value in extra.items():
        default = _MPE2_OPTIONS[key]
        if value != default or type(value) is not type(default):
            raise ValueError(
                f"{key}={value!r} is not supported by pcmarl.mpe (only the default "
                f"{key}={default!r}); the Rust MPE reproduces mpe2's standard scenarios"
            )


def native_args(
    scenario: str, flavour: str, kwargs: dict[str, Any]
) -> list[tuple[str, str]]:
    """Scenario keyword arguments as the ``(name, text)`` pairs the native classes take.

    ``continuous_actions=None`` means the flavour's default (mpe2: discrete, openai: vectors);
    ``local_ratio`` is dropped for the openai flavour when left at mpe2's default 0.5.
    """
    if flavour not in FLAVOURS:
        raise ValueError(f"unknown flavour `{flavour}`; valid flavours: mpe2, openai")
    out: list[tuple[str, str]] = []
    valid = _native.scenario_args(scenario, "mpe2")
    for key, value in kwargs.items():
        if key not in valid:
            raise TypeError(
                f"{scenario} takes no argument `{key}`; valid arguments: {', '.join(valid)}"
            )
        if key in _COUNT_ARGS:
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise TypeError(f"{key} must be an int, got {type(value).__name__}")
            out.append((key, str(int(value))))
        elif key == "local_ratio":
            if value is None or (flavour == "openai" and value == 0.5):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise TypeError(f"local_ratio must be a float, got {type(value).__name__}")
            if not np.isfinite(value):
                raise ValueError(f"bad value for `local_ratio`: {value} is not finite; use a value in [0, 1]")
            out.append((key, repr(float(value))))
        elif key == "max_cycles":
            if value is None:
                if flavour == "mpe2":
                    raise ValueError("max_cycles=None needs flavour='openai'; mpe2 always has a step limit")
                out.append((key, "none"))
            else:
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    raise TypeError(f"max_cycles must be an int, got {type(value).__name__}")
                if value < 1:
                    raise ValueError(f"bad value for `max_cycles`: {value} is out of range; valid: 1 or more")
                out.append((key, str(int(value))))
        elif key in ("terminate_on_success", "curriculum"):
            out.append((key, "true" if value else "false"))
        elif key in _SENSING:
            out.append((key, _sensing_text(key, value)))
        elif key == "continuous_actions":
            if value is None:
                continue
            if not isinstance(value, (bool, np.bool_)):
                raise TypeError(f"continuous_actions must be a bool, got {type(value).__name__}")
            if flavour == "openai":
                if not value:
                    raise ValueError(
                        "the openai flavour always takes action vectors (the original's soft "
                        "one-hot input); leave continuous_actions unset or True"
                    )
                continue
            out.append((key, "true" if value else "false"))
        else:
            # Every argument a module passes is handled above: one that is not would be lost.
            raise TypeError(f"{scenario}: argument `{key}` is not understood by pcmarl.mpe")
    return out


def _is_full_observability(key: str, value: Any) -> bool:
    """Whether a partial-observability argument is at mpe2's default (no cap, no radius, compact)."""
    if key == "knn_mode":
        return isinstance(value, str) and value == "compact"
    return value is None


def _sensing_text(key: str, value: Any) -> str:
    """A partial-observability argument as text, checked as mpe2 1.2 checks it."""
    if key == "knn_mode":
        if value not in ("compact", "masked"):
            raise ValueError(f"bad value for `knn_mode`: {value!r}; valid: 'compact', 'masked'")
        return value
    if value is None:
        return "None"
    if key == "radius":
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise TypeError(f"radius must be a number or None, got {type(value).__name__}")
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"bad value for `radius`: {value!r}; valid: a positive finite number or None")
        return repr(float(value))
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{key} must be an int or None, got {type(value).__name__}")
    if value < 1:
        raise ValueError(f"bad value for `{key}`: {value}; valid: a positive integer or None")
    return str(int(value))


def _spaces(native: _native.Env) -> tuple[dict, dict, spaces.Box]:
    names = native.agents
    obs = {
        a: spaces.Box(
            low=-np.float32(np.inf), high=+np.float32(np.inf), shape=(d,), dtype=np.float32
        )
        for a, d in zip(names, native.obs_dims)
    }
    act: dict[str, spaces.Space] = {}
    for a, (kind, n) in zip(names, native.action_spaces):
        act[a] = spaces.Box(low=0, high=1, shape=(n,)) if kind == "box" else spaces.Discrete(n)
    state = spaces.Box(
        low=-np.float32(np.inf),
        high=+np.float32(np.inf),
        shape=(sum(native.obs_dims),),
        dtype=np.float32,
    )
    return obs, act, state


class _Window:
    """A pygame window for ``render_mode="human"`` (needs the ``human`` extra: pygame-ce)."""

    def __init__(self, fps: int) -> None:
        try:
            import pygame
        except ImportError as e:  # pragma: no cover - depends on the installation
            raise ImportError(
                "render_mode='human' needs pygame: pip install 'pcmarl[human]'"
            ) from e
        self.pygame = pygame
        self.fps = fps
        self.screen = None
        self.clock = None

    def show(self, frame: np.ndarray) -> None:
        pg = self.pygame
        if self.screen is None:
            pg.display.init()
            self.screen = pg.display.set_mode((frame.shape[1], frame.shape[0]))
            self.clock = pg.time.Clock()
        pg.surfarray.blit_array(self.screen, np.ascontiguousarray(frame.transpose(1, 0, 2)))
        pg.event.pump()
        pg.display.flip()
        self.clock.tick(self.fps)

    def close(self) -> None:
        if self.screen is not None:
            self.pygame.display.quit()
            self.screen = None


class _Common(EzPickle):
    """What the parallel and AEC classes share: the native env, spaces, rendering. Pickling and
    ``copy.deepcopy`` rebuild from the constructor arguments (gymnasium's ``EzPickle``, as mpe2
    does): the copy is a new environment, which must be reset before it steps."""

    metadata = {
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 10,
    }

    def _setup(
        self,
        scenario: str,
        name: str,
        flavour: str,
        render_mode: str | None,
        dynamic_rescaling: bool,
        kwargs: dict[str, Any],
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"unknown render_mode {render_mode!r}; valid: None, 'human', 'rgb_array'"
            )
        self.metadata = dict(_Common.metadata, name=name)
        kwargs = dict(kwargs)
        #: mpe2's ``benchmark_data``: after every step, ``infos[agent]["benchmark_data"]`` holds
        #: the scenario's benchmark data of the new state (mpe2 flavour; see ``build``).
        self.benchmark_data = bool(kwargs.pop("benchmark_data", False))
        # mpe2 1.1.1's simple_formation_v1 and simple_line_v1 check the time limit before the
        # success condition (1.2.0 checks success first).
        self._limit_first = name in _LIMIT_FIRST
        self._native = _native.Env(scenario, flavour, native_args(scenario, flavour, kwargs))
        self.scenario_name = scenario
        self.flavour = flavour
        self.render_mode = render_mode
        self.dynamic_rescaling = bool(dynamic_rescaling)
        self.max_cycles = self._native.max_cycles
        self.continuous_actions = self._native.continuous
        self.possible_agents = list(self._native.agents)
        self.agents = self.possible_agents[:]
        self._index_map = {a: i for i, a in enumerate(self.possible_agents)}
        self.observation_spaces, self.action_spaces, self.state_space = _spaces(self._native)
        self._window: _Window | None = None
        self.width = 700
        self.height = 700
        # mpe2's environments, and their pickled or deep-copied rebuilds, must be reset first.
        self._has_reset = False

    def _at_limit(self) -> bool:
        """Whether the last step reached ``max_cycles``."""
        return self.max_cycles is not None and self._native.steps >= self.max_cycles

    def _start_episode(self, seed: Any) -> None:
        self._native.reset(checked_seed(seed))
        self._has_reset = True
        self.agents = self.possible_agents[:]

    def _check_reset(self) -> None:
        if not self._has_reset:
            raise ResetNeeded(
                "call reset() before step(): this environment has not been reset (a new "
                "environment starts unreset, and so does a pickled or deep-copied one, which is "
                "rebuilt from its constructor arguments as mpe2's is)"
            )

    def observation_space(self, agent: str) -> spaces.Space:
        """Agent's observation space: ``Box(-inf, inf, (dim,), float32)``."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        """Agent's action space: ``Discrete(n)`` or ``Box(0, 1, (dim,), float32)``."""
        return self.action_spaces[agent]

    def state(self) -> np.ndarray:
        """All agents' observations concatenated (float32), as mpe2's ``state()``."""
        return self._native.state()

    def _benchmark_infos(self) -> dict[str, dict]:
        """Every agent's info after a step with ``benchmark_data=True``, as mpe2 fills it."""
        data = self._native.benchmark_data()
        return {a: {"benchmark_data": d} for a, d in zip(self.possible_agents, data)}

    def render(self) -> np.ndarray | None:
        """``rgb_array``: an (H, W, 3) uint8 frame; ``human``: draws into a window, returns None.
        The frame is ``width`` × ``height`` pixels (attributes, 700 by default; 1 to 4096)."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "You are calling render method without specifying any render mode."
            )
            return None
        frame = self._native.render(self.width, self.height, self.dynamic_rescaling)
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = _Window(self.metadata["render_fps"])
        self._window.show(frame)
        return None

    def close(self) -> None:
        """Closes the window of ``render_mode="human"`` if one is open."""
        if getattr(self, "_window", None) is not None:
            self._window.close()
            self._window = None

    def __str__(self) -> str:
        return self.metadata["name"]


class MPEParallelEnv(_Common, ParallelEnv):
    """A PettingZoo parallel environment: the drop-in for mpe2's ``parallel_env(...)``.

    ``step(actions)`` takes a dict with every agent's action (a ``Discrete`` index, or a float
    vector in ``[0, 1]`` that mpe2's flavour clips) and returns dicts of observations (float32),
    rewards (float), terminations, truncations and infos. When the episode ends, ``agents``
    becomes empty; stepping again raises ``ValueError``. Stepping before the first ``reset()``
    raises :class:`ResetNeeded`; a pickled or deep-copied environment is rebuilt from its
    constructor arguments (as mpe2's is) and must be reset too. Continuous actions are read as
    float32, the dtype of the action spaces.
    """

    def __init__(
        self,
        scenario: str,
        name: str,
        flavour: str = "mpe2",
        render_mode: str | None = None,
        dynamic_rescaling: bool = True,
        **kwargs: Any,
    ) -> None:
        EzPickle.__init__(self, scenario, name, flavour, render_mode, dynamic_rescaling, **kwargs)
        self._setup(scenario, name, flavour, render_mode, dynamic_rescaling, kwargs)

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """Starts an episode; ``seed`` draws the same world as mpe2's ``reset(seed=seed)``."""
        self._start_episode(seed)
        return self._native.observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        """Steps every agent; see the class docstring."""
        self._check_reset()
        out = self._native.step(actions)
        if self.benchmark_data:
            out = (*out[:4], self._benchmark_infos())
        if self._native.done:
            self.agents = []
            obs, rewards, terminations, truncations, infos = out
            if self._limit_first and any(terminations.values()) and self._at_limit():
                out = (obs, rewards, dict.fromkeys(terminations, False), dict.fromkeys(truncations, True), infos)
        if self.render_mode == "human":
            self.render()
        return out

    @property
    def unwrapped(self) -> "MPEParallelEnv":
        return self


class MPEAECEnv(_Common, AECEnv):
    """A PettingZoo AEC environment that steps as mpe2's ``raw_env`` does: agents act in turn and
    the world moves once every agent has acted; rewards are assigned then."""

    def __init__(
        self,
        scenario: str,
        name: str,
        flavour: str = "mpe2",
        render_mode: str | None = None,
        dynamic_rescaling: bool = True,
        **kwargs: Any,
    ) -> None:
        AECEnv.__init__(self)
        EzPickle.__init__(self, scenario, name, flavour, render_mode, dynamic_rescaling, **kwargs)
        self._setup(scenario, name, flavour, render_mode, dynamic_rescaling, kwargs)
        self._agent_selector = AgentSelector(self.agents)
        self.agent_selection = self._agent_selector.reset()
        self.steps = 0
        self.rewards = {a: 0.0 for a in self.agents}
        self._cumulative_rewards = {a: 0.0 for a in self.agents}
        self.terminations = {a: False for a in self.agents}
        self.truncations = {a: False for a in self.agents}
        self.infos = {a: {} for a in self.agents}

    def observe(self, agent: str) -> np.ndarray:
        """Agent's current observation (float32)."""
        return self._native.observe(self._index_map[agent])

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        """Starts an episode; ``seed`` draws the same world as mpe2's ``reset(seed=seed)``."""
        self._start_episode(seed)
        self.rewards = {a: 0.0 for a in self.agents}
        self._cumulative_rewards = {a: 0.0 for a in self.agents}
        self.terminations = {a: False for a in self.agents}
        self.truncations = {a: False for a in self.agents}
        self.infos = {a: {} for a in self.agents}
        self.agent_selection = self._agent_selector.reset()
        self.steps = 0

    def step(self, action: Any) -> None:
        """Takes the selected agent's action; the last agent of a cycle moves the world."""
        self._check_reset()
        if not self.agents:
            # Raises the Rust "the episode has ended" error.
            self._native.step_pending()
        if self.terminations[self.agent_selection] or self.truncations[self.agent_selection]:
            self._was_dead_step(action)
            return
        cur_agent = self.agent_selection
        current_idx = self._index_map[cur_agent]
        self._native.set_action(current_idx, action)
        next_idx = (current_idx + 1) % self.num_agents
        self.agent_selection = self._agent_selector.next()
        if next_idx == 0:
            terminated, truncated = self._native.step_pending()
            if self._limit_first and terminated and self._at_limit():
                terminated, truncated = False, True
            for a, r in zip(self.possible_agents, self._native.last_rewards()):
                self.rewards[a] = r
            if self.benchmark_data:
                self.infos = self._benchmark_infos()
            self.steps += 1
            if truncated:
                for a in self.agents:
                    self.truncations[a] = True
            elif terminated:
                for a in self.agents:
                    self.terminations[a] = True
        else:
            self._clear_rewards()
        self._cumulative_rewards[cur_agent] = 0
        self._accumulate_rewards()
        if self.render_mode == "human":
            self.render()


class _Curriculum:
    """The curriculum methods of mpe2's simple_spread and simple_tag environments. With
    ``curriculum=True``, simple_spread's stage 0 drops the collision penalty (from the next step);
    simple_tag's stages 0 and 1 slow the prey to 50 % and 75 % (from the next reset). The stage is
    kept across resets; without ``curriculum=True`` it changes nothing."""

    @property
    def curriculum_stage(self) -> int:
        """Current curriculum stage (0-indexed). Only meaningful when curriculum=True."""
        return self._native.curriculum_stage

    def advance_curriculum(self) -> None:
        """Advance to the next curriculum stage. No-op if already at the final stage."""
        self._native.set_curriculum_stage(self._native.curriculum_stage + 1)

    def set_curriculum_stage(self, stage: int) -> None:
        """Jump to a specific curriculum stage (0-indexed, clamped to valid range)."""
        if isinstance(stage, bool) or not isinstance(stage, (int, np.integer)):
            raise TypeError(f"stage must be an int, got {type(stage).__name__}")
        # The native side clamps to the scenario's stages; an int of any size is fine here.
        self._native.set_curriculum_stage(max(0, min(int(stage), 2**31)))


class _StagedParallelEnv(_Curriculum, MPEParallelEnv):
    """simple_spread's and simple_tag's parallel environment: :class:`MPEParallelEnv` with the
    curriculum methods."""


class _StagedAECEnv(_Curriculum, MPEAECEnv):
    """simple_spread's and simple_tag's AEC environment: :class:`MPEAECEnv` with the curriculum
    methods."""


class _OrderEnforcing(wrappers.OrderEnforcingWrapper):
    """PettingZoo's order-enforcing wrapper (as mpe2's ``env()`` uses), except that stepping an
    ended episode raises the environment's ``ValueError`` instead of only logging a warning."""

    def step(self, action: Any) -> None:
        if self._has_reset and not self.agents:
            self.env.step(action)
        super().step(action)


def make_env(
    scenario: str,
    name: str,
    flavour: str,
    render_mode: str | None,
    dynamic_rescaling: bool,
    kwargs: dict[str, Any],
    extra: dict[str, Any],
    parallel: bool,
    wrap: bool = True,
):
    """Builds the parallel or (wrapped, like mpe2's ``env()``) AEC environment of a module."""
    check_unsupported(extra)
    staged = scenario in ("simple_spread", "simple_tag")  # mpe2's scenarios with a curriculum
    if parallel:
        cls = _StagedParallelEnv if staged else MPEParallelEnv
        return cls(scenario, name, flavour, render_mode, dynamic_rescaling, **kwargs)
    cls = _StagedAECEnv if staged else MPEAECEnv
    env = cls(scenario, name, flavour, render_mode, dynamic_rescaling, **kwargs)
    if wrap:
        env = _OrderEnforcing(env)
    return env


def build(module: str, args: dict[str, Any], parallel: bool, wrap: bool = True):
    """The environment of scenario module ``module`` (``pcmarl.mpe.simple_spread_v3`` …) for its
    constructor arguments ``args`` (every parameter of its ``parallel_env``)."""
    name = module.rsplit(".", 1)[-1]
    scenario = name.rsplit("_v", 1)[0]
    kwargs = dict(args)
    flavour = kwargs.pop("flavour")
    render_mode = kwargs.pop("render_mode")
    dynamic_rescaling = kwargs.pop("dynamic_rescaling")
    # mpe2's options: at their defaults they are left out; away from them they go to the Rust
    # scenario where it implements them (`terminate_on_success` of simple_formation,
    # simple_line, simple_spread and simple_tag; `curriculum` of simple_spread and simple_tag), to the
    # environment (`benchmark_data`, mpe2 flavour), and are refused otherwise.
    native = set(_native.scenario_args(scenario, "mpe2"))
    extra = {}
    for key in [k for k in kwargs if k in _MPE2_OPTIONS]:
        value = kwargs.pop(key)
        flag = isinstance(value, (bool, np.bool_))
        if key in ("terminate_on_success", "curriculum") and key in native and flag:
            if value:  # False is every scenario's default, in both flavours
                kwargs[key] = True
        elif key in _SENSING and key in native and _is_full_observability(key, value):
            continue  # every scenario's default
        elif key in _SENSING and key in native:
            if flavour != "mpe2":
                raise ValueError(
                    f"{key}={value!r} needs flavour='mpe2' (partial observability is mpe2 1.2's; "
                    "the original code observes everything)"
                )
            kwargs[key] = value
        elif key == "benchmark_data" and flag:
            if value:
                if flavour != "mpe2":
                    raise ValueError(
                        "benchmark_data=True needs flavour='mpe2' (it gives mpe2's benchmark "
                        "data; the original code's differ in places)"
                    )
                kwargs[key] = True
        else:
            extra[key] = value
    return make_env(
        scenario, name, flavour, render_mode, dynamic_rescaling, kwargs, extra, parallel, wrap
    )


def aec_constructor(parallel_fn: Callable[..., MPEParallelEnv], wrap: bool) -> Callable[..., Any]:
    """A scenario module's ``env`` (``wrap=True``: wrapped as mpe2's ``env()`` is) or ``raw_env``
    (unwrapped): the AEC environment, with the arguments and defaults of ``parallel_fn``."""
    signature = inspect.signature(parallel_fn)

    @functools.wraps(parallel_fn)
    def constructor(*args: Any, **kwargs: Any) -> Any:
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        return build(parallel_fn.__module__, bound.arguments, parallel=False, wrap=wrap)

    constructor.__name__ = constructor.__qualname__ = "env" if wrap else "raw_env"
    constructor.__doc__ = (
        "The AEC environment, wrapped as mpe2's ``env()`` is"
        if wrap
        else "The AEC environment without wrappers"
    ) + "; see the module docstring."
    constructor.__signature__ = signature.replace(  # type: ignore[attr-defined]
        return_annotation=inspect.Signature.empty
    )
    return constructor
