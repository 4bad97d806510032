#!/usr/bin/env python3
"""A PyTorch IQL beside ours on the own-landmark check (issue 27, experiments/RESULTS.md).

EPyMARL's IQL as `maal train --method iql` runs it on simple-spread with
env.spread_reward = "own-landmark": one feed-forward network (Linear-ReLU-Linear-ReLU-Linear,
64 wide) shared by the agents with the agent id one-hot in its input, epsilon 1.0 -> 0.05 over
50,000 steps, a buffer of 5000 episodes, one train step per episode on 32 of them, Adam 5e-4,
gradient norm clip 10, double Q, a hard target copy every 200 train steps, gamma 0.99, the
truncation at 25 steps bootstrapped. It prints the greedy score (mean over steps and agents of
minus agent i's distance to landmark i; 50 episodes) every 2,000 episodes, the numbers that
`maal train ... --config own.toml` writes to eval.csv.

The physics is MPE's written again in numpy (tools/spread_reference.py's constants), in either
integration order: --integration mpe (the original MPE: velocity, then position) or
pettingzoo (position first). --reward team trains on the agents' mean reward, as our learner
does; own on each agent's own. A yardstick for our learner, not part of the build or the tests.

    python3 -m venv /tmp/torch && /tmp/torch/bin/pip install numpy torch
    /tmp/torch/bin/python tools/iql_reference.py --integration mpe --reward team --seed 0
"""
import argparse

import numpy as np
import torch
import torch.nn as nn

MOVES = np.array([[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]], float)


class Spread:
    """simple_spread's world with the own-landmark reward."""

    def __init__(self, n, rng, integration):
        self.n, self.rng, self.velocity_first = n, rng, integration == "mpe"

    def reset(self):
        n = self.n
        self.p = self.rng.uniform(-1, 1, (n, 2))
        self.v = np.zeros((n, 2))
        self.lm = self.rng.uniform(-1, 1, (n, 2))
        return self.obs()

    def obs(self):
        n, rows = self.n, []
        for i in range(n):
            parts = [self.v[i], self.p[i]] + [self.lm[j] - self.p[i] for j in range(n)]
            parts += [self.p[j] - self.p[i] for j in range(n) if j != i]
            parts += [np.zeros(2 * (n - 1)), np.eye(n)[i]]
            rows.append(np.concatenate(parts))
        return np.array(rows, np.float32)

    def step(self, actions):
        n = self.n
        force = MOVES[actions] * 5.0
        for i in range(n):
            for j in range(i + 1, n):
                delta = self.p[i] - self.p[j]
                dist = np.linalg.norm(delta)
                pen = np.logaddexp(0, -(dist - 0.3) / 1e-3) * 1e-3
                f = 100 * delta / max(dist, 1e-9) * pen
                force[i] += f
                force[j] -= f
        if not self.velocity_first:
            self.p = self.p + self.v * 0.1
        self.v = self.v * 0.75 + force * 0.1
        if self.velocity_first:
            self.p = self.p + self.v * 0.1
        return self.obs(), -np.linalg.norm(self.p - self.lm, axis=1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--agents", type=int, default=3)
    ap.add_argument("--integration", choices=["mpe", "pettingzoo"], default="mpe")
    ap.add_argument("--reward", choices=["team", "own"], default="team")
    a = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)
    env = Spread(a.agents, rng, a.integration)
    dim = env.reset().shape[1]

    def net():
        return nn.Sequential(nn.Linear(dim, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, 5))

    q, target = net(), net()
    target.load_state_dict(q.state_dict())
    opt = torch.optim.Adam(q.parameters(), lr=5e-4)
    buffer, steps, updates = [], 0, 0

    def play(greedy):
        nonlocal steps
        o = env.reset()
        obs, acts, rews, score = [], [], [], 0.0
        for _ in range(25):
            with torch.no_grad():
                best = q(torch.from_numpy(o)).numpy().argmax(1)
            eps = 0.0 if greedy else max(0.05, 1.0 - 0.95 * steps / 50000)
            explore = rng.random(a.agents) < eps
            act = np.where(explore, rng.integers(5, size=a.agents), best)
            o1, own = env.step(act)
            obs.append(o)
            acts.append(act)
            rews.append(own if a.reward == "own" else np.full(a.agents, own.mean()))
            score += own.mean() / 25
            o = o1
            steps += 0 if greedy else 1
        obs.append(o)
        return np.array(obs), np.array(acts), np.array(rews, np.float32), score

    for episode in range(1, a.episodes + 1):
        buffer.append(play(False)[:3])
        buffer = buffer[-5000:]
        if len(buffer) >= 32:
            pick = rng.choice(len(buffer), 32, replace=False)
            o = torch.from_numpy(np.stack([buffer[k][0] for k in pick]))
            u = torch.from_numpy(np.stack([buffer[k][1] for k in pick])).long()
            r = torch.from_numpy(np.stack([buffer[k][2] for k in pick]))
            qs = q(o)
            chosen = qs[:, :-1].gather(3, u.unsqueeze(3)).squeeze(3)
            with torch.no_grad():
                pick1 = qs[:, 1:].argmax(3, keepdim=True)
                y = r + 0.99 * target(o[:, 1:]).gather(3, pick1).squeeze(3)
            loss = ((chosen - y) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(q.parameters(), 10)
            opt.step()
            updates += 1
            if updates % 200 == 0:
                target.load_state_dict(q.state_dict())
        if episode % 2000 == 0:
            score = np.mean([play(True)[3] for _ in range(50)])
            print(f"after {episode} episodes: greedy score {score:.3f}", flush=True)


if __name__ == "__main__":
    main()
