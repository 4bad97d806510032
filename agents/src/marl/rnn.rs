//! The recurrent agent network of IQL, VDN and QMIX (`[marl] use_rnn`): EPyMARL's
//! `rnn_agent.py` with `use_rnn: true`, `Linear(in, H) - ReLU - GRUCell(H, H) - Linear(H, A)`,
//! shared by all agents (the agent id one-hot in the input), its hidden state starting at zero
//! at every episode's first step and carried through the episode.
//!
//! Training unrolls it over whole sampled episodes, as PyMARL's learner does: the batch's
//! episodes side by side, one GRU step per time step for all of them at once (an episode that
//! has ended is padded with zeros, and nothing of its padding reaches a loss or a gradient:
//! the recurrence runs forward only), then back-propagation through time. The Q-values come
//! out in [`Steps`]'s flat layout (row `step_row * n + agent`), so the learner's targets and
//! losses are the feed-forward network's.

use ndarray::Array2;
use serde::{Deserialize, Serialize};

use maal_shared::seeding::Rng;

use super::episodes::Steps;
use crate::nn::{Activation, GruCache, GruCell, Linear, Parameters, F};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RnnAgent {
    pub fc1: Linear,
    pub rnn: GruCell,
    pub fc2: Linear,
}

/// One time step of an unrolled batch: the inputs `(B n, in)`, `ReLU(fc1(x))` and the GRU's
/// cache (whose output is the hidden state `h_t`).
struct UnrollStep {
    x: Array2<F>,
    a1: Array2<F>,
    gru: GruCache,
}

/// An unrolled batch, for the backward pass.
pub struct RnnCache {
    steps: Vec<UnrollStep>,
    /// The batch's episodes: (first step row, length).
    episodes: Vec<(usize, usize)>,
    n: usize,
    /// `(m n, A)` in the flat layout of [`Steps::x`].
    pub q: Array2<F>,
}

impl RnnAgent {
    pub fn new(inputs: usize, hidden: usize, actions: usize, rng: &mut Rng) -> Self {
        RnnAgent {
            fc1: Linear::new(inputs, hidden, rng),
            rnn: GruCell::new(hidden, hidden, rng),
            fc2: Linear::new(hidden, actions, rng),
        }
    }

    pub fn hidden(&self) -> usize {
        self.rnn.hidden
    }

    /// The zero hidden state of `rows` agents (an episode's start).
    pub fn initial(&self, rows: usize) -> Array2<F> {
        Array2::zeros((rows, self.hidden()))
    }

    /// One step for inputs `x` `(rows, in)` from hidden states `h` (updated): the Q-values.
    pub fn step(&self, x: &Array2<F>, h: &mut Array2<F>) -> Array2<F> {
        let mut a1 = self.fc1.forward(x);
        Activation::Relu.apply(&mut a1);
        *h = self.rnn.forward(&a1, h);
        self.fc2.forward(h)
    }

    /// The Q-values of every step row of `b` (see the module docs), with what
    /// [`RnnAgent::backward`] needs when `keep`.
    fn unroll(&self, b: &Steps, keep: bool) -> RnnCache {
        let n = b.n;
        let episodes = b.episodes.clone();
        let rows = episodes.len() * n;
        let t_max = episodes.iter().map(|&(_, len)| len).max().unwrap_or(0);
        let mut q = Array2::zeros((b.x.nrows(), self.fc2.outputs()));
        let mut h = self.initial(rows);
        let mut steps = Vec::with_capacity(if keep { t_max + 1 } else { 0 });
        for t in 0..=t_max {
            let mut x = Array2::zeros((rows, b.x.ncols()));
            for (e, &(at, len)) in episodes.iter().enumerate() {
                if t <= len {
                    let from = (at + t) * n;
                    x.slice_mut(ndarray::s![e * n..(e + 1) * n, ..])
                        .assign(&b.x.slice(ndarray::s![from..from + n, ..]));
                }
            }
            let mut a1 = self.fc1.forward(&x);
            Activation::Relu.apply(&mut a1);
            let gru = self.rnn.forward_cached(&a1, &h);
            let qt = self.fc2.forward(&gru.out);
            for (e, &(at, len)) in episodes.iter().enumerate() {
                if t <= len {
                    let to = (at + t) * n;
                    q.slice_mut(ndarray::s![to..to + n, ..]).assign(&qt.slice(ndarray::s![e * n..(e + 1) * n, ..]));
                }
            }
            h = gru.out.clone();
            if keep {
                steps.push(UnrollStep { x, a1, gru });
            }
        }
        RnnCache { steps, episodes, n, q }
    }

    /// The Q-values of every step row of `b`, for the backward pass.
    pub fn forward_cached(&self, b: &Steps) -> RnnCache {
        self.unroll(b, true)
    }

    /// The Q-values of every step row of `b` (the target network's).
    pub fn q_steps(&self, b: &Steps) -> Array2<F> {
        self.unroll(b, false).q
    }

    /// Add the gradients for `gq = dL/dQ` (the flat layout) through time.
    pub fn backward(&mut self, c: &RnnCache, gq: &Array2<F>) {
        let n = c.n;
        let rows = c.episodes.len() * n;
        let mut dh_next = self.initial(rows);
        for (t, st) in c.steps.iter().enumerate().rev() {
            let mut gqt = Array2::zeros((rows, gq.ncols()));
            for (e, &(at, len)) in c.episodes.iter().enumerate() {
                if t <= len {
                    let from = (at + t) * n;
                    gqt.slice_mut(ndarray::s![e * n..(e + 1) * n, ..])
                        .assign(&gq.slice(ndarray::s![from..from + n, ..]));
                }
            }
            let mut gh = self.fc2.backward(&st.gru.out, &gqt);
            gh += &dh_next;
            let (mut da1, dh) = self.rnn.backward(&st.gru, &gh);
            Activation::Relu.backward(&st.a1, &mut da1);
            self.fc1.backward_params(&st.x, &da1);
            dh_next = dh;
        }
    }

    /// The network's layers by name, for checkpoint shapes.
    pub fn shape_name(&self) -> String {
        format!("{}-{}(gru)-{}", self.fc1.inputs(), self.hidden(), self.fc2.outputs())
    }
}

impl Parameters for RnnAgent {
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        self.fc1.visit(f);
        self.rnn.visit(f);
        self.fc2.visit(f);
    }
    fn values(&self, f: &mut dyn FnMut(&[F])) {
        self.fc1.values(f);
        self.rnn.values(f);
        self.fc2.values(f);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maal_shared::seeding::agent_rng;
    use rand::Rng as _;
    use std::sync::Arc;

    /// Two episodes of lengths 2 and 1 (so 3 + 2 step rows), 2 agents, 3 inputs.
    fn steps(rng: &mut Rng) -> Steps {
        let (n, m) = (2, 5);
        let x = Array2::from_shape_fn((m * n, 3), |_| rng.random_range(-1.0..1.0));
        Steps {
            n,
            m,
            x: Arc::new(x),
            s: Array2::zeros((m, 0)),
            row: vec![0, 1, 3],
            u: vec![0; 6],
            r: vec![0.0; 3],
            terminal: vec![0.0; 3],
            own: vec![0.0; 6],
            z: vec![0; m],
            episodes: vec![(0, 2), (3, 1)],
        }
    }

    /// The unrolled Q-values are the step-by-step ones (each episode from a zero state, the
    /// padding of the shorter one reaching nothing), and back-propagation through time gives
    /// the finite differences of a weighted sum of every step row's Q-values.
    #[test]
    fn unrolling_matches_stepping_and_bptt_matches_finite_differences() {
        let mut rng = agent_rng(3, 0);
        let b = steps(&mut rng);
        let mut net = RnnAgent::new(3, 4, 2, &mut rng);
        let q = net.q_steps(&b);
        for &(at, len) in &b.episodes {
            let mut h = net.initial(2);
            for t in 0..=len {
                let rows = (at + t) * 2..(at + t + 1) * 2;
                let x = b.x.slice(ndarray::s![rows.clone(), ..]).to_owned();
                let want = net.step(&x, &mut h);
                let got = q.slice(ndarray::s![rows, ..]);
                for (a, w) in got.iter().zip(want.iter()) {
                    assert!((a - w).abs() < 1e-6, "{a} vs {w}");
                }
            }
        }
        let w = Array2::from_shape_fn(q.raw_dim(), |_| rng.random_range(-1.0..1.0));
        let loss = |net: &RnnAgent| (&net.q_steps(&b) * &w).iter().map(|&v| v as f64).sum::<f64>();
        net.zero_grad();
        let c = net.forward_cached(&b);
        net.backward(&c, &w);
        let mut grads = Vec::new();
        net.visit(&mut |_, g| grads.push(g.to_vec()));
        let eps = 1e-2;
        let mut k = 0;
        let mut checked = 0;
        let params: Vec<Vec<F>> = {
            let mut v = Vec::new();
            net.values(&mut |p| v.push(p.to_vec()));
            v
        };
        for (pi, p) in params.iter().enumerate() {
            for j in (0..p.len()).step_by(3) {
                let at = |d: F| {
                    let mut m = net.clone();
                    let mut idx = 0;
                    m.visit(&mut |p, _| {
                        if idx == pi {
                            p[j] += d;
                        }
                        idx += 1;
                    });
                    loss(&m)
                };
                let fd = (at(eps) - at(-eps)) / (2.0 * eps as f64);
                let g = grads[pi][j] as f64;
                assert!(
                    (fd - g).abs() < 2e-2 * (1.0 + fd.abs()),
                    "parameter {pi}[{j}]: bptt {g}, finite difference {fd}"
                );
                checked += 1;
            }
            k += p.len();
        }
        assert!(checked > 20 && k > 0);
    }
}
