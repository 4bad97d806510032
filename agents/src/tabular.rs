//! The Q-table shared by the tabular learners and epsilon-greedy action selection.

use ndarray::Array2;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

use maal_shared::seeding::Rng;

/// `Q(s, a)` for `states x actions`, initialised to 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QTable {
    q: Array2<f64>,
}

impl QTable {
    pub fn zeros(states: usize, actions: usize) -> Self {
        QTable { q: Array2::zeros((states, actions)) }
    }

    /// Every entry `q0` (optimistic initialisation when `q0` exceeds the returns to expect).
    pub fn filled(states: usize, actions: usize, q0: f64) -> Self {
        QTable { q: Array2::from_elem((states, actions), q0) }
    }

    pub fn states(&self) -> usize {
        self.q.nrows()
    }

    pub fn actions(&self) -> usize {
        self.q.ncols()
    }

    #[inline]
    pub fn row(&self, s: usize) -> &[f64] {
        self.q.row(s).to_slice().expect("rows of a standard-layout array are contiguous")
    }

    #[inline]
    pub fn get(&self, s: usize, a: usize) -> f64 {
        self.q[[s, a]]
    }

    #[inline]
    pub fn set(&mut self, s: usize, a: usize, v: f64) {
        self.q[[s, a]] = v;
    }

    #[inline]
    pub fn max(&self, s: usize) -> f64 {
        self.row(s).iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }

    /// A greedy action, ties broken uniformly at random (no bias toward low action indices).
    pub fn greedy(&self, s: usize, rng: &mut Rng) -> usize {
        let row = self.row(s);
        let best = self.max(s);
        let ties = row.iter().filter(|&&v| v == best).count();
        let mut pick = if ties > 1 { rng.random_range(0..ties) } else { 0 };
        for (a, &v) in row.iter().enumerate() {
            if v == best {
                if pick == 0 {
                    return a;
                }
                pick -= 1;
            }
        }
        unreachable!("the maximum is in the row")
    }

    /// The greedy action without randomness (lowest index on ties), for displays.
    pub fn greedy_deterministic(&self, s: usize) -> usize {
        let row = self.row(s);
        let best = self.max(s);
        row.iter().position(|&v| v == best).unwrap_or(0)
    }

    /// Epsilon-greedy: a uniform action with probability `epsilon`, else greedy.
    pub fn epsilon_greedy(&self, s: usize, epsilon: f64, rng: &mut Rng) -> usize {
        if rng.random::<f64>() < epsilon {
            rng.random_range(0..self.actions())
        } else {
            self.greedy(s, rng)
        }
    }
}

/// `softmax(values / temperature)` into `out`, numerically stable.
pub fn softmax(values: &[f64], temperature: f64, out: &mut [f64]) {
    let m = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut sum = 0.0;
    for (o, &v) in out.iter_mut().zip(values) {
        *o = ((v - m) / temperature).exp();
        sum += *o;
    }
    for o in out.iter_mut() {
        *o /= sum;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maal_shared::seeding::agent_rng;

    #[test]
    fn greedy_breaks_ties_at_random() {
        let q = QTable::zeros(1, 4);
        let mut rng = agent_rng(0, 0);
        let mut seen = [0; 4];
        for _ in 0..400 {
            seen[q.greedy(0, &mut rng)] += 1;
        }
        assert!(seen.iter().all(|&c| c > 50), "{seen:?}");
        let mut q = q;
        q.set(0, 2, 1.0);
        assert!((0..50).all(|_| q.greedy(0, &mut rng) == 2));
        assert_eq!(q.greedy_deterministic(0), 2);
    }

    #[test]
    fn softmax_by_hand() {
        let mut out = [0.0; 2];
        softmax(&[0.0, 2f64.ln()], 1.0, &mut out);
        assert!((out[0] - 1.0 / 3.0).abs() < 1e-12 && (out[1] - 2.0 / 3.0).abs() < 1e-12);
    }
}
