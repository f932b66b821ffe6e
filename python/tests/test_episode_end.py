"""Where an episode ends when success comes on its last cycle: mpe2 1.1.1's simple_line_v1 and
simple_formation_v1 check the time limit first (a truncation), 1.2.0's _v2 modules check success
first (a termination). Ours, live against the installed mpe2 1.1.1, in both APIs."""

from __future__ import annotations

import numpy as np
import pytest
from mpe2 import simple_line_v1 as mpe2_line_v1

from pcmarl.mpe import simple_formation_v1, simple_formation_v2, simple_line_v1, simple_line_v2

# Seed 3 with the controller below reaches the line (both agents within 0.05 of their points)
# on its 21st step.
SEED, SUCCESS = 3, 21


def controller(obs: np.ndarray, i: int) -> int:
    """Agent i of simple_line (N = 2) walks to landmark i, braking with its velocity."""
    rel = obs[4 + 2 * i : 6 + 2 * i] - 0.6 * obs[0:2]
    if np.abs(rel).max() < 0.01:
        return 0
    if abs(rel[0]) >= abs(rel[1]):
        return 2 if rel[0] > 0 else 1
    return 4 if rel[1] > 0 else 3


def parallel_ends(module, max_cycles: int) -> list[tuple[bool, bool]]:
    env = module.parallel_env(N=2, terminate_on_success=True, max_cycles=max_cycles)
    obs, _ = env.reset(seed=SEED)
    ends = []
    while env.agents:
        obs, _, term, trunc, _ = env.step({a: controller(obs[a], i) for i, a in enumerate(env.agents)})
        assert len(set(term.values())) == 1 and len(set(trunc.values())) == 1
        ends.append((term["agent_0"], trunc["agent_0"]))
    return ends


def aec_ends(module, max_cycles: int) -> list[tuple[bool, bool]]:
    env = module.env(N=2, terminate_on_success=True, max_cycles=max_cycles)
    env.reset(seed=SEED)
    ends, index = [], {a: i for i, a in enumerate(env.possible_agents)}
    for agent in env.agent_iter():
        obs, _, term, trunc, _ = env.last()
        ends.append((term, trunc))
        env.step(None if term or trunc else controller(obs, index[agent]))
    return ends


@pytest.mark.parametrize("max_cycles", [SUCCESS - 6, SUCCESS, SUCCESS + 9])
@pytest.mark.parametrize("ends", [parallel_ends, aec_ends])
def test_v1_ends_as_mpe2_1_1_1_and_v2_as_1_2(ends, max_cycles):
    want = ends(mpe2_line_v1, max_cycles)
    assert ends(simple_line_v1, max_cycles) == want
    v2 = ends(simple_line_v2, max_cycles)
    if max_cycles == SUCCESS:
        # The end (each agent's last turn, in the AEC API): 1.1.1 truncates, 1.2.0 terminates;
        # everything before it is the same.
        running = [e for e in want if e == (False, False)]
        end = len(running)
        assert want[end:] == [(False, True)] * (len(want) - end) and len(want) > end
        assert v2[:end] == running and v2[end:] == [(True, False)] * (len(want) - end)
    else:
        assert v2 == want
        assert want[-1] == ((True, False) if max_cycles > SUCCESS else (False, True))


def test_formation_v1_is_v2_with_the_time_limit_first():
    assert simple_formation_v1.parallel_env().metadata["name"] == "simple_formation_v1"
    assert simple_formation_v1.parallel_env()._limit_first
    assert not simple_formation_v2.parallel_env()._limit_first
