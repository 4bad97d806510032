//! `agent`: one MAAL agent as its own process (learner, recognizer, P^i estimator, its own
//! checkpoints), talking to the env-server and the other agents over iceoryx2. Normally started
//! by `maal launch` / `./launch.sh`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Parser;

use maal_agents::runtime::process::{announced_spec, AgentProcess};
use maal_shared::config::TrainConfig;
use maal_shared::rundir::RunDir;
use maal_shared::spec::Role;
use maal_shared::transport::{agent_node, RunTransport, WaitStrategy};

#[derive(Parser)]
#[command(name = "agent", about = "One MAAL agent as its own process")]
struct Args {
    /// Run id: the namespace of every service of this run
    #[arg(long)]
    run_id: String,
    /// This agent's id (0 is the leader)
    #[arg(long)]
    id: usize,
    /// leader or follower (checked against the domain)
    #[arg(long)]
    role: String,
    /// Run directory holding config.toml; this agent's checkpoints are written there
    #[arg(long)]
    run_dir: PathBuf,
    /// Continue from the run directory's latest checkpoint
    #[arg(long)]
    resume: bool,
    /// yield or event
    #[arg(long, default_value = "yield")]
    wait: WaitStrategy,
    /// Seconds to wait for the first observation
    #[arg(long, default_value_t = 30)]
    connect_timeout: u64,
}

fn run(args: &Args) -> Result<()> {
    let config = TrainConfig::from_toml_file(&args.run_dir.join("config.toml"))?;
    let mut transport = RunTransport::new(&args.run_id, 0, &agent_node(args.id))?;
    // the domain is the env-server's: this process learns it from the announced spec
    let spec = announced_spec(&mut transport, args.id, Duration::from_secs(args.connect_timeout))?;
    if spec.domain != config.env.kind.name() {
        bail!("the env-server runs {}, config.toml says {}", spec.domain, config.env.kind.name());
    }
    let Some(me) = spec.agents.get(args.id) else {
        bail!("--id {}: this {} has agents 0..{}", args.id, spec.domain, spec.n_agents());
    };
    let role = match me.role {
        Role::Leader => "leader",
        Role::Follower => "follower",
    };
    if args.role != role {
        bail!("--role {}: agent {} of this {} is the {role}", args.role, args.id, spec.domain);
    }
    let dir = RunDir { root: args.run_dir.clone() };
    let from = if args.resume {
        Some(
            dir.latest_checkpoint()?
                .with_context(|| format!("cannot resume {}: no complete checkpoint", args.run_dir.display()))?,
        )
    } else {
        None
    };
    let agent = maal_agents::runtime::build(args.id, &spec, &config, from.map(|e| (&dir, e)))?;
    let process =
        AgentProcess::connect(transport, &spec, agent, dir, args.wait, Duration::from_secs(args.connect_timeout))?
            .with_step_timeout(Duration::from_secs_f64(config.step_timeout));
    process.run()?;
    Ok(())
}

fn main() -> ExitCode {
    maal_shared::heap::keep_freed_memory();
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("agent {}: error: {e:#}", args.id);
            ExitCode::FAILURE
        }
    }
}
