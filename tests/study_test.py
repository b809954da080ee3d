"""`ddpg study` end to end on tiny studies: the grid becomes ordinary run
directories, statistics and figures come out, a re-run skips finished runs,
an interrupted study resumes to the same results, changed or bad study files
are refused with one line."""
import csv
import glob
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import unittest

import harness

TINY = """
name = "tiny"
seeds = [1, 2]
[set]
episodes = 2
warmup_episodes = 1
test_every = 1
test_episodes = 1
[[grid]]
env = ["Pendulum-v1", "MountainCarContinuous-v0"]
noise = ["ou", "gauss"]
[success_threshold]
"Pendulum-v1" = -200
"""

# Long enough to be interrupted after its first checkpoint.
INTERRUPTIBLE = """
name = "stop"
seeds = [3, 4]
[set]
env = "Pendulum-v1"
episodes = 8
warmup_episodes = 1
checkpoint_every = 1
test_every = 4
test_episodes = 2
[[grid]]
noise = ["ou", "gauss"]
[success_threshold]
"Pendulum-v1" = -200
"""

ARMS = ["Pendulum-v1_ou", "Pendulum-v1_gauss", "MountainCarContinuous-v0_ou", "MountainCarContinuous-v0_gauss"]
FIGURES = ["eps_schedule.png"] + [f"{kind}_{env}.png" for env in ("Pendulum-v1", "MountainCarContinuous-v0")
                                  for kind in ("training", "testing", "profile")]


def write(path, text):
    with open(path, "w") as f:
        f.write(text)
    return path


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def without_wall(path):
    """The CSV's lines without a trailing wall_s column (the only one that differs between runs)."""
    with open(path) as f:
        lines = f.read().splitlines()
    if lines and lines[0].endswith(",wall_s"):
        return [line.rsplit(",", 1)[0] for line in lines]
    return lines


class Study(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.spec = write(harness.tmp("tiny.toml"), TINY)
        cls.out = harness.tmp("tiny")
        cls.first = harness.ddpg("study", "--config", cls.spec, "--out", cls.out, "-j", "2", check=True)

    def test_every_arm_and_seed_is_an_ordinary_run_directory(self):
        for arm in ARMS:
            for seed in (1, 2):
                d = os.path.join(self.out, "runs", arm, f"seed{seed}")
                with open(os.path.join(d, "summary.json")) as f:
                    s = json.load(f)
                self.assertEqual(s["seed"], seed)
                self.assertEqual(s["env"], arm.rsplit("_", 1)[0])
                self.assertEqual(s["noise"], arm.rsplit("_", 1)[1])
                self.assertEqual(s["threads"], 1)
                self.assertTrue(s["blas"], "summary.json does not say which BLAS trained the run")
                self.assertTrue(os.path.exists(os.path.join(d, "actor.pt")))
        self.assertIn("4 arms x 2 seeds = 8 runs", self.first.stdout)

    def test_statistics_agree_with_the_runs(self):
        runs = rows(os.path.join(self.out, "runs.csv"))
        self.assertEqual(len(runs), 8)
        stats = {r["arm"]: r for r in rows(os.path.join(self.out, "stats.csv"))}
        self.assertEqual(sorted(stats), sorted(ARMS))
        for arm, s in stats.items():
            finals = sorted(float(r["final_test_return"]) for r in runs if r["arm"] == arm)
            self.assertEqual(int(s["finished"]), 2)
            self.assertAlmostEqual(float(s["mean"]), sum(finals) / 2, places=9)
            self.assertAlmostEqual(float(s["min"]), finals[0], places=9)
            # With two seeds a bootstrap resample is {a,a}, {a,b} or {b,b}: the 95% interval spans [min, max].
            self.assertAlmostEqual(float(s["mean_ci_low"]), finals[0], places=9)
            self.assertAlmostEqual(float(s["mean_ci_high"]), finals[1], places=9)
            threshold = -200 if arm.startswith("Pendulum") else 90
            self.assertEqual(float(s["threshold"]), threshold)
            self.assertEqual(int(s["successes"]), sum(f >= threshold for f in finals))
        comparisons = rows(os.path.join(self.out, "comparisons.csv"))
        self.assertEqual([(c["arm_a"], c["arm_b"], c["differs_in"]) for c in comparisons],
                         [("Pendulum-v1_ou", "Pendulum-v1_gauss", "noise"),
                          ("MountainCarContinuous-v0_ou", "MountainCarContinuous-v0_gauss", "noise")])
        for c in comparisons:
            a = [float(r["final_test_return"]) for r in runs if r["arm"] == c["arm_a"]]
            b = [float(r["final_test_return"]) for r in runs if r["arm"] == c["arm_b"]]
            p = sum((x > y) + 0.5 * (x == y) for x in a for y in b) / 4
            self.assertAlmostEqual(float(c["p_a_beats_b"]), p, places=12)
        with open(os.path.join(self.out, "stats.md")) as f:
            md = f.read()
        self.assertIn("| Pendulum-v1_ou | 2 | 2 |", md)
        self.assertIn("P(A beats B)", md)

    def test_figures_are_png_files_of_the_expected_size_with_content(self):
        from PIL import Image
        for name in FIGURES:
            path = os.path.join(self.out, "figures", name)
            with Image.open(path) as im:
                self.assertEqual(im.format, "PNG", name)
                self.assertEqual(im.size, (800, 500), name)
                colors = im.convert("RGB").getcolors(maxcolors=1 << 20)
                self.assertGreater(len(colors), 50, f"{name} looks blank")

    def test_a_rerun_skips_finished_runs_and_changes_nothing(self):
        summary = os.path.join(self.out, "runs", ARMS[0], "seed1", "summary.json")
        before = os.stat(summary).st_mtime_ns
        r = harness.ddpg("study", "--config", self.spec, "--out", self.out, "--no-figures", check=True)
        self.assertIn("8 finished already, 0 to run", r.stdout)
        self.assertEqual(os.stat(summary).st_mtime_ns, before)

    def test_runs_finished_on_another_device_count_as_finished(self):
        # A study trained on a GPU (its runs' config.toml say cuda:0, threads 16), then continued or
        # reported on a CPU machine: the finished runs stay finished, nothing trains again.
        moved = harness.tmp("tiny-from-gpu")
        shutil.copytree(self.out, moved)
        for path in glob.glob(os.path.join(moved, "runs", "*", "*", "config.toml")):
            with open(path) as f:
                text = f.read()
            text = re.sub(r'^device = ".*"$', 'device = "cuda:0"', text, flags=re.M)
            text = re.sub(r"^threads = .*$", "threads = 16", text, flags=re.M)
            write(path, text)
        summary = os.path.join(moved, "runs", ARMS[0], "seed1", "summary.json")
        before = os.stat(summary).st_mtime_ns
        r = harness.ddpg("study", "--config", self.spec, "--out", moved, "--no-figures", check=True)
        self.assertIn("8 finished already, 0 to run", r.stdout)
        self.assertEqual(os.stat(summary).st_mtime_ns, before)
        # More episodes still make a finished run unfinished: it resumes, on this machine.
        longer = write(harness.tmp("tiny-longer.toml"), TINY.replace("episodes = 2", "episodes = 3"))
        more = harness.ddpg("study", "--config", longer, "--out", moved, "--no-figures", "-j", "2", check=True)
        self.assertIn("0 finished already, 8 to run", more.stdout)
        with open(os.path.join(moved, "runs", ARMS[0], "seed1", "config.toml")) as f:
            self.assertRegex(f.read(), r'(?m)^device = "cpu"$')

    def test_records_alone_give_the_same_report_and_count_as_finished(self):
        script = os.path.join(harness.ARGS.source, "scripts", "study_records.sh")
        records, restored = harness.tmp("tiny-records.tar.xz"), harness.tmp("tiny-restored")
        subprocess.run(["bash", script, "save", self.out, records], check=True, capture_output=True)
        r = subprocess.run(["bash", script, "restore", records, restored], check=True, capture_output=True, text=True)
        self.assertIn("8 finished runs restored", r.stdout)
        self.assertEqual(glob.glob(os.path.join(restored, "runs", "*", "*", "*.pt")), [])  # no policies, no checkpoints
        harness.ddpg("study", "report", restored, "--no-figures", check=True)
        harness.ddpg("study", "report", self.out, "--no-figures", check=True)
        for name in ("stats.csv", "runs.csv", "comparisons.csv", "slumps.csv"):
            a = rows(os.path.join(self.out, name))
            b = rows(os.path.join(restored, name))
            for row in a + b:
                row.pop("dir", None)
            self.assertEqual(a, b, name)
        # The study, run on the restored records, trains nothing again.
        again = harness.ddpg("study", "--config", self.spec, "--out", restored, "--no-figures", check=True)
        self.assertIn("8 finished already, 0 to run", again.stdout)
        # Restoring over existing runs is refused, and overwrites nothing.
        before = os.stat(os.path.join(restored, "runs", ARMS[0], "seed1", "summary.json")).st_mtime_ns
        bad = subprocess.run(["bash", script, "restore", records, restored], capture_output=True, text=True)
        self.assertEqual(bad.returncode, 2)
        self.assertIn("already holds", bad.stderr)
        self.assertEqual(os.stat(os.path.join(restored, "runs", ARMS[0], "seed1", "summary.json")).st_mtime_ns, before)

    def test_runs_from_two_blas_kernels_are_named_in_the_report(self):
        # One seed trains another run under another OpenBLAS kernel; a report over mixed runs must say so.
        mixed = harness.tmp("tiny-two-blas")
        shutil.copytree(self.out, mixed, ignore=shutil.ignore_patterns("*.pt", "checkpoints"))
        summary = os.path.join(mixed, "runs", ARMS[0], "seed1", "summary.json")
        with open(summary) as f:
            s = json.load(f)
        ours = s["blas"]
        s["blas"] = "OpenBLAS 0.3.21 DYNAMIC_ARCH Haswell"
        with open(summary, "w") as f:
            json.dump(s, f)
        older = os.path.join(mixed, "runs", ARMS[1], "seed1", "summary.json")  # from before blas was recorded
        with open(older) as f:
            s = json.load(f)
        del s["blas"]
        with open(older, "w") as f:
            json.dump(s, f)
        # A run trained on a GPU with our BLAS on its host is not our CPU runs' arithmetic either.
        on_gpu = os.path.join(mixed, "runs", ARMS[1], "seed2", "summary.json")
        with open(on_gpu) as f:
            s = json.load(f)
        s["device"] = "cuda:0"
        with open(on_gpu, "w") as f:
            json.dump(s, f)
        harness.ddpg("study", "report", self.out, "--no-figures", check=True)
        with open(os.path.join(self.out, "stats.md")) as f:
            self.assertNotIn("different devices, BLAS", f.read())
        harness.ddpg("study", "report", mixed, "--no-figures", check=True)
        with open(os.path.join(mixed, "stats.md")) as f:
            md = f.read()
        self.assertIn("3 different devices, BLAS builds or kernels", md)
        self.assertIn("1 runs: OpenBLAS 0.3.21 DYNAMIC_ARCH Haswell", md)
        self.assertIn(f"5 runs: {ours}", md)
        self.assertIn(f"1 runs: CUDA (host BLAS {ours})", md)
        self.assertIn("1 runs do not record theirs", md)
        table = {(r["arm"], r["seed"]): r for r in rows(os.path.join(mixed, "runs.csv"))}
        self.assertEqual(table[(ARMS[0], "1")]["blas"], "OpenBLAS 0.3.21 DYNAMIC_ARCH Haswell")
        self.assertEqual(table[(ARMS[0], "2")]["blas"], ours)
        self.assertEqual(table[(ARMS[0], "2")]["device"], "cpu")
        self.assertEqual(table[(ARMS[1], "2")]["device"], "cuda:0")

    def test_continuing_with_another_blas_kernel_is_warned_about(self):
        # Records made under another OpenBLAS kernel: new runs of their seeds are other draws; say so once.
        other = harness.tmp("tiny-other-blas")
        shutil.copytree(self.out, other, ignore=shutil.ignore_patterns("*.pt", "checkpoints"))
        shutil.rmtree(os.path.join(other, "runs", ARMS[1], "seed1"))
        same = harness.ddpg("study", "--config", self.spec, "--out", other, "--no-figures", check=True)
        self.assertIn("1 to run", same.stdout)
        self.assertNotIn("another BLAS kernel", same.stderr)  # the records' kernel is ours
        for seed in (1, 2):
            summary = os.path.join(other, "runs", ARMS[0], f"seed{seed}", "summary.json")
            with open(summary) as f:
                s = json.load(f)
            s["blas"] = "OpenBLAS 0.3.21 DYNAMIC_ARCH Haswell"
            with open(summary, "w") as f:
                json.dump(s, f)
        shutil.rmtree(os.path.join(other, "runs", ARMS[1], "seed2"))  # one run left to train
        r = harness.ddpg("study", "--config", self.spec, "--out", other, "--no-figures", check=True)
        self.assertIn("1 to run", r.stdout)
        self.assertEqual(r.stderr.count("another BLAS kernel"), 1, r.stderr)
        self.assertIn("2 finished runs were trained with another BLAS kernel "
                      "('OpenBLAS 0.3.21 DYNAMIC_ARCH Haswell')", r.stderr)
        # Nothing left to train: nothing to warn about.
        again = harness.ddpg("study", "--config", self.spec, "--out", other, "--no-figures", check=True)
        self.assertNotIn("another BLAS kernel", again.stderr)

    def test_report_alone_reads_the_study_directory(self):
        r = harness.ddpg("study", "report", self.out, "--no-figures", check=True)
        self.assertIn("Pendulum-v1_gauss", r.stdout)
        bad = harness.ddpg("study", "report", harness.ARGS.tmp)
        self.assertEqual(bad.returncode, 2)
        self.assertIn("no study.toml", bad.stderr)

    def test_a_view_reports_some_seeds_at_an_earlier_test_and_leaves_the_study_whole(self):
        with open(os.path.join(self.out, "stats.csv")) as f:
            before = f.read()
        # The tiny runs train 2 episodes and test after each: read after the first, seed 1 alone.
        view = harness.tmp("view_seed1_at1")
        harness.ddpg("study", "report", self.out, "--no-figures", "--seeds", "1", "--at-episode", "1", "--into", view,
                     check=True)
        with open(os.path.join(self.out, "stats.csv")) as f:
            self.assertEqual(f.read(), before, "a view rewrote the study's own tables")
        stats = {r["arm"]: r for r in rows(os.path.join(view, "stats.csv"))}
        for arm in ARMS:
            evals = rows(os.path.join(self.out, "runs", arm, "seed1", "eval.csv"))
            at1 = [float(r["return"]) for r in evals if r["after_episode"] == "0"]
            self.assertEqual(len(at1), 1)
            self.assertEqual(stats[arm]["finished"], "1")
            self.assertEqual(stats[arm]["episodes"], "1")
            self.assertAlmostEqual(float(stats[arm]["mean"]), at1[0], places=9)
        with open(os.path.join(view, "stats.md")) as f:
            md = f.read()
        self.assertIn("seeds 1 of its 2, a view", md)
        self.assertIn("after training episode 1", md)
        # A run that trained past the episode without a test there cannot be read at it.
        untested = harness.tmp("view_untested")
        shutil.copytree(self.out, untested)
        path = os.path.join(untested, "runs", "Pendulum-v1_ou", "seed2", "eval.csv")
        with open(path) as f:
            kept = [line for line in f.read().splitlines() if not line.startswith("0,")]
        write(path, "\n".join(kept) + "\n")
        for bad, says in ((["--seeds", "1"], "--into DIR"),
                          (["--seeds", "3", "--into", view], "seed 3 is not one of"),
                          (["--seeds", "2-1", "--into", view], "runs backwards"),
                          (["--at-episode", "1", "--into", view], "runs/Pendulum-v1_ou/seed2 has no test after episode 1")):
            r = harness.ddpg("study", "report", untested, "--no-figures", *bad)
            self.assertEqual(r.returncode, 2, bad)
            self.assertIn(says, r.stderr)
            self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)

    def test_slumps_are_counted_from_eval_csv_as_the_rule_says(self):
        # Hand-made test curves in place of two finished runs' eval.csv (3 test episodes per point).
        out = harness.tmp("slumps")
        shutil.copytree(self.out, out)
        curves = {"seed1": [-1200, -280, -450, -290, -500], "seed2": [-900, -250, -260, -240, -230]}
        for seed, means in curves.items():
            path = os.path.join(out, "runs", "Pendulum-v1_ou", seed, "eval.csv")
            with open(path, "w") as f:
                f.write("after_episode,total_steps,test_episode,return,length,terminated\n")
                for k, m in enumerate(means):
                    for i, d in enumerate((-10, 0, 10)):  # the point's mean is m
                        f.write(f"{10 * k + 9},{2000 * (k + 1)},{i},{m + d},200,0\n")
        harness.ddpg("study", "report", out, "--no-figures", check=True)
        row = next(r for r in rows(os.path.join(out, "slumps.csv")) if r["arm"] == "Pendulum-v1_ou")
        self.assertEqual((row["level"], row["drop"], row["finished"], row["reached"]), ("-300", "100", "2", "2"))
        # seed1 slumps at episode 30 (-450), recovers at 40 (-290), slumps again at 50 and ends there.
        self.assertEqual((row["slumping"], row["slumps_per_run"], row["recovered"], row["recovery_median"]),
                         ("1", "1", "1", "10"))
        self.assertEqual(row["ending_in_slump"], "1")
        with open(os.path.join(out, "stats.json")) as f:
            arm = next(a for a in json.load(f)["arms"] if a["name"] == "Pendulum-v1_ou")
        self.assertEqual(arm["slumps"]["slumping"], 1)
        with open(os.path.join(out, "stats.md")) as f:
            self.assertIn("| Pendulum-v1_ou | reached -300, then below -400 | 2/2 | 1/2 (50%", f.read())

    def test_slumps_pair_by_seed_with_exact_mcnemar_and_holm(self):
        # scripts/slump_pairs.py on hand-made runs: arm "small" slumps on seeds 1-4, arm "large" only on
        # seed 5, so the discordant seeds are 4 against 1 (two-sided exact McNemar p = 2 * 6/32 = 0.375);
        # the training returns never drop (no slumps there). Each slump begins at 3,000 env steps: after the
        # first overwrite of small's memory of 2,500 (late), before that of large's 100,000 (early).
        out = harness.tmp("slump_pairs")
        slumping, steady = [-900, -250, -450, -250], [-900, -250, -260, -250]
        # arm "same" (read only where named) slumps on seed 1 at the episode small does
        for arm, slumps_on, memory in (("small", {1, 2, 3, 4}, 2500), ("large", {5}, 100000), ("same", {1}, 2500)):
            for seed in range(1, 6):
                d = os.path.join(out, "runs", arm, f"seed{seed}")
                os.makedirs(d)
                open(os.path.join(d, "summary.json"), "w").write("{}")
                open(os.path.join(d, "config.toml"), "w").write(f"buffer_size = {memory}\n")
                with open(os.path.join(d, "eval.csv"), "w") as f:
                    f.write("after_episode,total_steps,test_episode,return,length,terminated\n")
                    for k, m in enumerate(slumping if seed in slumps_on else steady):
                        f.write(f"{5 * k + 4},{1000 * (k + 1)},0,{m},200,0\n")
                with open(os.path.join(d, "episodes.csv"), "w") as f:
                    f.write("episode,total_steps,return\n" + "".join(f"{e},{200 * (e + 1)},-200\n" for e in range(20)))
        script = os.path.join(harness.ARGS.source, "scripts", "slump_pairs.py")
        r = subprocess.run([sys.executable, script, out, "--arms", "small,large"], capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        test_reading = r.stdout.split("## On the 10-episode")[0]
        # Wilson 95% intervals of 4, 1 and 0 in 5: 37.6-96.4%, 3.6-62.4%, 0-43.4%.
        self.assertIn("| small | 4 of 5 [38-96%] | 0 of 5 [0-43%] | 4 of 5 [38-96%] | 4 | 0 / 4 |", test_reading)
        self.assertIn("| large | 1 of 5 [4-62%] | 1 of 5 [4-62%] | 0 of 5 [0-43%] | 1 | 1 / 0 |", test_reading)
        any_slump, early, late = test_reading.split("Seeds with ")[1:4]
        # the other's share minus small's: (1 - 4) / 5, (1 - 0) / 5, (0 - 4) / 5
        self.assertRegex(any_slump, r"\| large \| 4 \| 1 \| 0 \| -0\.60 \[[-+.0-9]+, [-+.0-9]+\] \| 0\.3750 \| 0\.3750 \|")
        self.assertRegex(early, r"\| large \| 0 \| 1 \| 0 \| \+0\.20 \[\+0\.00, \+0\.60\] \| 1\.0000 \| 1\.0000 \|")
        self.assertRegex(late, r"\| large \| 4 \| 0 \| 0 \| -0\.80 \[-1\.00, -0\.40\] \| 0\.1250 \| 0\.1250 \|")
        self.assertIn("| small | 0 of 5 [0-43%] | 0 of 5 [0-43%] | 0 of 5 [0-43%] | 0 | 0 / 0 |",
                      r.stdout.split("## On the 10-episode")[1])
        self.assertIn("- small: early none | late 1: 14; 2: 14; 3: 14; 4: 14", test_reading)  # the onset episodes
        self.assertIn("Trend along the order", test_reading)
        # every seed first tests at -250 after episode 9 (2,000 steps: before either memory overwrites)
        self.assertIn("- small: median 9 [IQR 9, 9] of the 5 that reach it; early 5 of 5", test_reading)
        # large's one onset (seed 5) has no onset of small's in its seed to coincide with
        self.assertIn("in the same seed:\n\n- large: 0 of 1", test_reading)
        # --split-at 2500 splits both arms at small's first overwrite: large's slump at 3,000 steps is then late.
        r = subprocess.run([sys.executable, script, out, "--arms", "small,large", "--split-at", "2500", "--no-trend"],
                           capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        test_reading = r.stdout.split("## On the 10-episode")[0]
        self.assertIn("| large | 1 of 5 [4-62%] | 0 of 5 [0-43%] | 1 of 5 [4-62%] | 1 | 0 / 1 |", test_reading)
        self.assertIn("- large: early none | late 5: 14", test_reading)
        self.assertNotIn("Trend along the order", r.stdout)
        r = subprocess.run([sys.executable, script, out, "--arms", "small,same", "--no-trend"], capture_output=True, text=True)
        self.assertIn("in the same seed:\n\n- same: 1 of 1", r.stdout)
        for bad, why in ((["--split-at", "0"], "--split-at 0 is not a positive number"),
                         ([], "is not a study directory")):
            r = subprocess.run([sys.executable, script, harness.tmp("not_a_study")] + bad, capture_output=True, text=True)
            self.assertNotEqual(r.returncode, 0)
            self.assertIn(why, r.stderr)

    def test_the_goal_is_counted_from_episodes_csv(self):
        # Hand-made training returns in place of the MountainCar runs' episodes.csv: above 0 reached the goal.
        out = harness.tmp("goal")
        shutil.copytree(self.out, out)
        returns = {("ou", "seed1"): [-30, -25, 93.5, -10], ("ou", "seed2"): [95, 91, -0.5],
                   ("gauss", "seed1"): [-3, 0], ("gauss", "seed2"): [-40]}
        for (noise, seed), rets in returns.items():
            with open(os.path.join(out, "runs", f"MountainCarContinuous-v0_{noise}", seed, "episodes.csv"), "w") as f:
                f.write("episode,total_steps,return,length,eps,critic_loss,actor_loss,mean_q,updates,wall_s\n")
                for k, ret in enumerate(rets):
                    f.write(f"{k},{999 * (k + 1)},{ret},999,0.9,0,0,0,0,0\n")
        harness.ddpg("study", "report", out, "--no-figures", check=True)
        goal = {r["arm"]: r for r in rows(os.path.join(out, "goal.csv"))}
        self.assertEqual(sorted(goal), ["MountainCarContinuous-v0_gauss", "MountainCarContinuous-v0_ou"])
        ou = goal["MountainCarContinuous-v0_ou"]
        # seed1 first at episode 3 (1 of 4 episodes), seed2 at episode 1 (2 of 3): first median 2, 3 of 7.
        self.assertEqual((ou["goal_return"], ou["finished"], ou["reached"]), ("0", "2", "2"))
        self.assertEqual((ou["first_median"], ou["first_q25"], ou["first_q75"]), ("2", "1.5", "2.5"))
        self.assertAlmostEqual(float(ou["goal_episode_share"]), 3 / 7)
        gauss = goal["MountainCarContinuous-v0_gauss"]
        self.assertEqual((gauss["reached"], gauss["first_median"], gauss["goal_episode_share"]), ("0", "never", "0"))
        with open(os.path.join(out, "stats.json")) as f:
            arms = {a["name"]: a for a in json.load(f)["arms"]}
        self.assertEqual(arms["MountainCarContinuous-v0_ou"]["goal"]["reached"], 2)
        self.assertNotIn("goal", arms["Pendulum-v1_ou"])
        with open(os.path.join(out, "stats.md")) as f:
            md = f.read()
        self.assertIn("| MountainCarContinuous-v0_ou | 2/2 (100%", md)
        self.assertIn("| 2 [1.5, 2.5] |", md)  # quartiles as they are, not rounded to 2 and 2

    def test_a_changed_study_is_refused_naming_the_key(self):
        changed = write(harness.tmp("changed.toml"), TINY.replace("test_episodes = 1", "test_episodes = 1\ngamma = 0.99"))
        r = harness.ddpg("study", "--config", changed, "--out", self.out, "--no-figures")
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("different 'gamma'", r.stderr)
        self.assertEqual(len(r.stderr.strip().splitlines()), 1)


class Interrupt(unittest.TestCase):
    def test_sigint_checkpoints_every_run_and_a_rerun_resumes_to_the_same_results(self):
        spec = write(harness.tmp("stop.toml"), INTERRUPTIBLE)
        straight = harness.tmp("straight")
        harness.ddpg("study", "--config", spec, "--out", straight, "-j", "2", "--no-figures", check=True)

        out = harness.tmp("stopped")
        p = subprocess.Popen([harness.ARGS.ddpg, "study", "--config", spec, "--out", out, "-j", "2", "--no-figures"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        t0 = time.time()
        while len(glob.glob(os.path.join(out, "runs", "*", "*", "checkpoints", "*.pt.json"))) < 2:
            self.assertIsNone(p.poll(), "the study ended before it could be interrupted")
            self.assertLess(time.time() - t0, 120)
            time.sleep(0.05)
        # A second study on the same directory is refused while this one runs.
        busy = harness.ddpg("study", "--config", spec, "--out", out, "--no-figures")
        self.assertEqual(busy.returncode, 1)
        self.assertIn("in use by another ddpg process", busy.stderr)
        p.send_signal(signal.SIGINT)
        stdout, _ = p.communicate(timeout=120)
        self.assertEqual(p.returncode, 130, stdout)
        self.assertIn("Continue with the same command", stdout)
        unfinished = [d for d in glob.glob(os.path.join(out, "runs", "*", "*"))
                      if not os.path.exists(os.path.join(d, "summary.json"))]
        self.assertTrue(unfinished, "every run had finished: nothing was interrupted")

        r = harness.ddpg("study", "--config", spec, "--out", out, "-j", "2", "--no-figures", check=True)
        self.assertIn("resume", r.stdout)
        for arm in ("Pendulum-v1_ou", "Pendulum-v1_gauss"):
            for seed in (3, 4):
                a = os.path.join(straight, "runs", arm, f"seed{seed}")
                b = os.path.join(out, "runs", arm, f"seed{seed}")
                for name in ("episodes.csv", "eval.csv"):
                    self.assertEqual(without_wall(os.path.join(a, name)), without_wall(os.path.join(b, name)),
                                     f"{arm} seed {seed} {name}")


# One key at a time around a base arm; no [success_threshold], so Pendulum reports returns alone.
SWEEP = """
name = "sweep"
seeds = [1, 2]
[set]
episodes = 2
warmup_episodes = 1
test_every = 1
test_episodes = 1
[[sweep]]
env = "Pendulum-v1"
tau = [0.05]
actor_lr = [1e-4, 3e-3]
[[sweep]]
env = "MountainCarContinuous-v0"
noise = "gauss"
gauss_sigma = [0.38]
"""


class SweepStudy(unittest.TestCase):
    def test_a_sweep_varies_one_key_at_a_time_and_its_figures_name_it(self):
        out = harness.tmp("sweep")
        harness.ddpg("study", "--config", write(harness.tmp("sweep.toml"), SWEEP), "--out", out, "-j", "2", check=True)
        arms = {"Pendulum-v1_ou": ("tau", "0.01"), "Pendulum-v1_ou_tau-0.05": ("tau", "0.05"),
                "Pendulum-v1_ou_actor_lr-1e-04": ("actor_lr", "1e-04"),
                "Pendulum-v1_ou_actor_lr-0.003": ("actor_lr", "0.003"),
                "MountainCarContinuous-v0_gauss": ("gauss_sigma", "0.2"),
                "MountainCarContinuous-v0_gauss_gauss_sigma-0.38": ("gauss_sigma", "0.38")}
        self.assertEqual(sorted(os.listdir(os.path.join(out, "runs"))), sorted(arms))
        for arm, (key, value) in arms.items():
            for seed in (1, 2):
                with open(os.path.join(out, "runs", arm, f"seed{seed}", "config.toml")) as f:
                    text = f.read()
                self.assertIn(f"{key} = {value}\n", text, arm)
                if arm != "Pendulum-v1_ou" and key != "tau" and arm.startswith("Pendulum"):
                    self.assertIn("tau = 0.01\n", text, "a sweep point changed another key than its own")
        with open(os.path.join(out, "stats.json")) as f:
            stats = {a["name"]: a for a in json.load(f)["arms"]}
        self.assertEqual(stats["Pendulum-v1_ou"]["sweep"], {"base": True})
        self.assertEqual(stats["Pendulum-v1_ou_tau-0.05"]["sweep"],
                         {"base": False, "key": "tau", "value": "0.05", "of": "Pendulum-v1_ou"})
        # No threshold for Pendulum: its returns, no success rate; MountainCar keeps its own 90.
        self.assertIsNone(stats["Pendulum-v1_ou"]["threshold"])
        self.assertNotIn("successes", stats["Pendulum-v1_ou"])
        self.assertEqual(stats["MountainCarContinuous-v0_gauss"]["threshold"], 90)
        self.assertIn("goal", stats["MountainCarContinuous-v0_gauss"])
        comparisons = {(c["arm_a"], c["arm_b"]): c["differs_in"] for c in rows(os.path.join(out, "comparisons.csv"))}
        self.assertEqual(comparisons[("Pendulum-v1_ou", "Pendulum-v1_ou_tau-0.05")], "tau")
        self.assertEqual(comparisons[("MountainCarContinuous-v0_gauss", "MountainCarContinuous-v0_gauss_gauss_sigma-0.38")],
                         "gauss_sigma")
        for name in ("sweep_tau.png", "sweep_actor_lr.png", "sweep_gauss_sigma.png", "goal_gauss_sigma.png"):
            self.assertGreater(os.path.getsize(os.path.join(out, "figures", name)), 10000, name)
        self.assertFalse(os.path.exists(os.path.join(out, "figures", "goal_tau.png")), "Pendulum has no goal")
        # A percentile bootstrap interval may leave out its IQM (MountainCar runs that all end at -0.0 did): the
        # sweep figure still draws it.
        with open(os.path.join(out, "stats.json")) as f:
            doc = json.load(f)
        for a in doc["arms"]:
            if a["name"] == "Pendulum-v1_ou_tau-0.05":
                a["iqm_ci"] = [a["iqm"] + 1e-9, a["iqm"] + 2e-9]
        with open(os.path.join(out, "stats.json"), "w") as f:
            json.dump(doc, f)
        os.remove(os.path.join(out, "figures", "sweep_tau.png"))
        figures = subprocess.run([sys.executable, os.path.join(harness.ARGS.source, "scripts", "study_figures.py"), out],
                                 capture_output=True, text=True)
        self.assertEqual(figures.returncode, 0, figures.stderr)
        self.assertGreater(os.path.getsize(os.path.join(out, "figures", "sweep_tau.png")), 10000)


# Pendulum-v1 has no reward_threshold of its own: a study names what counts as solved.
SOLVED = "[success_threshold]\n'Pendulum-v1' = -200\n"


MUJOCO = """
name = "mujoco"
seeds = [5]
[set]
test_every = 1
test_episodes = 1
[[grid]]
preset = "cleanrl"
env = "HalfCheetah-v4"
total_timesteps = 1500
warmup_steps = 1000
batch_size = 64
[[grid]]
preset = "paper"
env = "InvertedPendulum-v4"
total_timesteps = 300
batch_norm = [true, false]
"""


class MujocoStudy(unittest.TestCase):
    def test_mujoco_tasks_presets_and_step_budgets(self):
        if "HalfCheetah-v4" not in harness.ddpg("env", "list", check=True).stdout:
            self.skipTest("this ddpg was built without MuJoCo")
        out = harness.tmp("mujoco")
        harness.ddpg("study", "--config", write(harness.tmp("mujoco.toml"), MUJOCO), "--out", out, "-j", "2",
                     check=True)
        arms = ["cleanrl_HalfCheetah-v4_gauss", "paper_InvertedPendulum-v4_ou_batch_norm-true",
                "paper_InvertedPendulum-v4_ou_batch_norm-false"]
        self.assertEqual(sorted(os.listdir(os.path.join(out, "runs"))), sorted(arms))
        for arm, steps in zip(arms, (1500, 300, 300)):
            with open(os.path.join(out, "runs", arm, "seed5", "summary.json")) as f:
                self.assertEqual(json.load(f)["total_steps"], steps, arm)
        with open(os.path.join(out, "stats.md")) as f:
            stats = f.read()
        self.assertIn("| cleanrl_HalfCheetah-v4_gauss | 1500 steps | 1 |", stats)
        comparisons = rows(os.path.join(out, "comparisons.csv"))
        self.assertEqual([(c["env"], c["differs_in"]) for c in comparisons], [("InvertedPendulum-v4", "batch_norm")])
        for env in ("HalfCheetah-v4", "InvertedPendulum-v4"):
            for kind in ("training", "testing", "profile"):
                self.assertGreater(os.path.getsize(os.path.join(out, "figures", f"{kind}_{env}.png")), 5000)


class ShippedStudies(unittest.TestCase):
    # What README and REPRODUCTION.md say each file in studies/ runs: arms x seeds. A file that no longer
    # parses, or that drifted from what the docs promise, fails here before anyone spends hours on it.
    RUNS = {"report": (4, 10), "report50": (4, 50), "ablations": (4, 10), "slumps": (7, 50),
            "sensitivity": (22, 20), "noise": (14, 20), "noise50": (10, 50), "mujoco": (6, 10), "mujoco_paper": (6, 10),
            "replay": (4, 20), "replay100": (4, 100), "batch_norm_paths": (2, 5), "mujoco_paper_100k": (2, 10),
            "mujoco_cpu": (3, 2)}

    def test_each_study_file_expands_into_the_runs_its_docs_promise(self):
        files = sorted(glob.glob(os.path.join(harness.ARGS.source, "studies", "*.toml")))
        names = [os.path.splitext(os.path.basename(f))[0] for f in files]
        self.assertEqual(sorted(names), sorted(self.RUNS), "a study file without an entry here, or the reverse")
        mujoco = "HalfCheetah-v4" in harness.ddpg("env", "list", check=True).stdout
        for name, path in zip(names, files):
            if name.startswith("mujoco") and not mujoco:
                continue  # its envs are not in a build without MuJoCo
            d = harness.tmp("shipped-" + name)
            os.makedirs(d)
            shutil.copy(path, os.path.join(d, "study.toml"))
            table = harness.ddpg("study", "status", d, check=True).stdout
            arms, seeds = self.RUNS[name]
            lines = [line for line in table.splitlines() if line.startswith("| ") and "---" not in line]
            self.assertEqual(len(lines) - 2, arms, f"{name}: arms\n{table}")  # less the header and 'all'
            self.assertIn(f"| all | {arms * seeds} | 0 | 0 | {arms * seeds} | 0 |", table, name)


class BatchedStudy(unittest.TestCase):
    def test_runs_that_share_their_update_train_as_groups(self):
        spec = write(harness.tmp("batched.toml"), TINY)
        out = harness.tmp("batched")
        r = harness.ddpg("study", "--config", spec, "--out", out, "--batched", "--no-figures", check=True)
        self.assertIn("8 to run", r.stdout)
        self.assertIn("(2 batched groups on cpu)", r.stdout)
        # Both groups at once, in one process (each its own thread), logging to one file.
        self.assertIn("start group0_Pendulum-v1: 4 runs as one batched group, with 1 other in one process on cpu",
                      r.stdout)
        self.assertIn("2 batched groups at once, 8 runs", open(os.path.join(out, "logs", "cpu_groups.log")).read())
        self.assertEqual(sorted(os.listdir(os.path.join(out, "groups"))),
                         ["group0_Pendulum-v1.toml", "group1_MountainCarContinuous-v0.toml"])
        for arm in ARMS:
            for seed in (1, 2):
                d = os.path.join(out, "runs", arm, f"seed{seed}")
                with open(os.path.join(d, "summary.json")) as f:
                    self.assertEqual(json.load(f)["seed"], seed)
        self.assertEqual(len(rows(os.path.join(out, "runs.csv"))), 8)
        again = harness.ddpg("study", "--config", spec, "--out", out, "--batched", "--no-figures", check=True)
        self.assertIn("8 finished already, 0 to run", again.stdout)
        # Every run of a group is its seed's experiment: the same as in a group of its arm alone.
        solo = harness.tmp("solo")
        harness.ddpg("train", "--config", os.path.join(out, "configs", "Pendulum-v1_gauss_seed2.toml"),
                     "--seeds", "2", "--out", solo, check=True)
        for name in ("eval.csv", "agent.pt"):
            a = os.path.join(out, "runs", "Pendulum-v1_gauss", "seed2", name)
            self.assertEqual(open(a, "rb").read(), open(os.path.join(solo, "seed2", name), "rb").read(), name)

    def test_a_dry_run_writes_the_plan_and_trains_nothing(self):
        spec = write(harness.tmp("dry.toml"), TINY)
        out = harness.tmp("dry")
        r = harness.ddpg("study", "--config", spec, "--out", out, "--batched", "--dry-run", check=True)
        self.assertIn("dry run: the study's files are written; nothing trained", r.stdout)
        self.assertEqual(sorted(os.listdir(os.path.join(out, "groups"))),
                         ["group0_Pendulum-v1.toml", "group1_MountainCarContinuous-v0.toml"])
        self.assertEqual(len(os.listdir(os.path.join(out, "configs"))), 8)
        self.assertFalse(os.path.exists(os.path.join(out, "runs")), "a dry run trained")
        r = harness.ddpg("study", "--config", spec, "--out", harness.tmp("dry-slurm"), "--dry-run", "--launcher", "slurm")
        self.assertEqual(r.returncode, 2)
        self.assertIn("--dry-run plans for the local launcher", r.stderr)

    def test_cuda_without_a_gpu_is_one_line(self):
        version = harness.ddpg("--version", check=True).stdout
        m = re.search(r"CUDA yes \((\d+) device", version)
        if m and int(m.group(1)) > 0:
            self.skipTest(f"{m.group(1)} CUDA device(s) visible here: --device cuda is not refused")
        spec = write(harness.tmp("nogpu.toml"), TINY)
        out = harness.tmp("nogpu")
        r = harness.ddpg("study", "--config", spec, "--out", out, "--device", "cuda")
        self.assertEqual(r.returncode, 2)
        self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)
        self.assertIn("cuda", r.stderr)
        self.assertFalse(os.path.exists(out), "a refused study wrote its directory")

    def test_an_unknown_device_is_one_line(self):
        spec = write(harness.tmp("tpu.toml"), TINY)
        r = harness.ddpg("study", "--config", spec, "--out", harness.tmp("tpu"), "--device", "tpu")
        self.assertEqual(r.returncode, 2)
        self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)
        self.assertIn("neither cpu nor cuda", r.stderr)


class BadStudyFiles(unittest.TestCase):
    CASES = [
        ("seeds = [1]\n[[grid]]\nenv = 'Pendulum-v1'\nbogus = 1\n" + SOLVED, "unknown key 'bogus'"),
        ("seeds = [1, 1]\n[[grid]]\nenv = 'Pendulum-v1'\n" + SOLVED, "lists 1 twice"),
        ("seeds = []\n[[grid]]\nenv = 'Pendulum-v1'\n" + SOLVED, "'seeds' must be a non-empty list"),
        ("seeds = [1]\n", "at least one [[grid]]"),
        ("seeds = [1]\n[[grid]]\nenv = ['Pendulum-v1', 'Foo-v0']\n" + SOLVED, "Foo-v0"),
        ("seeds = [1]\n[[grid]]\ngama = [0.9, 0.99]\n" + SOLVED, "gama"),
        ("seeds = [1]\n[[grid]]\nseed = [1, 2]\n", "'seed' cannot be a grid key"),
        ("seeds = [1]\n[[grid]]\nnoise = ['ou', 'ou']\n" + SOLVED, "appears twice"),
        ("seeds = [1\n", "line"),
        ("seeds = [1]\n[set]\ntest_episodes = 0\n[[grid]]\nenv = 'Pendulum-v1'\n" + SOLVED, "'test_episodes' must be at least 1"),
        ("name = 'bad'\nextra = 2\nseeds = [1]\n[[grid]]\nenv = 'Pendulum-v1'\n" + SOLVED, "unknown key 'extra'"),
        ("seeds = [1]\n[[sweep]]\nenv = 'Pendulum-v1'\n", "a sweep needs a key to vary"),
        ("seeds = [1]\n[[sweep]]\ntau = [0.1]\nseed = 2\n", "'seed' cannot be a sweep key"),
        ("seeds = [1]\n[[grid]]\nenv = 'Pendulum-v1'\n[[sweep]]\nenv = 'Pendulum-v1'\ntau = [0.1]\n",
         "the sweep's base arm 'Pendulum-v1_ou' is also an arm of a [[grid]]"),
        ("seeds = [1]\n[[grid]]\nenv = 'Pendulum-v1'\n[success_threshold]\n'Pendulum-v2' = 1\n", "unknown environment 'Pendulum-v2'"),
        ("seeds = [1]\n[[grid]]\nenv = 'Pendulum-v1'\n[slump]\n'Pendulum-v1' = { level = -300 }\n",
         "[slump] 'Pendulum-v1' must be { level = L, drop = D }"),
        ("seeds = [1]\n[[grid]]\nenv = 'Pendulum-v1'\n[slump]\n'Pendulum-v1' = { level = -300, drop = -5 }\n",
         "with drop > 0"),
        ("seeds = [1]\n[[grid]]\nenv = 'Pendulum-v1'\n[goal]\n'Pendulum-v1' = 'x'\n", "[goal] 'Pendulum-v1' must be a number"),
        ("goal = 3\nseeds = [1]\n[[grid]]\nenv = 'Pendulum-v1'\n", "'goal' must be a table of env = a number"),
    ]

    def test_each_bad_file_gives_one_line_and_exit_2(self):
        for i, (text, needle) in enumerate(self.CASES):
            path = write(harness.tmp(f"bad{i}.toml"), text)
            r = harness.ddpg("study", "--config", path, "--out", harness.tmp(f"bad{i}"))
            self.assertEqual(r.returncode, 2, (text, r.stdout, r.stderr))
            self.assertIn(needle, r.stderr, text)
            self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)
            self.assertFalse(os.path.exists(os.path.join(harness.ARGS.tmp, f"bad{i}", "runs")))
        missing = harness.ddpg("study", "--config", harness.tmp("nope.toml"))
        self.assertEqual(missing.returncode, 2)
        self.assertIn("study file", missing.stderr)
        self.assertEqual(harness.ddpg("study").returncode, 2)


if __name__ == "__main__":
    harness.main()
