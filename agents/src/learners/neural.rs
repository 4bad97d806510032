//! The neural learners an agent can drive, as one value: DQN for discrete actions, TD3 (or
//! DDPG, which is TD3 with DDPG's config) for continuous ones, with the three things an agent
//! asks of either: record the transition that ends at this step (and learn on the learner's
//! schedule), store a relabelled one (hindsight), and pick the action, exploring in training and
//! greedy in an evaluation episode (DQN's argmax, the actor's `mu(x)`; no random number drawn).

use serde::{Deserialize, Serialize};

use maal_shared::seeding::Rng;

use crate::learners::dqn::{argmax, Dqn};
use crate::learners::step::{Replay, StepAt, StepLearner};
use crate::learners::td3::Td3;
use crate::nn::F;

/// The action a neural learner took: DQN's index, or the actor's output in `[-1, 1]^d`.
#[derive(Debug, Clone, PartialEq)]
pub enum Taken {
    Discrete(usize),
    Continuous(Vec<F>),
}

/// A neural agent's learner (DDPG is [`Td3`] with DDPG's config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum NeuralLearner {
    Dqn(Box<Dqn>),
    Td3(Box<Td3>),
}

impl NeuralLearner {
    /// The networks' shapes by name (`q 40-120-84-5`), to refuse a checkpoint of another shape.
    pub fn shape(&self) -> String {
        match self {
            NeuralLearner::Dqn(d) => format!("network q {}", d.q.shape_name()),
            NeuralLearner::Td3(t) => format!(
                "networks actor {}, critics {} x {}",
                t.actor.shape_name(),
                t.critics.len(),
                t.critics[0].shape_name()
            ),
        }
    }

    /// The learner's update count and its last loss, for progress lines.
    pub fn progress(&self) -> (u64, Option<f64>) {
        match self {
            NeuralLearner::Dqn(d) => (d.updates, d.last_loss),
            NeuralLearner::Td3(t) => (t.updates, t.last_loss),
        }
    }

    /// Record the transition `(x0, taken, r, x1)` that ends at this step (`terminated`: no
    /// bootstrap), learning when the learner's schedule says so.
    pub fn record(
        &mut self,
        x0: &[F],
        taken: &Taken,
        r: f64,
        x1: &[F],
        terminated: bool,
        rng: &mut Rng,
    ) -> Result<(), String> {
        match (self, taken) {
            (NeuralLearner::Dqn(d), Taken::Discrete(a)) => {
                d.record(x0, *a, r, x1, terminated, rng).map(drop).map_err(|e| e.to_string())
            }
            (NeuralLearner::Td3(t), Taken::Continuous(a)) => {
                t.record(x0, a, r, x1, terminated, rng).map(drop).map_err(|e| e.to_string())
            }
            _ => Err("an action of the other learner's kind".into()),
        }
    }

    /// Store a transition without counting a step (hindsight relabelling).
    pub fn remember(&mut self, x0: &[F], taken: &Taken, r: f64, x1: &[F], terminated: bool) -> Result<(), String> {
        match (self, taken) {
            (NeuralLearner::Dqn(d), Taken::Discrete(a)) => {
                d.remember(x0, *a, r, x1, terminated).map_err(|e| e.to_string())
            }
            (NeuralLearner::Td3(t), Taken::Continuous(a)) => {
                t.remember(x0, a, r, x1, terminated).map_err(|e| e.to_string())
            }
            _ => Err("an action of the other learner's kind".into()),
        }
    }

    /// The action at `x`: greedy (`greedy`, an evaluation episode: no random number drawn), or
    /// exploring (DQN's epsilon at training `episode` of `episodes`; TD3's noise).
    pub fn act(&self, x: &[F], greedy: bool, episode: u64, episodes: u64, rng: &mut Rng) -> Result<Taken, String> {
        Ok(match self {
            NeuralLearner::Dqn(d) => Taken::Discrete(if greedy {
                argmax(&d.q_values(x).map_err(|e| e.to_string())?)
            } else {
                let eps = d.config.epsilon_at(episode, episodes, d.steps);
                d.act(x, eps, rng).map_err(|e| e.to_string())?
            }),
            NeuralLearner::Td3(t) => {
                Taken::Continuous(if greedy { t.policy(x) } else { t.act(x, rng) }.map_err(|e| e.to_string())?)
            }
        })
    }
}

/// Record, then act: the transition ending at `x` is stored (and learned from on the learner's
/// schedule) before the action at `x` is chosen; hindsight's relabelled transitions are stored
/// in the episode's order.
impl StepLearner for NeuralLearner {
    type Input = Vec<F>;
    type Taken = Taken;

    fn step(
        &mut self,
        prev: Option<(&Vec<F>, &Taken)>,
        r: f64,
        x: &Vec<F>,
        at: StepAt,
        rng: &mut Rng,
    ) -> Result<Option<Taken>, String> {
        if let (Some((x0, a0)), false) = (prev, at.frozen) {
            self.record(x0, a0, r, x, at.terminated, rng)?;
        }
        if at.done() {
            return Ok(None);
        }
        self.act(x, at.frozen, at.episode, at.episodes, rng).map(Some)
    }

    fn end_episode(&mut self, replay: Option<Replay<'_, Vec<F>, Taken>>) -> Result<(), String> {
        if let Some(replay) = replay {
            for t in 0..replay.steps.len() {
                let (x0, step, x1, _) = replay.transition(t);
                self.remember(x0, &step.taken, step.r, x1, step.terminated)?;
            }
        }
        Ok(())
    }

    fn progress(&self) -> Option<(u64, Option<f64>)> {
        Some(NeuralLearner::progress(self))
    }

    fn shape(&self) -> String {
        NeuralLearner::shape(self)
    }
}
