//! What can go wrong in an agent's step ([`AgentError`]) and in making one ([`BuildError`]).

/// Why an agent refused a message or could not take its step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AgentError {
    #[error("agent {agent}: observation addressed to agent {addressee}")]
    WrongAddressee { agent: usize, addressee: usize },
    #[error("agent {agent}: expected observation for episode {expected_episode} step {expected_step}, got episode {episode} step {step}")]
    OutOfOrder { agent: usize, expected_episode: u64, expected_step: u32, episode: u64, step: u32 },
    #[error("agent {agent}: observation of agent {other} has action {action}, outside 0..{n_actions}")]
    BadAction { agent: usize, other: usize, action: u32, n_actions: usize },
    #[error("agent {agent}: observation has {got} values, the observation space {expected}")]
    BadObservation { agent: usize, got: usize, expected: usize },
    #[error("agent {agent}: centralized mode needs the observers' beliefs before acting at step {step}")]
    MissingObserverBeliefs { agent: usize, step: u32 },
    #[error("agent {agent}: expected {expected} observer beliefs, got {got}")]
    WrongObserverCount { agent: usize, expected: usize, got: usize },
    #[error("agent {agent}: act called before an observation")]
    NoObservation { agent: usize },
    #[error("agent {agent}: {message}")]
    Unsupported { agent: usize, message: String },
    #[error("agent {agent}: observer weights: {message}")]
    Weights { agent: usize, message: String },
    #[error("agent {agent}, episode {episode}: {message}")]
    Learner { agent: usize, episode: u64, message: String },
    #[error("agent {agent}: the checkpoint has {found}, this run {expected}")]
    CheckpointShape { agent: usize, found: String, expected: String },
}

/// Why an agent could not be built or restored.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Agent(#[from] AgentError),
    #[error(transparent)]
    Checkpoint(#[from] maal_shared::rundir::RunDirError),
    #[error("{path}: agent checkpoint is at episode {found}, the run's at {expected}")]
    Mismatch { path: String, found: u64, expected: u64 },
    #[error("{path}: the checkpoint has {found}, this run {expected}; it belongs to another configuration")]
    Shape { path: String, found: String, expected: String },
}
