#!/usr/bin/env python3
"""Run a ddpg-cpp policy (a run's actor.pt) from Python.

    python3 python/eval_policy.py runs/<run>/actor.pt [--episodes 5] [--seed 0] [--numpy]

Needs only PyTorch. The file is plain TorchScript: forward(obs) takes float32
[batch, obs_dim] or [obs_dim] and returns the action in the env's units, so
nothing else is needed to use it. Rolls out in Gymnasium when it is installed
(and --numpy is not given), else in the few-line numpy copies below.
"""
import argparse
import json
import math

import numpy as np
import torch


class NumpyPendulum:
    """Pendulum-v1's dynamics (gymnasium/envs/classic_control/pendulum.py)."""

    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)

    def reset(self):
        self.th, self.thdot = self.rng.uniform(-np.pi, np.pi), self.rng.uniform(-1, 1)
        self.t = 0
        return self.obs()

    def obs(self):
        return np.array([np.cos(self.th), np.sin(self.th), self.thdot], dtype=np.float32)

    def step(self, a):
        u = float(np.clip(a[0], -2.0, 2.0))
        norm = ((self.th + np.pi) % (2 * np.pi)) - np.pi
        cost = norm**2 + 0.1 * self.thdot**2 + 0.001 * u**2
        self.thdot = np.clip(self.thdot + (15.0 * np.sin(self.th) + 3.0 * u) * 0.05, -8, 8)
        self.th = self.th + self.thdot * 0.05
        self.t += 1
        return self.obs(), -cost, False, self.t >= 200


class NumpyMountainCar:
    """MountainCarContinuous-v0's dynamics (continuous_mountain_car.py)."""

    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)

    def reset(self):
        self.p, self.v, self.t = self.rng.uniform(-0.6, -0.4), 0.0, 0
        return np.array([self.p, self.v], dtype=np.float32)

    def step(self, a):
        a = float(a[0])
        v = np.clip(self.v + min(max(a, -1.0), 1.0) * 0.0015 - 0.0025 * math.cos(3 * self.p), -0.07, 0.07)
        p = np.clip(self.p + v, -1.2, 0.6)
        if p == -1.2 and v < 0:
            v = 0.0
        done = bool(p >= 0.45 and v >= 0)
        self.p, self.v = float(np.float32(p)), float(np.float32(v))
        self.t += 1
        return np.array([self.p, self.v], dtype=np.float32), (100.0 if done else 0.0) - 0.1 * a * a, done, self.t >= 999


def make_env(env_id, seed, use_numpy):
    if not use_numpy:
        try:
            import gymnasium as gym

            env = gym.make(env_id)
            state = {"first": True}

            class Wrapped:
                def reset(self):
                    obs, _ = env.reset(seed=seed if state.pop("first", False) else None)
                    return obs

                def step(self, a):
                    obs, r, term, trunc, _ = env.step(a)
                    return obs, r, term, trunc

            return Wrapped(), "Gymnasium " + gym.__version__
        except ImportError:
            pass
    envs = {"Pendulum-v1": NumpyPendulum, "MountainCarContinuous-v0": NumpyMountainCar}
    if env_id not in envs:
        raise SystemExit(f"eval_policy.py: no numpy copy of {env_id}; install Gymnasium")
    return envs[env_id](seed), "the numpy copy in this script"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policy", help="a run's actor.pt")
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--numpy", action="store_true", help="use the numpy env even if Gymnasium is installed")
    args = ap.parse_args()

    extra = {"metadata.json": ""}
    try:
        policy = torch.jit.load(args.policy, map_location="cpu", _extra_files=extra)
    except Exception as e:  # a missing or corrupt file
        raise SystemExit(f"eval_policy.py: cannot load {args.policy}: {str(e).splitlines()[0]}")
    meta = json.loads(extra["metadata.json"])
    print(f"policy {args.policy}: {meta['env_id']}, preset {meta['preset']}, seed {meta['seed']}, "
          f"{meta['training_episodes']} episodes / {meta['training_steps']} steps, "
          f"final test return {meta['final_test_return']:.2f}, exported by LibTorch {meta['torch_version']}")

    env, where = make_env(meta["env_id"], args.seed, args.numpy)
    print(f"rolling out {args.episodes} noise-free episodes in {where}")
    returns = []
    with torch.no_grad():
        for i in range(args.episodes):
            obs, total, done = env.reset(), 0.0, False
            while not done:
                action = policy(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(np.float64)
                obs, reward, terminated, truncated = env.step(action)
                total += reward
                done = terminated or truncated
            returns.append(total)
            print(f"episode {i}: return {total:.2f}")
    print(f"mean return {np.mean(returns):.2f} (std {np.std(returns):.2f})")


if __name__ == "__main__":
    main()
