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

Several files may be given (a run found in two, by its `dir`, counts once); `--relabel OLD=NEW`
renames a configuration (e.g. Table 3's `MADDPG-3PC` to the study's `3PC ς0.2 λ0.5`),
`--keep LABEL` (repeatable) keeps only the configurations named, after renaming, in that order,
`--scenario NAME` (repeatable) only those scenarios, and `--versus LABEL` adds two columns
comparing every configuration with that one:

    python3 tools/smoothing_summary.py docs/results/table3/metrics_runs.csv \
        docs/results/table5/metrics_runs.csv docs/results/smoothing/scenarios/metrics_runs.csv \
        --scenario simple_tag --scenario simple_adversary \
        --relabel "MADDPG-3PC=3PC ς0.2 λ0.5" --keep MADDPG --keep "MADDPG-3PC wo/ps" ...

Standard library only.
"""

import argparse
import csv
import random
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


def main(paths, relabel, keep, scenarios, versus):
    runs = defaultdict(lambda: {"mean": [], "std": [], "seeds": []})
    order = []
    seen = set()
    for path in paths:
        with open(path, newline="") as f:
            for r in csv.DictReader(f):
                if r["finished"] != "true" or r["dir"] in seen:
                    continue
                seen.add(r["dir"])
                label = relabel.get(r["label"], r["label"])
                if (keep and label not in keep) or (scenarios and r["scenario"] not in scenarios):
                    continue
                key = (r["scenario"], label)
                if key not in runs:
                    order.append(key)
                runs[key]["mean"].append(float(r["mean"]))
                runs[key]["std"].append(float(r["std"]))
                runs[key]["seeds"].append(r["seed"])
    for r in runs.values():
        by_seed = sorted(zip(r["seeds"], r["mean"], r["std"]), key=lambda t: int(t[0]))
        r["seeds"] = [t[0] for t in by_seed]
        r["mean"] = [t[1] for t in by_seed]
        r["std"] = [t[2] for t in by_seed]
    # MADDPG and the unsmoothed MADDPG-3PC first, then the file's order.
    first = {"MADDPG": 0, "MADDPG-3PC wo/ps": 1}
    position = {label: i for i, label in enumerate(keep)}
    order.sort(key=lambda k: (k[0], first.get(k[1], 2), position.get(k[1], 0)))
    rng = random.Random(12345)
    extra = f" mean vs {versus} | STD reduction vs {versus} |" if versus else ""
    print(
        "| scenario | configuration | seeds | mean | STD | mean vs MADDPG | STD reduction vs wo/ps | STD reduction vs MADDPG |"
        + extra
    )
    print("|---|---|---|---|---|---|---|---|" + ("---|---|" if versus else ""))
    for scenario, label in order:
        r = runs[(scenario, label)]
        base = runs.get((scenario, "MADDPG"))
        wops = runs.get((scenario, "MADDPG-3PC wo/ps"))
        is_base = label == "MADDPG"
        line = (
            f"| {scenario} | {label} | {','.join(r['seeds'])} | {mean(r['mean']):.2f} | {mean(r['std']):.2f} | "
            f"{'—' if is_base else cell(r['mean'], base and base['mean'], increase, rng)} | "
            f"{'—' if label == 'MADDPG-3PC wo/ps' or is_base else cell(r['std'], wops and wops['std'], reduction, rng)} | "
            f"{'—' if is_base else cell(r['std'], base and base['std'], reduction, rng)} |"
        )
        if versus:
            other = runs.get((scenario, versus))
            if label == versus:
                line += " — | — |"
            else:
                line += (
                    f" {cell(r['mean'], other and other['mean'], increase, rng)} |"
                    f" {cell(r['std'], other and other['std'], reduction, rng)} |"
                )
        print(line)


def relabelling(text):
    old, sep, new = text.partition("=")
    if not sep or not old or not new:
        raise argparse.ArgumentTypeError(f"expected OLD=NEW, got {text!r}")
    return old, new


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog="See the module docstring for examples.",
    )
    parser.add_argument("metrics_runs", nargs="+", help="metrics_runs.csv files of reports")
    parser.add_argument("--relabel", type=relabelling, action="append", default=[], metavar="OLD=NEW")
    parser.add_argument("--keep", action="append", default=[], metavar="LABEL")
    parser.add_argument("--scenario", action="append", default=[], metavar="NAME")
    parser.add_argument(
        "--versus",
        metavar="LABEL",
        help="add the mean's increase and the STD's reduction against this configuration",
    )
    args = parser.parse_args()
    main(args.metrics_runs, dict(args.relabel), args.keep, args.scenario, args.versus)
