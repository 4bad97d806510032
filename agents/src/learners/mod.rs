//! The single-agent learners that MAAL trains on the shaped reward (the paper: "any
//! single-agent learner"), one file each, each its hyperparameters and its update and nothing
//! else: tabular Q-learning ([`q_learning`]) and SARSA ([`sarsa`]) over a [`tabular`] Q-table
//! (with [`policy_cache`], the observer-model's softmax of it kept up to date; [`tabular_learner`]
//! drives either for the generic agent), and the neural [`dqn`], [`ddpg`] and [`td3`]
//! ([`neural`] holds whichever one the generic agent drives). [`step`] is what the generic
//! agent asks of any of them, one lockstep step at a time. They know no
//! goals, beliefs or domains; the learners are proven alone on Gymnasium's CartPole and Pendulum
//! (`crate::domains::control`).

pub mod ddpg;
pub mod dqn;
pub mod neural;
pub mod policy_cache;
pub mod q_learning;
pub mod sarsa;
pub mod step;
pub mod tabular;
pub mod tabular_learner;
pub mod td3;
