//! `maal particle replay` (the physics against PettingZoo traces), `maal control replay`
//! (CartPole and Pendulum against Gymnasium's) and `maal bench particle`
//! (joint env steps per second, against PettingZoo's `parallel_env` measured in the same
//! command when Python and PettingZoo are installed).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use rand::Rng as _;

use maal_env_server::domains::navigation::SimpleNavigation;
use maal_env_server::domains::particle::spread::SimpleSpread;
use maal_env_server::domains::particle::trace::{replay, Trace, OBS_TOLERANCE, STATE_TOLERANCE};
use maal_env_server::domains::particle::{discrete_control, World};
use maal_env_server::env::{Environment, Observations, Outcome};
use maal_shared::config::{EnvConfig, EnvKind};
use maal_shared::seeding::env_rng;
use maal_shared::wire::ActionData;

/// Replay every trace; the report, and an error if any exceeds the tolerances.
pub fn replay_traces(paths: &[PathBuf]) -> Result<String> {
    let mut out =
        format!("{:<50} {:>6} {:>10} {:>10} {:>10} {:>11}\n", "trace", "steps", "pos", "vel", "reward", "obs agent 0");
    let mut failed = Vec::new();
    for p in paths {
        let trace = Trace::from_file(p)?;
        let e = replay(&trace);
        let obs = e.obs.map_or("-".to_string(), |o| format!("{o:.3e}"));
        writeln!(
            out,
            "{:<50} {:>6} {:>10.3e} {:>10.3e} {:>10.3e} {:>11}",
            p.display(),
            e.steps,
            e.pos,
            e.vel,
            e.rew,
            obs
        )?;
        if !e.within_tolerance() {
            failed.push(p.display().to_string());
        }
    }
    writeln!(
        out,
        "largest absolute errors; tolerances {STATE_TOLERANCE:e} (state, reward), {OBS_TOLERANCE:e} (f32 observation)"
    )?;
    if !failed.is_empty() {
        print!("{out}");
        bail!("{} exceed the tolerances", failed.join(", "));
    }
    Ok(out)
}

/// Replay every Gymnasium control trace; the report, and an error unless every one is exact.
pub fn replay_control_traces(paths: &[PathBuf]) -> Result<String> {
    use maal_env_server::domains::control;
    let mut out = format!(
        "{:<50} {:>12} {:>6} {:>10} {:>10} {:>10} {:>6}\n",
        "trace", "env", "steps", "state", "reward", "obs", "flags"
    );
    let mut failed = Vec::new();
    for p in paths {
        let trace = control::Trace::from_file(p)?;
        let e = control::replay(&trace).map_err(|m| anyhow::anyhow!("{}: {m}", p.display()))?;
        writeln!(
            out,
            "{:<50} {:>12} {:>6} {:>10.3e} {:>10.3e} {:>10.3e} {:>6}",
            p.display(),
            trace.env,
            e.steps,
            e.state,
            e.reward,
            e.obs,
            e.flag_mismatches
        )?;
        if e != (control::ReplayErrors { steps: e.steps, ..Default::default() }) {
            failed.push(p.display().to_string());
        }
    }
    writeln!(out, "largest absolute differences from Gymnasium; every one must be 0 (bit for bit)")?;
    if !failed.is_empty() {
        print!("{out}");
        bail!("{} differ from Gymnasium", failed.join(", "));
    }
    Ok(out)
}

/// `simple_spread` (3 agents, 3 landmarks) with uniformly random discrete actions, episodes of
/// 25 steps, rewards and every agent's observation computed each step as PettingZoo does.
/// Returns (seconds, joint steps).
fn spread_random(steps: u64) -> (f64, u64) {
    let mut rng = env_rng(0);
    let mut env = SimpleSpread::random(3, &mut rng);
    let mut obs = vec![0f32; env.obs_len()];
    let mut rewards = [0.0; 3];
    let mut controls = [[0.0; 2]; 3];
    let mut sink = 0.0f64;
    let t0 = Instant::now();
    for t in 0..steps {
        if t % 25 == 0 {
            env = SimpleSpread::random(3, &mut rng);
        }
        for c in &mut controls {
            *c = discrete_control(rng.random_range(0..5)).expect("0..5");
        }
        env.world.step(&controls);
        env.rewards(&mut rewards);
        for (i, r) in rewards.iter().enumerate() {
            env.observation(i, &mut obs);
            sink += obs[0] as f64 + r;
        }
    }
    std::hint::black_box(sink);
    (t0.elapsed().as_secs_f64(), steps)
}

/// Simple Navigation (3 agents, 6 landmarks, 3 obstacles) with uniformly random discrete
/// actions through the `Environment` interface: placements, physics, rewards, observations.
fn navigation_random(steps: u64) -> (f64, u64) {
    let config = EnvConfig { kind: EnvKind::SimpleNavigation, ..Default::default() };
    let mut env = SimpleNavigation::new(&config);
    let mut rng = env_rng(2);
    let mut obs = Observations::for_spec(env.spec());
    let mut out = Outcome::default();
    let mut acts = [ActionData::NONE; 3];
    let t0 = Instant::now();
    let mut done = 0;
    while done < steps {
        env.reset(&mut rng, &mut obs);
        out.truncated = false;
        while !out.truncated && done < steps {
            for a in &mut acts {
                *a = ActionData::discrete(rng.random_range(0..5));
            }
            env.step(&acts, &mut obs, &mut out).expect("valid actions");
            done += 1;
        }
    }
    std::hint::black_box(&obs);
    (t0.elapsed().as_secs_f64(), steps)
}

/// The physics alone (no rewards, no observations), for reference.
fn physics_only(steps: u64) -> (f64, u64) {
    let mut rng = env_rng(1);
    let mut world: World = SimpleSpread::random(3, &mut rng).world;
    let mut controls = [[0.0; 2]; 3];
    let t0 = Instant::now();
    for t in 0..steps {
        if t % 25 == 0 {
            world = SimpleSpread::random(3, &mut rng).world;
        }
        for c in &mut controls {
            *c = discrete_control(rng.random_range(0..5)).expect("0..5");
        }
        world.step(&controls);
    }
    std::hint::black_box(&world);
    (t0.elapsed().as_secs_f64(), steps)
}

const PETTINGZOO_BENCH: &str = r#"
import os, sys, time
os.environ.setdefault("SDL_VIDEODRIVER", "dummy"); os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
import numpy as np
from pettingzoo.mpe import simple_spread_v3
steps = int(sys.argv[1])
env = simple_spread_v3.parallel_env(N=3, local_ratio=0.5, max_cycles=25, continuous_actions=False)
rng = np.random.default_rng(0)
env.reset(seed=0)
done = 0
t0 = time.perf_counter()
while done < steps:
    obs, rew, term, trunc, info = env.step({a: int(rng.integers(5)) for a in env.agents})
    done += 1
    if any(trunc.values()) or any(term.values()):
        env.reset()
print(time.perf_counter() - t0)
"#;

/// PettingZoo's `simple_spread_v3.parallel_env` with random actions: seconds for `steps`
/// joint steps, or why it could not run. `MAAL_PYTHON` names the interpreter (default python3).
fn pettingzoo(steps: u64) -> std::result::Result<f64, String> {
    let python = std::env::var("MAAL_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = std::process::Command::new(&python)
        .args(["-c", PETTINGZOO_BENCH, &steps.to_string()])
        .output()
        .map_err(|e| format!("{python} not found ({e})"))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or("failed").to_string();
        return Err(format!("{python}: {last}"));
    }
    String::from_utf8_lossy(&out.stdout).trim().parse::<f64>().map_err(|e| format!("{python}: bad output ({e})"))
}

/// `maal bench particle`.
/// `episodes` of 25 steps for the Rust lines, a hundredth of them (at least 40) for PettingZoo.
pub fn bench(episodes: u64) -> Result<String> {
    let steps = episodes * 25;
    let py_steps = (episodes / 100).max(40) * 25;
    let mut out =
        format!("maal bench particle --episodes {episodes}   (one core; {steps} joint steps, PettingZoo {py_steps})\n");
    writeln!(out, "{:<52} {:>10} {:>14} {:>12}", "configuration", "seconds", "joint steps/s", "vs PettingZoo")?;
    let pz = pettingzoo(py_steps);
    let pz_rate = pz.as_ref().ok().map(|s| py_steps as f64 / s);
    let mut row = |name: &str, (secs, n): (f64, u64)| -> Result<()> {
        let rate = n as f64 / secs;
        let ratio = pz_rate.map_or("skipped".to_string(), |p| format!("{:.0}x", rate / p));
        writeln!(out, "{name:<52} {secs:>10.3} {rate:>14.0} {ratio:>12}").context("format")
    };
    row("Simple Navigation 3 agents, random actions", navigation_random(steps))?;
    row("simple_spread N=3, random actions (rewards, 3 obs)", spread_random(steps))?;
    row("particle physics only, 3 agents 3 landmarks", physics_only(steps))?;
    match &pz {
        Ok(secs) => writeln!(
            out,
            "{:<52} {:>10.3} {:>14.0} {:>12}",
            "PettingZoo simple_spread_v3.parallel_env",
            secs,
            py_steps as f64 / secs,
            "1x"
        )?,
        Err(why) => writeln!(
            out,
            "{:<52} {:>10} {:>14} {:>12}   ({why})",
            "PettingZoo simple_spread_v3.parallel_env", "-", "-", "skipped"
        )?,
    }
    writeln!(
        out,
        "seconds: the step loop alone, one core (PettingZoo: its loop timed inside Python, the interpreter's start and imports excluded)"
    )?;
    writeln!(
        out,
        "reproduce: maal bench particle --episodes {episodes}   (MAAL_PYTHON=path/to/python with pettingzoo 1.24.3)"
    )?;
    Ok(out)
}
