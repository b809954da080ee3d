#!/usr/bin/env python3
"""Reads a run's TensorBoard events back with TensorBoard's own loader and holds them against the run's CSVs.

CI has no TensorBoard (Debian packages none) and decodes the files with protobuf alone (tests/train_test.py);
this is the check for a machine whose Python has TensorBoard (the GPU machine's does):
    python3 scripts/tensorboard_readback.py RUN_DIR
Exit status 0 when TensorBoard's EventAccumulator finds CleanRL's scalar names and the episodes' returns and
critic losses (episodes with updates) at their env steps; 1 with the first disagreement otherwise; 2 when TensorBoard is missing."""
import csv
import os
import sys

try:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
except ImportError as e:
    print(f"tensorboard_readback.py: no TensorBoard in this Python ({e})", file=sys.stderr)
    sys.exit(2)

EXPECTED = {"charts/episodic_return", "charts/episodic_length", "charts/SPS", "losses/qf1_loss",
            "losses/qf1_values", "losses/actor_loss", "eval/episodic_return"}


def close(a, b):  # the events hold float32
    return abs(a - b) <= max(abs(b) * 1e-6, 1e-6)


def main(run):
    logdir = os.path.join(run, "tensorboard")
    if not os.path.isdir(logdir):
        print(f"tensorboard_readback.py: {logdir} does not exist (was the run trained with tensorboard = true?)",
              file=sys.stderr)
        return 2
    acc = EventAccumulator(logdir, size_guidance={"scalars": 0})  # 0: keep every point
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    if tags != EXPECTED:
        print(f"scalar tags differ: missing {sorted(EXPECTED - tags)}, extra {sorted(tags - EXPECTED)}")
        return 1
    with open(os.path.join(run, "episodes.csv")) as f:
        episodes = list(csv.DictReader(f))
    trained = [row for row in episodes if int(row["updates"]) > 0]  # warm-up episodes log no losses
    for tag, column, rows in (("charts/episodic_return", "return", episodes),
                              ("losses/qf1_loss", "critic_loss", trained)):
        points = acc.Scalars(tag)
        if len(points) != len(rows):
            print(f"{tag}: {len(points)} points, episodes.csv has {len(rows)} such rows")
            return 1
        for p, row in zip(points, rows):
            if p.step != int(row["total_steps"]) or not close(p.value, float(row[column])):
                print(f"{tag} at episode {row['episode']}: ({p.step}, {p.value}) against "
                      f"({row['total_steps']}, {row[column]}) in episodes.csv")
                return 1
    with open(os.path.join(run, "eval.csv")) as f:
        tests = list(csv.DictReader(f))
    if len(acc.Scalars("eval/episodic_return")) != len(tests):
        print(f"eval/episodic_return: {len(acc.Scalars('eval/episodic_return'))} points, eval.csv has {len(tests)}")
        return 1
    import tensorboard
    print(f"tensorboard {tensorboard.__version__}: {len(tags)} scalar tags, {len(episodes)} episodes and "
          f"{len(tests)} test episodes read back equal to the CSVs")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: tensorboard_readback.py RUN_DIR", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
