//! The centralized baselines in the session loop (docs/design.md §6, §9): a [`JointLink`] is the
//! [`AgentLink`] of one `maal_agents::marl::JointTrainer` that acts for every agent and sees the
//! environment's `state()` at every step. The baselines run in one process only: `maal launch`
//! refuses them (see [`refuse_across_processes`]).

use maal_agents::marl::JointTrainer;
use maal_env_server::session::{AgentLink, LinkError};
use maal_shared::config::TrainConfig;
use maal_shared::rundir::RunDir;
use maal_shared::wire::{ActionData, Observation, StepReport};

pub struct JointLink {
    pub trainer: Box<dyn JointTrainer>,
    /// The frozen copy that plays the current block of greedy evaluation episodes
    /// (`FLAG_EVAL`), dropped when training resumes.
    evaluator: Option<Box<dyn JointTrainer>>,
    state: Vec<f32>,
}

impl JointLink {
    pub fn new(trainer: Box<dyn JointTrainer>) -> Self {
        JointLink { trainer, evaluator: None, state: Vec::new() }
    }
}

impl AgentLink for JointLink {
    fn exchange(
        &mut self,
        obs: &[Observation],
        actions: &mut [ActionData],
        reports: &mut [StepReport],
    ) -> Result<(), LinkError> {
        let trainer = if obs[0].is_eval() {
            // one copy per block: it starts from the trainer as the block finds it
            self.evaluator.get_or_insert_with(|| self.trainer.evaluator())
        } else {
            self.evaluator = None;
            &mut self.trainer
        };
        trainer.step(obs, &self.state, actions).map_err(|e| LinkError { agent: None, message: e.to_string() })?;
        if obs[0].done() {
            actions.fill(ActionData::NONE);
        }
        // no recognition and no shaping: the report carries the header and the plain reward
        for (i, (r, o)) in reports.iter_mut().zip(obs).enumerate() {
            *r = StepReport::empty(i);
            r.header = o.header;
            r.shaped_reward = o.reward;
        }
        Ok(())
    }

    fn checkpoint(&mut self, dir: &RunDir, episodes: u64) -> Result<(), LinkError> {
        // one file for the one trainer, before env.bin marks the checkpoint complete
        self.trainer
            .save(&dir.agent_checkpoint(episodes, 0))
            .map_err(|e| LinkError { agent: None, message: e.to_string() })
    }

    fn learner_note(&self) -> Option<String> {
        let (_, loss) = self.trainer.progress();
        Some(format!("loss {}", loss.map_or("-".into(), |l| format!("{l:.4}"))))
    }

    fn wants_state(&self) -> bool {
        true
    }

    fn observe_state(&mut self, state: &[f32]) {
        self.state.clear();
        self.state.extend_from_slice(state);
    }
}

/// The error `maal launch` (and `maal sweep --processes`) gives a centralized baseline.
pub fn refuse_across_processes(config: &TrainConfig) -> anyhow::Result<()> {
    if config.algorithm.is_joint() {
        anyhow::bail!(
            "{} is a centralized-training baseline: one trainer for all agents, fed the joint \
             transitions and the global state, so it runs in one process only; use `maal train` \
             (or `maal sweep` without --processes)",
            config.method_name()
        );
    }
    Ok(())
}
