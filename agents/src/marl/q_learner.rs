//! IQL (neural), VDN and QMIX: PyMARL/EPyMARL's `learners/q_learner.py` with no mixer, the
//! `vdn` mixer, or the `qmix` mixer ([`super::qmix`]).
//!
//! Defaults ([`MarlConfig`], `[marl]`): `vdn.yaml`/`qmix.yaml`/`iql.yaml` of EPyMARL @cbc38c0 —
//! epsilon 1.0 -> 0.05 over 50,000 env steps, a buffer of 5000 episodes, batches of 32 episodes
//! (one train step per episode once 32 are stored), a hard target copy every 200 train steps,
//! gamma 0.99, Adam 5e-4, global gradient clip 10, double Q, one agent network shared by all
//! agents with the agent id one-hot in its input.
//!
//! The update, for the sampled episodes' transitions `(tau_t, u_t, r_t, tau_{t+1})`:
//! `y = r + gamma (1 - terminated) Q_tot^-(tau_{t+1}, argmax_u Q_i(tau_{t+1}, u))` (the
//! argmax of the online network: double Q), `L = mean (Q_tot(tau_t, u_t) - y)^2` over
//! transitions (PyMARL's masked mean: padding is never built here). `Q_tot` is `Q_i` itself
//! for IQL (the mean then runs over agents too), `sum_i Q_i` for VDN, the mixer's for QMIX.
//!
//! The agent network is EPyMARL's non-recurrent one (`use_rnn: false`, a batch is then a set
//! of transitions), or with `[marl] use_rnn` its GRU agent, unrolled over the sampled episodes
//! ([`super::rnn`]). Departures, said once: the team reward is the mean of the agents' rewards (the paper's score);
//! `standardise_rewards` is off unless set ([`RunningMeanStd`]); with `common_reward = false`
//! IQL's agent `i` learns from its own reward instead of the team's.

use std::sync::Arc;

use ndarray::Array2;
use serde::{Deserialize, Serialize};

use maal_shared::config::{Algorithm, MarlConfig, TrainConfig};
use maal_shared::seeding::{trainer_rng, Rng};
use maal_shared::spec::EnvSpec;
use maal_shared::wire::{ActionData, Observation};

use super::episodes::{Actions, Collector, Episode, EpisodeBuffer, Featurizer, RunningMeanStd, Steps};
use super::qmix::QmixMixer;
use super::rnn::{RnnAgent, RnnCache};
use super::trainer::{episode_batch_fields, EpisodeBatch};
use super::{act_epsilon_greedy, argmax, current_inputs, greedy_rows, AgentCache, AgentNet, MarlError, Optimiser};
use crate::nn::{clip_grad_norm, gather_rows, Batch, Parameters, F};

/// How the agents' values are combined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mixing {
    /// IQL: each agent learns its own `Q_i` on the team reward.
    None,
    /// VDN: `Q_tot = sum_i Q_i`.
    Sum,
    /// QMIX: the monotonic mixer over the state.
    Qmix,
}

impl Mixing {
    fn name(self) -> &'static str {
        match self {
            Mixing::None => "iql",
            Mixing::Sum => "vdn",
            Mixing::Qmix => "qmix",
        }
    }
}

/// The agent network: feed-forward, or recurrent (`use_rnn`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum QAgent {
    Feedforward(Box<AgentNet>),
    Recurrent(Box<RnnAgent>),
}

/// What a train step's backward pass needs of the agent network's forward one.
enum QCache {
    Feedforward(AgentCache),
    Recurrent(RnnCache),
}

impl QCache {
    fn q(&self) -> &Array2<F> {
        match self {
            QCache::Feedforward(c) => &c.q,
            QCache::Recurrent(c) => &c.q,
        }
    }
}

impl QAgent {
    /// The Q-values of inputs `x` `(rows, agent_dim)`: the recurrent network's from a zero
    /// hidden state (an episode's first step).
    pub fn q(&self, x: &Array2<F>) -> Array2<F> {
        match self {
            QAgent::Feedforward(a) => a.q(x),
            QAgent::Recurrent(r) => r.step(x, &mut r.initial(x.nrows())),
        }
    }

    /// `xb`: `b.x` as a [`Batch`], which only the feed-forward network reads.
    fn forward_cached(&self, xb: Option<&Batch>, b: &Steps) -> QCache {
        match self {
            QAgent::Feedforward(a) => QCache::Feedforward(a.forward_cached_batch(xb.expect("a feed-forward batch"))),
            QAgent::Recurrent(r) => QCache::Recurrent(r.forward_cached(b)),
        }
    }

    fn q_steps(&self, xb: Option<&Batch>, b: &Steps) -> Array2<F> {
        match self {
            QAgent::Feedforward(a) => a.q_batch(xb.expect("a feed-forward batch")),
            QAgent::Recurrent(r) => r.q_steps(b),
        }
    }

    fn backward(&mut self, c: &QCache, gq: &Array2<F>) {
        match (self, c) {
            (QAgent::Feedforward(a), QCache::Feedforward(c)) => a.backward(c, gq, None),
            (QAgent::Recurrent(r), QCache::Recurrent(c)) => r.backward(c, gq),
            _ => unreachable!("a cache of the same network"),
        }
    }
}

impl Parameters for QAgent {
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        match self {
            QAgent::Feedforward(a) => a.visit(f),
            QAgent::Recurrent(r) => r.visit(f),
        }
    }
    fn values(&self, f: &mut dyn FnMut(&[F])) {
        match self {
            QAgent::Feedforward(a) => a.values(f),
            QAgent::Recurrent(r) => r.values(f),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QLearner {
    pub mixing: Mixing,
    pub cfg: MarlConfig,
    pub featurizer: Featurizer,
    pub collector: Collector,
    pub buffer: EpisodeBuffer,
    pub agent: QAgent,
    pub target_agent: QAgent,
    pub mixer: Option<QmixMixer>,
    pub target_mixer: Option<QmixMixer>,
    opt: Optimiser,
    rng: Rng,
    pub train_steps: u64,
    pub last_loss: Option<f64>,
    /// The team rewards' running statistics (`standardise_rewards`).
    pub reward_stats: RunningMeanStd,
    /// A frozen copy for greedy evaluation ([`JointTrainer::evaluator`]): acts without
    /// exploration, keeps no episode, learns nothing.
    #[serde(skip)]
    pub greedy: bool,
    /// The recurrent agents' hidden states in the current episode `(n, H)`.
    #[serde(skip)]
    hidden: Array2<F>,
}

impl QLearner {
    pub fn new(spec: &EnvSpec, config: &TrainConfig, state_dim: usize) -> Result<Self, MarlError> {
        let mixing = match config.algorithm {
            Algorithm::Iql => Mixing::None,
            Algorithm::Vdn => Mixing::Sum,
            Algorithm::Qmix => Mixing::Qmix,
            a => return Err(MarlError::Spec(format!("{} is not iql, vdn or qmix", a.name()))),
        };
        let actions = Actions::of(spec).map_err(MarlError::Spec)?;
        if actions.continuous {
            return Err(MarlError::Spec(format!("{} needs discrete actions", mixing.name())));
        }
        let cfg = config.marl.clone();
        let featurizer = Featurizer::new(spec, state_dim, true);
        let mut rng = trainer_rng(config.seed);
        let agent = if cfg.use_rnn {
            QAgent::Recurrent(Box::new(RnnAgent::new(featurizer.agent_dim(), cfg.hidden, actions.n, &mut rng)))
        } else {
            QAgent::Feedforward(Box::new(AgentNet::new(featurizer.agent_dim(), cfg.hidden, actions.n, &mut rng)))
        };
        let mixer = (mixing == Mixing::Qmix).then(|| {
            QmixMixer::new(
                featurizer.state_dim(),
                featurizer.n_agents,
                cfg.mixing_embed_dim,
                2,
                cfg.hypernet_embed,
                &mut rng,
            )
        });
        Ok(QLearner {
            mixing,
            collector: Collector::new(&featurizer, actions, true),
            buffer: EpisodeBuffer::new(cfg.buffer_episodes),
            target_agent: agent.clone(),
            agent,
            target_mixer: mixer.clone(),
            mixer,
            opt: Optimiser::new(&cfg.optimizer, cfg.lr),
            featurizer,
            cfg,
            rng,
            train_steps: 0,
            last_loss: None,
            reward_stats: RunningMeanStd::default(),
            greedy: false,
            hidden: Array2::zeros((0, 0)),
        })
    }

    /// Every agent's greedy action for inputs `x` `(n, agent_dim)`.
    pub fn greedy(&self, x: &Array2<F>) -> Vec<usize> {
        greedy_rows(&self.agent.q(x))
    }

    /// One train step on `batch_episodes` sampled episodes; returns the loss.
    pub fn train(&mut self) -> f64 {
        let which = self.buffer.sample(self.cfg.batch_episodes, &mut self.rng);
        let mut b = Steps::gather(&self.featurizer, &self.buffer, &which);
        let common = self.cfg.common_reward;
        if self.cfg.standardise_rewards {
            let r = if common { &mut b.r } else { &mut b.own };
            self.reward_stats.update(r);
            self.reward_stats.standardise(r);
        }
        let (n, k) = (b.n, b.k());
        // one batch for both feed-forward networks: its nonzeros are found once (the recurrent
        // network reads the inputs step by step instead)
        let xb = matches!(self.agent, QAgent::Feedforward(_)).then(|| Batch::new(b.x.clone()));
        let cache = self.agent.forward_cached(xb.as_ref(), &b);
        let qt = self.target_agent.q_steps(xb.as_ref(), &b);
        let q = cache.q();
        let mut chosen = Array2::zeros((k, n));
        let mut next = Array2::zeros((k, n));
        for j in 0..k {
            let s = b.row[j];
            for i in 0..n {
                chosen[[j, i]] = q[[s * n + i, b.u[j * n + i]]];
                let r1 = (s + 1) * n + i;
                let pick = if self.cfg.double_q { q.row(r1) } else { qt.row(r1) };
                next[[j, i]] = qt[[r1, argmax(pick.as_slice().expect("standard layout"))]];
            }
        }
        let gamma = self.cfg.gamma as F;
        let bootstrap = |j: usize| gamma * (1.0 - b.terminal[j]);
        let mut g_chosen = Array2::zeros((k, n));
        self.agent.zero_grad();
        let loss = match self.mixing {
            Mixing::None => {
                let mut sum = 0.0f64;
                let scale = 2.0 / (k * n) as F;
                for j in 0..k {
                    for i in 0..n {
                        let r = if common { b.r[j] } else { b.own[j * n + i] };
                        let d = chosen[[j, i]] - (r + bootstrap(j) * next[[j, i]]);
                        sum += (d * d) as f64;
                        g_chosen[[j, i]] = scale * d;
                    }
                }
                sum / (k * n) as f64
            }
            Mixing::Sum => {
                let mut sum = 0.0f64;
                for j in 0..k {
                    let d = chosen.row(j).sum() - (b.r[j] + bootstrap(j) * next.row(j).sum());
                    sum += (d * d) as f64;
                    g_chosen.row_mut(j).fill(2.0 * d / k as F);
                }
                sum / k as f64
            }
            Mixing::Qmix => {
                let rows: Vec<usize> = b.row.clone();
                let rows1: Vec<usize> = b.row.iter().map(|r| r + 1).collect();
                let sd = b.s.ncols();
                let s0 = gather_rows(b.s.as_slice().expect("standard layout"), sd, &rows);
                let s1 = gather_rows(b.s.as_slice().expect("standard layout"), sd, &rows1);
                let mixer = self.mixer.as_mut().expect("qmix has a mixer");
                mixer.zero_grad();
                let mc = mixer.forward_cached_batch(&chosen, Batch::new(Arc::new(s0)));
                let target = self.target_mixer.as_ref().expect("qmix has a target mixer");
                let y1 = target.forward_batch(&next, &Batch::new(Arc::new(s1)));
                let mut gy = Array2::zeros((k, 1));
                let mut sum = 0.0f64;
                for j in 0..k {
                    let d = mc.out[[j, 0]] - (b.r[j] + bootstrap(j) * y1[[j, 0]]);
                    sum += (d * d) as f64;
                    gy[[j, 0]] = 2.0 * d / k as F;
                }
                g_chosen = mixer.backward(&mc, &gy);
                sum / k as f64
            }
        };
        let mut gq = Array2::zeros(q.raw_dim());
        for j in 0..k {
            for i in 0..n {
                gq[[b.row[j] * n + i, b.u[j * n + i]]] += g_chosen[[j, i]];
            }
        }
        self.agent.backward(&cache, &gq);
        let mut params: Vec<&mut dyn Parameters> = vec![&mut self.agent];
        if let Some(m) = self.mixer.as_mut() {
            params.push(m);
        }
        let mut joint = super::Joint(params);
        clip_grad_norm(&mut joint, self.cfg.grad_norm_clip as F);
        if self.cfg.weight_decay > 0.0 {
            // L2 on every weight after the clip, as PyTorch's `Adam(weight_decay)` adds it
            // inside `step()`: `g += lambda * theta`
            let wd = self.cfg.weight_decay as F;
            joint.visit(&mut |p, g| g.iter_mut().zip(p.iter()).for_each(|(g, p)| *g += wd * p));
        }
        self.opt.step(&mut joint);
        self.train_steps += 1;
        super::update_target(&self.cfg, self.train_steps, &mut self.target_agent, &self.agent);
        if let (Some(t), Some(m)) = (self.target_mixer.as_mut(), self.mixer.as_ref()) {
            super::update_target(&self.cfg, self.train_steps, t, m);
        }
        loss
    }
}

impl EpisodeBatch for QLearner {
    fn method(&self) -> &'static str {
        self.mixing.name()
    }

    episode_batch_fields!(buffer);

    fn store(&mut self, episode: Episode) -> bool {
        self.buffer.push(episode);
        self.buffer.len() >= self.cfg.batch_episodes
    }

    fn train_batch(&mut self) -> f64 {
        self.train()
    }

    fn act(&mut self, _obs: &[Observation], actions: &mut [ActionData]) {
        let x = current_inputs(&self.featurizer, &self.collector);
        let q = match &self.agent {
            QAgent::Feedforward(a) => a.q(&x),
            QAgent::Recurrent(r) => {
                if self.collector.current.len == 0 || self.hidden.nrows() != x.nrows() {
                    // an episode's first step: every agent's hidden state from zero
                    self.hidden = r.initial(x.nrows());
                }
                r.step(&x, &mut self.hidden)
            }
        };
        let eps = if self.greedy { 0.0 } else { self.cfg.epsilon(self.collector.env_steps) };
        act_epsilon_greedy(&q, eps, &mut self.rng, &mut self.collector, &mut actions[..self.featurizer.n_agents]);
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{matrix_config, matrix_inputs, matrix_spec, play, play_two_steps, PAYOFF};
    use super::*;
    use crate::marl::JointTrainer;

    fn greedy_joint(l: &QLearner) -> (usize, usize) {
        let g = l.greedy(&matrix_inputs(&l.featurizer));
        (g[0], g[1])
    }

    /// The QTRAN paper's check: under uniform exploration VDN and QMIX, which can only
    /// represent monotonic combinations, settle on a joint action worth less than the 8.
    #[test]
    fn vdn_and_qmix_miss_the_optimum_of_the_matrix_game() {
        for algorithm in [Algorithm::Vdn, Algorithm::Qmix] {
            for seed in 0..3 {
                let c = matrix_config(algorithm, seed);
                let mut l = QLearner::new(&matrix_spec(), &c, 1).unwrap();
                play(&mut l, 1500);
                let (a, b) = greedy_joint(&l);
                assert!(PAYOFF[a][b] < 8.0, "{} seed {seed} found the optimum ({a}, {b})", algorithm.name());
                assert!(l.last_loss.unwrap().is_finite());
            }
        }
    }

    #[test]
    fn vdn_learns_the_least_squares_additive_values_of_the_matrix_game() {
        // Under uniform play VDN's fit is the least-squares additive one, Q_1(a) + Q_2(b) =
        // row mean + column mean - overall mean of the stored payoffs (about -3.56 for (1, 1)
        // with exact frequencies); computed here from what the buffer holds.
        let mut c = matrix_config(Algorithm::Vdn, 0);
        c.marl.buffer_episodes = 2000;
        c.marl.lr = 5e-4;
        let mut l = QLearner::new(&matrix_spec(), &c, 1).unwrap();
        play(&mut l, 6000);
        let (mut row, mut col, mut all) = ((0.0, 0.0), (0.0, 0.0), (0.0, 0.0));
        for k in 0..l.buffer.len() {
            let e = l.buffer.get(k);
            let (a, b, r) = (e.action_index[0], e.action_index[1], e.rewards[0] as f64);
            all = (all.0 + r, all.1 + 1.0);
            if a == 1 {
                row = (row.0 + r, row.1 + 1.0);
            }
            if b == 1 {
                col = (col.0 + r, col.1 + 1.0);
            }
        }
        let want = row.0 / row.1 + col.0 / col.1 - all.0 / all.1;
        let q = l.agent.q(&matrix_inputs(&l.featurizer));
        let total = (q[[0, 1]] + q[[1, 1]]) as f64;
        assert!((total - want).abs() < 0.5, "Q_1(1) + Q_2(1) = {total}, least squares {want}");
        let best = (q[[0, 0]] + q[[1, 0]]) as f64;
        assert!(best < total, "the optimum's decomposed value {best} is not below {total}");
    }

    /// `common_reward = false`: IQL's agent `i` fits its own reward. In a one-step game where
    /// agent 0 is paid 1 for action 0 and agent 1 is paid 4 for action 2 (nothing else pays),
    /// uniform play over 3 actions makes agent 0's values 1 and 0 on its own reward; on the
    /// team's (the mean) they are 0.5 and 0, each plus half agent 1's expected 4/3.
    #[test]
    fn iql_on_own_rewards_fits_each_agents_own_payoff() {
        use super::super::testing::obs;
        for common in [false, true] {
            let mut c = matrix_config(Algorithm::Iql, 0);
            c.marl.common_reward = common;
            c.marl.buffer_episodes = 2000;
            let mut l = QLearner::new(&matrix_spec(), &c, 1).unwrap();
            let mut actions = [ActionData::NONE; 2];
            for e in 0..4000 {
                l.step(&[obs(e, 0, 0, 0.0, false), obs(e, 0, 1, 0.0, false)], &[1.0], &mut actions).unwrap();
                let r0 = if actions[0].discrete == 0 { 1.0 } else { 0.0 };
                let r1 = if actions[1].discrete == 2 { 4.0 } else { 0.0 };
                l.step(&[obs(e, 1, 0, r0, true), obs(e, 1, 1, r1, true)], &[1.0], &mut actions).unwrap();
            }
            let q = l.agent.q(&matrix_inputs(&l.featurizer));
            let (want0, want1, other) =
                if common { (0.5 + 2.0 / 3.0, 2.0 / 3.0, 2.0 + 1.0 / 6.0) } else { (1.0, 0.0, 4.0) };
            assert!((q[[0, 0]] - want0).abs() < 0.15 && (q[[0, 1]] - want1).abs() < 0.15, "common {common}: {q}");
            assert!((q[[1, 2]] - other).abs() < 0.3, "common {common}: agent 1 {q}");
        }
    }

    /// `standardise_rewards`: the running statistics follow the sampled rewards (uniform play:
    /// the payoffs' mean -40/9 and variance), and VDN then fits the standardised payoffs, so
    /// `Q_1(1) + Q_2(1)` is the least-squares value standardised, `(-3.56 + 40/9) / sd`.
    #[test]
    fn standardised_rewards_are_fitted_standardised() {
        let mut c = matrix_config(Algorithm::Vdn, 0);
        c.marl.buffer_episodes = 2000;
        c.marl.lr = 5e-4;
        c.marl.standardise_rewards = true;
        let mut l = QLearner::new(&matrix_spec(), &c, 1).unwrap();
        play(&mut l, 6000);
        let flat: Vec<f64> = PAYOFF.iter().flatten().map(|&v| v as f64).collect();
        let mean = flat.iter().sum::<f64>() / 9.0;
        let var = flat.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 9.0;
        let st = &l.reward_stats;
        assert!((st.mean - mean).abs() < 0.2 && (st.var / var - 1.0).abs() < 0.1, "{st:?} against {mean}, {var}");
        let q = l.agent.q(&matrix_inputs(&l.featurizer));
        let total = (q[[0, 1]] + q[[1, 1]]) as f64;
        let want = (-32.0 / 9.0 - mean) / var.sqrt();
        assert!((total - want).abs() < 0.1, "Q_1(1) + Q_2(1) = {total}, standardised least squares {want}");
        // off, the statistics are never touched
        c.marl.standardise_rewards = false;
        let mut off = QLearner::new(&matrix_spec(), &c, 1).unwrap();
        play(&mut off, 100);
        assert_eq!(off.reward_stats, RunningMeanStd::default());
    }

    /// Bootstrapping across steps: in a two-step game whose second step pays 1 only for the
    /// joint action (0, 0), uniform play makes VDN's fit of step 1 the least-squares additive
    /// one (greedy sum `Q_1(0) + Q_2(0) = 1/3 + 1/3 - 1/9 = 5/9`), so every joint action at
    /// step 0 is worth `gamma * 5/9`; an IQL agent's fit of step 1 is its row mean (greedy 1/3),
    /// so its step-0 values are `gamma / 3`. A target taken from the wrong step, or a reward
    /// on the wrong transition, moves these.
    #[test]
    fn values_bootstrap_from_the_next_step() {
        let payoff = [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
        for (algorithm, want0) in [(Algorithm::Vdn, 0.99 * 5.0 / 9.0), (Algorithm::Iql, 0.99 / 3.0)] {
            let mut c = matrix_config(algorithm, 0);
            c.marl.buffer_episodes = 2000;
            c.marl.lr = 5e-4;
            let mut spec = matrix_spec();
            spec.max_steps = 2;
            let mut l = QLearner::new(&spec, &c, 1).unwrap();
            play_two_steps(&mut l, 6000, payoff);
            let mut x = Array2::zeros((2, l.featurizer.agent_dim()));
            for i in 0..2 {
                l.featurizer.agent_input(&[0.0], maal_shared::wire::NO_GOAL, i, x.row_mut(i).as_slice_mut().unwrap());
            }
            let q = l.agent.q(&x);
            for a in 0..3 {
                let v = match algorithm {
                    Algorithm::Vdn => (q[[0, a]] + q[[1, a]]) as f64,
                    _ => q[[0, a]] as f64,
                };
                assert!(
                    (v - want0).abs() < 0.08,
                    "{}: step-0 value of action {a} is {v}, want {want0:.3}: {q:?}",
                    algorithm.name()
                );
            }
        }
    }

    /// Memory: a cue (0 or 1) seen only at the first step, then the same observation for both
    /// cues at the second, whose action pays 1 to each agent that takes the cue's action.
    /// IQL with the GRU agent carries the cue in its hidden state and takes it; the
    /// feed-forward agent cannot tell the cues apart at the second step (at best half its
    /// actions pay). `greedy` plays without exploring or learning.
    #[test]
    fn the_recurrent_agent_remembers_what_the_feedforward_one_cannot() {
        use super::super::testing::obs;
        use rand::Rng as _;
        let mut score = [0.0; 2];
        for (k, use_rnn) in [false, true].into_iter().enumerate() {
            let mut c = matrix_config(Algorithm::Iql, 0);
            c.marl.use_rnn = use_rnn;
            c.marl.buffer_episodes = 500;
            c.marl.epsilon_anneal_steps = 4000;
            c.marl.lr = 2e-3;
            c.marl.target_update_interval = 50;
            let mut spec = matrix_spec();
            spec.max_steps = 2;
            let mut l = QLearner::new(&spec, &c, 1).unwrap();
            let mut cues = maal_shared::seeding::agent_rng(7, 0);
            let mut actions = [ActionData::NONE; 2];
            let mut paid = 0.0;
            for e in 0..3200u64 {
                if e == 3000 {
                    l.greedy = true;
                }
                let cue = cues.random_range(0..2usize);
                let mut o0 = [obs(e, 0, 0, 0.0, false), obs(e, 0, 1, 0.0, false)];
                o0.iter_mut().for_each(|o| o.features[0] = cue as f32);
                l.step(&o0, &[0.0], &mut actions).unwrap();
                let mut o1 = [obs(e, 1, 0, 0.0, false), obs(e, 1, 1, 0.0, false)];
                o1.iter_mut().for_each(|o| o.features[0] = 0.5);
                l.step(&o1, &[0.5], &mut actions).unwrap();
                let r: Vec<f64> = actions.iter().map(|a| (a.discrete as usize == cue) as u8 as f64).collect();
                if e >= 3000 {
                    paid += (r[0] + r[1]) / 2.0;
                }
                l.step(&[obs(e, 2, 0, r[0], true), obs(e, 2, 1, r[1], true)], &[1.0], &mut actions).unwrap();
            }
            score[k] = paid / 200.0;
        }
        assert!(score[1] > 0.95, "the GRU agent's greedy actions paid {:.3} of the time", score[1]);
        assert!(score[0] < 0.75, "the feed-forward agent paid {:.3}: it saw the cue", score[0]);
    }

    /// `target_tau`: the targets follow the online networks softly after every train step,
    /// `target = tau * online + (1 - tau) * target`, the agent's and QMIX's mixer's alike; with
    /// 0 (the default) they change only at the hard copies.
    #[test]
    fn soft_targets_follow_every_train_step() {
        fn values(p: &dyn Parameters) -> Vec<F> {
            let mut v = Vec::new();
            p.values(&mut |x| v.extend_from_slice(x));
            v
        }
        for (tau, algorithm) in [(0.25, Algorithm::Qmix), (0.0, Algorithm::Qmix), (0.25, Algorithm::Vdn)] {
            let mut c = matrix_config(algorithm, 3);
            c.marl.target_tau = tau;
            c.marl.target_update_interval = 1000;
            let mut l = QLearner::new(&matrix_spec(), &c, 1).unwrap();
            play(&mut l, 40);
            let steps = l.train_steps;
            assert!(steps > 2, "{steps} train steps");
            let before = (values(&l.target_agent), l.target_mixer.as_ref().map(|m| values(m)));
            play(&mut l, 1);
            assert_eq!(l.train_steps, steps + 1);
            let mut pairs = vec![(before.0, values(&l.agent), values(&l.target_agent))];
            if let (Some(b), Some(m), Some(t)) = (before.1, l.mixer.as_ref(), l.target_mixer.as_ref()) {
                pairs.push((b, values(m), values(t)));
            }
            assert_eq!(pairs.len(), if algorithm == Algorithm::Qmix { 2 } else { 1 });
            for (old, online, new) in pairs {
                let mut moved = 0;
                for ((o, w), n) in old.iter().zip(&online).zip(&new) {
                    let want = if tau > 0.0 { tau as F * w + (1.0 - tau as F) * o } else { *o };
                    assert!((n - want).abs() < 1e-6, "tau {tau}: target {n}, want {want}");
                    moved += (n != o) as usize;
                }
                assert_eq!(moved > 0, tau > 0.0, "tau {tau}: {moved} target values moved");
            }
        }
    }

    /// `weight_decay`: the same episodes leave smaller weights, the agent's and QMIX's mixer's
    /// alike, with it than without.
    #[test]
    fn weight_decay_shrinks_the_agent_and_the_mixer() {
        fn norm(p: &dyn Parameters) -> f64 {
            let mut s = 0.0;
            p.values(&mut |x| s += x.iter().map(|v| (*v as f64).powi(2)).sum::<f64>());
            s.sqrt()
        }
        let run = |wd: f64| {
            let mut c = matrix_config(Algorithm::Qmix, 5);
            c.marl.weight_decay = wd;
            let mut l = QLearner::new(&matrix_spec(), &c, 1).unwrap();
            play(&mut l, 300);
            (norm(&l.agent), norm(l.mixer.as_ref().unwrap()))
        };
        let ((a0, m0), (a1, m1)) = (run(0.0), run(0.5));
        assert!(a1 < 0.9 * a0 && m1 < 0.9 * m0, "agent {a0} -> {a1}, mixer {m0} -> {m1}");
    }
}
