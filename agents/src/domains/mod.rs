//! The agents of each domain, built on [`crate::maal`], [`crate::learners`] and
//! [`crate::recognition`]: the [`maze`]'s MAAL agent (tabular or DQN; paper §5.1), Simple
//! [`navigation`]'s (scripted, DQN, DDPG or TD3; paper §5.2), and Gymnasium's CartPole and
//! Pendulum ([`control`]: one learner, no goals), which prove the learners alone.

pub mod control;
pub mod maze;
pub mod navigation;
