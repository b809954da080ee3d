"""Shared helpers of the end-to-end tests (run by ctest with Debian's /usr/bin/python3)."""
import argparse
import os
import shutil
import subprocess
import sys
import time
import unittest

ARGS = None


def parse_args():
    global ARGS
    ap = argparse.ArgumentParser()
    ap.add_argument("--ddpg", required=True)
    ap.add_argument("--tmp", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--tests-binary", default=None)
    ARGS, rest = ap.parse_known_args()
    shutil.rmtree(ARGS.tmp, ignore_errors=True)
    os.makedirs(ARGS.tmp)
    return [sys.argv[0]] + rest


def ddpg(*args, check=False, timeout=600, **kw):
    """Runs the ddpg binary; returns CompletedProcess with text output."""
    r = subprocess.run([ARGS.ddpg, *map(str, args)], capture_output=True, text=True, timeout=timeout, **kw)
    if check and r.returncode != 0:
        raise AssertionError(f"ddpg {' '.join(map(str, args))} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    return r


def tmp(name):
    path = os.path.join(ARGS.tmp, name)
    shutil.rmtree(path, ignore_errors=True)
    return path


def rows(path):
    """Data rows of a CSV that may not exist yet."""
    try:
        with open(path) as f:
            return max(0, sum(1 for _ in f) - 1)
    except FileNotFoundError:
        return 0


def wait_for_rows(proc, path, n, timeout=120):
    """Polls until `path` holds n data rows; the time they were seen. Fails if the process ends first."""
    t0 = time.time()
    while rows(path) < n:
        if proc.poll() is not None:
            raise AssertionError(f"training ended ({proc.returncode}) before {path} had {n} rows")
        if time.time() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {n} rows in {path}")
        time.sleep(0.002)
    return time.time()


def interrupt_mid_episode(proc, episodes_csv, row, fraction, sig=None):
    """Signals (default: SIGKILL) a training process part-way into the episode after row `row` of its
    episodes.csv: `fraction` of the time the episode before took, so that the moment follows the run's
    own progress whatever the machine's speed. The caller leaves at least one more episode after it."""
    before = wait_for_rows(proc, episodes_csv, row - 1)
    after = wait_for_rows(proc, episodes_csv, row)
    time.sleep(fraction * (after - before))
    if sig is None:
        proc.kill()
    else:
        proc.send_signal(sig)
    proc.wait(timeout=120)


def main():
    argv = parse_args()
    unittest.main(argv=argv, verbosity=2)
