//! Small neural networks on `ndarray`, written by hand (docs/design.md §8 says why: for these
//! sizes they were several times faster than candle and PyTorch, and deterministic).
//!
//! What is here: [`Linear`] (PyTorch's default initialisation, drawn from our seeded
//! generators), the activations ReLU, Tanh and ELU, [`Mlp`], [`Lstm`] with backpropagation
//! through time, [`GruCell`], the losses ([`loss`]: MSE, Huber, softmax cross-entropy), the
//! optimisers [`Adam`] and [`RmsProp`] with PyTorch's update formulas, global-norm gradient
//! clipping and hard and soft target updates ([`optim`]). Every layer serialises with serde,
//! so networks and optimiser state go into checkpoints.
//!
//! Conventions: `f32`; a batch is an `Array2` of shape `(batch, features)`; weights are
//! `(out, in)` as in PyTorch; `backward` *adds* to the gradients (zero them with
//! [`Parameters::zero_grad`]) and returns the gradient of the layer's input. Matrix products
//! run on one thread (ndarray's default `matrixmultiply`), so a run stays a function of its
//! seed. Each backward is checked by finite differences in the tests below and against
//! PyTorch in `agents/tests/integration/nn_torch.rs` (fixtures from `tools/make_nn_fixtures.py`).

mod activation;
mod linear;
pub mod loss;
mod lstm;
mod mlp;
pub mod optim;

pub use activation::Activation;
pub use linear::{Batch, Linear};
pub use lstm::{GruCache, GruCell, Lstm, LstmCache, LstmState};
pub use mlp::{Mlp, MlpCache};
pub use optim::{clip_grad_norm, hard_update, soft_update, Adam, Parameters, RmsProp};

/// The numbers networks compute with.
pub type F = f32;

/// Rows `idx` of `src`, a row-major table of rows of `d` numbers, as a `(idx.len(), d)`
/// matrix: a replay buffer's minibatch (row copies; an element-wise gather was 10% of a run).
pub fn gather_rows(src: &[F], d: usize, idx: &[usize]) -> ndarray::Array2<F> {
    let mut out = Vec::with_capacity(idx.len() * d);
    for &i in idx {
        out.extend_from_slice(&src[i * d..(i + 1) * d]);
    }
    ndarray::Array2::from_shape_vec((idx.len(), d), out).expect("rows of d")
}

/// `[a, b]` side by side, in the standard layout (ndarray's `concatenate` along the columns
/// gives a column-major array, and every product and activation after it walks strides).
pub fn hcat(a: &ndarray::Array2<F>, b: &ndarray::Array2<F>) -> ndarray::Array2<F> {
    assert_eq!(a.nrows(), b.nrows(), "hcat: one batch");
    let mut out = Vec::with_capacity(a.len() + b.len());
    for (ra, rb) in a.rows().into_iter().zip(b.rows()) {
        out.extend(ra.iter());
        out.extend(rb.iter());
    }
    ndarray::Array2::from_shape_vec((a.nrows(), a.ncols() + b.ncols()), out).expect("rows")
}

/// `sum_k a[k] b[k]` in eight running lanes, added pairwise at the end: a fixed order (so the
/// same bits on every machine) that vectorises, unlike a sequential sum.
#[inline]
pub fn dot(a: &[F], b: &[F]) -> F {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0 as F; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    for (l, (x, y)) in ra.iter().zip(rb).enumerate() {
        acc[l] += x * y;
    }
    let q = [acc[0] + acc[4], acc[1] + acc[5], acc[2] + acc[6], acc[3] + acc[7]];
    (q[0] + q[2]) + (q[1] + q[3])
}

#[cfg(test)]
pub(crate) mod check {
    //! Finite-difference checks shared by the layers' tests.
    use super::*;
    use ndarray::Array2;

    /// Central difference of `loss` with respect to every entry of `x`, step `h`.
    pub fn numeric_grad(x: &Array2<F>, h: F, mut loss: impl FnMut(&Array2<F>) -> f64) -> Array2<F> {
        let mut g = Array2::zeros(x.raw_dim());
        let mut xp = x.clone();
        for idx in 0..x.len() {
            let (r, c) = (idx / x.ncols(), idx % x.ncols());
            let orig = xp[[r, c]];
            xp[[r, c]] = orig + h;
            let up = loss(&xp);
            xp[[r, c]] = orig - h;
            let down = loss(&xp);
            xp[[r, c]] = orig;
            g[[r, c]] = ((up - down) / (2.0 * h as f64)) as F;
        }
        g
    }

    /// `a` and `b` agree to `rel` relative to the larger magnitude (plus a small absolute floor).
    pub fn assert_close(a: &[F], b: &[F], rel: F, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        let scale = a.iter().chain(b).fold(0.0 as F, |m, x| m.max(x.abs())).max(1e-3);
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!((x - y).abs() <= rel * scale, "{what}[{i}]: analytic {x} vs numeric {y} (scale {scale})");
        }
    }

    /// A fixed pseudo-random matrix (no generator needed).
    pub fn matrix(rows: usize, cols: usize, seed: u32) -> Array2<F> {
        Array2::from_shape_fn((rows, cols), |(r, c)| {
            let k = (r * 31 + c * 17 + seed as usize * 101) as F;
            (k * 0.618_034).sin() * 0.9
        })
    }

    /// `sum(out * weights)` as the scalar to differentiate (a random direction in output space).
    pub fn dot(out: &Array2<F>, weights: &Array2<F>) -> f64 {
        out.iter().zip(weights).map(|(a, b)| *a as f64 * *b as f64).sum()
    }
}
