//! The observer-model's `pi_hat(a | s, g) = softmax(Q(s, .) / tau)[a]` over a dense Q-table,
//! kept up to date one action at a time.
//!
//! A Q update changes one entry of one row. When the row's maximum is the same afterwards, the
//! other actions' `exp((q - max) / tau)` are the same numbers as before, so only the changed
//! entries are recomputed; the sum is then taken again in action order. The probabilities are
//! therefore bit for bit those of [`crate::learners::tabular::softmax`] on the current row (tested below),
//! at about one `exp` per update instead of one per action.

use crate::learners::tabular::QTable;

/// Every action of a state needs its `exp` (never computed, or the maximum moved).
const ALL: u64 = u64::MAX;

/// A state's record: the dirty mask, the row's maximum, the sum, then the `exp`s, as words;
/// records start on a 64-byte line, so with the maze's 5 actions a state is one cache line (in
/// separate arrays a lookup read three of them, four when the state was dirty, and in a table
/// larger than the cache each read missed).
const DIRTY: usize = 0;
const MAX: usize = 1;
const SUM: usize = 2;
const EXPS: usize = 3;

/// Eight words on a cache line of their own.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(64))]
struct Line([u64; 8]);

#[derive(Debug, Clone, Default)]
pub struct PolicyCache {
    actions: usize,
    /// Words per state (a multiple of 8: whole lines).
    stride: usize,
    /// Per state, its record (`max`, `sum` and the `exp`s of `(Q(s, a) - max_s) / tau` as
    /// `f64` bits; `dirty` bit `a`: `Q(s, a)` changed since the `exp`s were computed, [`ALL`]
    /// for every action).
    lines: Vec<Line>,
}

impl PolicyCache {
    /// An empty cache for `states x actions` (every state is computed on its first use).
    pub fn new(states: usize, actions: usize) -> Self {
        let stride = (EXPS + actions).next_multiple_of(8);
        let mut lines = vec![Line::default(); states * stride / 8];
        for s in 0..states {
            lines[s * stride / 8].0[DIRTY] = ALL;
        }
        PolicyCache { actions, stride, lines }
    }

    pub fn is_empty(&self) -> bool {
        self.lines.is_empty()
    }

    #[inline]
    fn word(&self, i: usize) -> u64 {
        self.lines[i >> 3].0[i & 7]
    }

    #[inline]
    fn word_mut(&mut self, i: usize) -> &mut u64 {
        &mut self.lines[i >> 3].0[i & 7]
    }

    #[inline]
    fn float(&self, i: usize) -> f64 {
        f64::from_bits(self.word(i))
    }

    /// `Q(s, a)` changed.
    #[inline]
    pub fn touch(&mut self, s: usize, a: usize) {
        let i = s * self.stride + DIRTY;
        if i < self.lines.len() * 8 {
            *self.word_mut(i) |= if a < 64 { 1 << a } else { ALL };
        }
    }

    /// `softmax(q.row(s) / temperature)[a]`.
    #[inline]
    pub fn prob(&mut self, q: &QTable, s: usize, a: usize, temperature: f64) -> f64 {
        let n = self.actions;
        let base = s * self.stride;
        let dirty = self.word(base + DIRTY);
        if dirty != 0 {
            let row = q.row(s);
            let m = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let dirty = if m.to_bits() == self.word(base + MAX) { dirty } else { ALL };
            for (b, &v) in row.iter().enumerate() {
                if dirty == ALL || dirty & (1 << b) != 0 {
                    *self.word_mut(base + EXPS + b) = ((v - m) / temperature).exp().to_bits();
                }
            }
            *self.word_mut(base + MAX) = m.to_bits();
            let sum: f64 = (0..n).map(|b| self.float(base + EXPS + b)).sum();
            *self.word_mut(base + SUM) = sum.to_bits();
            *self.word_mut(base + DIRTY) = 0;
        }
        self.float(base + EXPS + a) / self.float(base + SUM)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learners::tabular::softmax;
    use maal_shared::seeding::agent_rng;
    use rand::Rng as _;

    #[test]
    fn equals_softmax_bit_for_bit_through_random_updates() {
        // the maze's 5 actions fill a state's line; 9 spill onto a second one
        for actions in [5, 9] {
            random_updates(actions);
        }
    }

    fn random_updates(actions: usize) {
        let (states, tau) = (7, 0.3);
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
