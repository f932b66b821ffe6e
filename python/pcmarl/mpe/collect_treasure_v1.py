"""``collect_treasure_v1``: the Rust MPE's ``collect_treasure``, a drop-in for mpe2 1.2's ``mpe2.collect_treasure_v1``.

Collectors pick up treasures of a type and bring them to the deposit of that type.

Arguments and defaults (mpe2 1.2.0's; the conventions are in :mod:`pcmarl.mpe`)::

    collect_treasure_v1.parallel_env(num_collectors=6, num_deposits=2, num_treasures=6, max_cycles=25, continuous_actions=None, render_mode=None, dynamic_rescaling=True, benchmark_data=False, num_agent_neighbors=None, num_landmark_neighbors=None, radius=None, knn_mode="compact", flavour="mpe2")

The mpe2 flavour only: the original openai code has no such scenario.
"""

from __future__ import annotations

from pcmarl.mpe._env import MPEParallelEnv, aec_constructor, build

__all__ = ["env", "parallel_env", "raw_env"]


def parallel_env(
    num_collectors: int = 6,
    num_deposits: int = 2,
    num_treasures: int = 6,
    max_cycles: int = 25,
    continuous_actions: bool | None = None,
    render_mode: str | None = None,
    dynamic_rescaling: bool = True,
    benchmark_data: bool = False,
    num_agent_neighbors: int | None = None,
    num_landmark_neighbors: int | None = None,
    radius: float | None = None,
    knn_mode: str = "compact",
    flavour: str = "mpe2",
) -> MPEParallelEnv:
    """The parallel environment (PettingZoo ``ParallelEnv``); see the module docstring."""
    return build(__name__, locals(), parallel=True)


env = aec_constructor(parallel_env, wrap=True)
raw_env = aec_constructor(parallel_env, wrap=False)
