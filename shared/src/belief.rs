//! Plan recognition beliefs `b^j_t` over a goal set (the paper's Eq. update_belief).
//!
//! A [`Belief`] is a probability vector over at most [`MAX_GOALS`] goals, stored inline so that
//! it is `Copy`, allocation-free in the step loop, and can be embedded in wire messages.
//!
//! Departure from the paper: every likelihood is floored at [`LIKELIHOOD_FLOOR`] before the
//! product, so one action that the model `pi_hat` deems impossible never zeroes a goal forever
//! (the observer could not recover from a model error otherwise).

use serde::{Deserialize, Serialize};

use crate::wire::MAX_GOALS;

/// Smallest likelihood `pi_hat(a | s, g)` used in the Bayesian update.
pub const LIKELIHOOD_FLOOR: f64 = 1e-6;

/// Default threshold below which the largest belief entry counts as `undecided`.
pub const DEFAULT_UNDECIDED_THRESHOLD: f64 = 0.5;

/// Errors raised when a vector is not a usable belief.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BeliefError {
    #[error("a belief needs between 1 and {MAX_GOALS} goals, got {0}")]
    BadGoalCount(usize),
    #[error("belief entry {index} is {value}, not a finite non-negative number")]
    BadEntry { index: usize, value: f64 },
    #[error("belief sums to {0}, not 1")]
    NotNormalised(f64),
}

/// What an observer predicts from a belief: a goal, or `undecided` when no goal is likely enough.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Prediction {
    Goal(usize),
    Undecided,
}

impl Prediction {
    /// `undecided` is never correct.
    pub fn is_correct(self, goal: usize) -> bool {
        self == Prediction::Goal(goal)
    }
}

/// A probability distribution `b(g)` over `n` goals.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Belief {
    n: usize,
    p: [f64; MAX_GOALS],
}

impl Belief {
    /// The uniform belief every observer starts an episode with (t = 0).
    pub fn uniform(n: usize) -> Self {
        assert!((1..=MAX_GOALS).contains(&n), "goal count {n} out of range");
        let mut p = [0.0; MAX_GOALS];
        p[..n].fill(1.0 / n as f64);
        Belief { n, p }
    }

    /// Check that `probs` form a distribution (within 1e-6) without building a belief.
    pub fn validate(probs: &[f64]) -> Result<(), BeliefError> {
        if probs.is_empty() || probs.len() > MAX_GOALS {
            return Err(BeliefError::BadGoalCount(probs.len()));
        }
        let mut sum = 0.0;
        for (index, &value) in probs.iter().enumerate() {
            if !value.is_finite() || value < 0.0 {
                return Err(BeliefError::BadEntry { index, value });
            }
            sum += value;
        }
        if (sum - 1.0).abs() > 1e-6 {
            return Err(BeliefError::NotNormalised(sum));
        }
        Ok(())
    }

    /// Build a belief from probabilities, checking that they form a distribution (within 1e-6).
    pub fn from_probs(probs: &[f64]) -> Result<Self, BeliefError> {
        Self::validate(probs)?;
        Ok(Self::from_probs_unchecked(probs))
    }

    /// A belief of `probs` as they are, for probabilities already validated (on receipt).
    #[inline]
    pub fn from_probs_unchecked(probs: &[f64]) -> Self {
        let mut p = [0.0; MAX_GOALS];
        p[..probs.len()].copy_from_slice(probs);
        Belief { n: probs.len(), p }
    }

    /// A point mass on `goal` (the one-hot `g^i` of the KL term).
    pub fn one_hot(n: usize, goal: usize) -> Self {
        let mut b = Belief { n, p: [0.0; MAX_GOALS] };
        b.p[goal] = 1.0;
        b
    }

    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    pub fn probs(&self) -> &[f64] {
        &self.p[..self.n]
    }

    pub fn prob(&self, goal: usize) -> f64 {
        self.p[goal]
    }

    /// Eq. update_belief: `b_t(g) ∝ max(pi_hat(a | s, g), floor) * b_{t-1}(g)`, normalised.
    /// `likelihood(g)` is the model's probability of the observed action under goal `g`.
    pub fn update(&mut self, mut likelihood: impl FnMut(usize) -> f64) {
        let mut sum = 0.0;
        for g in 0..self.n {
            let l = likelihood(g);
            let l = if l.is_finite() { l.max(LIKELIHOOD_FLOOR) } else { LIKELIHOOD_FLOOR };
            self.p[g] *= l;
            sum += self.p[g];
        }
        if sum > 0.0 && sum.is_finite() {
            for v in &mut self.p[..self.n] {
                *v /= sum;
            }
        } else {
            *self = Belief::uniform(self.n);
        }
    }

    /// Index of the largest entry (lowest index on ties).
    pub fn argmax(&self) -> usize {
        let mut best = 0;
        for g in 1..self.n {
            if self.p[g] > self.p[best] {
                best = g;
            }
        }
        best
    }

    /// [`Belief::predict`] on a raw probability slice.
    pub fn predict_slice(p: &[f64], threshold: f64) -> Prediction {
        // the first largest entry, and whether another shares it, in one pass
        let (mut g, mut tied) = (0, false);
        for k in 1..p.len() {
            if p[k] > p[g] {
                (g, tied) = (k, false);
            } else if p[k] == p[g] {
                tied = true;
            }
        }
        if p[g] < threshold || tied {
            Prediction::Undecided
        } else {
            Prediction::Goal(g)
        }
    }

    /// The observer's prediction: the argmax, or `undecided` when its mass is below `threshold`
    /// or when two goals share the largest mass (so a uniform belief over two goals, 0.5 each,
    /// is `undecided` too).
    pub fn predict(&self, threshold: f64) -> Prediction {
        Self::predict_slice(self.probs(), threshold)
    }
}

/// `KL(p || q)` with `q` floored at [`LIKELIHOOD_FLOOR`]; terms with `p = 0` contribute nothing.
/// Used for the estimator-error metric (actual belief `p` against the estimate `q`).
pub fn kl_divergence(p: &Belief, q: &Belief) -> f64 {
    p.probs()
        .iter()
        .zip(q.probs())
        .filter(|(&pi, &qi)| pi > 0.0 && pi != qi)
        .map(|(&pi, &qi)| pi * (pi / qi.max(LIKELIHOOD_FLOOR)).ln())
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_start_and_undecided() {
        let b = Belief::uniform(4);
        assert_eq!(b.probs(), &[0.25; 4]);
        assert_eq!(b.predict(0.5), Prediction::Undecided);
        assert_eq!(Belief::uniform(2).predict(0.5), Prediction::Undecided);
        assert_eq!(Belief::from_probs(&[0.5, 0.25, 0.25]).unwrap().predict(0.5), Prediction::Goal(0));
        assert!(!Prediction::Undecided.is_correct(0));
    }

    #[test]
    fn bayesian_update_matches_hand_computation() {
        // prior (0.5, 0.25, 0.25), likelihoods (0.2, 0.6, 0.2):
        // unnormalised (0.1, 0.15, 0.05), sum 0.3 -> (1/3, 1/2, 1/6).
        let mut b = Belief::from_probs(&[0.5, 0.25, 0.25]).unwrap();
        let lik = [0.2, 0.6, 0.2];
        b.update(|g| lik[g]);
        let want = [1.0 / 3.0, 0.5, 1.0 / 6.0];
        for (got, want) in b.probs().iter().zip(want) {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
        assert_eq!(b.argmax(), 1);
        assert_eq!(b.predict(0.5), Prediction::Goal(1));
        assert_eq!(b.predict(0.51), Prediction::Undecided);
    }

    #[test]
    fn floor_keeps_a_goal_alive() {
        let mut b = Belief::uniform(2);
        b.update(|g| if g == 0 { 0.0 } else { 1.0 });
        // (1e-6 * 0.5) / (1e-6 * 0.5 + 0.5)
        let want = LIKELIHOOD_FLOOR / (LIKELIHOOD_FLOOR + 1.0);
        assert!((b.prob(0) - want).abs() < 1e-15);
        assert!(b.prob(0) > 0.0);
        b.update(|g| if g == 0 { 1.0 } else { 0.0 });
        assert!((b.prob(0) - 0.5).abs() < 1e-9, "recovers: {}", b.prob(0));
    }

    #[test]
    fn rejects_bad_vectors() {
        assert!(matches!(Belief::from_probs(&[0.5, 0.6]), Err(BeliefError::NotNormalised(_))));
        assert!(matches!(Belief::from_probs(&[f64::NAN, 1.0]), Err(BeliefError::BadEntry { index: 0, .. })));
        assert!(matches!(Belief::from_probs(&[]), Err(BeliefError::BadGoalCount(0))));
    }

    #[test]
    fn kl_against_hand_value() {
        let p = Belief::from_probs(&[0.5, 0.5]).unwrap();
        let q = Belief::from_probs(&[0.25, 0.75]).unwrap();
        let want = 0.5 * (2.0f64).ln() + 0.5 * (0.5f64 / 0.75).ln();
        assert!((kl_divergence(&p, &q) - want).abs() < 1e-12);
        assert_eq!(kl_divergence(&p, &p), 0.0);
    }
}
