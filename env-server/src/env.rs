//! The `Environment` trait every domain implements (modelled on PettingZoo's ParallelEnv), and
//! the `Goals` trait through which recognizers, metrics and the oracle see a domain's goals.
//!
//! `reset` draws the episode (the leader's goal, the placements, ...) from the generator the
//! caller owns, so a checkpoint of the caller's generator is a checkpoint of the environment
//! between episodes. `step` takes the joint action and writes every agent's next observation
//! (`f32` values, laid out as the agent's declared observation space) and an [`Outcome`]: the
//! rewards, `terminated` per agent and `truncated` kept apart (learners bootstrap on truncation
//! only). An environment never writes protocol headers: the session turns observations and
//! outcomes into wire messages.

use maal_shared::metrics::Arrival;
use maal_shared::seeding::Rng;
use maal_shared::spec::EnvSpec;
use maal_shared::wire::{ActionData, MAX_AGENTS};

/// A joint action the environment cannot execute.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    #[error("agent {agent} ({name}) sent action {action:?}, outside the action space ({space})")]
    BadAction { agent: usize, name: String, action: ActionData, space: String },
    #[error("step called after the episode ended")]
    EpisodeOver,
}

/// Every agent's observation, one row of `dim` values per agent.
#[derive(Debug, Clone, PartialEq)]
pub struct Observations {
    dim: usize,
    data: Vec<f32>,
}

impl Observations {
    pub fn new(n_agents: usize, dim: usize) -> Self {
        Observations { dim, data: vec![0.0; n_agents * dim] }
    }

    /// Rows sized for `spec` (its longest observation).
    pub fn for_spec(spec: &EnvSpec) -> Self {
        Self::new(spec.n_agents(), spec.max_obs_dim())
    }

    pub fn agent(&self, i: usize) -> &[f32] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }

    pub fn agent_mut(&mut self, i: usize) -> &mut [f32] {
        &mut self.data[i * self.dim..(i + 1) * self.dim]
    }

    pub fn dim(&self) -> usize {
        self.dim
    }
}

/// What a step produced besides the observations (all zero/false after a reset).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outcome {
    /// Reward of every agent for the joint action.
    pub rewards: [f64; MAX_AGENTS],
    /// The task ended for this agent (no bootstrap).
    pub terminated: [bool; MAX_AGENTS],
    /// Time ran out for everyone (bootstrap).
    pub truncated: bool,
    /// The episode ended in the domain's success condition.
    pub success: bool,
}

impl Outcome {
    /// The episode is over: every agent terminated, or time ran out.
    pub fn done(&self, n_agents: usize) -> bool {
        self.truncated || self.terminated[..n_agents].iter().all(|&t| t)
    }
}

/// A domain's goals, for the session, the metrics and the oracle. A domain without goals
/// (simple-spread, CartPole, Pendulum) keeps the defaults: no goal, no oracle.
pub trait Goals {
    /// The goal agent `i` is told (the leader's private goal; `None` for the others).
    fn private_goal(&self, _agent: usize) -> Option<usize> {
        None
    }
    /// The goal agent `i`'s behaviour should be recognised as (what its observers are scored
    /// against, revealed to everyone at the episode's end): the leader's goal in the maze, the
    /// team's target for every agent in Simple Navigation.
    fn true_goal(&self, _agent: usize) -> Option<usize> {
        None
    }
    /// The oracle team's completion time of the current episode, where the domain knows it.
    fn oracle_steps(&self) -> Option<u32> {
        None
    }
    /// Where agent `i` stands relative to the place it heads for, read after the episode's
    /// last step (Simple Navigation's target; `None` where the domain has no such place).
    fn arrival(&self, _agent: usize) -> Option<Arrival> {
        None
    }
}

/// The concrete domain behind a `dyn Environment`, for code that draws it (`maal eval --gif`
/// watches an evaluation through [`crate::session::evaluate_watched`] and reads the domain's
/// own state, the maze's cells or the particles' positions, by downcasting) or starts it in a
/// given state (the Python binding's simple-spread from a PettingZoo trace's placements). Call
/// it on the `dyn Environment` itself (`env.as_ref()`), not on a `Box` of one.
pub trait AsAny {
    fn as_any(&self) -> &dyn std::any::Any;
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any;
}

impl<T: std::any::Any> AsAny for T {
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}

/// A multi-agent domain with private goals.
pub trait Environment: Goals + AsAny {
    fn spec(&self) -> &EnvSpec;

    /// Start an episode and write observation 0 of every agent.
    fn reset(&mut self, rng: &mut Rng, obs: &mut Observations);

    /// Start evaluation episode `k` of a block (drawn from the block's own generator). A
    /// domain with few goals covers them in turn; by default the episode is drawn as in
    /// training.
    fn reset_eval(&mut self, _k: u64, rng: &mut Rng, obs: &mut Observations) {
        self.reset(rng, obs)
    }

    /// Apply the joint action (one per agent, in spec order), write observation `t + 1` and the
    /// outcome.
    fn step(&mut self, actions: &[ActionData], obs: &mut Observations, out: &mut Outcome) -> Result<(), EnvError>;

    /// The global state a centralized trainer sees (`f32`s, domain-defined layout).
    fn state(&self, out: &mut Vec<f32>);
}
