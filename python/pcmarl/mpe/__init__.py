"""The Rust MPE as PettingZoo environments (a drop-in for mpe2) and a vectorised batch API.

Switching from mpe2::

    from pcmarl.mpe import simple_spread_v3          # was: from mpe2 import simple_spread_v3
    env = simple_spread_v3.parallel_env(N=3, continuous_actions=True)

Modules (mpe2's names): simple_v3, simple_adversary_v3, simple_crypto_v3, simple_push_v3,
simple_reference_v3, simple_speaker_listener_v4, simple_spread_v3, simple_tag_v3,
simple_world_comm_v3. Batches: :class:`VecEnv`.
"""

from pcmarl.mpe import (
    simple_adversary_v3,
    simple_crypto_v3,
    simple_push_v3,
    simple_reference_v3,
    simple_speaker_listener_v4,
    simple_spread_v3,
    simple_tag_v3,
    simple_v3,
    simple_world_comm_v3,
)
from pcmarl.mpe._env import MPEAECEnv, MPEParallelEnv
from pcmarl.mpe._vec import VecEnv

#: mpe2's module names mapped to the modules, as ``mpe2.all_modules.mpe_environments``.
mpe_environments = {
    "mpe/simple_v3": simple_v3,
    "mpe/simple_adversary_v3": simple_adversary_v3,
    "mpe/simple_crypto_v3": simple_crypto_v3,
    "mpe/simple_push_v3": simple_push_v3,
    "mpe/simple_reference_v3": simple_reference_v3,
    "mpe/simple_speaker_listener_v4": simple_speaker_listener_v4,
    "mpe/simple_spread_v3": simple_spread_v3,
    "mpe/simple_tag_v3": simple_tag_v3,
    "mpe/simple_world_comm_v3": simple_world_comm_v3,
}

__all__ = [
    "MPEAECEnv",
    "MPEParallelEnv",
    "VecEnv",
    "mpe_environments",
    "simple_adversary_v3",
    "simple_crypto_v3",
    "simple_push_v3",
    "simple_reference_v3",
    "simple_speaker_listener_v4",
    "simple_spread_v3",
    "simple_tag_v3",
    "simple_v3",
    "simple_world_comm_v3",
]
