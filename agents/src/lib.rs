//! # maal-agents
//!
//! The agent side of MAAL: tabular learners ([`q_learning`], [`sarsa`] over a [`tabular`]
//! Q-table), plan recognition ([`recognizer`]), the decentralized `P^i` estimators
//! ([`estimators`]), and the agent state machine that combines them with the legibility reward
//! ([`agent`]); Simple Navigation's scripted agents with their Boltzmann recognizer
//! ([`navigation`]); the [`actor::Agent`] seam every runtime drives. It knows no transport and no particular domain: an agent sees only the
//! messages of `maal_shared::wire` and the declared `EnvSpec`.

pub mod actor;
pub mod agent;
pub mod estimators;
pub mod navigation;
pub mod process;
pub mod q_learning;
pub mod recognizer;
pub mod sarsa;
pub mod tabular;
