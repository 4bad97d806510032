//! The resolved configuration of a training run: everything a run is a function of, besides the
//! maze file's contents. Written to `config.toml` in the run directory, read back on resume.
//! Every field has a documented default so that `maal train` with no flags does something sane.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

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

/// The training method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Independent Q-learners: the follower sees only the state, no plan recognition.
    Iql,
    /// Q-learning with plan recognition, beta = 0.
    Ql,
    /// Q-learning with plan recognition and the legibility reward.
    QlMaal,
    /// SARSA with plan recognition and the legibility reward.
    SarsaMaal,
}

impl Method {
    pub const ALL: [Method; 4] = [Method::Iql, Method::Ql, Method::QlMaal, Method::SarsaMaal];

    pub fn name(self) -> &'static str {
        match self {
            Method::Iql => "iql",
            Method::Ql => "ql",
            Method::QlMaal => "ql-maal",
            Method::SarsaMaal => "sarsa-maal",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }

    /// Whether the method shapes the reward with KLG.
    pub fn is_maal(self) -> bool {
        matches!(self, Method::QlMaal | Method::SarsaMaal)
    }

    /// Whether followers see their predicted goal.
    pub fn uses_recognition(self) -> bool {
        !matches!(self, Method::Iql)
    }

    pub fn is_sarsa(self) -> bool {
        matches!(self, Method::SarsaMaal)
    }
}

/// Tabular learner hyperparameters (shared by Q-learning and SARSA).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnerConfig {
    /// Step size alpha.
    pub alpha: f64,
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
}

impl Default for LearnerConfig {
    fn default() -> Self {
        LearnerConfig {
            alpha: 0.1,
            gamma: 0.95,
            epsilon_start: 1.0,
            epsilon_end: 0.01,
            epsilon_decay_fraction: 0.5,
            initial_q: 1.0,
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

/// A full training configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    pub method: Method,
    /// Legibility weight beta (0 for `iql` and `ql`).
    pub beta: f64,
    pub pi: PiMode,
    pub episodes: u64,
    pub seed: u64,
    /// Maze file; `None` is the embedded default maze.
    pub maze: Option<PathBuf>,
    /// Number of followers placed on the maze's follower start; `None` keeps the maze's `F`s.
    pub followers: Option<usize>,
    pub rules: MazeRules,
    pub learner: LearnerConfig,
    /// Dirichlet prior (pseudo-count per action) of the recognizer's `pi_hat`.
    pub recognizer_prior: f64,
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
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            method: Method::QlMaal,
            beta: 0.01,
            pi: PiMode::ObserverModel,
            episodes: 250_000,
            seed: 0,
            maze: None,
            followers: None,
            rules: MazeRules::default(),
            learner: LearnerConfig::default(),
            recognizer_prior: 0.1,
            observer_model_temperature: 0.05,
            action_inference_temperature: 0.5,
            undecided_threshold: crate::belief::DEFAULT_UNDECIDED_THRESHOLD,
            observer_weights: Vec::new(),
            checkpoint_every: 50_000,
            summary_window: 0.1,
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
}

impl TrainConfig {
    /// Read a TOML file; unknown keys and bad values are errors naming the file and line.
    pub fn from_toml_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.into(), source })?;
        let mut cfg: TrainConfig =
            toml::from_str(&text).map_err(|e| ConfigError::Parse { path: path.into(), message: e.to_string() })?;
        // beta defaults to 0 for the methods without the legibility reward
        let table: toml::Table = toml::from_str(&text).unwrap_or_default();
        if !cfg.method.is_maal() && !table.contains_key("beta") {
            cfg.beta = 0.0;
        }
        cfg.validate().map_err(|e| ConfigError::Parse { path: path.into(), message: e.to_string() })?;
        Ok(cfg)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a config always serialises")
    }

    /// Check value ranges; the message names the offending key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |m: String| Err(ConfigError::Invalid(m));
        if !(self.beta.is_finite() && self.beta >= 0.0) {
            return bad(format!("beta must be a non-negative number, got {}", self.beta));
        }
        if !self.method.is_maal() && self.beta != 0.0 {
            return bad(format!(
                "method {} trains without the legibility reward (beta = 0), got beta {}; use ql-maal or sarsa-maal",
                self.method.name(),
                self.beta
            ));
        }
        if self.episodes == 0 {
            return bad("episodes must be at least 1".into());
        }
        let l = &self.learner;
        if !(l.alpha > 0.0 && l.alpha <= 1.0) {
            return bad(format!("learner.alpha must be in (0, 1], got {}", l.alpha));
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
        if !(self.undecided_threshold > 0.0 && self.undecided_threshold <= 1.0) {
            return bad(format!("undecided_threshold must be in (0, 1], got {}", self.undecided_threshold));
        }
        if self.rules.max_steps == 0 {
            return bad("rules.max_steps must be at least 1".into());
        }
        if self.checkpoint_every == 0 {
            return bad("checkpoint_every must be at least 1".into());
        }
        if !(self.summary_window > 0.0 && self.summary_window <= 1.0) {
            return bad(format!("summary_window must be in (0, 1], got {}", self.summary_window));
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
    fn epsilon_schedule() {
        let c = TrainConfig { episodes: 100, ..Default::default() };
        assert_eq!(c.epsilon(0), 1.0);
        assert!((c.epsilon(25) - 0.505).abs() < 1e-12);
        assert!((c.epsilon(99) - 0.01).abs() < 1e-12);
    }
}
