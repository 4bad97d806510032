//! TD3 (Fujimoto et al. 2018) for one agent with continuous actions in `[-1, 1]^d`,
//! CleanRL-style (`td3_continuous_action.py`): twin critics, target policy smoothing (noise 0.2
//! clipped at 0.5), the actor and the targets updated every second step. DDPG
//! ([`crate::learners::ddpg`]) is this learner with one critic and no target smoothing, which is how
//! CleanRL's `ddpg_continuous_action.py` differs from its TD3.
//!
//! The hyperparameters are [`Td3Config`] (`maal_shared::neural`, the `[td3]` and `[ddpg]`
//! tables of a run's config), each default with its source: CleanRL's TD3 (learning rate 3e-4
//! for both networks, gamma 0.99, tau 0.005, batch 256, exploration noise 0.1, learning from
//! step 25,000, policy frequency 2), with three departures said there (a buffer of 100,000, an
//! update every 4 steps, 64-64 networks). The actor ends in `tanh`; how an action in
//! `[-1, 1]^2` becomes MPE's five numbers is the agent's business (`crate::domains::navigation`).

use ndarray::{s, Array2};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::nn::{gather_rows, hcat, loss, soft_update, Activation, Adam, Mlp, Parameters, F};

pub use maal_shared::neural::Td3Config;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum Td3Error {
    #[error("critic loss is not finite ({loss}) at update {update}: the networks diverged")]
    NonFinite { update: u64, loss: f64 },
    #[error("{what} of {got} values, the networks take {expected}")]
    Shape { what: &'static str, got: usize, expected: usize },
}

/// A standard normal draw (Box-Muller; no extra crate).
pub fn normal<R: Rng + ?Sized>(rng: &mut R) -> F {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as F
}

/// Transitions `(o, a, r, o', terminated)` with continuous actions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Replay {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    obs: Vec<F>,
    next_obs: Vec<F>,
    actions: Vec<F>,
    rewards: Vec<F>,
    terminated: Vec<bool>,
    len: usize,
    pos: usize,
}

impl Replay {
    fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Self {
        Replay {
            obs_dim,
            act_dim,
            capacity: capacity.max(1),
            obs: Vec::new(),
            next_obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            terminated: Vec::new(),
            len: 0,
            pos: 0,
        }
    }

    fn push(&mut self, o: &[F], a: &[F], r: F, o2: &[F], term: bool) {
        if self.len < self.capacity {
            self.obs.extend_from_slice(o);
            self.next_obs.extend_from_slice(o2);
            self.actions.extend_from_slice(a);
            self.rewards.push(r);
            self.terminated.push(term);
            self.len += 1;
        } else {
            let (p, d, k) = (self.pos, self.obs_dim, self.act_dim);
            self.obs[p * d..(p + 1) * d].copy_from_slice(o);
            self.next_obs[p * d..(p + 1) * d].copy_from_slice(o2);
            self.actions[p * k..(p + 1) * k].copy_from_slice(a);
            self.rewards[p] = r;
            self.terminated[p] = term;
        }
        self.pos = (self.pos + 1) % self.capacity;
    }

    fn sample<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Batch {
        let idx: Vec<usize> = (0..n).map(|_| rng.random_range(0..self.len)).collect();
        Batch {
            obs: gather_rows(&self.obs, self.obs_dim, &idx),
            actions: gather_rows(&self.actions, self.act_dim, &idx),
            rewards: idx.iter().map(|&i| self.rewards[i]).collect(),
            next_obs: gather_rows(&self.next_obs, self.obs_dim, &idx),
            terminated: idx.iter().map(|&i| self.terminated[i]).collect(),
        }
    }
}

struct Batch {
    obs: Array2<F>,
    actions: Array2<F>,
    rewards: Vec<F>,
    next_obs: Array2<F>,
    terminated: Vec<bool>,
}

/// The learner: actor, critics, their targets and optimisers, and the replay buffer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Td3 {
    pub config: Td3Config,
    pub actor: Mlp,
    actor_target: Mlp,
    /// One critic (DDPG) or two (TD3), each `Q(o, a)` on `[o, a]`.
    pub critics: Vec<Mlp>,
    critic_targets: Vec<Mlp>,
    actor_opt: Adam,
    critic_opts: Vec<Adam>,
    replay: Replay,
    pub steps: u64,
    pub updates: u64,
    /// The critic loss of the last update.
    pub last_loss: Option<f64>,
}

impl Td3 {
    pub fn new<R: Rng + ?Sized>(obs_dim: usize, act_dim: usize, config: Td3Config, rng: &mut R) -> Self {
        let sizes = |i: usize, o: usize| {
            let mut v = vec![i];
            v.extend(&config.hidden);
            v.push(o);
            v
        };
        let actor = Mlp::new(&sizes(obs_dim, act_dim), Activation::Relu, Activation::Tanh, rng);
        let n_critics = if config.twin_critics { 2 } else { 1 };
        let critics: Vec<Mlp> = (0..n_critics)
            .map(|_| Mlp::new(&sizes(obs_dim + act_dim, 1), Activation::Relu, Activation::Identity, rng))
            .collect();
        let lr = config.learning_rate as F;
        Td3 {
            actor_target: actor.clone(),
            actor,
            critic_targets: critics.clone(),
            critic_opts: critics.iter().map(|_| Adam::new(lr)).collect(),
            critics,
            actor_opt: Adam::new(lr),
            replay: Replay::new(obs_dim, act_dim, config.buffer_size),
            config,
            steps: 0,
            updates: 0,
            last_loss: None,
        }
    }

    fn check(&self, what: &'static str, got: usize, expected: usize) -> Result<(), Td3Error> {
        (got == expected).then_some(()).ok_or(Td3Error::Shape { what, got, expected })
    }

    /// `mu(o)`, in `[-1, 1]^d`.
    pub fn policy(&self, obs: &[F]) -> Result<Vec<F>, Td3Error> {
        self.check("observation", obs.len(), self.actor.inputs())?;
        let x = Array2::from_shape_vec((1, obs.len()), obs.to_vec()).expect("one row");
        Ok(self.actor.forward(&x).into_raw_vec_and_offset().0)
    }

    /// Exploration: uniform in `[-1, 1]^d` before learning starts, then `mu(o)` plus Gaussian
    /// noise, clipped to `[-1, 1]`.
    pub fn act<R: Rng + ?Sized>(&self, obs: &[F], rng: &mut R) -> Result<Vec<F>, Td3Error> {
        if self.steps < self.config.learning_starts {
            self.check("observation", obs.len(), self.actor.inputs())?;
            return Ok((0..self.actor.outputs()).map(|_| rng.random_range(-1.0..=1.0)).collect());
        }
        let sigma = self.config.exploration_noise as F;
        Ok(self.policy(obs)?.into_iter().map(|a| (a + sigma * normal(rng)).clamp(-1.0, 1.0)).collect())
    }

    /// Record one environment step and learn on schedule; returns the critic loss of an update.
    pub fn record<R: Rng + ?Sized>(
        &mut self,
        obs: &[F],
        action: &[F],
        reward: f64,
        next_obs: &[F],
        terminated: bool,
        rng: &mut R,
    ) -> Result<Option<f64>, Td3Error> {
        self.remember(obs, action, reward, next_obs, terminated)?;
        self.steps += 1;
        if self.steps <= self.config.learning_starts || !self.steps.is_multiple_of(self.config.train_frequency.max(1)) {
            return Ok(None);
        }
        self.update(rng).map(Some)
    }

    /// Transitions in the replay buffer.
    pub fn replay_len(&self) -> usize {
        self.replay.len
    }

    /// Store a transition without counting a step (no update): the extra transitions of
    /// hindsight relabelling, which leave the update schedule as it was; [`Self::record`]
    /// stores through it too.
    pub fn remember(
        &mut self,
        obs: &[F],
        action: &[F],
        reward: f64,
        next_obs: &[F],
        terminated: bool,
    ) -> Result<(), Td3Error> {
        self.check("observation", obs.len(), self.actor.inputs())?;
        self.check("next observation", next_obs.len(), self.actor.inputs())?;
        self.check("action", action.len(), self.actor.outputs())?;
        self.replay.push(obs, action, reward as F, next_obs, terminated);
        Ok(())
    }

    fn q(critic: &Mlp, obs: &Array2<F>, actions: &Array2<F>) -> Array2<F> {
        critic.forward(&hcat(obs, actions))
    }

    fn update<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<f64, Td3Error> {
        let c = self.config.clone();
        let n = c.batch_size.min(self.replay.len).max(1);
        let b = self.replay.sample(n, rng);
        // the target: r + gamma (1 - terminated) min_k Q'_k(o', clip(mu'(o') + clipped noise))
        let mut next_a = self.actor_target.forward(&b.next_obs);
        if c.policy_noise > 0.0 {
            let (sd, clip) = (c.policy_noise as F, c.noise_clip as F);
            next_a.mapv_inplace(|a| (a + (sd * normal(rng)).clamp(-clip, clip)).clamp(-1.0, 1.0));
        }
        let next_q: Vec<Array2<F>> = self.critic_targets.iter().map(|t| Self::q(t, &b.next_obs, &next_a)).collect();
        let y = Array2::from_shape_fn((n, 1), |(i, _)| {
            let m = next_q.iter().map(|q| q[[i, 0]]).fold(F::INFINITY, F::min);
            b.rewards[i] + if b.terminated[i] { 0.0 } else { c.gamma as F * m }
        });
        let input = hcat(&b.obs, &b.actions);
        self.updates += 1;
        let mut total = 0.0;
        for (critic, opt) in self.critics.iter_mut().zip(&mut self.critic_opts) {
            let cache = critic.forward_cached(&input);
            let (l, g) = loss::mse(&cache.out, &y);
            if !l.is_finite() {
                return Err(Td3Error::NonFinite { update: self.updates, loss: l });
            }
            total += l;
            critic.zero_grad();
            critic.backward(&cache, &g);
            opt.step(critic);
        }
        if self.updates.is_multiple_of(c.policy_frequency.max(1)) {
            // the actor ascends Q_1(o, mu(o)): the loss's gradient reaches it through the
            // critic's action inputs (only the input gradient is taken through the critic)
            let a_cache = self.actor.forward_cached(&b.obs);
            let q_in = hcat(&b.obs, &a_cache.out);
            let critic = &mut self.critics[0];
            let q_cache = critic.forward_cached(&q_in);
            let g_q = Array2::from_elem((n, 1), -1.0 / n as F);
            let g_in = critic.backward_input(&q_cache, &g_q);
            let g_a = g_in.slice(s![.., b.obs.ncols()..]).to_owned();
            self.actor.zero_grad();
            self.actor.backward(&a_cache, &g_a);
            self.actor_opt.step(&mut self.actor);
            let tau = c.tau as F;
            soft_update(&mut self.actor_target, &self.actor, tau);
            for (t, q) in self.critic_targets.iter_mut().zip(&self.critics) {
                soft_update(t, q, tau);
            }
        }
        let l = total / self.critics.len() as f64;
        self.last_loss = Some(l);
        Ok(l)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A continuous bandit: one observation, reward `-(a - 0.5)^2`, every step terminal.
    pub fn bandit(mut learner: Td3, seed: u64) -> (Td3, F) {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        for _ in 0..3000 {
            let a = learner.act(&[1.0], &mut rng).unwrap();
            let r = -((a[0] - 0.5) as f64).powi(2);
            learner.record(&[1.0], &a, r, &[1.0], true, &mut rng).unwrap();
        }
        let mu = learner.policy(&[1.0]).unwrap()[0];
        (learner, mu)
    }

    pub fn small() -> Td3Config {
        Td3Config {
            learning_rate: 3e-3,
            buffer_size: 5000,
            batch_size: 64,
            learning_starts: 200,
            hidden: vec![32, 32],
            tau: 0.05,
            train_frequency: 1,
            ..Default::default()
        }
    }

    #[test]
    fn td3_finds_the_best_action_and_is_a_function_of_its_seed() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let (learner, mu) = bandit(Td3::new(1, 1, small(), &mut rng), 1);
        assert!((mu - 0.5).abs() < 0.1, "mu(o) = {mu}");
        assert_eq!(learner.critics.len(), 2);
        let again = bandit(Td3::new(1, 1, small(), &mut rand_pcg::Pcg64::seed_from_u64(1)), 1).0;
        assert_eq!(learner, again);
        let back: Td3 = serde_json::from_str(&serde_json::to_string(&learner).unwrap()).unwrap();
        assert_eq!(back.policy(&[1.0]).unwrap(), learner.policy(&[1.0]).unwrap());
    }

    #[test]
    fn bad_shapes_and_divergence_are_errors() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
        let mut l = Td3::new(2, 1, Td3Config { learning_starts: 0, batch_size: 1, ..small() }, &mut rng);
        assert_eq!(l.policy(&[0.0]), Err(Td3Error::Shape { what: "observation", got: 1, expected: 2 }));
        let e = l.record(&[0.0, 0.0], &[0.0, 0.0], 0.0, &[0.0, 0.0], true, &mut rng).unwrap_err();
        assert_eq!(e, Td3Error::Shape { what: "action", got: 2, expected: 1 });
        let e = l.record(&[0.0, 0.0], &[0.0], f64::NAN, &[0.0, 0.0], true, &mut rng).unwrap_err();
        assert!(matches!(e, Td3Error::NonFinite { update: 1, .. }), "{e}");
        let mut sum = 0.0;
        for _ in 0..20_000 {
            sum += normal(&mut rng) as f64;
        }
        assert!((sum / 20_000.0).abs() < 0.03);
    }
}
