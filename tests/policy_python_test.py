"""The exported actor in Python (Debian's python3-torch): torch.jit.load,
outputs equal to the C++ live actor, state_dict into the report's Actor
class (strict), metadata, and python/eval_policy.py."""
import json
import os
import subprocess
import sys
import unittest

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import harness


class Actor(nn.Module):
    """The report's actor (DDPG-RL-final model.py), restated for this test."""

    def __init__(self, state_dim, action_dim):
        super().__init__()
        self.linear1 = nn.Linear(state_dim, 256)
        self.linear2 = nn.Linear(256, 64)
        self.linear3 = nn.Linear(64, action_dim)

    def forward(self, state):
        y = F.relu(self.linear1(state))
        y = F.relu(self.linear2(y))
        return torch.tanh(self.linear3(y))


class PythonInterop(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = harness.tmp("fixture")
        os.makedirs(cls.dir)
        env = dict(os.environ, DDPG_FIXTURE_DIR=cls.dir)
        r = subprocess.run([harness.ARGS.tests_binary, "--gtest_filter=PolicyFixture.WriteForPython"], env=env,
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stdout + r.stderr
        data = np.loadtxt(os.path.join(cls.dir, "expected.csv"), delimiter=",", dtype=np.float32)
        cls.obs, cls.expected = torch.from_numpy(data[:, :3].copy()), torch.from_numpy(data[:, 3:].copy())

    def load(self):
        extra = {"metadata.json": ""}
        return torch.jit.load(os.path.join(self.dir, "actor.pt"), _extra_files=extra), json.loads(extra["metadata.json"])

    def test_outputs_equal_the_cpp_actor(self):
        m, _ = self.load()
        with torch.no_grad():
            diff = (m(self.obs) - self.expected).abs().max().item()
            self.assertLessEqual(diff, 1e-6)
            self.assertEqual(tuple(m(self.obs[0]).shape), (1,))  # 1-D in, 1-D out

    def test_state_dict_loads_into_the_reports_actor(self):
        m, _ = self.load()
        actor = Actor(3, 1)
        actor.load_state_dict(m.state_dict(), strict=True)
        with torch.no_grad():
            self.assertLessEqual((actor(self.obs) - self.expected).abs().max().item(), 1e-6)
        self.assertFalse(m.training)

    def test_a_batch_norm_actor_acts_in_python_as_in_cpp(self):
        # The paper's batch normalization travels in the file (running statistics, eval mode): Python's
        # torch.jit.load gives C++ LibTorch's numbers bit for bit, and the trained actor's in eval mode up
        # to rounding; clipping and scaling to [-2, 2] included (float64 out, as the agent sends it).
        data = np.loadtxt(os.path.join(self.dir, "expected_bn.csv"), delimiter=",", dtype=np.float64)
        obs = torch.from_numpy(data[:, :3].astype(np.float32))
        m = torch.jit.load(os.path.join(self.dir, "actor_bn.pt"))
        self.assertEqual([n for n, _ in m.named_children()], ["linear1", "bn1", "linear2", "bn2", "linear3", "bn3"])
        with torch.no_grad():
            out = m(obs)
        self.assertEqual(out.dtype, torch.float64)
        self.assertTrue(np.array_equal(out[:, 0].numpy(), data[:, 3]))
        live_scaled = np.clip(data[:, 4], -1, 1) * 2.0
        self.assertLessEqual(float(np.max(np.abs(out[:, 0].numpy() - live_scaled))), 1e-5)

    def test_metadata(self):
        _, meta = self.load()
        self.assertEqual(meta["format_version"], 1)
        self.assertEqual(meta["env_id"], "Pendulum-v1")
        self.assertEqual(meta["observation_size"], 3)
        self.assertEqual(meta["action_low"], [-2.0])
        self.assertIn("config_toml", meta)
        self.assertIn("torch_version", meta)

    def test_eval_policy_script_on_a_trained_run(self):
        run = harness.tmp("run")
        harness.ddpg("train", "--set", "episodes=1", "--set", "test_episodes=2", "--out", run, check=True)
        script = os.path.join(harness.ARGS.source, "python", "eval_policy.py")
        r = subprocess.run([sys.executable, script, os.path.join(run, "actor.pt"), "--episodes", "2", "--numpy"],
                           capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        self.assertIn("Pendulum-v1", r.stdout)
        self.assertIn("mean return", r.stdout)


if __name__ == "__main__":
    harness.main()
