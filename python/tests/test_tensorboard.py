"""`pcmarl train --tensorboard` writes event files that TensorBoard's own reader loads, with the
returns of episodes.csv (as float32) at step = the episode's number."""

from __future__ import annotations

import csv
import os
import subprocess

import numpy as np
import pytest

from conftest import ROOT

event_accumulator = pytest.importorskip(
    "tensorboard.backend.event_processing.event_accumulator",
    reason="tensorboard is not installed (python/requirements-test.txt lists it)",
)


def pcmarl_binary() -> str:
    """The `pcmarl` binary that cargo built (PCMARL_BIN, else target/debug, else target/release),
    or a skip saying why there is none that knows --tensorboard."""
    candidates = [os.environ.get("PCMARL_BIN")] if os.environ.get("PCMARL_BIN") else [
        os.path.join(ROOT, "target", profile, "pcmarl") for profile in ("debug", "release")
    ]
    for path in candidates:
        if os.access(path, os.X_OK):
            help_text = subprocess.run(
                [path, "train", "--help"], capture_output=True, text=True, check=False
            ).stdout
            if "--tensorboard" in help_text:
                return path
    pytest.skip(
        f"no pcmarl binary with --tensorboard among {candidates}: "
        "build it first with `cargo build -p pcmarl` (scripts/test.sh runs the Rust tests first)"
    )


def test_tensorboard_reads_the_returns_of_episodes_csv(tmp_path):
    run = tmp_path / "run"
    subprocess.run(
        [
            pcmarl_binary(), "train", "--quiet", "--critics", "2", "--batch", "32",
            "--buffer", "4000", "--hidden", "32,32", "--checkpoint-every", "20",
            "--threads", "1", "--tensorboard", "--diagnostics-every", "20",
            "--episodes", "60", "--out", str(run),
        ],
        check=True,
    )
    acc = event_accumulator.EventAccumulator(
        str(run / "tb"), size_guidance={event_accumulator.SCALARS: 0}
    )
    acc.Reload()
    tags = acc.Tags()["scalars"]
    for tag in ("return/all", "return/agent_0", "return/good", "task/min_dist",
                "agent/agent_0/critic_loss", "speed/episodes_per_sec"):
        assert tag in tags, (tag, tags)

    with open(run / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 60
    logged = [(int(r["episode"]), float(np.float32(r["return_all"]))) for r in rows]
    read = [(e.step, e.value) for e in acc.Scalars("return/all")]
    assert read == logged
    assert [e.step for e in acc.Scalars("speed/episodes_per_sec")] == [19, 39, 59]
