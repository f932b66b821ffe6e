"""``simple_speaker_listener_v4``: the Rust MPE's ``simple_speaker_listener``, a drop-in for ``mpe2.simple_speaker_listener_v4``.

A static speaker tells a listener which landmark to go to.

Arguments and defaults (mpe2 1.1.1's; the conventions are in :mod:`pcmarl.mpe`)::

    simple_speaker_listener_v4.parallel_env(max_cycles=25, continuous_actions=None, render_mode=None, dynamic_rescaling=True, benchmark_data=False, flavour="mpe2")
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
    flavour: str = "mpe2",
) -> MPEParallelEnv:
    """The parallel environment (PettingZoo ``ParallelEnv``); see the module docstring."""
    return build(__name__, locals(), parallel=True)


env = aec_constructor(parallel_env, wrap=True)
raw_env = aec_constructor(parallel_env, wrap=False)
