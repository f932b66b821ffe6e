"""Where an episode ends when success comes on its last cycle (``terminate_on_success``): mpe2
1.1.1 checks the time limit first (a truncation) and 1.2.0 checks success first (a termination),
in every scenario that has the option. Ours, live against the installed mpe2 1.1.1 in both APIs:
1.1.1's modules (simple_line_v1, simple_formation_v1, simple_spread_v3, simple_tag_v3) end as it
does, 1.2.0's (the _v2 and _v4 modules) end the same episodes with 1.2.0's order."""

from __future__ import annotations

import importlib
import numpy as np
import pytest

import pcmarl.mpe as ours


def theirs(name: str):
    """mpe2 1.1.1's module `name`."""
    return importlib.import_module(f"mpe2.{name}")


def walk(rel: np.ndarray, vel: np.ndarray) -> int:
    """The Discrete move toward `rel`, braking with the velocity `vel` (0: stay)."""
    d = rel - 0.6 * vel
    if np.abs(d).max() < 0.01:
        return 0
    if abs(d[0]) >= abs(d[1]):
        return 2 if d[0] > 0 else 1
    return 4 if d[1] > 0 else 3


def line_controller(agent: str, obs: np.ndarray, i: int) -> int:
    """simple_line, N = 2: agent i walks to landmark i."""
    return walk(obs[4 + 2 * i : 6 + 2 * i], obs[0:2])


def spread_controller(agent: str, obs: np.ndarray, i: int) -> int:
    """simple_spread, N = 2: agent i walks to landmark i."""
    return walk(obs[4 + 2 * i : 6 + 2 * i], obs[0:2])


def tag_controller(agent: str, obs: np.ndarray, i: int) -> int:
    """simple_tag, one prey, two predators, no obstacles: the prey stays, the predators walk to it
    (its position is the last of the other agents' in a predator's observation)."""
    if not agent.startswith("adversary"):
        return 0
    return walk(obs[6:8], obs[0:2])


# (scenario, 1.1.1's module, 1.2.0's module, arguments, controller, seed, the step of success)
CASES = [
    ("simple_line", "simple_line_v1", "simple_line_v2", dict(N=2), line_controller, 3, 21),
    ("simple_spread", "simple_spread_v3", "simple_spread_v4", dict(N=2), spread_controller, 0, 25),
    ("simple_tag", "simple_tag_v3", "simple_tag_v4", dict(num_good=1, num_adversaries=2, num_obstacles=0), tag_controller, 0, 21),
]


def parallel_ends(module, kwargs, controller, seed, max_cycles) -> list[tuple[bool, bool]]:
    env = module.parallel_env(terminate_on_success=True, max_cycles=max_cycles, **kwargs)
    obs, _ = env.reset(seed=seed)
    index = {a: i for i, a in enumerate(env.possible_agents)}
    ends = []
    while env.agents:
        obs, _, term, trunc, _ = env.step({a: controller(a, obs[a], index[a]) for a in env.agents})
        assert len(set(term.values())) == 1 and len(set(trunc.values())) == 1
        ends.append((next(iter(term.values())), next(iter(trunc.values()))))
    return ends


def aec_ends(module, kwargs, controller, seed, max_cycles) -> list[tuple[bool, bool]]:
    env = module.env(terminate_on_success=True, max_cycles=max_cycles, **kwargs)
    env.reset(seed=seed)
    ends, index = [], {a: i for i, a in enumerate(env.possible_agents)}
    for agent in env.agent_iter():
        obs, _, term, trunc, _ = env.last()
        ends.append((term, trunc))
        env.step(None if term or trunc else controller(agent, obs, index[agent]))
    return ends


def success_step(case) -> int:
    """The step at which mpe2 1.1.1's episode succeeds, given a limit far beyond it."""
    _, old, _, kwargs, controller, seed, _ = case
    ends = parallel_ends(theirs(old), kwargs, controller, seed, 200)
    assert ends[-1] == (True, False), f"{old}: the controller does not succeed within 200 steps"
    return len(ends)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("ends", [parallel_ends, aec_ends])
def test_1_1_1_modules_end_as_mpe2_1_1_1_and_1_2_0_modules_with_its_order(ends, case):
    scenario, old, new, kwargs, controller, seed, expected = case
    success = success_step(case)
    assert success == expected
    for max_cycles in (success - 3, success, success + 4):
        want = ends(theirs(old), kwargs, controller, seed, max_cycles)
        assert ends(getattr(ours, old), kwargs, controller, seed, max_cycles) == want, (old, max_cycles)
        v12 = ends(getattr(ours, new), kwargs, controller, seed, max_cycles)
        running = [e for e in want if e == (False, False)]
        end = len(running)
        assert len(want) > end and v12[:end] == running and len(v12) == len(want)
        if max_cycles == success:
            # The end (each agent's last turn, in the AEC API): 1.1.1 truncates, 1.2.0 terminates.
            assert want[end:] == [(False, True)] * (len(want) - end)
            assert v12[end:] == [(True, False)] * (len(want) - end)
        else:
            assert v12 == want
            last = (True, False) if max_cycles > success else (False, True)
            assert want[end:] == [last] * (len(want) - end)


def test_formation_v1_is_v2_with_the_time_limit_first():
    assert ours.simple_formation_v1.parallel_env().metadata["name"] == "simple_formation_v1"
    assert ours.simple_formation_v1.parallel_env()._limit_first
    assert not ours.simple_formation_v2.parallel_env()._limit_first


def test_terminate_on_success_is_mpe2_only():
    with pytest.raises(ValueError, match="terminate_on_success"):
        ours.simple_spread_v3.parallel_env(terminate_on_success=True, flavour="openai")
