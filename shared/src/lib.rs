//! # maal-shared
//!
//! The mathematics of Multiagent Active Legibility and the types every process shares.
//!
//! - [`belief`]: plan-recognition beliefs and their Bayesian update (Eq. update_belief);
//! - [`legibility`]: the KL term, the legibility gain KLG and the shaped reward;
//! - [`observers`]: `P^i`, the weighted aggregate of the observers' beliefs (Eq. p);
//! - [`metrics`]: success, PCR, PTR, score, oracle gap, estimator error;
//! - [`wire`]: the `#[repr(C)]` messages of the lockstep protocol;
//! - [`spec`]: what every process may know about a domain;
//! - [`neural`]: the neural learners' hyperparameters, each default with its source;
//! - [`particle`]: MPE's constants and action decoding, shared by the particle world and agents;
//! - [`config`], [`rundir`], [`seeding`]: a run's configuration, its files, its generators.
//!
//! It owns no learning algorithm (see `maal-agents`) and no environment (see `maal-env-server`).

pub mod belief;
pub mod config;
pub mod heap;
pub mod legibility;
pub mod marl;
pub mod metrics;
pub mod neural;
pub mod observers;
pub mod particle;
pub mod rundir;
pub mod seeding;
pub mod spec;
pub mod tensorboard;
pub mod transport;
pub mod wire;
