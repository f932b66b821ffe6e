"""``simple_push_v3``: the Rust MPE's ``simple_push``, a drop-in for ``mpe2.simple_push_v3``.

A good agent tries to reach its goal landmark; an adversary pushes it away.

Arguments and defaults (mpe2 1.2.0's, a superset of 1.1.1's; the conventions are in :mod:`pcmarl.mpe`)::

    simple_push_v3.parallel_env(max_cycles=25, continuous_actions=None, render_mode=None, dynamic_rescaling=True, benchmark_data=False, num_agent_neighbors=None, num_landmark_neighbors=None, radius=None, knn_mode="compact", flavour="mpe2")
"""

from __future__ import annotations

from pcmarl.mpe._env import MPEParallelEnv, aec_constructor, build

__all__ = ["env", "parallel_env", "raw_env"]


def parallel_env(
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
