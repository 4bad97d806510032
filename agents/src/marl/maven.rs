//! MAVEN (Mahajan et al. 2019), the MAVEN repository @be975c5 (`maven_code/src/`):
//! `modules/agents/noise_rnn_agent.py`, `modules/mixers/noise_mix.py`,
//! `learners/noise_q_learner.py`, `config/algs/noisemix_episode.yaml`.
//!
//! - A latent `z`, one-hot of `noise_dim` (2), drawn uniformly once per episode
//!   (`noise_bandit` false) and kept for every step of it (a test checks).
//! - Agent: the reference's output layer is a hypernetwork of `[z, onehot(i)]`:
//!   `W = Linear(noise_dim + N, H * A)([z, id])`, `Q_i = h_i W` (no bias), `h_i` the GRU's
//!   output; here `maven_hyper_head = true`. By default `z` enters the shared agent network's
//!   input instead (`Q_i = AgentNet([x_i, onehot z])`): see the departures.
//! - Mixer: QMIX ([`QmixMixer`]) with one-layer hypernetworks over `[s, z]`, embedding
//!   `noise_embed_dim` 32, ELU hidden.
//! - Discriminator: `Linear(N A + S, discrim_size) - ReLU - Linear(discrim_size, noise_dim)` of
//!   `[softmax_a Q_i for every i, s_t]`, trained by cross-entropy against the episode's `z`
//!   (masked mean over transitions); `L = L_td + mi_loss * CE` (`mi_loss` 1), the
//!   cross-entropy's gradient reaching the agents through the softmax.
//! - The rest (buffer, epsilon, targets, double Q, Adam) is [`super::q_learner`]'s `[marl]`.
//!
//! Departures: `noisemix_episode.yaml` sets no `rnn_discrim`; we use the feed-forward
//! discriminator (`rnn_discrim: false`). The agent body is the MLP of the other baselines,
//! not the GRU, so `h_i` is a ReLU output (never negative) where the reference's lies in
//! (-1, 1); with that body the reference's bias-free hypernetwork head did worse than random
//! on the 2-agent simple_spread (score -1.41 per step over the last 300 of 3000 episodes,
//! seed 0, against -0.84 to -0.87 for random play), the input-conditioned agent -0.59 in the
//! same run. So `z` conditions the
//! agents through their input by default, and the reference's head is one flag away.
//! `entropy_scaling` only matters with `noise_bandit`, which is off.

use std::sync::Arc;

use ndarray::Array2;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

use maal_shared::config::{MarlConfig, TrainConfig};
use maal_shared::seeding::{trainer_rng, Rng};
use maal_shared::spec::EnvSpec;
use maal_shared::wire::{ActionData, Observation};

use super::episodes::{Actions, Collector, Episode, EpisodeBuffer, Featurizer, Steps};
use super::qmix::QmixMixer;
use super::trainer::{episode_batch_fields, EpisodeBatch};
use super::{act_epsilon_greedy, argmax, current_inputs, greedy_rows, AgentNet, Joint, MarlError, Optimiser};
use crate::nn::{clip_grad_norm, gather_rows, hcat, loss, Activation, Batch, Linear, Mlp, Parameters, F};

/// MAVEN's agent: the shared network of the other baselines ([`AgentNet`]) conditioned on the
/// episode's latent, through its input (`Q_i = AgentNet([x_i, onehot z])`, the default) or
/// through the reference's hypernetwork output layer (`maven_hyper_head`:
/// `Q_i = h_i W([z, onehot i])`, no bias). The module doc says why the default departs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoiseAgent {
    pub net: AgentNet,
    /// `Linear(noise_dim + N, H * A)` of the hypernetwork head (`None` with the input head).
    pub hyper: Option<Linear>,
    pub noise_dim: usize,
    pub hidden: usize,
    pub actions: usize,
}

pub struct NoiseCache {
    net: super::AgentCache,
    /// `[onehot(z), onehot(i)]`, the hypernetwork head's input (`None` with the input head).
    zid: Option<Array2<F>>,
    w: Option<Array2<F>>,
    /// `(rows, A)`: the head's Q-values (with the input head, the network's own).
    q: Option<Array2<F>>,
}

impl NoiseCache {
    pub fn q(&self) -> &Array2<F> {
        self.q.as_ref().unwrap_or(&self.net.q)
    }
}

impl NoiseAgent {
    fn new(
        inputs: usize,
        hidden: usize,
        actions: usize,
        noise_dim: usize,
        n_agents: usize,
        hyper_head: bool,
        rng: &mut Rng,
    ) -> Self {
        let extra = if hyper_head { 0 } else { noise_dim };
        let net = AgentNet::new(inputs + extra, hidden, actions, rng);
        let hyper = hyper_head.then(|| Linear::new(noise_dim + n_agents, hidden * actions, rng));
        NoiseAgent { net, hyper, noise_dim, hidden, actions }
    }

    /// The agent network's input for rows `x` and their `zid`: `[x, onehot z]` with the input
    /// head, `x` itself with the hypernetwork head (the acting path; a train step builds the
    /// same matrix in place with [`Steps::gather_with_latent`], tested against this).
    pub fn batch_input(&self, x: &Arc<Array2<F>>, zid: &Array2<F>) -> Batch {
        if self.hyper.is_some() {
            return Batch::new(x.clone());
        }
        Batch::new(Arc::new(hcat(x, &zid.slice(ndarray::s![.., ..self.noise_dim]).to_owned())))
    }

    /// `zid`: `[onehot(z), onehot(i)]` per row.
    pub fn forward_cached(&self, x: &Array2<F>, zid: &Array2<F>) -> NoiseCache {
        self.forward_cached_batch(&self.batch_input(&Arc::new(x.clone()), zid), zid)
    }

    /// [`NoiseAgent::forward_cached`] on [`NoiseAgent::batch_input`]'s result.
    pub fn forward_cached_batch(&self, input: &Batch, zid: &Array2<F>) -> NoiseCache {
        let net = self.net.forward_cached_batch(input);
        let Some(hyper) = &self.hyper else {
            return NoiseCache { net, zid: None, w: None, q: None };
        };
        let w = hyper.forward(zid);
        let q = self.hyper_q(net.hidden(), &w);
        NoiseCache { net, zid: Some(zid.clone()), w: Some(w), q: Some(q) }
    }

    /// `Q_i = h_i W` of the hypernetwork head, row by row.
    fn hyper_q(&self, hidden: &Array2<F>, w: &Array2<F>) -> Array2<F> {
        let (rows, h, a) = (hidden.nrows(), self.hidden, self.actions);
        let mut q = Array2::zeros((rows, a));
        for r in 0..rows {
            for k in 0..h {
                let hk = hidden[[r, k]];
                if hk == 0.0 {
                    continue;
                }
                for act in 0..a {
                    q[[r, act]] += hk * w[[r, k * a + act]];
                }
            }
        }
        q
    }

    pub fn q(&self, x: &Array2<F>, zid: &Array2<F>) -> Array2<F> {
        self.q_batch(&self.batch_input(&Arc::new(x.clone()), zid), zid)
    }

    /// The Q-values on [`NoiseAgent::batch_input`]'s result, without a cache (the target network's,
    /// the same numbers as [`NoiseAgent::forward_cached_batch`]'s).
    pub fn q_batch(&self, input: &Batch, zid: &Array2<F>) -> Array2<F> {
        let Some(hyper) = &self.hyper else {
            return self.net.q_batch(input);
        };
        self.hyper_q(&self.net.body.forward_batch(input), &hyper.forward(zid))
    }

    pub fn backward(&mut self, c: &NoiseCache, gq: &Array2<F>) {
        let (Some(hyper), Some(w), Some(zid)) = (self.hyper.as_mut(), c.w.as_ref(), c.zid.as_ref()) else {
            self.net.backward(&c.net, gq, None);
            return;
        };
        let (rows, h, a) = (gq.nrows(), self.hidden, self.actions);
        let hidden = c.net.hidden();
        let mut gw = Array2::zeros(w.raw_dim());
        let mut gh = Array2::zeros((rows, h));
        for r in 0..rows {
            for k in 0..h {
                let hk = hidden[[r, k]];
                let mut acc = 0.0;
                for act in 0..a {
                    let g = gq[[r, act]];
                    gw[[r, k * a + act]] = g * hk;
                    acc += g * w[[r, k * a + act]];
                }
                gh[[r, k]] = acc;
            }
        }
        hyper.backward_params(zid, &gw);
        // the body only: the reference's head replaces the shared linear one
        self.net.body.backward_params(&c.net.body, &gh);
    }
}

impl Parameters for NoiseAgent {
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        match self.hyper.as_mut() {
            Some(h) => {
                self.net.body.visit(f);
                h.visit(f);
            }
            None => self.net.visit(f),
        }
    }
    fn values(&self, f: &mut dyn FnMut(&[F])) {
        match self.hyper.as_ref() {
            Some(h) => {
                self.net.body.values(f);
                h.values(f);
            }
            None => self.net.values(f),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Maven {
    pub cfg: MarlConfig,
    pub featurizer: Featurizer,
    pub collector: Collector,
    pub buffer: EpisodeBuffer,
    pub agent: NoiseAgent,
    pub target_agent: NoiseAgent,
    pub mixer: QmixMixer,
    pub target_mixer: QmixMixer,
    pub discriminator: Mlp,
    opt: Optimiser,
    rng: Rng,
    pub train_steps: u64,
    pub last_loss: Option<f64>,
    /// A frozen copy for greedy evaluation ([`JointTrainer::evaluator`]): acts without
    /// exploration, keeps no episode, learns nothing.
    #[serde(skip)]
    pub greedy: bool,
    /// The last train step's cross-entropy of the discriminator.
    pub last_mi_loss: Option<f64>,
}

impl Maven {
    pub fn new(spec: &EnvSpec, config: &TrainConfig, state_dim: usize) -> Result<Self, MarlError> {
        let actions = Actions::of(spec).map_err(MarlError::Spec)?;
        if actions.continuous {
            return Err(MarlError::Spec("maven needs discrete actions".into()));
        }
        let cfg = config.marl.clone();
        let featurizer = Featurizer::new(spec, state_dim, true);
        let mut rng = trainer_rng(config.seed);
        let (n, s, zd) = (featurizer.n_agents, featurizer.state_dim(), cfg.noise_dim);
        let agent =
            NoiseAgent::new(featurizer.agent_dim(), cfg.hidden, actions.n, zd, n, cfg.maven_hyper_head, &mut rng);
        let mixer = QmixMixer::new(s + zd, n, cfg.noise_embed_dim, 1, cfg.noise_embed_dim, &mut rng);
        let discriminator =
            Mlp::new(&[n * actions.n + s, cfg.discrim_size, zd], Activation::Relu, Activation::Identity, &mut rng);
        Ok(Maven {
            collector: Collector::new(&featurizer, actions, true),
            buffer: EpisodeBuffer::new(cfg.buffer_episodes),
            target_agent: agent.clone(),
            agent,
            target_mixer: mixer.clone(),
            mixer,
            discriminator,
            opt: Optimiser::new(&cfg.optimizer, cfg.lr),
            featurizer,
            cfg,
            rng,
            train_steps: 0,
            last_loss: None,
            greedy: false,
            last_mi_loss: None,
        })
    }

    /// `[onehot(z_row), onehot(i)]` for rows `step * n + i`.
    pub fn zid(&self, z_of_step: &[usize]) -> Array2<F> {
        let (n, zd) = (self.featurizer.n_agents, self.cfg.noise_dim);
        let mut m = Array2::zeros((z_of_step.len() * n, zd + n));
        for (s, &z) in z_of_step.iter().enumerate() {
            for i in 0..n {
                m[[s * n + i, z]] = 1.0;
                m[[s * n + i, zd + i]] = 1.0;
            }
        }
        m
    }

    /// Every agent's greedy action under latent `z`.
    pub fn greedy(&self, x: &Array2<F>, z: usize) -> Vec<usize> {
        greedy_rows(&self.agent.q(x, &self.zid(&[z])))
    }

    pub fn train(&mut self) -> f64 {
        let which = self.buffer.sample(self.cfg.batch_episodes, &mut self.rng);
        // with the input head, x already holds [x_i, onehot z] (what NoiseAgent::batch_input builds)
        let latent = if self.agent.hyper.is_some() { 0 } else { self.cfg.noise_dim };
        let b = Steps::gather_with_latent(&self.featurizer, &self.buffer, &which, latent);
        let (n, k, zd) = (b.n, b.k(), self.cfg.noise_dim);
        let a = self.collector.actions.n;
        let zid = self.zid(&b.z);
        self.agent.zero_grad();
        self.mixer.zero_grad();
        self.discriminator.zero_grad();
        // one batch for both networks: its nonzeros are found once
        let input = Batch::new(b.x.clone());
        let qt = self.target_agent.q_batch(&input, &zid);
        let cache = self.agent.forward_cached_batch(&input, &zid);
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
        // the mixer sees [s, z]
        let sd = b.s.ncols();
        let mut sz = Array2::zeros((b.m, sd + zd));
        for r in 0..b.m {
            sz.slice_mut(ndarray::s![r, ..sd]).assign(&b.s.row(r));
            sz[[r, sd + b.z[r]]] = 1.0;
        }
        let rows1: Vec<usize> = b.row.iter().map(|r| r + 1).collect();
        let sz_all = sz.as_slice().expect("standard layout");
        let (sz0, sz1) = (gather_rows(sz_all, sd + zd, &b.row), gather_rows(sz_all, sd + zd, &rows1));
        let mc = self.mixer.forward_cached_batch(&chosen, Batch::new(Arc::new(sz0)));
        let y1 = self.target_mixer.forward_batch(&next, &Batch::new(Arc::new(sz1)));
        let gamma = self.cfg.gamma as F;
        let mut gy = Array2::zeros((k, 1));
        let mut td = 0.0f64;
        for j in 0..k {
            let d = mc.out[[j, 0]] - (b.r[j] + gamma * (1.0 - b.terminal[j]) * y1[[j, 0]]);
            td += (d * d) as f64;
            gy[[j, 0]] = 2.0 * d / k as F;
        }
        let g_chosen = self.mixer.backward(&mc, &gy);
        let mut gq = Array2::zeros(q.raw_dim());
        for j in 0..k {
            for i in 0..n {
                gq[[b.row[j] * n + i, b.u[j * n + i]]] += g_chosen[[j, i]];
            }
        }
        // the discriminator on [softmax Q_i for all i, s_t]
        let mut soft = Array2::zeros((k, n * a));
        for j in 0..k {
            for i in 0..n {
                let row = q.row(b.row[j] * n + i);
                let m = row.fold(F::NEG_INFINITY, |m, &x| m.max(x));
                let z: F = row.iter().map(|&x| (x - m).exp()).sum();
                for act in 0..a {
                    soft[[j, i * a + act]] = (row[act] - m).exp() / z;
                }
            }
        }
        // its input [soft, s_t], written in place
        let mut dx = Array2::zeros((k, n * a + sd));
        for j in 0..k {
            dx.slice_mut(ndarray::s![j, ..n * a]).assign(&soft.row(j));
            dx.slice_mut(ndarray::s![j, n * a..]).assign(&b.s.row(b.row[j]));
        }
        let dc = self.discriminator.forward_cached_shared(Arc::new(dx));
        let targets: Vec<Option<usize>> = b.row.iter().map(|&r| Some(b.z[r])).collect();
        let (ce, g_logits) = loss::cross_entropy(&dc.out, &targets);
        let w = self.cfg.mi_loss as F;
        let g_in = self.discriminator.backward(&dc, &g_logits.mapv(|g| g * w));
        // into the agents through the softmax: dQ = p (g - sum p g)
        for j in 0..k {
            for i in 0..n {
                let row = b.row[j] * n + i;
                let dot: F = (0..a).map(|act| soft[[j, i * a + act]] * g_in[[j, i * a + act]]).sum();
                for act in 0..a {
                    let p = soft[[j, i * a + act]];
                    gq[[row, act]] += p * (g_in[[j, i * a + act]] - dot);
                }
            }
        }
        self.agent.backward(&cache, &gq);
        let mut joint = Joint(vec![&mut self.agent, &mut self.mixer, &mut self.discriminator]);
        clip_grad_norm(&mut joint, self.cfg.grad_norm_clip as F);
        self.opt.step(&mut joint);
        self.train_steps += 1;
        super::update_target(&self.cfg, self.train_steps, &mut self.target_agent, &self.agent);
        super::update_target(&self.cfg, self.train_steps, &mut self.target_mixer, &self.mixer);
        self.last_mi_loss = Some(ce);
        td / k as f64 + self.cfg.mi_loss * ce
    }
}

impl EpisodeBatch for Maven {
    fn method(&self) -> &'static str {
        "maven"
    }

    episode_batch_fields!(buffer);

    fn store(&mut self, episode: Episode) -> bool {
        self.buffer.push(episode);
        self.buffer.len() >= self.cfg.batch_episodes
    }

    fn train_batch(&mut self) -> f64 {
        self.train()
    }

    fn act(&mut self, obs: &[Observation], actions: &mut [ActionData]) {
        if obs[0].header.step == 0 {
            // the episode's latent, uniform (noise_bandit off)
            self.collector.current.z = self.rng.random_range(0..self.cfg.noise_dim);
        }
        let x = current_inputs(&self.featurizer, &self.collector);
        let q = self.agent.q(&x, &self.zid(&[self.collector.current.z]));
        let eps = if self.greedy { 0.0 } else { self.cfg.epsilon(self.collector.env_steps) };
        act_epsilon_greedy(&q, eps, &mut self.rng, &mut self.collector, &mut actions[..self.featurizer.n_agents]);
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{matrix_config, matrix_spec, play, play_steps};
    use super::*;
    use crate::nn::check::{assert_close, matrix};
    use maal_shared::config::Algorithm;

    #[test]
    fn the_latent_is_drawn_once_per_episode_and_kept_for_every_step() {
        let c = TrainConfig { algorithm: Algorithm::Maven, method: None, beta: 0.0, ..Default::default() };
        let mut m = Maven::new(&matrix_spec(), &c, 1).unwrap();
        let mut seen = Vec::new();
        for e in 0..40 {
            play_steps(&mut m, e, 4, |m: &Maven| m.collector.current.z, &mut seen);
        }
        // within each episode the latent never changed, and both values were drawn
        for ep in seen.chunks(4) {
            assert!(ep.iter().all(|&z| z == ep[0]), "z changed within an episode: {ep:?}");
        }
        assert!(seen.contains(&0) && seen.contains(&1));
        // and it is stored with the episode
        assert!((0..m.buffer.len()).all(|k| m.buffer.get(k).z < 2));
    }

    #[test]
    fn agent_gradients_match_finite_differences() {
        for hyper_head in [true, false] {
            agent_gradients(hyper_head);
        }
    }

    fn agent_gradients(hyper_head: bool) {
        let mut rng = trainer_rng(4);
        let a0 = NoiseAgent::new(3, 4, 3, 2, 2, hyper_head, &mut rng);
        let x = matrix(4, 3, 1);
        let mut zid = Array2::zeros((4, 4));
        for r in 0..4 {
            zid[[r, r % 2]] = 1.0;
            zid[[r, 2 + r / 2]] = 1.0;
        }
        let w = matrix(4, 3, 5);
        let lossf = |a: &NoiseAgent| -> f64 { a.q(&x, &zid).iter().zip(&w).map(|(p, q)| *p as f64 * *q as f64).sum() };
        let mut a = a0.clone();
        a.zero_grad();
        let c = a.forward_cached(&x, &zid);
        a.backward(&c, &w);
        let mut analytic = Vec::new();
        a.visit(&mut |_, g| analytic.extend_from_slice(g));
        let mut numeric = Vec::new();
        for k in 0..a0.n_parameters() {
            let bump = |h: F| {
                let mut b = a0.clone();
                let mut at = 0;
                b.visit(&mut |p, _| {
                    if k >= at && k < at + p.len() {
                        p[k - at] += h;
                    }
                    at += p.len();
                });
                lossf(&b)
            };
            numeric.push(((bump(1e-3) - bump(-1e-3)) / 2e-3) as F);
        }
        assert_close(&analytic, &numeric, 2e-2, "NoiseAgent");
    }

    /// The target network's uncached pass, on the input built once for both networks, gives
    /// the cached pass's numbers bit for bit, with either head.
    #[test]
    fn the_uncached_pass_on_the_shared_input_equals_the_cached_one() {
        for hyper_head in [true, false] {
            let mut rng = trainer_rng(9);
            let a = NoiseAgent::new(80, 8, 3, 2, 2, hyper_head, &mut rng);
            let mut x = Array2::zeros((64, 80));
            let mut zid = Array2::zeros((64, 4));
            for r in 0..64 {
                x[[r, (r * 7) % 80]] = 1.0;
                x[[r, (r * 3 + 1) % 80]] = 0.5;
                zid[[r, (r / 2) % 2]] = 1.0;
                zid[[r, 2 + r % 2]] = 1.0;
            }
            let input = a.batch_input(&Arc::new(x.clone()), &zid);
            assert_eq!(input.matrix().ncols(), if hyper_head { 80 } else { 82 });
            assert!(input.is_sparse());
            let uncached = a.q_batch(&input, &zid);
            assert_eq!(&uncached, a.forward_cached_batch(&input, &zid).q());
            assert_eq!(uncached, a.forward_cached(&x, &zid).q().clone());
        }
    }

    /// The batch's agent input, built in place with the latent's columns, is the
    /// concatenation [`NoiseAgent::batch_input`] makes, with either head.
    #[test]
    fn the_batch_input_with_the_latent_is_the_concatenated_one() {
        for hyper_head in [false, true] {
            let mut c = matrix_config(Algorithm::Maven, 2);
            c.marl.maven_hyper_head = hyper_head;
            let mut m = Maven::new(&matrix_spec(), &c, 1).unwrap();
            play(&mut m, 60);
            let which: Vec<usize> = (0..m.buffer.len()).collect();
            let plain = Steps::gather(&m.featurizer, &m.buffer, &which);
            assert!(plain.z.contains(&0) && plain.z.contains(&1));
            let latent = if hyper_head { 0 } else { m.cfg.noise_dim };
            let with = Steps::gather_with_latent(&m.featurizer, &m.buffer, &which, latent);
            let zid = m.zid(&plain.z);
            assert_eq!(*with.x, *m.agent.batch_input(&plain.x, &zid).matrix(), "hyper head {hyper_head}");
            assert_eq!((with.s, with.row, with.u, with.z), (plain.s, plain.row, plain.u, plain.z));
        }
    }

    #[test]
    fn the_discriminator_learns_to_tell_the_latent_from_the_agents_values() {
        let c = matrix_config(Algorithm::Maven, 0);
        let mut m = Maven::new(&matrix_spec(), &c, 1).unwrap();
        play(&mut m, 1500);
        assert!(m.last_loss.unwrap().is_finite());
        // the agents' values depend on z through the hypernetwork head, so the discriminator
        // learns to tell the latent from them: the cross-entropy falls from ln 2 (the mutual
        // information term MAVEN maximises)
        let ce = m.last_mi_loss.unwrap();
        assert!(ce < 0.3, "cross-entropy {ce}, ln 2 = {}", std::f64::consts::LN_2);
    }
}
