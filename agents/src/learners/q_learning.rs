//! Tabular Q-learning (Watkins): `Q(s,a) += alpha * (r + gamma * max_a' Q(s',a') - Q(s,a))`.
//! Termination does not bootstrap (`next = None`); truncation does (the caller passes `s'`).

use maal_shared::config::LearnerConfig;

use crate::learners::tabular::QTable;

/// Hyperparameters of Q-learning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QLearning {
    /// Step size alpha.
    pub alpha: f64,
    /// Discount gamma.
    pub gamma: f64,
}

impl From<&LearnerConfig> for QLearning {
    fn from(c: &LearnerConfig) -> Self {
        QLearning { alpha: c.alpha, gamma: c.gamma }
    }
}

impl QLearning {
    /// One update for the transition `(s, a, r, s')`; `next = None` when `s'` is terminal.
    pub fn update(&self, q: &mut QTable, s: usize, a: usize, r: f64, next: Option<usize>) {
        let target = r + next.map_or(0.0, |s2| self.gamma * q.max(s2));
        let old = q.get(s, a);
        q.set(s, a, old + self.alpha * (target - old));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn update_by_hand() {
        let mut q = QTable::zeros(2, 2);
        q.set(1, 0, 1.0);
        q.set(1, 1, 3.0);
        let l = QLearning { alpha: 0.5, gamma: 0.9 };
        l.update(&mut q, 0, 1, 1.0, Some(1)); // 0 + 0.5 * (1 + 2.7 - 0)
        assert!((q.get(0, 1) - 1.85).abs() < 1e-12);
        l.update(&mut q, 0, 1, 1.0, None); // 1.85 + 0.5 * (1 - 1.85)
        assert!((q.get(0, 1) - 1.425).abs() < 1e-12);
    }
}
