//! Tabular SARSA (on-policy): `Q(s,a) += alpha * (r + gamma * Q(s',a') - Q(s,a))` with `a'` the
//! action the policy takes in `s'`. Termination does not bootstrap; on truncation the caller
//! samples `a'` from the policy, as the episode would have continued.

use maal_shared::config::LearnerConfig;

use crate::learners::tabular::QTable;

/// Hyperparameters of SARSA.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sarsa {
    /// Step size alpha.
    pub alpha: f64,
    /// Discount gamma.
    pub gamma: f64,
}

impl From<&LearnerConfig> for Sarsa {
    fn from(c: &LearnerConfig) -> Self {
        Sarsa { alpha: c.alpha, gamma: c.gamma }
    }
}

impl Sarsa {
    /// One update for `(s, a, r, s', a')`; `next = None` when `s'` is terminal.
    pub fn update(&self, q: &mut QTable, s: usize, a: usize, r: f64, next: Option<(usize, usize)>) {
        let target = r + next.map_or(0.0, |(s2, a2)| self.gamma * q.get(s2, a2));
        let old = q.get(s, a);
        q.set(s, a, old + self.alpha * (target - old));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn update_uses_the_next_action_not_the_max() {
        let mut q = QTable::zeros(2, 2);
        q.set(1, 0, 1.0);
        q.set(1, 1, 3.0);
        let l = Sarsa { alpha: 0.5, gamma: 0.9 };
        l.update(&mut q, 0, 0, 0.0, Some((1, 0))); // 0.5 * 0.9 * 1
        assert!((q.get(0, 0) - 0.45).abs() < 1e-12);
        l.update(&mut q, 0, 0, 1.0, None);
        assert!((q.get(0, 0) - 0.725).abs() < 1e-12);
    }
}
