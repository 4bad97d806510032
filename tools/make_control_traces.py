#!/usr/bin/env python3
"""Record Gymnasium's own CartPole-v1 and Pendulum-v1 trajectories in tests/fixtures/control/.

The Rust domains `cartpole` and `pendulum` (env-server/src/domains/control.rs) replay them:
from each episode's recorded initial state they apply the recorded actions and compare the
float64 state, the reward, the terminated/truncated flags and the float32 observation after
every step.

Each episode comes from ``gymnasium.make(...)`` (so the TimeLimit wrapper's truncation is in
the trace), reset with a fixed seed, stepped with seeded actions:
- CartPole-v1: uniformly random pushes (episodes that fall, so termination is covered) and a
  balancing controller with 10% random pushes (episodes that reach the 500-step limit);
- Pendulum-v1: uniform torques in [-2.5, 2.5] (the environment clips them to [-2, 2]), and
  a bang-bang swing-up (large angular speeds reach the +-8 clip).

Only needed to regenerate the fixtures; the build, the tests and CI never run it. Rerunning it
writes byte-identical files.

    python3 -m venv .venv && .venv/bin/pip install -r tools/requirements-fixtures.txt
    .venv/bin/python tools/make_control_traces.py [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os

import gymnasium as gym
import numpy as np

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_OUT = os.path.join(REPO_ROOT, "tests", "fixtures", "control")


def record(env_id: str, seed: int, act) -> dict:
    """One episode of `env_id` reset with `seed`, stepped with `act(state)` until it ends."""
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    ep = {"initial_state": [float(v) for v in env.unwrapped.state], "initial_obs": [float(v) for v in obs],
          "actions": [], "states": [], "obs": [], "rewards": [], "terminated": [], "truncated": []}
    while True:
        a = act(env.unwrapped.state)
        obs, r, term, trunc, _ = env.step(a)
        ep["actions"].append(a if isinstance(a, int) else [float(a[0])])
        ep["states"].append([float(v) for v in env.unwrapped.state])
        ep["obs"].append([float(v) for v in obs])
        ep["rewards"].append(float(r))
        ep["terminated"].append(bool(term))
        ep["truncated"].append(bool(trunc))
        if term or trunc:
            return ep


def cartpole_episode(seed: int, balance: bool) -> dict:
    rng = np.random.default_rng(1000 + seed)

    def act(state):
        x, x_dot, th, th_dot = state
        if balance and rng.random() > 0.1:
            return int(th + 0.5 * th_dot + 0.01 * x + 0.05 * x_dot > 0)
        return int(rng.integers(0, 2))

    return record("CartPole-v1", seed, act)


def pendulum_episode(seed: int, swing: bool) -> dict:
    rng = np.random.default_rng(2000 + seed)

    def act(state):
        th, th_dot = state
        if swing:
            return np.array([2.0 if th_dot >= 0 else -2.0], dtype=np.float32)
        return rng.uniform(-2.5, 2.5, size=(1,)).astype(np.float32)

    return record("Pendulum-v1", seed, act)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=DEFAULT_OUT)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    traces = {
        "cartpole.json": ("CartPole-v1", [cartpole_episode(s, balance=s % 2 == 1) for s in range(6)]),
        "pendulum.json": ("Pendulum-v1", [pendulum_episode(s, swing=s % 2 == 1) for s in range(4)]),
    }
    for name, (env_id, episodes) in traces.items():
        if env_id == "CartPole-v1":
            assert any(e["terminated"][-1] for e in episodes), "a cartpole episode must fall"
            assert any(e["truncated"][-1] and len(e["actions"]) == 500 for e in episodes), "one must reach 500"
        else:
            assert all(len(e["actions"]) == 200 for e in episodes)
            assert any(abs(s[1]) == 8.0 for e in episodes for s in e["states"]), "the speed clip must be hit"
            assert any(abs(a[0]) > 2.0 for e in episodes for a in e["actions"]), "the torque clip must be hit"
        doc = {"env": env_id, "gymnasium": gym.__version__, "numpy": np.__version__,
               "script": "tools/make_control_traces.py", "episodes": episodes}
        path = os.path.join(args.out, name)
        with open(path + ".tmp", "w") as f:
            json.dump(doc, f, separators=(",", ":"))
            f.write("\n")
        os.replace(path + ".tmp", path)
        steps = sum(len(e["actions"]) for e in episodes)
        print(f"{path}: {len(episodes)} episodes, {steps} steps")


if __name__ == "__main__":
    main()
