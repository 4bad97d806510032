"""Tests of the maal_envs binding (run by .ci/run after `pip install ./python`):

    python python/tests/test_envs.py

PettingZoo's own parallel_api_test on every domain (warnings are failures), a simple_spread
trajectory stepped beside PettingZoo's simple_spread_v3 from the same state, simple_spread
started at PettingZoo traces' placements against the traces `maal particle replay` checks,
seeding, and the
exceptions bad input raises, and the Python examples of README.md and docs/python.md. Exits non-zero on the first failure.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
from pettingzoo.mpe import simple_spread_v3
from pettingzoo.test import parallel_api_test

from maal_envs import config_text, parallel_env

DOMAINS = [
    ("maze", {}),
    ("maze", {"followers": 2}),
    ("simple-navigation", {}),
    ("simple-navigation", {"continuous": True, "landmarks": 4}),
    ("simple-spread", {}),
    ("simple-spread", {"continuous": True}),
]


def test_parallel_api():
    for kind, kwargs in DOMAINS:
        env = parallel_env(kind, **kwargs)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            parallel_api_test(env, num_cycles=1000)


def rollout(env, seed, steps, action_seed=0):
    """Observations and rewards of one episode under seeded random actions."""
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: int(rng.integers(env.action_space(a).n)) for a in env.agents}
        obs, rew, _, _, _ = env.step(actions)
        out.append((obs, rew))
    return out


def same(a, b):
    return repr(a) == repr(b)


def test_seeding():
    env = parallel_env("simple-navigation")
    first = rollout(env, seed=3, steps=40)
    assert same(first, rollout(env, seed=3, steps=40)), "the same seed gave two trajectories"
    assert not same(first, rollout(env, seed=4, steps=40)), "seeds 3 and 4 gave one trajectory"
    # reset() without a seed continues the generator: episode 2 of seed 3, not episode 1 again
    env.reset(seed=3)
    o1, _ = env.reset()
    o0, _ = env.reset(seed=3)
    assert not same(o0, o1), "reset() without a seed repeated the seeded episode"


def test_episodes_of_a_maal_run():
    """reset(seed=s), then reset() k times, draws episode k of `maal train --seed s`: the
    goals of a run's metrics.csv, episode by episode (the maze and Simple Navigation)."""
    root = Path(__file__).resolve().parents[2]
    maal = Path(os.environ.get("MAAL_BIN", root / "target" / "release" / "maal"))
    if not maal.exists():
        raise AssertionError(f"{maal} not found: build it first (cargo build --release) or set MAAL_BIN")
    for kind in ["simple-navigation", "maze"]:
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "run"
            subprocess.run(
                [str(maal), "train", "--env", kind, "--episodes", "12", "--seed", "3", "--out", str(out), "--quiet"],
                check=True,
                stdout=subprocess.DEVNULL,
            )
            with open(out / "metrics.csv") as f:
                goals = [row["goal"] for row in csv.DictReader(f)]
            # from keyword arguments, and from the run's own config.toml
            for env in [parallel_env(kind), parallel_env(config=out / "config.toml")]:
                leader = env.possible_agents[0]
                ours = []
                for k in range(len(goals)):
                    _, infos = env.reset(seed=3) if k == 0 else env.reset()
                    ours.append(env.goal_names[infos[leader]["goal"]])
                assert ours == goals, f"{kind}: binding {ours} against maal train {goals}"


def test_against_pettingzoo_simple_spread():
    """Our simple-spread and PettingZoo's simple_spread_v3 from our initial state, the same
    discrete actions: the same observations and rewards to f32 rounding for all 25 steps."""
    n = 3
    ours = parallel_env("simple-spread", agents=n)
    ours.reset(seed=11)
    state = ours.state()
    theirs = simple_spread_v3.parallel_env(N=n, local_ratio=0.5, max_cycles=25, continuous_actions=False)
    theirs.reset(seed=0)
    world = theirs.unwrapped.world
    for i, a in enumerate(world.agents):
        a.state.p_pos = np.array(state[4 * i : 4 * i + 2], dtype=np.float64)
        a.state.p_vel = np.array(state[4 * i + 2 : 4 * i + 4], dtype=np.float64)
    for k, lm in enumerate(world.landmarks):
        lm.state.p_pos = np.array(state[4 * n + 2 * k : 4 * n + 2 * k + 2], dtype=np.float64)
    rng = np.random.default_rng(5)
    worst = 0.0
    for t in range(25):
        acts = [int(rng.integers(5)) for _ in range(n)]
        o, r, _, trunc, _ = ours.step({f"agent{i + 1}": acts[i] for i in range(n)})
        po, pr, _, ptrunc, _ = theirs.step({f"agent_{i}": acts[i] for i in range(n)})
        for i in range(n):
            d = np.max(np.abs(o[f"agent{i + 1}"] - po[f"agent_{i}"]))
            worst = max(worst, float(d), abs(r[f"agent{i + 1}"] - pr[f"agent_{i}"]))
            assert trunc[f"agent{i + 1}"] == ptrunc[f"agent_{i}"], f"truncation differs at step {t + 1}"
    # our state starts from f32s of the f64 positions, so PettingZoo starts up to 3e-8 away
    assert worst < 1e-5, f"largest difference from PettingZoo {worst:e}"
    assert not ours.agents, "simple-spread did not end after 25 steps"


def test_replays_pettingzoo_traces():
    """simple-spread started at a PettingZoo trace's placements (reset's options) and driven by
    its actions follows the trace that `maal particle replay` checks (tests/fixtures/particle,
    recorded from PettingZoo 1.24.3 by tools/make_particle_traces.py): every agent's position,
    every reward, agent 0's observation, at every step, to the replay's tolerances (f64
    rewards 1e-9; f32 observations 1e-6; positions read through state()'s f32s, 1e-6)."""
    root = Path(__file__).resolve().parents[2]
    for name in ["random_discrete", "random_continuous", "crowded_discrete"]:
        with open(root / "tests" / "fixtures" / "particle" / f"{name}.json") as f:
            trace = json.load(f)
        n = len(trace["agents0"])
        steps = trace["steps"]
        env = parallel_env("simple-spread", agents=n, continuous=trace["continuous"], max_steps=len(steps))
        env.reset(seed=0, options={"agent_positions": trace["agents0"], "landmark_positions": trace["landmarks"]})
        worst = {"pos": 0.0, "rew": 0.0, "obs": 0.0}
        for t, step in enumerate(steps):
            acts = {f"agent{i + 1}": step["acts"][f"agent_{i}"] for i in range(n)}
            obs, rew, _, trunc, _ = env.step(acts)
            state = env.state()
            for i in range(n):
                for d in range(2):
                    worst["pos"] = max(worst["pos"], abs(float(state[4 * i + d]) - step["pos"][i][d]))
                worst["rew"] = max(worst["rew"], abs(rew[f"agent{i + 1}"] - step["rew"][f"agent_{i}"]))
            worst["obs"] = max(worst["obs"], float(np.max(np.abs(obs["agent1"] - np.asarray(step["obs_agent_0"])))))
            assert trunc["agent1"] == (t + 1 == len(steps)), f"{name}: truncation at step {t + 1}"
        assert worst["pos"] < 1e-6 and worst["rew"] < 1e-9 and worst["obs"] < 1e-6, f"{name}: largest errors {worst}"
    # bad placements are Python exceptions naming what is wrong
    env = parallel_env("simple-spread", agents=3)
    one = {"agent_positions": [[0, 0]], "landmark_positions": [[0, 0]] * 3}
    raises(ValueError, env.reset, options=one, match="3 agent and 3 landmark positions")
    raises(ValueError, env.reset, options={"agent_positions": [[0, 0]] * 3}, match="both")
    env.reset(seed=0, options={"shuffle": True})  # an option it does not know is ignored
    nan = {"agent_positions": [[float("nan"), 0]] * 3, "landmark_positions": [[0, 0]] * 3}
    raises(ValueError, env.reset, options=nan, match="finite")
    nav = parallel_env("simple-navigation")
    placed = {"agent_positions": [[0, 0]] * 3, "landmark_positions": [[0, 0]] * 6}
    raises(ValueError, nav.reset, options=placed, match="only simple-spread")


def raises(exc, f, *args, match=None, **kwargs):
    try:
        f(*args, **kwargs)
    except exc as e:
        if match is not None and match not in str(e):
            raise AssertionError(f"{exc.__name__} without {match!r}: {e}") from e
        return
    raise AssertionError(f"{f.__name__} raised no {exc.__name__}")


def test_bad_input():
    raises(ValueError, parallel_env, "simple-navigation", landmarks=99, match="env.landmarks")
    raises(ValueError, parallel_env, "simple-navigation", bogus=1, match="bogus")
    raises(ValueError, parallel_env, "no-such-domain", match="no-such-domain")
    raises(ValueError, parallel_env, "maze", maze="/no/such.maze", match="/no/such.maze")
    env = parallel_env("maze")
    env.reset(seed=1)
    raises(ValueError, env.step, {a: 7 for a in env.agents}, match="leader")
    raises(TypeError, env.step, {a: "up" for a in env.agents}, match="int")
    raises(ValueError, env.step, {"leader": 0}, match="follower")
    raises(ValueError, env.step, {"leader": 0, "follower": 0, "ghost": 0}, match="ghost")
    cont = parallel_env("simple-navigation", continuous=True)
    cont.reset(seed=0)
    raises(ValueError, cont.step, {a: [0.5, 0.5] for a in cont.agents}, match="5 values")
    raises(ValueError, cont.step, {a: [2.0, 0, 0, 0, 0] for a in cont.agents}, match="agent1")
    # an episode that ended needs a reset
    env.reset(seed=1)
    while env.agents:
        env.step({a: 0 for a in env.agents})
    raises(RuntimeError, env.step, {"leader": 0, "follower": 0}, match="reset")
    assert "kind = \"maze\"" in config_text("maze", followers=2)


def python_blocks(path):
    """The fenced ```python blocks of a Markdown file."""
    blocks, block = [], None
    for line in path.read_text().splitlines():
        if block is None and line.strip() == "```python":
            block = []
        elif block is not None and line.startswith("```"):
            blocks.append("\n".join(block))
            block = None
        elif block is not None:
            block.append(line)
    return blocks


def test_documented_examples():
    """The Python examples of README.md and docs/python.md run as they are."""
    root = Path(__file__).resolve().parents[2]
    ran = 0
    for doc in [root / "README.md", root / "docs" / "python.md"]:
        for code in python_blocks(doc):
            exec(compile(code, str(doc), "exec"), {})
            ran += 1
    assert ran >= 2, f"expected a Python example in README.md and in docs/python.md, found {ran}"


def main():
    tests = [
        test_parallel_api,
        test_seeding,
        test_episodes_of_a_maal_run,
        test_against_pettingzoo_simple_spread,
        test_replays_pettingzoo_traces,
        test_bad_input,
        test_documented_examples,
    ]
    for t in tests:
        t()
        print(f"ok {t.__name__}")
    print(f"{len(tests)} passed")


if __name__ == "__main__":
    sys.exit(main())
