//! Central-V: an actor-critic whose critic is a centralized state value, EPyMARL @cbc38c0's
//! `maa2c` (`config/algs/maa2c.yaml`, `learners/actor_critic_learner.py`,
//! `modules/critics/centralV.py`), with `[central_v]`'s defaults:
//! - on-policy batches of 10 episodes (`batch_size` 10): one update after every 10th episode,
//!   on those 10, which are then dropped;
//! - critic `[s, onehot(i)] - 128 - ReLU - 128 - ReLU - 1`, shared by the agents, with a target
//!   copy moved by `tau` 0.01 after every update;
//! - `G_t = sum_{l < L} gamma^l r_{t+l} + gamma^L V^-(s_{t+L})`, `L = min(5, T - t)` (`q_nstep`
//!   5), no bootstrap from a terminal state; `L_V = mean (G - V)^2`;
//! - `A = G - V` (the critic before its update, no gradient),
//!   `L_pi = -mean(A log pi(u_i | o_i) + 0.01 H(pi(. | o_i)))`;
//! - Adam 5e-4 for both, gradients clipped at a global norm of 10 each; actions sampled from
//!   the policy (`soft_policies`).
//!
//! Departures: the actor is a shared `in - 128 - ReLU - 128 - ReLU - A` MLP with the agent id
//! (EPyMARL's GRU actor without the recurrence, like the other baselines here); no reward or
//! return standardisation; the team reward is the mean of the agents' rewards.

use std::path::Path;

use ndarray::Array2;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

use maal_shared::config::{CentralVConfig, TrainConfig};
use maal_shared::rundir::{save_checkpoint, RunDirError};
use maal_shared::seeding::{trainer_rng, Rng};
use maal_shared::spec::EnvSpec;
use maal_shared::wire::{ActionData, Observation};

use super::episodes::{Actions, Collector, EpisodeBuffer, Featurizer, Steps};
use super::{check_finite, current_inputs, JointTrainer, MarlError};
use crate::nn::{clip_grad_norm, loss, soft_update, Activation, Adam, Mlp, Parameters, F};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CentralV {
    pub cfg: CentralVConfig,
    pub featurizer: Featurizer,
    pub collector: Collector,
    /// The current on-policy batch.
    pub batch: EpisodeBuffer,
    pub actor: Mlp,
    pub critic: Mlp,
    pub target_critic: Mlp,
    actor_opt: Adam,
    critic_opt: Adam,
    rng: Rng,
    pub train_steps: u64,
    pub last_loss: Option<f64>,
    /// A frozen copy for greedy evaluation ([`JointTrainer::evaluator`]): acts without
    /// exploration, keeps no episode, learns nothing.
    #[serde(skip)]
    pub greedy: bool,
}

/// Sample from softmax `p`.
fn sample(p: &[F], rng: &mut Rng) -> usize {
    let u: F = rng.random();
    let mut acc = 0.0;
    for (k, &x) in p.iter().enumerate() {
        acc += x;
        if u < acc {
            return k;
        }
    }
    p.len() - 1
}

impl CentralV {
    pub fn new(spec: &EnvSpec, config: &TrainConfig, state_dim: usize) -> Result<Self, MarlError> {
        let actions = Actions::of(spec).map_err(MarlError::Spec)?;
        if actions.continuous {
            return Err(MarlError::Spec("central-v needs discrete actions".into()));
        }
        let cfg = config.central_v.clone();
        let featurizer = Featurizer::new(spec, state_dim, true);
        let mut rng = trainer_rng(config.seed);
        let h = cfg.hidden;
        let actor =
            Mlp::new(&[featurizer.agent_dim(), h, h, actions.n], Activation::Relu, Activation::Identity, &mut rng);
        let critic = Mlp::new(
            &[featurizer.state_dim() + featurizer.n_agents, h, h, 1],
            Activation::Relu,
            Activation::Identity,
            &mut rng,
        );
        Ok(CentralV {
            collector: Collector::new(&featurizer, actions, true),
            batch: EpisodeBuffer::new(cfg.batch_episodes),
            target_critic: critic.clone(),
            critic,
            actor,
            actor_opt: Adam::new(cfg.lr as F),
            critic_opt: Adam::new(cfg.lr as F),
            featurizer,
            cfg,
            rng,
            train_steps: 0,
            last_loss: None,
            greedy: false,
        })
    }

    /// The policy's probabilities for inputs `x` `(rows, agent_dim)`.
    pub fn policy(&self, x: &Array2<F>) -> Array2<F> {
        loss::softmax(&self.actor.forward(x))
    }

    /// `[s, onehot(i)]` for every step row and agent.
    fn critic_inputs(&self, b: &Steps) -> Array2<F> {
        let (n, sd) = (b.n, b.s.ncols());
        let mut x = Array2::zeros((b.m * n, sd + n));
        for r in 0..b.m {
            for i in 0..n {
                let mut row = x.row_mut(r * n + i);
                row.slice_mut(ndarray::s![..sd]).assign(&b.s.row(r));
                row[sd + i] = 1.0;
            }
        }
        x
    }

    /// The n-step returns of every (transition, agent), bootstrapped from `v_target` (per step
    /// row and agent).
    fn returns(&self, b: &Steps, v_target: &Array2<F>) -> Vec<F> {
        let (n, gamma, nstep) = (b.n, self.cfg.gamma as F, self.cfg.nstep);
        let mut out = vec![0.0; b.k() * n];
        // transitions of one episode are consecutive, and the step row after an episode's
        // last transition is its final state
        let mut j0 = 0;
        while j0 < b.k() {
            let mut j1 = j0;
            while j1 + 1 < b.k() && b.row[j1 + 1] == b.row[j1] + 1 {
                j1 += 1;
            }
            let len = j1 - j0 + 1;
            let terminated = b.terminal[j1] > 0.0;
            for t in 0..len {
                let end = (t + nstep).min(len);
                for i in 0..n {
                    let mut g = 0.0;
                    let mut disc = 1.0;
                    for u in t..end {
                        g += disc * b.r[j0 + u];
                        disc *= gamma;
                    }
                    if !(terminated && end == len) {
                        let s_end = b.row[j0] + end;
                        g += disc * v_target[[s_end * n + i, 0]];
                    }
                    out[(j0 + t) * n + i] = g;
                }
            }
            j0 = j1 + 1;
        }
        out
    }

    /// One actor and one critic update on the batch; returns `L_V + L_pi`.
    pub fn train(&mut self) -> f64 {
        let all: Vec<usize> = (0..self.batch.len()).collect();
        let b = Steps::gather(&self.featurizer, &self.batch, &all);
        let (n, k) = (b.n, b.k());
        let cx = self.critic_inputs(&b);
        let vt = self.target_critic.forward(&cx);
        let g = self.returns(&b, &vt);
        // critic
        self.critic.zero_grad();
        let vc = self.critic.forward_cached(&cx);
        let mut gv = Array2::zeros((b.m * n, 1));
        let mut adv = vec![0.0; k * n];
        let mut l_v = 0.0f64;
        let kn = (k * n) as F;
        for j in 0..k {
            for i in 0..n {
                let r = b.row[j] * n + i;
                let d = vc.out[[r, 0]] - g[j * n + i];
                l_v += (d * d) as f64;
                gv[[r, 0]] = 2.0 * d / kn;
                adv[j * n + i] = -d;
            }
        }
        self.critic.backward_params(&vc, &gv);
        clip_grad_norm(&mut self.critic, self.cfg.grad_norm_clip as F);
        self.critic_opt.step(&mut self.critic);
        // actor
        self.actor.zero_grad();
        let ac = self.actor.forward_cached_shared(b.x.clone());
        let p = loss::softmax(&ac.out);
        let a = p.ncols();
        let mut gl = Array2::zeros(ac.out.raw_dim());
        let mut l_pi = 0.0f64;
        let c = self.cfg.entropy_coef as F;
        for j in 0..k {
            for i in 0..n {
                let r = b.row[j] * n + i;
                let u = b.u[j * n + i];
                let pr = p.row(r);
                let logp: Vec<F> = pr.iter().map(|&x| x.max(1e-12).ln()).collect();
                let h: F = -pr.iter().zip(&logp).map(|(p, l)| p * l).sum::<F>();
                let av = adv[j * n + i];
                l_pi -= ((av * logp[u] + c * h) / kn) as f64;
                for act in 0..a {
                    // d(log pi(u))/dz = onehot(u) - p; dH/dz = -p (log p + H)
                    let dlogp = (act == u) as u8 as F - pr[act];
                    let dh = -pr[act] * (logp[act] + h);
                    gl[[r, act]] = -(av * dlogp + c * dh) / kn;
                }
            }
        }
        self.actor.backward_params(&ac, &gl);
        clip_grad_norm(&mut self.actor, self.cfg.grad_norm_clip as F);
        self.actor_opt.step(&mut self.actor);
        soft_update(&mut self.target_critic, &self.critic, self.cfg.tau as F);
        self.train_steps += 1;
        l_v / kn as f64 + l_pi
    }
}

impl JointTrainer for CentralV {
    fn step(&mut self, obs: &[Observation], state: &[f32], actions: &mut [ActionData]) -> Result<(), MarlError> {
        if let Some(episode) = self.collector.observe(obs, state) {
            if self.greedy {
                return Ok(());
            }
            self.batch.push(episode);
            if self.batch.len() == self.cfg.batch_episodes {
                let loss = self.train();
                check_finite("central-v", self.train_steps, loss)?;
                self.last_loss = Some(loss);
                self.batch = EpisodeBuffer::new(self.cfg.batch_episodes);
            }
            return Ok(());
        }
        let x = current_inputs(&self.featurizer, &self.collector);
        let p = self.policy(&x);
        for (i, a) in actions.iter_mut().enumerate().take(self.featurizer.n_agents) {
            let p = p.row(i);
            let p = p.as_slice().expect("standard layout");
            // greedy: the policy's most likely action
            *a = ActionData::discrete(if self.greedy { super::argmax(p) } else { sample(p, &mut self.rng) });
        }
        self.collector.record(actions);
        Ok(())
    }

    fn evaluator(&mut self) -> Box<dyn JointTrainer> {
        Box::new(super::evaluation_copy(self, |t| &mut t.batch, |t| t.greedy = true))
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
    use super::super::episodes::Episode;
    use super::super::testing::{matrix_config, matrix_inputs, matrix_spec, play, PAYOFF};
    use super::*;
    use maal_shared::config::Algorithm;

    #[test]
    fn n_step_returns_by_hand() {
        let mut c = TrainConfig { algorithm: Algorithm::CentralV, method: None, beta: 0.0, ..Default::default() };
        c.central_v.nstep = 2;
        c.central_v.gamma = 0.5;
        let mut cv = CentralV::new(&matrix_spec(), &c, 1).unwrap();
        // one truncated episode of 3 transitions, team rewards 1, 2, 4 (both agents alike)
        let e = Episode {
            len: 3,
            obs: vec![1.0; 4 * 2],
            goals: vec![maal_shared::wire::NO_GOAL; 2],
            state: vec![1.0; 4],
            actions: vec![0.0; 3 * 2 * 3],
            action_index: vec![0; 6],
            rewards: vec![1.0, 1.0, 2.0, 2.0, 4.0, 4.0],
            terminated: false,
            z: 0,
        };
        cv.batch.push(e.clone());
        let b = Steps::gather(&cv.featurizer, &cv.batch, &[0]);
        // target values 10, 20, 30, 40 at steps 0..3 (both agents)
        let v = Array2::from_shape_fn((8, 1), |(r, _)| 10.0 * (r / 2 + 1) as F);
        let g = cv.returns(&b, &v);
        // G_0 = 1 + 0.5 * 2 + 0.25 * V(s_2) = 2 + 7.5; G_1 = 2 + 0.5 * 4 + 0.25 * 40 = 14;
        // G_2 = 4 + 0.5 * V(s_3) = 24
        assert_eq!(g, vec![9.5, 9.5, 14.0, 14.0, 24.0, 24.0]);
        // terminated: no bootstrap from the final state
        cv.batch = EpisodeBuffer::new(10);
        cv.batch.push(Episode { terminated: true, ..e });
        let b = Steps::gather(&cv.featurizer, &cv.batch, &[0]);
        let g = cv.returns(&b, &v);
        assert_eq!(g[4], 4.0);
        assert_eq!(g[2], 4.0);
    }

    #[test]
    fn learns_a_good_joint_action_of_the_matrix_game() {
        let mut c = matrix_config(Algorithm::CentralV, 0);
        c.central_v.lr = 5e-3;
        let mut cv = CentralV::new(&matrix_spec(), &c, 1).unwrap();
        play(&mut cv, 4000);
        let p = cv.policy(&matrix_inputs(&cv.featurizer));
        // the expected payoff of the learnt joint policy beats uniform play (-4.44) by far
        let mut value = 0.0;
        for a in 0..3 {
            for b in 0..3 {
                value += p[[0, a]] * p[[1, b]] * PAYOFF[a][b];
            }
        }
        assert!(value > -1.0, "expected payoff {value}, policy {p:?}");
    }
}
