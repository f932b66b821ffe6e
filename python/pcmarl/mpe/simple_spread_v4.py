"""``simple_spread_v4``: the Rust MPE's ``simple_spread``, a drop-in for mpe2 1.2's ``mpe2.simple_spread_v4``
(the same environment as :mod:`pcmarl.mpe.simple_spread_v3`, mpe2 1.1.1's name, at every option both have).

N agents cover N landmarks while avoiding collisions.

Arguments and defaults (mpe2 1.2.0's; the conventions are in :mod:`pcmarl.mpe`)::

    simple_spread_v4.parallel_env(N=3, local_ratio=0.5, max_cycles=25, continuous_actions=None, render_mode=None, dynamic_rescaling=True, benchmark_data=False, curriculum=False, terminate_on_success=False, num_agent_neighbors=None, num_landmark_neighbors=None, radius=None, knn_mode="compact", flavour="mpe2")
"""

from __future__ import annotations

from pcmarl.mpe._env import MPEParallelEnv, aec_constructor, build

__all__ = ["env", "parallel_env", "raw_env"]


def parallel_env(
    N: int = 3,
    local_ratio: float = 0.5,
    max_cycles: int = 25,
    continuous_actions: bool | None = None,
    render_mode: str | None = None,
    dynamic_rescaling: bool = True,
    benchmark_data: bool = False,
    curriculum: bool = False,
    terminate_on_success: bool = False,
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
