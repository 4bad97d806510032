//! DQN (Mnih et al. 2015) for one agent with discrete actions, CleanRL-style: the
//! hyperparameters in one struct with their sources, a replay buffer, a target network, and the
//! update in the order of the pseudocode. Double DQN (van Hasselt et al. 2016) is an option.
//!
//! The hyperparameters are [`DqnConfig`] (`maal_shared::neural`, the `[dqn]` table of a run's
//! config), each default with its source: CleanRL's `dqn.py` (gamma 0.99, tau 1, epsilon
//! 1 -> 0.05 over half the run, a 120-84 ReLU network), with the departures said and measured
//! there (a buffer of 100,000, double DQN, learning rate 1e-3, batch 32, target every 200
//! steps, an update every 4 steps from step 1,000). One more, asked for by the MAAL issue:
//! gradients clipped at a global norm of 10. The loss is CleanRL's MSE; the Huber loss is an
//! option (`loss = "huber"`), no longer the default since it failed CartPole (docs/control.md).
//! Epsilon falls over episodes, or over environment steps as CleanRL's does
//! (`exploration_steps`). Truncation is not
//! terminal: the target bootstraps unless the episode terminated. The MAAL agents that drive
//! it are `crate::domains::navigation` (Simple Navigation) and `crate::domains::maze`.

use ndarray::{Array2, Axis};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::nn::{clip_grad_norm, gather_rows, loss, soft_update, Activation, Adam, Mlp, Parameters, F};

pub use maal_shared::neural::{DqnConfig, TdLoss};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DqnError {
    #[error("DQN loss is not finite ({loss}) at update {update}: the network diverged")]
    NonFinite { update: u64, loss: f64 },
    #[error("observation of {got} values, the network takes {expected}")]
    Shape { got: usize, expected: usize },
}

/// A ring buffer of transitions `(o, a, r, o', terminated)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayBuffer {
    dim: usize,
    capacity: usize,
    obs: Vec<F>,
    next_obs: Vec<F>,
    actions: Vec<u32>,
    rewards: Vec<F>,
    terminated: Vec<bool>,
    len: usize,
    pos: usize,
}

impl ReplayBuffer {
    pub fn new(dim: usize, capacity: usize) -> Self {
        let capacity = capacity.max(1);
        ReplayBuffer {
            dim,
            capacity,
            obs: vec![0.0; capacity * dim],
            next_obs: vec![0.0; capacity * dim],
            actions: vec![0; capacity],
            rewards: vec![0.0; capacity],
            terminated: vec![false; capacity],
            len: 0,
            pos: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn push(&mut self, obs: &[F], action: usize, reward: F, next_obs: &[F], terminated: bool) {
        let (d, p) = (self.dim, self.pos);
        self.obs[p * d..(p + 1) * d].copy_from_slice(obs);
        self.next_obs[p * d..(p + 1) * d].copy_from_slice(next_obs);
        self.actions[p] = action as u32;
        self.rewards[p] = reward;
        self.terminated[p] = terminated;
        self.pos = (p + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Transition `i` in the order stored (before the ring wraps): `(obs, action, reward,
    /// next_obs, terminated)`.
    pub fn get(&self, i: usize) -> (&[F], usize, F, &[F], bool) {
        let d = self.dim;
        (
            &self.obs[i * d..(i + 1) * d],
            self.actions[i] as usize,
            self.rewards[i],
            &self.next_obs[i * d..(i + 1) * d],
            self.terminated[i],
        )
    }

    /// `n` transitions drawn uniformly with replacement: `(obs, actions, rewards, next_obs,
    /// terminated)`.
    #[allow(clippy::type_complexity)]
    fn sample<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> (Array2<F>, Vec<usize>, Vec<F>, Array2<F>, Vec<bool>) {
        let d = self.dim;
        let idx: Vec<usize> = (0..n).map(|_| rng.random_range(0..self.len)).collect();
        (
            gather_rows(&self.obs, d, &idx),
            idx.iter().map(|&i| self.actions[i] as usize).collect(),
            idx.iter().map(|&i| self.rewards[i]).collect(),
            gather_rows(&self.next_obs, d, &idx),
            idx.iter().map(|&i| self.terminated[i]).collect(),
        )
    }
}

/// A DQN learner: online and target networks, optimiser and replay buffer, all checkpointable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dqn {
    pub config: DqnConfig,
    pub q: Mlp,
    pub target: Mlp,
    opt: Adam,
    buffer: ReplayBuffer,
    /// Environment steps recorded.
    pub steps: u64,
    /// Updates made.
    pub updates: u64,
    /// The loss of the last update.
    pub last_loss: Option<f64>,
}

impl Dqn {
    pub fn new<R: Rng + ?Sized>(obs_dim: usize, n_actions: usize, config: DqnConfig, rng: &mut R) -> Self {
        let mut sizes = vec![obs_dim];
        sizes.extend(&config.hidden);
        sizes.push(n_actions);
        let q = Mlp::new(&sizes, Activation::Relu, Activation::Identity, rng);
        let target = q.clone();
        let opt = Adam::new(config.learning_rate as F);
        let buffer = ReplayBuffer::new(obs_dim, config.buffer_size);
        Dqn { config, q, target, opt, buffer, steps: 0, updates: 0, last_loss: None }
    }

    /// `Q(o, .)`.
    pub fn q_values(&self, obs: &[F]) -> Result<Vec<F>, DqnError> {
        if obs.len() != self.q.inputs() {
            return Err(DqnError::Shape { got: obs.len(), expected: self.q.inputs() });
        }
        let x = Array2::from_shape_vec((1, obs.len()), obs.to_vec()).expect("one row");
        Ok(self.q.forward(&x).into_raw_vec_and_offset().0)
    }

    /// Epsilon-greedy: a uniform action with probability `epsilon`, else the first best.
    pub fn act<R: Rng + ?Sized>(&self, obs: &[F], epsilon: f64, rng: &mut R) -> Result<usize, DqnError> {
        let q = self.q_values(obs)?;
        if rng.random::<f64>() < epsilon {
            return Ok(rng.random_range(0..q.len()));
        }
        Ok(argmax(&q))
    }

    /// Record one environment step, and learn when the schedule says so. Returns the loss of
    /// the update made, if any.
    pub fn record<R: Rng + ?Sized>(
        &mut self,
        obs: &[F],
        action: usize,
        reward: f64,
        next_obs: &[F],
        terminated: bool,
        rng: &mut R,
    ) -> Result<Option<f64>, DqnError> {
        self.remember(obs, action, reward, next_obs, terminated)?;
        self.steps += 1;
        let c = &self.config;
        let mut out = None;
        if self.steps > c.learning_starts && self.steps.is_multiple_of(c.train_frequency.max(1)) {
            out = Some(self.update(rng)?);
        }
        if self.steps > self.config.learning_starts
            && self.steps.is_multiple_of(self.config.target_network_frequency.max(1))
        {
            soft_update(&mut self.target, &self.q, self.config.tau as F);
        }
        Ok(out)
    }

    /// The replay buffer.
    pub fn buffer(&self) -> &ReplayBuffer {
        &self.buffer
    }

    /// Store a transition without counting a step (no update, no target copy): the extra
    /// transitions of hindsight relabelling, which leave the update schedule as it was;
    /// [`Self::record`] stores through it too.
    pub fn remember(
        &mut self,
        obs: &[F],
        action: usize,
        reward: f64,
        next_obs: &[F],
        terminated: bool,
    ) -> Result<(), DqnError> {
        for o in [obs, next_obs] {
            if o.len() != self.q.inputs() {
                return Err(DqnError::Shape { got: o.len(), expected: self.q.inputs() });
            }
        }
        self.buffer.push(obs, action, reward as F, next_obs, terminated);
        Ok(())
    }

    /// One gradient step on a sampled batch: Huber loss between `Q(o, a)` and
    /// `r + gamma (1 - terminated) max_a' Q_target(o', a')` (Double DQN: `Q_target(o', argmax Q(o', .))`).
    fn update<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<f64, DqnError> {
        let n = self.config.batch_size.min(self.buffer.len()).max(1);
        let (obs, actions, rewards, next_obs, terminated) = self.buffer.sample(n, rng);
        let next_target = self.target.forward(&next_obs);
        let next_online = self.config.double.then(|| self.q.forward(&next_obs));
        let gamma = self.config.gamma as F;
        let cache = self.q.forward_cached(&obs);
        // only the taken action's entry has a gradient: its target is the TD target, the
        // others their own prediction
        let mut goal = cache.out.clone();
        for (b, row) in next_target.axis_iter(Axis(0)).enumerate() {
            let next = match &next_online {
                Some(on) => row[argmax(on.row(b).as_slice().expect("row"))],
                None => row.fold(F::NEG_INFINITY, |m, &x| m.max(x)),
            };
            let bootstrap = if terminated[b] { 0.0 } else { gamma * next };
            goal[[b, actions[b]]] = rewards[b] + bootstrap;
        }
        // the mean over the taken actions only, as CleanRL's gather does
        let (l, mut g) = match self.config.loss {
            TdLoss::Huber => loss::huber(&cache.out, &goal),
            TdLoss::Mse => loss::mse(&cache.out, &goal),
        };
        let scale = self.q.outputs() as F;
        g.mapv_inplace(|x| x * scale);
        let l = l * scale as f64;
        self.updates += 1;
        if !l.is_finite() {
            return Err(DqnError::NonFinite { update: self.updates, loss: l });
        }
        self.q.zero_grad();
        self.q.backward(&cache, &g);
        if self.config.max_grad_norm > 0.0 {
            clip_grad_norm(&mut self.q, self.config.max_grad_norm as F);
        }
        self.opt.step(&mut self.q);
        self.last_loss = Some(l);
        Ok(l)
    }
}

/// The first index of the largest value.
pub fn argmax(v: &[F]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A corridor of `N` cells: start in the middle, actions left/right, +1 and the end at the
    /// right wall, -0.05 a step, truncated after 20 steps.
    const N: usize = 7;

    fn one_hot(c: usize) -> Vec<F> {
        let mut v = vec![0.0; N];
        v[c] = 1.0;
        v
    }

    fn train(seed: u64, double: bool) -> Dqn {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let cfg = DqnConfig {
            learning_rate: 5e-3,
            buffer_size: 2000,
            learning_starts: 200,
            train_frequency: 1,
            target_network_frequency: 50,
            batch_size: 32,
            hidden: vec![32],
            double,
            ..Default::default()
        };
        let mut dqn = Dqn::new(N, 2, cfg, &mut rng);
        let total = 6000;
        let mut cell = N / 2;
        let mut t = 0;
        for step in 0..total {
            let eps = dqn.config.epsilon(step, total);
            let a = dqn.act(&one_hot(cell), eps, &mut rng).unwrap();
            let next = if a == 0 { cell.saturating_sub(1) } else { (cell + 1).min(N - 1) };
            let terminated = next == N - 1;
            let r = if terminated { 1.0 } else { -0.05 };
            dqn.record(&one_hot(cell), a, r, &one_hot(next), terminated, &mut rng).unwrap();
            t += 1;
            if terminated || t == 20 {
                cell = N / 2;
                t = 0;
            } else {
                cell = next;
            }
        }
        dqn
    }

    #[test]
    fn learns_to_walk_right_and_is_a_function_of_its_seed() {
        for double in [false, true] {
            let dqn = train(1, double);
            assert!(dqn.updates > 5000);
            for c in 0..N - 1 {
                let q = dqn.q_values(&one_hot(c)).unwrap();
                assert_eq!(argmax(&q), 1, "double {double}: cell {c} Q {q:?}");
            }
            // the value next to the goal is about its reward
            let q = dqn.q_values(&one_hot(N - 2)).unwrap();
            assert!((q[1] - 1.0).abs() < 0.2, "{q:?}");
        }
        assert_eq!(train(3, false), train(3, false));
        assert_ne!(train(3, false).q, train(4, false).q);
    }

    /// Two goals at the corridor's ends, the goal one-hot in the input, the wrong end
    /// terminal with 0, each step -0.01: the greedy policy walks to the goal from every cell.
    #[test]
    fn learns_a_goal_conditioned_corridor() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let cfg = DqnConfig {
            learning_rate: 1e-3,
            learning_starts: 1000,
            train_frequency: 4,
            batch_size: 32,
            target_network_frequency: 200,
            ..Default::default()
        };
        let input = |c: usize, g: usize| {
            let mut v = one_hot(c);
            v.extend([(g == 0) as u8 as F, (g == 1) as u8 as F]);
            v
        };
        let mut dqn = Dqn::new(N + 2, 3, cfg, &mut rng);
        let episodes = 2000;
        for e in 0..episodes {
            let g = e as usize % 2;
            let mut cell = N / 2;
            let eps = dqn.config.epsilon(e, episodes);
            for t in 0..30 {
                let a = dqn.act(&input(cell, g), eps, &mut rng).unwrap();
                let next = match a {
                    0 => cell.saturating_sub(1),
                    1 => (cell + 1).min(N - 1),
                    _ => cell,
                };
                let end = next == 0 || next == N - 1;
                let r = if end && (next == 0) == (g == 0) { 1.0 } else { -0.01 };
                dqn.record(&input(cell, g), a, r, &input(next, g), end, &mut rng).unwrap();
                cell = next;
                if end || t == 29 {
                    break;
                }
            }
        }
        for g in 0..2 {
            for c in 1..N - 1 {
                let q = dqn.q_values(&input(c, g)).unwrap();
                assert_eq!(argmax(&q), g, "goal {g} cell {c}: Q {q:?}");
            }
        }
    }

    #[test]
    fn checkpoint_round_trip_and_bad_input() {
        let dqn = train(2, true);
        let back: Dqn = serde_json::from_str(&serde_json::to_string(&dqn).unwrap()).unwrap();
        assert_eq!(back.q_values(&one_hot(1)).unwrap(), dqn.q_values(&one_hot(1)).unwrap());
        assert_eq!(dqn.q_values(&[0.0; 3]), Err(DqnError::Shape { got: 3, expected: N }));
        let cfg = DqnConfig::default();
        assert_eq!(cfg.epsilon(0, 100), 1.0);
        assert!((cfg.epsilon(25, 100) - 0.525).abs() < 1e-12);
        assert_eq!(cfg.epsilon(100, 100), 0.05);
    }

    #[test]
    fn a_diverging_update_is_an_error_not_a_panic() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
        let cfg = DqnConfig { learning_starts: 0, train_frequency: 1, batch_size: 1, ..Default::default() };
        let mut dqn = Dqn::new(2, 2, cfg, &mut rng);
        let e = dqn.record(&[0.0, 1.0], 0, f64::NAN, &[1.0, 0.0], false, &mut rng).unwrap_err();
        assert!(matches!(e, DqnError::NonFinite { update: 1, .. }), "{e}");
    }
}
