"""The maal environments as PettingZoo ParallelEnvs.

    from maal_envs import parallel_env
    env = parallel_env("simple-navigation")          # or "maze", "simple-spread"
    obs, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)

The domains are the Rust code that ``maal train`` steps (built by pip from this repository's
``python/`` folder), so ``reset(seed=s)`` starts the episodes of a ``maal`` run with seed ``s``.
Keyword arguments are the keys of a run config's ``[env]`` table (``landmarks=4``,
``continuous=True``, ``max_steps=25``; docs/simple-navigation.md lists them); ``maze=`` (a
maze file) and ``followers=`` are the maze's. ``config=`` reads a whole run config instead
(for example a run directory's ``config.toml``). A key or value the project refuses raises
``ValueError`` with its message, naming the key.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ._maal import RawEnv

__all__ = ["parallel_env", "MaalParallelEnv", "RawEnv"]

# keys that live at a run config's top level rather than under [env]
_TOP_LEVEL = ("maze", "followers")


def _toml_value(key, v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"{key}: must be a finite number, got {v}")
        return repr(v)
    if isinstance(v, (str, Path)):
        return json.dumps(str(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(key, x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {_toml_value(key, x)}" for k, x in v.items()) + " }"
    raise TypeError(f"{key}: a bool, number, string, list or dict, got {type(v).__name__}")


def config_text(kind: str, **kwargs) -> str:
    """The run config (TOML) that ``parallel_env(kind, **kwargs)`` builds its domain from."""
    top = [f"{k} = {_toml_value(k, kwargs.pop(k))}" for k in _TOP_LEVEL if k in kwargs]
    env = [f"kind = {_toml_value('kind', kind)}"]
    env += [f"{k} = {_toml_value(k, v)}" for k, v in kwargs.items()]
    return "\n".join(top + ["[env]"] + env) + "\n"


def _space(s: dict):
    if "Discrete" in s:
        return spaces.Discrete(s["Discrete"]["n"])
    b = s["Box"]
    low = -np.inf if b["low"] is None else b["low"]
    high = np.inf if b["high"] is None else b["high"]
    return spaces.Box(low=np.float32(low), high=np.float32(high), shape=(b["shape"],), dtype=np.float32)


class MaalParallelEnv(ParallelEnv):
    """One of the project's domains behind PettingZoo's ParallelEnv API.

    Every agent acts at every step and the episode ends for all of them at once (the maze's
    team reaches an exit or runs out of time; the particle domains run ``max_steps``).
    ``infos[agent]`` holds ``success`` (the domain's success rule, after the last step) and,
    for the agent that is told one, ``goal`` (its private goal's index).
    """

    metadata = {"name": "maal_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, raw: RawEnv):
        self._raw = raw
        self.spec_dict = json.loads(raw.spec_json())
        self.possible_agents = [a["name"] for a in self.spec_dict["agents"]]
        self.agents = []
        self.goal_names = self.spec_dict["goal_names"]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._obs_spaces = {a["name"]: _space(a["observation"]) for a in self.spec_dict["agents"]}
        self._act_spaces = {a["name"]: _space(a["action"]) for a in self.spec_dict["agents"]}
        self.render_mode = None

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_spaces[agent]

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_spaces[agent]

    def _obs(self, rows):
        return {a: np.asarray(rows[i], dtype=np.float32) for i, a in enumerate(self.possible_agents)}

    def _infos(self, success):
        infos = {}
        for i, a in enumerate(self.possible_agents):
            info = {"success": success}
            g = self._raw.private_goal(i)
            if g is not None:
                info["goal"] = g
            infos[a] = info
        return infos

    def reset(self, seed=None, options=None):
        """Start an episode (seeded as a `maal` run of that seed). On simple-spread,
        ``options={"agent_positions": [[x, y], ...], "landmark_positions": [[x, y], ...]}``
        starts it from those placements, at rest, instead of drawing them (other options are
        ignored)."""
        # other options are ignored, as PettingZoo's parallel_api_test expects of an environment
        options = {k: v for k, v in (options or {}).items() if k in ("agent_positions", "landmark_positions")}
        if options:
            if len(options) != 2:
                raise ValueError("reset options: give both agent_positions and landmark_positions")
            agents = [[float(x) for x in p] for p in options["agent_positions"]]
            landmarks = [[float(x) for x in p] for p in options["landmark_positions"]]
            rows = self._raw.reset_at(agents, landmarks, seed)
        else:
            rows = self._raw.reset(seed)
        self.agents = self.possible_agents[:]
        return self._obs(rows), self._infos(False)

    def step(self, actions):
        if not self.agents:
            raise RuntimeError("step() with no live agents: call reset()")
        unknown = set(actions) - set(self.possible_agents)
        if unknown:
            raise ValueError(f"actions for unknown agents {sorted(unknown)}; the agents are {self.possible_agents}")
        joint = []
        for a in self.possible_agents:
            space = self._act_spaces[a]
            if a not in actions:
                raise ValueError(f"no action for agent {a!r}: every live agent acts at every step")
            v = actions[a]
            if isinstance(space, spaces.Discrete):
                if isinstance(v, np.ndarray) and v.shape == ():
                    v = v.item()
                if isinstance(v, np.integer):
                    v = int(v)
                joint.append(v)
            else:
                joint.append([float(x) for x in np.asarray(v, dtype=np.float64).reshape(-1)])
        rows, rewards, terminated, truncated, success = self._raw.step(joint)
        obs = self._obs(rows)
        rew = {a: float(rewards[i]) for i, a in enumerate(self.possible_agents)}
        term = {a: bool(terminated[i]) for i, a in enumerate(self.possible_agents)}
        trunc = {a: bool(truncated) for a in self.possible_agents}
        infos = self._infos(bool(success))
        if all(term.values()) or truncated:
            self.agents = []
        return obs, rew, term, trunc, infos

    def state(self):
        return np.asarray(self._raw.state(), dtype=np.float32)

    def render(self):
        return None

    def close(self):
        pass


def parallel_env(kind: str = "simple-navigation", config=None, **kwargs) -> MaalParallelEnv:
    """A domain of the project as a PettingZoo ParallelEnv: ``kind`` with ``[env]`` keys as
    keyword arguments, or ``config=`` a run config file (TOML) for everything at once."""
    if config is not None:
        if kwargs:
            raise ValueError("give either config= or keyword arguments, not both")
        text = Path(config).read_text()
        return MaalParallelEnv(RawEnv(text, str(config)))
    text = config_text(kind, **kwargs)
    return MaalParallelEnv(RawEnv(text, f"parallel_env({kind!r})"))
