#!/usr/bin/env python3
"""The MuJoCo learning benchmark of REPRODUCTION.md: the cleanrl preset on HalfCheetah-v4, Hopper-v4 and
Walker2d-v4, several seeds, against CleanRL's published DDPG numbers; and the paper preset with and
without batch normalization on HalfCheetah-v4.

  /usr/bin/python3 scripts/mujoco_benchmark.py [--ddpg build/ddpg] [--out runs/mujoco-benchmark]
                                               [--steps 300000] [--seeds 1,2,3] [--paper] [--report]

Runs go one after another (seed by seed, so that an early stop leaves every task with seeds), each a
plain `ddpg train` run directory. A finished run is reused; an interrupted one resumes from its
checkpoint; a finished run with fewer steps than --steps is continued to them (total_timesteps is a
budget a resume may raise). --report only reads the runs and prints the tables.
"""
import argparse
import csv
import json
import os
import statistics
import subprocess
import sys

CLEANRL_TASKS = ["HalfCheetah-v4", "Hopper-v4", "Walker2d-v4"]
# CleanRL's DDPG on Gymnasium's v4 tasks, 1M steps, 3 seeds: mean +- std of the episodic (training) return
# (the anchors; docs.cleanrl.dev/rl-algorithms/ddpg).
CLEANRL_1M = {"HalfCheetah-v4": (10374, 157), "Walker2d-v4": (1240, 390), "Hopper-v4": (1577, 819)}
PAPER_ARMS = [("paper", ["--set", "batch_norm=true"]), ("paper-nobn", ["--set", "batch_norm=false"])]


def run_dir(out, name, env, seed):
    return os.path.join(out, f"{name}_{env}_seed{seed}")


def summary_of(d):
    path = os.path.join(d, "summary.json")
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def train(ddpg, d, env, seed, steps, preset, extra):
    s = summary_of(d)
    if s and s["total_steps"] >= steps:
        return
    log = open(d + ".log", "a")
    if os.path.isdir(os.path.join(d, "checkpoints")):
        cmd = [ddpg, "train", "--resume", d, "--set", f"total_timesteps={steps}"]
    else:
        cmd = [ddpg, "train", "--env", env, "--preset", preset, "--seed", str(seed), "--set",
               f"total_timesteps={steps}", *extra, "--out", d]
    print(" ".join(cmd), flush=True)
    subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, check=True)


def training_returns(d, up_to):
    """Returns of the training episodes that ended by env step `up_to`."""
    with open(os.path.join(d, "episodes.csv")) as f:
        return [float(r["return"]) for r in csv.DictReader(f) if int(r["total_steps"]) <= up_to]


def test_mean_by(d, up_to):
    """The mean noise-free test return of the run's last test point at or before env step `up_to` (a run
    trained further than `up_to` is compared where the others ended)."""
    points = {}
    with open(os.path.join(d, "eval.csv")) as f:
        for r in csv.DictReader(f):
            if int(r["total_steps"]) <= up_to:
                points.setdefault(int(r["total_steps"]), []).append(float(r["return"]))
    return statistics.mean(points[max(points)]) if points else float("nan")


def report(out, seeds, steps, paper):
    print(f"\n| task | seeds | training return, last 10 episodes by {steps:,} steps: mean +- std over seeds | per "
          f"seed | noise-free test (10 episodes) by {steps:,} steps, mean over seeds | env steps/s per run | CleanRL at 1M |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    arms = [("cleanrl", env) for env in CLEANRL_TASKS]
    if paper:
        arms += [(name, "HalfCheetah-v4") for name, _ in PAPER_ARMS]
    for name, env in arms:
        last10, tests, rates = [], [], []
        for seed in seeds:
            d = run_dir(out, name, env, seed)
            s = summary_of(d)
            if not s or s["total_steps"] < steps:
                continue
            r = training_returns(d, steps)
            last10.append(statistics.mean(r[-10:]))
            tests.append(test_mean_by(d, steps))
            rates.append(s["train_steps_per_second"])
        if not last10:
            continue
        spread = statistics.stdev(last10) if len(last10) > 1 else 0.0
        anchor = CLEANRL_1M.get(env) if name == "cleanrl" else None
        print(f"| {name} {env} | {len(last10)} | {statistics.mean(last10):.0f} +- {spread:.0f} | "
              f"{', '.join(f'{x:.0f}' for x in last10)} | {statistics.mean(tests):.0f} | "
              f"{min(rates):.0f}-{max(rates):.0f} | {f'{anchor[0]} +- {anchor[1]}' if anchor else '-'} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ddpg", default="build/ddpg")
    ap.add_argument("--out", default="runs/mujoco-benchmark")
    ap.add_argument("--steps", type=int, default=300000)
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--envs", default=",".join(CLEANRL_TASKS))
    ap.add_argument("--paper", action="store_true", help="also the paper preset with and without BN on HalfCheetah")
    ap.add_argument("--report", action="store_true", help="only print the tables")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    os.makedirs(args.out, exist_ok=True)
    if not args.report:
        for seed in seeds:
            for env in args.envs.split(","):
                train(args.ddpg, run_dir(args.out, "cleanrl", env, seed), env, seed, args.steps, "cleanrl", [])
        if args.paper:
            for name, extra in PAPER_ARMS:
                train(args.ddpg, run_dir(args.out, name, "HalfCheetah-v4", seeds[0]), "HalfCheetah-v4", seeds[0],
                      args.steps, "paper", extra)
    report(args.out, seeds, args.steps, args.paper)


if __name__ == "__main__":
    sys.exit(main())
