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
//! MAPPO and IPPO (`[ppo]`, EPyMARL @cbc38c0's `mappo.yaml`, `ippo.yaml`,
//! `learners/ppo_learner.py`) are this trainer with [`Ppo`] set: the policy of the batch's
//! episodes is kept (`pi_old`), and each batch gets `epochs` passes, each one critic step as
//! above (the advantage from the critic before it) and one actor step on
//! `L_pi = -mean(min(rho A, clip(rho, 1 - eps, 1 + eps) A) + c H)`, `rho = pi(u) / pi_old(u)`;
//! the target critic moves once per batch. MAPPO's critic input is `[s, onehot(i)]`, IPPO's
//! the agent's own input (`ac_critic`: its observation and id).
//!
//! Departures: the actor is a shared `in - 128 - ReLU - 128 - ReLU - A` MLP with the agent id
//! (EPyMARL's GRU actor without the recurrence, like the other baselines here); no reward or
//! return standardisation; the team reward is the mean of the agents' rewards.

use ndarray::Array2;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

use maal_shared::config::{Algorithm, CentralVConfig, TrainConfig};
use maal_shared::seeding::{trainer_rng, Rng};
use maal_shared::spec::EnvSpec;
use maal_shared::wire::{ActionData, Observation};

use super::episodes::{Actions, Collector, Episode, EpisodeBuffer, Featurizer, Steps};
use super::trainer::{episode_batch_fields, EpisodeBatch};
use super::{current_inputs, MarlError};
use crate::nn::{clip_grad_norm, loss, soft_update, Activation, Adam, Mlp, Parameters, F};

/// PPO's passes over a batch (MAPPO, IPPO); `None` in [`CentralV::ppo`] is Central-V itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ppo {
    pub epochs: usize,
    pub eps_clip: f64,
    /// The critic sees each agent's own input (IPPO) instead of the state (MAPPO).
    pub agent_critic: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CentralV {
    pub cfg: CentralVConfig,
    pub ppo: Option<Ppo>,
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
            return Err(MarlError::Spec(format!("{} needs discrete actions", config.algorithm.name())));
        }
        let (cfg, ppo) = match config.algorithm {
            Algorithm::Mappo | Algorithm::Ippo => (
                config.ppo.actor_critic(),
                Some(Ppo {
                    epochs: config.ppo.epochs,
                    eps_clip: config.ppo.eps_clip,
                    agent_critic: config.algorithm == Algorithm::Ippo,
                }),
            ),
            _ => (config.central_v.clone(), None),
        };
        let featurizer = Featurizer::new(spec, state_dim, true);
        let mut rng = trainer_rng(config.seed);
        let h = cfg.hidden;
        let actor =
            Mlp::new(&[featurizer.agent_dim(), h, h, actions.n], Activation::Relu, Activation::Identity, &mut rng);
        let critic_in = if ppo.as_ref().is_some_and(|p| p.agent_critic) {
            featurizer.agent_dim()
        } else {
            featurizer.state_dim() + featurizer.n_agents
        };
        let critic = Mlp::new(&[critic_in, h, h, 1], Activation::Relu, Activation::Identity, &mut rng);
        Ok(CentralV {
            ppo,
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

    /// One actor and one critic update on the batch (Central-V), or PPO's passes; returns
    /// `L_V + L_pi` (of the last pass).
    pub fn train(&mut self) -> f64 {
        let all: Vec<usize> = (0..self.batch.len()).collect();
        let b = Steps::gather(&self.featurizer, &self.batch, &all);
        let cx = if self.agent_critic() { (*b.x).clone() } else { self.critic_inputs(&b) };
        let vt = self.target_critic.forward(&cx);
        let g = self.returns(&b, &vt);
        let loss = match self.ppo.clone() {
            None => {
                let (l_v, adv) = self.critic_step(&b, &cx, &g);
                l_v + self.actor_step(&b, &adv, None)
            }
            Some(ppo) => {
                // the batch's policy, kept for the ratio
                let old = self.taken_log_probs(&b);
                let mut loss = 0.0;
                for _ in 0..ppo.epochs {
                    let (l_v, adv) = self.critic_step(&b, &cx, &g);
                    loss = l_v + self.actor_step(&b, &adv, Some((&old, ppo.eps_clip as F)));
                }
                loss
            }
        };
        soft_update(&mut self.target_critic, &self.critic, self.cfg.tau as F);
        self.train_steps += 1;
        loss
    }

    /// One critic step towards the returns `g`; returns `L_V` and the advantages `g - V`
    /// (the critic before the step).
    fn critic_step(&mut self, b: &Steps, cx: &Array2<F>, g: &[F]) -> (f64, Vec<F>) {
        let (n, k) = (b.n, b.k());
        self.critic.zero_grad();
        let vc = self.critic.forward_cached(cx);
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
        (l_v / kn as f64, adv)
    }

    /// One actor step; returns `L_pi`. Central-V's (`clip` `None`):
    /// `L_pi = -mean(A log pi(u) + c H)`. PPO's (`clip` the batch policy's log-probabilities of
    /// the taken actions and `eps`): `-mean(min(rho A, clip(rho, 1 - eps, 1 + eps) A) + c H)`,
    /// whose gradient flows through `rho` only where the unclipped term is the smaller one.
    fn actor_step(&mut self, b: &Steps, adv: &[F], clip: Option<(&[F], F)>) -> f64 {
        let (n, k) = (b.n, b.k());
        let kn = (k * n) as F;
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
                // the surrogate term and its factor on d(log pi(u))/dz
                let (term, factor) = match clip {
                    None => (av * logp[u], av),
                    Some((old, eps)) => {
                        let rho = (logp[u] - old[j * n + i]).exp();
                        let clipped = rho.clamp(1.0 - eps, 1.0 + eps) * av;
                        if rho * av <= clipped {
                            (rho * av, av * rho)
                        } else {
                            (clipped, 0.0)
                        }
                    }
                };
                l_pi -= ((term + c * h) / kn) as f64;
                for act in 0..a {
                    // d(log pi(u))/dz = onehot(u) - p; dH/dz = -p (log p + H)
                    let dlogp = (act == u) as u8 as F - pr[act];
                    let dh = -pr[act] * (logp[act] + h);
                    gl[[r, act]] = -(factor * dlogp + c * dh) / kn;
                }
            }
        }
        self.actor.backward_params(&ac, &gl);
        clip_grad_norm(&mut self.actor, self.cfg.grad_norm_clip as F);
        self.actor_opt.step(&mut self.actor);
        l_pi
    }

    /// The log-probability of every (transition, agent)'s taken action under the current
    /// policy, `k * n + i`.
    fn taken_log_probs(&self, b: &Steps) -> Vec<F> {
        let p = self.policy(&b.x);
        (0..b.k() * b.n).map(|ji| p[[b.row[ji / b.n] * b.n + ji % b.n, b.u[ji]]].max(1e-12).ln()).collect()
    }

    fn agent_critic(&self) -> bool {
        self.ppo.as_ref().is_some_and(|p| p.agent_critic)
    }
}

impl EpisodeBatch for CentralV {
    fn method(&self) -> &'static str {
        "central-v"
    }

    episode_batch_fields!(batch);

    /// On-policy: a batch of exactly `batch_episodes`, dropped once trained on.
    fn store(&mut self, episode: Episode) -> bool {
        self.batch.push(episode);
        self.batch.len() == self.cfg.batch_episodes
    }

    fn train_batch(&mut self) -> f64 {
        self.train()
    }

    fn trained(&mut self) {
        self.batch = EpisodeBuffer::new(self.cfg.batch_episodes);
    }

    fn act(&mut self, _obs: &[Observation], actions: &mut [ActionData]) {
        let x = current_inputs(&self.featurizer, &self.collector);
        let p = self.policy(&x);
        for (i, a) in actions.iter_mut().enumerate().take(self.featurizer.n_agents) {
            let p = p.row(i);
            let p = p.as_slice().expect("standard layout");
            // greedy: the policy's most likely action
            *a = ActionData::discrete(if self.greedy { super::argmax(p) } else { sample(p, &mut self.rng) });
        }
        self.collector.record(actions);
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

    /// PPO with one pass is Central-V: the ratio is exactly 1, no term is clipped, and the
    /// surrogate's gradient is `A d log pi`. MAPPO with Central-V's settings and `epochs` 1
    /// trains the same networks, bit for bit.
    #[test]
    fn one_ppo_pass_is_central_v() {
        let cv_config = matrix_config(Algorithm::CentralV, 0);
        let mut ppo_config = matrix_config(Algorithm::Mappo, 0);
        let cv = &cv_config.central_v;
        ppo_config.ppo = maal_shared::config::PpoConfig {
            batch_episodes: cv.batch_episodes,
            lr: cv.lr,
            gamma: cv.gamma,
            hidden: cv.hidden,
            entropy_coef: cv.entropy_coef,
            nstep: cv.nstep,
            tau: cv.tau,
            grad_norm_clip: cv.grad_norm_clip,
            epochs: 1,
            eps_clip: 0.2,
        };
        let mut a = CentralV::new(&matrix_spec(), &cv_config, 1).unwrap();
        let mut b = CentralV::new(&matrix_spec(), &ppo_config, 1).unwrap();
        play(&mut a, 200);
        play(&mut b, 200);
        assert!(a.train_steps > 0);
        assert_eq!((a.actor.clone(), a.critic.clone()), (b.actor.clone(), b.critic.clone()));
        // a second pass moves the policy further on the same batch
        ppo_config.ppo.epochs = 2;
        let mut c = CentralV::new(&matrix_spec(), &ppo_config, 1).unwrap();
        play(&mut c, 200);
        assert_ne!(a.actor, c.actor);
    }

    /// The clipped surrogate: where `rho` has left `[1 - eps, 1 + eps]` on the side the
    /// advantage favours, the term is constant and gives no gradient; on the other side it
    /// still does.
    #[test]
    fn the_surrogate_is_clipped_on_the_advantages_side() {
        let mut c = matrix_config(Algorithm::Ippo, 0);
        c.ppo.entropy_coef = 0.0;
        let mut t = CentralV::new(&matrix_spec(), &c, 1).unwrap();
        // half a batch of 10: nothing trained yet
        play(&mut t, 5);
        assert_eq!((t.batch.len(), t.train_steps), (5, 0));
        let probe = t.clone();
        let all: Vec<usize> = (0..probe.batch.len()).collect();
        let b = Steps::gather(&probe.featurizer, &probe.batch, &all);
        let now = probe.taken_log_probs(&b);
        // the old policy gave every taken action 1/1.5 of its probability now: rho = 1.5
        let old: Vec<F> = now.iter().map(|l| l - (1.5 as F).ln()).collect();
        let before = probe.actor.clone();
        let positive = vec![1.0; b.k() * b.n];
        let mut clipped = probe.clone();
        clipped.actor_step(&b, &positive, Some((&old, 0.2)));
        assert_eq!(clipped.actor, before, "A > 0 and rho > 1 + eps: clipped, no step");
        let negative = vec![-1.0; b.k() * b.n];
        let mut moved = probe.clone();
        moved.actor_step(&b, &negative, Some((&old, 0.2)));
        assert_ne!(moved.actor, before, "A < 0 and rho > 1 + eps: the unclipped term is the smaller, it moves");
        // the IPPO critic reads the agent's own input
        assert_eq!(t.critic.layers[0].w.ncols(), t.featurizer.agent_dim());
        let mappo = CentralV::new(&matrix_spec(), &matrix_config(Algorithm::Mappo, 0), 1).unwrap();
        assert_eq!(mappo.critic.layers[0].w.ncols(), mappo.featurizer.state_dim() + 2);
    }

    #[test]
    fn mappo_and_ippo_learn_a_good_joint_action_of_the_matrix_game() {
        for algorithm in [Algorithm::Mappo, Algorithm::Ippo] {
            let mut c = matrix_config(algorithm, 0);
            c.ppo.lr = 5e-3;
            c.ppo.entropy_coef = 0.01;
            let mut t = CentralV::new(&matrix_spec(), &c, 1).unwrap();
            play(&mut t, 4000);
            let p = t.policy(&matrix_inputs(&t.featurizer));
            let mut value = 0.0;
            for a in 0..3 {
                for b in 0..3 {
                    value += p[[0, a]] * p[[1, b]] * PAYOFF[a][b];
                }
            }
            assert!(value > -1.0, "{}: expected payoff {value}, policy {p:?}", algorithm.name());
        }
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
