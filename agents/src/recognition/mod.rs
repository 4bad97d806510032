//! Plan recognition `I^i` (Eq. update_belief): the models by which an agent turns the
//! others' actions into a belief over their goals. [`counts`] learns `pi_hat(a | context, g)`
//! from revealed episodes (the maze); [`boltzmann`] is the goal-directed model of a particle
//! agent (Simple Navigation); [`lstm`] reads a trajectory with a recurrent network trained on
//! revealed goals (Simple Navigation's `recognizer = "lstm"`). The Bayesian update itself is
//! `maal_shared::belief`.

pub mod boltzmann;
pub mod counts;
pub mod lstm;
