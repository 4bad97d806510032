//! The resolved configuration of a training run: everything a run is a function of, besides the
//! maze file's contents. Written to `config.toml` in the run directory, read back on resume.
//! Every field has a documented default so that `maal train` with no flags does something sane.
//!
//! Split by what it configures, each with the table of its keys in docs/config.md:
//! [`domain`] (`env.kind`, `[env]`, `[rules]`), [`learner`] (`algorithm`, `[learner]`; the
//! neural learners' tables are `crate::neural`'s), [`maal`] (`pi`, `recognizer`, `method`)
//! and [`run`] ([`TrainConfig`] itself). This file reads a TOML file into it and checks it:
//! unknown keys, keys of another domain, and bad values are errors naming the key and line.

use std::path::{Path, PathBuf};

pub use crate::marl::{CentralVConfig, ExploreConfig, MaddpgConfig, MarlConfig, PpoConfig};

pub use crate::neural::{DqnConfig, LstmConfig, PolicyInput, Td3Config};

#[cfg(test)]
mod doc;
mod domain;
mod learner;
mod maal;
mod run;

pub use domain::*;
pub use learner::*;
pub use maal::*;
pub use run::*;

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
        let names_learner = given("method") || parts_given[0];
        let checked = if names_learner { cfg.validate() } else { cfg.validate_without_learner_keys() };
        checked.map_err(|e| match e {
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
            "explore" => a.is_joint(),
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
        self.validate_without_learner_keys()?;
        self.validate_learner_keys()
    }

    /// [`TrainConfig::validate`] but for [`TrainConfig::validate_learner_keys`].
    fn validate_without_learner_keys(&self) -> Result<(), ConfigError> {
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
        self.learner.validate().map_err(ConfigError::Invalid)?;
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
            self.explore.validate("explore"),
        ] {
            check.map_err(|(key, message)| ConfigError::Field { key, message })?;
        }
        if let Some(k) = self.followers {
            if k == 0 || k + 1 > crate::wire::MAX_AGENTS {
                return bad(format!("followers must be between 1 and {}, got {k}", crate::wire::MAX_AGENTS - 1));
            }
        }
        Ok(())
    }

    /// The keys that only some learners read, against the learner chosen (part of
    /// [`TrainConfig::validate`]; a file that names no learner leaves them to the command line's
    /// choice, checked once the flags are applied).
    pub fn validate_learner_keys(&self) -> Result<(), ConfigError> {
        let field = |key: &str, message: String| Err(ConfigError::Field { key: key.into(), message });
        if !self.marl.common_reward && self.algorithm != Algorithm::Iql {
            return field(
                "marl.common_reward",
                format!(
                    "false is for iql only (each agent learns its own reward); {} learns one team value",
                    self.algorithm.name()
                ),
            );
        }
        if self.marl.use_rnn && !matches!(self.algorithm, Algorithm::Iql | Algorithm::Vdn | Algorithm::Qmix) {
            return field(
                "marl.use_rnn",
                format!(
                    "the GRU agent is for iql, vdn and qmix; {} has no recurrent agent{}",
                    self.algorithm.name(),
                    if self.algorithm == Algorithm::QLearning { " (on the maze, iql is tabular)" } else { "" }
                ),
            );
        }
        if self.marl.weight_decay > 0.0 && !matches!(self.algorithm, Algorithm::Iql | Algorithm::Vdn | Algorithm::Qmix)
        {
            return field(
                "marl.weight_decay",
                format!("is read by iql, vdn and qmix; {} does not apply it", self.algorithm.name()),
            );
        }
        if self.explore.count_bonus > 0.0 && !self.algorithm.is_joint() {
            return field(
                "explore.count_bonus",
                format!(
                    "the count bonus is for the centralized baselines; {} explores by its own rule{}",
                    self.algorithm.name(),
                    if self.algorithm == Algorithm::QLearning {
                        " (optimistic initial values; on the maze, iql is tabular)"
                    } else {
                        ""
                    }
                ),
            );
        }
        if self.explore.count_bonus > 0.0 && self.env.kind != EnvKind::Maze {
            return field(
                "explore.count_bonus",
                format!("counts exact states, which the maze has; {}'s state is continuous", self.env.kind.name()),
            );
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
        assert!(read("method = \"qmix\"\n[marl]\nuse_rnn = true\n").unwrap().marl.use_rnn);
        let e = read("method = \"qtran-base\"\n[marl]\nuse_rnn = true\n").unwrap_err();
        assert!(e.contains("marl.use_rnn: the GRU agent is for iql, vdn and qmix; qtran-base"), "{e}");
        // a file that names no learner leaves the check to the command line's choice
        let c = read("[marl]\nuse_rnn = true\n").unwrap();
        assert!(c.validate().unwrap_err().to_string().contains("marl.use_rnn"));
        let e = read("method = \"iql\"\n[marl]\nuse_rnn = true\n").unwrap_err();
        assert!(e.contains("q-learning has no recurrent agent (on the maze, iql is tabular)"), "{e}");
        // the count bonus: the maze's centralized baselines; the soft target: a fraction
        let c = read("method = \"vdn\"\n[explore]\ncount_bonus = 0.1\n[marl]\ntarget_tau = 0.002\n").unwrap();
        assert_eq!((c.explore.count_bonus, c.marl.target_tau), (0.1, 0.002));
        assert!(c.to_toml().contains("count_bonus = 0.1"));
        let e = read("method = \"iql\"\n[explore]\ncount_bonus = 0.1\n").unwrap_err();
        assert!(e.contains("explore.count_bonus: the count bonus is for the centralized baselines; q-learning"), "{e}");
        let e = read("method = \"vdn\"\n[env]\nkind = \"simple-spread\"\n[explore]\ncount_bonus = 0.1\n").unwrap_err();
        assert!(e.contains("explore") && e.contains("maze"), "{e}");
        let e = read("method = \"vdn\"\n[explore]\ncount_bonus = -1\n").unwrap_err();
        assert!(e.contains("explore.count_bonus: must be 0 or more"), "{e}");
        let e = read("method = \"qtran-base\"\n[marl]\nweight_decay = 0.001\n").unwrap_err();
        assert!(e.contains("marl.weight_decay: is read by iql, vdn and qmix; qtran-base"), "{e}");
        assert_eq!(read("method = \"qmix\"\n[marl]\nweight_decay = 0.001\n").unwrap().marl.weight_decay, 0.001);
        let e = read("method = \"qmix\"\n[marl]\ntarget_tau = 2\n").unwrap_err();
        assert!(e.contains("marl.target_tau: must be in [0, 1]"), "{e}");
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
