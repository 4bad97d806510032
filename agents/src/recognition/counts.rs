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
    /// Forgetting per revealed episode (see [`Recognizer::with_decay`]).
    decay: f64,
    /// The weight of the next revealed episode's counts: it grows by `1 / (1 - decay)` per
    /// episode, which decays every earlier count by `1 - decay` relative to it without
    /// touching them; `counts / weight` are the decayed counts.
    weight: f64,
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
            decay: 0.0,
            weight: 1.0,
            counts: vec![0.0; n_contexts * n_goals * n_actions],
            totals: vec![0.0; n_contexts * n_goals],
            trajectory: Vec::with_capacity(64),
        }
    }

    /// Forget: each revealed episode multiplies the counts before it by `1 - decay`.
    pub fn with_decay(mut self, decay: f64) -> Self {
        self.decay = decay;
        self
    }

    /// `pi_hat(a | context, goal) = (n + prior) / (N + prior |A|)` over the decayed counts.
    #[inline]
    pub fn likelihood(&self, context: u32, goal: usize, action: usize) -> f64 {
        let cg = context as usize * self.n_goals + goal;
        let p = self.prior * self.weight;
        (self.counts[cg * self.n_actions + action] + p) / (self.totals[cg] + p * self.n_actions as f64)
    }

    /// Update `belief` with the observed `(context, action)` and remember it for the reveal.
    pub fn observe(&mut self, belief: &mut Belief, context: u32, action: usize) {
        belief.update(|g| self.likelihood(context, g, action));
        self.trajectory.push((context, action as u32));
    }

    /// The episode is over and its goal known: learn from the recorded trajectory.
    pub fn reveal(&mut self, goal: usize) {
        if self.decay > 0.0 {
            self.weight /= 1.0 - self.decay;
            if self.weight > 1e100 {
                // rescale before the weights overflow: the same decayed counts
                let w = self.weight;
                self.counts.iter_mut().chain(self.totals.iter_mut()).for_each(|c| *c /= w);
                self.weight = 1.0;
            }
        }
        let w = self.weight;
        for &(c, a) in &self.trajectory {
            let cg = c as usize * self.n_goals + goal;
            self.counts[cg * self.n_actions + a as usize] += w;
            self.totals[cg] += w;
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

    /// With decay d, after episodes taking action 0 then one taking action 1, the counts are
    /// n0 = (1 - d), n1 = 1 (the older episode weighs 1 - d); the rescale changes nothing.
    #[test]
    fn decay_weighs_recent_episodes_more() {
        let d = 0.5;
        let mut r = Recognizer::new(1, 1, 2, 0.1).with_decay(d);
        let mut b = Belief::uniform(1);
        r.observe(&mut b, 0, 0);
        r.reveal(0);
        r.observe(&mut b, 0, 1);
        r.reveal(0);
        let expect = (1.0 + 0.1) / ((1.0 - d) + 1.0 + 0.2);
        assert!((r.likelihood(0, 0, 1) - expect).abs() < 1e-12, "{}", r.likelihood(0, 0, 1));
        // 400 more episodes of action 1 cross the rescale threshold (2^400 > 1e100)
        for _ in 0..400 {
            r.observe(&mut b, 0, 1);
            r.reveal(0);
        }
        // n1 = sum_k (1 - d)^k -> 2, n0 -> 0: pi_hat(1) = (2 + 0.1) / (2 + 0.2)
        assert!((r.likelihood(0, 0, 1) - 2.1 / 2.2).abs() < 1e-9, "{}", r.likelihood(0, 0, 1));
        assert!(r.weight < 1e100);
        // without decay every episode counts alike
        let mut r = Recognizer::new(1, 1, 2, 0.1);
        r.observe(&mut b, 0, 0);
        r.reveal(0);
        r.observe(&mut b, 0, 1);
        r.reveal(0);
        assert!((r.likelihood(0, 0, 1) - 1.1 / 2.2).abs() < 1e-12);
    }
}
