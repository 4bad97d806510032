//! Every type that crosses a process boundary, and how it is laid out there.
//!
//! A message on the wire is a fixed `#[repr(C)]` iceoryx2 user header ([`ObsHeader`],
//! [`StepHeader`]) followed by a slice payload (`[f32]` for observations, `[f64]` for an
//! agent's step message) whose length follows from the spec the env-server announces. The
//! sender loans a sample of exactly that length and writes it in place ([`Observation::encode`],
//! [`encode_step`]); the receiver checks and reads it ([`Observation::decode`], [`decode_step`]).
//! In memory both sides keep the decoded form ([`Observation`], [`StepReport`]), which the
//! in-process runner uses too, so both runtimes compute every metric from the same numbers.
//! Bounds of the decoded form are the `MAX_*` constants (raised here, in one place).
//!
//! An observation's payload for an addressee of `n` agents, with action slots of width `w`
//! (the widest action of the spec; 1 when every action is discrete):
//! `values (n_values) | last action of agent 0 .. n-1 (w each) | revealed goal of agent 0 .. n-1`.
//! A missing action or goal is NaN; a discrete action or a goal is its index as an `f32`.
//!
//! A step message's payload: `continuous action (action_dim) | the beliefs present (bit j of
//! belief_mask: about agent j; n_goals each, in agent order) | the estimate (n_goals, if
//! estimate_valid)`.

use iceoryx2::prelude::ZeroCopySend;

use crate::belief::{Belief, BeliefError};
use crate::spec::EnvSpec;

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
/// A greedy evaluation episode: the agent acts with epsilon 0 from its evaluation generator,
/// learns nothing, updates no recognizer and does not count the episode (its header carries the
/// number of training episodes done).
pub const FLAG_EVAL: u32 = 16;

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

    /// Part of a greedy evaluation episode (see [`FLAG_EVAL`]).
    pub fn is_eval(&self) -> bool {
        self.flags & FLAG_EVAL != 0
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

    /// Agent `j`'s true goal, revealed in an episode's last observation (`None` elsewhere).
    pub fn revealed_goal(&self, j: usize) -> Option<usize> {
        Some(self.revealed_goals[j]).filter(|&g| g != NO_GOAL).map(|g| g as usize)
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

    /// The belief, without validation (for one already checked with [`Self::validate`]).
    #[inline]
    pub fn decode_unchecked(&self) -> Option<Belief> {
        self.probs_unchecked().map(Belief::from_probs_unchecked)
    }

    /// The probabilities, without validation (for a belief already checked with `decode`).
    #[inline]
    pub fn probs_unchecked(&self) -> Option<&[f64]> {
        (self.valid != 0).then(|| &self.probs[..(self.n_goals as usize).min(MAX_GOALS)])
    }
}

impl WireBelief {
    /// `*self = WireBelief::from(b)`, writing only what changes when `self` last held a belief
    /// over as many goals (or nothing): the tail past `b.len()` is left as it is (zero).
    #[inline]
    pub fn set(&mut self, b: Option<&Belief>) {
        match b {
            Some(b) if self.valid != 0 && self.n_goals as usize == b.len() => {
                self.probs[..b.len()].copy_from_slice(b.probs());
            }
            _ => *self = WireBelief::from(b),
        }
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

    /// `*self = *src` for a run of `n_agents` agents, without the beliefs about agents
    /// `n_agents..` (absent in every report of such a run, and never read).
    #[inline]
    pub fn copy_from(&mut self, src: &StepReport, n_agents: usize) {
        self.header = src.header;
        self.shaped_reward = src.shaped_reward;
        self.legibility_gain = src.legibility_gain;
        self.beliefs[..n_agents].copy_from_slice(&src.beliefs[..n_agents]);
        self.estimate = src.estimate;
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
    /// 0 in a training episode; `1 + k` in evaluation episode `k` of the block run after
    /// `header.episode` training episodes (those episodes share the header's number).
    pub eval: u32,
}

/// Where an agent stands in the run's order of steps: evaluation episode `k` after `done`
/// training episodes (header episode `done`, `eval = 1 + k`) comes after every step of
/// training episode `done - 1` and before training episode `done`.
pub fn step_order(episode: u64, eval: u32, step: u32) -> (u64, u32, u32) {
    (if eval > 0 { episode.saturating_sub(1) } else { episode }, eval, step)
}

/// The answer: the observer's actual belief at exactly that step. `header.agent` is the
/// observer; `belief` is absent if it has none (an invalid question).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("maal::BeliefAnswer")]
pub struct BeliefAnswer {
    pub header: MessageHeader,
    pub about: u32,
    /// The question's `eval`.
    pub eval: u32,
    pub belief: WireBelief,
}

/// A malformed wire message (a length or a field that its header contradicts).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    #[error("payload of {got} values, the header says {expected}")]
    Length { got: usize, expected: usize },
    #[error("{0}")]
    Field(String),
}

/// The user header of an observation (`obs/<k>`); the payload is `[f32]` (see the module docs).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("maal::ObsHeader")]
pub struct ObsHeader {
    pub header: MessageHeader,
    pub n_agents: u32,
    /// The addressee's private goal, `NO_GOAL` if it has none.
    pub goal: u32,
    pub flags: u32,
    /// Length of the observation proper at the payload's start.
    pub n_values: u32,
    /// Width of each last-action slot.
    pub action_width: u32,
    /// Bit `j`: agent `j`'s actions are continuous.
    pub continuous_mask: u32,
    /// Reward of the addressee for its action at `t - 1`.
    pub reward: f64,
}

/// The user header of an agent's step message (`steps`); the payload is `[f64]`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("maal::StepHeader")]
pub struct StepHeader {
    pub header: MessageHeader,
    /// The discrete action, `NO_ACTION` for none or a continuous one.
    pub discrete: u32,
    /// Length of the continuous action at the payload's start (0 if none).
    pub action_dim: u32,
    pub n_goals: u32,
    /// Bit `j`: the payload carries the sender's belief about agent `j`.
    pub belief_mask: u32,
    pub estimate_valid: u32,
    pub _reserved: u32,
    pub shaped_reward: f64,
    pub legibility_gain: f64,
}

/// How a spec's messages are laid out: the action slot width and each agent's payload lengths.
#[derive(Debug, Clone, PartialEq)]
pub struct WireLayout {
    pub n_agents: usize,
    pub n_goals: usize,
    pub action_width: usize,
    pub continuous_mask: u32,
    /// `obs_len[k]`: the payload length of an observation for agent `k`.
    pub obs_len: Vec<usize>,
    /// `step_len[k]`: the largest payload of agent `k`'s step message.
    pub step_len: Vec<usize>,
}

impl WireLayout {
    pub fn of(spec: &EnvSpec) -> Self {
        use crate::spec::Space;
        let n = spec.n_agents();
        let action_width = spec.agents.iter().map(|a| a.action.dim()).max().unwrap_or(1).max(1);
        let continuous_mask = spec
            .agents
            .iter()
            .enumerate()
            .filter(|(_, a)| matches!(a.action, Space::Box { .. }))
            .fold(0u32, |m, (j, _)| m | (1 << j));
        let obs_len = spec.agents.iter().map(|a| a.observation.dim() + n * action_width + n).collect();
        let step_len = spec
            .agents
            .iter()
            .map(|a| {
                let cont = if matches!(a.action, Space::Box { .. }) { a.action.dim() } else { 0 };
                cont + (n + 1) * spec.n_goals()
            })
            .collect();
        WireLayout { n_agents: n, n_goals: spec.n_goals(), action_width, continuous_mask, obs_len, step_len }
    }

    /// Whether the decoded form can hold this spec's messages.
    pub fn check_bounds(spec: &EnvSpec) -> Result<(), WireError> {
        let too = |what: &str, got: usize, max: usize| {
            (got > max).then(|| WireError::Field(format!("{what} {got} exceeds the wire's {max}")))
        };
        let width = spec.agents.iter().map(|a| a.action.dim()).max().unwrap_or(0);
        let err = too("agents", spec.n_agents(), MAX_AGENTS)
            .or_else(|| too("goals", spec.n_goals(), MAX_GOALS))
            .or_else(|| too("observation length", spec.max_obs_dim(), MAX_FEATURES))
            .or_else(|| too("action length", width, MAX_ACTION_DIM));
        err.map_or(Ok(()), Err)
    }
}

fn index_or_nan(i: Option<usize>) -> f32 {
    i.map_or(f32::NAN, |i| i as f32)
}

/// `x` as an index (`NO_GOAL` for NaN); `what` of agent `j` names it in the error (built only
/// then: this runs for every slot of every observation).
fn nan_or_index(x: f32, what: &str, j: usize) -> Result<u32, WireError> {
    if x.is_nan() {
        Ok(NO_GOAL)
    } else if x >= 0.0 && x < u32::MAX as f32 && x.fract() == 0.0 {
        Ok(x as u32)
    } else {
        Err(WireError::Field(format!("{what} of agent {j} {x} is not an index")))
    }
}

impl Observation {
    /// The payload length of this observation on the wire.
    pub fn encoded_len(&self, layout: &WireLayout) -> usize {
        self.values().len() + (layout.action_width + 1) * self.n_agents as usize
    }

    /// Write this observation's payload into a loaned sample of [`Observation::encoded_len`]
    /// values; returns the sample's user header.
    pub fn encode(&self, layout: &WireLayout, payload: &mut [f32]) -> ObsHeader {
        let n = self.n_agents as usize;
        let w = layout.action_width;
        let header = ObsHeader {
            header: self.header,
            n_agents: self.n_agents,
            goal: self.goal,
            flags: self.flags,
            n_values: self.n_features,
            action_width: w as u32,
            continuous_mask: layout.continuous_mask,
            reward: self.reward,
        };
        let values = self.values();
        let (head, rest) = payload.split_at_mut(values.len());
        head.copy_from_slice(values);
        let (slots, goals) = rest.split_at_mut(n * w);
        for (slot, a) in slots.chunks_mut(w).zip(&self.last_actions) {
            slot.fill(f32::NAN);
            if a.dim > 0 {
                slot[..a.dim as usize].copy_from_slice(&a.continuous[..a.dim as usize]);
            } else if let Some(i) = a.discrete_index() {
                slot[0] = i as f32;
            }
        }
        for (g, &r) in goals.iter_mut().zip(&self.revealed_goals) {
            *g = index_or_nan((r != NO_GOAL).then_some(r as usize));
        }
        header
    }

    /// Read a received observation (header and payload) into `self`, checking its lengths.
    pub fn decode(&mut self, h: &ObsHeader, payload: &[f32]) -> Result<(), WireError> {
        let (n, w, nv) = (h.n_agents as usize, h.action_width as usize, h.n_values as usize);
        if n > MAX_AGENTS || nv > MAX_FEATURES || w > MAX_ACTION_DIM || w == 0 {
            return Err(WireError::Field(format!("header out of bounds: {n} agents, {nv} values, action width {w}")));
        }
        let expected = nv + n * w + n;
        if payload.len() != expected {
            return Err(WireError::Length { got: payload.len(), expected });
        }
        self.header = h.header;
        self.n_agents = h.n_agents;
        self.goal = h.goal;
        self.flags = h.flags;
        self.reward = h.reward;
        self.n_features = h.n_values;
        self.features[..nv].copy_from_slice(&payload[..nv]);
        self.features[nv..].fill(0.0);
        let (slots, goals) = payload[nv..].split_at(n * w);
        self.last_actions = [ActionData::NONE; MAX_AGENTS];
        for (j, slot) in slots.chunks(w).enumerate() {
            if slot[0].is_nan() {
                continue;
            }
            self.last_actions[j] = if h.continuous_mask & (1 << j) != 0 {
                ActionData::continuous(slot)
            } else {
                let i = nan_or_index(slot[0], "last action", j)?;
                ActionData::discrete(i as usize)
            };
        }
        self.revealed_goals = [NO_GOAL; MAX_AGENTS];
        for (j, &g) in goals.iter().enumerate() {
            self.revealed_goals[j] = nan_or_index(g, "revealed goal", j)?;
        }
        Ok(())
    }
}

/// The payload length of the step message carrying `action` and `report`.
pub fn step_len(action: &ActionData, report: &StepReport, n_goals: usize) -> usize {
    let beliefs = report.beliefs.iter().filter(|b| b.valid != 0).count();
    step_payload_len(action.dim as usize, beliefs, report.estimate.valid != 0, n_goals)
}

/// Write an agent's step message (its action and its report) into a loaned sample of
/// [`step_len`] values; returns the sample's user header.
pub fn encode_step(
    header: MessageHeader,
    action: &ActionData,
    report: &StepReport,
    n_goals: usize,
    payload: &mut [f64],
) -> StepHeader {
    let dim = action.dim as usize;
    let mut at = 0;
    for &x in &action.continuous[..dim] {
        payload[at] = x as f64;
        at += 1;
    }
    // a belief of another length is written as far as it goes; the receiver rejects it
    let mut put = |at: &mut usize, p: &[f64]| {
        let dst = &mut payload[*at..*at + n_goals];
        let m = n_goals.min(p.len());
        dst[..m].copy_from_slice(&p[..m]);
        dst[m..].fill(0.0);
        *at += n_goals;
    };
    let mut mask = 0u32;
    for (j, b) in report.beliefs.iter().enumerate() {
        if let Some(p) = b.probs_unchecked() {
            mask |= 1 << j;
            put(&mut at, p);
        }
    }
    let estimate = report.estimate.probs_unchecked();
    if let Some(p) = estimate {
        put(&mut at, p);
    }
    StepHeader {
        header,
        discrete: action.discrete,
        action_dim: dim as u32,
        n_goals: n_goals as u32,
        belief_mask: mask,
        estimate_valid: estimate.is_some() as u32,
        _reserved: 0,
        shaped_reward: report.shaped_reward,
        legibility_gain: report.legibility_gain,
    }
}

/// The payload length of a step message with `dim` action values, `beliefs` beliefs and an
/// estimate or not, over `n_goals` goals.
pub fn step_payload_len(dim: usize, beliefs: usize, estimate: bool, n_goals: usize) -> usize {
    dim + (beliefs + estimate as usize) * n_goals
}

/// Read a received step message into its action and its report (the report's header is the
/// message's). Beliefs are copied as sent; their validity is checked by whoever uses them.
pub fn decode_step(
    h: &StepHeader,
    payload: &[f64],
    action: &mut ActionData,
    report: &mut StepReport,
) -> Result<(), WireError> {
    let (dim, n_goals) = (h.action_dim as usize, h.n_goals as usize);
    // a domain without goals (the control checks) sends no belief
    let carries_beliefs = h.belief_mask != 0 || h.estimate_valid != 0;
    if dim > MAX_ACTION_DIM || n_goals > MAX_GOALS || (n_goals == 0 && carries_beliefs) {
        return Err(WireError::Field(format!("header out of bounds: action of {dim} values, {n_goals} goals")));
    }
    let n_beliefs = (h.belief_mask & ((1u32 << MAX_AGENTS) - 1)).count_ones() as usize;
    if h.belief_mask >> MAX_AGENTS != 0 {
        return Err(WireError::Field(format!("belief mask {:#x} names agents past {MAX_AGENTS}", h.belief_mask)));
    }
    let expected = step_payload_len(dim, n_beliefs, h.estimate_valid != 0, n_goals);
    if payload.len() != expected {
        return Err(WireError::Length { got: payload.len(), expected });
    }
    *action = if dim > 0 {
        let mut a = ActionData { discrete: h.discrete, dim: dim as u32, continuous: [0.0; MAX_ACTION_DIM] };
        for (c, &x) in a.continuous.iter_mut().zip(&payload[..dim]) {
            *c = x as f32;
        }
        a
    } else {
        ActionData { discrete: h.discrete, ..ActionData::NONE }
    };
    let read = |at: usize| {
        let mut probs = [0.0; MAX_GOALS];
        probs[..n_goals].copy_from_slice(&payload[at..at + n_goals]);
        WireBelief { n_goals: n_goals as u32, valid: 1, probs }
    };
    let mut at = dim;
    report.header = h.header;
    report.shaped_reward = h.shaped_reward;
    report.legibility_gain = h.legibility_gain;
    for (j, b) in report.beliefs.iter_mut().enumerate() {
        *b = if h.belief_mask & (1 << j) != 0 {
            at += n_goals;
            read(at - n_goals)
        } else {
            WireBelief::ABSENT
        };
    }
    report.estimate = if h.estimate_valid != 0 { read(at) } else { WireBelief::ABSENT };
    Ok(())
}

/// The env-server's announcement at connect (`spec` service): the spec every agent builds
/// itself from, as bincode bytes (JSON has no infinite bounds).
pub fn encode_spec(spec: &EnvSpec) -> Vec<u8> {
    bincode::serialize(spec).expect("a spec serialises")
}

/// Read an announced spec, checking what an agent would otherwise index out of range.
pub fn decode_spec(bytes: &[u8]) -> Result<EnvSpec, WireError> {
    let spec: EnvSpec = bincode::deserialize(bytes).map_err(|e| WireError::Field(format!("announced spec: {e}")))?;
    WireLayout::check_bounds(&spec)?;
    let n = spec.n_agents();
    let bad_edge = spec.recognition.iter().any(|&(o, t)| o >= n || t >= n)
        || spec.observes.len() != n
        || spec.observes.iter().flatten().any(|&j| j >= n);
    if bad_edge {
        return Err(WireError::Field("announced spec names an agent it does not have".into()));
    }
    if let Some(t) = &spec.goal_values {
        if !t.is_consistent()
            || t.n_cells != spec.n_cells
            || t.n_goals != spec.n_goals()
            || t.n_actions != spec.n_actions()
        {
            return Err(WireError::Field("announced goal table does not match the spec".into()));
        }
    }
    Ok(spec)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{AgentSpec, Role, Space};

    fn spec(action: Space) -> EnvSpec {
        let agent = |name: &str, role| AgentSpec {
            name: name.into(),
            role,
            observation: Space::Box { low: f32::NEG_INFINITY, high: f32::INFINITY, shape: 3 },
            action: action.clone(),
        };
        EnvSpec {
            domain: "test".into(),
            agents: vec![agent("a", Role::Leader), agent("b", Role::Follower), agent("c", Role::Follower)],
            goal_names: vec!["0".into(), "1".into()],
            recognition: vec![(1, 0), (2, 1)],
            observes: vec![vec![], vec![0], vec![1]],
            n_cells: 0,
            max_steps: 9,
            goal_values: None,
        }
    }

    fn observation(actions: [ActionData; 3]) -> Observation {
        let mut o = Observation::empty(2, 3);
        o.header = MessageHeader { episode: 4, step: 5, agent: 2 };
        o.flags = FLAG_TERMINATED | FLAG_SUCCESS;
        o.reward = -0.25;
        o.n_features = 3;
        o.features[..3].copy_from_slice(&[0.5, -1.5, f32::MAX]);
        o.last_actions[..3].copy_from_slice(&actions);
        o.revealed_goals[..3].copy_from_slice(&[1, NO_GOAL, 0]);
        o
    }

    fn round_trip(spec: &EnvSpec, o: &Observation) -> Observation {
        let layout = WireLayout::of(spec);
        let mut payload = vec![0.0; o.encoded_len(&layout)];
        assert_eq!(payload.len(), layout.obs_len[2]);
        let h = o.encode(&layout, &mut payload);
        let mut back = Observation::default();
        back.decode(&h, &payload).unwrap();
        back
    }

    #[test]
    fn observations_survive_the_wire_discrete_and_continuous() {
        let s = spec(Space::Discrete { n: 5 });
        let o = observation([ActionData::NONE, ActionData::discrete(4), ActionData::discrete(0)]);
        assert_eq!(round_trip(&s, &o), o);
        let s = spec(Space::Box { low: 0.0, high: 1.0, shape: 5 });
        let c = ActionData::continuous(&[0.0, 0.1, 0.2, 0.3, 1.0]);
        let o = observation([c, ActionData::NONE, c]);
        assert_eq!(round_trip(&s, &o), o);
    }

    #[test]
    fn a_malformed_observation_is_refused() {
        let s = spec(Space::Discrete { n: 5 });
        let layout = WireLayout::of(&s);
        let o = observation([ActionData::discrete(1); 3]);
        let mut payload = vec![0.0; o.encoded_len(&layout)];
        let h = o.encode(&layout, &mut payload);
        let mut back = Observation::default();
        assert_eq!(back.decode(&h, &payload[1..]), Err(WireError::Length { got: 8, expected: 9 }));
        payload[3] = 1.5; // agent 0's last action
        assert!(matches!(back.decode(&h, &payload), Err(WireError::Field(m)) if m.contains("agent 0")));
        let wide = ObsHeader { n_agents: 99, ..h };
        assert!(back.decode(&wide, &payload).is_err());
    }

    #[test]
    fn step_messages_survive_the_wire_and_bad_lengths_are_refused() {
        let b = Belief::from_probs(&[0.25, 0.75]).unwrap();
        let mut r = StepReport::empty(1);
        r.shaped_reward = -1.5;
        r.legibility_gain = 0.125;
        r.beliefs[0] = WireBelief::from(&b);
        r.beliefs[2] = WireBelief::from(&Belief::uniform(2));
        r.estimate = WireBelief::from(&b);
        let header = MessageHeader { episode: 3, step: 1, agent: 1 };
        for action in [ActionData::discrete(2), ActionData::continuous(&[0.5, 0.25])] {
            let mut payload = vec![0.0; step_len(&action, &r, 2)];
            assert_eq!(payload.len(), action.dim as usize + 6);
            let h = encode_step(header, &action, &r, 2, &mut payload);
            let (mut a, mut back) = (ActionData::NONE, StepReport::empty(0));
            decode_step(&h, &payload, &mut a, &mut back).unwrap();
            r.header = header;
            assert_eq!((a, back), (action, r));
            assert!(decode_step(&h, &payload[1..], &mut a, &mut back).is_err());
            let masked = StepHeader { belief_mask: 1 << MAX_AGENTS, ..h };
            assert!(decode_step(&masked, &payload, &mut a, &mut back).is_err());
        }
    }

    #[test]
    fn the_announced_spec_round_trips_and_is_checked() {
        let s = spec(Space::Box { low: -1.0, high: 1.0, shape: 2 });
        assert_eq!(decode_spec(&encode_spec(&s)).unwrap(), s);
        let mut bad = s.clone();
        bad.observes[2] = vec![7];
        assert!(decode_spec(&encode_spec(&bad)).is_err());
        assert!(decode_spec(b"not a spec").is_err());
        let layout = WireLayout::of(&s);
        assert_eq!((layout.action_width, layout.continuous_mask), (2, 0b111));
        assert_eq!(layout.obs_len, vec![3 + 3 * 2 + 3; 3]);
    }
}
