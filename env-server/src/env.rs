//! The `Environment` trait every domain implements (modelled on PettingZoo's ParallelEnv).
//!
//! `reset` draws the episode (the leader's goal, ...) from the generator the caller owns, so a
//! checkpoint of the caller's generator is a checkpoint of the environment between episodes.
//! `step` takes the joint action and writes every agent's next observation, with its reward and
//! the separate `terminated` / `truncated` flags (learners bootstrap on truncation only).

use maal_shared::seeding::Rng;
use maal_shared::spec::EnvSpec;
use maal_shared::wire::{ActionData, Observation};

/// A joint action the environment cannot execute.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    #[error("agent {agent} ({name}) sent action {action:?}, outside the action space ({space})")]
    BadAction { agent: usize, name: String, action: ActionData, space: String },
    #[error("step called after the episode ended")]
    EpisodeOver,
}

/// A multi-agent domain with private goals.
pub trait Environment {
    fn spec(&self) -> &EnvSpec;

    /// Start an episode and write observation 0 of every agent into `obs`.
    fn reset(&mut self, episode: u64, rng: &mut Rng, obs: &mut [Observation]);

    /// Apply the joint action (one per agent, in spec order) and write observation `t + 1`.
    fn step(&mut self, actions: &[ActionData], obs: &mut [Observation]) -> Result<(), EnvError>;

    /// Every agent's private goal in the current episode (`None` for agents without one).
    fn goals(&self) -> Vec<Option<usize>>;

    /// The oracle team's completion time of the current episode, where the domain knows it.
    fn oracle_steps(&self) -> Option<u32>;
}
