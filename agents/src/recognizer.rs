//! Plan recognition `I^i`: a Bayesian recognizer whose model `pi_hat^j(a | context, g)` is learned
//! from another agent's past trajectories (Eq. update_belief).
//!
//! The context is whatever discrete situation the observed agent acts in (for the maze: the
//! leader's cell). During an episode the recognizer records `(context, action)` pairs; when the
//! episode ends and the goal is revealed, it adds them to Dirichlet counts, so
//! `pi_hat(a | c, g) = (n(c, g, a) + prior) / (n(c, g) + prior * |A|)`.
//! Domain-agnostic: nothing here knows about mazes.

use serde::{Deserialize, Serialize};

use maal_shared::belief::Belief;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recognizer {
    n_goals: usize,
    n_actions: usize,
    prior: f64,
    counts: Vec<f64>,
    totals: Vec<f64>,
    #[serde(skip)]
    trajectory: Vec<(u32, u32)>,
}

impl Recognizer {
    pub fn new(n_contexts: usize, n_goals: usize, n_actions: usize, prior: f64) -> Self {
        Recognizer {
            n_goals,
            n_actions,
            prior,
            counts: vec![0.0; n_contexts * n_goals * n_actions],
            totals: vec![0.0; n_contexts * n_goals],
            trajectory: Vec::with_capacity(64),
        }
    }

    /// `pi_hat(a | context, goal)`.
    #[inline]
    pub fn likelihood(&self, context: u32, goal: usize, action: usize) -> f64 {
        let cg = context as usize * self.n_goals + goal;
        (self.counts[cg * self.n_actions + action] + self.prior)
            / (self.totals[cg] + self.prior * self.n_actions as f64)
    }

    /// Update `belief` with the observed `(context, action)` and remember it for the reveal.
    pub fn observe(&mut self, belief: &mut Belief, context: u32, action: usize) {
        belief.update(|g| self.likelihood(context, g, action));
        self.trajectory.push((context, action as u32));
    }

    /// The episode is over and its goal known: learn from the recorded trajectory.
    pub fn reveal(&mut self, goal: usize) {
        for &(c, a) in &self.trajectory {
            let cg = c as usize * self.n_goals + goal;
            self.counts[cg * self.n_actions + a as usize] += 1.0;
            self.totals[cg] += 1.0;
        }
        self.trajectory.clear();
    }

    /// Forget the current episode's trajectory without learning (goal never revealed).
    pub fn discard_episode(&mut self) {
        self.trajectory.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learns_goal_conditioned_actions() {
        let mut r = Recognizer::new(1, 2, 2, 1.0);
        assert_eq!(r.likelihood(0, 0, 0), 0.5);
        let mut b = Belief::uniform(2);
        for _ in 0..3 {
            r.observe(&mut b, 0, 1);
        }
        r.reveal(1); // goal 1 takes action 1 three times
                     // pi_hat(1 | 0, goal 1) = (3 + 1) / (3 + 2), pi_hat(1 | 0, goal 0) = 1 / 2
        assert!((r.likelihood(0, 1, 1) - 0.8).abs() < 1e-12);
        let mut b = Belief::uniform(2);
        r.observe(&mut b, 0, 1);
        // posterior of goal 1: 0.8 / (0.8 + 0.5)
        assert!((b.prob(1) - 0.8 / 1.3).abs() < 1e-12);
    }
}
