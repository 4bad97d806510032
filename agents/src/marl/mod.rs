//! The paper's MARL baselines as centralized trainers (docs/design.md §6, §9; their defaults
//! and losses with sources are in docs/baselines.md): one [`JointTrainer`] for all agents,
//! fed the joint observations and the environment's `state()` at every step, in one process.
//! They see no recognition and no legibility reward: they are what MAAL is compared with.
//!
//! - [`q_learner`]: IQL (neural), VDN and QMIX, PyMARL/EPyMARL's `q_learner`;
//! - [`qtran`]: QTRAN-base (PyMARL) and QTRAN-alt (the MAVEN repository);
//! - [`maven`]: MAVEN (`noise_mix`);
//! - [`central_v`]: Central-V (EPyMARL `maa2c`), and MAPPO and IPPO on it (EPyMARL `mappo`, `ippo`);
//! - [`maddpg`]: MADDPG and MATD3.
//!
//! What they share sits here, in [`episodes`] and in [`trainer`]: featurizing, the episode
//! buffer, the parameter-shared agent network, epsilon-greedy selection, and for the
//! episode-batch baselines the loop around their loss ([`trainer::EpisodeBatch`]: storing
//! episodes, training on a full batch, the greedy evaluation copy, progress, the one-file
//! checkpoint), so each baseline's file holds its own loss and action choice.

// the losses walk (transition, agent, action) grids by index, as the equations do
#![allow(clippy::needless_range_loop)]

pub mod central_v;
pub mod episodes;
pub mod explore;
pub mod maddpg;
pub mod maven;
pub mod q_learner;
pub mod qmix;
pub mod qtran;
pub mod rnn;
pub mod trainer;

use std::path::Path;
use std::sync::Arc;

use ndarray::Array2;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

use maal_shared::config::{Algorithm, TrainConfig};
use maal_shared::rundir::{load_checkpoint, RunDirError};
use maal_shared::seeding::Rng;
use maal_shared::spec::EnvSpec;
use maal_shared::wire::{ActionData, Observation};

use crate::nn::{Activation, Batch, Linear, Mlp, MlpCache, Parameters, F};

#[derive(Debug, thiserror::Error)]
pub enum MarlError {
    #[error("{method}: the loss is not finite ({loss}) at train step {step}: the networks diverged")]
    NonFinite { method: &'static str, step: u64, loss: f64 },
    #[error("{0}")]
    Spec(String),
    #[error(transparent)]
    Checkpoint(#[from] RunDirError),
}

/// One trainer for every agent of a run.
pub trait JointTrainer: Send {
    /// Take observation `t` of every agent (with the rewards of step `t - 1`) and the state
    /// at `t`; learn what is due; write every agent's action for `t` (left alone when the
    /// observation ends the episode).
    fn step(&mut self, obs: &[Observation], state: &[f32], actions: &mut [ActionData]) -> Result<(), MarlError>;
    /// Train steps taken and the last loss (for progress lines and `learner-*.txt`).
    fn progress(&self) -> (u64, Option<f64>);
    /// Write the whole trainer (networks, optimisers, buffer, generator): a resume continues
    /// to the same episodes.
    fn save(&self, path: &Path) -> Result<(), RunDirError>;
    /// A frozen copy for a block of greedy evaluation episodes: it acts without exploration
    /// (epsilon 0, the policy's or actor's argmax), keeps no episode and learns nothing. The
    /// trainer itself is not touched, so its training runs the same with evaluation on or off;
    /// the copy starts from the trainer's state, generator included, so a block is a function
    /// of the training before it.
    fn evaluator(&mut self) -> Box<dyn JointTrainer>;
}

/// `t` without its replay buffer (taken out with `buffer` while cloning, then put back), made
/// greedy by `greedy`: the copy [`JointTrainer::evaluator`] hands out.
fn evaluation_copy<T: Clone>(
    t: &mut T,
    buffer: impl Fn(&mut T) -> &mut episodes::EpisodeBuffer,
    greedy: impl Fn(&mut T),
) -> T {
    let kept = std::mem::replace(buffer(t), episodes::EpisodeBuffer::new(0));
    let mut copy = t.clone();
    *buffer(t) = kept;
    greedy(&mut copy);
    copy
}

/// The trainer for `config.algorithm` (a joint one), fresh or from the checkpoint `from`.
/// `state_dim` is the length of the environment's raw `state()`.
pub fn build(
    spec: &EnvSpec,
    config: &TrainConfig,
    state_dim: usize,
    from: Option<&Path>,
) -> Result<Box<dyn JointTrainer>, MarlError> {
    use serde::de::DeserializeOwned;
    // `[explore] count_bonus`: the trainer inside the bonus's wrapper (its checkpoint too)
    let bonus = config.explore.count_bonus;
    fn load<T: JointTrainer + Serialize + DeserializeOwned + 'static>(
        p: &Path,
        bonus: f64,
    ) -> Result<Box<dyn JointTrainer>, MarlError> {
        Ok(if bonus > 0.0 {
            Box::new(load_checkpoint::<explore::CountBonus<T>>(p)?)
        } else {
            Box::new(load_checkpoint::<T>(p)?)
        })
    }
    fn wrap<T: JointTrainer + Serialize + DeserializeOwned + 'static>(t: T, bonus: f64) -> Box<dyn JointTrainer> {
        if bonus > 0.0 {
            Box::new(explore::CountBonus::new(t, bonus))
        } else {
            Box::new(t)
        }
    }
    use Algorithm as A;
    if let Some(p) = from {
        return match config.algorithm {
            A::Iql | A::Vdn | A::Qmix => load::<q_learner::QLearner>(p, bonus),
            A::QtranBase | A::QtranAlt => load::<qtran::Qtran>(p, bonus),
            A::Maven => load::<maven::Maven>(p, bonus),
            A::CentralV | A::Mappo | A::Ippo => load::<central_v::CentralV>(p, bonus),
            A::Maddpg | A::Matd3 => load::<maddpg::Maddpg>(p, bonus),
            a => Err(MarlError::Spec(format!("{} is not a centralized baseline", a.name()))),
        };
    }
    Ok(match config.algorithm {
        A::Iql | A::Vdn | A::Qmix => wrap(q_learner::QLearner::new(spec, config, state_dim)?, bonus),
        A::QtranBase | A::QtranAlt => wrap(qtran::Qtran::new(spec, config, state_dim)?, bonus),
        A::Maven => wrap(maven::Maven::new(spec, config, state_dim)?, bonus),
        A::CentralV | A::Mappo | A::Ippo => wrap(central_v::CentralV::new(spec, config, state_dim)?, bonus),
        A::Maddpg | A::Matd3 => wrap(maddpg::Maddpg::new(spec, config)?, bonus),
        a => return Err(MarlError::Spec(format!("{} is not a centralized baseline", a.name()))),
    })
}

/// The parameter-shared agent network of the value-based baselines: EPyMARL's non-recurrent
/// agent, `Linear(in, H) - ReLU - Linear(H, H) - ReLU` (the `body`, whose output is the agent's
/// hidden state `h_i`, which QTRAN reads) and `Linear(H, A)` (the `head`, the Q-values).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentNet {
    pub body: Mlp,
    pub head: Linear,
}

pub struct AgentCache {
    pub body: MlpCache,
    /// `(rows, A)`.
    pub q: Array2<F>,
}

impl AgentCache {
    /// The hidden states `h_i`, `(rows, H)`.
    pub fn hidden(&self) -> &Array2<F> {
        &self.body.out
    }
}

impl AgentNet {
    pub fn new(inputs: usize, hidden: usize, actions: usize, rng: &mut Rng) -> Self {
        AgentNet {
            body: Mlp::new(&[inputs, hidden, hidden], Activation::Relu, Activation::Relu, rng),
            head: Linear::new(hidden, actions, rng),
        }
    }

    pub fn q(&self, x: &Array2<F>) -> Array2<F> {
        self.head.forward(&self.body.forward(x))
    }

    pub fn forward_cached(&self, x: &Array2<F>) -> AgentCache {
        self.forward_cached_shared(Arc::new(x.clone()))
    }

    /// [`AgentNet::forward_cached`] on an input the cache shares rather than copies.
    pub fn forward_cached_shared(&self, x: Arc<Array2<F>>) -> AgentCache {
        self.forward_cached_batch(&Batch::new(x))
    }

    /// [`AgentNet::forward_cached`] on a [`Batch`] (one the target network reads too).
    pub fn forward_cached_batch(&self, x: &Batch) -> AgentCache {
        let body = self.body.forward_cached_batch(x);
        let q = self.head.forward(&body.out);
        AgentCache { body, q }
    }

    /// [`AgentNet::q`] on a [`Batch`].
    pub fn q_batch(&self, x: &Batch) -> Array2<F> {
        self.head.forward(&self.body.forward_batch(x))
    }

    /// Add the gradients for `gq = dL/dQ` and, if given, `gh = dL/dh` from a network that
    /// reads the hidden states.
    pub fn backward(&mut self, c: &AgentCache, gq: &Array2<F>, gh: Option<&Array2<F>>) {
        let mut g = self.head.backward(&c.body.out, gq);
        if let Some(gh) = gh {
            g += gh;
        }
        self.body.backward_params(&c.body, &g);
    }
}

impl Parameters for AgentNet {
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        self.body.visit(f);
        self.head.visit(f);
    }
    fn values(&self, f: &mut dyn FnMut(&[F])) {
        self.body.values(f);
        self.head.values(f);
    }
}

/// The target update of the value baselines after their `steps`-th train step: a hard copy
/// every `target_update_interval` steps, or, with `target_tau` above 0, a soft update after
/// every step (EPyMARL's `target_update_interval_or_tau`).
pub(crate) fn update_target(
    cfg: &maal_shared::marl::MarlConfig,
    steps: u64,
    target: &mut dyn Parameters,
    online: &dyn Parameters,
) {
    if cfg.target_tau > 0.0 {
        crate::nn::soft_update(target, online, cfg.target_tau as F);
    } else if steps.is_multiple_of(cfg.target_update_interval) {
        crate::nn::hard_update(target, online);
    }
}

/// Several networks as one parameter list (one optimiser and one global clip over all, as
/// PyMARL's `self.params = mac.parameters() + mixer.parameters()`). The order is fixed.
pub struct Joint<'a>(pub Vec<&'a mut dyn Parameters>);

impl Parameters for Joint<'_> {
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        for p in self.0.iter_mut() {
            p.visit(f);
        }
    }
    fn values(&self, f: &mut dyn FnMut(&[F])) {
        for p in &self.0 {
            p.values(f);
        }
    }
}

/// PyMARL's optimiser choice: Adam (EPyMARL) or RMSprop (alpha 0.99, eps 1e-5, PyMARL).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Optimiser {
    Adam(crate::nn::Adam),
    RmsProp(crate::nn::RmsProp),
}

impl Optimiser {
    pub fn new(name: &str, lr: f64) -> Self {
        match name {
            "rmsprop" => Optimiser::RmsProp(crate::nn::RmsProp::new(lr as F).with(0.99, 1e-5)),
            _ => Optimiser::Adam(crate::nn::Adam::new(lr as F)),
        }
    }

    pub fn step(&mut self, p: &mut dyn Parameters) {
        match self {
            Optimiser::Adam(a) => a.step(p),
            Optimiser::RmsProp(r) => r.step(p),
        }
    }
}

/// The index of the largest value (the first on ties).
pub fn argmax(v: &[F]) -> usize {
    let mut best = 0;
    for (k, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = k;
        }
    }
    best
}

/// PyMARL's `EpsilonGreedyActionSelector`: a uniform random action with probability
/// `epsilon`, else the greedy one.
pub fn epsilon_greedy(q: &[F], epsilon: f64, rng: &mut Rng) -> usize {
    if rng.random::<f64>() < epsilon {
        rng.random_range(0..q.len())
    } else {
        argmax(q)
    }
}

/// Every row's greedy action (the first on ties).
pub fn greedy_rows(q: &Array2<F>) -> Vec<usize> {
    q.rows().into_iter().map(|r| argmax(r.as_slice().expect("standard layout"))).collect()
}

/// Every agent's epsilon-greedy action from its row of `q` (rows in agent order), written to
/// `actions` and recorded as the current step's joint action.
pub fn act_epsilon_greedy(
    q: &Array2<F>,
    epsilon: f64,
    rng: &mut Rng,
    collector: &mut episodes::Collector,
    actions: &mut [ActionData],
) {
    for (a, row) in actions.iter_mut().zip(q.rows()) {
        *a = ActionData::discrete(epsilon_greedy(row.as_slice().expect("standard layout"), epsilon, rng));
    }
    collector.record(actions);
}

/// Clip each parameter tensor's gradient to L2 norm `max_norm` separately (TensorFlow's
/// `clip_by_norm` per variable, as openai/maddpg's `minimize_and_clip`).
pub fn clip_per_tensor(net: &mut dyn Parameters, max_norm: F) {
    net.visit(&mut |_, g| {
        let norm = g.iter().map(|&x| x as f64 * x as f64).sum::<f64>().sqrt() as F;
        if norm > max_norm {
            let c = max_norm / norm;
            g.iter_mut().for_each(|x| *x *= c);
        }
    });
}

/// The agent inputs of the current step, `(n, agent_dim)`.
pub fn current_inputs(f: &episodes::Featurizer, c: &episodes::Collector) -> Array2<F> {
    let mut x = Array2::zeros((f.n_agents, f.agent_dim()));
    for i in 0..f.n_agents {
        let goal = c.current.goals[i];
        f.agent_input(c.last_obs(i), goal, i, x.row_mut(i).as_slice_mut().expect("standard layout"));
    }
    x
}

/// Refuse a trainer that diverged, naming it.
pub fn check_finite(method: &'static str, step: u64, loss: f64) -> Result<(), MarlError> {
    if loss.is_finite() {
        Ok(())
    } else {
        Err(MarlError::NonFinite { method, step, loss })
    }
}

#[cfg(test)]
pub(crate) mod testing {
    //! The one-step matrix game of the QTRAN paper (Son et al. 2019, Table 1) and helpers that
    //! drive a trainer without an environment.
    use super::*;
    use maal_shared::spec::{AgentSpec, Role, Space};
    use maal_shared::wire::{MessageHeader, FLAG_TERMINATED};

    pub const PAYOFF: [[F; 3]; 3] = [[8.0, -12.0, -12.0], [-12.0, 0.0, 0.0], [-12.0, 0.0, 0.0]];

    pub fn matrix_spec() -> EnvSpec {
        let agent = |name: &str| AgentSpec {
            name: name.into(),
            role: Role::Follower,
            observation: Space::Box { low: 0.0, high: 1.0, shape: 1 },
            action: Space::Discrete { n: 3 },
        };
        EnvSpec {
            domain: "matrix".into(),
            agents: vec![agent("agent1"), agent("agent2")],
            goal_names: vec![],
            recognition: vec![],
            observes: vec![vec![1], vec![0]],
            n_cells: 0,
            max_steps: 1,
            goal_values: None,
        }
    }

    /// Agent `i`'s observation at step `t` of a one-feature game: the reward for `t - 1`, and
    /// terminated when `done`.
    pub fn obs(episode: u64, t: u32, i: usize, reward: f64, done: bool) -> Observation {
        let mut o = Observation::empty(i, 2);
        o.header = MessageHeader { episode, step: t, agent: i as u32 };
        o.n_features = 1;
        o.features[0] = 1.0;
        o.reward = reward;
        o.flags = if done { FLAG_TERMINATED } else { 0 };
        o
    }

    /// Play `episodes` one-step games; the state is the constant `[1]`.
    pub fn play(trainer: &mut dyn JointTrainer, episodes: u64) {
        let state = [1.0f32];
        let mut actions = [ActionData::NONE; 2];
        for e in 0..episodes {
            let first = [obs(e, 0, 0, 0.0, false), obs(e, 0, 1, 0.0, false)];
            trainer.step(&first, &state, &mut actions).unwrap();
            let r = PAYOFF[actions[0].discrete as usize][actions[1].discrete as usize] as f64;
            let last = [obs(e, 1, 0, r, true), obs(e, 1, 1, r, true)];
            trainer.step(&last, &state, &mut actions).unwrap();
        }
    }

    /// Episodes of a two-step game: a joint action at t = 0 (observation 0) pays nothing and
    /// leads to t = 1 (observation 1), where the joint action pays `payoff[a][b]` and ends the
    /// episode. The state is the observation.
    pub fn play_two_steps(trainer: &mut dyn JointTrainer, episodes: u64, payoff: [[F; 3]; 3]) {
        let mut actions = [ActionData::NONE; 2];
        for e in 0..episodes {
            let mut o0 = [obs(e, 0, 0, 0.0, false), obs(e, 0, 1, 0.0, false)];
            o0.iter_mut().for_each(|o| o.features[0] = 0.0);
            trainer.step(&o0, &[0.0], &mut actions).unwrap();
            let o1 = [obs(e, 1, 0, 0.0, false), obs(e, 1, 1, 0.0, false)];
            trainer.step(&o1, &[1.0], &mut actions).unwrap();
            let r = payoff[actions[0].discrete as usize][actions[1].discrete as usize] as f64;
            let mut o2 = [obs(e, 2, 0, r, true), obs(e, 2, 1, r, true)];
            o2.iter_mut().for_each(|o| o.features[0] = 2.0);
            trainer.step(&o2, &[2.0], &mut actions).unwrap();
        }
    }

    /// Both agents' inputs for the matrix game's observation `[1]`.
    pub fn matrix_inputs(f: &episodes::Featurizer) -> Array2<F> {
        let mut x = Array2::zeros((2, f.agent_dim()));
        for i in 0..2 {
            f.agent_input(&[1.0], maal_shared::wire::NO_GOAL, i, x.row_mut(i).as_slice_mut().unwrap());
        }
        x
    }

    /// One episode of `len` steps with a constant observation and no reward, truncated at the
    /// end; `probe` is read after each action step.
    pub fn play_steps<T: JointTrainer>(
        t: &mut T,
        episode: u64,
        len: u32,
        probe: impl Fn(&T) -> usize,
        seen: &mut Vec<usize>,
    ) {
        let state = [1.0f32];
        let mut actions = [ActionData::NONE; 2];
        for step in 0..=len {
            let mut o = [obs(episode, step, 0, 0.0, false), obs(episode, step, 1, 0.0, false)];
            if step == len {
                for x in &mut o {
                    x.flags = maal_shared::wire::FLAG_TRUNCATED;
                }
            }
            t.step(&o, &state, &mut actions).unwrap();
            if step < len {
                seen.push(probe(t));
            }
        }
    }

    /// The config of a matrix-game run: uniform exploration throughout (the QTRAN paper's
    /// "full exploration"), updates on every episode.
    pub fn matrix_config(algorithm: Algorithm, seed: u64) -> TrainConfig {
        let mut c = TrainConfig { algorithm, seed, beta: 0.0, method: None, ..Default::default() };
        c.marl.epsilon_start = 1.0;
        c.marl.epsilon_finish = 1.0;
        c.marl.batch_episodes = 32;
        c.marl.buffer_episodes = 500;
        c.marl.target_update_interval = 20;
        c.marl.lr = 2e-3;
        c
    }
}
