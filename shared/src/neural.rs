//! The neural learners' hyperparameters, one struct per learner, each default with where it
//! comes from (the `[dqn]`, `[ddpg]`, `[td3]` and `[lstm]` tables of a run's config). The
//! learners themselves are `maal_agents::learners::{dqn, td3, ddpg}` and `maal_agents::recognition::lstm`; the values live
//! here so that a run's `config.toml` holds every number it is a function of.
//!
//! Sources: CleanRL's `dqn.py`, `ddpg_continuous_action.py` and `td3_continuous_action.py`
//! (vwxyzjn/cleanrl), and the paper's Simple Navigation section for the recognizer. CleanRL's
//! TD3/DDPG runs are 1M steps, which was Simple Navigation's 40k episodes of 25 steps (1.6M
//! since its episodes last 40), so their schedules apply nearly as they are. Where we depart, it is said at the field, with the measurement
//! that made us.

use serde::{Deserialize, Serialize};

/// DQN's hyperparameters (CleanRL `dqn.py`, unless said otherwise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DqnConfig {
    /// CleanRL's 2.5e-4 (Adam). It was 1e-3 until Simple Navigation's greedy evaluation showed
    /// what that costs over a long run: with 1e-3 the DQN+MAAL leader touched its target in
    /// 0.97 of greedy episodes after 10k episodes and in 0.78 after 40k, and the team succeeded
    /// in 0.153; with 2.5e-4 the leader held 0.93-0.96 and the team reached 0.297 (seed 0,
    /// experiments/RESULTS.md). On `tests/fixtures/tiny.maze` (`dqn-maal`, 1,500 episodes,
    /// seeds 0-2) 2.5e-4 did as well: success 0.97, 0.92, 0.77 against 0.89, 0.79, 0.75.
    pub learning_rate: f64,
    /// CleanRL: 10,000 transitions; here 100,000. Measured on `tests/fixtures/tiny.maze`, `dqn`,
    /// 3,000 episodes: with 10,000 (the last ~250 episodes) the buffer lost the successes once
    /// epsilon fell, the Q-values rose to 3 (the best return is 1) and the greedy success fell
    /// to 0.03; with 100,000, double DQN, learning rate 1e-3 and batch 32 it rose to 0.80-0.87.
    pub buffer_size: usize,
    /// CleanRL: 0.99.
    pub gamma: f64,
    /// Target update weight (1 is a hard copy). CleanRL: 1.
    pub tau: f64,
    /// Environment steps between target updates. CleanRL: 500; here 200 (PyMARL's
    /// `target_update_interval`).
    pub target_network_frequency: u64,
    /// CleanRL: 128; here 32 (PyMARL's `batch_size`).
    pub batch_size: usize,
    /// Exploration rate at the start (CleanRL: 1 -> 0.05).
    pub start_e: f64,
    /// Exploration rate at the end of its decay.
    pub end_e: f64,
    /// Fraction of the run over which epsilon falls from `start_e` to `end_e`. CleanRL: 0.5 of
    /// the steps; here counted in episodes (Simple Navigation's all have the same length, so it is the
    /// same schedule; the maze's vary, and an episode-based schedule keeps resumes exact).
    pub exploration_fraction: f64,
    /// Environment steps before the first update. CleanRL: 10,000; here 1,000 (the maze's
    /// short runs).
    pub learning_starts: u64,
    /// Environment steps between updates. CleanRL: 10; here 4.
    pub train_frequency: u64,
    /// CleanRL: 120-84, ReLU.
    pub hidden: Vec<usize>,
    /// Double DQN (van Hasselt et al. 2016): the online network picks the next action, the
    /// target network values it. CleanRL: off; here on (the overestimation above).
    pub double: bool,
    /// Global gradient-norm limit, 0 for none. CleanRL: none; 10 as in PyMARL's `grad_norm_clip`
    /// (the MAAL issue asks for clipping, together with the Huber loss of `loss`).
    pub max_grad_norm: f64,
    /// Environment steps over which epsilon falls, as CleanRL counts it
    /// (`exploration_fraction * total_timesteps`); 0 (the default) counts
    /// `exploration_fraction` of the run's episodes instead. For domains whose episodes vary
    /// ten-fold in length as the agent learns (CartPole: 10 to 500 steps), a schedule in
    /// episodes explores for a number of steps no one chose.
    pub exploration_steps: u64,
    /// The TD loss: `mse` (CleanRL's `dqn.py`, the default) or `huber` (delta 1). Huber was
    /// the default until CartPole showed what it costs (docs/control.md): near CleanRL's
    /// settings, 0 of 6 runs kept balancing with Huber and 11 of 11 learned to with MSE. It
    /// caps every TD error's gradient at one, so the few transitions that end an episode, whose
    /// errors are the largest and say which action fails, weigh no more than any other.
    pub loss: TdLoss,
    /// Hindsight relabelling for a follower whose policy sees the goal it recognises (Simple
    /// Navigation): at the end of a training episode its transitions go into the replay buffer
    /// once more, relabelled as if it had recognised the revealed target from the first step
    /// (the goal part of the input `onehot(g)` and `aim` recomputed for the revealed target, the
    /// legibility term for it), as the tabular learners' `[learner] hindsight` does on the maze
    /// (Andrychowicz et al. 2017's idea on the recognised goal). The relabelled transitions
    /// count no step: the update schedule is the same. Nothing to relabel for an agent that is
    /// told its goal or sees no recognised goal (the leader, the maze's DQN, CartPole). On by
    /// default since issue 26 found the learned followers ignoring what they recognised: they
    /// touched the target as often when their prediction was wrong as when it was right, and
    /// trailed the agent they watch (docs/simple-navigation.md, experiments/RESULTS.md).
    pub hindsight: bool,
}

/// The TD error's loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TdLoss {
    Huber,
    Mse,
}

impl Default for DqnConfig {
    fn default() -> Self {
        DqnConfig {
            learning_rate: 2.5e-4,
            buffer_size: 100_000,
            gamma: 0.99,
            tau: 1.0,
            target_network_frequency: 200,
            batch_size: 32,
            start_e: 1.0,
            end_e: 0.05,
            exploration_fraction: 0.5,
            learning_starts: 1_000,
            train_frequency: 4,
            hidden: vec![120, 84],
            double: true,
            max_grad_norm: 10.0,
            exploration_steps: 0,
            loss: TdLoss::Mse,
            hindsight: true,
        }
    }
}

impl DqnConfig {
    /// CleanRL's `linear_schedule`: epsilon at `t` of `total` (steps or episodes).
    pub fn epsilon(&self, t: u64, total: u64) -> f64 {
        let duration = (self.exploration_fraction * total as f64).max(1.0);
        self.linear(t, duration)
    }

    /// Epsilon at episode `episode` of `episodes` after `steps` environment steps: over
    /// `exploration_steps` steps when set, else over `exploration_fraction` of the episodes.
    pub fn epsilon_at(&self, episode: u64, episodes: u64, steps: u64) -> f64 {
        if self.exploration_steps > 0 {
            self.linear(steps, self.exploration_steps as f64)
        } else {
            self.epsilon(episode, episodes)
        }
    }

    fn linear(&self, t: u64, duration: f64) -> f64 {
        let slope = (self.end_e - self.start_e) / duration;
        (slope * t as f64 + self.start_e).max(self.end_e.min(self.start_e))
    }

    /// Check ranges; the error names the key under `table`.
    pub fn validate(&self, table: &str) -> Result<(), (String, String)> {
        check_common(table, self.learning_rate, self.gamma, self.tau, self.batch_size, self.buffer_size, &self.hidden)?;
        for (k, v) in
            [("start_e", self.start_e), ("end_e", self.end_e), ("exploration_fraction", self.exploration_fraction)]
        {
            if !(0.0..=1.0).contains(&v) {
                return Err((format!("{table}.{k}"), format!("must be in [0, 1], got {v}")));
            }
        }
        if !(self.max_grad_norm.is_finite() && self.max_grad_norm >= 0.0) {
            return Err((format!("{table}.max_grad_norm"), format!("must be 0 or more, got {}", self.max_grad_norm)));
        }
        Ok(())
    }
}

/// TD3's hyperparameters (CleanRL `td3_continuous_action.py`, unless said otherwise); DDPG uses
/// the same struct with one critic and no target smoothing ([`Td3Config::ddpg`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Td3Config {
    /// CleanRL: 3e-4 for the actor and the critics.
    pub learning_rate: f64,
    /// CleanRL: 1e6 transitions; here 100,000 (the last 4,000 episodes), so that a checkpoint,
    /// which carries the buffer for an exact resume, stays in the tens of megabytes.
    pub buffer_size: usize,
    /// CleanRL: 0.99.
    pub gamma: f64,
    /// CleanRL: 0.005.
    pub tau: f64,
    /// CleanRL: 256; here 128 (speed, see `train_frequency`).
    pub batch_size: usize,
    /// Standard deviation of the Gaussian exploration noise. CleanRL: 0.1.
    pub exploration_noise: f64,
    /// Steps of uniform random actions before learning. CleanRL: 25,000 (625 episodes of Simple
    /// Navigation).
    pub learning_starts: u64,
    /// Environment steps between critic updates. CleanRL: 1 (an update every step); here 8.
    /// Measured on this machine, three agents of 64-64 networks: batch 256 every 4 steps ran
    /// 38 ms an episode once learning (about 25 min for 40k episodes), batch 128 every 8 steps
    /// 9 ms (about 6 min), against the 10-minute target.
    pub train_frequency: u64,
    /// Critic updates per actor (and target) update. CleanRL: 2.
    pub policy_frequency: u64,
    /// Target policy smoothing: noise standard deviation and clip. CleanRL TD3: 0.2 and 0.5;
    /// DDPG: none (0).
    pub policy_noise: f64,
    /// The clip of the target policy smoothing noise.
    pub noise_clip: f64,
    /// Two critics and the smaller of their targets (TD3), or one (DDPG).
    pub twin_critics: bool,
    /// CleanRL: 256-256, ReLU; here 64-64, the MPE baselines' width (openai/maddpg
    /// `num_units` 64), for speed on observations of 40 numbers.
    pub hidden: Vec<usize>,
    /// Hindsight relabelling for a follower whose policy sees the goal it recognises (Simple
    /// Navigation): at the end of a training episode its transitions go into the replay buffer
    /// once more, relabelled as if it had recognised the revealed target from the first step
    /// (the goal part of the input `onehot(g)` and `aim` recomputed for the revealed target, the
    /// legibility term for it), as the tabular learners' `[learner] hindsight` does on the maze
    /// (Andrychowicz et al. 2017's idea on the recognised goal). The relabelled transitions
    /// count no step: the update schedule is the same. Nothing to relabel for an agent that is
    /// told its goal or sees no recognised goal (the leader, the maze's DQN, CartPole). On by
    /// default since issue 26 found the learned followers ignoring what they recognised: they
    /// touched the target as often when their prediction was wrong as when it was right, and
    /// trailed the agent they watch (docs/simple-navigation.md, experiments/RESULTS.md).
    pub hindsight: bool,
}

impl Default for Td3Config {
    fn default() -> Self {
        Td3Config {
            learning_rate: 3e-4,
            buffer_size: 100_000,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 128,
            exploration_noise: 0.1,
            learning_starts: 25_000,
            train_frequency: 8,
            policy_frequency: 2,
            policy_noise: 0.2,
            noise_clip: 0.5,
            twin_critics: true,
            hidden: vec![64, 64],
            hindsight: true,
        }
    }
}

impl Td3Config {
    /// DDPG as CleanRL's `ddpg_continuous_action.py` has it: TD3's file without twin critics and
    /// target smoothing; every other default is the same in both files.
    pub fn ddpg() -> Self {
        Td3Config { twin_critics: false, policy_noise: 0.0, ..Td3Config::default() }
    }

    /// Check ranges; the error names the key under `table`.
    pub fn validate(&self, table: &str) -> Result<(), (String, String)> {
        check_common(table, self.learning_rate, self.gamma, self.tau, self.batch_size, self.buffer_size, &self.hidden)?;
        for (k, v) in [
            ("exploration_noise", self.exploration_noise),
            ("policy_noise", self.policy_noise),
            ("noise_clip", self.noise_clip),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err((format!("{table}.{k}"), format!("must be 0 or more, got {v}")));
            }
        }
        Ok(())
    }
}

/// The LSTM plan recognizer (paper, Simple Navigation section: an LSTM over the observed
/// agent's inputs and actions, a softmax over the targets at every step). Training: at episode
/// end on the revealed target, cross-entropy over every prefix, minibatches of revealed
/// episodes. The paper gives no numbers beyond the LSTM itself; ours are said here.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LstmConfig {
    /// Hidden units (the 64).
    pub hidden: usize,
    /// Adam learning rate (PyTorch's default 1e-3).
    pub learning_rate: f64,
    /// Revealed episodes kept for training.
    pub buffer_episodes: usize,
    /// Episodes per minibatch (32, as `maal bench nn` times it).
    pub batch_episodes: usize,
    /// One update every this many revealed episodes. 16: an update (batch 32, 25 steps) takes
    /// about 7 ms here, and a Simple Navigation run with observer-model P^i has 4 recognizers
    /// (two observers' and two own copies); every 4 episodes added 4 minutes to 40k episodes.
    pub train_every: u64,
    /// Global gradient-norm limit (0: none); 10 as the other learners.
    pub max_grad_norm: f64,
    /// Revealed episodes before the first update; until then the belief stays uniform.
    pub learning_starts: u64,
}

impl Default for LstmConfig {
    fn default() -> Self {
        LstmConfig {
            hidden: 64,
            learning_rate: 1e-3,
            buffer_episodes: 2_000,
            batch_episodes: 32,
            train_every: 16,
            max_grad_norm: 10.0,
            learning_starts: 100,
        }
    }
}

impl LstmConfig {
    pub fn validate(&self, table: &str) -> Result<(), (String, String)> {
        if self.batch_episodes == 0 || self.buffer_episodes == 0 {
            let k = if self.batch_episodes == 0 { "batch_episodes" } else { "buffer_episodes" };
            return Err((format!("{table}.{k}"), "must be at least 1".into()));
        }
        check_common(table, self.learning_rate, 0.0, 1.0, 1, 1, &[self.hidden])
    }
}

/// What an agent's policy network sees of the goal it pursues, after its observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PolicyInput {
    /// `onehot(g)`: the leader's target, an observer's predicted target (all zeros while
    /// undecided). The paper's `[o^i, onehot(g)]`.
    OneHot,
    /// The belief vector itself for an observer (the leader still gets its one-hot target).
    Belief,
    /// `onehot(g)` and then where the agent heads, relative to it (2 numbers): the target
    /// landmark's position for the leader and for a decided observer, the landmarks weighted
    /// by its belief while undecided (the scripted agents' aim).
    Aim,
}

fn check_common(
    table: &str,
    lr: f64,
    gamma: f64,
    tau: f64,
    batch: usize,
    buffer: usize,
    hidden: &[usize],
) -> Result<(), (String, String)> {
    let key = |k: &str| format!("{table}.{k}");
    if !(lr.is_finite() && lr > 0.0) {
        return Err((key("learning_rate"), format!("must be positive, got {lr}")));
    }
    if !(0.0..=1.0).contains(&gamma) {
        return Err((key("gamma"), format!("must be in [0, 1], got {gamma}")));
    }
    if !(tau > 0.0 && tau <= 1.0) {
        return Err((key("tau"), format!("must be in (0, 1], got {tau}")));
    }
    if batch == 0 || buffer == 0 {
        return Err((key(if batch == 0 { "batch_size" } else { "buffer_size" }), "must be at least 1".into()));
    }
    if hidden.contains(&0) {
        return Err((key("hidden"), format!("layers need at least 1 unit, got {hidden:?}")));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_their_checks() {
        let d = DqnConfig::default();
        assert_eq!(d.epsilon(0, 100), 1.0);
        assert!((d.epsilon(25, 100) - 0.525).abs() < 1e-12);
        assert_eq!(d.epsilon(100, 100), 0.05);
        assert!(d.validate("dqn").is_ok() && Td3Config::ddpg().validate("ddpg").is_ok());
        let bad = DqnConfig { hidden: vec![64, 0], ..d };
        assert_eq!(bad.validate("dqn").unwrap_err().0, "dqn.hidden");
        let bad = Td3Config { learning_rate: -1.0, ..Td3Config::default() };
        assert_eq!(bad.validate("td3").unwrap_err().0, "td3.learning_rate");
        assert!(LstmConfig { batch_episodes: 0, ..Default::default() }.validate("lstm").is_err());
    }
}
