#!/usr/bin/env python3
"""Every claim of two reports side by side, as a Markdown table (stdout):

    python3 tools/claims_side_by_side.py docs/results/table3/claims.csv \
        docs/results/recommended/table3/claims.csv --names literal recommended

Rows are matched on (scenario, agents, claim, statement); a claim one report lacks is shown as —.
Values are percentages for rates and plain differences otherwise, with their 95 % intervals.
"""

import argparse
import csv


def load(path):
    with open(path, newline="", encoding="utf-8") as f:
        return {(r["scenario"], r["agents"], r["claim"], r["statement"]): r for r in csv.DictReader(f)}


def cell(r):
    if r is None:
        return "—"
    if not r["value"]:
        return r["verdict"]
    scale, unit = (100.0, "%") if "rate" in r["evidence"] else (1.0, "")
    v, lo, hi = (float(r[k]) * scale for k in ("value", "lo", "hi"))
    return f"{r['verdict']}: {v:+.1f}{unit} [{lo:+.1f}, {hi:+.1f}]"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--names", nargs=2, default=["first", "second"])
    args = ap.parse_args()
    a, b = load(args.a), load(args.b)
    keys = sorted(set(a) | set(b), key=lambda k: (k[0], k[1], k[2], k[3]))
    print(f"| scenario | claim | {args.names[0]} | {args.names[1]} |")
    print("|---|---|---|---|")
    for k in keys:
        scenario = k[0] + (f" ({k[1]} agents)" if k[1] else "")
        print(f"| {scenario} | ({k[2]}) {k[3]} | {cell(a.get(k))} | {cell(b.get(k))} |")


if __name__ == "__main__":
    main()
