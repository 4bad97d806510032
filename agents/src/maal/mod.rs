//! MAAL's own parts, whatever the domain: the [`Agent`] seam every runtime drives
//! (one lockstep step: observe, answer and receive the observers' beliefs for centralized
//! `P^i`, act, report; docs/design.md §3), the step's MAAL state and arithmetic that
//! every domain's agent shares ([`MaalCore`]: `I^i`'s beliefs, `P^i`, the gain, the shaped
//! reward, the report), the one MAAL agent for any domain and learner ([`domain`]:
//! `DomainAgent` over a `Domain` trait and a `crate::learners::step::StepLearner`), the decentralized `P^i` estimator
//! [`estimators`] (Eq. p, `action-inference`), and the [`error`]s of an agent. The belief
//! update (Eq. update_belief), the legibility gain (Eq. delta_Dkl), the shaped reward
//! (Eq. reward_shaping) and the observers' weights (Eq. p) are `maal_shared`'s `belief`,
//! `legibility` and `observers`, shared with the env-server.

pub mod agent;
pub mod core;
pub mod domain;
pub mod error;
pub mod estimators;

pub use self::core::MaalCore;
pub use agent::Agent;
pub use error::{AgentError, BuildError};
