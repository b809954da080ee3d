"""Many seeds as one batched group (`ddpg train --seeds`, `--group`), on the CPU: ordinary run
directories that every other command reads, a seed's results independent of its group, runs that
finish early, and a group killed at any moment resuming to the same bytes."""
import csv
import filecmp
import json
import shutil
import os
import random
import re
import signal
import subprocess
import time
import unittest
import zipfile

import harness

SHORT = ["--set", "episodes=3", "--set", "test_every=1", "--set", "test_episodes=2", "--set", "checkpoint_every=1"]


def rows_without_wall(path):
    with open(path) as f:
        return [",".join(line.rstrip("\n").split(",")[:9]) for line in f]


def csv_rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def libtorch_major():
    """The major version of the LibTorch this ddpg runs on (`ddpg --version`'s first line names it)."""
    return int(re.search(r"LibTorch (\d+)\.", harness.ddpg("--version", check=True).stdout).group(1))


def same_tests(test, a, b, rel):
    """Two eval.csv with the same test episodes (which, how long, how they ended), returns within rel
    (None: returns not compared)."""
    got, want = csv_rows(a), csv_rows(b)
    test.assertEqual(len(got), len(want))
    keys = ("after_episode", "test_episode", "length", "terminated")
    for g, w in zip(got, want):
        test.assertEqual([g[c] for c in keys], [w[c] for c in keys])
        if rel is not None:
            test.assertAlmostEqual(float(g["return"]), float(w["return"]), delta=rel * abs(float(w["return"])))


def same_run(test, a, b):
    test.assertEqual(rows_without_wall(os.path.join(a, "episodes.csv")), rows_without_wall(os.path.join(b, "episodes.csv")))
    for name in ["eval.csv", "agent.pt", "actor.pt"]:
        test.assertTrue(filecmp.cmp(os.path.join(a, name), os.path.join(b, name), shallow=False), f"{name}: {a} vs {b}")


def same_run_but_config(test, a, b):
    """same_run for two runs whose configs differ in a key that changes no bytes: actor.pt's weights and
    code equal, its metadata (which quotes the config) left out."""
    test.assertEqual(rows_without_wall(os.path.join(a, "episodes.csv")), rows_without_wall(os.path.join(b, "episodes.csv")))
    for name in ["eval.csv", "agent.pt"]:
        test.assertTrue(filecmp.cmp(os.path.join(a, name), os.path.join(b, name), shallow=False), f"{name}: {a} vs {b}")
    with zipfile.ZipFile(os.path.join(a, "actor.pt")) as za, zipfile.ZipFile(os.path.join(b, "actor.pt")) as zb:
        # LibTorch 2.x also writes .data/serialization_id: no weight, it differed where only the metadata did
        derived = ("metadata.json", "serialization_id")
        names = [n for n in za.namelist() if not n.endswith(derived)]
        test.assertEqual(names, [n for n in zb.namelist() if not n.endswith(derived)])
        for n in names:
            test.assertEqual(za.read(n), zb.read(n), n)


class Group(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.group = harness.tmp("group")
        cls.first = harness.ddpg("train", "--seeds", "1-3", *SHORT, "--out", cls.group, check=True)
        cls.alone = harness.tmp("alone")
        harness.ddpg("train", "--seeds", "2", *SHORT, "--out", cls.alone, check=True)

    def test_every_seed_is_an_ordinary_run_directory(self):
        self.assertIn("3 runs as one batched group on cpu", self.first.stdout)
        for seed in (1, 2, 3):
            run = os.path.join(self.group, f"seed{seed}")
            for name in ["config.toml", "episodes.csv", "eval.csv", "agent.pt", "actor.pt", "summary.json"]:
                self.assertGreater(os.path.getsize(os.path.join(run, name)), 0, name)
            self.assertIn(f"seed = {seed}\n", open(os.path.join(run, "config.toml")).read())
            with open(os.path.join(run, "episodes.csv")) as f:
                self.assertEqual(len(f.readlines()), 1 + 3)
        # eval, export and a lone --resume (of a copy) read it like any run.
        run = harness.tmp("lone-seed1")
        shutil.copytree(os.path.join(self.group, "seed1"), run)
        r = harness.ddpg("eval", "--policy", os.path.join(run, "actor.pt"), "--episodes", "2", check=True)
        self.assertIn("Pendulum-v1", r.stdout)
        harness.ddpg("export", "--run", run, "--out", os.path.join(harness.ARGS.tmp, "exported.pt"), check=True)
        r = harness.ddpg("train", "--resume", run, "--set", "episodes=4", check=True)
        with open(os.path.join(run, "episodes.csv")) as f:
            self.assertEqual(len(f.readlines()), 1 + 4)

    def test_a_seed_is_the_same_alone_and_in_a_group(self):
        same_run(self, os.path.join(self.group, "seed2"), os.path.join(self.alone, "seed2"))

    def test_tests_on_several_threads_are_the_tests_on_one(self):
        # With threads = 2 a group's due tests run side by side (two runs at a time): the same test
        # episodes, eval.csv and policies as one after another.
        out = harness.tmp("test-threads")
        harness.ddpg("train", "--seeds", "1-3", *SHORT, "--set", "threads=2", "--out", out, check=True)
        for seed in (1, 2, 3):
            a, b = os.path.join(self.group, f"seed{seed}"), os.path.join(out, f"seed{seed}")
            self.assertEqual(rows_without_wall(os.path.join(a, "episodes.csv")),
                             rows_without_wall(os.path.join(b, "episodes.csv")))
            same_run_but_config(self, a, b)  # the metadata names the config, threads included

    def test_a_mujoco_group_trains_each_run_as_it_trains_alone(self):
        # CleanRL's preset on HalfCheetah as a group of 3: its step budget ending mid-episode, the random
        # warm-up steps, the delayed actor and sampling with replacement; each seed the bytes it trains
        # alone, and the same with its envs stepped side by side on three workers (threads = 3).
        if "HalfCheetah-v4" not in harness.ddpg("env", "list", check=True).stdout:
            self.skipTest("this ddpg was built without MuJoCo")
        run = ["--env", "HalfCheetah-v4", "--preset", "cleanrl", "--set", "total_timesteps=1500", "--set",
               "warmup_steps=1000", "--set", "test_every=1", "--set", "test_episodes=1", "--set", "checkpoint_every=0"]
        group, workers, alone = harness.tmp("cheetah-group"), harness.tmp("cheetah-workers"), harness.tmp("cheetah-alone")
        harness.ddpg("train", "--seeds", "1-3", *run, "--out", group, check=True)
        harness.ddpg("train", "--seeds", "1-3", *run, "--set", "threads=3", "--out", workers, check=True)
        harness.ddpg("train", "--seeds", "2", *run, "--out", alone, check=True)
        with open(os.path.join(alone, "seed2", "summary.json")) as f:
            self.assertIn('"total_steps": 1500', f.read())
        same_run(self, os.path.join(group, "seed2"), os.path.join(alone, "seed2"))
        for seed in (1, 2, 3):
            a, b = os.path.join(group, f"seed{seed}"), os.path.join(workers, f"seed{seed}")
            self.assertEqual(rows_without_wall(os.path.join(a, "episodes.csv")),
                             rows_without_wall(os.path.join(b, "episodes.csv")))
            # With LibTorch 1.13 (Debian's, OpenBLAS) the runs' bits do not depend on the intra-op threads (3
            # here). With 2.11 on the GPU host this 256-256 group's agent.pt and eval.csv do: its 500 steps
            # acting with the agent, and the final test's 1,000, carry the rounding on through HalfCheetah's
            # dynamics, and the final test returns were 0.35% apart on one H200 (-554.99 against -553.04),
            # 12.7% on another (-498.59 against -442.58, both 2026-12-25), the same bytes on an H100. So there
            # only the same test episodes; that no run's env or generator went to another is what the
            # episodes.csv rows above hold (each seed's warm-up episode is its own), on every LibTorch.
            if libtorch_major() < 2:
                for name in ["eval.csv", "agent.pt"]:
                    self.assertTrue(filecmp.cmp(os.path.join(a, name), os.path.join(b, name), shallow=False), name)
            else:
                same_tests(self, os.path.join(a, "eval.csv"), os.path.join(b, "eval.csv"), None)

    def test_tasks_of_one_shape_share_a_group(self):
        # HalfCheetah-v4 and Walker2d-v4 (17 observations, 6 actions) in one group: each run steps its own
        # task and trains the bytes it trains alone. Hopper-v4 (11, 3) cannot join them: one line, exit 2.
        if "Walker2d-v4" not in harness.ddpg("env", "list", check=True).stdout:
            self.skipTest("this ddpg was built without MuJoCo")
        run = ["--preset", "cleanrl", "--set", "total_timesteps=1200", "--set", "warmup_steps=800", "--set",
               "test_every=1", "--set", "test_episodes=1", "--set", "checkpoint_every=0"]
        mixed = self.write_group(harness.tmp("tasks-mixed"), [("cheetah", 1, ["--env", "HalfCheetah-v4", *run]),
                                                              ("walker", 2, ["--env", "Walker2d-v4", *run])])
        r = harness.ddpg("train", "--group", mixed, check=True)
        self.assertIn("2 runs as one batched group on cpu", r.stdout)
        for name, seed, env in [("cheetah", 1, "HalfCheetah-v4"), ("walker", 2, "Walker2d-v4")]:
            alone = harness.tmp(f"tasks-alone-{name}")
            harness.ddpg("train", "--seeds", str(seed), "--env", env, *run, "--out", alone, check=True)
            same_run(self, os.path.join(os.path.dirname(mixed), name), os.path.join(alone, f"seed{seed}"))
        bad = self.write_group(harness.tmp("tasks-bad"), [("cheetah", 1, ["--env", "HalfCheetah-v4", *run]),
                                                          ("hopper", 2, ["--env", "Hopper-v4", *run])])
        r = harness.ddpg("train", "--group", bad)
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)
        self.assertIn("env (HalfCheetah-v4 vs Hopper-v4: 17 observations, 6 actions vs 11 observations, 3 actions)",
                      r.stderr)

    def test_a_batch_norm_group_trains_each_run_as_it_trains_alone(self):
        # The paper's preset, batch norm and all, as one batched group of 3: each seed the bytes it trains
        # as a group of one, its running statistics in agent.pt and actor.pt included.
        run = ["--preset", "paper", "--set", "episodes=3", "--set", "test_every=1",
               "--set", "test_episodes=1", "--set", "checkpoint_every=0"]
        group, alone = harness.tmp("bn-group"), harness.tmp("bn-alone")
        r = harness.ddpg("train", "--seeds", "1-3", *run, "--out", group, check=True)
        self.assertIn("3 runs as one batched group on cpu", r.stdout)
        harness.ddpg("train", "--seeds", "2", *run, "--out", alone, check=True)
        same_run(self, os.path.join(group, "seed2"), os.path.join(alone, "seed2"))
        self.assertFalse(filecmp.cmp(os.path.join(group, "seed1", "agent.pt"), os.path.join(group, "seed2", "agent.pt"),
                                     shallow=False))

    def test_a_finished_group_resumes_to_nothing(self):
        r = harness.ddpg("train", "--resume", self.alone, check=True)
        self.assertIn("done: 1 runs", r.stdout)
        same_run(self, os.path.join(self.group, "seed2"), os.path.join(self.alone, "seed2"))

    def test_runs_that_finish_early_leave_the_others_going(self):
        # Two MountainCar runs in one group file, one with a third of the other's budget.
        out = harness.tmp("early")
        os.makedirs(os.path.join(out, "configs"))
        for name, episodes in [("short", 1), ("long", 3)]:
            text = harness.ddpg("train", "--set", "env=MountainCarContinuous-v0", "--set", f"episodes={episodes}",
                                "--set", "test_episodes=1", "--set", "warmup_episodes=1", "--seed", "4",
                                "--print-config", check=True).stdout
            open(os.path.join(out, "configs", f"{name}.toml"), "w").write(text)
        open(os.path.join(out, "group.toml"), "w").write(
            '[[run]]\ndir = "short"\nconfig = "configs/short.toml"\n[[run]]\ndir = "long"\nconfig = "configs/long.toml"\n')
        r = harness.ddpg("train", "--group", os.path.join(out, "group.toml"), check=True)
        self.assertLess(r.stdout.index("finished " + os.path.join(out, "short")),
                        r.stdout.index("finished " + os.path.join(out, "long")))
        for name, episodes in [("short", 1), ("long", 3)]:
            with open(os.path.join(out, name, "episodes.csv")) as f:
                self.assertEqual(len(f.readlines()), 1 + episodes)
        # The short run is what it is alone.
        alone = harness.tmp("short-alone")
        os.makedirs(os.path.join(alone, "configs"))
        os.link(os.path.join(out, "configs", "short.toml"), os.path.join(alone, "configs", "short.toml"))
        open(os.path.join(alone, "group.toml"), "w").write('[[run]]\ndir = "short"\nconfig = "configs/short.toml"\n')
        harness.ddpg("train", "--group", os.path.join(alone, "group.toml"), check=True)
        same_run(self, os.path.join(out, "short"), os.path.join(alone, "short"))

    def test_a_regrouped_tail_keeps_each_runs_bytes(self):
        # Four runs of 1, 1, 2 and 3 episodes: once two are done the other two go on as a group of two, then
        # the last as a group of one (regroup_tail). Each run's files are those of the same group kept whole.
        budgets = [("a", 1, 1), ("b", 2, 1), ("c", 3, 2), ("d", 4, 3)]
        outs = {}
        for regroup in ["true", "false"]:
            out = harness.tmp(f"regroup-{regroup}")
            os.makedirs(os.path.join(out, "configs"))
            for name, seed, episodes in budgets:
                text = harness.ddpg("train", "--set", f"episodes={episodes}", "--set", "test_every=1", "--set",
                                    "test_episodes=1", "--set", "checkpoint_every=1", "--set", f"regroup_tail={regroup}",
                                    "--seed", str(seed), "--print-config", check=True).stdout
                open(os.path.join(out, "configs", f"{name}.toml"), "w").write(text)
            open(os.path.join(out, "group.toml"), "w").write(
                "".join(f'[[run]]\ndir = "{n}"\nconfig = "configs/{n}.toml"\n' for n, _, _ in budgets))
            outs[regroup] = (out, harness.ddpg("train", "--group", os.path.join(out, "group.toml"), check=True).stdout)
        regrouped = [line for line in outs["true"][1].splitlines() if line.startswith("regrouped")]
        self.assertEqual(regrouped, ["regrouped: the 2 unfinished runs go on as a group of 2 (of 4 before)",
                                     "regrouped: the 1 unfinished runs go on as a group of 1 (of 2 before)"])
        self.assertNotIn("regrouped", outs["false"][1])
        for name, _, episodes in budgets:
            with open(os.path.join(outs["true"][0], name, "episodes.csv")) as f:
                self.assertEqual(len(f.readlines()), 1 + episodes)
            same_run_but_config(self, os.path.join(outs["true"][0], name), os.path.join(outs["false"][0], name))
        # Its checkpoints too: the last run's resumes from the regrouped group's as from the whole one's.
        for regroup in ["true", "false"]:
            harness.ddpg("train", "--resume", os.path.join(outs[regroup][0], "d"), "--set", "episodes=4",
                             check=True)
        same_run_but_config(self, os.path.join(outs["true"][0], "d"), os.path.join(outs["false"][0], "d"))

    def test_batched_tests_give_the_serial_tests_returns(self):
        # test_actor = batched: the due tests act through the group's actor, every run's test step at
        # once; runs with 1, 2 and 3 test episodes leave the batch at different times, the third with its
        # actions clipped and scaled to the env's bounds (the exported policy's own clip and scale). Training is
        # untouched, and each test episode is the one the exported TorchScript policy plays, up to the
        # rounding of two implementations of the same actor (the returns agree to 1e-6 relative).
        runs = [("one", 1, 1), ("two", 2, 2), ("three", 3, 3)]
        extra = {"three": ["--set", "scale_actions=true", "--set", "clip_actions=true"]}
        outs = {}
        for actor in ["batched", "exported"]:
            out = harness.tmp(f"tests-{actor}")
            os.makedirs(os.path.join(out, "configs"))
            for name, seed, episodes in runs:
                text = harness.ddpg("train", *SHORT, *extra.get(name, []), "--set", f"test_episodes={episodes}", "--set",
                                    f'test_actor="{actor}"', "--seed", str(seed), "--print-config", check=True).stdout
                open(os.path.join(out, "configs", f"{name}.toml"), "w").write(text)
            open(os.path.join(out, "group.toml"), "w").write(
                "".join(f'[[run]]\ndir = "{n}"\nconfig = "configs/{n}.toml"\n' for n, _, _ in runs))
            harness.ddpg("train", "--group", os.path.join(out, "group.toml"), check=True)
            outs[actor] = out
        for name, _, episodes in runs:
            a, b = os.path.join(outs["batched"], name), os.path.join(outs["exported"], name)
            self.assertEqual(rows_without_wall(os.path.join(a, "episodes.csv")),
                             rows_without_wall(os.path.join(b, "episodes.csv")))
            self.assertTrue(filecmp.cmp(os.path.join(a, "agent.pt"), os.path.join(b, "agent.pt"), shallow=False))
            got, want = csv_rows(os.path.join(a, "eval.csv")), csv_rows(os.path.join(b, "eval.csv"))
            self.assertEqual(len(want), 3 * episodes)  # after each of the 3 episodes (the last is the final test)
            self.assertEqual(len(got), len(want))
            for g, w in zip(got, want):
                self.assertEqual([g[c] for c in ("after_episode", "test_episode", "length", "terminated")],
                                 [w[c] for c in ("after_episode", "test_episode", "length", "terminated")])
                self.assertAlmostEqual(float(g["return"]), float(w["return"]), delta=1e-6 * abs(float(w["return"])))
        r = harness.ddpg("train", *SHORT, "--set", 'test_actor="group"', "--out", harness.tmp("tests-bad"))
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("test_actor", r.stderr)
        self.assertIn("must be auto, exported, batched or background", r.stderr)

    def test_background_tests_are_the_exported_tests_played_beside_training(self):
        # test_actor = background: each due test plays as a job beside the loop, through a CPU copy of the
        # agent as it was when due (its actor through the CPU engine's layers), and is recorded when it
        # has ended. Training is untouched (episodes.csv, agent.pt), each test is the exported policy's up
        # to the two implementations' rounding (1e-6 relative, the budget's final test too), and keep_best
        # keeps the policy of the same test.
        run = ["--seeds", "1-2", "--set", "episodes=5", "--set", "test_every=1", "--set", "checkpoint_every=2",
               "--set", "keep_best=true"]
        outs = {}
        for actor in ["background", "exported"]:
            outs[actor] = harness.tmp(f"tests-{actor}-group")
            harness.ddpg("train", *run, "--set", "test_episodes=10", "--set", f'test_actor="{actor}"', "--out",
                         outs[actor], check=True)
        for seed in (1, 2):
            a, b = os.path.join(outs["background"], f"seed{seed}"), os.path.join(outs["exported"], f"seed{seed}")
            self.assertEqual(rows_without_wall(os.path.join(a, "episodes.csv")),
                             rows_without_wall(os.path.join(b, "episodes.csv")))
            self.assertTrue(filecmp.cmp(os.path.join(a, "agent.pt"), os.path.join(b, "agent.pt"), shallow=False))
            self.assertEqual(len(csv_rows(os.path.join(b, "eval.csv"))), 5 * 10)
            same_tests(self, os.path.join(a, "eval.csv"), os.path.join(b, "eval.csv"), 1e-6)
            with open(os.path.join(a, "summary.json")) as f, open(os.path.join(b, "summary.json")) as g:
                sa, sb = json.load(f), json.load(g)
            self.assertEqual(sa["best_after_episode"], sb["best_after_episode"])
            self.assertAlmostEqual(sa["best_test_mean"], sb["best_test_mean"], delta=1e-6 * abs(sb["best_test_mean"]))
        # Stopped (SIGTERM: every run checkpoints, each once its playing test has ended and is recorded)
        # or killed while its tests play, the group resumes to the bytes of the group never stopped. 400
        # test episodes (80,000 env steps) take about half as long as a training episode here, and the
        # signal comes a tenth of the way into the episode whose start began a test.
        long = [*run, "--set", "test_episodes=400", "--set", 'test_actor="background"']
        whole = harness.tmp("tests-background-whole")
        harness.ddpg("train", *long, "--out", whole, check=True)
        for sig, code in [(signal.SIGTERM, 143), (signal.SIGKILL, -signal.SIGKILL)]:
            out = harness.tmp(f"tests-background-{sig}")
            proc = subprocess.Popen([harness.ARGS.ddpg, "train", *long, "--out", out],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            harness.interrupt_mid_episode(proc, os.path.join(out, "seed2", "episodes.csv"), 4, 0.1, sig)
            self.assertEqual(proc.returncode, code, f"the group did not stop on signal {sig} part-way")
            harness.ddpg("train", "--resume", out, check=True)
            for seed in (1, 2):
                a, b = os.path.join(out, f"seed{seed}"), os.path.join(whole, f"seed{seed}")
                self.assertEqual(rows_without_wall(os.path.join(a, "episodes.csv")),
                                 rows_without_wall(os.path.join(b, "episodes.csv")))
                for name in ["eval.csv", "agent.pt", "actor.pt", "actor_best.pt"]:
                    self.assertTrue(filecmp.cmp(os.path.join(a, name), os.path.join(b, name), shallow=False), name)

    def test_batched_tests_play_a_runs_episodes_side_by_side_in_order(self):
        # test_actor = batched plays up to 16 of a run's test episodes at once, each on a test env of its
        # own. Hopper's episodes end when it falls, each at its own step, and 20 episodes are more than the
        # 16 lanes: lanes end out of order and are reused, yet eval.csv lists the episodes in their order,
        # each the episode the exported policy plays from the same seed: lengths equal, returns to 1e-6 on
        # LibTorch 1.13; on 2.11 (2026-12-25, GPU host) a return differed by 2e-5 relative (a Hopper
        # episode's contacts amplify the two implementations' rounding), so 1e-3 there.
        if "Hopper-v4" not in harness.ddpg("env", "list", check=True).stdout:
            self.skipTest("this ddpg was built without MuJoCo")
        run = ["--env", "Hopper-v4", "--preset", "cleanrl", "--set", "total_timesteps=600", "--set",
               "warmup_steps=300", "--set", "test_every=0", "--set", "test_every_steps=300", "--set",
               "test_episodes=20", "--set", "checkpoint_every=0"]
        outs = {}
        for actor in ["batched", "exported"]:
            outs[actor] = harness.tmp(f"hopper-tests-{actor}")
            harness.ddpg("train", "--seeds", "1-2", *run, "--set", f'test_actor="{actor}"', "--out", outs[actor],
                         check=True)
        for seed in (1, 2):
            a, b = os.path.join(outs["batched"], f"seed{seed}"), os.path.join(outs["exported"], f"seed{seed}")
            self.assertEqual(rows_without_wall(os.path.join(a, "episodes.csv")),
                             rows_without_wall(os.path.join(b, "episodes.csv")))
            got, want = csv_rows(os.path.join(a, "eval.csv")), csv_rows(os.path.join(b, "eval.csv"))
            self.assertGreaterEqual(len(want), 2 * 20)  # the test at 300 steps and the final one, at least
            self.assertEqual([(g["after_episode"], g["test_episode"]) for g in got],
                             [(w["after_episode"], w["test_episode"]) for w in want])
            self.assertEqual([g["test_episode"] for g in got[:20]], [str(i) for i in range(20)])
            self.assertGreater(len({w["length"] for w in want}), 3, "the episodes should end at different steps")
            same_tests(self, os.path.join(a, "eval.csv"), os.path.join(b, "eval.csv"),
                       1e-6 if libtorch_major() < 2 else 1e-3)

    def test_a_mixed_group_trains_each_run_as_it_trains_alone(self):
        # A sweep as one group: runs that differ in actor_lr, critic_lr and tau share a group (BatchedDDPG
        # keeps them per agent); each trains the bytes it trains alone. Runs differing in batch size cannot.
        out = harness.tmp("mixed")
        os.makedirs(os.path.join(out, "configs"))
        runs = [("base", 1, []), ("tau", 2, ["--set", "tau=0.05"]), ("lrs", 3, ["--set", "actor_lr=3e-3", "--set",
                                                                             "critic_lr=3e-4"])]
        for name, seed, extra in runs:
            text = harness.ddpg("train", *SHORT, *extra, "--seed", str(seed), "--print-config", check=True).stdout
            open(os.path.join(out, "configs", f"{name}.toml"), "w").write(text)
        open(os.path.join(out, "group.toml"), "w").write(
            "".join(f'[[run]]\ndir = "{n}"\nconfig = "configs/{n}.toml"\n' for n, _, _ in runs))
        r = harness.ddpg("train", "--group", os.path.join(out, "group.toml"), check=True)
        self.assertIn("3 runs as one batched group on cpu", r.stdout)
        for name, seed, extra in runs[1:]:
            alone = harness.tmp(f"mixed-alone-{name}")
            harness.ddpg("train", "--seeds", str(seed), *SHORT, *extra, "--out", alone, check=True)
            same_run(self, os.path.join(out, name), os.path.join(alone, f"seed{seed}"))
        # The tau run really used its tau: seed 2 with the default tau trains other bytes.
        self.assertFalse(filecmp.cmp(os.path.join(out, "tau", "agent.pt"), os.path.join(self.group, "seed2", "agent.pt"),
                                     shallow=False))
        text = harness.ddpg("train", *SHORT, "--set", "batch_size=32", "--seed", "4", "--print-config", check=True).stdout
        open(os.path.join(out, "configs", "batch.toml"), "w").write(text)
        open(os.path.join(out, "bad.toml"), "w").write(
            '[[run]]\ndir = "b1"\nconfig = "configs/base.toml"\n[[run]]\ndir = "b2"\nconfig = "configs/batch.toml"\n')
        r = harness.ddpg("train", "--group", os.path.join(out, "bad.toml"))
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("cannot train as one group", r.stderr)
        self.assertIn("batch_size (256 vs 32)", r.stderr)
        self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)

    def write_group(self, out, runs):
        """A group file in `out` listing runs [(name, seed, extra args)], their configs by --print-config."""
        os.makedirs(os.path.join(out, "configs"), exist_ok=True)
        for name, seed, extra in runs:
            text = harness.ddpg("train", *extra, "--seed", str(seed), "--print-config", check=True).stdout
            open(os.path.join(out, "configs", f"{name}.toml"), "w").write(text)
        path = os.path.join(out, "group.toml")
        open(path, "w").write("".join(f'[[run]]\ndir = "{n}"\nconfig = "configs/{n}.toml"\n' for n, _, _ in runs))
        return path

    def test_groups_at_once_train_each_run_as_its_group_alone(self):
        # Two groups in one process (--group twice), each on its own thread (on CUDA its own stream), drawing
        # their agents' initial weights from LibTorch's one generator by turns: every run's files are those
        # of its group trained alone. A SIGTERM checkpoints both; the same command continues both.
        mc = ["--set", "env=MountainCarContinuous-v0", "--set", "episodes=2", "--set", "warmup_episodes=1",
              "--set", "test_episodes=1", "--set", "checkpoint_every=1"]
        pend = self.write_group(harness.tmp("at-once-pendulum"), [("s1", 1, SHORT), ("s2", 2, SHORT)])
        car = self.write_group(harness.tmp("at-once-car"), [("c4", 4, mc), ("c5", 5, mc)])
        p = subprocess.Popen([harness.ARGS.ddpg, "train", "--group", pend, "--group", car],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        first = os.path.join(os.path.dirname(pend), "s1", "checkpoints", "checkpoint-000000000600.pt.json")
        while not os.path.exists(first):
            self.assertIsNone(p.poll(), "the groups finished before the stop")
            time.sleep(0.02)
        p.send_signal(signal.SIGTERM)
        stdout, _ = p.communicate(timeout=120)
        self.assertEqual(p.returncode, 143, stdout)
        self.assertIn("2 batched groups at once, 4 runs, each group on its own host thread", stdout)
        r = harness.ddpg("train", "--group", pend, "--group", car, check=True)
        self.assertIn("done: 4 runs in 2 groups", r.stdout)
        for name, seed in [("s1", 1), ("s2", 2)]:
            same_run(self, os.path.join(os.path.dirname(pend), name), os.path.join(self.group, f"seed{seed}"))
        alone = self.write_group(harness.tmp("car-alone"), [("c4", 4, mc), ("c5", 5, mc)])
        harness.ddpg("train", "--group", alone, check=True)
        for name in ("c4", "c5"):
            same_run(self, os.path.join(os.path.dirname(car), name), os.path.join(os.path.dirname(alone), name))

    def test_a_failing_group_leaves_the_others_training(self):
        # One of two groups cannot start (a run directory another process holds): the other trains to its
        # end; the process names the failed group in one line and exits 1.
        import fcntl
        good = self.write_group(harness.tmp("fail-good"), [("g1", 1, SHORT)])
        bad = self.write_group(harness.tmp("fail-bad"), [("b2", 2, SHORT)])
        held = os.path.join(os.path.dirname(bad), "b2")
        os.makedirs(held)
        with open(os.path.join(held, ".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            r = harness.ddpg("train", "--group", good, "--group", bad)
        self.assertEqual(r.returncode, 1, r.stderr)
        failures = [line for line in r.stderr.splitlines() if "failed" in line]
        self.assertEqual(len(failures), 2, r.stderr)  # the group's line and the count
        self.assertIn(f"ddpg: group {bad} failed: run directory", failures[0])
        self.assertIn("is in use by another ddpg process", failures[0])
        self.assertIn("1 of 2 groups failed; the others finished", failures[1])
        same_run(self, os.path.join(os.path.dirname(good), "g1"), os.path.join(self.group, "seed1"))
        r = harness.ddpg("train", "--group", good, "--group", good)
        self.assertEqual(r.returncode, 2)
        self.assertIn("is named twice", r.stderr)

    def test_a_killed_group_resumes_to_the_same_bytes(self):
        rng = random.Random(3)
        for trial in range(2):
            out = harness.tmp(f"killed{trial}")
            p = subprocess.Popen([harness.ARGS.ddpg, "train", "--seeds", "1-3", *SHORT, "--out", out],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            # Part-way into the last of the 3 episodes (each run has checkpointed after its first two).
            harness.interrupt_mid_episode(p, os.path.join(out, "seed3", "episodes.csv"), 2, rng.uniform(0.05, 0.7))
            self.assertEqual(p.returncode, -signal.SIGKILL, "the group finished before the kill")
            harness.ddpg("train", "--resume", out, check=True)
            for seed in (1, 2, 3):
                same_run(self, os.path.join(self.group, f"seed{seed}"), os.path.join(out, f"seed{seed}"))

    def test_sigterm_checkpoints_every_run(self):
        out = harness.tmp("stopped")
        p = subprocess.Popen([harness.ARGS.ddpg, "train", "--seeds", "1-3", *SHORT, "--out", out],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        first = os.path.join(out, "seed1", "checkpoints", "checkpoint-000000000600.pt.json")
        while not os.path.exists(first):
            self.assertIsNone(p.poll())
            time.sleep(0.02)
        p.send_signal(signal.SIGTERM)
        stdout, _ = p.communicate(timeout=60)
        self.assertEqual(p.returncode, 143, stdout)
        self.assertIn("Continue with the same command", stdout)
        harness.ddpg("train", "--resume", out, check=True)
        for seed in (1, 2, 3):
            same_run(self, os.path.join(self.group, f"seed{seed}"), os.path.join(out, f"seed{seed}"))

    def test_a_group_that_cannot_fit_is_refused_before_anything_is_written(self):
        out = harness.tmp("huge")
        r = harness.ddpg("train", "--seeds", "1-1000000", "--out", out, timeout=60)
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)
        self.assertRegex(r.stderr, r"a group of 1000000 runs \(Pendulum-v1, report\) needs about [\d.]+ GB of host "
                                   r"memory, and this machine has [\d.]+ GB available: train fewer runs at once")
        self.assertFalse(os.path.exists(out), "the refused group wrote files")

    def test_bad_input(self):
        out = ["--out", harness.tmp("bad")]
        cases = [(["--seeds", "3-1", *out], "runs backwards"), (["--seeds", "1,x", *out], "is not a list"),
                 (["--seeds", "1,1", *out], "listed twice"), (["--seeds", "1-2", "--seed", "3"], "not with --seed"),
                 (["--group", os.path.join(harness.ARGS.tmp, "none.toml")], "group file"),
                 (["--group", os.path.join(harness.ARGS.tmp, "none.toml"), *out], "only --set and --device apply")]
        for args, needle in cases:
            r = harness.ddpg("train", *args)
            self.assertEqual(r.returncode, 2, (args, r.stderr))
            self.assertIn(needle, r.stderr)
            self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)


if __name__ == "__main__":
    harness.main()
