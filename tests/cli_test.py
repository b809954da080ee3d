"""Bad input to the `ddpg` program: one clear line on stderr, a non-zero exit
code (2 for usage and configuration errors), never a signal or a core dump."""
import os
import unittest

import harness


class BadInput(unittest.TestCase):
    def expect_error(self, args, *needles, code=2, stdin=None):
        r = harness.ddpg(*args, input=stdin)
        self.assertEqual(r.returncode, code, f"ddpg {' '.join(args)}: exit {r.returncode}\n{r.stdout}\n{r.stderr}")
        lines = [l for l in r.stderr.splitlines() if l.strip()]
        self.assertEqual(len(lines), 1, f"expected one error line, got:\n{r.stderr}")
        self.assertTrue(lines[0].startswith("ddpg: "), lines[0])
        for n in needles:
            self.assertIn(n, lines[0])
        return lines[0]

    def file(self, name, text):
        path = os.path.join(harness.ARGS.tmp, name)
        with open(path, "w") as f:
            f.write(text)
        return path

    def test_version_prints_torch_and_blas(self):
        r = harness.ddpg("--version", check=True)
        self.assertIn("LibTorch", r.stdout)
        self.assertIn("CUDA", r.stdout)
        self.assertIn("BLAS", r.stdout)

    def test_bench_json(self):
        # The smoke-sized bench: every figure present and positive, both paths where the CPU engine runs.
        import json
        r = harness.ddpg("bench", "--quick", "--json", check=True)
        d = json.loads(r.stdout)
        self.assertEqual(d["threads"], 1)
        # Debian's LibTorch with OpenBLAS: the engine must run (a broken engine must not hide as "reference").
        self.assertTrue(d["cpu_engine"], d["engine"])
        values = {row["name"]: row["value"] for row in d["results"]}
        for name in ["env steps/s Pendulum-v1", "update, batch 64", "update, batch 256", "actor forward, 1 observation",
                     "train Pendulum-v1, report preset", "train Pendulum-v1, batch 64"]:
            self.assertGreater(values[name], 0, name)
        self.assertIn("update, batch 64, reference", values)
        # The engine's update makes no ATen call at all; the reference's autograd hundreds.
        self.assertEqual(values["ATen calls per update"], 0)
        self.assertGreater(values["ATen calls per update, reference"], 100)
        self.assertIn("CPU engine (cblas_sgemm from OpenBLAS", d["engine"])
        r = harness.ddpg("--version", check=True)
        self.assertIn("update on the CPU: the CPU engine (cblas_sgemm from OpenBLAS", r.stdout)
        self.assertIn("update on CUDA: ", r.stdout)
        self.expect_error(["bench", "--threads", "0"], "--threads", "must be > 0, got 0")
        self.expect_error(["bench", "--seconds", "-1"], "--seconds", "must be > 0, got -1")
        self.expect_error(["bench", "--device", "tpu"], "unknown device 'tpu'")

    def test_bench_of_a_task_with_the_presets(self):
        import json
        if "HalfCheetah-v4" not in harness.ddpg("env", "list", check=True).stdout:
            self.skipTest("this ddpg was built without MuJoCo")
        r = harness.ddpg("bench", "--env", "HalfCheetah-v4", "--quick", "--steps", "300", "--json", check=True)
        rows = {row["name"]: row for row in json.loads(r.stdout)["results"]}
        self.assertEqual(sorted(rows), sorted(f"train HalfCheetah-v4, {arm}" for arm in (
            "cleanrl preset", "cleanrl preset, reference", "paper preset", "paper preset, reference",
            "paper preset, no batch norm", "paper preset, no batch norm, reference")))
        for row in rows.values():
            self.assertGreater(row["value"], 0, row["name"])
        # Batch norm trains on the engine too; each row names its path.
        for arm in ("cleanrl preset", "paper preset", "paper preset, no batch norm"):
            self.assertIn("CPU engine", rows[f"train HalfCheetah-v4, {arm}"]["note"])
            self.assertTrue(rows[f"train HalfCheetah-v4, {arm}, reference"]["note"].endswith("reference"))
        self.expect_error(["bench", "--env", "Nope-v0"], "unknown environment", "'Nope-v0'")

    def test_env_list(self):
        r = harness.ddpg("env", "list", check=True)
        self.assertIn("Pendulum-v1", r.stdout)
        self.assertIn("MountainCarContinuous-v0", r.stdout)
        self.assertIn("max_episode_steps: 999", r.stdout)

    def test_unknown_env_lists_known_ids(self):
        actions = self.file("a.txt", "0.5\n")
        self.expect_error(["env", "replay", "--env", "CartPole-v1", "--state", "0,0", "--actions", actions],
                          "CartPole-v1", "Pendulum-v1", "MountainCarContinuous-v0")

    def test_malformed_state(self):
        actions = self.file("a.txt", "0.5\n")
        for state, needle in [("1", "needs 2 values"), ("1,2,3", "needs 2 values"), ("1,x", "'x' is not a number"),
                              ("nan,0", "not a finite number"), ("0,inf", "not a finite number"), ("1e999,0", "not a number"),
                              (",", "not a number")]:
            with self.subTest(state=state):
                self.expect_error(["env", "replay", "--env", "Pendulum-v1", f"--state={state}", "--actions", actions], needle)

    def test_malformed_actions_file_names_the_line(self):
        for text, needle in [("0.5\nabc\n", "line 2"), ("0.1\n0.2\n0.3,0.4\n", "line 3: expected 1 action value"),
                             ("nan\n", "line 1: 'nan' is not a finite number"), ("1\n-inf\n", "line 2"),
                             ("0.5x\n", "line 1")]:
            with self.subTest(text=text):
                path = self.file("bad.txt", text)
                self.expect_error(["env", "replay", "--env", "Pendulum-v1", "--state", "0,0", "--actions", path],
                                  path, needle)

    def test_missing_actions_file(self):
        self.expect_error(["env", "replay", "--env", "Pendulum-v1", "--state", "0,0", "--actions", "/nonexistent/a.txt"],
                          "/nonexistent/a.txt")

    def test_usage_errors(self):
        self.expect_error([], "subcommand")
        self.expect_error(["frobnicate"], "frobnicate")
        self.expect_error(["train", "--bogus"], "--bogus")
        self.expect_error(["env", "replay", "--env", "Pendulum-v1"], "--state")
        self.expect_error(["study", "report"], "study report", "directory")

    def test_an_episode_budget_under_a_step_budget_is_refused(self):
        # The cleanrl preset's budget is 1M env steps: --set episodes=3 would otherwise train all of them.
        out = harness.tmp("never-cleanrl")
        self.expect_error(["train", "--preset", "cleanrl", "--set", "episodes=3", "--out", out],
                          "episodes=3", "total_timesteps = 1000000")
        self.assertFalse(os.path.exists(out))
        # Turning the step budget off makes episodes the budget again: accepted.
        r = harness.ddpg("train", "--preset", "cleanrl", "--set", "total_timesteps=0", "--set", "episodes=3",
                         "--print-config", check=True)
        self.assertIn("episodes = 3", r.stdout)

    def test_config_errors_name_key_and_file(self):
        cases = [
            ("gama = 0.9\n", "unknown key 'gama'"),
            ("gamma = \"x\"\n", "'gamma' must be a number"),
            ("tau = 0.0\n", "'tau'"),
            ("gamma = 1.5\n", "'gamma'"),
            ("batch_size = 20000\n", "'batch_size'"),
            ("actor_lr = -1e-3\n", "'actor_lr'"),
            ("episodes = 0\n", "'episodes'"),
            ("actor_hidden = [0, 64]\n", "'actor_hidden'"),
            ("noise = \"pink\"\n", "'noise'"),
            ("env = \"Foo-v0\"\n", "'env'"),
            ("preset = \"fancy\"\n", "'preset'"),
            ("gamma = [\n", "invalid TOML"),
        ]
        for text, needle in cases:
            with self.subTest(text=text):
                path = self.file("bad.toml", text)
                self.expect_error(["train", "--config", path, "--out", harness.tmp("never")], needle, path)
                self.assertFalse(os.path.exists(harness.tmp("never")))  # refused before any work

    def test_bad_overrides(self):
        self.expect_error(["train", "--set", "nope=1"], "unknown key 'nope'")
        self.expect_error(["train", "--set", "gamma"], "key=value")
        self.expect_error(["train", "--set", "tau=2"], "'tau'")
        self.expect_error(["train", "--config", "/nonexistent.toml"], "/nonexistent.toml")

    def test_cuda_requested_without_cuda(self):
        if "CUDA yes" in harness.ddpg("--version").stdout:
            self.skipTest("this build has CUDA")
        self.expect_error(["train", "--device", "cuda", "--set", "episodes=1", "--out", harness.tmp("cuda")],
                          "cuda", "without CUDA")
        self.expect_error(["train", "--device", "tpu", "--set", "episodes=1", "--out", harness.tmp("tpu")], "unknown device")

    def test_output_directory_problems(self):
        busy = harness.tmp("busy")
        os.makedirs(busy)
        self.file("busy/keep.txt", "x")
        self.expect_error(["train", "--set", "episodes=1", "--out", busy], "not empty", code=1)
        self.assertTrue(os.path.exists(os.path.join(busy, "keep.txt")))  # nothing lost
        plain = self.file("plainfile", "x")
        self.expect_error(["train", "--set", "episodes=1", "--out", plain], "not a directory", code=1)
        if os.geteuid() != 0:  # root can write anywhere
            locked = harness.tmp("locked")
            os.makedirs(locked, mode=0o500)
            self.expect_error(["train", "--set", "episodes=1", "--out", os.path.join(locked, "run")], "", code=1)
        self.expect_error(["train", "--set", "episodes=1", "--out", "/proc/ddpg-run"], "/proc/ddpg-run", code=1)

    def test_eval_bad_policies(self):
        self.expect_error(["eval", "--policy", "/nonexistent/actor.pt"], "does not exist", code=1)
        text = self.file("notapolicy.pt", "hello")
        self.expect_error(["eval", "--policy", text], "not a readable TorchScript policy", code=1)
        self.expect_error(["eval", "--policy", harness.ARGS.tmp], "is a directory", code=1)
        self.expect_error(["export", "--run", harness.ARGS.tmp], "not a run directory", code=1)


if __name__ == "__main__":
    harness.main()
