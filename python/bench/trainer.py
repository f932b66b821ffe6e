"""Speed of pcmarl.Trainer against pcmarl train, in one run (a benchmark, not a test).

    python python/bench/trainer.py [--episodes 2000] [--repeats 2] [--pcmarl target/release/pcmarl]

Trains the same MADDPG-3PC run on simple_spread (paper settings, one thread) three ways,
alternating them `--repeats` times so that the shared machine's drift falls on all alike:

- `pcmarl train --flavour mpe2` (the command line);
- `pcmarl.Trainer` on `pcmarl.mpe`'s environment (stepped in Rust: the goal is the command
  line's wall time within 5 %);
- `pcmarl.Trainer` on mpe2's own environment, stepped through Python (the goal: the
  environment's own stepping at least 70 % of the wall time).

Prints each run's wall time, episodes/s and the split between the environment and the learner
(summary.json's `timing`), then the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pcmarl
from mpe2 import simple_spread_v3 as mpe2_spread
from pcmarl.mpe import simple_spread_v3 as our_spread

ROOT = Path(__file__).resolve().parents[2]
ARGS = dict(N=3, local_ratio=0.5, max_cycles=25, continuous_actions=True)


def timing(out: Path) -> dict:
    s = json.loads((out / "summary.json").read_text())
    return dict(s["timing"], episodes_per_sec=s["episodes_per_sec"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--pcmarl", default=str(ROOT / "target" / "release" / "pcmarl"))
    a = ap.parse_args()
    keys = dict(episodes=a.episodes, threads=1, seed=1, checkpoint_every=max(1, a.episodes))
    results: dict[str, list[dict]] = {"cli": [], "trainer_rust": [], "trainer_mpe2": []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        rust_trainer = pcmarl.Trainer(our_spread.parallel_env(**ARGS), "maddpg-3pc", **keys)
        config = tmp / "config.toml"
        config.write_text(rust_trainer.config_toml)
        for k in range(a.repeats):
            out = tmp / f"cli{k}"
            t = time.perf_counter()
            subprocess.run([a.pcmarl, "train", "--config", str(config), "--out", str(out)], check=True, capture_output=True)
            results["cli"].append(dict(timing(out), outer_s=time.perf_counter() - t))
            out = tmp / f"rust{k}"
            t = time.perf_counter()
            pcmarl.Trainer(our_spread.parallel_env(**ARGS), "maddpg-3pc", **keys).train(out=out, progress=False)
            results["trainer_rust"].append(dict(timing(out), outer_s=time.perf_counter() - t))
            out = tmp / f"mpe2{k}"
            t = time.perf_counter()
            pcmarl.Trainer(mpe2_spread.parallel_env(**ARGS), "maddpg-3pc", **keys).train(out=out, progress=False)
            results["trainer_mpe2"].append(dict(timing(out), outer_s=time.perf_counter() - t))
    print(f"simple_spread, MADDPG-3PC, {a.episodes} episodes, one thread, {a.repeats} alternations")
    print(f"{'run':14} {'wall s':>8} {'ep/s':>8} {'env s':>8} {'env %':>6} {'update s':>9}")
    for name, rows in results.items():
        for r in rows:
            print(f"{name:14} {r['outer_s']:8.2f} {r['episodes_per_sec']:8.1f} {r['env_s']:8.2f} "
                  f"{100 * r['env_s'] / r['wall_s']:5.1f}% {r['update_s']:9.2f}")
    cli = statistics.median(r["outer_s"] for r in results["cli"])
    rust = statistics.median(r["outer_s"] for r in results["trainer_rust"])
    m = results["trainer_mpe2"]
    env_share = statistics.median(r["env_s"] / r["wall_s"] for r in m)
    print(f"Trainer on pcmarl.mpe / pcmarl train (wall, medians): {rust / cli:.3f}")
    print(f"Trainer on mpe2: the environment's share of the wall time (median): {100 * env_share:.1f} %")
    json.dump(results, sys.stdout if os.environ.get("BENCH_JSON") else open(os.devnull, "w"))


if __name__ == "__main__":
    main()
