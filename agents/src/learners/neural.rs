//! The neural learners an agent can drive, as one value: DQN for discrete actions, TD3 (or
//! DDPG, which is TD3 with DDPG's config) for continuous ones.

use serde::{Deserialize, Serialize};

use crate::learners::dqn::Dqn;
use crate::learners::td3::Td3;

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
}
