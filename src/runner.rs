//! The in-process runtime: the env-server's lockstep loop with the agents as plain values in
//! this process ([`InProcessLink`]), used by `maal train`, the benchmark, sweeps and the
//! equivalence tests. It drives exactly the state machines the agent processes host.

use std::path::Path;

use anyhow::{Context, Result};

use maal_agents::agent::MaalAgent;
use maal_env_server::lfm::{maze_spec, LeadFollowMaze};
use maal_env_server::session::{run_session, AgentLink, LinkError, RunSummary, SessionOptions};
use maal_shared::belief::Belief;
use maal_shared::config::TrainConfig;
use maal_shared::rundir::{save_checkpoint, RunDir};
use maal_shared::wire::{ActionData, Observation, StepReport, MAX_AGENTS};

pub use maal_agents::agent::build_agent;
pub use maal_env_server::lfm::load_maze;

/// Every agent in this process.
pub struct InProcessLink {
    pub agents: Vec<MaalAgent>,
}

impl AgentLink for InProcessLink {
    fn exchange(
        &mut self,
        obs: &[Observation],
        actions: &mut [ActionData],
        reports: &mut [StepReport],
    ) -> Result<(), LinkError> {
        for (i, a) in self.agents.iter_mut().enumerate() {
            a.observe(&obs[i]).map_err(|e| LinkError::agent(i, e.to_string()))?;
        }
        for i in 0..self.agents.len() {
            if !self.agents[i].wants_observer_beliefs() {
                continue;
            }
            // the query of DESIGN §3, answered directly: observer j's actual belief about i now
            let mut got = [Belief::uniform(1); MAX_AGENTS];
            let observers = self.agents[i].observers().to_vec();
            for (k, &j) in observers.iter().enumerate() {
                got[k] = *self.agents[j]
                    .belief_about(i)
                    .ok_or_else(|| LinkError::agent(j, format!("agent {j} has no belief about agent {i}")))?;
            }
            self.agents[i]
                .receive_observer_beliefs(&got[..observers.len()])
                .map_err(|e| LinkError::agent(i, e.to_string()))?;
        }
        for (i, a) in self.agents.iter_mut().enumerate() {
            actions[i] = a.act().map_err(|e| LinkError::agent(i, e.to_string()))?.unwrap_or(ActionData::NONE);
            reports[i] = *a.report();
        }
        Ok(())
    }

    fn checkpoint(&mut self, dir: &RunDir, episodes: u64) -> Result<(), LinkError> {
        for a in &self.agents {
            save_checkpoint(&dir.agent_checkpoint(episodes, a.id()), a.state())
                .map_err(|e| LinkError::agent(a.id(), e.to_string()))?;
        }
        Ok(())
    }
}

/// Train in this process, writing (or resuming) the run directory `out`.
pub fn train_in_process(config: &TrainConfig, out: &Path, opts: &SessionOptions) -> Result<RunSummary> {
    config.validate()?;
    let maze = load_maze(config)?;
    let spec = maze_spec(&maze, &config.rules);
    let dir = RunDir::create(out)?;
    let from = if opts.resume {
        let done = dir
            .latest_checkpoint()?
            .with_context(|| format!("cannot resume {}: no complete checkpoint", out.display()))?;
        Some((&dir, done))
    } else {
        None
    };
    let agents = (0..spec.n_agents())
        .map(|i| build_agent(i, &spec, Box::new(maze.clone()), config, from))
        .collect::<Result<Vec<_>, _>>()?;
    let mut env = LeadFollowMaze::new(maze, config.rules);
    let mut link = InProcessLink { agents };
    Ok(run_session(config, &mut env, &mut link, &dir, opts)?)
}
