"""Every module of :mod:`pcmarl.mpe` by its mpe2 name, as ``mpe2.all_modules``.

:data:`mpe_environments` holds mpe2 1.2.0's twelve names (``mpe/simple_spread_v4``, …); :data:`mpe_environments_1_1` the names mpe2 1.1.1 had and 1.2.0
dropped (``mpe/simple_spread_v3``, ``mpe/simple_tag_v3``, ``mpe/simple_formation_v1`` and
``mpe/simple_line_v1``; the last two end an episode whose success comes on its last cycle as a
truncation, as 1.1.1 does). Both generations are registered with
PettingZoo's registry as ``pcmarl/NAME`` by :func:`register_environments` (called on import).
"""

from __future__ import annotations

import warnings
from types import ModuleType

import pettingzoo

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

__all__ = ["mpe_environments", "mpe_environments_1_1", "register_environments"]

#: mpe2 1.2.0's module names mapped to the modules (``mpe2.all_modules.mpe_environments``).
mpe_environments: dict[str, ModuleType] = {
    "mpe/collect_treasure_v1": collect_treasure_v1,
    "mpe/simple_v3": simple_v3,
    "mpe/simple_adversary_v3": simple_adversary_v3,
    "mpe/simple_crypto_v3": simple_crypto_v3,
    "mpe/simple_formation_v2": simple_formation_v2,
    "mpe/simple_line_v2": simple_line_v2,
    "mpe/simple_push_v3": simple_push_v3,
    "mpe/simple_reference_v3": simple_reference_v3,
    "mpe/simple_speaker_listener_v4": simple_speaker_listener_v4,
    "mpe/simple_spread_v4": simple_spread_v4,
    "mpe/simple_tag_v4": simple_tag_v4,
    "mpe/simple_world_comm_v3": simple_world_comm_v3,
}

#: mpe2 1.1.1's names that 1.2.0 renamed, mapped to the modules that keep 1.1.1's behaviour.
mpe_environments_1_1: dict[str, ModuleType] = {
    "mpe/simple_spread_v3": simple_spread_v3,
    "mpe/simple_tag_v3": simple_tag_v3,
    "mpe/simple_formation_v1": simple_formation_v1,
    "mpe/simple_line_v1": simple_line_v1,
}


def register_environments() -> None:
    """Registers every module with PettingZoo's registry (where the installed PettingZoo has
    one) as ``pcmarl/NAME``, both APIs: ``pettingzoo.make("aec", "pcmarl/simple_tag_v4")``. The
    ``pcmarl/`` namespace keeps mpe2's own ``mpe/…`` registrations intact beside them."""
    register = getattr(pettingzoo, "register", None)
    if register is None:
        return
    with warnings.catch_warnings():
        # A second import of the package registers the same entries again.
        warnings.filterwarnings("ignore", message="Overriding environment")
        for key, module in {**mpe_environments, **mpe_environments_1_1}.items():
            env_id = "pcmarl/" + key.split("/", 1)[1]
            register("aec", env_id, module.env)
            register("parallel", env_id, module.parallel_env)
