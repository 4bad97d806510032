//! The resolved configuration of a training run: everything a run is a function of, besides the
//! maze file's contents. Written to `config.toml` in the run directory, read back on resume.
//! Every field has a documented default so that `maal train` with no flags does something sane.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use crate::marl::{CentralVConfig, MaddpgConfig, MarlConfig, PpoConfig};

pub use crate::neural::{DqnConfig, LstmConfig, PolicyInput, Td3Config};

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

/// The maze's reward and time rules.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MazeRules {
    /// Episode truncation.
    pub max_steps: u32,
    /// Cost of each move (not stay, not while on an exit). The paper states -0.1; in a maze this
    /// size that makes the follower's long routes worth less than standing still, so the default
    /// is -0.01.
    pub move_cost: f64,
    /// Reward of every agent when all stand on the leader's goal.
    pub success_reward: f64,
    /// Reward of every agent when any agent stands on another exit.
    pub failure_reward: f64,
}

impl Default for MazeRules {
    fn default() -> Self {
        MazeRules { max_steps: 50, move_cost: -0.01, success_reward: 1.0, failure_reward: 0.0 }
    }
}

/// Which domain a run is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EnvKind {
    /// The Lead-Follow Maze (`maze`, `followers` and `[rules]` configure it).
    Maze,
    /// The paper's particle domain on PettingZoo's MPE physics (the other `[env]` fields).
    SimpleNavigation,
    /// PettingZoo's `simple_spread_v3` (N agents cover N landmarks; `env.agents`,
    /// `env.max_steps`, `env.continuous`): no private goals, so only the MARL baselines run
    /// on it; the field's standard small cooperative check.
    SimpleSpread,
    /// Gymnasium's `CartPole-v1`, one agent, discrete actions (`dqn`): a known-solvable check
    /// of the learners (docs/control.md). No goals, so no recognition and no legibility reward.
    Cartpole,
    /// Gymnasium's `Pendulum-v1`, one agent, one continuous torque (`ddpg`, `td3`).
    Pendulum,
}

impl EnvKind {
    pub const ALL: [EnvKind; 5] =
        [EnvKind::Maze, EnvKind::SimpleNavigation, EnvKind::SimpleSpread, EnvKind::Cartpole, EnvKind::Pendulum];

    /// One agent and no goals: Gymnasium's classic-control checks.
    pub fn is_control(self) -> bool {
        matches!(self, EnvKind::Cartpole | EnvKind::Pendulum)
    }

    /// The learners a control domain runs (its action space's), `None` for the others.
    pub fn control_learners(self) -> Option<&'static [Algorithm]> {
        match self {
            EnvKind::Cartpole => Some(&[Algorithm::Dqn]),
            EnvKind::Pendulum => Some(&[Algorithm::Ddpg, Algorithm::Td3]),
            _ => None,
        }
    }

    /// The method a run on this domain gets when none is named and the config's learner does
    /// not run here (Simple Navigation: the scripted agents; simple-spread: iql; the control
    /// domains: dqn and td3); `None` for the maze, whose learners are the defaults.
    pub fn default_method(self, algorithm: Algorithm) -> Option<Method> {
        match self {
            EnvKind::Maze => None,
            EnvKind::SimpleNavigation => algorithm.is_tabular().then_some(Method::Scripted),
            EnvKind::SimpleSpread => (!algorithm.is_joint()).then_some(Method::Iql),
            EnvKind::Cartpole => (algorithm != Algorithm::Dqn).then_some(Method::Dqn),
            EnvKind::Pendulum => (!matches!(algorithm, Algorithm::Ddpg | Algorithm::Td3)).then_some(Method::Td3),
        }
    }

    /// The recognizer this domain gives `algorithm` unless told otherwise: the maze's Dirichlet
    /// counts; on Simple Navigation the Boltzmann model, for the scripted agents (their lookahead
    /// predicts KLG with it) and, since issue 26, for the neural learners too: the paper's LSTM
    /// (`recognizer = "lstm"`) reads the learned leader better but costs 3.5 times the wall
    /// time (docs/simple-navigation.md).
    pub fn default_recognizer(self, algorithm: Algorithm) -> RecognizerKind {
        match self {
            EnvKind::Maze => RecognizerKind::Dirichlet,
            EnvKind::SimpleNavigation if algorithm.is_neural() => NEURAL_NAV_RECOGNIZER,
            // one agent: nothing is recognised; the field keeps a value no code reads
            EnvKind::SimpleNavigation | EnvKind::SimpleSpread | EnvKind::Cartpole | EnvKind::Pendulum => {
                RecognizerKind::Boltzmann
            }
        }
    }

    /// The recognizers this domain offers `algorithm`.
    pub fn recognizers(self, algorithm: Algorithm) -> &'static [RecognizerKind] {
        match self {
            EnvKind::Maze => &[RecognizerKind::Dirichlet],
            EnvKind::SimpleNavigation if algorithm.is_neural() => NEURAL_NAV_RECOGNIZERS,
            EnvKind::SimpleNavigation | EnvKind::SimpleSpread | EnvKind::Cartpole | EnvKind::Pendulum => {
                &[RecognizerKind::Boltzmann]
            }
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            EnvKind::Maze => "maze",
            EnvKind::SimpleNavigation => "simple-navigation",
            EnvKind::SimpleSpread => "simple-spread",
            EnvKind::Cartpole => "cartpole",
            EnvKind::Pendulum => "pendulum",
        }
    }
}

/// When a Simple Navigation team succeeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SuccessRule {
    /// Every agent has touched the target by the last step (the default since issue 26: the
    /// oracle team meets it in nearly every episode).
    Reached,
    /// Every agent touches the target at the last step (before issue 26: three agents of
    /// radius 0.15 push each other off a point, so even the oracle team rarely meets it).
    AtEnd,
}

/// What each Simple Navigation agent is rewarded with at a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NavReward {
    /// Its own distance to the target, `-|p_i - p_target|` (the default since issue 26). The
    /// mean over the agents is the team reward, so the score is the same under both.
    Own,
    /// The team's, `-(1/n) sum_j |p_j - p_target|`, the same for every agent (before issue 26:
    /// independent learners could not tell their own part of it, docs/simple-navigation.md).
    Team,
}

/// What each simple-spread agent is rewarded with at a step (`env.spread_reward`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SpreadReward {
    /// PettingZoo's `simple_spread_v3`: `0.5 * global + 0.5 * local_i`, where `global` is
    /// minus the sum over landmarks of the nearest agent's distance and `local_i` is minus the
    /// number of other agents touching agent `i`.
    Pettingzoo,
    /// The original MPE's (`world.collaborative`, the environment the EPyMARL benchmark ran):
    /// every agent receives the sum over agents `j` of `global - c_j`, where `c_j` counts the
    /// agents touching `j` including `j` itself (the original loop does not skip it), so
    /// `N * global - N - 2 * (touching pairs)` (docs/baselines.md, "The EPyMARL benchmark").
    MpeShared,
    /// A decoupled check, not MPE's: agent `i` gets minus its distance to landmark `i`, so each
    /// agent's task is to reach its own landmark and nobody's reward depends on the others. A
    /// team of learners that cannot learn this cannot learn Spread (RESULTS, issue 27).
    OwnLandmark,
}

/// What simple-spread's episode limit is to the learners (`env.time_limit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TimeLimit {
    /// The last step is truncated: learners bootstrap from the state it reaches (PettingZoo's
    /// `truncations`).
    #[default]
    Truncation,
    /// The last step terminates the episode: no bootstrap. EPyMARL's `gymma` wrapper as the
    /// benchmark's paper ran it (uoe-agents/epymarl @4bcbb1c, `src/envs/__init__.py`: `step`
    /// returns `all(done)` with an empty info, so the episode runner never sees
    /// `episode_limit`).
    Termination,
}

/// The order of a particle step's integration (`env.integration`): the one thing in which
/// PettingZoo's MPE and the original MPE step differently (docs/mpe-physics.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Integration {
    /// PettingZoo 1.24.3 (`mpe/_mpe_utils/core.py`, `integrate_state`): `p += v dt` with the
    /// old velocity, then `v = (1 - damping) v + (f / m) dt`, so an action moves an agent from
    /// the step after next. The default: the domain is trace-checked against it.
    #[default]
    Pettingzoo,
    /// The original MPE (openai/multiagent-particle-envs @72b8d73 and semitable's fork @7db1746,
    /// `multiagent/core.py`, the environment the EPyMARL benchmark's paper ran): the velocity
    /// first, then `p += v dt` with the new velocity, so an action moves an agent at once.
    Mpe,
}

/// Simple Navigation's recognizer for neural learners unless told otherwise.
const NEURAL_NAV_RECOGNIZER: RecognizerKind = RecognizerKind::Boltzmann;
const NEURAL_NAV_RECOGNIZERS: &[RecognizerKind] = &[RecognizerKind::Lstm, RecognizerKind::Boltzmann];

/// `[env]`: the domain, and every constant of Simple Navigation (ignored by the maze).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    pub kind: EnvKind,
    /// Number of agents (agent1 is the leader, told the target).
    pub agents: usize,
    /// Number of landmarks; one of them is the episode's target.
    pub landmarks: usize,
    /// Number of immovable circular obstacles.
    pub obstacles: usize,
    /// Agent radius (MPE's `simple_spread`: 0.15).
    pub agent_radius: f64,
    /// Landmark radius (MPE: 0.05; landmarks do not collide).
    pub landmark_radius: f64,
    pub obstacle_radius: f64,
    /// Everything is placed uniformly in [-arena, arena]^2.
    pub arena: f64,
    /// Truncation; unset, the domain's own ([`EnvConfig::max_steps`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<u32>,
    /// An agent touches the target within this distance (its radius plus the landmark's).
    pub touch_distance: f64,
    /// When a Simple Navigation episode succeeds (see [`SuccessRule`]).
    pub success: SuccessRule,
    /// Every agent is told the target, not only agent1: the oracle team that the success rule
    /// is calibrated on (docs/simple-navigation.md). Nothing is left to recognise.
    pub oracle: bool,
    /// Simple Navigation's reward (see [`NavReward`]).
    pub reward: NavReward,
    /// Agents push each other on contact (MPE's rule). Off by default since issue 26: the first
    /// agent on the target kept the others more than 0.2 from it (two discs of radius 0.15),
    /// so learned teams could not all touch it. Obstacles push agents either way.
    pub agent_contacts: bool,
    /// MPE's continuous actions (5 numbers in [0, 1]) instead of the 5 discrete moves.
    pub continuous: bool,
    /// simple-spread's reward (see [`SpreadReward`]).
    pub spread_reward: SpreadReward,
    /// The particle step's integration order (see [`Integration`]).
    pub integration: Integration,
    /// simple-spread's episode limit as a truncation or a termination (see [`TimeLimit`]).
    pub time_limit: TimeLimit,
    /// Concentration `kappa` of the goal-directed Boltzmann recognizer:
    /// `p(a | s, g) ∝ exp(kappa * cos angle(force of a, direction to g))`.
    pub kappa: f64,
    /// Who observes whom (`agentK` names). Observing an agent means seeing its relative
    /// position, velocity and last action; a follower recognises the agents it observes.
    /// Empty: the paper's chain (agent1 observes all others, agentK observes agent(K-1)).
    pub observes: std::collections::BTreeMap<String, Vec<String>>,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            kind: EnvKind::Maze,
            agents: 3,
            landmarks: 6,
            obstacles: 3,
            agent_radius: 0.15,
            landmark_radius: 0.05,
            obstacle_radius: 0.2,
            arena: 1.0,
            max_steps: None,
            touch_distance: 0.2,
            success: SuccessRule::Reached,
            oracle: false,
            reward: NavReward::Own,
            agent_contacts: false,
            continuous: false,
            spread_reward: SpreadReward::Pettingzoo,
            integration: Integration::Pettingzoo,
            time_limit: TimeLimit::Truncation,
            kappa: 2.0,
            observes: Default::default(),
        }
    }
}

/// simple-spread's episode length: MPE's `max_cycles` (25), as the EPyMARL benchmark runs it.
pub const SPREAD_MAX_STEPS: u32 = 25;

/// Simple Navigation's episode length: 40 steps, not `simple_spread`'s 25. With the five
/// discrete moves (axis-aligned pushes) a diagonal crossing of the arena takes about 23
/// steps, so at 25 the oracle team (everyone told the target) reached it in 85.9% of episodes,
/// at 40 in 97.5% (experiments/navigation-success.toml, docs/simple-navigation.md).
pub const NAVIGATION_MAX_STEPS: u32 = 40;

/// The domains that read top-level key `key`, or `None` for a key every domain reads. A key of
/// another domain is left out of a run's config.toml and refused in a user's file.
pub fn key_domains(key: &str) -> Option<&'static [EnvKind]> {
    match key {
        "maze"
        | "followers"
        | "rules"
        | "learner"
        | "recognizer_prior"
        | "recognizer_decay"
        | "observer_model_temperature"
        | "action_inference_temperature" => Some(&[EnvKind::Maze]),
        "policy_input" | "lstm" => Some(&[EnvKind::SimpleNavigation]),
        _ => None,
    }
}

/// The domains that read `[env]` key `key` (`kind`: every one).
pub fn env_key_domains(key: &str) -> Option<&'static [EnvKind]> {
    match key {
        "kind" => None,
        "agents" | "continuous" | "max_steps" | "integration" => {
            Some(&[EnvKind::SimpleNavigation, EnvKind::SimpleSpread])
        }
        "spread_reward" | "time_limit" => Some(&[EnvKind::SimpleSpread]),
        _ => Some(&[EnvKind::SimpleNavigation]),
    }
}

impl EnvKind {
    /// Whether this domain reads `[env]` key `key`.
    pub fn reads_env(self, key: &str) -> bool {
        env_key_domains(key).is_none_or(|d| d.contains(&self))
    }
}

impl EnvConfig {
    /// The episode length: `max_steps` when set, else the domain's own
    /// ([`NAVIGATION_MAX_STEPS`], [`SPREAD_MAX_STEPS`]).
    pub fn max_steps(&self) -> u32 {
        self.max_steps.unwrap_or(match self.kind {
            EnvKind::SimpleNavigation => NAVIGATION_MAX_STEPS,
            _ => SPREAD_MAX_STEPS,
        })
    }

    /// The name of agent `i` (0-based) in Simple Navigation: `agent1`, `agent2`, ...
    pub fn agent_name(i: usize) -> String {
        format!("agent{}", i + 1)
    }

    /// `observes[i]`: the agents agent `i` observes, ascending; the config's graph or the chain.
    pub fn observation_graph(&self) -> Result<Vec<Vec<usize>>, ConfigError> {
        let n = self.agents;
        if self.observes.is_empty() {
            return Ok((0..n).map(|i| if i == 0 { (1..n).collect() } else { vec![i - 1] }).collect());
        }
        let index = |name: &str| -> Result<usize, ConfigError> {
            (0..n).find(|&i| Self::agent_name(i) == name).ok_or_else(|| ConfigError::Field {
                key: format!("env.observes.{name}"),
                message: format!("no agent {name:?}: the agents are agent1..agent{n}"),
            })
        };
        let mut graph = vec![Vec::new(); n];
        for (who, seen) in &self.observes {
            let i = index(who)?;
            for s in seen {
                let j = index(s).map_err(|_| ConfigError::Field {
                    key: format!("env.observes.{who}"),
                    message: format!("{who} observes {s:?}, but the agents are agent1..agent{n}"),
                })?;
                if j == i {
                    return Err(ConfigError::Field {
                        key: format!("env.observes.{who}"),
                        message: format!("{who} observes itself"),
                    });
                }
                graph[i].push(j);
            }
            graph[i].sort_unstable();
            graph[i].dedup();
        }
        Ok(graph)
    }

    /// Check Simple Navigation's constants; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |key: &str, message: String| Err(ConfigError::Field { key: format!("env.{key}"), message });
        match self.kind {
            // Gymnasium's constants are the domain's own; `[env]` sets none of them
            EnvKind::Maze | EnvKind::Cartpole | EnvKind::Pendulum => return Ok(()),
            EnvKind::SimpleSpread => {
                // N agents, N landmarks; an observation of 4 + 2N + 4(N - 1) values
                if !(2..=crate::wire::MAX_AGENTS).contains(&self.agents) {
                    return bad(
                        "agents",
                        format!("must be between 2 and {}, got {}", crate::wire::MAX_AGENTS, self.agents),
                    );
                }
                if self.max_steps == Some(0) {
                    return bad("max_steps", "must be at least 1".into());
                }
                let only = "is Simple Navigation's; simple-spread keeps MPE's contacts and takes `spread_reward`";
                if self.reward != NavReward::Own {
                    return bad("reward", only.into());
                }
                if self.agent_contacts {
                    return bad("agent_contacts", only.into());
                }
                return Ok(());
            }
            EnvKind::SimpleNavigation => {}
        }
        if !(2..=crate::wire::MAX_AGENTS).contains(&self.agents) {
            return bad("agents", format!("must be between 2 and {}, got {}", crate::wire::MAX_AGENTS, self.agents));
        }
        if !(2..=crate::wire::MAX_GOALS).contains(&self.landmarks) {
            return bad(
                "landmarks",
                format!("must be between 2 and {}, got {}", crate::wire::MAX_GOALS, self.landmarks),
            );
        }
        for (k, v) in [
            ("agent_radius", self.agent_radius),
            ("landmark_radius", self.landmark_radius),
            ("obstacle_radius", self.obstacle_radius),
            ("arena", self.arena),
            ("touch_distance", self.touch_distance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(k, format!("must be a positive number, got {v}"));
            }
        }
        if !(self.kappa.is_finite() && self.kappa >= 0.0) {
            return bad("kappa", format!("must be a non-negative number, got {}", self.kappa));
        }
        if self.max_steps == Some(0) {
            return bad("max_steps", "must be at least 1".into());
        }
        // obstacles must leave room: their total area at most half the arena's
        let arena_area = 4.0 * self.arena * self.arena;
        let taken = self.obstacles as f64 * std::f64::consts::PI * (self.obstacle_radius + self.agent_radius).powi(2);
        if taken > 0.5 * arena_area || self.obstacle_radius + self.agent_radius >= self.arena {
            return bad(
                "obstacles",
                format!(
                    "{} obstacles of radius {} cannot be placed in [-{a}, {a}]^2 with room for agents of radius {}",
                    self.obstacles,
                    self.obstacle_radius,
                    self.agent_radius,
                    a = self.arena
                ),
            );
        }
        let graph = self.observation_graph()?;
        let obs_dim = 4 + 2 * (self.landmarks + self.obstacles) + graph.iter().map(|g| 6 * g.len()).max().unwrap_or(0);
        if obs_dim > crate::wire::MAX_FEATURES {
            return bad("observes", format!("observations of {obs_dim} values exceed {}", crate::wire::MAX_FEATURES));
        }
        Ok(())
    }
}

/// A full training configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// A free label (a sweep's variant name): `maal report` groups runs by it; it changes
    /// nothing in the run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tag: Option<String>,
    /// Shorthand for `algorithm`, `recognizer` and `recognition_in_policy` (and whether the
    /// legibility reward is on); absent when those were chosen one by one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub method: Option<Method>,
    /// The learner: q-learning, sarsa (the maze) or scripted (Simple Navigation).
    pub algorithm: Algorithm,
    /// The plan recognizer: dirichlet (the maze) or boltzmann (Simple Navigation).
    pub recognizer: RecognizerKind,
    /// Whether a follower's policy sees its recognised goal (`false` is `iql`).
    pub recognition_in_policy: bool,
    /// Legibility weight beta, the shaping (0 for `iql` and `ql`).
    pub beta: f64,
    /// How P^i is obtained, the shaping's other half.
    pub pi: PiMode,
    pub episodes: u64,
    pub seed: u64,
    /// The domain and its constants (`[env]`).
    pub env: EnvConfig,
    /// Maze file; `None` is the embedded default maze.
    pub maze: Option<PathBuf>,
    /// Number of followers placed on the maze's follower start; `None` keeps the maze's `F`s.
    pub followers: Option<usize>,
    pub rules: MazeRules,
    pub learner: LearnerConfig,
    /// Dirichlet prior (pseudo-count per action) of the recognizer's `pi_hat`.
    pub recognizer_prior: f64,
    /// Forgetting of the Dirichlet recognizer: at every revealed episode the counts so far are
    /// multiplied by `1 - recognizer_decay`, so `pi_hat` follows the observed agent's current
    /// policy (an effective memory of about `1 / recognizer_decay` episodes); 0 keeps all.
    pub recognizer_decay: f64,
    /// Softmax temperature of the leader's own policy in the `observer-model` estimator.
    pub observer_model_temperature: f64,
    /// Boltzmann temperature of the goal-directed observer model in `action-inference`.
    pub action_inference_temperature: f64,
    /// Below this largest belief entry a prediction is `undecided`.
    pub undecided_threshold: f64,
    /// Observer weights `w_ij` of Eq. p (normalised); empty means equal weights.
    pub observer_weights: Vec<f64>,
    /// Write a checkpoint every this many episodes (and always at the end).
    pub checkpoint_every: u64,
    /// Fraction of the last episodes over which the summary is computed.
    pub summary_window: f64,
    /// Run a block of greedy evaluation episodes (epsilon 0, no learning, no recognizer
    /// update; `eval.csv`) after every this many training episodes and at the end; 0 is off.
    /// Evaluation draws from its own generators (a MARL baseline's is played by a frozen copy
    /// of its trainer): it changes no training episode. Every domain.
    pub eval_every: u64,
    /// Episodes per evaluation block. The maze cycles through its exits as the goal, Simple
    /// Navigation through its landmarks as the target, so a multiple of their count weighs
    /// every goal alike.
    pub eval_episodes: u64,
    /// Write TensorBoard event files into the run's `tensorboard/` folder (the window means
    /// of `metrics.csv` and each evaluation block; see `maal_shared::tensorboard`). Does not
    /// change results.
    pub tensorboard: bool,
    /// Training episodes per TensorBoard point (their mean); 0 (the default) picks about 1,000
    /// points per run.
    pub tensorboard_every: u64,
    /// Seconds the env-server of a multi-process run waits for an agent's answer to one step
    /// before it names the agent as stopped or hung and the run stops, resumable (an agent
    /// waits half of it for an observer's belief, twice it for the env-server). Does not
    /// change results.
    pub step_timeout: f64,
    /// What a neural policy sees of its goal after its observation.
    pub policy_input: PolicyInput,
    /// DQN's hyperparameters (`algorithm = "dqn"`).
    pub dqn: DqnConfig,
    /// DDPG's (`algorithm = "ddpg"`; CleanRL's DDPG is TD3 without twin critics and smoothing).
    pub ddpg: Td3Config,
    /// TD3's (`algorithm = "td3"`).
    pub td3: Td3Config,
    /// The LSTM recognizer's (`recognizer = "lstm"`).
    pub lstm: LstmConfig,
    /// The value-decomposition baselines' (iql on Simple Navigation, vdn, qmix, qtran-base,
    /// qtran-alt, maven).
    pub marl: MarlConfig,
    /// Central-V's.
    pub central_v: CentralVConfig,
    /// MAPPO's and IPPO's.
    pub ppo: PpoConfig,
    /// MADDPG's and MATD3's.
    pub maddpg: MaddpgConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            tag: None,
            method: Some(Method::QlMaal),
            algorithm: Algorithm::QLearning,
            recognizer: RecognizerKind::Dirichlet,
            recognition_in_policy: true,
            beta: 0.01,
            pi: PiMode::ObserverModel,
            episodes: 250_000,
            seed: 0,
            env: EnvConfig::default(),
            maze: None,
            followers: None,
            rules: MazeRules::default(),
            learner: LearnerConfig::default(),
            recognizer_prior: 0.1,
            // issue 10's ablation: the follower's recognizer forgets the early, random leader
            recognizer_decay: 0.001,
            observer_model_temperature: 0.05,
            action_inference_temperature: 0.5,
            undecided_threshold: crate::belief::DEFAULT_UNDECIDED_THRESHOLD,
            observer_weights: Vec::new(),
            checkpoint_every: 50_000,
            summary_window: 0.1,
            eval_every: 0,
            eval_episodes: 20,
            tensorboard: true,
            tensorboard_every: 0,
            step_timeout: 30.0,
            policy_input: PolicyInput::Aim,
            dqn: DqnConfig::default(),
            ddpg: Td3Config::ddpg(),
            td3: Td3Config::default(),
            lstm: LstmConfig::default(),
            marl: MarlConfig::default(),
            central_v: CentralVConfig::default(),
            ppo: PpoConfig::default(),
            maddpg: MaddpgConfig::default(),
        }
    }
}

/// `MAAL_SMOKE_EPISODES`: the README check (`tools/check_readme.py`) sets it to run every
/// example in a smoke form; every run `maal` starts (train, launch, sweep, bench) is then capped
/// to that many episodes. Unset, or not a positive number, it changes nothing.
pub const SMOKE_EPISODES_VAR: &str = "MAAL_SMOKE_EPISODES";

/// The smoke cap on episodes, when [`SMOKE_EPISODES_VAR`] sets one.
pub fn smoke_cap() -> Option<u64> {
    std::env::var(SMOKE_EPISODES_VAR).ok()?.trim().parse().ok().filter(|&k: &u64| k > 0)
}

impl TrainConfig {
    /// Cap the run to the smoke cap, if one is set (see [`SMOKE_EPISODES_VAR`]).
    pub fn apply_smoke_cap(&mut self) {
        if let Some(k) = smoke_cap() {
            self.episodes = self.episodes.min(k);
        }
    }
}

/// A configuration that cannot be used, with the place it came from.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("config file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{0}")]
    Invalid(String),
    #[error("{key}: {message}")]
    Field { key: String, message: String },
    #[error("config file {path}:{line}: {key}: {message}")]
    FieldAt { path: PathBuf, line: usize, key: String, message: String },
}

/// The discount of the single-agent neural learners (DQN, DDPG, TD3) on Simple Navigation
/// unless their table sets `gamma`: the MADDPG paper's setting for the particle domains (Lowe
/// et al. 2017; openai/maddpg's `--gamma 0.95`, our `[maddpg]` default), in place of CleanRL's
/// 0.99, which is tuned for Gymnasium's tasks and stays theirs everywhere else. Measured (issue
/// 26, docs/simple-navigation.md "The discount"): seed 0, 40k episodes, beta 1.0, DQN+MAAL's
/// team succeeded in 0.650 of the last 4,000 training episodes with 0.95 against 0.34-0.41
/// with 0.99. An episode is 40 steps, and the reward each step is the agent's own distance to
/// its aim; with 0.99 the return still sums most of the episode's distances, so the values of
/// the actions at a step differ by little against their size. The EPyMARL-style baselines
/// (`[marl]`, `[central_v]`) keep EPyMARL's 0.99, the setting of the benchmark they are checked
/// against (issue 27).
pub const SIMPLE_NAVIGATION_GAMMA: f64 = 0.95;

/// Whether TOML `text` sets `env.continuous` itself.
pub fn gives_continuous(text: &str) -> bool {
    toml::from_str::<toml::Table>(text)
        .ok()
        .and_then(|t| t.get("env").and_then(|e| e.get("continuous")).map(|_| ()))
        .is_some()
}

/// The 1-based line of dotted `key` (`env.obstacle_radius`) in TOML `text`, if written there.
pub fn key_line(text: &str, key: &str) -> Option<usize> {
    let mut table = String::new();
    let mut best = None;
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if let Some(h) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            table = h.trim().trim_matches(['[', ']']).to_string();
            if table == key {
                best = Some(i + 1);
            }
            continue;
        }
        let Some((k, _)) = line.split_once('=') else { continue };
        let k = k.trim().trim_matches('"');
        let full = if table.is_empty() { k.to_string() } else { format!("{table}.{k}") };
        if full == key {
            return Some(i + 1);
        }
        if key.starts_with(&format!("{full}.")) {
            best = Some(i + 1);
        }
    }
    best
}

impl TrainConfig {
    /// Read a TOML file; unknown keys and bad values are errors naming the file and line.
    pub fn from_toml_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.into(), source })?;
        Self::from_toml_text(&text, path)
    }

    /// [`Self::from_toml_file`] on text already read; `path` names it in errors (a file, or
    /// what the text came from, such as the Python binding's keyword arguments).
    pub fn from_toml_text(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let text = text.to_string();
        let mut cfg: TrainConfig =
            toml::from_str(&text).map_err(|e| ConfigError::Parse { path: path.into(), message: e.to_string() })?;
        let table: toml::Table = toml::from_str(&text).unwrap_or_default();
        let given = |k: &str| table.contains_key(k);
        let parts_given = ["algorithm", "recognizer", "recognition_in_policy"].map(given);
        match (given("method"), parts_given.iter().any(|&g| g)) {
            // the shorthand fills the choices the file does not make itself
            (true, _) => {
                let m = cfg.method.expect("parsed");
                let (a, r, p) = m.parts(cfg.env.kind);
                if !parts_given[0] {
                    cfg.algorithm = a;
                }
                if !parts_given[1] {
                    cfg.recognizer = r;
                }
                if !parts_given[2] {
                    cfg.recognition_in_policy = p;
                }
            }
            // the choices one by one: no shorthand; the domain's recognizer unless said
            (false, true) => {
                cfg.method = None;
                if !parts_given[1] {
                    cfg.recognizer = cfg.env.kind.default_recognizer(cfg.algorithm);
                }
            }
            // nothing said: the domain's default method (Simple Navigation: the scripted agents;
            // simple-spread: iql)
            // simple-spread, with no private goals, the simplest baseline; the control domains
            // their learner)
            (false, false) => {
                if let Some(m) = cfg.env.kind.default_method(cfg.algorithm) {
                    // a file that asks for continuous actions on simple-spread gets the baseline
                    // that acts in them, MADDPG, not iql; and keeps the action space it asked for
                    let fixed = gives_continuous(&text).then_some(cfg.env.continuous);
                    let m = if m == Method::Iql && fixed == Some(true) { Method::Maddpg } else { m };
                    cfg.apply_method(m);
                    if let Some(c) = fixed {
                        cfg.env.continuous = c;
                    }
                }
            }
        }
        // beta defaults to 0 for the methods without the legibility reward
        if cfg.method.is_some_and(|m| !m.is_maal()) && !given("beta") {
            cfg.beta = 0.0;
        }
        // the action space follows the learner unless the file says it
        if !gives_continuous(&text) {
            cfg.fit_action_space();
        }
        cfg.fit_discount(Some(&table));
        cfg.validate().map_err(|e| match e {
            ConfigError::Field { key, message } => match key_line(&text, &key) {
                Some(line) => ConfigError::FieldAt { path: path.into(), line, key, message },
                None => ConfigError::Parse { path: path.into(), message: format!("{key}: {message}") },
            },
            e => ConfigError::Parse { path: path.into(), message: e.to_string() },
        })?;
        cfg.refuse_foreign_keys(&table, &text, path)?;
        Ok(cfg)
    }

    /// A default config running `method`.
    pub fn for_method(method: Method) -> Self {
        let mut c = TrainConfig::default();
        c.apply_method(method);
        if !method.is_maal() {
            c.beta = 0.0;
        }
        c
    }

    /// Choose the learner, recognizer and policy input by their shorthand (on the domain
    /// already chosen), and the action space the learner needs.
    pub fn apply_method(&mut self, method: Method) {
        let (a, r, p) = method.parts(self.env.kind);
        self.method = Some(method);
        self.algorithm = a;
        self.recognizer = r;
        self.recognition_in_policy = p;
        self.fit_action_space();
    }

    /// On Simple Navigation, [`SIMPLE_NAVIGATION_GAMMA`] for the learner's table (`[dqn]`,
    /// `[ddpg]` or `[td3]`, the one the run reads) unless `file` (the config file's or sweep's
    /// table, if any) sets its `gamma`. Elsewhere nothing changes. A run directory's config.toml names every gamma, so
    /// a resumed or evaluated run keeps the discount it trained with.
    pub fn fit_discount(&mut self, file: Option<&toml::Table>) {
        if self.env.kind != EnvKind::SimpleNavigation {
            return;
        }
        let fit = |section: &str| {
            let given =
                file.and_then(|t| t.get(section)).and_then(|v| v.as_table()).is_some_and(|t| t.contains_key("gamma"));
            self.reads(section) && !given
        };
        let (dqn, ddpg, td3) = (fit("dqn"), fit("ddpg"), fit("td3"));
        if dqn {
            self.dqn.gamma = SIMPLE_NAVIGATION_GAMMA;
        }
        if ddpg {
            self.ddpg.gamma = SIMPLE_NAVIGATION_GAMMA;
        }
        if td3 {
            self.td3.gamma = SIMPLE_NAVIGATION_GAMMA;
        }
    }

    /// Simple Navigation's actions as the learner needs them: continuous for DDPG and TD3,
    /// discrete for DQN (the scripted agents take either, so the setting stays).
    pub fn fit_action_space(&mut self) {
        if self.env.kind != EnvKind::Maze {
            if let Some(c) = self.algorithm.continuous_actions() {
                self.env.continuous = c;
            }
        }
    }

    /// The method's name: its shorthand, or `<algorithm>+<recognizer>` (with `-iql` when the
    /// recognised goal stays out of the policy, and `-maal` when beta > 0).
    pub fn method_name(&self) -> String {
        if self.algorithm.is_joint() {
            // a baseline is its learner (no recognizer, no shaping)
            return self.algorithm.name().to_string();
        }
        let parts = (self.algorithm, self.recognizer, self.recognition_in_policy);
        match self.method.or_else(|| Method::of_parts(parts, self.beta, self.env.kind)) {
            Some(m) => m.name().to_string(),
            None => format!(
                "{}+{}{}{}",
                self.algorithm.name(),
                self.recognizer.name(),
                if self.recognition_in_policy { "" } else { "-iql" },
                if self.beta > 0.0 { "-maal" } else { "" }
            ),
        }
    }

    /// Whether the legibility reward is part of the method (so beta may be above 0).
    pub fn is_maal(&self) -> bool {
        self.method.is_none_or(|m| m.is_maal())
    }

    /// The config as a run directory keeps it: every number resolved, the domain's episode
    /// length included, and only the keys and sections this run reads ([`TrainConfig::reads`]);
    /// a left-out key reads back as its default, which the run does not read either.
    pub fn to_toml(&self) -> String {
        let mut resolved = self.clone();
        // the particle domains read it; the maze's is `rules.max_steps`, Gymnasium's are fixed
        if matches!(resolved.env.kind, EnvKind::SimpleNavigation | EnvKind::SimpleSpread) {
            resolved.env.max_steps = Some(resolved.env.max_steps());
        }
        let text = toml::to_string_pretty(&resolved).expect("a config always serialises");
        let mut doc: toml_edit::DocumentMut = text.parse().expect("toml's own output parses");
        let unread: Vec<String> = doc.iter().map(|(k, _)| k.to_string()).filter(|k| !self.reads(k)).collect();
        for k in unread {
            doc.remove(&k);
        }
        if let Some(env) = doc.get_mut("env").and_then(|e| e.as_table_mut()) {
            let unread: Vec<String> =
                env.iter().map(|(k, _)| k.to_string()).filter(|k| !self.env.kind.reads_env(k)).collect();
            for k in unread {
                env.remove(&k);
            }
        }
        doc.to_string()
    }

    /// Whether this run reads top-level key `key` (a section such as `dqn` included): the
    /// domain's keys ([`key_domains`]), the chosen learner's section, the recognizer's, and the
    /// recognition and shaping keys where there are goals to recognise.
    pub fn reads(&self, key: &str) -> bool {
        let (kind, a) = (self.env.kind, self.algorithm);
        if key_domains(key).is_some_and(|d| !d.contains(&kind)) {
            return false;
        }
        let goals = matches!(kind, EnvKind::Maze | EnvKind::SimpleNavigation);
        match key {
            "learner" => a.is_tabular(),
            "recognizer_prior" | "recognizer_decay" => !a.is_joint(),
            "observer_model_temperature" => !a.is_joint() && self.pi == PiMode::ObserverModel,
            "action_inference_temperature" => !a.is_joint() && self.pi == PiMode::ActionInference,
            "policy_input" => a.is_neural(),
            "recognizer" | "recognition_in_policy" | "pi" => goals && !a.is_joint(),
            "undecided_threshold" | "observer_weights" => goals,
            "beta" => !kind.is_control(),
            "lstm" => self.recognizer == RecognizerKind::Lstm,
            "dqn" | "ddpg" | "td3" | "marl" | "central_v" | "ppo" | "maddpg" => a.section() == Some(key),
            _ => true,
        }
    }

    /// Refuse a key of another domain that the file sets to something other than its default
    /// (at the default it changes nothing: run directories written before config.toml was
    /// trimmed hold every key). The error names the key, its line, and where it belongs.
    fn refuse_foreign_keys(&self, table: &toml::Table, text: &str, path: &Path) -> Result<(), ConfigError> {
        self.refuse_foreign_keys_in(table, text, path, &[""])
    }

    /// [`Self::refuse_foreign_keys`] for a table that sits inside a larger file (a sweep's
    /// `[base]`, or a variant laid over it): each key is looked for, and named, under the
    /// first of `prefixes` (`"variants.NAME."`, `"base."`) where `text` sets it.
    pub fn refuse_foreign_keys_in(
        &self,
        table: &toml::Table,
        text: &str,
        path: &Path,
        prefixes: &[&str],
    ) -> Result<(), ConfigError> {
        let kind = self.env.kind;
        let defaults = toml::Table::try_from(TrainConfig::default()).expect("a config always serialises");
        let default_env = defaults.get("env").and_then(|e| e.as_table()).cloned().unwrap_or_default();
        let mut foreign: Vec<(String, &'static [EnvKind])> = Vec::new();
        for (k, v) in table {
            if let Some(d) = key_domains(k).filter(|d| !d.contains(&kind) && defaults.get(k) != Some(v)) {
                foreign.push((k.clone(), d));
            }
        }
        if let Some(env) = table.get("env").and_then(|e| e.as_table()) {
            for (k, v) in env {
                if let Some(d) = env_key_domains(k).filter(|d| !d.contains(&kind) && default_env.get(k) != Some(v)) {
                    foreign.push((format!("env.{k}"), d));
                }
            }
        }
        // each key under the first prefix the text sets it with
        let located = |k: &str| {
            prefixes
                .iter()
                .find_map(|p| key_line(text, &format!("{p}{k}")).map(|line| (line, format!("{p}{k}"))))
                .unwrap_or((1, format!("{}{k}", prefixes.first().copied().unwrap_or(""))))
        };
        let Some((key, domains)) = foreign.into_iter().min_by_key(|(k, _)| located(k).0) else { return Ok(()) };
        let names: Vec<&str> = domains.iter().map(|d| d.name()).collect();
        let (line, key) = located(&key);
        Err(ConfigError::FieldAt {
            path: path.into(),
            line,
            message: format!(
                "configures the {} only; this run's domain is the {} (env.kind), which does not read it: remove it",
                names.join(" and "),
                kind.name()
            ),
            key,
        })
    }

    /// Check value ranges; the message names the offending key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |m: String| Err(ConfigError::Invalid(m));
        if !(self.beta.is_finite() && self.beta >= 0.0) {
            return bad(format!("beta must be a non-negative number, got {}", self.beta));
        }
        if let Some(m) = self.method {
            if !m.is_maal() && self.beta != 0.0 {
                return bad(format!(
                    "method {} trains without the legibility reward (beta = 0), got beta {}; use a -maal method (ql-maal, sarsa-maal, dqn-maal, ddpg-maal, td3-maal)",
                    m.name(),
                    self.beta
                ));
            }
            let (a, r, p) = m.parts(self.env.kind);
            let clash = |key: &str, said: String, means: String| ConfigError::Field {
                key: key.into(),
                message: format!(
                    "{key} = {said} contradicts method {} (which means {means}); give one or the other",
                    m.name()
                ),
            };
            if self.algorithm != a {
                return Err(clash("algorithm", self.algorithm.name().into(), a.name().into()));
            }
            if self.recognizer != r {
                return Err(clash("recognizer", self.recognizer.name().into(), r.name().into()));
            }
            if self.recognition_in_policy != p {
                return Err(clash("recognition_in_policy", self.recognition_in_policy.to_string(), p.to_string()));
            }
        }
        if self.episodes == 0 {
            return bad("episodes must be at least 1".into());
        }
        let l = &self.learner;
        if !(l.alpha > 0.0 && l.alpha <= 1.0) {
            return bad(format!("learner.alpha must be in (0, 1], got {}", l.alpha));
        }
        if let Some(a) = l.alpha_end {
            if !(a > 0.0 && a <= 1.0) {
                return bad(format!("learner.alpha_end must be in (0, 1], got {a}"));
            }
        }
        if !l.initial_q.is_finite() {
            return bad(format!("learner.initial_q must be a number, got {}", l.initial_q));
        }
        if !(0.0..=1.0).contains(&l.gamma) {
            return bad(format!("learner.gamma must be in [0, 1], got {}", l.gamma));
        }
        for (k, v) in [
            ("learner.epsilon_start", l.epsilon_start),
            ("learner.epsilon_end", l.epsilon_end),
            ("learner.epsilon_decay_fraction", l.epsilon_decay_fraction),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(format!("{k} must be in [0, 1], got {v}"));
            }
        }
        for (k, v) in [
            ("recognizer_prior", self.recognizer_prior),
            ("observer_model_temperature", self.observer_model_temperature),
            ("action_inference_temperature", self.action_inference_temperature),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{k} must be positive, got {v}"));
            }
        }
        if !(0.0..1.0).contains(&self.recognizer_decay) {
            return bad(format!("recognizer_decay must be in [0, 1), got {}", self.recognizer_decay));
        }
        if !(self.undecided_threshold > 0.0 && self.undecided_threshold <= 1.0) {
            return bad(format!("undecided_threshold must be in (0, 1], got {}", self.undecided_threshold));
        }
        if self.rules.max_steps == 0 {
            return bad("rules.max_steps must be at least 1".into());
        }
        if !(self.step_timeout.is_finite() && self.step_timeout > 0.0) {
            return bad(format!("step_timeout must be a positive number of seconds, not {}", self.step_timeout));
        }
        if self.checkpoint_every == 0 {
            return bad("checkpoint_every must be at least 1".into());
        }
        if !(self.summary_window > 0.0 && self.summary_window <= 1.0) {
            return bad(format!("summary_window must be in (0, 1], got {}", self.summary_window));
        }
        self.env.validate()?;
        let field = |key: &str, message: String| Err(ConfigError::Field { key: key.into(), message });
        if self.eval_every > 0 && self.eval_episodes == 0 {
            return field("eval_episodes", "an evaluation block needs at least 1 episode".into());
        }
        let key = if self.method.is_some() { "method" } else { "algorithm" };
        match (self.env.kind, self.algorithm) {
            (EnvKind::SimpleNavigation, a) if a.is_tabular() => {
                return field(
                    key,
                    format!(
                    "{} is tabular (the maze's); Simple Navigation runs scripted, dqn, ddpg, td3 or a MARL baseline",
                    self.method_name()
                ),
                )
            }
            (EnvKind::SimpleSpread, a) if !a.is_joint() => {
                return field(
                    key,
                    format!(
                        "simple-spread has no private goals to make legible: it runs the MARL baselines \
                         (iql, vdn, qmix, qtran-base, qtran-alt, maven, central-v, mappo, ippo, maddpg, matd3), not {}",
                        self.method_name()
                    ),
                )
            }
            (EnvKind::Maze, a) if !(a.is_tabular() || a == Algorithm::Dqn || a.is_joint()) => {
                return field(key, format!("{} runs on simple-navigation, not on the maze", self.method_name()))
            }
            (k, a) if k.control_learners().is_some_and(|l| !l.contains(&a)) => {
                let l = k.control_learners().expect("a control domain");
                return field(
                    key,
                    format!(
                        "{} runs {} (its action space's learners), not {}",
                        k.name(),
                        l.iter().map(|a| a.name()).collect::<Vec<_>>().join(" or "),
                        self.method_name()
                    ),
                );
            }
            _ => {}
        }
        if self.env.kind.is_control() && self.beta != 0.0 {
            return field(
                if self.method.is_some() { "method" } else { "beta" },
                format!(
                    "{} has one agent and no goals, so nothing to make legible: beta must be 0 (use dqn, ddpg or td3, not {}), got {}",
                    self.env.kind.name(),
                    self.method_name(),
                    self.beta
                ),
            );
        }
        if self.env.kind != EnvKind::Maze {
            if let Some(c) = self.algorithm.continuous_actions() {
                if c != self.env.continuous {
                    let (needs, has) = if c { ("continuous", "discrete") } else { ("discrete", "continuous") };
                    return field(
                        "env.continuous",
                        format!(
                            "{} needs {needs} actions, but env.continuous = {} gives {has} ones",
                            self.algorithm.name(),
                            self.env.continuous
                        ),
                    );
                }
            }
        }
        let key = if self.method.is_some() { "method" } else { "recognizer" };
        let offered = self.env.kind.recognizers(self.algorithm);
        if !offered.contains(&self.recognizer) {
            return field(
                key,
                format!(
                    "recognizer {} is not available on the {} for {} (it has {})",
                    self.recognizer.name(),
                    self.env.kind.name(),
                    self.algorithm.name(),
                    offered.iter().map(|r| r.name()).collect::<Vec<_>>().join(", ")
                ),
            );
        }
        if self.algorithm == Algorithm::Scripted && !self.recognition_in_policy {
            return field(
                "recognition_in_policy",
                "the scripted agents always drive to their recognised target".into(),
            );
        }
        for check in [
            self.dqn.validate("dqn"),
            self.ddpg.validate("ddpg"),
            self.td3.validate("td3"),
            self.lstm.validate("lstm"),
            self.marl.validate("marl"),
            self.central_v.validate("central_v"),
            self.ppo.validate("ppo"),
            self.maddpg.validate("maddpg"),
        ] {
            check.map_err(|(key, message)| ConfigError::Field { key, message })?;
        }
        if !self.marl.common_reward && self.algorithm != Algorithm::Iql {
            return field(
                "marl.common_reward",
                format!(
                    "false is for iql only (each agent learns its own reward); {} learns one team value",
                    self.algorithm.name()
                ),
            );
        }
        if let Some(k) = self.followers {
            if k == 0 || k + 1 > crate::wire::MAX_AGENTS {
                return bad(format!("followers must be between 1 and {}, got {k}", crate::wire::MAX_AGENTS - 1));
            }
        }
        Ok(())
    }

    /// Whether a checkpoint is taken once `done` episodes are complete (every
    /// `checkpoint_every` episodes, and at the end). The env-server and every agent process
    /// decide it alike, so their checkpoint files always belong together.
    pub fn is_checkpoint(&self, done: u64) -> bool {
        done.is_multiple_of(self.checkpoint_every) || done == self.episodes
    }

    /// Whether a greedy evaluation block runs once `done` training episodes are complete
    /// (every `eval_every` episodes, and at the end).
    pub fn is_eval(&self, done: u64) -> bool {
        self.eval_every > 0 && (done.is_multiple_of(self.eval_every) || done == self.episodes)
    }

    /// How many evaluation blocks a run has written once `done` training episodes are complete.
    pub fn eval_blocks_through(&self, done: u64) -> u64 {
        if self.eval_every == 0 {
            return 0;
        }
        done / self.eval_every + (done == self.episodes && !done.is_multiple_of(self.eval_every)) as u64
    }

    /// The tabular step size at `episode` (see [`LearnerConfig::alpha_end`]).
    pub fn alpha(&self, episode: u64) -> f64 {
        let l = &self.learner;
        match l.alpha_end {
            None => l.alpha,
            Some(end) => {
                let frac = (episode as f64 / (self.episodes.max(2) - 1) as f64).min(1.0);
                l.alpha + (end - l.alpha) * frac
            }
        }
    }

    /// Epsilon at `episode` (linear decay, then constant).
    pub fn epsilon(&self, episode: u64) -> f64 {
        let l = &self.learner;
        let horizon = (self.episodes as f64 * l.epsilon_decay_fraction).max(1.0);
        let frac = (episode as f64 / horizon).min(1.0);
        l.epsilon_start + (l.epsilon_end - l.epsilon_start) * frac
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_round_trip() {
        let c = TrainConfig { beta: 0.1, pi: PiMode::Centralized, ..Default::default() };
        let back: TrainConfig = toml::from_str(&c.to_toml()).unwrap();
        assert_eq!(back, c);
    }

    /// A run's config.toml holds the episode length the particle domains read, resolved.
    #[test]
    fn the_written_config_holds_the_resolved_episode_length() {
        let mut c = TrainConfig::for_method(Method::Scripted);
        c.env.kind = EnvKind::SimpleNavigation;
        let back: TrainConfig = toml::from_str(&c.to_toml()).unwrap();
        assert_eq!(back.env.max_steps, Some(NAVIGATION_MAX_STEPS));
        assert_eq!(back.env.max_steps(), c.env.max_steps());
        c.env.kind = EnvKind::Cartpole;
        assert!(!c.to_toml().contains("max_steps = 25"));
    }

    /// Issue 32: a run's config.toml has only what the run reads, and reads back the same.
    #[test]
    fn the_written_config_holds_only_what_the_run_reads() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        let on = |kind: EnvKind, m: Method| {
            let mut c = TrainConfig { env: EnvConfig { kind, ..Default::default() }, ..Default::default() };
            c.apply_method(m);
            if !m.is_maal() {
                c.beta = 0.0;
            }
            c
        };
        let nav = |m: Method| on(EnvKind::SimpleNavigation, m);
        let cases: Vec<(TrainConfig, &[&str], &[&str])> = vec![
            (
                // the maze's own: no particle keys, no neural sections (issue 32's example)
                TrainConfig { dqn: DqnConfig { hidden: vec![7], ..Default::default() }, ..Default::default() },
                &["[rules]", "[learner]", "recognizer_prior", "observer_model_temperature"],
                &[
                    "agents =",
                    "landmarks",
                    "agent_radius",
                    "max_steps = 25",
                    "[dqn]",
                    "[td3]",
                    "[marl]",
                    "policy_input",
                    "action_inference_temperature",
                ],
            ),
            (
                TrainConfig::for_method(Method::DqnMaal),
                &["[rules]", "[dqn]"],
                &["[learner]", "agents =", "[td3]", "policy_input"],
            ),
            (
                TrainConfig { pi: PiMode::ActionInference, ..Default::default() },
                &["action_inference_temperature"],
                &["observer_model_temperature"],
            ),
            (
                TrainConfig::for_method(Method::Vdn),
                &["[rules]", "[marl]"],
                &["[learner]", "recognizer", "pi =", "recognizer_prior", "[central_v]"],
            ),
            (
                nav(Method::Td3Maal),
                &["[td3]", "landmarks = 6", "max_steps = 40", "policy_input", "continuous = true"],
                &["[rules]", "[learner]", "[dqn]", "[ddpg]", "[lstm]", "recognizer_prior", "followers"],
            ),
            (
                TrainConfig { method: None, recognizer: RecognizerKind::Lstm, ..nav(Method::DdpgMaal) },
                &["[ddpg]", "[lstm]"],
                &["[td3]", "[rules]"],
            ),
            (
                on(EnvKind::SimpleSpread, Method::Qmix),
                &["agents = 3", "max_steps = 25", "[marl]"],
                &["landmarks", "kappa", "[rules]", "recognizer", "undecided_threshold"],
            ),
            (
                on(EnvKind::Cartpole, Method::Dqn),
                &["[dqn]", "kind = \"cartpole\""],
                &["agents", "beta", "pi =", "recognizer", "[rules]", "undecided_threshold"],
            ),
        ];
        for (c, has, lacks) in cases {
            let text = c.to_toml();
            for k in has {
                assert!(text.contains(k), "{}: has {k}:\n{text}", c.method_name());
            }
            for k in lacks {
                assert!(!text.contains(k), "{}: lacks {k}:\n{text}", c.method_name());
            }
            std::fs::write(&p, &text).unwrap();
            let back = TrainConfig::from_toml_file(&p).unwrap();
            // what was left out reads back as its default, which the run does not read
            let mut expected =
                TrainConfig { dqn: if c.reads("dqn") { c.dqn.clone() } else { DqnConfig::default() }, ..c.clone() };
            if matches!(c.env.kind, EnvKind::SimpleNavigation | EnvKind::SimpleSpread) {
                expected.env.max_steps = Some(c.env.max_steps());
            }
            assert_eq!(back, expected, "{}", c.method_name());
            assert_eq!(back.to_toml(), text, "{}: written again the same", c.method_name());
        }
    }

    /// A key of another domain is refused by name, its line and the domain it belongs to,
    /// unless it holds its default (what config.toml files written before issue 32 hold).
    #[test]
    fn a_key_of_another_domain_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        let read = |text: &str| {
            std::fs::write(&p, text).unwrap();
            TrainConfig::from_toml_file(&p).map_err(|e| e.to_string())
        };
        let e = read("beta = 0.1\n[env]\nagents = 4\n").unwrap_err();
        assert!(e.contains("c.toml:3: env.agents: configures the simple-navigation and simple-spread only; this run's domain is the maze"), "{e}");
        let e = read("[env]\nkind = \"maze\"\nmax_steps = 25\n").unwrap_err();
        assert!(e.contains(":3: env.max_steps") && e.contains("the maze"), "{e}");
        let e = read("followers = 2\n[env]\nkind = \"simple-navigation\"\n").unwrap_err();
        assert!(
            e.contains(":1: followers: configures the maze only; this run's domain is the simple-navigation"),
            "{e}"
        );
        let e = read("[rules]\nmax_steps = 9\n[env]\nkind = \"cartpole\"\n").unwrap_err();
        assert!(e.contains(":1: rules: configures the maze only") && e.contains("cartpole"), "{e}");
        let e = read("method = \"dqn-maal\"\npolicy_input = \"one-hot\"\n").unwrap_err();
        assert!(e.contains(":2: policy_input: configures the simple-navigation only"), "{e}");
        let e = read("[env]\nkind = \"simple-spread\"\nkappa = 3.0\n").unwrap_err();
        assert!(e.contains(":3: env.kappa: configures the simple-navigation only"), "{e}");
        // an old run directory's config.toml: every key, the foreign ones at their defaults
        let old = toml::to_string_pretty(&TrainConfig { beta: 0.1, ..Default::default() }).unwrap();
        assert!(old.contains("landmarks = 6") && old.contains("[td3]"));
        assert_eq!(read(&old).unwrap(), TrainConfig { beta: 0.1, ..Default::default() });
        let e = read("[env]\nkind = \"simple-navigation\"\nspread_reward = \"mpe-shared\"\n").unwrap_err();
        assert!(e.contains(":3: env.spread_reward: configures the simple-spread only"), "{e}");
        // the domain's own keys are fine
        assert!(read("[env]\nkind = \"simple-spread\"\nagents = 4\n").is_ok());
        let c = read("method = \"vdn\"\n[env]\nkind = \"simple-spread\"\nspread_reward = \"mpe-shared\"\n").unwrap();
        assert_eq!(c.env.spread_reward, SpreadReward::MpeShared);
        assert!(c.to_toml().contains("spread_reward = \"mpe-shared\""));
        let c = read("method = \"vdn\"\n[env]\nkind = \"simple-spread\"\nspread_reward = \"own-landmark\"\n").unwrap();
        assert_eq!(c.env.spread_reward, SpreadReward::OwnLandmark);
        let e = read("method = \"vdn\"\n[env]\nkind = \"simple-spread\"\nspread_reward = \"epymarl\"\n").unwrap_err();
        assert!(e.contains("spread_reward") || e.contains("line 4"), "{e}");
        // the particle domains' integration order
        for kind in ["simple-spread", "simple-navigation"] {
            let c = read(&format!("method = \"vdn\"\n[env]\nkind = \"{kind}\"\nintegration = \"mpe\"\n")).unwrap();
            assert_eq!(c.env.integration, Integration::Mpe);
            assert!(c.to_toml().contains("integration = \"mpe\""));
        }
        assert_eq!(read("[env]\nkind = \"simple-spread\"\n").unwrap().env.integration, Integration::Pettingzoo);
        let e = read("[env]\nintegration = \"mpe\"\n").unwrap_err();
        assert!(e.contains(":2: env.integration: configures the simple-navigation and simple-spread only"), "{e}");
        let c = read("method = \"iql\"\n[env]\nkind = \"simple-spread\"\n[marl]\ncommon_reward = false\n").unwrap();
        assert!(!c.marl.common_reward);
        let e = read("method = \"vdn\"\n[env]\nkind = \"simple-spread\"\n[marl]\ncommon_reward = false\n").unwrap_err();
        assert!(
            e.contains("marl.common_reward: false is for iql only") && e.contains("vdn learns one team value"),
            "{e}"
        );
        let c = read("[env]\nkind = \"simple-spread\"\ntime_limit = \"termination\"\n").unwrap();
        assert_eq!(c.env.time_limit, TimeLimit::Termination);
        let e = read("[env]\nkind = \"simple-navigation\"\ntime_limit = \"termination\"\n").unwrap_err();
        assert!(e.contains(":3: env.time_limit: configures the simple-spread only"), "{e}");
        let e = read("[env]\nkind = \"simple-spread\"\nintegration = \"verlet\"\n").unwrap_err();
        assert!(e.contains("integration") && e.contains("pettingzoo"), "{e}");
    }

    #[test]
    fn unknown_key_names_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(&p, "beta = 0.1\nbetta = 2\n").unwrap();
        let e = TrainConfig::from_toml_file(&p).unwrap_err().to_string();
        assert!(e.contains("c.toml") && e.contains("line 2") && e.contains("betta"), "{e}");
    }

    #[test]
    fn bad_values_are_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(&p, "method = \"ql\"\nbeta = 0.1\n").unwrap();
        let e = TrainConfig::from_toml_file(&p).unwrap_err().to_string();
        assert!(e.contains("beta = 0"), "{e}");
        std::fs::write(&p, "method = \"iql\"\n").unwrap();
        assert_eq!(TrainConfig::from_toml_file(&p).unwrap().beta, 0.0);
        std::fs::write(&p, "beta = -1.0\n").unwrap();
        assert!(TrainConfig::from_toml_file(&p).unwrap_err().to_string().contains("non-negative"));
        std::fs::write(&p, "method = \"qlx\"\n").unwrap();
        let e = TrainConfig::from_toml_file(&p).unwrap_err().to_string();
        assert!(e.contains("line 1"), "{e}");
    }

    #[test]
    fn navigation_errors_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("nav.toml");
        let head = "method = \"scripted\"\nbeta = 0.1\n[env]\nkind = \"simple-navigation\"\n";
        for (body, line, want) in [
            ("obstacle_radius = -0.2\n", 5, "env.obstacle_radius: must be a positive number"),
            ("landmarks = 1\n", 5, "env.landmarks: must be between 2"),
            ("obstacles = 40\nobstacle_radius = 0.3\n", 5, "cannot be placed"),
            ("[env.observes]\nagent1 = [\"agent2\"]\nagent2 = [\"agent7\"]\n", 7, "agent2 observes \"agent7\""),
            ("reward = \"shared\"\n", 5, "unknown variant `shared`, expected `own` or `team`"),
            ("agent_contacts = 1\n", 5, "agent_contacts"),
        ] {
            std::fs::write(&p, format!("{head}{body}")).unwrap();
            let e = TrainConfig::from_toml_file(&p).unwrap_err().to_string();
            let at = e.contains(&format!("nav.toml:{line}:"))
                || e.contains(&format!("nav.toml: TOML parse error at line {line}"));
            assert!(at && e.contains(want), "{e}");
        }
        std::fs::write(&p, head).unwrap();
        let c = TrainConfig::from_toml_file(&p).unwrap();
        assert_eq!(c.env.observation_graph().unwrap(), vec![vec![1, 2], vec![0], vec![1]]);
        // the defaults since issue 26, and the domain before it
        assert_eq!((c.env.reward, c.env.agent_contacts, c.policy_input), (NavReward::Own, false, PolicyInput::Aim));
        let before = "reward = \"team\"\nagent_contacts = true\n";
        std::fs::write(&p, format!("policy_input = \"one-hot\"\n{head}{before}")).unwrap();
        let c = TrainConfig::from_toml_file(&p).unwrap();
        assert_eq!((c.env.reward, c.env.agent_contacts, c.policy_input), (NavReward::Team, true, PolicyInput::OneHot));
        std::fs::write(&p, format!("policy_input = \"position\"\n{head}")).unwrap();
        let e = TrainConfig::from_toml_file(&p).unwrap_err().to_string();
        assert!(e.contains("line 1") && e.contains("expected one of `one-hot`, `belief`, `aim`"), "{e}");
        std::fs::write(&p, "method = \"ql\"\n[env]\nkind = \"simple-navigation\"\n").unwrap();
        let e = TrainConfig::from_toml_file(&p).unwrap_err().to_string();
        assert!(e.contains("nav.toml:1:") && e.contains("tabular"), "{e}");
    }

    #[test]
    fn a_method_is_three_choices_and_the_shorthands_still_work() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.toml");
        let read = |body: &str| {
            std::fs::write(&p, body).unwrap();
            TrainConfig::from_toml_file(&p)
        };
        // a shorthand sets the three choices
        let c = read("method = \"iql\"\n").unwrap();
        assert_eq!(
            (c.algorithm, c.recognizer, c.recognition_in_policy, c.beta),
            (Algorithm::QLearning, RecognizerKind::Dirichlet, false, 0.0)
        );
        assert_eq!(c.method_name(), "iql");
        // the choices one by one; a combination with a shorthand is named by it
        let c = read("algorithm = \"sarsa\"\nbeta = 0.1\n").unwrap();
        assert_eq!((c.method, c.algorithm, c.method_name().as_str()), (None, Algorithm::Sarsa, "sarsa-maal"));
        let c = read("algorithm = \"sarsa\"\nbeta = 0.0\n").unwrap();
        assert_eq!(c.method_name(), "sarsa+dirichlet");
        let c = read("recognition_in_policy = false\nbeta = 0.0\n").unwrap();
        assert_eq!(c.method_name(), "iql");
        // the written config reads back the same
        std::fs::write(&p, c.to_toml()).unwrap();
        assert_eq!(TrainConfig::from_toml_file(&p).unwrap(), c);
        let c = TrainConfig::for_method(Method::SarsaMaal);
        std::fs::write(&p, c.to_toml()).unwrap();
        assert_eq!(TrainConfig::from_toml_file(&p).unwrap(), c);
        // a choice that contradicts the shorthand, or that the domain lacks, names its line
        let e = read("method = \"ql-maal\"\nalgorithm = \"sarsa\"\n").unwrap_err().to_string();
        assert!(e.contains("m.toml:2:") && e.contains("contradicts method ql-maal"), "{e}");
        let e = read("recognizer = \"boltzmann\"\n").unwrap_err().to_string();
        assert!(e.contains("m.toml:1:") && e.contains("not available on the maze"), "{e}");
        let e = read("algorithm = \"scripted\"\n").unwrap_err().to_string();
        assert!(e.contains("m.toml:1:") && e.contains("not on the maze"), "{e}");
        let e = read("algorithm = \"ddpg\"\n").unwrap_err().to_string();
        assert!(e.contains("m.toml:1:") && e.contains("not on the maze"), "{e}");
        let c = read("method = \"dqn-maal\"\n").unwrap();
        assert_eq!(
            (c.algorithm, c.recognizer, c.method_name().as_str()),
            (Algorithm::Dqn, RecognizerKind::Dirichlet, "dqn-maal")
        );
        // the learner fixes Simple Navigation's action space; a file that contradicts it is an error
        let c = read("method = \"ddpg-maal\"\n[env]\nkind = \"simple-navigation\"\n").unwrap();
        assert!(c.env.continuous && c.beta > 0.0);
        let c = read("method = \"dqn\"\n[env]\nkind = \"simple-navigation\"\n").unwrap();
        assert!(!c.env.continuous && c.beta == 0.0);
        let e = read("method = \"td3\"\n[env]\nkind = \"simple-navigation\"\ncontinuous = false\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.toml:4:") && e.contains("td3 needs continuous actions"), "{e}");
        let e = read("algorithm = \"dqn\"\n[env]\nkind = \"simple-navigation\"\ncontinuous = true\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.toml:4:") && e.contains("dqn needs discrete actions"), "{e}");
        let e = read("method = \"dqn\"\n[dqn]\nhidden = [0]\n").unwrap_err().to_string();
        assert!(e.contains("m.toml:3:") && e.contains("dqn.hidden"), "{e}");
        // Simple Navigation's defaults
        let c = read("[env]\nkind = \"simple-navigation\"\n").unwrap();
        assert_eq!((c.method, c.recognizer), (Some(Method::Scripted), RecognizerKind::Boltzmann));
        let c = read("algorithm = \"scripted\"\n[env]\nkind = \"simple-navigation\"\n").unwrap();
        assert_eq!((c.recognizer, c.method_name().as_str()), (RecognizerKind::Boltzmann, "scripted"));
        // simple-spread with continuous actions and no method: MADDPG, in continuous actions
        let c = read("[env]\nkind = \"simple-spread\"\ncontinuous = true\n").unwrap();
        assert_eq!((c.method, c.env.continuous), (Some(Method::Maddpg), true));
        let c = read("[env]\nkind = \"simple-spread\"\ncontinuous = false\n").unwrap();
        assert_eq!((c.method, c.env.continuous), (Some(Method::Iql), false));
        // Simple Navigation's discount for the single-agent learners, unless their table sets
        // it; the maze's and the baselines' stay; a written config keeps what it trained with
        let gammas = |c: &TrainConfig| (c.dqn.gamma, c.ddpg.gamma, c.td3.gamma, c.marl.gamma);
        let c = read("method = \"dqn-maal\"\n[env]\nkind = \"simple-navigation\"\n").unwrap();
        assert_eq!(gammas(&c), (0.95, 0.99, 0.99, 0.99));
        let c = read("method = \"ddpg\"\n[env]\nkind = \"simple-navigation\"\n").unwrap();
        assert_eq!(gammas(&c), (0.99, 0.95, 0.99, 0.99));
        let c = read("method = \"td3-maal\"\n[env]\nkind = \"simple-navigation\"\n").unwrap();
        assert_eq!(gammas(&c), (0.99, 0.99, 0.95, 0.99));
        let c = read("method = \"td3\"\n[env]\nkind = \"simple-navigation\"\n[td3]\ngamma = 0.99\n").unwrap();
        assert_eq!(gammas(&c), (0.99, 0.99, 0.99, 0.99));
        let round = TrainConfig::from_toml_text(&c.to_toml(), Path::new("c.toml")).unwrap();
        assert_eq!(round.td3.gamma, 0.99);
        assert_eq!(gammas(&read("method = \"dqn-maal\"\n").unwrap()), (0.99, 0.99, 0.99, 0.99));
    }

    #[test]
    fn alpha_schedule() {
        let mut c = TrainConfig { episodes: 101, ..Default::default() };
        // the default: 0.5 falling to 0.05 over the run
        assert_eq!(c.alpha(0), 0.5);
        assert!((c.alpha(100) - 0.05).abs() < 1e-12);
        c.learner.alpha = 0.1;
        c.learner.alpha_end = None;
        assert_eq!((c.alpha(0), c.alpha(100)), (0.1, 0.1));
        c.learner.alpha = 0.5;
        c.learner.alpha_end = Some(0.1);
        assert_eq!(c.alpha(0), 0.5);
        assert!((c.alpha(50) - 0.3).abs() < 1e-12);
        assert!((c.alpha(100) - 0.1).abs() < 1e-12);
        c.learner.alpha_end = Some(0.0);
        assert!(c.validate().unwrap_err().to_string().contains("learner.alpha_end"));
        let back: TrainConfig =
            toml::from_str(&TrainConfig { recognizer_decay: 0.01, ..Default::default() }.to_toml()).unwrap();
        assert_eq!(back.recognizer_decay, 0.01);
        assert!(TrainConfig { recognizer_decay: 1.0, ..Default::default() }.validate().is_err());
    }

    #[test]
    fn epsilon_schedule() {
        let mut c = TrainConfig { episodes: 100, ..Default::default() };
        // the default: 1.0 to 0.01 over the first 20% of the episodes
        assert!((c.epsilon(10) - 0.505).abs() < 1e-12);
        c.learner.epsilon_decay_fraction = 0.5;
        assert_eq!(c.epsilon(0), 1.0);
        assert!((c.epsilon(25) - 0.505).abs() < 1e-12);
        assert!((c.epsilon(99) - 0.01).abs() < 1e-12);
    }
}
