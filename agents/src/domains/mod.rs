//! Each domain as a `crate::maal::domain::Domain` of the one generic MAAL agent, built on
//! [`crate::maal`], [`crate::learners`] and [`crate::recognition`]: the [`maze`] (tabular or
//! DQN; the paper's Lead-Follow Maze), Simple [`navigation`] (scripted, DQN, DDPG or TD3; the
//! paper's second domain), and Gymnasium's CartPole and Pendulum ([`control`]: one learner, no
//! goals), which prove the learners alone.

pub mod control;
pub mod maze;
pub mod navigation;
