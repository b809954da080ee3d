#!/usr/bin/env python3
"""How much keep_best changes a study's results: every finished run's last policy (actor.pt) and its best
one (actor_best.pt, the policy of its best noise-free test mean) evaluated on held-out starts, paired.

  /usr/bin/python3 scripts/best_policy_effect.py STUDY_DIR [--ddpg build/ddpg] [--episodes 20] [--seed 777]

The best policy was chosen on the run's own test starts, so its own test mean flatters it; here both policies
play the same `--episodes` episodes from starts of another seed (`ddpg eval --seed`), none of them seen in
training's tests. Per arm: the mean held-out return of each, the paired difference (best - last) with a 95%
percentile-bootstrap interval over runs, and how many runs the best policy improved.
"""
import argparse
import json
import os
import re
import subprocess
import sys

import numpy as np


def held_out_mean(ddpg, policy, episodes, seed):
    r = subprocess.run([ddpg, "eval", "--policy", policy, "--episodes", str(episodes), "--seed", str(seed)],
                       capture_output=True, text=True, check=True)
    m = re.search(r"^mean\s+(-?[0-9.]+)", r.stdout, re.M)
    if not m:
        sys.exit(f"best_policy_effect.py: no mean in the output of ddpg eval --policy {policy}")
    return float(m.group(1))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("study_dir")
    ap.add_argument("--ddpg", default="build/ddpg")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=777)
    args = ap.parse_args()
    with open(os.path.join(args.study_dir, "stats.json")) as f:
        stats = json.load(f)
    rng = np.random.default_rng(2015)
    print(f"Held-out evaluation: {args.episodes} noise-free episodes from the starts of seed {args.seed}, the same "
          f"for both policies of a run.\n")
    print("| arm | runs | last policy (actor.pt) | best policy (actor_best.pt) | best - last [95% CI] | runs improved |")
    print("| --- | --- | --- | --- | --- | --- |")
    for arm in stats["arms"]:
        last, best = [], []
        for run in arm["runs"]:
            d = os.path.join(args.study_dir, run["dir"])
            if not run["finished"] or not os.path.exists(os.path.join(d, "actor_best.pt")):
                continue
            last.append(held_out_mean(args.ddpg, os.path.join(d, "actor.pt"), args.episodes, args.seed))
            best.append(held_out_mean(args.ddpg, os.path.join(d, "actor_best.pt"), args.episodes, args.seed))
        if not last:
            continue
        diff = np.array(best) - np.array(last)
        boot = [rng.choice(diff, len(diff)).mean() for _ in range(10000)]
        lo, hi = np.percentile(boot, [2.5, 97.5])
        print(f"| {arm['name']} | {len(diff)} | {np.mean(last):.1f} | {np.mean(best):.1f} | {diff.mean():+.1f} "
              f"[{lo:+.1f}, {hi:+.1f}] | {(diff > 0).sum()}/{len(diff)} |", flush=True)


if __name__ == "__main__":
    main()
