"""Type stubs of the compiled module ``pcmarl._native`` (the Rust MPE)."""

from typing import Any, Callable, Optional, Sequence

import numpy as np
import numpy.typing as npt

def scenarios() -> list[str]:
    """The nine scenario names."""

def scenario_args(scenario: str, flavour: str = "mpe2") -> list[str]:
    """The argument names a scenario takes in a flavour."""

#: The largest frame width or height ``Env.render`` draws.
MAX_FRAME_SIDE: int

def _panic_for_test(message: str) -> None: ...
def _panic_detached_for_test(message: str) -> None: ...

class Env:
    """One environment; ``args`` are ``(name, text)`` pairs of mpe2's keyword arguments."""

    def __init__(
        self, scenario: str, flavour: str = "mpe2", args: Sequence[tuple[str, str]] = ...
    ) -> None: ...
    @property
    def agents(self) -> list[str]: ...
    @property
    def obs_dims(self) -> list[int]: ...
    @property
    def action_spaces(self) -> list[tuple[str, int]]:
        """``("box", dim)`` or ``("discrete", n)`` per agent."""
    @property
    def adversaries(self) -> list[bool]: ...
    @property
    def max_cycles(self) -> Optional[int]: ...
    @property
    def continuous(self) -> bool: ...
    @property
    def flavour(self) -> str: ...
    @property
    def steps(self) -> int: ...
    @property
    def done(self) -> bool: ...
    def reset(self, seed: Optional[int] = None) -> npt.NDArray[np.float32]:
        """Starts an episode; returns all observations concatenated."""
    def state(self) -> npt.NDArray[np.float32]: ...
    def observe(self, i: int) -> npt.NDArray[np.float32]: ...
    def observations(self) -> dict[str, npt.NDArray[np.float32]]: ...
    def last_rewards(self) -> list[float]: ...
    def benchmark_data(self) -> list[Any]:
        """Every agent's mpe2 ``benchmark_data`` on the current state (agent order)."""
    @property
    def curriculum_stage(self) -> int | None:
        """The curriculum stage (simple_spread, simple_tag), ``None`` without a curriculum."""
    def set_curriculum_stage(self, stage: int) -> None:
        """Sets the curriculum stage, clamped to the scenario's stages."""
    def set_action(self, i: int, action: Any) -> None:
        """Checks agent ``i``'s action and keeps it for ``step_pending``."""
    def step_pending(self) -> tuple[bool, bool]:
        """Steps with the kept actions; returns ``(terminated, truncated)``."""
    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, npt.NDArray[np.float32]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict],
    ]: ...
    def render(
        self, width: int, height: int, dynamic_rescaling: bool = True
    ) -> npt.NDArray[np.uint8]:
        """An ``(height, width, 3)`` RGB frame; ``width`` and ``height`` in 1..=MAX_FRAME_SIDE."""
    def world(self) -> tuple[list[tuple[float, float]], list[tuple[float, float]], list[list[float]]]:
        """Positions and velocities of every entity, comm states of every agent."""
    def colors(self) -> list[list[float]]: ...
    def set_world(
        self,
        pos: Sequence[tuple[float, float]],
        vel: Sequence[tuple[float, float]],
        comm: Sequence[Sequence[float]],
        goal_landmark: Optional[int] = None,
        key_landmark: Optional[int] = None,
        goal_b: Sequence[int] = ...,
    ) -> None: ...

class VecEnv:
    """A batch of environments stepped together (see ``pcmarl.mpe.VecEnv``)."""

    def __init__(
        self,
        scenario: str,
        num_envs: int,
        flavour: str = "mpe2",
        args: Sequence[tuple[str, str]] = ...,
        threads: int = 1,
        layout: str = "padded",
    ) -> None: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def agents(self) -> list[str]: ...
    @property
    def obs_dims(self) -> list[int]: ...
    @property
    def action_spaces(self) -> list[tuple[str, int]]: ...
    @property
    def continuous(self) -> bool: ...
    @property
    def max_cycles(self) -> Optional[int]: ...
    @property
    def layout(self) -> str: ...
    @property
    def threads(self) -> int: ...
    @property
    def observation_shape(self) -> list[int]: ...
    @property
    def action_shape(self) -> list[int]: ...
    def reset(
        self,
        seed: Optional[int] = None,
        seeds: Optional[Sequence[Optional[int]]] = None,
        mask: Optional[npt.NDArray[np.bool_]] = None,
    ) -> npt.NDArray[np.float32]: ...
    def step(
        self, actions: npt.NDArray[Any]
    ) -> tuple[
        npt.NDArray[np.float32],
        npt.NDArray[np.float64],
        npt.NDArray[np.bool_],
        npt.NDArray[np.bool_],
        Optional[npt.NDArray[np.float32]],
        npt.NDArray[np.bool_],
    ]: ...

# Training (pcmarl._trainer wraps these; see docs/python-training.md).
AgentSpec = tuple[str, int, str, int, Sequence[float], Sequence[float]]

def check_external(keys: dict[str, Any], environment: str, specs: Sequence[AgentSpec]) -> str: ...
def check_particle(keys: dict[str, Any]) -> str: ...
def train_external(
    env: Any,
    keys: dict[str, Any],
    environment: str,
    specs: Sequence[AgentSpec],
    spaces: str,
    helpers: Any,
    out: str,
    resume: bool,
    progress: bool,
    callback: Optional[Callable[[dict[str, Any]], Any]] = None,
) -> dict[str, Any]: ...
def train_particle(
    keys: dict[str, Any],
    agent_names: Sequence[str],
    out: str,
    resume: bool,
    progress: bool,
    callback: Optional[Callable[[dict[str, Any]], Any]] = None,
) -> dict[str, Any]: ...
def request_stop(signal: int) -> None: ...

class Policy:
    def __init__(self, path: str, seed: Optional[int] = None) -> None: ...
    @property
    def agents(self) -> list[str]: ...
    @property
    def obs_dims(self) -> list[int]: ...
    @property
    def action_dims(self) -> list[int]: ...
    @property
    def spaces(self) -> Optional[str]: ...
    @property
    def config(self) -> str: ...
    @property
    def episodes_trained(self) -> int: ...
    def act(self, obs: npt.NDArray[np.float32], deterministic: bool) -> npt.NDArray[np.float32]: ...
