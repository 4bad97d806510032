//! What a learner is configured by: which one trains an agent ([`Algorithm`]) and the tabular
//! learners' hyperparameters ([`LearnerConfig`], the `[learner]` table). The neural learners'
//! tables (`[dqn]`, `[ddpg]`, `[td3]`, `[lstm]`) are `crate::neural`'s, the baselines'
//! `crate::marl`'s. Their keys: docs/config.md.

use serde::{Deserialize, Serialize};

/// The learner that trains an agent's policy: the first of a method's three choices (learner,
/// recognizer, shaping).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algorithm {
    /// Tabular Q-learning (the maze).
    QLearning,
    /// Tabular SARSA (the maze).
    Sarsa,
    /// No learner: Simple Navigation's one-step lookahead (see [`Method::Scripted`]).
    Scripted,
    /// DQN (discrete actions; both domains), `[dqn]`.
    Dqn,
    /// DDPG (continuous actions; Simple Navigation), `[ddpg]`.
    Ddpg,
    /// TD3 (continuous actions; Simple Navigation), `[td3]`.
    Td3,
    /// Independent DQN learners with EPyMARL's `iql` defaults, one shared network, trained
    /// jointly in one process (`[marl]`; Simple Navigation's `iql`).
    Iql,
    /// VDN, `[marl]` (the centralized baselines below train in one process: docs/baselines.md).
    Vdn,
    /// QMIX, `[marl]`.
    Qmix,
    /// QTRAN-base, `[marl]`.
    QtranBase,
    /// QTRAN-alt, `[marl]`.
    QtranAlt,
    /// MAVEN, `[marl]`.
    Maven,
    /// Central-V (EPyMARL `maa2c`), `[central_v]`.
    CentralV,
    /// MAPPO (EPyMARL `mappo`: PPO with a centralized state critic), `[ppo]`.
    Mappo,
    /// IPPO (EPyMARL `ippo`: PPO with each agent's own critic input), `[ppo]`.
    Ippo,
    /// MADDPG, `[maddpg]`.
    Maddpg,
    /// MATD3, `[maddpg]`.
    Matd3,
}

impl Algorithm {
    pub const ALL: [Algorithm; 17] = [
        Algorithm::QLearning,
        Algorithm::Sarsa,
        Algorithm::Scripted,
        Algorithm::Dqn,
        Algorithm::Ddpg,
        Algorithm::Td3,
        Algorithm::Iql,
        Algorithm::Vdn,
        Algorithm::Qmix,
        Algorithm::QtranBase,
        Algorithm::QtranAlt,
        Algorithm::Maven,
        Algorithm::CentralV,
        Algorithm::Mappo,
        Algorithm::Ippo,
        Algorithm::Maddpg,
        Algorithm::Matd3,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Algorithm::QLearning => "q-learning",
            Algorithm::Sarsa => "sarsa",
            Algorithm::Scripted => "scripted",
            Algorithm::Dqn => "dqn",
            Algorithm::Ddpg => "ddpg",
            Algorithm::Td3 => "td3",
            Algorithm::Iql => "iql",
            Algorithm::Vdn => "vdn",
            Algorithm::Qmix => "qmix",
            Algorithm::QtranBase => "qtran-base",
            Algorithm::QtranAlt => "qtran-alt",
            Algorithm::Maven => "maven",
            Algorithm::CentralV => "central-v",
            Algorithm::Mappo => "mappo",
            Algorithm::Ippo => "ippo",
            Algorithm::Maddpg => "maddpg",
            Algorithm::Matd3 => "matd3",
        }
    }

    /// Whether it is a centralized-training baseline: one joint trainer for all agents, fed
    /// with joint transitions and the environment's `state()`, in one process.
    pub fn is_joint(self) -> bool {
        matches!(
            self,
            Algorithm::Iql
                | Algorithm::Vdn
                | Algorithm::Qmix
                | Algorithm::QtranBase
                | Algorithm::QtranAlt
                | Algorithm::Maven
                | Algorithm::CentralV
                | Algorithm::Mappo
                | Algorithm::Ippo
                | Algorithm::Maddpg
                | Algorithm::Matd3
        )
    }

    /// Whether it trains a neural network per agent (the MAAL learners).
    /// The config section of its hyperparameters (`None`: the tabular learners', `[learner]`,
    /// and the scripted agents, which have none).
    pub fn section(self) -> Option<&'static str> {
        match self {
            Algorithm::QLearning | Algorithm::Sarsa | Algorithm::Scripted => None,
            Algorithm::Dqn => Some("dqn"),
            Algorithm::Ddpg => Some("ddpg"),
            Algorithm::Td3 => Some("td3"),
            Algorithm::Iql
            | Algorithm::Vdn
            | Algorithm::Qmix
            | Algorithm::QtranBase
            | Algorithm::QtranAlt
            | Algorithm::Maven => Some("marl"),
            Algorithm::CentralV => Some("central_v"),
            Algorithm::Mappo | Algorithm::Ippo => Some("ppo"),
            Algorithm::Maddpg | Algorithm::Matd3 => Some("maddpg"),
        }
    }

    pub fn is_neural(self) -> bool {
        matches!(self, Algorithm::Dqn | Algorithm::Ddpg | Algorithm::Td3)
    }

    /// The action space it needs: `Some(true)` continuous, `Some(false)` discrete, `None` either.
    pub fn continuous_actions(self) -> Option<bool> {
        match self {
            // MADDPG's Gumbel-softmax actions are MPE's continuous action vector (openai/maddpg)
            Algorithm::Ddpg | Algorithm::Td3 | Algorithm::Maddpg | Algorithm::Matd3 => Some(true),
            Algorithm::Dqn
            | Algorithm::QLearning
            | Algorithm::Sarsa
            | Algorithm::Iql
            | Algorithm::Vdn
            | Algorithm::Qmix
            | Algorithm::QtranBase
            | Algorithm::QtranAlt
            | Algorithm::Maven
            | Algorithm::CentralV
            | Algorithm::Mappo
            | Algorithm::Ippo => Some(false),
            Algorithm::Scripted => None,
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }

    /// Whether it learns a tabular Q-function (the maze's learners).
    pub fn is_tabular(self) -> bool {
        matches!(self, Algorithm::QLearning | Algorithm::Sarsa)
    }
}

/// Tabular learner hyperparameters (shared by Q-learning and SARSA).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnerConfig {
    /// Step size alpha (at the first episode).
    pub alpha: f64,
    /// Step size at the last episode: alpha falls linearly from `alpha` to `alpha_end` over
    /// the run (`None` keeps it constant).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alpha_end: Option<f64>,
    /// Discount gamma.
    pub gamma: f64,
    /// Exploration rate at the first episode.
    pub epsilon_start: f64,
    /// Exploration rate after the decay.
    pub epsilon_end: f64,
    /// Fraction of the run's episodes over which epsilon decays linearly.
    pub epsilon_decay_fraction: f64,
    /// Initial value of every Q entry. Optimistic (the success reward) by default: with a move
    /// cost and a reward only when the whole team arrives, a zero-initialised table learns to
    /// stand still before random exploration ever finds the team's success.
    pub initial_q: f64,
    /// At the episode's end, replay its transitions once more from the last to the first
    /// (tabular learners): a success reaches the episode's first state in one pass, where
    /// one-step updates move it back one state per visit.
    pub backward_replay: bool,
    /// At the episode's end, a follower also learns from its transitions relabelled with the
    /// revealed goal as its predicted goal: what to do when its prediction is right, from
    /// every episode, right or wrong. Tabular learners whose policy sees the prediction only
    /// (under `iql` there is nothing to relabel, and it does nothing).
    pub hindsight: bool,
    /// A follower whose policy sees its prediction learns its values in two parts: a
    /// goal-blind table over the joint cells (what `iql`'s follower learns) and a table over
    /// the joint cells and the prediction; it acts on their sum and each TD step moves both by
    /// half. What it learns about following the leader then holds under every prediction,
    /// where separate tables per prediction left a goal that had never succeeded to values
    /// learned from its failures alone (issue 31; docs/design.md, "The follower's values").
    /// `false` is one table over joint cells and prediction.
    pub shared_values: bool,
}

impl Default for LearnerConfig {
    fn default() -> Self {
        // alpha 0.5 -> 0.05, epsilon over 20% of the run, hindsight: issue 10's ablation
        // (experiments/maze-ablation.toml, experiments/RESULTS.md); the paper's learner was
        // alpha 0.1 constant and epsilon over half the run. Backward replay and shared values:
        // issue 31's ablation on generated mazes (experiments/mazes-ablation-31.toml)
        LearnerConfig {
            alpha: 0.5,
            alpha_end: Some(0.05),
            gamma: 0.95,
            epsilon_start: 1.0,
            epsilon_end: 0.01,
            epsilon_decay_fraction: 0.2,
            initial_q: 1.0,
            backward_replay: true,
            hindsight: true,
            shared_values: true,
        }
    }
}

impl LearnerConfig {
    /// The `[learner]` values that cannot be used, as the message naming the key.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(format!("learner.alpha must be in (0, 1], got {}", self.alpha));
        }
        if let Some(a) = self.alpha_end {
            if !(a > 0.0 && a <= 1.0) {
                return Err(format!("learner.alpha_end must be in (0, 1], got {a}"));
            }
        }
        if !self.initial_q.is_finite() {
            return Err(format!("learner.initial_q must be a number, got {}", self.initial_q));
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return Err(format!("learner.gamma must be in [0, 1], got {}", self.gamma));
        }
        for (k, v) in [
            ("learner.epsilon_start", self.epsilon_start),
            ("learner.epsilon_end", self.epsilon_end),
            ("learner.epsilon_decay_fraction", self.epsilon_decay_fraction),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{k} must be in [0, 1], got {v}"));
            }
        }
        Ok(())
    }
}
