#!/usr/bin/env python3
"""The smoothing study's two questions, from a report's metrics_runs.csv.

For every configuration of each scenario: the across-seed mean of the runs' mean return and of
their STD after episode 40,000, then
  - Table 3's question, PC >= MADDPG: the increase rate of the mean against MADDPG;
  - Table 5's question, does smoothing give the lowest STD: the STD reduction rate against
    MADDPG-3PC without smoothing ("wo/ps"), and against MADDPG;
each with a 95 % percentile-bootstrap interval (the seeds of the two configurations resampled
independently, 10,000 resamples, fixed seed), and a verdict: "yes" when the interval excludes 0
in the claimed direction, "no" when it excludes 0 the other way, "open" otherwise.

    python3 tools/smoothing_summary.py docs/results/smoothing/metrics_runs.csv > table.md

Standard library only.
"""

import csv
import random
import sys
from collections import defaultdict

RESAMPLES = 10_000


def mean(xs):
    return sum(xs) / len(xs)


def boot(a, b, stat, rng):
    """Percentile interval of stat(resample(a), resample(b))."""
    vals = []
    for _ in range(RESAMPLES):
        ra = [rng.choice(a) for _ in a]
        rb = [rng.choice(b) for _ in b]
        vals.append(stat(ra, rb))
    vals.sort()
    return vals[int(0.025 * RESAMPLES)], vals[int(0.975 * RESAMPLES) - 1]


def increase(pc, base):
    return 100.0 * (mean(pc) - mean(base)) / abs(mean(base))


def reduction(pc, base):
    return 100.0 * (mean(base) - mean(pc)) / mean(base)


def verdict(lo, hi):
    return "yes" if lo > 0 else ("no" if hi < 0 else "open")


def cell(a, b, stat, rng):
    if a is None or b is None:
        return "—"
    v = stat(a, b)
    if len(a) < 2 or len(b) < 2:
        return f"{v:+.1f} % (1 seed)"
    lo, hi = boot(a, b, stat, rng)
    return f"{v:+.1f} % [{lo:+.1f}, {hi:+.1f}] {verdict(lo, hi)}"


def main(path):
    runs = defaultdict(lambda: {"mean": [], "std": [], "seeds": []})
    order = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            if r["finished"] != "true":
                continue
            key = (r["scenario"], r["label"])
            if key not in runs:
                order.append(key)
            runs[key]["mean"].append(float(r["mean"]))
            runs[key]["std"].append(float(r["std"]))
            runs[key]["seeds"].append(r["seed"])
    # MADDPG and the unsmoothed MADDPG-3PC first, then the file's order.
    first = {"MADDPG": 0, "MADDPG-3PC wo/ps": 1}
    order.sort(key=lambda k: (k[0], first.get(k[1], 2)))
    rng = random.Random(12345)
    print(
        "| scenario | configuration | seeds | mean | STD | mean vs MADDPG | STD reduction vs wo/ps | STD reduction vs MADDPG |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for scenario, label in order:
        r = runs[(scenario, label)]
        base = runs.get((scenario, "MADDPG"))
        wops = runs.get((scenario, "MADDPG-3PC wo/ps"))
        is_base = label == "MADDPG"
        print(
            f"| {scenario} | {label} | {','.join(r['seeds'])} | {mean(r['mean']):.2f} | {mean(r['std']):.2f} | "
            f"{'—' if is_base else cell(r['mean'], base and base['mean'], increase, rng)} | "
            f"{'—' if label == 'MADDPG-3PC wo/ps' or is_base else cell(r['std'], wops and wops['std'], reduction, rng)} | "
            f"{'—' if is_base else cell(r['std'], base and base['std'], reduction, rng)} |"
        )


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
