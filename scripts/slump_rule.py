"""The fixed slump rule on a run's noise-free test means, for the scripts that read run directories
(slump_probe.py, slump_pairs.py); the C++ twin is find_slumps in include/ddpg/base/statistics.h, which
`ddpg study report` uses, and the scripts' counts are checked against its slump_rules.csv."""
import csv
import os

import numpy as np


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_means(run):
    """(after_episode, mean test return) of each evaluation in the run's eval.csv, in training order."""
    by = {}
    for r in rows(os.path.join(run, "eval.csv")):
        by.setdefault(int(r["after_episode"]), []).append(float(r["return"]))
    return sorted((e, float(np.mean(v))) for e, v in by.items())


def fixed_rule(points, level, drop):
    """Once a mean has reached `level`, a mean below level - drop begins a slump, which ends at the next mean
    >= level. Returns (whether a mean reached the level, the episodes where slumps began)."""
    reached, in_slump, onsets = False, False, []
    for e, m in points:
        if in_slump:
            in_slump = m < level
        elif reached and m < level - drop:
            in_slump = True
            onsets.append(e)
        elif m >= level:
            reached = True
    return reached, onsets
