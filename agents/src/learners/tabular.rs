//! The Q-table shared by the tabular learners and epsilon-greedy action selection.

use rand::Rng as _;
use serde::{Deserialize, Serialize};

use maal_shared::seeding::Rng;

/// Largest state count stored densely; bigger tables (many agents) store only visited states.
pub const MAX_DENSE_STATES: usize = 1 << 22;

/// `Q(s, a)` for `states x actions`. Dense (row-major) when it fits, otherwise sparse: rows
/// exist only for states that were updated, every other state reads `q0`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum QTable {
    Dense(DenseQ),
    Sparse(SparseQ),
}

/// The dense layout: `values[s * actions + a]`. A checkpoint stores it exactly as an
/// `ndarray::Array2<f64>` of `states x actions` (its serde form: version 1, the shape, the
/// values), so checkpoints written before this type existed still load (tested).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "ArrayForm", try_from = "ArrayForm")]
pub struct DenseQ {
    actions: usize,
    values: Vec<f64>,
}

/// `ndarray`'s serde form of an `Array2`.
#[derive(Serialize, Deserialize)]
#[serde(rename = "Array")]
struct ArrayForm {
    v: u8,
    dim: (usize, usize),
    data: Vec<f64>,
}

impl From<DenseQ> for ArrayForm {
    fn from(q: DenseQ) -> Self {
        let states = q.values.len().checked_div(q.actions).unwrap_or(0);
        ArrayForm { v: 1, dim: (states, q.actions), data: q.values }
    }
}

impl TryFrom<ArrayForm> for DenseQ {
    type Error = String;
    fn try_from(a: ArrayForm) -> Result<Self, String> {
        if a.v != 1 {
            return Err(format!("Q-table format version {}, expected 1", a.v));
        }
        if a.dim.0.checked_mul(a.dim.1) != Some(a.data.len()) {
            return Err(format!("Q-table of {}x{} with {} values", a.dim.0, a.dim.1, a.data.len()));
        }
        Ok(DenseQ { actions: a.dim.1, values: a.data })
    }
}

/// The sparse layout: rows in insertion order (so checkpoints are deterministic), with a hash
/// index rebuilt after loading.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SparseQ {
    states: usize,
    actions: usize,
    q0: f64,
    keys: Vec<u64>,
    values: Vec<f64>,
    default_row: Vec<f64>,
    #[serde(skip)]
    index: std::collections::HashMap<u64, u32, StateHash>,
}

/// The sparse index's hasher: a state index is not adversarial input, so a multiply-xorshift
/// mix (MurmurHash3's finaliser) replaces SipHash, which was most of a sparse lookup. Iteration
/// order is never used (rows keep insertion order), so no result depends on it.
type StateHash = std::hash::BuildHasherDefault<StateHasher>;

#[derive(Debug, Clone, Copy, Default)]
pub struct StateHasher(u64);

impl std::hash::Hasher for StateHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(self.0 ^ b as u64);
        }
    }

    fn write_u64(&mut self, x: u64) {
        let mut h = (self.0 ^ x).wrapping_mul(0xff51_afd7_ed55_8ccd);
        h ^= h >> 33;
        h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
        self.0 = h ^ (h >> 33);
    }
}

impl PartialEq for SparseQ {
    fn eq(&self, o: &Self) -> bool {
        (self.states, self.actions, self.q0, &self.keys, &self.values)
            == (o.states, o.actions, o.q0, &o.keys, &o.values)
    }
}

impl QTable {
    pub fn zeros(states: usize, actions: usize) -> Self {
        Self::filled(states, actions, 0.0)
    }

    /// Every entry `q0` (optimistic initialisation when `q0` exceeds the returns to expect).
    pub fn filled(states: usize, actions: usize, q0: f64) -> Self {
        if states <= MAX_DENSE_STATES {
            QTable::Dense(DenseQ { actions, values: vec![q0; states * actions] })
        } else {
            QTable::Sparse(SparseQ {
                states,
                actions,
                q0,
                keys: Vec::new(),
                values: Vec::new(),
                default_row: vec![q0; actions],
                index: Default::default(),
            })
        }
    }

    /// Rebuild what a checkpoint does not store (the sparse index).
    pub fn after_load(&mut self) {
        if let QTable::Sparse(sq) = self {
            sq.index = sq.keys.iter().enumerate().map(|(i, &k)| (k, i as u32)).collect();
        }
    }

    pub fn states(&self) -> usize {
        match self {
            QTable::Dense(q) => q.values.len().checked_div(q.actions).unwrap_or(0),
            QTable::Sparse(sq) => sq.states,
        }
    }

    pub fn actions(&self) -> usize {
        match self {
            QTable::Dense(q) => q.actions,
            QTable::Sparse(sq) => sq.actions,
        }
    }

    #[inline]
    pub fn row(&self, s: usize) -> &[f64] {
        match self {
            QTable::Dense(q) => &q.values[s * q.actions..(s + 1) * q.actions],
            QTable::Sparse(sq) => match sq.index.get(&(s as u64)) {
                Some(&i) => &sq.values[i as usize * sq.actions..(i as usize + 1) * sq.actions],
                None => &sq.default_row,
            },
        }
    }

    #[inline]
    pub fn get(&self, s: usize, a: usize) -> f64 {
        self.row(s)[a]
    }

    #[inline]
    pub fn set(&mut self, s: usize, a: usize, v: f64) {
        match self {
            QTable::Dense(q) => {
                assert!(a < q.actions, "action {a} of {}", q.actions);
                q.values[s * q.actions + a] = v
            }
            QTable::Sparse(sq) => {
                let n = sq.actions;
                let i = *sq.index.entry(s as u64).or_insert_with(|| {
                    sq.keys.push(s as u64);
                    sq.values.extend(std::iter::repeat_n(sq.q0, n));
                    (sq.keys.len() - 1) as u32
                });
                sq.values[i as usize * n + a] = v;
            }
        }
    }

    #[inline]
    pub fn max(&self, s: usize) -> f64 {
        self.row(s).iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }

    /// A greedy action, ties broken uniformly at random (no bias toward low action indices).
    pub fn greedy(&self, s: usize, rng: &mut Rng) -> usize {
        greedy_row(self.row(s), rng)
    }

    /// The greedy action without randomness (lowest index on ties), for displays.
    pub fn greedy_deterministic(&self, s: usize) -> usize {
        let row = self.row(s);
        let best = self.max(s);
        row.iter().position(|&v| v == best).unwrap_or(0)
    }

    /// Epsilon-greedy: a uniform action with probability `epsilon`, else greedy.
    pub fn epsilon_greedy(&self, s: usize, epsilon: f64, rng: &mut Rng) -> usize {
        epsilon_greedy_row(self.row(s), epsilon, rng)
    }
}

/// Epsilon-greedy over a row of action values: a uniform action with probability `epsilon`,
/// else [`greedy_row`].
pub fn epsilon_greedy_row(row: &[f64], epsilon: f64, rng: &mut Rng) -> usize {
    if rng.random::<f64>() < epsilon {
        rng.random_range(0..row.len())
    } else {
        greedy_row(row, rng)
    }
}

/// A greedy action of `row`, ties broken uniformly at random (no bias toward low indices).
pub fn greedy_row(row: &[f64], rng: &mut Rng) -> usize {
    let (mut best, mut ties) = (f64::NEG_INFINITY, 0);
    for &v in row {
        if v > best {
            (best, ties) = (v, 1);
        } else if v == best {
            ties += 1;
        }
    }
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
    fn sparse_table_reads_q0_until_written_and_survives_a_checkpoint() {
        let mut q = QTable::filled(MAX_DENSE_STATES + 1, 3, 0.5);
        assert!(matches!(q, QTable::Sparse(_)));
        assert_eq!(q.row(MAX_DENSE_STATES), &[0.5, 0.5, 0.5]);
        q.set(7, 1, 2.0);
        q.set(MAX_DENSE_STATES, 2, -1.0);
        assert_eq!(q.row(7), &[0.5, 2.0, 0.5]);
        assert_eq!(q.max(7), 2.0);
        let mut back: QTable = bincode::deserialize(&bincode::serialize(&q).unwrap()).unwrap();
        back.after_load();
        assert_eq!(back, q);
        assert_eq!(back.get(MAX_DENSE_STATES, 2), -1.0);
        assert_eq!(back.get(8, 0), 0.5);
    }

    #[test]
    fn a_dense_checkpoint_is_an_ndarray_matrix() {
        let mut q = QTable::filled(3, 2, 0.25);
        q.set(2, 1, -1.5);
        let mut m = ndarray::Array2::from_elem((3, 2), 0.25);
        m[[2, 1]] = -1.5;
        let bytes = bincode::serialize(&q).unwrap();
        // the enum's variant index, then the matrix as ndarray writes it
        assert_eq!(bytes[4..], bincode::serialize(&m).unwrap()[..]);
        assert_eq!(bincode::deserialize::<QTable>(&bytes).unwrap(), q);
        assert_eq!(q.states(), 3);
        assert_eq!(q.row(2), &[0.25, -1.5]);
        let mut bad = bytes.clone();
        bad[4] = 2; // version
        assert!(bincode::deserialize::<QTable>(&bad).is_err());
    }

    #[test]
    fn softmax_by_hand() {
        let mut out = [0.0; 2];
        softmax(&[0.0, 2f64.ln()], 1.0, &mut out);
        assert!((out[0] - 1.0 / 3.0).abs() < 1e-12 && (out[1] - 2.0 / 3.0).abs() < 1e-12);
    }
}
