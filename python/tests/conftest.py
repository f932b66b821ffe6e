"""Shared lists and helpers of the pcmarl Python tests."""

from __future__ import annotations

import importlib
import os

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

#: mpe2's module names of the nine scenarios.
MODULES = [
    "simple_v3",
    "simple_adversary_v3",
    "simple_crypto_v3",
    "simple_push_v3",
    "simple_reference_v3",
    "simple_speaker_listener_v4",
    "simple_spread_v3",
    "simple_tag_v3",
    "simple_world_comm_v3",
]

SCENARIO = {m: m.rsplit("_v", 1)[0] for m in MODULES}

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


def ours(module: str):
    return importlib.import_module(f"pcmarl.mpe.{module}")


def theirs(module: str):
    return importlib.import_module(f"mpe2.{module}")


def close_rewards(a: float, b: float) -> bool:
    """Rewards agree within 1e-12 relative (numpy's vectorised exp differs from libm by an ulp)."""
    return abs(a - b) <= 1e-12 * max(1.0, abs(b))


def assert_same_spaces(a, b, agents) -> None:
    for agent in agents:
        for sa, sb in ((a.observation_space(agent), b.observation_space(agent)),
                       (a.action_space(agent), b.action_space(agent))):
            assert type(sa) is type(sb), (agent, sa, sb)
            assert sa == sb, (agent, sa, sb)
            assert sa.dtype == sb.dtype, (agent, sa.dtype, sb.dtype)
            assert sa.shape == sb.shape
            if hasattr(sb, "low"):
                assert np.array_equal(sa.low, sb.low) and np.array_equal(sa.high, sb.high)
                assert sa.low.dtype == sb.low.dtype
