//! # maal-agents
//!
//! The agent side of MAAL: tabular learners ([`q_learning`], [`sarsa`] over a [`tabular`]
//! Q-table), plan recognition ([`recognizer`]), the decentralized `P^i` estimators
//! ([`estimators`]), the maze's MAAL agent ([`agent`], tabular or DQN), Simple Navigation's
//! agents ([`navigation`]: scripted, DQN, DDPG or TD3, with the Boltzmann recognizer or the
//! LSTM one of [`lstm_recognizer`]), the learners [`dqn`], [`ddpg`] and [`td3`] (proven alone on Gymnasium's CartPole and
//! Pendulum by [`control`]), and the
//! [`actor::Agent`] seam every runtime drives. The state machines know no transport (the iceoryx2 event loop is [`process`]); an
//! agent sees only the messages of `maal_shared::wire` and the `EnvSpec` the env-server
//! announces. Neural networks (layers, losses, optimisers) are [`nn`].

pub mod actor;
pub mod agent;
pub mod control;
pub mod ddpg;
pub mod dqn;
pub mod estimators;
pub mod lstm_recognizer;
pub mod marl;
pub mod navigation;
pub mod nn;
pub mod policy_cache;
pub mod process;
pub mod q_learning;
pub mod recognizer;
pub mod sarsa;
pub mod tabular;
pub mod td3;
