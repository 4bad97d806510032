//! The observer-model's `pi_hat(a | s, g) = softmax(Q(s, .) / tau)[a]` over a dense Q-table,
//! kept up to date one action at a time.
//!
//! A Q update changes one entry of one row. When the row's maximum is the same afterwards, the
//! other actions' `exp((q - max) / tau)` are the same numbers as before, so only the changed
//! entries are recomputed; the sum is then taken again in action order. The probabilities are
//! therefore bit for bit those of [`crate::tabular::softmax`] on the current row (tested below),
//! at about one `exp` per update instead of one per action.

use crate::tabular::QTable;

/// Every action of a state needs its `exp` (never computed, or the maximum moved).
const ALL: u64 = u64::MAX;

#[derive(Debug, Clone, Default)]
pub struct PolicyCache {
    actions: usize,
    /// `exp((Q(s, a) - max_s) / tau)`, by state then action.
    exps: Vec<f64>,
    max: Vec<f64>,
    sums: Vec<f64>,
    /// Per state, bit `a`: `Q(s, a)` changed since `exps` was computed ([`ALL`] for every action).
    dirty: Vec<u64>,
}

impl PolicyCache {
    /// An empty cache for `states x actions` (every state is computed on its first use).
    pub fn new(states: usize, actions: usize) -> Self {
        PolicyCache {
            actions,
            exps: vec![0.0; states * actions],
            max: vec![0.0; states],
            sums: vec![0.0; states],
            dirty: vec![ALL; states],
        }
    }

    pub fn is_empty(&self) -> bool {
        self.dirty.is_empty()
    }

    /// `Q(s, a)` changed.
    #[inline]
    pub fn touch(&mut self, s: usize, a: usize) {
        if let Some(d) = self.dirty.get_mut(s) {
            *d |= if a < 64 { 1 << a } else { ALL };
        }
    }

    /// `softmax(q.row(s) / temperature)[a]`.
    #[inline]
    pub fn prob(&mut self, q: &QTable, s: usize, a: usize, temperature: f64) -> f64 {
        let n = self.actions;
        if self.dirty[s] != 0 {
            let row = q.row(s);
            let m = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let exps = &mut self.exps[s * n..(s + 1) * n];
            let dirty = if m.to_bits() == self.max[s].to_bits() { self.dirty[s] } else { ALL };
            for (b, (e, &v)) in exps.iter_mut().zip(row).enumerate() {
                if dirty == ALL || dirty & (1 << b) != 0 {
                    *e = ((v - m) / temperature).exp();
                }
            }
            self.max[s] = m;
            self.sums[s] = exps.iter().sum();
            self.dirty[s] = 0;
        }
        self.exps[s * n + a] / self.sums[s]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tabular::softmax;
    use maal_shared::seeding::agent_rng;
    use rand::Rng as _;

    #[test]
    fn equals_softmax_bit_for_bit_through_random_updates() {
        let (states, actions, tau) = (7, 5, 0.3);
        let mut q = QTable::filled(states, actions, 1.0);
        let mut cache = PolicyCache::new(states, actions);
        let mut rng = agent_rng(3, 1);
        let mut out = vec![0.0; actions];
        let mut partial = 0;
        for step in 0..20_000 {
            let (s, a) = (rng.random_range(0..states), rng.random_range(0..actions));
            let before = q.max(s);
            // mostly small moves that keep the maximum, sometimes a new maximum
            let v = if step % 13 == 0 { before + rng.random::<f64>() } else { q.get(s, a) - rng.random::<f64>() * 0.1 };
            q.set(s, a, v);
            cache.touch(s, a);
            partial += (q.max(s) == before) as u32;
            let s = rng.random_range(0..states);
            softmax(q.row(s), tau, &mut out);
            for (b, &p) in out.iter().enumerate() {
                assert_eq!(cache.prob(&q, s, b, tau).to_bits(), p.to_bits(), "step {step}, state {s}, action {b}");
            }
        }
        assert!(partial > 10_000, "the partial path ran {partial} times");
    }
}
