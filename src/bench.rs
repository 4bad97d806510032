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
    out.push_str(
        "seconds: each run end to end in this process (building the agents, every episode, metrics.csv and one checkpoint); the environment row: its step loop alone\n",
    );
    if let Some(m) = maal_seconds {
        let per_250k = m * 250_000.0 / episodes as f64;
        out.push_str(&format!(
            "ql-maal (observer-model): {per_250k:.2} s per 250k episodes (target <= 2 s); the paper reports {PAPER_SECONDS_FOR_250K:.0} s: {:.0}x faster\n",
            PAPER_SECONDS_FOR_250K / per_250k
        ));
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(out)
}

pub(crate) fn tempfile_dir() -> Result<std::path::PathBuf> {
    let d = std::env::temp_dir().join(format!("maal-bench-{}", std::process::id()));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}

/// The floor under the default launch's wall time on this machine: its env steps, each at the
/// bare lockstep's median step of the same shape (the `maze 1 observer-model yield` rows' raw
/// medians, measured in the same command), and the launch's wall time over it.
fn launch_floor_line(steps: f64, secs: f64, raw_us: &[f64]) -> String {
    if raw_us.is_empty() || steps <= 0.0 {
        return format!("default launch: {steps:.0} env steps; no raw median of its shape to compare with\n");
    }
    let step_us = median(raw_us);
    let floor = steps * step_us * 1e-6;
    format!(
        "default launch: {steps:.0} env steps; at the raw lockstep's median step of its shape ({step_us:.1} us, maze 1 observer-model yield above) they take {floor:.1} s: the launch is {:.2}x that floor\n",
        secs / floor
    )
}

/// `maal bench ipc`: per row, a raw iceoryx2 lockstep of the same shape (processes, services,
/// payload lengths, wait strategy; no MAAL work; [`crate::bench_raw`]), then the multi-process
/// runtime on the same training, then the in-process run. The figure that counts is the ratio
/// of the runtime's median step to the raw one's, measured back to back in the same command
/// (absolute times on these machines move by 2x from run to run).
pub fn run_ipc(episodes: u64, rows: Option<&str>, repeat: usize, raw_work_ns: u64) -> Result<String> {
    use crate::bench_raw::{run_env, RawCase};
    use crate::launch::{fresh_run_id, launch, sibling_bin_dir, LaunchPlan};
    use maal_shared::config::EnvKind;
    use maal_shared::transport::WaitStrategy;
    use maal_shared::wire::WireLayout;

    // the README check's smoke form: every row capped, so the whole table takes seconds
    let smoke = maal_shared::config::smoke_cap();
    let episodes = smoke.map_or(episodes, |k| episodes.min(k));
    // yield rows: about as many steps as the maal run of 3000 episodes (a short raw run can sit
    // in one scheduling pattern of its six processes); event rows take 50-100x longer a step
    let raw_steps = |wait: WaitStrategy| match (smoke, wait) {
        (Some(_), _) => 2_000,
        (None, WaitStrategy::Yield) => 80_000,
        (None, _) => 20_000,
    };
    let mut out = format!(
        "maal bench ipc --episodes {episodes}   (ql-maal beta 0.01 on the default maze, scripted on Simple Navigation; env-server + one process per agent on this machine)\n"
    );
    out.push_str(&format!(
        "{:<6} {:<3} {:<15} {:<6} {:>10} {:>9} {:>10} {:>9} {:>7} {:>7} {:>12} {:>9} {:>8}\n",
        "domain",
        "k",
        "P^i",
        "wait",
        "raw med",
        "raw p99",
        "maal med",
        "maal p99",
        "med x",
        "p99 x",
        "env steps/s",
        "seconds",
        "vs in-p"
    ));
    let tmp = tempfile_dir()?;
    let mut cases: Vec<(EnvKind, usize, PiMode, WaitStrategy)> = Vec::new();
    for k in [1, 4] {
        for pi in [PiMode::ObserverModel, PiMode::Centralized] {
            for w in [WaitStrategy::Yield, WaitStrategy::Event] {
                cases.push((EnvKind::Maze, k, pi, w));
            }
        }
    }
    for w in [WaitStrategy::Yield, WaitStrategy::Event] {
        cases.push((EnvKind::SimpleNavigation, 2, PiMode::ObserverModel, w));
    }
    let row_name = |(domain, k, pi, wait): &(EnvKind, usize, PiMode, WaitStrategy)| {
        let d = if *domain == EnvKind::Maze { "maze" } else { "nav" };
        format!("{d} {k} {} {}", pi.name(), wait.name())
    };
    if let Some(pattern) = rows {
        let all: Vec<String> = cases.iter().map(row_name).collect();
        cases.retain(|c| row_name(c).contains(pattern));
        if cases.is_empty() {
            anyhow::bail!("--rows {pattern:?} matches no row; the rows are: {}", all.join(", "));
        }
    }
    let repeat = repeat.max(1);
    // the raw medians of the default launch's shape (maze, k 1, observer-model, yield): the
    // floor that the launch's step count puts under its wall time on this machine
    let mut launch_shape_raw_us = Vec::new();
    for (domain, k, pi, wait) in cases {
        let config = match domain {
            EnvKind::Maze => {
                TrainConfig { pi, episodes, followers: Some(k), checkpoint_every: episodes, ..Default::default() }
            }
            _ => {
                let mut c = TrainConfig { episodes: episodes / 10, checkpoint_every: episodes, ..Default::default() };
                c.env.kind = domain;
                c.apply_method(Method::Scripted);
                c.beta = 0.01;
                c.pi = pi;
                c.fit_action_space();
                c
            }
        };
        let spec = maal_env_server::domains::build(&config)?.spec().clone();
        let layout = WireLayout::of(&spec);
        let n = spec.n_agents();
        let name = format!("{}-{k}-{}-{}", domain.name(), pi.name(), wait.name());
        let t0 = Instant::now();
        let inproc = train_in_process(
            &config,
            &tmp.join(format!("ip-{name}")),
            &SessionOptions { quiet: true, ..Default::default() },
        );
        let in_secs = t0.elapsed().as_secs_f64();
        let label = format!(
            "{:<6} {:<3} {:<15} {:<6}",
            if domain == EnvKind::Maze { "maze" } else { "nav" },
            n - 1,
            pi.name(),
            wait.name()
        );
        if let Err(e) = inproc {
            out.push_str(&format!("{label} failed: {e:#}\n"));
            continue;
        }
        // raw then maal, back to back, `repeat` times: the ratios of each pair, then their median
        let (mut med_x, mut p99_x) = (Vec::new(), Vec::new());
        for rep in 0..repeat {
            let raw = RawCase {
                layout: layout.clone(),
                wait,
                query: pi == PiMode::Centralized,
                steps: raw_steps(wait),
                work_ns: raw_work_ns,
            };
            let raw = run_env(&raw, &fresh_run_id(), &std::env::current_exe()?);
            let plan = LaunchPlan {
                config: config.clone(),
                out: tmp.join(format!("mp-{name}-{rep}")),
                resume: false,
                run_id: fresh_run_id(),
                wait,
                quiet: true,
                bin_dir: sibling_bin_dir()?,
                measure_exchange: true,
            };
            let t0 = Instant::now();
            match (raw, launch(&plan)) {
                (Ok(r), Ok(s)) => {
                    let secs = t0.elapsed().as_secs_f64();
                    let l = s.exchange_us.unwrap_or(maal_env_server::session::LatencySummary {
                        median: 0.0,
                        p99: 0.0,
                        samples: 0,
                    });
                    let (mx, px) = (l.median / r.median.max(1e-9), l.p99 / r.p99.max(1e-9));
                    med_x.push(mx);
                    p99_x.push(px);
                    if (domain, k, pi, wait) == (EnvKind::Maze, 1, PiMode::ObserverModel, WaitStrategy::Yield) {
                        launch_shape_raw_us.push(r.median);
                    }
                    out.push_str(&format!(
                        "{label} {:>10.1} {:>9.1} {:>10.1} {:>9.1} {:>6.2}x {:>6.2}x {:>12.0} {:>9.2} {:>7.1}x\n",
                        r.median,
                        r.p99,
                        l.median,
                        l.p99,
                        mx,
                        px,
                        s.env_steps_per_s,
                        secs,
                        secs / in_secs
                    ));
                }
                (a, b) => {
                    let why = a.err().or(b.err()).map(|e| format!("{e:#}")).unwrap_or_default();
                    out.push_str(&format!("{label} failed: {why}\n"));
                }
            }
        }
        if repeat > 1 && !med_x.is_empty() {
            out.push_str(&format!(
                "{label} median of {} pairs: med x {:.2}x (range {:.2}-{:.2}), p99 x {:.2}x\n",
                med_x.len(),
                median(&med_x),
                med_x.iter().copied().fold(f64::INFINITY, f64::min),
                med_x.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                median(&p99_x)
            ));
        }
    }
    out.push_str("raw: a bare iceoryx2 lockstep of the same processes, services, payloads and wait; maal: the env-server's round trip of a real step (observations out, every action and report back); x: maal / raw\n");
    out.push_str("med, p99: microseconds per step; seconds: the launch end to end (processes started and stopped, files written); vs in-p: that over the same run in one process, end to end\n");
    if raw_work_ns > 0 {
        out.push_str(&format!(
            "raw agents spun {raw_work_ns} ns on every observation before answering (--raw-work-ns)\n"
        ));
    }
    // the default launch itself (./launch.sh with no flags), timed end to end, unless only
    // some rows were asked for
    if rows.is_some() {
        let _ = std::fs::remove_dir_all(&tmp);
        return Ok(out);
    }
    let mut config = TrainConfig::default();
    config.apply_smoke_cap();
    let plan = LaunchPlan {
        config: config.clone(),
        out: tmp.join("mp-default"),
        resume: false,
        run_id: fresh_run_id(),
        wait: WaitStrategy::Yield,
        quiet: true,
        bin_dir: sibling_bin_dir()?,
        measure_exchange: false,
    };
    let t0 = Instant::now();
    match launch(&plan) {
        Ok(summary) => {
            let secs = t0.elapsed().as_secs_f64();
            out.push_str(&format!(
                "default launch ({} episodes, k 1, {}, {}): {:.1} s end to end (issue 11's target for 250k: <= 30 s)\n",
                config.episodes,
                WaitStrategy::Yield.name(),
                config.pi.name(),
                secs
            ));
            let steps = (summary.env_steps_per_s * summary.wall_time_s).round();
            out.push_str(&launch_floor_line(steps, secs, &launch_shape_raw_us));
        }
        Err(e) => out.push_str(&format!("default launch failed: {e:#}\n")),
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(out)
}

/// The median of `xs` (the mean of the middle two for an even count); `xs` is not empty.
pub(crate) fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        (v[m - 1] + v[m]) / 2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 5.5M steps at a 10 us median are 55 s; a 71.5 s launch is 1.30x that (the median of
    /// the rows, not their mean, and no line without a raw row).
    #[test]
    fn the_launch_floor_is_its_steps_at_the_raw_median() {
        let line = launch_floor_line(5_500_000.0, 71.5, &[9.0, 10.0, 30.0]);
        assert!(line.contains("5500000 env steps"), "{line}");
        assert!(line.contains("(10.0 us"), "{line}");
        assert!(line.contains("take 55.0 s"), "{line}");
        assert!(line.contains("1.30x that floor"), "{line}");
        assert!(launch_floor_line(5_500_000.0, 71.5, &[]).contains("no raw median"));
    }
}
