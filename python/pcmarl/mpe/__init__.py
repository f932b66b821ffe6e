"""The Rust MPE as PettingZoo environments (a drop-in for mpe2) and a vectorised batch API.

Switching from mpe2::

    from pcmarl.mpe import simple_spread_v3          # was: from mpe2 import simple_spread_v3
    env = simple_spread_v3.parallel_env(N=3, continuous_actions=True)

Modules, under both generations of mpe2's names: mpe2 1.2.0's collect_treasure_v1, simple_v3,
simple_adversary_v3, simple_crypto_v3, simple_formation_v2, simple_line_v2, simple_push_v3, simple_reference_v3, simple_speaker_listener_v4,
simple_spread_v4, simple_tag_v4, simple_world_comm_v3 (:data:`mpe_environments`, as
``mpe2.all_modules.mpe_environments``), and mpe2 1.1.1's simple_spread_v3, simple_tag_v3,
simple_formation_v1 and simple_line_v1 (:data:`mpe_environments_1_1`). Each is also registered with PettingZoo's registry as
``pcmarl/NAME`` (``pettingzoo.make("parallel", "pcmarl/simple_spread_v4")``). Batches: :class:`VecEnv`.

In every module, ``parallel_env(...)`` returns a :class:`pettingzoo.ParallelEnv`, ``env(...)`` the
AEC environment (wrapped in PettingZoo's ``OrderEnforcingWrapper``, as mpe2 wraps it) and
``raw_env(...)`` the AEC environment unwrapped, all with the arguments and defaults of the mpe2
version whose name they carry, plus ``flavour``. ``continuous_actions=None`` is the flavour's default (mpe2: ``Discrete`` actions,
openai: action vectors). ``flavour="openai"`` reproduces the original openai code of the MADDPG
papers. ``terminate_on_success`` works where mpe2 has it (simple_formation, simple_line,
simple_spread, simple_tag), and so do ``curriculum`` (simple_spread, simple_tag: the stage
methods ``advance_curriculum()``, ``set_curriculum_stage(n)`` and ``curriculum_stage`` on
``env.unwrapped``) and ``benchmark_data`` (every scenario, mpe2 flavour: each step's
``infos[agent]["benchmark_data"]``), and the partial observability of each version
(``num_agent_neighbors``, ``num_landmark_neighbors``; in 1.2's modules also ``radius`` and
``knn_mode``), checked as mpe2 checks it.
"""

from pcmarl.mpe import (
    collect_treasure_v1,
    simple_adversary_v3,
    simple_crypto_v3,
    simple_formation_v1,
    simple_formation_v2,
    simple_line_v1,
    simple_line_v2,
    simple_push_v3,
    simple_reference_v3,
    simple_speaker_listener_v4,
    simple_spread_v3,
    simple_spread_v4,
    simple_tag_v3,
    simple_tag_v4,
    simple_v3,
    simple_world_comm_v3,
)
from pcmarl.mpe._env import MPEAECEnv, MPEParallelEnv, ResetNeeded
from pcmarl.mpe._vec import VecEnv
from pcmarl.mpe.all_modules import mpe_environments, mpe_environments_1_1, register_environments

__all__ = [
    "MPEAECEnv",
    "MPEParallelEnv",
    "ResetNeeded",
    "VecEnv",
    "mpe_environments",
    "mpe_environments_1_1",
    "collect_treasure_v1",
    "register_environments",
    "simple_adversary_v3",
    "simple_crypto_v3",
    "simple_formation_v1",
    "simple_formation_v2",
    "simple_line_v1",
    "simple_line_v2",
    "simple_push_v3",
    "simple_reference_v3",
    "simple_speaker_listener_v4",
    "simple_spread_v3",
    "simple_spread_v4",
    "simple_tag_v3",
    "simple_tag_v4",
    "simple_v3",
    "simple_world_comm_v3",
]

register_environments()
