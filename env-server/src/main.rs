//! `env-server`: the environment process of a multi-process MAAL run. It owns the domain (maze
//! or Simple Navigation) and its generator, runs the lockstep with the agent processes over
//! iceoryx2, and writes the run directory. Normally started by `maal launch` / `./launch.sh`,
//! which writes `config.toml` first.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;

use maal_env_server::ipc_link::IpcLink;
use maal_env_server::session::{run_session, SessionOptions};
use maal_shared::config::TrainConfig;
use maal_shared::rundir::RunDir;
use maal_shared::transport::WaitStrategy;

#[derive(Parser)]
#[command(name = "env-server", about = "The environment process of a multi-process MAAL run")]
struct Args {
    /// Run id: the namespace of every service of this run (maal/<run-id>/...)
    #[arg(long)]
    run_id: String,
    /// Run directory holding config.toml; metrics, summary and checkpoints are written there
    #[arg(long)]
    run_dir: PathBuf,
    /// Continue from the run directory's latest checkpoint
    #[arg(long)]
    resume: bool,
    /// yield (poll, sched_yield when empty) or event (block on iceoryx2 events)
    #[arg(long, default_value = "yield")]
    wait: WaitStrategy,
    /// Seconds to wait for every agent to connect
    #[arg(long, default_value_t = 30)]
    connect_timeout: u64,
    /// No progress bar
    #[arg(long)]
    quiet: bool,
    /// Time every lockstep round trip (median and p99 go to summary.json)
    #[arg(long)]
    measure_exchange: bool,
    /// Print no closing summary (`maal launch` prints its own, with every process's memory)
    #[arg(long)]
    no_summary: bool,
}

/// Exit code after SIGINT/SIGTERM.
const INTERRUPTED: u8 = 130;

fn run(args: &Args) -> Result<()> {
    let config = TrainConfig::from_toml_file(&args.run_dir.join("config.toml"))?;
    let mut env = maal_env_server::domains::build(&config)?;
    let spec = env.spec().clone();
    let dir = RunDir::create(&args.run_dir)?;
    let mut link = IpcLink::connect(&args.run_id, &spec, args.wait, Duration::from_secs(args.connect_timeout))?
        .with_step_timeout(Duration::from_secs_f64(config.step_timeout))
        .with_run_dir(&args.run_dir);
    let opts = SessionOptions {
        quiet: args.quiet,
        resume: args.resume,
        measure_exchange: args.measure_exchange,
        ..Default::default()
    };
    let result = run_session(&config, env.as_mut(), &mut link, &dir, &opts);
    link.shutdown();
    let summary = result.with_context(|| format!("run {} ({})", args.run_id, args.run_dir.display()))?;
    if !args.quiet && !args.no_summary {
        println!("{}", summary.to_text());
    }
    Ok(())
}

fn main() -> ExitCode {
    maal_shared::heap::keep_freed_memory();
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("env-server: error: {e:#}");
            if format!("{e:#}").contains("interrupted") {
                ExitCode::from(INTERRUPTED)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
