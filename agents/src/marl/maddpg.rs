//! MADDPG (Lowe et al. 2017) as openai/maddpg @3ceefa0 (`experiments/train.py`,
//! `maddpg/trainer/maddpg.py`), and MATD3 (Ackermann et al. 2019) as
//! JohannesAck/MATD3implementation @fd6c7d0, with `[maddpg]`'s defaults:
//! - per agent (no parameter sharing) an actor `o_i - 64 - ReLU - 64 - ReLU - A` (logits) and a
//!   critic `[o_1..o_N, a_1..a_N] - 64 - ReLU - 64 - ReLU - 1` over every agent's observation
//!   and action; target copies of both;
//! - actions from the soft Gumbel-softmax of the logits (temperature 1, openai's
//!   `SoftCategoricalPd`); on Simple Navigation that vector is MPE's continuous action (5
//!   numbers in [0, 1], as openai/maddpg drives MPE); on the maze the executed action is its
//!   argmax (a sample of the categorical) and the buffer keeps its one-hot code;
//! - a buffer of 1e6 transitions (held as whole episodes, `buffer_size / max_steps` of them);
//!   updates start at 25,600 transitions and come every 100 environment steps; each agent
//!   draws its own batch of 1024 transitions;
//! - critic: `y = r_i + gamma (1 - d) Q_i^-(o', mu^-(o'))` (gamma 0.95, the target actors'
//!   Gumbel-softmax samples), MSE; actor: `-mean Q_i(o, a_1..mu_i(o_i)..a_N) + 1e-3
//!   mean(logits^2)` with the other agents' actions from the batch; Adam 1e-2; every gradient
//!   tensor clipped to norm 0.5 (`clip_by_norm` per variable); targets moved by polyak 0.01
//!   after every update.
//! - MATD3: two critics, `y` from the smaller target value, actors and targets moved every
//!   2nd critic update (`policy_update_rate` 2), the actor trained on critic 1; target
//!   smoothing (N(0, 0.2) clipped at 0.5 on the target actions) off by default, as the
//!   reference.
//!
//! Departures: each agent's reward is its own (the maze's move costs differ by agent; on
//! Simple Navigation all are the team's); an episode's transitions enter the buffer when it
//! ends, not step by step.

use std::path::Path;

use ndarray::{s, Array2};
use rand::Rng as _;
use rand_distr_free::standard_normal;
use serde::{Deserialize, Serialize};

use maal_shared::config::{Algorithm, MaddpgConfig, TrainConfig};
use maal_shared::rundir::{save_checkpoint, RunDirError};
use maal_shared::seeding::{trainer_rng, Rng};
use maal_shared::spec::EnvSpec;
use maal_shared::wire::{ActionData, Observation};

use super::episodes::{Actions, Collector, EpisodeBuffer, Featurizer};
use super::{argmax, check_finite, clip_per_tensor, JointTrainer, MarlError};
use crate::nn::{hcat, soft_update, Activation, Adam, Mlp, Parameters, F};

/// A normal draw without another dependency (Box-Muller on the trainer's generator).
mod rand_distr_free {
    pub fn standard_normal(rng: &mut maal_shared::seeding::Rng) -> f32 {
        use rand::Rng as _;
        let u1: f64 = rng.random::<f64>().max(1e-300);
        let u2: f64 = rng.random();
        ((-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()) as f32
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Maddpg {
    pub twin: bool,
    pub cfg: MaddpgConfig,
    pub featurizer: Featurizer,
    pub collector: Collector,
    pub buffer: EpisodeBuffer,
    pub max_steps: usize,
    pub actors: Vec<Mlp>,
    pub target_actors: Vec<Mlp>,
    pub critics: Vec<Mlp>,
    pub target_critics: Vec<Mlp>,
    /// MATD3's second critics (empty for MADDPG).
    pub critics2: Vec<Mlp>,
    pub target_critics2: Vec<Mlp>,
    actor_opts: Vec<Adam>,
    critic_opts: Vec<Adam>,
    critic2_opts: Vec<Adam>,
    rng: Rng,
    /// Critic updates per agent so far.
    pub train_steps: u64,
    pub last_loss: Option<f64>,
    /// A frozen copy for greedy evaluation ([`JointTrainer::evaluator`]): acts without
    /// exploration, keeps no episode, learns nothing.
    #[serde(skip)]
    pub greedy: bool,
}

/// The soft Gumbel-softmax sample `softmax((logits + g) / temperature)`, row by row, with
/// `g = -ln(-ln U)`.
pub fn gumbel_softmax(logits: &Array2<F>, temperature: F, rng: &mut Rng) -> Array2<F> {
    let mut y = logits.clone();
    for mut row in y.rows_mut() {
        for x in row.iter_mut() {
            let u: f64 = rng.random::<f64>().clamp(1e-20, 1.0 - 1e-12);
            *x = (*x + (-(-u.ln()).ln()) as F) / temperature;
        }
        let m = row.fold(F::NEG_INFINITY, |m, &x| m.max(x));
        row.mapv_inplace(|x| (x - m).exp());
        let z = row.sum();
        row.mapv_inplace(|x| x / z);
    }
    y
}

/// One agent's batch: every agent's inputs at `t` and `t + 1` side by side, the joint
/// actions, the agent's rewards and the terminal flags.
struct Batch {
    x: Array2<F>,
    x1: Array2<F>,
    u: Array2<F>,
    r: Vec<F>,
    d: Vec<F>,
}

impl Maddpg {
    pub fn new(spec: &EnvSpec, config: &TrainConfig) -> Result<Self, MarlError> {
        let twin = match config.algorithm {
            Algorithm::Maddpg => false,
            Algorithm::Matd3 => true,
            a => return Err(MarlError::Spec(format!("{} is not maddpg or matd3", a.name()))),
        };
        let actions = Actions::of(spec).map_err(MarlError::Spec)?;
        let cfg = config.maddpg.clone();
        let featurizer = Featurizer::new(spec, 0, false);
        let mut rng = trainer_rng(config.seed);
        let (n, d, a, h) = (featurizer.n_agents, featurizer.agent_dim(), actions.n, cfg.hidden);
        let net = |sizes: &[usize], rng: &mut Rng| Mlp::new(sizes, Activation::Relu, Activation::Identity, rng);
        let actors: Vec<Mlp> = (0..n).map(|_| net(&[d, h, h, a], &mut rng)).collect();
        let critics: Vec<Mlp> = (0..n).map(|_| net(&[n * (d + a), h, h, 1], &mut rng)).collect();
        let critics2: Vec<Mlp> =
            if twin { (0..n).map(|_| net(&[n * (d + a), h, h, 1], &mut rng)).collect() } else { Vec::new() };
        let max_steps = spec.max_steps.max(1) as usize;
        let lr = cfg.lr as F;
        Ok(Maddpg {
            twin,
            collector: Collector::new(&featurizer, actions, false),
            buffer: EpisodeBuffer::new(cfg.buffer_size.div_ceil(max_steps)),
            max_steps,
            target_actors: actors.clone(),
            target_critics: critics.clone(),
            target_critics2: critics2.clone(),
            actor_opts: (0..n).map(|_| Adam::new(lr)).collect(),
            critic_opts: (0..n).map(|_| Adam::new(lr)).collect(),
            critic2_opts: (0..critics2.len()).map(|_| Adam::new(lr)).collect(),
            actors,
            critics,
            critics2,
            featurizer,
            cfg,
            rng,
            train_steps: 0,
            last_loss: None,
            greedy: false,
        })
    }

    fn name(&self) -> &'static str {
        if self.twin {
            "matd3"
        } else {
            "maddpg"
        }
    }

    fn sample_batch(&mut self, agent: usize) -> Batch {
        let f = &self.featurizer;
        let (n, d, a) = (f.n_agents, f.agent_dim(), self.collector.actions.n);
        let idx = self.buffer.sample_transitions(self.cfg.batch_size, self.max_steps, &mut self.rng);
        let bsz = idx.len();
        let mut x = Array2::zeros((bsz, n * d));
        let mut x1 = Array2::zeros((bsz, n * d));
        let mut u = Array2::zeros((bsz, n * a));
        let (mut r, mut dn) = (Vec::with_capacity(bsz), Vec::with_capacity(bsz));
        for (row, &(e, t)) in idx.iter().enumerate() {
            let ep = self.buffer.get(e);
            for i in 0..n {
                let raw = |step: usize| &ep.obs[(step * n + i) * f.raw_obs..(step * n + i + 1) * f.raw_obs];
                f.agent_input(
                    raw(t),
                    ep.goals[i],
                    i,
                    x.slice_mut(s![row, i * d..(i + 1) * d]).as_slice_mut().expect("row"),
                );
                f.agent_input(
                    raw(t + 1),
                    ep.goals[i],
                    i,
                    x1.slice_mut(s![row, i * d..(i + 1) * d]).as_slice_mut().expect("row"),
                );
            }
            u.row_mut(row).as_slice_mut().expect("row").copy_from_slice(&ep.actions[t * n * a..(t + 1) * n * a]);
            r.push(ep.rewards[t * n + agent]);
            dn.push((ep.terminated && t + 1 == ep.len) as u8 as F);
        }
        Batch { x, x1, u, r, d: dn }
    }

    /// Agent `j`'s block of an `(rows, n * d)` input.
    fn block(x: &Array2<F>, j: usize, d: usize) -> Array2<F> {
        x.slice(s![.., j * d..(j + 1) * d]).to_owned()
    }

    /// One update of agent `i`: its critic(s), and (unless MATD3 delays it) its actor and
    /// targets. Returns the critic loss.
    fn update_agent(&mut self, i: usize, update_actor: bool) -> f64 {
        let b = self.sample_batch(i);
        let (n, d, a) = (self.featurizer.n_agents, self.featurizer.agent_dim(), self.collector.actions.n);
        let bsz = b.r.len();
        let temp = self.cfg.gumbel_temperature as F;
        // target actions of every agent at t + 1
        let mut u1 = Array2::zeros((bsz, n * a));
        for j in 0..n {
            let logits = self.target_actors[j].forward(&Self::block(&b.x1, j, d));
            let mut uj = gumbel_softmax(&logits, temp, &mut self.rng);
            if self.twin && self.cfg.target_smoothing {
                let (sd, clip) = (self.cfg.target_noise as F, self.cfg.target_noise_clip as F);
                uj.mapv_inplace(|v| v + (standard_normal(&mut self.rng) * sd).clamp(-clip, clip));
            }
            u1.slice_mut(s![.., j * a..(j + 1) * a]).assign(&uj);
        }
        let next_in = hcat(&b.x1, &u1);
        let mut q1 = self.target_critics[i].forward(&next_in);
        if self.twin {
            let q2 = self.target_critics2[i].forward(&next_in);
            q1.zip_mut_with(&q2, |x, &y| *x = x.min(y));
        }
        let gamma = self.cfg.gamma as F;
        let y: Vec<F> = (0..bsz).map(|k| b.r[k] + gamma * (1.0 - b.d[k]) * q1[[k, 0]]).collect();
        let cur_in = hcat(&b.x, &b.u);
        let clip = self.cfg.grad_clip as F;
        let mut critic_loss = 0.0;
        let n_critics = if self.twin { 2 } else { 1 };
        for c in 0..n_critics {
            let (critic, opt) = if c == 0 {
                (&mut self.critics[i], &mut self.critic_opts[i])
            } else {
                (&mut self.critics2[i], &mut self.critic2_opts[i])
            };
            critic.zero_grad();
            let cc = critic.forward_cached(&cur_in);
            let mut g = Array2::zeros((bsz, 1));
            let mut l = 0.0f64;
            for k in 0..bsz {
                let dlt = cc.out[[k, 0]] - y[k];
                l += (dlt * dlt) as f64;
                g[[k, 0]] = 2.0 * dlt / bsz as F;
            }
            critic.backward_params(&cc, &g);
            clip_per_tensor(critic, clip);
            opt.step(critic);
            critic_loss += l / bsz as f64;
        }
        if update_actor {
            let xi = Self::block(&b.x, i, d);
            let actor = &mut self.actors[i];
            actor.zero_grad();
            let ac = actor.forward_cached(&xi);
            let soft = gumbel_softmax(&ac.out, temp, &mut self.rng);
            let mut joint = b.u.clone();
            joint.slice_mut(s![.., i * a..(i + 1) * a]).assign(&soft);
            let cc = self.critics[i].forward_cached(&hcat(&b.x, &joint));
            let gq = Array2::from_elem((bsz, 1), -1.0 / bsz as F);
            let g_in = self.critics[i].backward_input(&cc, &gq);
            let reg = self.cfg.logits_reg as F;
            let mut gl = Array2::zeros(ac.out.raw_dim());
            for k in 0..bsz {
                let gs: Vec<F> = (0..a).map(|act| g_in[[k, n * d + i * a + act]]).collect();
                let dot: F = (0..a).map(|act| soft[[k, act]] * gs[act]).sum();
                for act in 0..a {
                    gl[[k, act]] =
                        soft[[k, act]] * (gs[act] - dot) / temp + reg * 2.0 * ac.out[[k, act]] / (bsz * a) as F;
                }
            }
            actor.backward_params(&ac, &gl);
            clip_per_tensor(actor, clip);
            self.actor_opts[i].step(actor);
            let tau = self.cfg.tau as F;
            soft_update(&mut self.target_actors[i], &self.actors[i], tau);
            soft_update(&mut self.target_critics[i], &self.critics[i], tau);
            if self.twin {
                soft_update(&mut self.target_critics2[i], &self.critics2[i], tau);
            }
        }
        critic_loss / n_critics as f64
    }

    /// Every agent's action distribution (the Gumbel-softmax sample) for its input.
    pub fn act_soft(&mut self, inputs: &Array2<F>) -> Array2<F> {
        let (n, temp) = (self.featurizer.n_agents, self.cfg.gumbel_temperature as F);
        let mut out = Array2::zeros((n, self.collector.actions.n));
        for i in 0..n {
            let logits = self.actors[i].forward(&inputs.slice(s![i..i + 1, ..]).to_owned());
            out.row_mut(i).assign(&gumbel_softmax(&logits, temp, &mut self.rng).row(0));
        }
        out
    }

    /// Evaluation's actions: each actor's most likely action, or for continuous actions its
    /// softmax without the Gumbel noise.
    fn act_greedy(&mut self, actions: &mut [ActionData]) {
        let x = super::current_inputs(&self.featurizer, &self.collector);
        for (i, a) in actions.iter_mut().enumerate().take(self.featurizer.n_agents) {
            let l = self.actors[i].forward(&x.slice(s![i..i + 1, ..]).to_owned());
            let row = l.row(0);
            let row = row.as_slice().expect("row");
            *a = if self.collector.actions.continuous {
                let temp = self.cfg.gumbel_temperature as F;
                let m = row.iter().copied().fold(F::NEG_INFINITY, F::max);
                let e: Vec<F> = row.iter().map(|&v| ((v - m) / temp).exp()).collect();
                let z: F = e.iter().sum();
                ActionData::continuous(&e.iter().map(|v| v / z).collect::<Vec<F>>())
            } else {
                ActionData::discrete(argmax(row))
            };
        }
        self.collector.record(actions);
    }

    /// The actors' most likely actions (no noise).
    pub fn greedy(&self, inputs: &Array2<F>) -> Vec<usize> {
        (0..self.featurizer.n_agents)
            .map(|i| {
                let l = self.actors[i].forward(&inputs.slice(s![i..i + 1, ..]).to_owned());
                argmax(l.row(0).as_slice().expect("row"))
            })
            .collect()
    }
}

impl JointTrainer for Maddpg {
    fn step(&mut self, obs: &[Observation], state: &[f32], actions: &mut [ActionData]) -> Result<(), MarlError> {
        let finished = self.collector.observe(obs, state);
        let stepped = obs[0].header.step > 0;
        if self.greedy {
            if !obs[0].done() {
                self.act_greedy(actions);
            }
            return Ok(());
        }
        if let Some(episode) = finished {
            self.buffer.push(episode);
        }
        if stepped
            && self.collector.env_steps.is_multiple_of(self.cfg.update_every)
            && self.buffer.transitions() >= self.cfg.learning_starts.max(1)
        {
            self.train_steps += 1;
            let update_actor = !self.twin || self.train_steps.is_multiple_of(self.cfg.policy_delay);
            let mut loss = 0.0;
            for i in 0..self.featurizer.n_agents {
                loss += self.update_agent(i, update_actor);
            }
            let loss = loss / self.featurizer.n_agents as f64;
            check_finite(self.name(), self.train_steps, loss)?;
            self.last_loss = Some(loss);
        }
        if obs[0].done() {
            return Ok(());
        }
        let x = super::current_inputs(&self.featurizer, &self.collector);
        let soft = self.act_soft(&x);
        for (i, a) in actions.iter_mut().enumerate().take(self.featurizer.n_agents) {
            let row = soft.row(i);
            let row = row.as_slice().expect("row");
            *a = if self.collector.actions.continuous {
                ActionData::continuous(row)
            } else {
                ActionData::discrete(argmax(row))
            };
        }
        self.collector.record(actions);
        Ok(())
    }

    fn evaluator(&mut self) -> Box<dyn JointTrainer> {
        Box::new(super::evaluation_copy(self, |t| &mut t.buffer, |t| t.greedy = true))
    }

    fn progress(&self) -> (u64, Option<f64>) {
        (self.train_steps, self.last_loss)
    }

    fn save(&self, path: &Path) -> Result<(), RunDirError> {
        save_checkpoint(path, self)
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{matrix_spec, play, PAYOFF};
    use super::*;
    use crate::nn::check::{assert_close, matrix, numeric_grad};

    #[test]
    fn gumbel_softmax_rows_are_distributions_whose_argmax_follows_the_logits() {
        let mut rng = trainer_rng(2);
        let logits = ndarray::array![[2.0, 0.0, -1.0]];
        let mut counts = [0usize; 3];
        for _ in 0..20_000 {
            let y = gumbel_softmax(&logits, 1.0, &mut rng);
            assert!((y.sum() - 1.0).abs() < 1e-5 && y.iter().all(|&v| (0.0..=1.0).contains(&v)));
            counts[argmax(y.row(0).as_slice().unwrap())] += 1;
        }
        // the argmax of a Gumbel-perturbed logit vector is a sample of softmax(logits)
        let z: f64 = [2.0f64, 0.0, -1.0].iter().map(|x| x.exp()).sum();
        for (k, l) in [2.0f64, 0.0, -1.0].iter().enumerate() {
            let want = l.exp() / z;
            let got = counts[k] as f64 / 20_000.0;
            assert!((got - want).abs() < 0.015, "action {k}: {got} against {want}");
        }
    }

    #[test]
    fn critic_input_gradient_matches_finite_differences() {
        // the actor's loss reaches its logits through the critic's input gradient
        let mut rng = trainer_rng(5);
        let critic = Mlp::new(&[6, 5, 5, 1], Activation::Relu, Activation::Identity, &mut rng);
        let x = matrix(4, 6, 3);
        let c = critic.forward_cached(&x);
        let g = critic.backward_input(&c, &Array2::ones((4, 1)));
        let num = numeric_grad(&x, 1e-3, |x| critic.forward(x).sum() as f64);
        assert_close(g.as_slice().unwrap(), num.as_slice().unwrap(), 2e-2, "dQ/dinput");
    }

    fn small(algorithm: Algorithm) -> TrainConfig {
        let mut c = TrainConfig { algorithm, method: None, beta: 0.0, seed: 1, ..Default::default() };
        c.maddpg.batch_size = 64;
        c.maddpg.learning_starts = 64;
        c.maddpg.update_every = 1;
        c.maddpg.lr = 1e-2;
        c
    }

    #[test]
    fn both_learn_a_good_joint_action_of_the_matrix_game() {
        for algorithm in [Algorithm::Maddpg, Algorithm::Matd3] {
            let mut m = Maddpg::new(&matrix_spec(), &small(algorithm)).unwrap();
            play(&mut m, 3000);
            let x = Array2::from_shape_fn((2, m.featurizer.agent_dim()), |_| 1.0);
            let g = m.greedy(&x);
            // a joint action worth 0 or 8, not one of the -12s
            assert!(PAYOFF[g[0]][g[1]] >= 0.0, "{} settled on {g:?}", algorithm.name());
            assert!(m.last_loss.unwrap().is_finite());
            assert_eq!(m.twin, algorithm == Algorithm::Matd3);
        }
    }

    #[test]
    fn matd3_moves_its_actors_every_second_update() {
        let mut m = Maddpg::new(&matrix_spec(), &small(Algorithm::Matd3)).unwrap();
        play(&mut m, 70);
        let (mut odd, mut even) = (0, 0);
        while odd < 2 || even < 2 {
            let (actor, critic, t0) = (m.actors[0].clone(), m.critics[0].clone(), m.train_steps);
            play(&mut m, 1);
            assert_eq!(m.train_steps, t0 + 1, "one update per one-step episode");
            assert_ne!(m.critics[0], critic, "every update moves the critic");
            if m.train_steps % 2 == 1 {
                assert_eq!(m.actors[0], actor, "update {} moved the actor", m.train_steps);
                odd += 1;
            } else {
                assert_ne!(m.actors[0], actor, "update {} left the actor", m.train_steps);
                even += 1;
            }
        }
    }
}
