#!/usr/bin/env python3
"""A tight Python PyTorch DDPG with the report preset's setup, for speed ratios.

    /usr/bin/python3 bench/python_ddpg.py [--episodes 5] [--threads 1] [--batch 256]

Same work per environment step as `ddpg train`: actor forward for the action,
OU noise, a Pendulum-v1 step (numpy, Gymnasium's equations), a store into a
preallocated tensor ring, a uniform minibatch without replacement, the critic
step, the actor step and both soft updates. Prints env steps per second of the
training phase (after 2 warm-up episodes), like `ddpg bench`'s last row.
"""
import argparse
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F


class Actor(nn.Module):
    def __init__(self, s, a):
        super().__init__()
        self.linear1, self.linear2, self.linear3 = nn.Linear(s, 256), nn.Linear(256, 64), nn.Linear(64, a)

    def forward(self, x):
        return torch.tanh(self.linear3(F.relu(self.linear2(F.relu(self.linear1(x))))))


class Critic(nn.Module):
    def __init__(self, s, a):
        super().__init__()
        self.linear1, self.linear2, self.linear3 = nn.Linear(s + a, 256), nn.Linear(256, 64), nn.Linear(64, 1)

    def forward(self, x, a):
        return self.linear3(F.relu(self.linear2(F.relu(self.linear1(torch.cat((x, a), 1))))))


class Pendulum:
    def __init__(self, rng):
        self.rng = rng

    def reset(self):
        self.th, self.thdot, self.t = self.rng.uniform(-np.pi, np.pi), self.rng.uniform(-1, 1), 0
        return np.array([np.cos(self.th), np.sin(self.th), self.thdot], dtype=np.float32)

    def step(self, u):
        u = min(max(float(u), -2.0), 2.0)
        norm = ((self.th + np.pi) % (2 * np.pi)) - np.pi
        cost = norm**2 + 0.1 * self.thdot**2 + 0.001 * u**2
        self.thdot = min(max(self.thdot + (15.0 * np.sin(self.th) + 3.0 * u) * 0.05, -8.0), 8.0)
        self.th += self.thdot * 0.05
        self.t += 1
        return np.array([np.cos(self.th), np.sin(self.th), self.thdot], dtype=np.float32), -cost, self.t >= 200


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--batch", type=int, default=256)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    actor, actor_t, critic, critic_t = Actor(3, 1), Actor(3, 1), Critic(3, 1), Critic(3, 1)
    actor_t.load_state_dict(actor.state_dict())
    critic_t.load_state_dict(critic.state_dict())
    aopt, copt = torch.optim.Adam(actor.parameters(), 1e-3), torch.optim.Adam(critic.parameters(), 1e-3)
    cap, gamma, tau = 10000, 0.95, 0.01
    S, A, R, S2 = torch.zeros(cap, 3), torch.zeros(cap, 1), torch.zeros(cap, 1), torch.zeros(cap, 3)
    size = pos = 0
    env, ou = Pendulum(rng), np.zeros(1)

    def store(s, a, r, s2):
        nonlocal size, pos
        S[pos], A[pos], R[pos], S2[pos] = torch.from_numpy(s), float(a), r, torch.from_numpy(s2)
        pos, size = (pos + 1) % cap, min(size + 1, cap)

    for _ in range(2):  # warm-up
        s, done = env.reset(), False
        while not done:
            a = rng.uniform(-2, 2)
            s2, r, done = env.step(a)
            store(s, a, r, s2)
            s = s2
    steps, t0 = 0, time.perf_counter()
    for k in range(args.episodes):
        eps = max(0.05, 0.9 * 0.95**k)
        s, done = env.reset(), False
        while not done:
            with torch.no_grad():
                mu = actor(torch.from_numpy(s).unsqueeze(0))[0, 0].item()
            ou += 0.15 * (0.0 - ou) + 0.2 * rng.standard_normal(1)
            a = mu + eps * ou[0]
            s2, r, done = env.step(a)
            store(s, a, r, s2)
            s = s2
            steps += 1
            idx = torch.from_numpy(rng.choice(size, args.batch, replace=False))
            bs, ba, br, bs2 = S[idx], A[idx], R[idx], S2[idx]
            with torch.no_grad():
                y = br + gamma * critic_t(bs2, actor_t(bs2))
            loss = F.mse_loss(critic(bs, ba), y)
            copt.zero_grad()
            loss.backward()
            copt.step()
            aloss = -critic(bs, actor(bs)).mean()
            aopt.zero_grad()
            aloss.backward()
            aopt.step()
            with torch.no_grad():
                for net_t, net in ((actor_t, actor), (critic_t, critic)):
                    for pt, p in zip(net_t.parameters(), net.parameters()):
                        pt.mul_(1 - tau).add_(p, alpha=tau)
    rate = steps / (time.perf_counter() - t0)
    print(f"python PyTorch {torch.__version__} DDPG, batch {args.batch}, {args.threads} thread(s): {rate:.0f} env steps/s")


if __name__ == "__main__":
    main()
