//! The in-process runtime: the env-server's lockstep loop with the agents as plain values in
//! this process ([`InProcessLink`]), used by `maal train`, the benchmark, sweeps and the
//! equivalence tests. It drives exactly the state machines the agent processes host.

use std::path::Path;

use anyhow::{Context, Result};

use maal_agents::maal::Agent;
use maal_env_server::session::{run_session, AgentLink, LinkError, RunSummary, SessionOptions};
use maal_shared::belief::Belief;
use maal_shared::config::TrainConfig;
use maal_shared::rundir::RunDir;
use maal_shared::wire::{ActionData, Observation, StepReport, MAX_AGENTS};

pub use maal_agents::domains::maze::build_agent;
pub use maal_env_server::lfm::load_maze;

/// Every agent in this process.
pub struct InProcessLink<A: Agent = Box<dyn Agent>> {
    pub agents: Vec<A>,
}

impl<A: Agent> AgentLink for InProcessLink<A> {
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
            // the query of docs/design.md §3, answered directly: observer j's actual belief about i now
            let mut got = [Belief::uniform(1); MAX_AGENTS];
            let mut ids = [0usize; MAX_AGENTS];
            let k_obs = self.agents[i].observers().len();
            ids[..k_obs].copy_from_slice(self.agents[i].observers());
            let observers = &ids[..k_obs];
            for (k, &j) in observers.iter().enumerate() {
                got[k] = *self.agents[j]
                    .belief_about(i)
                    .ok_or_else(|| LinkError::agent(j, format!("agent {j} has no belief about agent {i}")))?;
            }
            self.agents[i]
                .receive_observer_beliefs(&got[..observers.len()])
                .map_err(|e| LinkError::agent(i, e.to_string()))?;
        }
        let n = self.agents.len();
        for (i, a) in self.agents.iter_mut().enumerate() {
            actions[i] = a.act().map_err(|e| LinkError::agent(i, e.to_string()))?.unwrap_or(ActionData::NONE);
            reports[i].copy_from(a.report(), n);
        }
        Ok(())
    }

    fn beliefs_trusted(&self) -> bool {
        // the agents are this process's own (maal-agents): their beliefs are normalised by
        // construction (the multi-process runs validate the same agents' reports)
        true
    }

    fn learner_note(&self) -> Option<String> {
        let losses: Vec<String> = self
            .agents
            .iter()
            .filter_map(|a| a.learner_progress())
            .map(|(_, l)| l.map_or("-".into(), |l| format!("{l:.4}")))
            .collect();
        (!losses.is_empty()).then(|| format!("loss {}", losses.join(" ")))
    }

    fn checkpoint(&mut self, dir: &RunDir, episodes: u64) -> Result<(), LinkError> {
        for a in &self.agents {
            a.save_checkpoint(&dir.agent_checkpoint(episodes, a.id()))
                .map_err(|e| LinkError::agent(a.id(), e.to_string()))?;
        }
        Ok(())
    }
}

/// Train in this process, writing (or resuming) the run directory `out`.
pub fn train_in_process(config: &TrainConfig, out: &Path, opts: &SessionOptions) -> Result<RunSummary> {
    config.validate()?;
    let mut env = maal_env_server::domains::build(config)?;
    let dir = RunDir::create(out)?;
    let from = if opts.resume {
        let done = dir
            .latest_checkpoint()?
            .with_context(|| format!("cannot resume {}: no complete checkpoint", out.display()))?;
        Some((&dir, done))
    } else {
        None
    };
    let mut link = build_link(config, env.as_mut(), from)?;
    Ok(run_session(config, env.as_mut(), link.as_mut(), &dir, opts)?)
}

/// The run's agents in this process, fresh or as the checkpoint `from` left them: one agent
/// value per agent, or a centralized baseline's one trainer.
pub fn build_link(
    config: &TrainConfig,
    env: &mut dyn maal_env_server::env::Environment,
    from: Option<(&RunDir, u64)>,
) -> Result<Box<dyn AgentLink>> {
    let spec = env.spec().clone();
    if config.algorithm.is_joint() {
        let mut state = Vec::new();
        env.state(&mut state);
        let checkpoint = from.map(|(d, done)| d.agent_checkpoint(done, 0));
        let trainer = maal_agents::marl::build(&spec, config, state.len(), checkpoint.as_deref())?;
        return Ok(Box::new(crate::joint::JointLink::new(trainer)));
    }
    let agents = (0..spec.n_agents())
        .map(|i| maal_agents::runtime::build(i, &spec, config, from))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Box::new(InProcessLink { agents }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use maal_agents::domains::navigation::NavAgent;
    use maal_shared::config::EnvKind;

    /// The in-process link, and with `settle` the agent processes' order: every agent settles
    /// once its step is out.
    struct Settling {
        inner: InProcessLink<NavAgent>,
        settle: bool,
    }

    impl AgentLink for Settling {
        fn exchange(
            &mut self,
            obs: &[Observation],
            actions: &mut [ActionData],
            reports: &mut [StepReport],
        ) -> Result<(), LinkError> {
            self.inner.exchange(obs, actions, reports)?;
            if self.settle {
                self.inner.agents.iter_mut().for_each(Agent::settle);
            }
            Ok(())
        }
        fn checkpoint(&mut self, dir: &RunDir, episodes: u64) -> Result<(), LinkError> {
            self.inner.checkpoint(dir, episodes)
        }
    }

    /// Simple Navigation's scripted agents compute their targets' Boltzmann terms in `settle`,
    /// off the step's round trip: the run is the same with and without it, and with it the
    /// next observation's recognition uses them.
    #[test]
    fn navigation_recognition_terms_computed_after_the_send_change_nothing() {
        let tmp = tempfile::tempdir().unwrap();
        for pi in [maal_shared::config::PiMode::ObserverModel, maal_shared::config::PiMode::Centralized] {
            let mut config = TrainConfig { episodes: 40, beta: 0.1, pi, ..Default::default() };
            config.env.kind = EnvKind::SimpleNavigation;
            config.apply_method(maal_shared::config::Method::Scripted);
            config.beta = 0.1;
            config.fit_action_space();
            let mut metrics = Vec::new();
            let mut hits = Vec::new();
            for settle in [false, true] {
                let mut env = maal_env_server::domains::build(&config).unwrap();
                let spec = env.spec().clone();
                let agents: Vec<NavAgent> =
                    (0..spec.n_agents()).map(|i| NavAgent::new(i, &spec, &config).unwrap()).collect();
                let out = tmp.path().join(format!("{}-{settle}", pi.name()));
                let dir = RunDir::create(&out).unwrap();
                let opts = SessionOptions { quiet: true, ..Default::default() };
                let mut link = Settling { inner: InProcessLink { agents }, settle };
                run_session(&config, env.as_mut(), &mut link, &dir, &opts).unwrap();
                hits.push(link.inner.agents.iter().map(NavAgent::prefetch_hits).sum::<u64>());
                metrics.push(std::fs::read_to_string(dir.metrics()).unwrap());
            }
            assert!(metrics[0] == metrics[1], "{}: settling changed the run", pi.name());
            assert_eq!(hits[0], 0, "nothing is computed ahead without settle");
            // every agent but the last recognises another at every step after the first
            assert!(hits[1] > 40 * 10, "{}: {} updates used the terms computed ahead", pi.name(), hits[1]);
        }
    }
}
