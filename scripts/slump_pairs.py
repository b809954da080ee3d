#!/usr/bin/env python3
"""Slumps paired by seed across a study's arms: which seeds slump in which arm, and the paired tests.

    /usr/bin/python3 scripts/slump_pairs.py STUDY_DIR [--level -300] [--drop 100] [--arms A,B,...] [--out FILE.md]

Per run it applies `ddpg study report`'s fixed slump rule (slump_rule.py, statistics.h find_slumps: once a
test mean has reached LEVEL, a mean below LEVEL - DROP begins a slump) to the noise-free test means of eval.csv and to the
10-episode moving mean of the training returns (episodes.csv), the same two readings as slump_rules.csv;
the per-arm counts therefore equal the report's. Then, over the seeds every arm finished:
  - exact McNemar tests of the first arm against each other arm (two-sided binomial on the discordant
    seeds), Holm-adjusted over those comparisons;
  - a paired trend test across the arms in the order given (a dose order): T = sum over seeds and arms of
    position x slumped, its null drawn by permuting each seed's indicators among the arms (Monte Carlo,
    200,000 draws, fixed seed), one-sided for fewer slumps further along the order.
Written as Markdown to stdout (and --out)."""
import argparse
import csv
import math
import os
import random
import sys

from slump_rule import fixed_rule, test_means

TRAINING_WINDOW = 10  # kTrainingSlumpWindow in study_report.h


def training_points(episodes_csv):
    with open(episodes_csv) as f:
        returns = [float(row["return"]) for row in csv.DictReader(f)]
    w = TRAINING_WINDOW
    return [(end, sum(returns[end - w:end]) / w) for end in range(w, len(returns) + 1)]


def mcnemar_exact(only_a, only_b):
    """Two-sided exact McNemar: binomial(n, 1/2) on the discordant pairs."""
    n = only_a + only_b
    if n == 0:
        return 1.0
    k = min(only_a, only_b)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def holm(p):
    order = sorted(range(len(p)), key=lambda i: p[i])
    adjusted, running = [0.0] * len(p), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[i]))
        adjusted[i] = running
    return adjusted


def trend_test(rows, draws=200000, seed=12345):
    """rows: per seed, 0/1 per arm in dose order. One-sided p of T <= observed under within-seed permutation."""
    rng = random.Random(seed)
    observed = sum(j * x for r in rows for j, x in enumerate(r))
    hits = 0
    for _ in range(draws):
        t = 0
        for r in rows:
            perm = r[:]
            rng.shuffle(perm)
            t += sum(j * x for j, x in enumerate(perm))
        hits += t <= observed
    return observed, (hits + 1) / (draws + 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study")
    ap.add_argument("--level", type=float, default=-300)
    ap.add_argument("--drop", type=float, default=100)
    ap.add_argument("--arms", help="comma-separated arm names in dose order (default: every arm, sorted)")
    ap.add_argument("--out")
    args = ap.parse_args()
    runs_dir = os.path.join(args.study, "runs")
    if not os.path.isdir(runs_dir):
        sys.exit(f"slump_pairs.py: {args.study} is not a study directory (no runs/)")
    arms = args.arms.split(",") if args.arms else sorted(os.listdir(runs_dir))
    readings = {"test": {}, "training": {}}
    for arm in arms:
        d = os.path.join(runs_dir, arm)
        if not os.path.isdir(d):
            sys.exit(f"slump_pairs.py: no arm {arm} in {runs_dir}")
        for s in os.listdir(d):
            run = os.path.join(d, s)
            if not os.path.exists(os.path.join(run, "summary.json")):
                continue  # unfinished
            seed = int(s.removeprefix("seed"))
            readings["test"][(arm, seed)] = len(fixed_rule(test_means(run), args.level, args.drop)[1])
            readings["training"][(arm, seed)] = len(
                fixed_rule(training_points(os.path.join(run, "episodes.csv")), args.level, args.drop)[1])
    seeds = sorted(set.intersection(*[{s for (a, s) in readings["test"] if a == arm} for arm in arms]))
    lines = [f"# Slumps paired by seed: {os.path.basename(os.path.normpath(args.study))}", "",
             f"Fixed rule: once a mean reached {args.level:g}, a mean below {args.level - args.drop:g} begins a slump; "
             f"{len(seeds)} seeds finished in every arm ({', '.join(map(str, seeds))}). Arms in the order given; "
             "McNemar compares the first arm with each other, Holm-adjusted over those; the trend test asks "
             "whether slumps get rarer along the order (one-sided, within-seed permutations).", ""]
    for reading, label in (("test", "noise-free test means"), ("training", f"{TRAINING_WINDOW}-episode moving mean of the training returns")):
        flags = {(a, s): int(readings[reading][(a, s)] > 0) for a in arms for s in seeds}
        lines += [f"## On the {label}", "", "| arm | seeds that slump | slumps begun |", "| --- | --- | --- |"]
        for a in arms:
            lines.append(f"| {a} | {sum(flags[(a, s)] for s in seeds)} of {len(seeds)} | "
                         f"{sum(readings[reading][(a, s)] for s in seeds)} |")
        first = arms[0]
        tests = []
        for b in arms[1:]:
            only_a = sum(flags[(first, s)] and not flags[(b, s)] for s in seeds)
            only_b = sum(flags[(b, s)] and not flags[(first, s)] for s in seeds)
            both = sum(flags[(first, s)] and flags[(b, s)] for s in seeds)
            tests.append((b, only_a, only_b, both, mcnemar_exact(only_a, only_b)))
        adjusted = holm([t[4] for t in tests])
        lines += ["", f"| {first} against | slump only in {first} | only in the other | in both | exact McNemar p | Holm p |",
                  "| --- | --- | --- | --- | --- | --- |"]
        for (b, only_a, only_b, both, p), ph in zip(tests, adjusted):
            lines.append(f"| {b} | {only_a} | {only_b} | {both} | {p:.4f} | {ph:.4f} |")
        t, p = trend_test([[flags[(a, s)] for a in arms] for s in seeds])
        lines += ["", f"Trend along the order: T = {t} (sum of position x slumped), one-sided permutation p = {p:.4f}.", ""]
        lines += ["Per seed (1 = slumps), arms in order: " +
                  "; ".join(f"{s}: {''.join(str(flags[(a, s)]) for a in arms)}" for s in seeds), ""]
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
