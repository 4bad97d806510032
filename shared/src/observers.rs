//! `P^i`: how the other agents see agent `i` (the paper's Eq. p).
//!
//! `b_hat^i = sum_j w_ij * b^{i|j}` with weights that form a distribution. The paper writes
//! `(1/(N-1)) * sum_j w_ij * b^{i|j}` with `w_ij = 1`; for user-set weights we normalise them so
//! that `b_hat^i` stays a distribution whatever the user typed.

use crate::belief::Belief;
use crate::wire::MAX_GOALS;

/// Errors in observer weights.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WeightError {
    #[error("expected {expected} observer weights, got {got}")]
    WrongCount { expected: usize, got: usize },
    #[error("observer weight {index} is {value}: weights must be finite and non-negative")]
    BadWeight { index: usize, value: f64 },
    #[error("observer weights sum to zero")]
    ZeroSum,
}

/// Normalised weights `w_ij / sum_j w_ij` over the observers of one agent.
#[derive(Debug, Clone, PartialEq)]
pub struct ObserverWeights(Vec<f64>);

impl ObserverWeights {
    /// Equal weights (`w_ij = 1`, the paper's default).
    pub fn uniform(observers: usize) -> Self {
        ObserverWeights(vec![1.0 / observers as f64; observers])
    }

    /// User-set weights, checked and normalised.
    pub fn new(raw: &[f64], observers: usize) -> Result<Self, WeightError> {
        if raw.len() != observers {
            return Err(WeightError::WrongCount { expected: observers, got: raw.len() });
        }
        for (index, &value) in raw.iter().enumerate() {
            if !value.is_finite() || value < 0.0 {
                return Err(WeightError::BadWeight { index, value });
            }
        }
        let sum: f64 = raw.iter().sum();
        if sum <= 0.0 {
            return Err(WeightError::ZeroSum);
        }
        Ok(ObserverWeights(raw.iter().map(|w| w / sum).collect()))
    }

    pub fn as_slice(&self) -> &[f64] {
        &self.0
    }

    /// Eq. p: the weighted mixture of the observers' beliefs about agent `i`.
    /// The config's weights when they are given and fit `observers`, equal weights otherwise.
    pub fn configured_or_uniform(raw: &[f64], observers: usize) -> Self {
        if raw.is_empty() {
            return Self::uniform(observers);
        }
        Self::new(raw, observers).unwrap_or_else(|_| Self::uniform(observers))
    }

    pub fn aggregate(&self, beliefs: &[Belief]) -> Belief {
        assert_eq!(beliefs.len(), self.0.len(), "one belief per observer");
        if beliefs.len() == 1 {
            return beliefs[0];
        }
        let n = beliefs[0].len();
        let mut p = [0.0; MAX_GOALS];
        for (b, w) in beliefs.iter().zip(&self.0) {
            for (acc, v) in p[..n].iter_mut().zip(b.probs()) {
                *acc += w * v;
            }
        }
        let sum: f64 = p[..n].iter().sum();
        for v in &mut p[..n] {
            *v /= sum;
        }
        Belief::from_probs(&p[..n]).expect("a mixture of distributions is a distribution")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_of_two_observers() {
        let a = Belief::from_probs(&[1.0, 0.0]).unwrap();
        let b = Belief::from_probs(&[0.5, 0.5]).unwrap();
        let m = ObserverWeights::uniform(2).aggregate(&[a, b]);
        assert!((m.prob(0) - 0.75).abs() < 1e-12);
    }

    #[test]
    fn user_weights_are_normalised() {
        let w = ObserverWeights::new(&[3.0, 1.0], 2).unwrap();
        assert_eq!(w.as_slice(), &[0.75, 0.25]);
        let a = Belief::from_probs(&[1.0, 0.0]).unwrap();
        let b = Belief::from_probs(&[0.0, 1.0]).unwrap();
        let m = w.aggregate(&[a, b]);
        assert!((m.prob(0) - 0.75).abs() < 1e-12);
        assert!((m.probs().iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_weights() {
        assert_eq!(ObserverWeights::new(&[0.0, 0.0], 2), Err(WeightError::ZeroSum));
        assert!(matches!(ObserverWeights::new(&[1.0], 2), Err(WeightError::WrongCount { .. })));
        assert!(matches!(ObserverWeights::new(&[1.0, -1.0], 2), Err(WeightError::BadWeight { index: 1, .. })));
    }
}
