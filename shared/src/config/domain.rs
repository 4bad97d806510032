//! What a domain is configured by: which one runs ([`EnvKind`]), the maze's rules
//! ([`MazeRules`], `[rules]`) and every domain's `[env]` table ([`EnvConfig`]), with the keys
//! each domain reads (a key of another domain is refused by name). Their keys: docs/config.md.

use serde::{Deserialize, Serialize};

use super::*;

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
    /// The domain: maze, simple-navigation, simple-spread, cartpole or pendulum.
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
    /// Obstacle radius (Simple Navigation's obstacles).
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
        | "action_inference_temperature"
        | "explore" => Some(&[EnvKind::Maze]),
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
