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
//! PyTorch in `agents/tests/nn_torch.rs` (fixtures from `tools/make_nn_fixtures.py`).

mod activation;
mod linear;
pub mod loss;
mod lstm;
mod mlp;
pub mod optim;

pub use activation::Activation;
pub use linear::Linear;
pub use lstm::{GruCache, GruCell, Lstm, LstmCache, LstmState};
pub use mlp::{Mlp, MlpCache};
pub use optim::{clip_grad_norm, hard_update, soft_update, Adam, Parameters, RmsProp};

/// The numbers networks compute with.
pub type F = f32;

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
