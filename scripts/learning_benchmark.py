#!/usr/bin/env python3
"""The learning benchmark of BENCHMARKS.md: report preset, 100 episodes, 5 seeds.

  /usr/bin/python3 scripts/learning_benchmark.py [--ddpg build/ddpg] [-j 2] [--out runs/learning-benchmark]

Runs `ddpg train` for Pendulum-v1 OU, MountainCarContinuous-v0 OU and Gauss,
then writes the results table between the LEARNING markers of BENCHMARKS.md.
Finished runs (with summary.json) are reused, so an interrupted benchmark
restarts where it stopped.
"""
import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

# (env, noise, extra --set overrides, criterion, check)
ARMS = [
    ("Pendulum-v1", "ou", (), "median final test return >= -200", lambda r: statistics.median(r) >= -200),
    ("MountainCarContinuous-v0", "ou", (), "goal (test return >= 90) in >= 3 of 5 seeds", lambda r: sum(x >= 90 for x in r) >= 3),
    ("MountainCarContinuous-v0", "gauss", (), "report what happens (the report: never learns)", None),
    # The report's actor drives the env with its raw tanh output, so Pendulum's
    # torque never exceeds 1 of the allowed 2: this arm shows the corrected form.
    ("Pendulum-v1", "ou", ("scale_actions=true",), "same criterion, corrected action scaling", lambda r: statistics.median(r) >= -200),
]
SEEDS = [1, 2, 3, 4, 5]
EPISODES = 100


def arm_name(env, noise, extra):
    return f"{env}_{noise}" + "".join("_" + e.replace("=", "-") for e in extra)


def run_one(ddpg, out, env, noise, extra, seed):
    run_dir = os.path.join(out, f"{arm_name(env, noise, extra)}_seed{seed}")
    summary = os.path.join(run_dir, "summary.json")
    if not os.path.exists(summary):
        shutil.rmtree(run_dir, ignore_errors=True)
        cmd = [ddpg, "train", "--set", f"env={env}", "--set", f"noise={noise}", "--set", f"episodes={EPISODES}",
               "--seed", str(seed), "--out", run_dir]
        for e in extra:
            cmd += ["--set", e]
        with open(run_dir + ".log", "w") as log:
            subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, check=True)
    with open(summary) as f:
        return json.load(f)


def first_success_episode(run_dir, threshold):
    """First training episode after which the mean noise-free test return reached the threshold."""
    rows = {}
    with open(os.path.join(run_dir, "eval.csv")) as f:
        next(f)
        for line in f:
            after, _, _, ret, _, _ = line.strip().split(",")
            rows.setdefault(int(after), []).append(float(ret))
    for after in sorted(rows):
        if statistics.mean(rows[after]) >= threshold:
            return after + 1
    return None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ddpg", default="build/ddpg")
    ap.add_argument("-j", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", default="runs/learning-benchmark")
    ap.add_argument("--markdown", default="BENCHMARKS.md")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    t0 = time.time()
    jobs = [(env, noise, extra, seed) for env, noise, extra, _, _ in ARMS for seed in SEEDS]
    with ThreadPoolExecutor(args.j) as pool:
        results = list(pool.map(lambda j: run_one(args.ddpg, args.out, *j), jobs))
    wall = time.time() - t0
    by_arm = {}
    for (env, noise, extra, seed), s in zip(jobs, results):
        by_arm.setdefault((env, noise, extra), []).append((seed, s))

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    version = subprocess.run([args.ddpg, "--version"], capture_output=True, text=True).stdout.strip().splitlines()
    lines = [
        f"Command: `/usr/bin/python3 scripts/learning_benchmark.py -j {args.j}` at commit {commit}, "
        f"{platform.node() and 'this project machine'} ({os.cpu_count()} cores, {platform.processor() or platform.machine()}); "
        f"{'; '.join(version[1:3])}. Report preset, {EPISODES} training episodes after 2 warm-up episodes, "
        f"seeds {SEEDS}, 10 noise-free test episodes at the end (and every 10 episodes). "
        f"Wall time of this invocation: {wall / 60:.1f} min (runs reused from an earlier invocation count as 0).",
        "",
        "| env | noise | overrides | final test return per seed | median | mean | goal reached | first episode with test mean >= threshold | train steps/s (median) | criterion | met |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    ok = True
    for env, noise, extra, criterion, check in ARMS:
        runs = by_arm[(env, noise, extra)]
        finals = [s["final_test_mean"] for _, s in runs]
        threshold = -200 if env.startswith("Pendulum") else 90
        firsts = [first_success_episode(os.path.join(args.out, f"{arm_name(env, noise, extra)}_seed{seed}"), threshold)
                  for seed, _ in runs]
        rate = statistics.median(s["train_steps_per_second"] for _, s in runs)
        met = "n/a" if check is None else ("yes" if check(finals) else "NO")
        ok = ok and met != "NO"
        goal = sum(x >= threshold for x in finals)
        lines.append(
            f"| {env} | {noise} | {' '.join(extra) or 'none'} | {', '.join(f'{x:.1f}' for x in finals)} | {statistics.median(finals):.1f} | "
            f"{statistics.mean(finals):.1f} | {goal}/{len(finals)} | {', '.join(str(f) if f else 'never' for f in firsts)} | "
            f"{rate:.0f} | {criterion} | {met} |")
    block = "\n".join(lines)
    print(block)
    if os.path.exists(args.markdown):
        text = open(args.markdown).read()
        start, end = "<!-- LEARNING:BEGIN -->", "<!-- LEARNING:END -->"
        if start in text and end in text:
            text = text[: text.index(start) + len(start)] + "\n" + block + "\n" + text[text.index(end):]
            open(args.markdown, "w").write(text)
            print(f"updated {args.markdown}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
