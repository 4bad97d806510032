//! Every type that crosses a process boundary: plain `#[repr(C)]`, fixed-size, `Copy` data.
//!
//! The in-process runner uses exactly these types too, so the multi-process runtime moves the
//! same bytes the equivalence tests compare. Sizes are fixed by the `MAX_*` constants; a domain
//! that needs more raises them here, in one place. An observation's values are the `f32`s of the
//! addressee's declared observation space (`features`; the maze sends every agent's cell there);
//! actions are `ActionData::discrete` or `ActionData::continuous` as the action space says.

use iceoryx2::prelude::ZeroCopySend;

use crate::belief::{Belief, BeliefError};

/// Largest number of agents in one run.
pub const MAX_AGENTS: usize = 8;
/// Largest goal set (the maze allows exits `A`..`H`).
pub const MAX_GOALS: usize = 8;
/// Largest continuous observation vector.
pub const MAX_FEATURES: usize = 64;
/// Largest continuous action vector.
pub const MAX_ACTION_DIM: usize = 8;
/// Marker for "no goal" (an agent without a private goal, or a goal not yet revealed).
pub const NO_GOAL: u32 = u32::MAX;
/// Marker for "no discrete action" (before the first step, or a continuous action).
pub const NO_ACTION: u32 = u32::MAX;

/// Bit flags of [`Observation::flags`].
pub const FLAG_TERMINATED: u32 = 1;
pub const FLAG_TRUNCATED: u32 = 2;
pub const FLAG_SUCCESS: u32 = 4;
/// The run is over: the agent process exits (the observation carries nothing else).
pub const FLAG_SHUTDOWN: u32 = 8;

/// Identifies a message in the lockstep: the receiver rejects anything that does not match.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("maal::MessageHeader")]
pub struct MessageHeader {
    pub episode: u64,
    pub step: u32,
    /// The sender (for observations: the addressee).
    pub agent: u32,
}

/// One agent's action: discrete index, continuous vector, or both unused (`NO_ACTION`, `dim = 0`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("maal::ActionData")]
pub struct ActionData {
    pub discrete: u32,
    pub dim: u32,
    pub continuous: [f32; MAX_ACTION_DIM],
}

impl ActionData {
    pub const NONE: ActionData = ActionData { discrete: NO_ACTION, dim: 0, continuous: [0.0; MAX_ACTION_DIM] };

    pub fn discrete(a: usize) -> Self {
        ActionData { discrete: a as u32, ..Self::NONE }
    }

    pub fn continuous(values: &[f32]) -> Self {
        let mut c = [0.0; MAX_ACTION_DIM];
        c[..values.len()].copy_from_slice(values);
        ActionData { discrete: NO_ACTION, dim: values.len() as u32, continuous: c }
    }

    pub fn discrete_index(&self) -> Option<usize> {
        (self.discrete != NO_ACTION).then_some(self.discrete as usize)
    }
}

/// Observation `t` for one agent: what it may see, the others' actions at `t - 1`, its reward
/// for `t - 1`, and the episode's status. `goal` is the addressee's own private goal only.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("maal::Observation")]
pub struct Observation {
    pub header: MessageHeader,
    pub n_agents: u32,
    /// The addressee's private goal, `NO_GOAL` if it has none.
    pub goal: u32,
    pub flags: u32,
    pub n_features: u32,
    /// Reward of the addressee for its action at `t - 1` (0 at t = 0).
    pub reward: f64,
    /// The addressee's own action at `t - 1` and those of the agents it observes
    /// (`EnvSpec::observes`); `ActionData::NONE` for the others and at t = 0.
    pub last_actions: [ActionData; MAX_AGENTS],
    /// Private goals of all agents, revealed in the episode's last observation only.
    pub revealed_goals: [u32; MAX_AGENTS],
    /// The observation proper: `n_features` values of the addressee's observation space.
    pub features: [f32; MAX_FEATURES],
}

impl Observation {
    pub fn empty(agent: usize, n_agents: usize) -> Self {
        Observation {
            header: MessageHeader { episode: 0, step: 0, agent: agent as u32 },
            n_agents: n_agents as u32,
            goal: NO_GOAL,
            flags: 0,
            n_features: 0,
            reward: 0.0,
            last_actions: [ActionData::NONE; MAX_AGENTS],
            revealed_goals: [NO_GOAL; MAX_AGENTS],
            features: [0.0; MAX_FEATURES],
        }
    }

    pub fn terminated(&self) -> bool {
        self.flags & FLAG_TERMINATED != 0
    }

    pub fn truncated(&self) -> bool {
        self.flags & FLAG_TRUNCATED != 0
    }

    pub fn success(&self) -> bool {
        self.flags & FLAG_SUCCESS != 0
    }

    /// The episode is over (terminated or truncated): no action is expected.
    pub fn done(&self) -> bool {
        self.terminated() || self.truncated()
    }

    /// The observation values.
    pub fn values(&self) -> &[f32] {
        &self.features[..(self.n_features as usize).min(MAX_FEATURES)]
    }

    pub fn own_goal(&self) -> Option<usize> {
        (self.goal != NO_GOAL).then_some(self.goal as usize)
    }
}

/// A belief vector on the wire. Validated on receipt: NaN or a sum other than 1 is rejected.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("maal::WireBelief")]
pub struct WireBelief {
    pub n_goals: u32,
    pub valid: u32,
    pub probs: [f64; MAX_GOALS],
}

impl WireBelief {
    pub const ABSENT: WireBelief = WireBelief { n_goals: 0, valid: 0, probs: [0.0; MAX_GOALS] };

    pub fn decode(&self) -> Result<Option<Belief>, BeliefError> {
        if self.valid == 0 {
            return Ok(None);
        }
        let n = (self.n_goals as usize).min(MAX_GOALS + 1);
        if n == 0 || n > MAX_GOALS {
            return Err(BeliefError::BadGoalCount(self.n_goals as usize));
        }
        Belief::from_probs(&self.probs[..n]).map(Some)
    }
}

impl WireBelief {
    /// Check the belief without copying it (absent is fine).
    pub fn validate(&self) -> Result<(), BeliefError> {
        if self.valid == 0 {
            return Ok(());
        }
        if self.n_goals == 0 || self.n_goals as usize > MAX_GOALS {
            return Err(BeliefError::BadGoalCount(self.n_goals as usize));
        }
        Belief::validate(&self.probs[..self.n_goals as usize])
    }

    /// The probabilities, without validation (for a belief already checked with `decode`).
    #[inline]
    pub fn probs_unchecked(&self) -> Option<&[f64]> {
        (self.valid != 0).then(|| &self.probs[..(self.n_goals as usize).min(MAX_GOALS)])
    }
}

impl From<&Belief> for WireBelief {
    fn from(b: &Belief) -> Self {
        let mut probs = [0.0; MAX_GOALS];
        probs[..b.len()].copy_from_slice(b.probs());
        WireBelief { n_goals: b.len() as u32, valid: 1, probs }
    }
}

impl From<Option<&Belief>> for WireBelief {
    fn from(b: Option<&Belief>) -> Self {
        b.map(WireBelief::from).unwrap_or(WireBelief::ABSENT)
    }
}

/// What an agent reports after acting at step `t`: its beliefs `b^j_t` about every other agent,
/// its estimate `b_hat^i_t` of how the others see it (`P^i`), and its shaped reward for `t - 1`.
/// The env-server computes every metric from these reports, in-process and across processes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("maal::StepReport")]
pub struct StepReport {
    pub header: MessageHeader,
    /// Shaped reward `r_tilde` the learner used for its action at `t - 1`.
    pub shaped_reward: f64,
    /// Legibility gain `KLG_t`.
    pub legibility_gain: f64,
    /// `beliefs[j]`: this agent's belief about agent `j`'s goal (absent for itself and for
    /// agents without a private goal).
    pub beliefs: [WireBelief; MAX_AGENTS],
    /// `b_hat^i_t` as the learner used it (absent when the agent has no private goal).
    pub estimate: WireBelief,
}

impl StepReport {
    pub fn empty(agent: usize) -> Self {
        StepReport {
            header: MessageHeader { agent: agent as u32, ..Default::default() },
            shaped_reward: 0.0,
            legibility_gain: 0.0,
            beliefs: [WireBelief::ABSENT; MAX_AGENTS],
            estimate: WireBelief::ABSENT,
        }
    }
}

/// An agent's one message for step `header.step` (the `steps` service): its action
/// (`ActionData::NONE` once the episode is over) and its report, together, so the lockstep
/// costs one message per agent per step. The env-server checks `header` and the report's own
/// header against the observation it answers.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("maal::AgentMsg")]
pub struct AgentMsg {
    pub header: MessageHeader,
    pub action: ActionData,
    pub report: StepReport,
}

impl Default for AgentMsg {
    /// An empty message, for loaning a sample and writing it in place.
    fn default() -> Self {
        AgentMsg { header: MessageHeader::default(), action: ActionData::NONE, report: StepReport::empty(0) }
    }
}

impl Default for Observation {
    /// An empty observation, for loaning a sample and writing it in place.
    fn default() -> Self {
        Observation::empty(0, 0)
    }
}

/// "What is your belief about agent `about` at (episode, step)?" `header.agent` is the asker.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("maal::BeliefQuery")]
pub struct BeliefQuery {
    pub header: MessageHeader,
    pub about: u32,
}

/// The answer: the observer's actual belief at exactly that step. `header.agent` is the
/// observer; `belief` is absent if it has none (an invalid question).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("maal::BeliefAnswer")]
pub struct BeliefAnswer {
    pub header: MessageHeader,
    pub about: u32,
    pub belief: WireBelief,
}
