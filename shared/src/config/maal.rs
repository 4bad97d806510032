//! What MAAL itself is configured by: how `P^i` is obtained ([`PiMode`], Eq. p),
//! which plan recognizer `I^i` uses ([`RecognizerKind`]), and the `--method` shorthand
//! ([`Method`]) that stands for a learner, a recognizer, whether the recognised goal enters the
//! policy's input and whether the legibility reward is on. Their keys: docs/config.md.

use serde::{Deserialize, Serialize};

use super::*;

/// How the leader's `P^i` (the observers' belief about its goal) is obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PiMode {
    /// The observers' actual beliefs (a direct read in one process, a query across processes).
    Centralized,
    /// Decentralized: the leader runs the observers' Bayesian update with its own softmax policy
    /// as their model `pi_hat`.
    ObserverModel,
    /// Decentralized: the leader infers the observers' beliefs from their moves, with a
    /// goal-directed Boltzmann model of each observer.
    ActionInference,
}

impl PiMode {
    pub const ALL: [PiMode; 3] = [PiMode::Centralized, PiMode::ObserverModel, PiMode::ActionInference];

    pub fn name(self) -> &'static str {
        match self {
            PiMode::Centralized => "centralized",
            PiMode::ObserverModel => "observer-model",
            PiMode::ActionInference => "action-inference",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// How an observer recognises another agent's goal: the second choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RecognizerKind {
    /// Dirichlet counts of the observed agent's actions per (cell, goal), learnt from revealed
    /// goals (the maze).
    Dirichlet,
    /// A goal-directed Boltzmann model of the observed agent's moves (Simple Navigation).
    Boltzmann,
    /// An LSTM shared by the landmarks over the observed agent's moves relative to each,
    /// trained on revealed goals (Simple Navigation, the paper's recognizer), `[lstm]`.
    Lstm,
}

impl RecognizerKind {
    pub const ALL: [RecognizerKind; 3] = [RecognizerKind::Dirichlet, RecognizerKind::Boltzmann, RecognizerKind::Lstm];

    pub fn name(self) -> &'static str {
        match self {
            RecognizerKind::Dirichlet => "dirichlet",
            RecognizerKind::Boltzmann => "boltzmann",
            RecognizerKind::Lstm => "lstm",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// A method by its shorthand name (the `--method` flag and `method` key): each stands for a
/// learner, a recognizer, whether the recognised goal enters the policy's input, and whether
/// the legibility reward is on (the shaping's `beta` and `pi` are their own keys).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Independent Q-learners: the follower's policy sees only the state, no recognised goal.
    Iql,
    /// Q-learning with plan recognition, beta = 0.
    Ql,
    /// Q-learning with plan recognition and the legibility reward.
    QlMaal,
    /// SARSA with plan recognition and the legibility reward.
    SarsaMaal,
    /// Simple Navigation without a learner: each agent takes the discrete move with the best
    /// one-step shaped reward (progress to its goal around the obstacles plus beta times the
    /// predicted KLG); a follower drives to its predicted target, and while undecided to its
    /// best guess (the landmarks weighted by its belief).
    Scripted,
    /// DQN with plan recognition, beta = 0 (both domains).
    Dqn,
    /// DQN with plan recognition and the legibility reward (both domains).
    DqnMaal,
    /// DDPG with plan recognition, beta = 0 (Simple Navigation, continuous actions).
    Ddpg,
    DdpgMaal,
    /// TD3 with plan recognition, beta = 0 (Simple Navigation, continuous actions).
    Td3,
    Td3Maal,
    /// The paper's MARL baselines (no recognition, no legibility reward; both domains; one
    /// process): VDN, QMIX, QTRAN-base, QTRAN-alt, MAVEN, Central-V, MADDPG, MATD3.
    Vdn,
    Qmix,
    QtranBase,
    QtranAlt,
    Maven,
    CentralV,
    /// MAPPO and IPPO (EPyMARL's PPO baselines; no recognition either).
    Mappo,
    Ippo,
    Maddpg,
    Matd3,
}

impl Method {
    pub const ALL: [Method; 21] = [
        Method::Iql,
        Method::Ql,
        Method::QlMaal,
        Method::SarsaMaal,
        Method::Scripted,
        Method::Dqn,
        Method::DqnMaal,
        Method::Ddpg,
        Method::DdpgMaal,
        Method::Td3,
        Method::Td3Maal,
        Method::Vdn,
        Method::Qmix,
        Method::QtranBase,
        Method::QtranAlt,
        Method::Maven,
        Method::CentralV,
        Method::Mappo,
        Method::Ippo,
        Method::Maddpg,
        Method::Matd3,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Method::Iql => "iql",
            Method::Ql => "ql",
            Method::QlMaal => "ql-maal",
            Method::SarsaMaal => "sarsa-maal",
            Method::Scripted => "scripted",
            Method::Dqn => "dqn",
            Method::DqnMaal => "dqn-maal",
            Method::Ddpg => "ddpg",
            Method::DdpgMaal => "ddpg-maal",
            Method::Td3 => "td3",
            Method::Td3Maal => "td3-maal",
            Method::Vdn => "vdn",
            Method::Qmix => "qmix",
            Method::QtranBase => "qtran-base",
            Method::QtranAlt => "qtran-alt",
            Method::Maven => "maven",
            Method::CentralV => "central-v",
            Method::Mappo => "mappo",
            Method::Ippo => "ippo",
            Method::Maddpg => "maddpg",
            Method::Matd3 => "matd3",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }

    /// Whether the method shapes the reward with KLG.
    pub fn is_maal(self) -> bool {
        matches!(
            self,
            Method::QlMaal
                | Method::SarsaMaal
                | Method::Scripted
                | Method::DqnMaal
                | Method::DdpgMaal
                | Method::Td3Maal
        )
    }

    /// The shorthand for these choices on `env`, if there is one (`ql` and `ql-maal` differ by
    /// beta).
    pub fn of_parts(parts: (Algorithm, RecognizerKind, bool), beta: f64, env: EnvKind) -> Option<Method> {
        Self::ALL.into_iter().find(|m| m.parts(env) == parts && (*m == Method::Scripted || m.is_maal() == (beta > 0.0)))
    }

    /// The learner, the recognizer (the domain's for that learner), and whether the recognised
    /// goal enters the policy's input.
    pub fn parts(self, env: EnvKind) -> (Algorithm, RecognizerKind, bool) {
        let (a, p) = match self {
            // tabular on the maze, the neural IQL baseline on Simple Navigation
            Method::Iql if env == EnvKind::Maze => (Algorithm::QLearning, false),
            Method::Iql => (Algorithm::Iql, false),
            Method::Vdn => (Algorithm::Vdn, false),
            Method::Qmix => (Algorithm::Qmix, false),
            Method::QtranBase => (Algorithm::QtranBase, false),
            Method::QtranAlt => (Algorithm::QtranAlt, false),
            Method::Maven => (Algorithm::Maven, false),
            Method::CentralV => (Algorithm::CentralV, false),
            Method::Mappo => (Algorithm::Mappo, false),
            Method::Ippo => (Algorithm::Ippo, false),
            Method::Maddpg => (Algorithm::Maddpg, false),
            Method::Matd3 => (Algorithm::Matd3, false),
            Method::Ql | Method::QlMaal => (Algorithm::QLearning, true),
            Method::SarsaMaal => (Algorithm::Sarsa, true),
            Method::Scripted => (Algorithm::Scripted, true),
            Method::Dqn | Method::DqnMaal => (Algorithm::Dqn, true),
            Method::Ddpg | Method::DdpgMaal => (Algorithm::Ddpg, true),
            Method::Td3 | Method::Td3Maal => (Algorithm::Td3, true),
        };
        (a, env.default_recognizer(a), p)
    }
}
