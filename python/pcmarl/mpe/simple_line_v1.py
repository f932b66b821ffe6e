"""``simple_line_v1``: the Rust MPE's ``simple_line``, a drop-in for mpe2 1.1.1's ``mpe2.simple_line_v1``.

N agents spread evenly along a line between two landmarks (optimal assignment of agents to the line's points).

Arguments and defaults (mpe2 1.1.1's; the conventions are in :mod:`pcmarl.mpe`)::

    simple_line_v1.parallel_env(N=4, max_cycles=25, continuous_actions=None, render_mode=None, dynamic_rescaling=True, benchmark_data=False, terminate_on_success=False, flavour="mpe2")

The mpe2 flavour only: the original openai code has no such scenario. As in mpe2 1.1.1, the
time limit comes first: with ``terminate_on_success``, an episode whose success comes on its
last cycle ends as a truncation (:mod:`pcmarl.mpe.simple_line_v2`, 1.2.0's, ends it as a
termination); otherwise the two modules are the same environment.
"""

from __future__ import annotations

from pcmarl.mpe._env import MPEParallelEnv, aec_constructor, build

__all__ = ["env", "parallel_env", "raw_env"]


def parallel_env(
    N: int = 4,
    max_cycles: int = 25,
    continuous_actions: bool | None = None,
    render_mode: str | None = None,
    dynamic_rescaling: bool = True,
    benchmark_data: bool = False,
    terminate_on_success: bool = False,
    flavour: str = "mpe2",
) -> MPEParallelEnv:
    """The parallel environment (PettingZoo ``ParallelEnv``); see the module docstring."""
    return build(__name__, locals(), parallel=True)


env = aec_constructor(parallel_env, wrap=True)
raw_env = aec_constructor(parallel_env, wrap=False)
