#!/usr/bin/env python3
"""Regenerate the MPE particle-physics reference traces in tests/fixtures/particle/.

Each trace is produced by the real PettingZoo ``simple_spread_v3`` environment
(pinned in tools/requirements-fixtures.txt): the script resets the env, overwrites
the world state (agent/landmark positions, optional colliding "obstacle"
landmarks), steps it with seeded actions and records, after every step, all
agents' float64 positions and velocities, the per-agent rewards returned by
``step`` and agent_0's float32 observation.

The Rust reimplementation replays the recorded actions from the recorded initial
state and compares. See docs/mpe-physics.md for the model being reproduced.

As a self-check, every trace is also replayed by an independent pure-Python
(float64, ``math`` module) implementation of docs/mpe-physics.md, and the script
asserts bit-for-bit agreement, so the document and the fixtures can't drift
apart. It also asserts that the contact traces really contain contact.

Only needed to regenerate fixtures; never used by the build or the tests.

    pip install -r tools/requirements-fixtures.txt
    python tools/make_particle_traces.py [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import warnings

# pygame.init() (called by PettingZoo's SimpleEnv) needs no display or sound here.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import numpy as np  # noqa: E402
import pettingzoo  # noqa: E402
from pettingzoo.mpe import simple_spread_v3  # noqa: E402

SCRIPT_NAME = "tools/make_particle_traces.py"
REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_OUT = os.path.join(REPO_ROOT, "tests", "fixtures", "particle")

AGENT_SIZE = 0.15
LANDMARK_SIZE = 0.05
OBSTACLE_SIZE = 0.2
LOCAL_RATIO = 0.5


# ----------------------------------------------------------------------------
# Action helpers
# ----------------------------------------------------------------------------

def toward(dx: float, dy: float) -> int:
    """Discrete action moving along the dominant axis of (dx, dy).

    0 none, 1 -x, 2 +x, 3 -y, 4 +y.
    """
    if abs(dx) >= abs(dy):
        return 2 if dx > 0 else 1
    return 4 if dy > 0 else 3


def _f32_diff_exact(a: np.ndarray) -> bool:
    """True if a[2]-a[1] and a[4]-a[3] come out the same in float32 and float64.

    PettingZoo computes ``action[2] - action[1]`` on the float32 action array
    (float32 arithmetic); a float64 reimplementation computes it in float64.
    Only such actions are used, so both readings of the trace agree exactly.
    """
    for hi, lo in ((2, 1), (4, 3)):
        d32 = float(np.float32(a[hi]) - np.float32(a[lo]))
        d64 = float(a[hi]) - float(a[lo])
        if d32 != d64:
            return False
    return True


def continuous_action(rng: np.random.Generator, ux: float = 0.0, uy: float = 0.0,
                      noise: float = 1.0) -> np.ndarray:
    """A float32 5-vector in [0,1] with roughly u = (a2-a1, a4-a3) = (ux, uy) + noise.

    With ux = uy = 0 and noise = 1 this is 5 independent U[0,1) floats.
    a[0] is PettingZoo's "no-op" slot and is ignored by the physics.
    """
    for _ in range(10000):
        a = rng.uniform(0.0, noise, 5)
        a[0] = rng.uniform(0.0, 1.0)
        for hi, lo, u in ((2, 1, ux), (4, 3, uy)):
            if u >= 0:
                a[hi] += u
            else:
                a[lo] -= u
        a = np.clip(a, 0.0, 1.0).astype(np.float32)
        if _f32_diff_exact(a):
            return a
    raise RuntimeError("could not sample an exactly representable continuous action")


# ----------------------------------------------------------------------------
# Running PettingZoo
# ----------------------------------------------------------------------------

def run_pettingzoo(spec: dict) -> dict:
    """Run one trace spec through PettingZoo and return the trace dict."""
    n = spec["n"]
    steps = spec["steps"]
    continuous = spec["continuous"]
    seed = spec["seed"]
    rng = np.random.default_rng(seed)

    env = simple_spread_v3.parallel_env(
        N=n, local_ratio=LOCAL_RATIO, max_cycles=steps + 1,
        continuous_actions=continuous)
    env.reset(seed=seed)
    world = env.unwrapped.world
    assert len(world.agents) == n and len(world.landmarks) == n

    # Initial state: given explicitly, or (None) kept from reset(seed=...).
    agents0 = spec.get("agents0")
    landmarks = spec.get("landmarks")
    if agents0 is None:
        agents0 = [[float(v) for v in a.state.p_pos] for a in world.agents]
    if landmarks is None:
        landmarks = [[float(v) for v in lm.state.p_pos] for lm in world.landmarks]
    landmark_sizes = spec.get("landmark_sizes") or [LANDMARK_SIZE] * n
    landmark_collide = spec.get("landmark_collide") or [False] * n

    for agent, p in zip(world.agents, agents0):
        assert agent.size == AGENT_SIZE and agent.collide and agent.movable
        agent.state.p_pos = np.array(p, dtype=np.float64)
        agent.state.p_vel = np.zeros(2, dtype=np.float64)
    for lm, p, size, collide in zip(world.landmarks, landmarks, landmark_sizes,
                                    landmark_collide):
        assert not lm.movable
        lm.state.p_pos = np.array(p, dtype=np.float64)
        lm.state.p_vel = np.zeros(2, dtype=np.float64)
        lm.size = float(size)
        lm.collide = bool(collide)

    trace = {
        "source": (f"pettingzoo {pettingzoo.__version__} simple_spread_v3 "
                   f"(N={n}, local_ratio={LOCAL_RATIO}, continuous_actions={continuous}) "
                   f"via {SCRIPT_NAME}; trace {spec['name']}; seed {seed}"),
        "continuous": continuous,
        "agents0": agents0,
        "landmarks": landmarks,
        "agent_size": AGENT_SIZE,
        "landmark_size": LANDMARK_SIZE,
    }
    if spec.get("landmark_sizes") is not None:
        trace["landmark_sizes"] = [float(s) for s in landmark_sizes]
    if spec.get("landmark_collide") is not None:
        trace["landmark_collide"] = [bool(c) for c in landmark_collide]

    policy = spec["policy"]
    names = [a.name for a in world.agents]
    out_steps = []
    for t in range(steps):
        acts = policy(t, world, rng)  # list, one per agent
        if continuous:
            env_acts = {nm: np.asarray(a, dtype=np.float32) for nm, a in zip(names, acts)}
            # in-space float32 actions: PettingZoo's ClipOutOfBoundsWrapper leaves
            # them untouched (no clipping, no float64 path)
            json_acts = {nm: [float(v) for v in a] for nm, a in env_acts.items()}
        else:
            env_acts = {nm: int(a) for nm, a in zip(names, acts)}
            json_acts = dict(env_acts)
        for nm, a in env_acts.items():
            assert env.action_space(nm).contains(a), (nm, a)
        obs, rew, term, trunc, _ = env.step(env_acts)
        assert not any(term.values()) and not any(trunc.values())
        assert obs["agent_0"].dtype == np.float32
        out_steps.append({
            "acts": json_acts,
            "pos": [[float(v) for v in a.state.p_pos] for a in world.agents],
            "vel": [[float(v) for v in a.state.p_vel] for a in world.agents],
            "rew": {nm: float(rew[nm]) for nm in names},
            "obs_agent_0": [float(v) for v in obs["agent_0"]],
        })
    env.close()
    trace["steps"] = out_steps
    return trace


# ----------------------------------------------------------------------------
# Independent replay (pure Python floats) following docs/mpe-physics.md
# ----------------------------------------------------------------------------

DT = 0.1
DAMPING = 0.25
CONTACT_FORCE = 1e2
CONTACT_MARGIN = 1e-3
SENSITIVITY = 5.0
MASS = 1.0
LOGE2 = 0.693147180559945309417232121458176568  # numpy's NPY_LOGE2


def logaddexp0(z: float) -> float:
    """numpy.logaddexp(0.0, z), written out as numpy's npy_logaddexp does it."""
    x, y = 0.0, z
    if x == y:
        return x + LOGE2
    tmp = x - y
    if tmp > 0:
        return x + math.log1p(math.exp(-tmp))
    if tmp <= 0:
        return y + math.log1p(math.exp(tmp))
    return tmp  # NaN


def _dist(p: list, q: list) -> float:
    """sqrt(dx*dx + dy*dy) with delta = p - q, as np.sqrt(np.sum(np.square(p - q)))."""
    dx = p[0] - q[0]
    dy = p[1] - q[1]
    return math.sqrt(dx * dx + dy * dy)


def replay(trace: dict) -> list[dict]:
    n = len(trace["agents0"])
    m = len(trace["landmarks"])
    cont = trace.get("continuous", False)
    asz = trace.get("agent_size", AGENT_SIZE)
    lsz = trace.get("landmark_sizes") or [trace.get("landmark_size", LANDMARK_SIZE)] * m
    lcol = trace.get("landmark_collide") or [False] * m
    pos = [list(p) for p in trace["agents0"]] + [list(p) for p in trace["landmarks"]]
    vel = [[0.0, 0.0] for _ in range(n)]
    size = [asz] * n + list(lsz)
    collide = [True] * n + list(lcol)
    movable = [True] * n + [False] * m
    out = []
    for st in trace["steps"]:
        # 1. action forces (agents only)
        force: list = []
        for i in range(n):
            a = st["acts"][f"agent_{i}"]
            u = [0.0, 0.0]
            if cont:
                u[0] += a[2] - a[1]
                u[1] += a[4] - a[3]
            else:
                if a == 1:
                    u[0] = -1.0
                if a == 2:
                    u[0] = +1.0
                if a == 3:
                    u[1] = -1.0
                if a == 4:
                    u[1] = +1.0
            force.append([u[0] * SENSITIVITY, u[1] * SENSITIVITY])
        force += [None] * m
        # 2. pairwise contact forces, a < b over agents + landmarks
        for a in range(n + m):
            for b in range(a + 1, n + m):
                if not (collide[a] and collide[b]):
                    continue
                dx = pos[a][0] - pos[b][0]
                dy = pos[a][1] - pos[b][1]
                dist = math.sqrt(dx * dx + dy * dy)
                dmin = size[a] + size[b]
                pen = logaddexp0(-(dist - dmin) / CONTACT_MARGIN) * CONTACT_MARGIN
                fx = CONTACT_FORCE * dx / dist * pen
                fy = CONTACT_FORCE * dy / dist * pen
                if movable[a]:
                    force[a] = [fx + force[a][0], fy + force[a][1]]
                if movable[b]:
                    force[b] = [-fx + force[b][0], -fy + force[b][1]]
        # 3. integrate (position first, then damped velocity + force)
        for i in range(n):
            for k in range(2):
                pos[i][k] += vel[i][k] * DT
                vel[i][k] = vel[i][k] * (1 - DAMPING)
                vel[i][k] += (force[i][k] / MASS) * DT
        # 4. rewards
        glob = 0
        for l in range(m):
            lp = pos[n + l]
            glob -= min(_dist(pos[i], lp)
                        for i in range(n))
        rew = {}
        for i in range(n):
            local = 0
            for j in range(n):
                if j == i:
                    continue
                if _dist(pos[j], pos[i]) < asz + asz:
                    local -= 1.0
            rew[f"agent_{i}"] = float(glob) * (1 - LOCAL_RATIO) + float(local) * LOCAL_RATIO
        # 5. agent_0's observation
        o = [vel[0][0], vel[0][1], pos[0][0], pos[0][1]]
        for l in range(m):
            o += [pos[n + l][0] - pos[0][0], pos[n + l][1] - pos[0][1]]
        for j in range(1, n):
            o += [pos[j][0] - pos[0][0], pos[j][1] - pos[0][1]]
        o += [0.0, 0.0] * (n - 1)  # silent agents' comm state
        out.append({
            "pos": [list(p) for p in pos[:n]],
            "vel": [list(v) for v in vel],
            "rew": rew,
            "obs_agent_0": [float(np.float32(v)) for v in o],
        })
    return out


def check_replay(trace: dict) -> None:
    mine = replay(trace)
    for t, (a, b) in enumerate(zip(trace["steps"], mine)):
        for key in ("pos", "vel", "rew", "obs_agent_0"):
            assert a[key] == b[key], (
                f"replay mismatch at step {t} key {key}:\n pz={a[key]}\n me={b[key]}")


# ----------------------------------------------------------------------------
# Contact statistics
# ----------------------------------------------------------------------------

def contact_stats(trace: dict) -> dict:
    """Count post-step states with overlapping colliding pairs (dist < r1 + r2)."""
    n = len(trace["agents0"])
    m = len(trace["landmarks"])
    asz = trace.get("agent_size", AGENT_SIZE)
    lsz = trace.get("landmark_sizes") or [trace.get("landmark_size", LANDMARK_SIZE)] * m
    lcol = trace.get("landmark_collide") or [False] * m
    stats = {"agent_agent_steps": 0, "agent_obstacle_steps": 0,
             "agent_in_noncolliding_landmark_steps": 0}
    for st in trace["steps"]:
        p = st["pos"]
        aa = any(math.dist(p[i], p[j]) < 2 * asz
                 for i in range(n) for j in range(i + 1, n))
        ao = any(lcol[l] and math.dist(p[i], trace["landmarks"][l]) < asz + lsz[l]
                 for i in range(n) for l in range(m))
        an = any((not lcol[l]) and math.dist(p[i], trace["landmarks"][l]) < asz + lsz[l]
                 for i in range(n) for l in range(m))
        stats["agent_agent_steps"] += aa
        stats["agent_obstacle_steps"] += ao
        stats["agent_in_noncolliding_landmark_steps"] += an
    return stats


# ----------------------------------------------------------------------------
# Trace definitions
# ----------------------------------------------------------------------------

def sticky_random_discrete(n: int, max_hold: int = 4):
    """Each agent holds a uniformly random action for 1..max_hold steps."""
    state = {"act": [0] * n, "left": [0] * n}

    def policy(t, world, rng):
        for i in range(n):
            if state["left"][i] == 0:
                state["act"][i] = int(rng.integers(0, 5))
                state["left"][i] = int(rng.integers(1, max_hold + 1))
            state["left"][i] -= 1
        return list(state["act"])
    return policy


def crowd_policy(t, world, rng):
    """Mostly drive each agent toward the centroid of the other agents."""
    acts = []
    ps = [a.state.p_pos for a in world.agents]
    for i, p in enumerate(ps):
        others = [q for j, q in enumerate(ps) if j != i]
        c = np.mean(others, axis=0)
        if rng.uniform() < 0.75:
            acts.append(toward(c[0] - p[0], c[1] - p[1]))
        else:
            acts.append(int(rng.integers(0, 5)))
    return acts


def obstacles_discrete_policy(t, world, rng):
    ag = [a.state.p_pos for a in world.agents]
    lm = [l.state.p_pos for l in world.landmarks]
    gap = (lm[0] + lm[1]) / 2  # middle of the 0.2-wide gap between the obstacles
    # agent_0: pressed into obstacle 0
    # agent_1: driven into the gap between the two obstacles (squeezed by both)
    # agent_2: pressed onto obstacle 1, later sent to the non-colliding
    #          landmark 2, which it passes through without any force
    targets = [lm[0], gap, lm[1] if t < 35 else lm[2]]
    acts = []
    for i, tgt in enumerate(targets):
        a = toward(tgt[0] - ag[i][0], tgt[1] - ag[i][1])
        acts.append(a if rng.uniform() < 0.85 else int(rng.integers(0, 5)))
    return acts


def random_continuous_policy(t, world, rng):
    return [continuous_action(rng) for _ in world.agents]


def obstacles_continuous_policy(t, world, rng):
    ag = [a.state.p_pos for a in world.agents]
    lm = [l.state.p_pos for l in world.landmarks]
    acts = []
    targets = [lm[0], lm[1], lm[0] if t < 25 else lm[2]]
    for i, tgt in enumerate(targets):
        d = tgt - ag[i]
        d = d / max(np.linalg.norm(d), 1e-9)
        mag = rng.uniform(0.4, 0.8)
        acts.append(continuous_action(rng, d[0] * mag, d[1] * mag, noise=0.2))
    return acts


def specs() -> list[dict]:
    rng = np.random.default_rng(20240603)
    out = []
    out.append(dict(
        name="random_discrete", seed=5, n=3, steps=50, continuous=False,
        agents0=None, landmarks=None,  # kept from reset(seed=5): U[-1,1]^2
        policy=sticky_random_discrete(3),
        require=None))
    out.append(dict(
        name="crowded_discrete", seed=22, n=4, steps=40, continuous=False,
        # agents 0 and 1 deeply overlapping (centres 0.08 apart), agents 2 and 3
        # just touching them: contact forces act from the first step
        agents0=[[0.1, -0.05], [0.18, -0.05], [0.14, 0.22], [0.14, -0.32]],
        landmarks=[[float(v) for v in rng.uniform(-1, 1, 2)] for _ in range(4)],
        policy=crowd_policy,
        require={"agent_agent_steps": 15}))
    out.append(dict(
        name="obstacles_discrete", seed=33, n=3, steps=60, continuous=False,
        agents0=[[-0.345, 0.03], [0.3, -0.5], [0.62, 0.36]],
        landmarks=[[0.0, 0.0], [0.6, 0.0], [-0.5, 0.6]],
        landmark_sizes=[OBSTACLE_SIZE, OBSTACLE_SIZE, LANDMARK_SIZE],
        landmark_collide=[True, True, False],
        policy=obstacles_discrete_policy,
        require={"agent_obstacle_steps": 30, "agent_in_noncolliding_landmark_steps": 1}))
    out.append(dict(
        name="random_continuous", seed=44, n=3, steps=50, continuous=True,
        # a triangle of side ~0.28 (< 0.3): all three pairs slightly overlap
        agents0=[[-0.2, 0.3], [0.08, 0.31], [-0.06, 0.54]],
        landmarks=[[float(v) for v in rng.uniform(-1, 1, 2)] for _ in range(3)],
        policy=random_continuous_policy,
        require={"agent_agent_steps": 2}))
    out.append(dict(
        name="obstacles_continuous", seed=55, n=3, steps=60, continuous=True,
        agents0=[[0.2, -0.46], [-0.1, 0.45], [0.56, -0.1]],
        landmarks=[[0.2, -0.1], [-0.4, 0.4], [0.7, 0.7]],
        landmark_sizes=[OBSTACLE_SIZE, 0.3, LANDMARK_SIZE],
        landmark_collide=[True, True, False],
        policy=obstacles_continuous_policy,
        require={"agent_obstacle_steps": 20, "agent_in_noncolliding_landmark_steps": 1}))
    return out


# ----------------------------------------------------------------------------
# Output
# ----------------------------------------------------------------------------

def dumps_trace(trace: dict) -> str:
    """JSON with one header key per line and one step per line (floats as repr)."""
    lines = ["{"]
    for k, v in trace.items():
        if k != "steps":
            lines.append(f"  {json.dumps(k)}: {json.dumps(v, allow_nan=False)},")
    lines.append('  "steps": [')
    lines.append(",\n".join("    " + json.dumps(s, allow_nan=False) for s in trace["steps"]))
    lines.append("  ]")
    lines.append("}")
    text = "\n".join(lines) + "\n"
    assert json.loads(text) == trace
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=DEFAULT_OUT, help="output directory")
    args = ap.parse_args()
    assert pettingzoo.__version__ == "1.24.3", pettingzoo.__version__
    os.makedirs(args.out, exist_ok=True)
    warnings.simplefilter("error")  # no numpy/gymnasium warning may pass unnoticed
    for spec in specs():
        trace = run_pettingzoo(spec)
        check_replay(trace)
        stats = contact_stats(trace)
        for key, minimum in (spec["require"] or {}).items():
            assert stats[key] >= minimum, (spec["name"], key, stats[key], minimum)
        text = dumps_trace(trace)
        assert len(text) < 200_000, (spec["name"], len(text))
        path = os.path.join(args.out, spec["name"] + ".json")
        with open(path, "w") as f:
            f.write(text)
        print(f"{spec['name']}: {len(trace['steps'])} steps, {len(text)} bytes, "
              f"contact {stats} -> {os.path.relpath(path, REPO_ROOT)}")


if __name__ == "__main__":
    main()
