//! What a run is configured by: [`TrainConfig`], every choice of one training run (its length,
//! seed, checkpoints, evaluation, and the tables of the domain, the learner and MAAL), and the
//! schedules read from it. Its keys: docs/config.md.

use serde::{Deserialize, Serialize};

use super::*;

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
    /// Training episodes (evaluation episodes are not counted).
    pub episodes: u64,
    /// The run's seed: a run is a function of its config and seed.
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
    /// The centralized baselines' common exploration setting.
    pub explore: ExploreConfig,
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
            explore: ExploreConfig::default(),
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
