//! `maal launch` (and `./launch.sh`): one env-server process plus one process per agent, under a
//! fresh run id. Forwards Ctrl-C / SIGTERM to every child, stops the others as soon as one fails
//! (naming it), removes the run's iceoryx2 files at the end, and prints the run's summary. A
//! run id is exclusive: a launch whose id belongs to a live run refuses to start.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

use maal_agents::runtime::process::ProcessStats;
use maal_env_server::session::{ProcessPeak, RunSummary};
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

/// An exclusive claim on a run id, held as long as any process of the run lives: an advisory
/// `flock` on `<tmp>/maal-run-ids/<id>.lock`, whose descriptor the env-server and the agents
/// inherit (so a launcher killed alone does not free the id while its run goes on). The file
/// names the run directory and the launcher's process.
#[derive(Debug)]
pub struct RunIdClaim {
    file: std::fs::File,
    path: PathBuf,
}

fn run_id_lock_path(run_id: &str) -> PathBuf {
    std::env::temp_dir().join("maal-run-ids").join(format!("{run_id}.lock"))
}

impl RunIdClaim {
    /// Claim `run_id` for a run in `out`, or say which live run holds it.
    pub fn take(run_id: &str, out: &Path) -> Result<Self> {
        validate_run_id(run_id)?;
        use std::io::{Read as _, Seek as _, Write as _};
        use std::os::fd::AsRawFd as _;
        let path = run_id_lock_path(run_id);
        let dir = path.parent().expect("a folder");
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))?;
        // SAFETY: flock on a descriptor we own.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            let field = |k: &str| {
                holder.lines().find_map(|l| l.strip_prefix(k)).map_or("(unknown)".to_string(), |v| v.trim().to_string())
            };
            bail!(
                "run id {run_id} belongs to a live run: run directory {}, launched by process {} ({});                  that run was left alone. Choose another --run-id, or wait for it to finish",
                field("run_dir "),
                field("launcher_pid "),
                path.display()
            );
        }
        // a claim file left with content: its launcher died without cleaning up (a clean one
        // removes the file), so the run's processes are all dead and their files stale
        let mut left = String::new();
        let stale = file.read_to_string(&mut left).is_ok() && left.contains("launcher_pid ");
        file.set_len(0).and_then(|_| file.rewind()).with_context(|| format!("writing {}", path.display()))?;
        writeln!(file, "launcher_pid {}\nrun_dir {}", std::process::id(), out.display())
            .with_context(|| format!("writing {}", path.display()))?;
        // the run's processes inherit the descriptor, and with it the lock
        // SAFETY: fcntl on a descriptor we own; clearing FD_CLOEXEC only.
        unsafe {
            libc::fcntl(file.as_raw_fd(), libc::F_SETFD, 0);
        }
        // the id is ours: whatever a dead run of it left in the shared memory goes (only
        // then: a process that opened the run's services before the launch, such as an
        // eavesdropping test, keeps them)
        if stale {
            remove_run_files(run_id);
        }
        Ok(RunIdClaim { file, path })
    }
}

impl Drop for RunIdClaim {
    fn drop(&mut self) {
        // every process of the run has exited; remove the file while still holding the lock
        let _ = std::fs::remove_file(&self.path);
        let _ = &self.file;
    }
}

/// Start the env-server and every agent, wait for all of them, and return the run's summary.
pub fn launch(plan: &LaunchPlan) -> Result<RunSummary> {
    let claim = RunIdClaim::take(&plan.run_id, &plan.out)?;
    launch_claimed(plan, claim)
}

/// [`launch`] with the run id already claimed (`maal launch` claims it before it touches the
/// run directory, so that a launch refused for its id has removed nothing).
pub fn launch_claimed(plan: &LaunchPlan, _claim: RunIdClaim) -> Result<RunSummary> {
    validate_run_id(&plan.run_id)?;
    plan.config.validate()?;
    crate::joint::refuse_across_processes(&plan.config)?;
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
    // the launcher prints the run's summary itself, once
    env_args.push("--no-summary".into());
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
    let mut summary: RunSummary = serde_json::from_str(&text).with_context(|| dir.summary().display().to_string())?;
    // Each process reports its own peak (the env-server's is in summary.json, each agent's in
    // its ipc-agent-<id>.json); the run's figure is their sum. Not getrusage(RUSAGE_CHILDREN):
    // after `cargo build && exec maal launch` that counts the compiler.
    let mut peaks = Vec::new();
    if let Some(kib) = summary.peak_rss_kib {
        peaks.push(ProcessPeak { process: "env-server".into(), kib });
    }
    for (k, a) in spec.agents.iter().enumerate() {
        let path = dir.root.join(format!("ipc-agent-{k}.json"));
        let read = std::fs::read(&path)
            .map_err(anyhow::Error::from)
            .and_then(|b| Ok(serde_json::from_slice::<ProcessStats>(&b)?));
        match read {
            Ok(ProcessStats { peak_rss_kib: Some(kib), .. }) => {
                peaks.push(ProcessPeak { process: format!("agent {k} ({})", a.name), kib })
            }
            Ok(_) => {}
            // the run is done and its results are written: say so, and give no memory figure
            Err(e) => eprintln!("warning: {}: {e:#}; no peak memory for the run", path.display()),
        }
    }
    if peaks.len() == 1 + spec.agents.len() {
        summary.peak_rss_kib = Some(peaks.iter().map(|p| p.kib).sum());
        summary.peak_rss_by_process = peaks;
    } else {
        // a process could not say (no /proc): no figure rather than a part of one
        summary.peak_rss_kib = None;
    }
    let json = serde_json::to_vec_pretty(&summary).expect("a summary serialises");
    atomic_write(&dir.summary(), &json)?;
    Ok(summary)
}
