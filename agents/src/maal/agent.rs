//! The [`Agent`] seam: what every runtime (the in-process link, the agent process) asks of an
//! agent, whatever its domain and learner. One step `t`: `observe` (plan recognition and the
//! decentralized `P^i` estimates), in centralized mode `receive_observer_beliefs` (answered
//! from the observers' `belief_about`), then `act` (shaped reward, learning, the action) and
//! `report`. `crate::runtime::build` is the one place an agent is made from a run's config.

use std::path::Path;

use maal_shared::belief::Belief;
use maal_shared::config::TrainConfig;
use maal_shared::rundir::{RunDir, RunDirError};
use maal_shared::spec::EnvSpec;
use maal_shared::wire::{ActionData, Observation, StepReport};

use crate::maal::error::{AgentError, BuildError};

pub trait Agent: Send {
    fn id(&self) -> usize;
    /// Take observation `t`.
    fn observe(&mut self, obs: &Observation) -> Result<(), AgentError>;
    /// Whether `act` needs the observers' actual beliefs first (centralized `P^i`).
    fn wants_observer_beliefs(&self) -> bool;
    /// The agents whose beliefs about this one make up `P^i`, in the order
    /// [`Agent::receive_observer_beliefs`] expects them.
    fn observers(&self) -> &[usize];
    /// This agent's current belief about agent `j`'s goal (the answer to a query).
    fn belief_about(&self, j: usize) -> Option<&Belief>;
    fn receive_observer_beliefs(&mut self, beliefs: &[Belief]) -> Result<(), AgentError>;
    /// Learn from the transition ending at observation `t` and choose the action for `t`
    /// (`None` when the episode is over).
    fn act(&mut self) -> Result<Option<ActionData>, AgentError>;
    /// Finish what `act` left for after the step message is sent (a tabular agent's Q
    /// update). Optional: `observe` and `act` settle first, so skipping it changes nothing.
    fn settle(&mut self) {}
    /// What the agent believed and estimated at the step it last acted on.
    fn report(&self) -> &StepReport;
    /// The (episode, step) of the last observation taken, if any.
    fn position(&self) -> Option<(u64, u32)>;
    fn config(&self) -> &TrainConfig;
    /// Whether this agent is told a private goal (the leader).
    fn has_private_goal(&self) -> bool;
    /// Greedy actions and nothing learned, for good (`on`), or training again (`maal show`).
    fn set_evaluation(&mut self, on: bool);
    /// Write this agent's checkpoint.
    fn save_checkpoint(&self, path: &Path) -> Result<(), RunDirError>;
    /// A neural learner's update count and last loss (for progress lines).
    fn learner_progress(&self) -> Option<(u64, Option<f64>)> {
        None
    }
    /// The tabular state the agent's policy reads at its last observation (`None` for a
    /// network), for `maal train --count-states`.
    fn tabular_state(&self) -> Option<usize> {
        None
    }
}

/// Where an agent stands in the lockstep: the last observation it took, and whether it acted.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Progress {
    pub observed: bool,
    pub episode: u64,
    pub step: u32,
    /// The last observation ended its episode.
    pub done: bool,
    pub acted: bool,
}

/// The checks every agent makes before taking observation `obs`: it is addressed to agent
/// `id`, it is the next (episode, step) of the lockstep after `last` (a new episode starts at
/// `next_episode`), and it has as many values as the agent's observation space.
pub fn check_observation(
    id: usize,
    spec: &EnvSpec,
    obs: &Observation,
    last: Progress,
    next_episode: u64,
) -> Result<(), AgentError> {
    let h = obs.header;
    if h.agent as usize != id {
        return Err(AgentError::WrongAddressee { agent: id, addressee: h.agent as usize });
    }
    let (expected_episode, expected_step) =
        if !last.observed || last.done { (next_episode, 0) } else { (last.episode, last.step + 1) };
    if h.episode != expected_episode || h.step != expected_step || (h.step > 0 && !last.acted) {
        return Err(AgentError::OutOfOrder {
            agent: id,
            expected_episode,
            expected_step,
            episode: h.episode,
            step: h.step,
        });
    }
    let dim = spec.agents[id].observation.dim();
    if obs.n_features as usize != dim {
        return Err(AgentError::BadObservation { agent: id, got: obs.n_features as usize, expected: dim });
    }
    Ok(())
}

impl<T: Agent + ?Sized> Agent for Box<T> {
    fn id(&self) -> usize {
        (**self).id()
    }
    fn observe(&mut self, obs: &Observation) -> Result<(), AgentError> {
        (**self).observe(obs)
    }
    fn wants_observer_beliefs(&self) -> bool {
        (**self).wants_observer_beliefs()
    }
    fn observers(&self) -> &[usize] {
        (**self).observers()
    }
    fn belief_about(&self, j: usize) -> Option<&Belief> {
        (**self).belief_about(j)
    }
    fn receive_observer_beliefs(&mut self, beliefs: &[Belief]) -> Result<(), AgentError> {
        (**self).receive_observer_beliefs(beliefs)
    }
    fn act(&mut self) -> Result<Option<ActionData>, AgentError> {
        (**self).act()
    }
    fn settle(&mut self) {
        (**self).settle()
    }
    fn report(&self) -> &StepReport {
        (**self).report()
    }
    fn position(&self) -> Option<(u64, u32)> {
        (**self).position()
    }
    fn config(&self) -> &TrainConfig {
        (**self).config()
    }
    fn has_private_goal(&self) -> bool {
        (**self).has_private_goal()
    }
    fn set_evaluation(&mut self, on: bool) {
        (**self).set_evaluation(on)
    }
    fn save_checkpoint(&self, path: &Path) -> Result<(), RunDirError> {
        (**self).save_checkpoint(path)
    }
    fn learner_progress(&self) -> Option<(u64, Option<f64>)> {
        (**self).learner_progress()
    }
    fn tabular_state(&self) -> Option<usize> {
        (**self).tabular_state()
    }
}

/// Agent `id`'s state from the checkpoint taken after `episodes` episodes in `dir`, refused
/// unless it is that agent's, at that episode, with networks of the fresh agent's `shape`
/// (`meta` reads a state's id, next episode and shape).
pub fn load_agent_checkpoint<S: serde::de::DeserializeOwned>(
    dir: &RunDir,
    episodes: u64,
    id: usize,
    shape: String,
    meta: impl Fn(&S) -> (usize, u64, String),
) -> Result<S, BuildError> {
    let path = dir.agent_checkpoint(episodes, id);
    let state: S = maal_shared::rundir::load_checkpoint(&path)?;
    let (found_id, next_episode, found) = meta(&state);
    if next_episode != episodes || found_id != id {
        return Err(BuildError::Mismatch { path: path.display().to_string(), found: next_episode, expected: episodes });
    }
    if found != shape {
        return Err(BuildError::Shape { path: path.display().to_string(), found, expected: shape });
    }
    Ok(state)
}
