"""Shared helpers of the end-to-end tests (run by ctest with Debian's /usr/bin/python3)."""
import argparse
import os
import shutil
import subprocess
import sys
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


def main():
    argv = parse_args()
    unittest.main(argv=argv, verbosity=2)
