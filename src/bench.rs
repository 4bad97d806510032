//! `maal bench`: in-process training throughput, against baselines run in the same command.
//!
//! Baselines: the bare environment stepped with uniformly random actions (no learning), and
//! `ql` (plan recognition, no legibility reward); then `ql-maal` in every `P^i` mode. Each line
//! prints episodes/s, env steps/s, and its ratio to the `ql` line; the last line compares with
//! the paper's reported 1.3 h for 250k episodes of QL+MAAL.

use std::time::Instant;

use anyhow::Result;
use rand::Rng as _;

use maal_env_server::env::{Environment, Observations, Outcome};
use maal_env_server::lfm::LeadFollowMaze;
use maal_env_server::maze::Maze;
use maal_env_server::session::SessionOptions;
use maal_shared::config::{Method, PiMode, TrainConfig};
use maal_shared::seeding::env_rng;
use maal_shared::wire::ActionData;

use crate::runner::train_in_process;

const PAPER_SECONDS_FOR_250K: f64 = 1.3 * 3600.0;

fn random_env(episodes: u64) -> (f64, u64) {
    let mut env = LeadFollowMaze::new(Maze::default_maze(), Default::default());
    let mut rng = env_rng(0);
    let mut obs = Observations::for_spec(env.spec());
    let mut out = Outcome::default();
    let mut steps = 0;
    let t0 = Instant::now();
    for _ in 0..episodes {
        env.reset(&mut rng, &mut obs);
        out = Outcome::default();
        while !out.done(2) {
            let acts = [ActionData::discrete(rng.random_range(0..5)), ActionData::discrete(rng.random_range(0..5))];
            env.step(&acts, &mut obs, &mut out).expect("valid actions");
            steps += 1;
        }
    }
    std::hint::black_box(out);
    (t0.elapsed().as_secs_f64(), steps)
}

/// Run the benchmark and return its report.
pub fn run(episodes: u64) -> Result<String> {
    let mut out = format!("maal bench --episodes {episodes}   (in-process, one core, default maze)\n");
    out.push_str(&format!(
        "{:<34} {:>10} {:>12} {:>14} {:>9}\n",
        "configuration", "seconds", "episodes/s", "env steps/s", "vs ql"
    ));
    let (secs, steps) = random_env(episodes);
    let mut rows =
        vec![("environment only, random actions".to_string(), secs, episodes as f64 / secs, steps as f64 / secs)];
    let tmp = tempfile_dir()?;
    let mut configs = vec![(Method::Ql, 0.0, PiMode::ObserverModel)];
    for pi in PiMode::ALL {
        configs.push((Method::QlMaal, 0.01, pi));
    }
    let mut maal_seconds = None;
    for (method, beta, pi) in configs {
        let c = TrainConfig { beta, pi, episodes, checkpoint_every: episodes, ..TrainConfig::for_method(method) };
        let dir = tmp.join(format!("{}-{}", method.name(), pi.name()));
        let t0 = Instant::now();
        let s = train_in_process(&c, &dir, &SessionOptions { quiet: true, ..Default::default() })?;
        let secs = t0.elapsed().as_secs_f64();
        if method == Method::QlMaal && pi == PiMode::ObserverModel {
            maal_seconds = Some(secs);
        }
        rows.push((
            format!("{} beta {beta} {}", method.name(), pi.name()),
            secs,
            episodes as f64 / secs,
            s.env_steps_per_s,
        ));
    }
    let ql = rows[1].1;
    for (name, secs, eps, sps) in &rows {
        out.push_str(&format!("{name:<34} {secs:>10.3} {eps:>12.0} {sps:>14.0} {:>8.2}x\n", secs / ql));
    }
    if let Some(m) = maal_seconds {
        let per_250k = m * 250_000.0 / episodes as f64;
        out.push_str(&format!(
            "ql-maal (observer-model): {per_250k:.2} s per 250k episodes (target < 5 s); the paper reports {PAPER_SECONDS_FOR_250K:.0} s: {:.0}x faster\n",
            PAPER_SECONDS_FOR_250K / per_250k
        ));
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(out)
}

fn tempfile_dir() -> Result<std::path::PathBuf> {
    let d = std::env::temp_dir().join(format!("maal-bench-{}", std::process::id()));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}

/// `maal bench ipc`: the multi-process runtime against the in-process run of the same training.
pub fn run_ipc(episodes: u64) -> Result<String> {
    use crate::launch::{fresh_run_id, launch, sibling_bin_dir, LaunchPlan};
    use maal_shared::transport::WaitStrategy;

    let mut out = format!(
        "maal bench ipc --episodes {episodes}   (ql-maal beta 0.01, default maze; env-server + k agent processes on this machine)\n"
    );
    out.push_str(&format!(
        "{:<4} {:<17} {:<6} {:>10} {:>10} {:>12} {:>10} {:>14}\n",
        "k", "P^i", "wait", "median us", "p99 us", "env steps/s", "seconds", "vs in-process"
    ));
    let tmp = tempfile_dir()?;
    let mut per_250k = Vec::new();
    let cases: Vec<(usize, PiMode, WaitStrategy)> = [1, 2, 4]
        .into_iter()
        .flat_map(|k| [WaitStrategy::Yield, WaitStrategy::Event].map(move |w| (k, PiMode::ObserverModel, w)))
        .chain([(1, PiMode::Centralized, WaitStrategy::Yield)])
        .collect();
    for (k, pi, wait) in cases {
        let config = TrainConfig { pi, episodes, followers: Some(k), checkpoint_every: episodes, ..Default::default() };
        let t0 = Instant::now();
        let inproc = train_in_process(
            &config,
            &tmp.join(format!("ip-{k}-{}", pi.name())),
            &SessionOptions { quiet: true, ..Default::default() },
        );
        let in_secs = t0.elapsed().as_secs_f64();
        let plan = LaunchPlan {
            config,
            out: tmp.join(format!("mp-{k}-{}-{}", pi.name(), wait.name())),
            resume: false,
            run_id: fresh_run_id(),
            wait,
            quiet: true,
            bin_dir: sibling_bin_dir()?,
            measure_exchange: true,
        };
        let t0 = Instant::now();
        match (inproc, launch(&plan)) {
            (Ok(_), Ok(s)) => {
                let secs = t0.elapsed().as_secs_f64();
                let l = s.exchange_us.unwrap_or(maal_env_server::session::LatencySummary {
                    median: 0.0,
                    p99: 0.0,
                    samples: 0,
                });
                out.push_str(&format!(
                    "{k:<4} {:<17} {:<6} {:>10.1} {:>10.1} {:>12.0} {:>10.2} {:>13.1}x\n",
                    pi.name(),
                    wait.name(),
                    l.median,
                    l.p99,
                    s.env_steps_per_s,
                    secs,
                    secs / in_secs
                ));
                if k == 1 && wait == WaitStrategy::Yield {
                    per_250k.push((pi, secs * 250_000.0 / episodes as f64));
                }
            }
            (a, b) => {
                let why = a.err().or(b.err()).map(|e| format!("{e:#}")).unwrap_or_default();
                out.push_str(&format!("{k:<4} {:<17} {:<6} failed: {why}\n", pi.name(), wait.name()));
            }
        }
    }
    for (pi, s) in per_250k {
        out.push_str(&format!("k 1, yield, {}: {s:.0} s per 250k episodes (extrapolated; target < 60 s decentralized, < 90 s centralized)\n", pi.name()));
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(out)
}
