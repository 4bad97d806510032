//! `maal launch` (and `./launch.sh`): one env-server process plus one process per agent, under a
//! fresh run id. Forwards Ctrl-C / SIGTERM to every child, stops the others as soon as one fails
//! (naming it), removes the run's iceoryx2 files at the end, and prints the run's summary.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use maal_env_server::session::RunSummary;
use maal_shared::config::TrainConfig;
use maal_shared::rundir::{atomic_write, RunDir};
use maal_shared::spec::Role;
use maal_shared::transport::{remove_run_files, validate_run_id, WaitStrategy};

/// Everything a launch needs besides the run's config.
#[derive(Debug, Clone)]
pub struct LaunchPlan {
    pub config: TrainConfig,
    pub out: PathBuf,
    pub resume: bool,
    pub run_id: String,
    pub wait: WaitStrategy,
    pub quiet: bool,
    /// Folder holding the `env-server` and `agent` binaries.
    pub bin_dir: PathBuf,
    /// Time every lockstep round trip (for `maal bench ipc`).
    pub measure_exchange: bool,
}

/// A fresh run id: unique on this machine at this moment.
pub fn fresh_run_id() -> String {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    format!("r{}-{}", std::process::id(), nanos % 1_000_000_000_000)
}

/// The folder of the running executable (where cargo puts all the workspace's binaries).
pub fn sibling_bin_dir() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the maal binary")?;
    let dir = exe.parent().context("the maal binary has no folder")?;
    // a test executable lives in target/<profile>/deps, beside which cargo puts the binaries
    if !dir.join("env-server").exists() && dir.ends_with("deps") {
        if let Some(up) = dir.parent() {
            return Ok(up.to_path_buf());
        }
    }
    Ok(dir.to_path_buf())
}

struct Proc {
    name: String,
    child: Child,
    status: Option<std::process::ExitStatus>,
}

fn signal(p: &Proc, sig: i32) {
    if p.status.is_none() {
        // SAFETY: kill(2) on a child we spawned and have not reaped.
        unsafe {
            libc::kill(p.child.id() as i32, sig);
        }
    }
}

fn spawn(bin: &Path, args: &[String], name: &str) -> Result<Proc> {
    let child = Command::new(bin).args(args).stdin(Stdio::null()).spawn().with_context(|| {
        format!("starting {name} ({}); build the workspace first: cargo build --release", bin.display())
    })?;
    Ok(Proc { name: name.into(), child, status: None })
}

/// Start the env-server and every agent, wait for all of them, and return the run's summary.
pub fn launch(plan: &LaunchPlan) -> Result<RunSummary> {
    validate_run_id(&plan.run_id)?;
    plan.config.validate()?;
    let spec = maal_env_server::domains::build(&plan.config)?.spec().clone();
    let dir = RunDir::create(&plan.out)?;
    if !plan.resume {
        atomic_write(&dir.config(), plan.config.to_toml().as_bytes())?;
    }
    let common = |v: &mut Vec<String>| {
        v.extend([
            "--run-id".into(),
            plan.run_id.clone(),
            "--run-dir".into(),
            plan.out.display().to_string(),
            "--wait".into(),
            plan.wait.name().into(),
        ]);
        if plan.resume {
            v.push("--resume".into());
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("installing the signal handler")?;
    }
    let mut procs = Vec::new();
    let mut env_args = Vec::new();
    common(&mut env_args);
    if plan.quiet {
        env_args.push("--quiet".into());
    }
    if plan.measure_exchange {
        env_args.push("--measure-exchange".into());
    }
    procs.push(spawn(&plan.bin_dir.join("env-server"), &env_args, "env-server")?);
    for (k, a) in spec.agents.iter().enumerate() {
        let role = if a.role == Role::Leader { "leader" } else { "follower" };
        let mut args = vec!["--id".to_string(), k.to_string(), "--role".into(), role.into()];
        common(&mut args);
        match spawn(&plan.bin_dir.join("agent"), &args, &format!("agent {k} ({})", a.name)) {
            Ok(p) => procs.push(p),
            Err(e) => {
                procs.iter().for_each(|p| signal(p, libc::SIGKILL));
                return Err(e);
            }
        }
    }

    let mut failure: Option<String> = None;
    let mut interrupted = false;
    let mut stopping_since: Option<Instant> = None;
    let mut failed_at: Option<Instant> = None;
    loop {
        if stop.load(Ordering::Relaxed) && !interrupted {
            interrupted = true;
            procs.iter().for_each(|p| signal(p, libc::SIGTERM));
            stopping_since.get_or_insert_with(Instant::now);
        }
        for p in procs.iter_mut().filter(|p| p.status.is_none()) {
            if let Some(st) = p.child.try_wait()? {
                p.status = Some(st);
                if !st.success() && failure.is_none() && !interrupted {
                    failure = Some(format!("{} failed ({st})", p.name));
                }
            }
        }
        if procs.iter().all(|p| p.status.is_some()) {
            break;
        }
        if failure.is_some() && stopping_since.is_none() {
            // give the env-server the chance to notice the fault itself (it checks every 200 ms),
            // name it and close its files, before the rest are stopped
            let env_running = procs[0].status.is_none();
            let since = *failed_at.get_or_insert_with(Instant::now);
            if !env_running || since.elapsed() > Duration::from_secs(3) {
                procs.iter().for_each(|p| signal(p, libc::SIGTERM));
                stopping_since = Some(Instant::now());
            }
        }
        if stopping_since.is_some_and(|t| t.elapsed() > Duration::from_secs(3)) {
            procs.iter().for_each(|p| signal(p, libc::SIGKILL));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    remove_run_files(&plan.run_id);
    if interrupted {
        bail!(
            "interrupted; every process of run {} stopped. Continue with: ./launch.sh --resume {}",
            plan.run_id,
            plan.out.display()
        );
    }
    if let Some(f) = failure {
        bail!(
            "{f}; the other processes of run {} were stopped. Completed episodes are in {}",
            plan.run_id,
            dir.metrics().display()
        );
    }
    let text =
        std::fs::read_to_string(dir.summary()).with_context(|| format!("reading {}", dir.summary().display()))?;
    serde_json::from_str(&text).with_context(|| dir.summary().display().to_string())
}
