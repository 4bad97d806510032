//! The hyperparameters of the centralized-training baselines (docs/baselines.md): the
//! value-decomposition family `[marl]` (IQL, VDN, QMIX, QTRAN, MAVEN, on PyMARL/EPyMARL's
//! `q_learner`), Central-V `[central_v]` (EPyMARL `maa2c`) and MADDPG/MATD3 `[maddpg]`
//! (openai/maddpg, JohannesAck/MATD3implementation). Every default names the file it comes
//! from; where we depart, the field says so.

use serde::{Deserialize, Serialize};

/// `[marl]`: IQL (neural), VDN, QMIX, QTRAN-base, QTRAN-alt and MAVEN.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MarlConfig {
    /// `vdn.yaml`/`qmix.yaml` `epsilon_start` 1.0.
    pub epsilon_start: f64,
    /// `epsilon_finish` 0.05.
    pub epsilon_finish: f64,
    /// `epsilon_anneal_time` 50,000 environment steps (linear, then constant).
    pub epsilon_anneal_steps: u64,
    /// `buffer_size` 5000 episodes.
    pub buffer_episodes: usize,
    /// `batch_size` 32 episodes: one train step per episode once the buffer holds this many.
    pub batch_episodes: usize,
    /// `target_update_interval` 200: a hard target copy every 200 train steps (EPyMARL's
    /// `target_update_interval_or_tau` 200).
    pub target_update_interval: u64,
    /// EPyMARL's `target_update_interval_or_tau` at or below 1: with `target_tau` above 0 the
    /// target networks follow the online ones softly after every train step,
    /// `target = tau * online + (1 - tau) * target`, and `target_update_interval` is not used.
    /// 0 (the default): hard copies every `target_update_interval` train steps.
    pub target_tau: f64,
    /// `gamma` 0.99.
    pub gamma: f64,
    /// L2 weight decay on the agent network's and QMIX's mixer's parameters (IQL, VDN,
    /// QMIX), added to the gradients after clipping, as PyTorch's `Adam(weight_decay=...)`
    /// adds it inside its step (commit 648a6e5 added it before the clip). None in the references (0, the default): a departure to try against QMIX's
    /// runaway mixer gain on Spread (experiments/RESULTS.md, issue 27).
    pub weight_decay: f64,
    /// `lr` 5e-4 (EPyMARL's `q_learner` uses Adam; PyMARL RMSprop, see `optimizer`).
    pub lr: f64,
    /// `adam` (EPyMARL) or `rmsprop` (PyMARL: alpha 0.99, eps 1e-5).
    pub optimizer: String,
    /// `grad_norm_clip` 10 (global L2 norm).
    pub grad_norm_clip: f64,
    /// Agent network hidden width (`hidden_dim`/`rnn_hidden_dim` 64).
    pub hidden: usize,
    /// EPyMARL's `use_rnn` (IQL, VDN, QMIX): the agent network is its GRU agent,
    /// Linear-ReLU-GRUCell-Linear, its hidden state carried through each episode and the
    /// sampled episodes unrolled in training. False (the default): its `use_rnn: false`
    /// network, Linear-ReLU-Linear-ReLU-Linear (our observations carry the full position state
    /// of the maze and of each agent's neighbourhood).
    pub use_rnn: bool,
    /// `double_q` true.
    pub double_q: bool,
    /// QMIX `mixing_embed_dim` 32.
    pub mixing_embed_dim: usize,
    /// QMIX `hypernet_embed` 64 (`hypernet_layers` 2).
    pub hypernet_embed: usize,
    /// QTRAN `mixing_embed_dim` 64 (the width of `Q_jt`, `V_jt` and QTRAN-alt's networks).
    pub qtran_embed_dim: usize,
    /// QTRAN `opt_loss` 1.
    pub opt_loss: f64,
    /// QTRAN-base `nopt_min_loss` 0.1 (`qtran.yaml`).
    pub nopt_min_loss: f64,
    /// QTRAN-alt `nopt_min_loss` 1 (MAVEN repo `qtran_smac.yaml`).
    pub alt_nopt_min_loss: f64,
    /// MAVEN `noise_dim` 2 (`noisemix_episode.yaml`).
    pub noise_dim: usize,
    /// MAVEN `mi_loss` 1 (`noisemix_episode.yaml`).
    pub mi_loss: f64,
    /// MAVEN `discrim_size` 32.
    pub discrim_size: usize,
    /// MAVEN's mixer hypernetwork width (`noise_embedding_dim`/`mixing_embed_dim` 32).
    pub noise_embed_dim: usize,
    /// MAVEN's agents as the reference's (`noise_rnn_agent.py`): the output layer a
    /// hypernetwork of `[z, agent id]`, `Q_i = h_i W`. Off by default: on our feed-forward
    /// agents that head scored below random play on simple_spread (`agents/src/marl/maven.rs`
    /// has the numbers), so by default `z` enters the agent network's input.
    pub maven_hyper_head: bool,
    /// EPyMARL's `standardise_rewards` (IQL, VDN, QMIX): each sampled batch's team rewards
    /// enter the TD target as `(r - mean) / sqrt(var)`, a running mean and variance over every
    /// batch so far. Off by default (PyMARL has none; the runs before issue 27 had none).
    pub standardise_rewards: bool,
    /// EPyMARL's `common_reward` (true): every agent learns from the team reward, the mean of
    /// the agents' rewards. False: IQL's agent `i` learns from its own reward alone (the other
    /// methods learn one team value and refuse it), as in the own-landmark check of issue 27.
    pub common_reward: bool,
}

impl Default for MarlConfig {
    fn default() -> Self {
        MarlConfig {
            epsilon_start: 1.0,
            epsilon_finish: 0.05,
            epsilon_anneal_steps: 50_000,
            buffer_episodes: 5000,
            batch_episodes: 32,
            target_update_interval: 200,
            target_tau: 0.0,
            gamma: 0.99,
            weight_decay: 0.0,
            lr: 5e-4,
            optimizer: "adam".into(),
            grad_norm_clip: 10.0,
            hidden: 64,
            use_rnn: false,
            double_q: true,
            mixing_embed_dim: 32,
            hypernet_embed: 64,
            qtran_embed_dim: 64,
            opt_loss: 1.0,
            nopt_min_loss: 0.1,
            alt_nopt_min_loss: 1.0,
            noise_dim: 2,
            mi_loss: 1.0,
            discrim_size: 32,
            noise_embed_dim: 32,
            maven_hyper_head: false,
            standardise_rewards: false,
            common_reward: true,
        }
    }
}

type Check = Result<(), (String, String)>;

fn positive(table: &str, k: &str, v: f64) -> Check {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err((format!("{table}.{k}"), format!("must be a positive number, got {v}")))
    }
}

fn non_negative(table: &str, k: &str, v: f64) -> Check {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err((format!("{table}.{k}"), format!("must be 0 or more, got {v}")))
    }
}

fn unit(table: &str, k: &str, v: f64) -> Check {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err((format!("{table}.{k}"), format!("must be in [0, 1], got {v}")))
    }
}

fn at_least_one(table: &str, k: &str, v: usize) -> Check {
    if v >= 1 {
        Ok(())
    } else {
        Err((format!("{table}.{k}"), "must be at least 1".into()))
    }
}

impl MarlConfig {
    pub fn validate(&self, table: &str) -> Check {
        unit(table, "epsilon_start", self.epsilon_start)?;
        unit(table, "epsilon_finish", self.epsilon_finish)?;
        unit(table, "gamma", self.gamma)?;
        unit(table, "target_tau", self.target_tau)?;
        non_negative(table, "weight_decay", self.weight_decay)?;
        positive(table, "lr", self.lr)?;
        non_negative(table, "grad_norm_clip", self.grad_norm_clip)?;
        for (k, v) in [("opt_loss", self.opt_loss), ("nopt_min_loss", self.nopt_min_loss)] {
            non_negative(table, k, v)?;
        }
        non_negative(table, "alt_nopt_min_loss", self.alt_nopt_min_loss)?;
        non_negative(table, "mi_loss", self.mi_loss)?;
        for (k, v) in [
            ("buffer_episodes", self.buffer_episodes),
            ("batch_episodes", self.batch_episodes),
            ("hidden", self.hidden),
            ("mixing_embed_dim", self.mixing_embed_dim),
            ("hypernet_embed", self.hypernet_embed),
            ("qtran_embed_dim", self.qtran_embed_dim),
            ("noise_dim", self.noise_dim),
            ("discrim_size", self.discrim_size),
            ("noise_embed_dim", self.noise_embed_dim),
            ("target_update_interval", self.target_update_interval as usize),
        ] {
            at_least_one(table, k, v)?;
        }
        if self.batch_episodes > self.buffer_episodes {
            return Err((
                format!("{table}.batch_episodes"),
                format!("{} is more than the buffer's {} episodes", self.batch_episodes, self.buffer_episodes),
            ));
        }
        if !matches!(self.optimizer.as_str(), "adam" | "rmsprop") {
            return Err((format!("{table}.optimizer"), format!("must be adam or rmsprop, got {:?}", self.optimizer)));
        }
        Ok(())
    }

    /// Epsilon after `steps` environment steps: PyMARL's `DecayThenFlatSchedule`,
    /// `max(finish, start - delta * t)`.
    pub fn epsilon(&self, steps: u64) -> f64 {
        let delta = (self.epsilon_start - self.epsilon_finish) / self.epsilon_anneal_steps.max(1) as f64;
        (self.epsilon_start - delta * steps as f64).max(self.epsilon_finish)
    }
}

/// `[explore]`: an exploration setting common to every centralized baseline (the `[marl]`
/// methods, Central-V, MAPPO/IPPO, MADDPG/MATD3), none of the references': issue 27's answer to
/// a maze whose success a random team almost never meets (`maal maze chance`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExploreConfig {
    /// A count-based exploration bonus (Strehl and Littman 2008; Tang et al. 2017's
    /// #Exploration with exact counts): every agent's training reward for a step gains
    /// `count_bonus / sqrt(n(s'))`, `n(s')` the training steps so far that reached the
    /// environment state `s'` (the maze's agent cells and goal), this one included. The
    /// neural counterpart of the tabular learners' optimistic initial values. Evaluation
    /// episodes get none and count nothing; results report the environment's reward. 0 (the
    /// default) is off. The maze only: a continuous state is never seen twice.
    pub count_bonus: f64,
}

impl Default for ExploreConfig {
    fn default() -> Self {
        ExploreConfig { count_bonus: 0.0 }
    }
}

impl ExploreConfig {
    pub fn validate(&self, table: &str) -> Check {
        non_negative(table, "count_bonus", self.count_bonus)
    }
}

/// `[central_v]`: Central-V, EPyMARL's `maa2c` with the `cv_critic`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CentralVConfig {
    /// `batch_size` 10 episodes, on-policy: one update per 10 episodes, on them.
    pub batch_episodes: usize,
    /// `lr` 5e-4, Adam, for the actor and the critic.
    pub lr: f64,
    /// `gamma` 0.99.
    pub gamma: f64,
    /// `hidden_dim` 128, the actor's width and the critic's (`centralV.py`: 128-128).
    pub hidden: usize,
    /// `entropy_coef` 0.01.
    pub entropy_coef: f64,
    /// `q_nstep` 5: n-step returns bootstrapped from the target critic.
    pub nstep: usize,
    /// `target_update_interval_or_tau` 0.01: a soft target update after every update.
    pub tau: f64,
    /// `grad_norm_clip` 10.
    pub grad_norm_clip: f64,
}

impl Default for CentralVConfig {
    fn default() -> Self {
        CentralVConfig {
            batch_episodes: 10,
            lr: 5e-4,
            gamma: 0.99,
            hidden: 128,
            entropy_coef: 0.01,
            nstep: 5,
            tau: 0.01,
            grad_norm_clip: 10.0,
        }
    }
}

impl CentralVConfig {
    pub fn validate(&self, table: &str) -> Check {
        at_least_one(table, "batch_episodes", self.batch_episodes)?;
        at_least_one(table, "hidden", self.hidden)?;
        at_least_one(table, "nstep", self.nstep)?;
        positive(table, "lr", self.lr)?;
        unit(table, "gamma", self.gamma)?;
        unit(table, "tau", self.tau)?;
        non_negative(table, "entropy_coef", self.entropy_coef)?;
        non_negative(table, "grad_norm_clip", self.grad_norm_clip)
    }
}

/// `[ppo]`: MAPPO and IPPO, EPyMARL @cbc38c0's `mappo.yaml` and `ippo.yaml` (the same keys;
/// MAPPO's critic sees the state, IPPO's each agent's own input): Central-V's on-policy batches
/// and n-step returns, with `epochs` passes over each batch and the clipped surrogate
/// `min(rho A, clip(rho, 1 - eps_clip, 1 + eps_clip) A)`, `rho = pi(u|o) / pi_old(u|o)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// `batch_size` 10 episodes (`batch_size_run` 10 parallel environments), on-policy.
    pub batch_episodes: usize,
    /// `lr` 3e-4, Adam, for the actor and the critic.
    pub lr: f64,
    /// `gamma` 0.99.
    pub gamma: f64,
    /// `hidden_dim` 128, the actor's width and the critic's.
    pub hidden: usize,
    /// `entropy_coef` 0.001.
    pub entropy_coef: f64,
    /// `q_nstep` 5: n-step returns bootstrapped from the target critic.
    pub nstep: usize,
    /// `target_update_interval_or_tau` 0.01: a soft target update after every batch.
    pub tau: f64,
    /// `grad_norm_clip` 10.
    pub grad_norm_clip: f64,
    /// `epochs` 4: passes over each batch, each one critic and one actor step.
    pub epochs: usize,
    /// `eps_clip` 0.2.
    pub eps_clip: f64,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            batch_episodes: 10,
            lr: 3e-4,
            gamma: 0.99,
            hidden: 128,
            entropy_coef: 0.001,
            nstep: 5,
            tau: 0.01,
            grad_norm_clip: 10.0,
            epochs: 4,
            eps_clip: 0.2,
        }
    }
}

impl PpoConfig {
    /// Central-V's settings of the same names (the actor-critic that PPO's passes run).
    pub fn actor_critic(&self) -> CentralVConfig {
        CentralVConfig {
            batch_episodes: self.batch_episodes,
            lr: self.lr,
            gamma: self.gamma,
            hidden: self.hidden,
            entropy_coef: self.entropy_coef,
            nstep: self.nstep,
            tau: self.tau,
            grad_norm_clip: self.grad_norm_clip,
        }
    }

    pub fn validate(&self, table: &str) -> Check {
        self.actor_critic().validate(table)?;
        at_least_one(table, "epochs", self.epochs)?;
        if !(self.eps_clip > 0.0 && self.eps_clip < 1.0) {
            return Err((format!("{table}.eps_clip"), format!("must be in (0, 1), got {}", self.eps_clip)));
        }
        Ok(())
    }
}

/// `[maddpg]`: MADDPG and MATD3 (openai/maddpg `train.py`, `trainer/maddpg.py`; MATD3 from
/// JohannesAck/MATD3implementation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaddpgConfig {
    /// `--lr` 1e-2, Adam, actors and critics.
    pub lr: f64,
    /// `--gamma` 0.95.
    pub gamma: f64,
    /// `--batch-size` 1024 transitions.
    pub batch_size: usize,
    /// `--num-units` 64: two hidden ReLU layers in every actor and critic.
    pub hidden: usize,
    /// `buffer_size` 1e6 transitions.
    pub buffer_size: usize,
    /// Updates start once the buffer holds `max_replay_buffer_len` = batch 1024 x 25 = 25,600
    /// transitions.
    pub learning_starts: usize,
    /// One update (every agent) every 100 environment steps (`t % 100`).
    pub update_every: u64,
    /// Polyak `tau` 0.01 (`make_update_exp`: `target = 0.99 target + 0.01 online`).
    pub tau: f64,
    /// `clip_by_norm` 0.5, per variable (weight matrix and bias separately).
    pub grad_clip: f64,
    /// The actor's `1e-3 * mean(logits^2)` regulariser.
    pub logits_reg: f64,
    /// Gumbel-softmax temperature (1 in openai/maddpg's `SoftCategoricalPd`).
    pub gumbel_temperature: f64,
    /// MATD3 `--policy-update-rate` 2: the actors and targets move every 2nd critic update.
    pub policy_delay: u64,
    /// MATD3 `--use-critic-noise` (off by default): N(0, `target_noise`) clipped at
    /// `target_noise_clip` on the target actions.
    pub target_smoothing: bool,
    /// The target smoothing noise's standard deviation.
    pub target_noise: f64,
    /// The target smoothing noise's clip.
    pub target_noise_clip: f64,
}

impl Default for MaddpgConfig {
    fn default() -> Self {
        MaddpgConfig {
            lr: 1e-2,
            gamma: 0.95,
            batch_size: 1024,
            hidden: 64,
            buffer_size: 1_000_000,
            learning_starts: 25_600,
            update_every: 100,
            tau: 0.01,
            grad_clip: 0.5,
            logits_reg: 1e-3,
            gumbel_temperature: 1.0,
            policy_delay: 2,
            target_smoothing: false,
            target_noise: 0.2,
            target_noise_clip: 0.5,
        }
    }
}

impl MaddpgConfig {
    pub fn validate(&self, table: &str) -> Check {
        positive(table, "lr", self.lr)?;
        unit(table, "gamma", self.gamma)?;
        unit(table, "tau", self.tau)?;
        positive(table, "gumbel_temperature", self.gumbel_temperature)?;
        for (k, v) in [
            ("grad_clip", self.grad_clip),
            ("logits_reg", self.logits_reg),
            ("target_noise", self.target_noise),
            ("target_noise_clip", self.target_noise_clip),
        ] {
            non_negative(table, k, v)?;
        }
        for (k, v) in [
            ("batch_size", self.batch_size),
            ("hidden", self.hidden),
            ("buffer_size", self.buffer_size),
            ("update_every", self.update_every as usize),
            ("policy_delay", self.policy_delay as usize),
        ] {
            at_least_one(table, k, v)?;
        }
        if self.batch_size > self.buffer_size {
            return Err((
                format!("{table}.batch_size"),
                format!("{} is more than the buffer's {}", self.batch_size, self.buffer_size),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epsilon_anneals_linearly_then_stays() {
        let c = MarlConfig::default();
        assert_eq!(c.epsilon(0), 1.0);
        assert!((c.epsilon(25_000) - 0.525).abs() < 1e-12);
        assert!((c.epsilon(50_000) - 0.05).abs() < 1e-12);
        assert_eq!(c.epsilon(1_000_000), 0.05);
    }

    #[test]
    fn bad_values_name_their_key() {
        let c = MarlConfig { batch_episodes: 6000, ..Default::default() };
        assert_eq!(c.validate("marl").unwrap_err().0, "marl.batch_episodes");
        let c = MarlConfig { optimizer: "sgd".into(), ..Default::default() };
        assert_eq!(c.validate("marl").unwrap_err().0, "marl.optimizer");
        let c = MaddpgConfig { tau: 2.0, ..Default::default() };
        assert_eq!(c.validate("maddpg").unwrap_err().0, "maddpg.tau");
        let c = CentralVConfig { nstep: 0, ..Default::default() };
        assert_eq!(c.validate("central_v").unwrap_err().0, "central_v.nstep");
    }
}
