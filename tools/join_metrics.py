#!/usr/bin/env python3
"""Join the per-run rows of several reports into one `metrics_runs.csv`.

A report built from that file (`pcmarl report DIR --out OUT`, DIR holding only the joined
metrics_runs.csv) has the tables, claims and statistics of every run taken, for runs whose
directories are gone but whose reports are committed. Each `--take` names a committed
metrics_runs.csv, the rows to take from it and, optionally, the label they get:

    python3 tools/join_metrics.py --experiment table3 --out joined/metrics_runs.csv \
        --take 'docs/results/table3/metrics_runs.csv|simple_spread|MADDPG' \
        --take 'docs/results/smoothing/metrics_runs.csv|simple_spread|3PC simplex ς0.2|MADDPG-3PC'

`--take FILE|SCENARIO|LABEL[|NEW LABEL]` (or `--maybe`, which may match nothing): rows of FILE whose scenario and label match (`*`
matches any), relabelled; unfinished runs are left out. Every row's `experiment` becomes `--experiment`. Two rows of one
scenario, agent count, label and seed are refused (a run taken twice is not a second seed), and
so are files whose columns differ. The output is written whole or not at all.
"""

import argparse
import csv
import os
import sys
import tempfile


def parse_take(text):
    parts = text.split("|")
    if len(parts) not in (3, 4) or not all(parts):
        raise SystemExit(
            f"error: --take {text!r}: expected FILE|SCENARIO|LABEL or FILE|SCENARIO|LABEL|NEW LABEL"
        )
    path, scenario, label = parts[:3]
    return path, scenario, label, parts[3] if len(parts) == 4 else None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--take", action="append", required=True, type=parse_take,
                    metavar="FILE|SCENARIO|LABEL[|NEW]")
    ap.add_argument("--maybe", action="append", default=[], type=parse_take,
                    metavar="FILE|SCENARIO|LABEL[|NEW]",
                    help="as --take, but matching no (finished) row is not an error")
    ap.add_argument("--experiment", required=True, help="the experiment name of every row")
    ap.add_argument("--out", required=True, help="the joined metrics_runs.csv to write")
    args = ap.parse_args(argv)

    header = None
    rows = []
    seen = {}
    takes = [(t, True) for t in args.take] + [(t, False) for t in args.maybe]
    for (path, scenario, label, new_label), required in takes:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if header is None:
                header = reader.fieldnames
            elif reader.fieldnames != header:
                raise SystemExit(f"error: {path} has other columns than the files before it")
            taken = 0
            for row in reader:
                if scenario not in ("*", row["scenario"]) or label not in ("*", row["label"]):
                    continue
                if row["finished"] != "true":
                    continue
                row = dict(row, experiment=args.experiment)
                if new_label:
                    row["label"] = new_label
                key = (row["scenario"], row["agents"], row["label"], row["seed"])
                if key in seen:
                    raise SystemExit(
                        f"error: {key} is taken twice ({seen[key]} and {path}); take each run once"
                    )
                seen[key] = path
                rows.append(row)
                taken += 1
        if taken == 0 and required:
            raise SystemExit(f"error: --take {path}|{scenario}|{label} matched no row")
    rows.sort(key=lambda r: (r["scenario"], r["agents"], r["label"], int(r["seed"])))
    out_dir = os.path.dirname(os.path.abspath(args.out))
    os.makedirs(out_dir, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=".metrics_runs.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=header, lineterminator="\n")
            w.writeheader()
            w.writerows(rows)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, args.out)
    except BaseException:
        os.unlink(tmp)
        raise
    print(f"{args.out}: {len(rows)} runs", file=sys.stderr)


if __name__ == "__main__":
    main()
