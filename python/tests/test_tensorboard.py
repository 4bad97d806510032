"""The TensorBoard event files a run writes, read back with the tensorboard package (run by
tools/test_python.sh in .ci/run):

    python python/tests/test_tensorboard.py

For a maze run and a Simple Navigation run with greedy evaluation, every train/ scalar is the
mean of its window of metrics.csv and every eval/ scalar the mean of its eval.csv block, at
the step of the training episodes done (a last point for the episodes after the last full
window); resuming a finished run leaves one event file with the same points. Exits non-zero on the first failure.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

ROOT = Path(__file__).resolve().parents[2]
MAAL = Path(os.environ.get("MAAL_BIN", ROOT / "target" / "release" / "maal"))


def maal(*args):
    subprocess.run([str(MAAL), *args], check=True, stdout=subprocess.DEVNULL)


def scalars(run: Path):
    files = [p for p in (run / "tensorboard").iterdir() if ".tfevents." in p.name]
    assert len(files) == 1, f"{run}: expected one event file, found {files}"
    ea = EventAccumulator(str(run / "tensorboard"), size_guidance={"scalars": 0})
    ea.Reload()
    return {t: [(e.step, e.value) for e in ea.Scalars(t)] for t in ea.Tags()["scalars"]}


def rows(path: Path):
    with open(path) as f:
        return list(csv.DictReader(f))


def close(a, b):
    return abs(a - b) <= 1e-6 * max(1.0, abs(b))


def check(run: Path, every: int, eval_episodes: int, agents):
    got = scalars(run)
    m = rows(run / "metrics.csv")
    want = {
        "train/success": lambda r: float(r["success"]),
        "train/ptr": lambda r: float(r["ptr"]),
        "train/pcr": lambda r: float(r["final_prediction_correct"]),
        "train/steps": lambda r: float(r["steps"]),
    }
    for a in agents:
        want[f"train/return/{a}"] = lambda r, a=a: float(r[f"return_{a}"])
    for tag, f in want.items():
        # a point every `every` episodes, and one for the episodes after the last full window
        windows = [m[k : k + every] for k in range(0, len(m), every)]
        points = [(min(k * every + every, len(m)), sum(map(f, w)) / len(w)) for k, w in enumerate(windows)]
        assert [s for s, _ in got[tag]] == [s for s, _ in points], f"{run.name} {tag}: steps"
        for (s, v), (_, w) in zip(got[tag], points):
            assert close(v, w), f"{run.name} {tag} at {s}: {v} against the mean of metrics.csv {w}"
    e = rows(run / "eval.csv")
    blocks = [e[k : k + eval_episodes] for k in range(0, len(e), eval_episodes)]
    want_eval = [(int(b[0]["after_episodes"]), sum(float(r["success"]) for r in b) / len(b)) for b in blocks]
    assert [s for s, _ in got["eval/success"]] == [s for s, _ in want_eval], f"{run.name} eval steps"
    for (s, v), (_, w) in zip(got["eval/success"], want_eval):
        assert close(v, w), f"{run.name} eval/success at {s}: {v} against {w}"
    return got


def main():
    if not MAAL.exists():
        raise AssertionError(f"{MAAL} not found: build it first (cargo build --release) or set MAAL_BIN")
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        maze = d / "maze"
        maal("train", "--episodes", "3000", "--eval-every", "1000", "--eval-episodes", "10", "--out", str(maze), "--quiet")
        got = check(maze, 3, 10, ["leader", "follower"])
        assert "train/oracle_gap" in got and "train/score" in got
        print("ok maze: every train/ and eval/ point is its window's mean")
        cfg = d / "nav.toml"
        cfg.write_text('method = "td3-maal"\nbeta = 0.1\ntensorboard_every = 7\n[env]\nkind = "simple-navigation"\n')
        nav = d / "nav"
        maal("train", "--config", str(cfg), "--episodes", "40", "--eval-every", "20", "--eval-episodes", "6", "--out", str(nav), "--quiet")
        got = check(nav, 7, 6, ["agent1", "agent2", "agent3"])
        assert all(f"train/reached/agent{i}" in got for i in (1, 2, 3)), sorted(got)
        assert got["train/success"][-1][0] == 40, "the last 5 episodes (40 is no multiple of 7) make a last point"
        print("ok simple-navigation: the same, a last point for a partial window, and train/reached per agent")
        before = scalars(maze)
        maal("train", "--resume", str(maze), "--quiet")
        assert scalars(maze) == before, "a resume changed the points"
        print("ok a resumed run: one event file, the same points")
    print("3 passed")


if __name__ == "__main__":
    sys.exit(main())
