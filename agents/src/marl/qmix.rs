//! The QMIX mixing network (Rashid et al. 2018; PyMARL/EPyMARL `modules/mixers/qmix.py`), also
//! MAVEN's mixer (`noise_mix.py`, one-layer hypernetworks over `[s, z]`).
//!
//! With `S` the state width, `N` agents and `E` the embedding (`mixing_embed_dim` 32):
//! `W1 = |hyper_w1(s)|` (`N x E`), `b1 = hyper_b1(s)`, `hidden = ELU(q W1 + b1)`,
//! `W2 = |hyper_w2(s)|` (`E`), `V = hyper_v(s)`, `Q_tot = hidden . W2 + V`. With
//! `hypernet_layers` 2 (QMIX), `hyper_w1` and `hyper_w2` are `Linear(S, 64) - ReLU - Linear`;
//! with 1 (MAVEN) a single `Linear`. `hyper_v` is `Linear(S, E) - ReLU - Linear(E, 1)` in both.
//! The absolute value on the weights makes `Q_tot` monotone in every `Q_i`
//! (`dQ_tot/dQ_i >= 0`), which the tests check.

use std::sync::Arc;

use ndarray::{Array2, Axis};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::nn::{Activation, Batch, Linear, Mlp, MlpCache, Parameters, F};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QmixMixer {
    pub n_agents: usize,
    pub embed: usize,
    pub hyper_w1: Mlp,
    pub hyper_b1: Linear,
    pub hyper_w2: Mlp,
    pub hyper_v: Mlp,
}

/// What [`QmixMixer::backward`] needs (the state once, shared by the hypernetworks' caches).
pub struct MixerCache {
    s: Batch,
    q: Array2<F>,
    w1: MlpCache,
    w2: MlpCache,
    v: MlpCache,
    /// `ELU(q W1 + b1)`; ELU's derivative is written from it.
    hidden: Array2<F>,
    /// `Q_tot`, `(batch, 1)`.
    pub out: Array2<F>,
}

/// `|x|`'s derivative: the sign, 0 at 0 (as PyTorch's `abs`).
fn sign(x: F) -> F {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl QmixMixer {
    /// `hypernet_layers` is 1 or 2 (`hypernet_embed` is the hidden width of the 2-layer ones).
    pub fn new<R: Rng + ?Sized>(
        state_dim: usize,
        n_agents: usize,
        embed: usize,
        hypernet_layers: usize,
        hypernet_embed: usize,
        rng: &mut R,
    ) -> Self {
        let hyper = |out: usize, rng: &mut R| {
            if hypernet_layers == 1 {
                Mlp::new(&[state_dim, out], Activation::Relu, Activation::Identity, rng)
            } else {
                Mlp::new(&[state_dim, hypernet_embed, out], Activation::Relu, Activation::Identity, rng)
            }
        };
        let hyper_w1 = hyper(embed * n_agents, rng);
        let hyper_b1 = Linear::new(state_dim, embed, rng);
        let hyper_w2 = hyper(embed, rng);
        let hyper_v = Mlp::new(&[state_dim, embed, 1], Activation::Relu, Activation::Identity, rng);
        QmixMixer { n_agents, embed, hyper_w1, hyper_b1, hyper_w2, hyper_v }
    }

    /// `Q_tot` for agent values `q` `(batch, N)` in states `s` `(batch, S)` (inference: the
    /// same numbers as [`QmixMixer::forward_cached`], nothing kept).
    pub fn forward(&self, q: &Array2<F>, s: &Array2<F>) -> Array2<F> {
        self.forward_batch(q, &Batch::new(Arc::new(s.clone())))
    }

    /// [`QmixMixer::forward`] on the states as a [`Batch`]: its nonzeros (the maze's one-hot
    /// state) are found once for the four hypernetworks.
    pub fn forward_batch(&self, q: &Array2<F>, s: &Batch) -> Array2<F> {
        let (w1, w2, v) =
            (self.hyper_w1.forward_batch(s), self.hyper_w2.forward_batch(s), self.hyper_v.forward_batch(s));
        self.mix(q, &w1, self.hyper_b1.forward_batch(s), &w2, &v).1
    }

    pub fn forward_cached(&self, q: &Array2<F>, s: &Array2<F>) -> MixerCache {
        self.forward_cached_batch(q, Batch::new(Arc::new(s.clone())))
    }

    /// [`QmixMixer::forward_cached`] on the states as a [`Batch`], which the caches share.
    pub fn forward_cached_batch(&self, q: &Array2<F>, s: Batch) -> MixerCache {
        let w1 = self.hyper_w1.forward_cached_batch(&s);
        let b1 = self.hyper_b1.forward_batch(&s);
        let w2 = self.hyper_w2.forward_cached_batch(&s);
        let v = self.hyper_v.forward_cached_batch(&s);
        let (hidden, out) = self.mix(q, &w1.out, b1, &w2.out, &v.out);
        MixerCache { s, q: q.clone(), w1, w2, v, hidden, out }
    }

    /// `(ELU(q |W1| + b1), Q_tot)` from the hypernetworks' outputs.
    fn mix(
        &self,
        q: &Array2<F>,
        w1: &Array2<F>,
        b1: Array2<F>,
        w2: &Array2<F>,
        v: &Array2<F>,
    ) -> (Array2<F>, Array2<F>) {
        let (b, n, e) = (q.nrows(), self.n_agents, self.embed);
        let mut hidden = b1;
        for r in 0..b {
            let w1r = w1.row(r);
            let mut pr = hidden.row_mut(r);
            for i in 0..n {
                let qi = q[[r, i]];
                for k in 0..e {
                    pr[k] += qi * w1r[i * e + k].abs();
                }
            }
        }
        Activation::Elu.apply(&mut hidden);
        let mut out = Array2::zeros((b, 1));
        for r in 0..b {
            let mut acc = v[[r, 0]];
            for k in 0..e {
                acc += hidden[[r, k]] * w2[[r, k]].abs();
            }
            out[[r, 0]] = acc;
        }
        (hidden, out)
    }

    /// Add the parameter gradients for `gy = dL/dQ_tot` `(batch, 1)`; return `dL/dq` `(batch, N)`.
    pub fn backward(&mut self, c: &MixerCache, gy: &Array2<F>) -> Array2<F> {
        let (b, n, e) = (c.q.nrows(), self.n_agents, self.embed);
        let mut g_w2 = Array2::zeros((b, e));
        let mut g_pre = Array2::zeros((b, e));
        for r in 0..b {
            let g = gy[[r, 0]];
            for k in 0..e {
                let raw = c.w2.out[[r, k]];
                g_w2[[r, k]] = g * c.hidden[[r, k]] * sign(raw);
                let gh = g * raw.abs();
                // ELU: 1 above 0 (where hidden is), else exp(z) = hidden + 1
                g_pre[[r, k]] = if c.hidden[[r, k]] > 0.0 { gh } else { gh * (c.hidden[[r, k]] + 1.0) };
            }
        }
        let mut g_w1 = Array2::zeros((b, n * e));
        let mut gq = Array2::zeros((b, n));
        for r in 0..b {
            for i in 0..n {
                let qi = c.q[[r, i]];
                let mut acc = 0.0;
                for k in 0..e {
                    let raw = c.w1.out[[r, i * e + k]];
                    g_w1[[r, i * e + k]] = g_pre[[r, k]] * qi * sign(raw);
                    acc += g_pre[[r, k]] * raw.abs();
                }
                gq[[r, i]] = acc;
            }
        }
        self.hyper_w1.backward_params(&c.w1, &g_w1);
        self.hyper_b1.backward_params_batch(&c.s, &g_pre);
        self.hyper_w2.backward_params(&c.w2, &g_w2);
        self.hyper_v.backward_params(&c.v, gy);
        gq
    }

    /// `dQ_tot/dq` `(batch, N)` without touching the gradients (for tests and diagnostics).
    pub fn input_gradient(&self, q: &Array2<F>, s: &Array2<F>) -> Array2<F> {
        let mut m = self.clone();
        let c = m.forward_cached(q, s);
        m.backward(&c, &Array2::ones((q.nrows(), 1)))
    }
}

impl Parameters for QmixMixer {
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        self.hyper_w1.visit(f);
        self.hyper_b1.visit(f);
        self.hyper_w2.visit(f);
        self.hyper_v.visit(f);
    }
    fn values(&self, f: &mut dyn FnMut(&[F])) {
        self.hyper_w1.values(f);
        self.hyper_b1.values(f);
        self.hyper_w2.values(f);
        self.hyper_v.values(f);
    }
}

/// VDN's mixer (`mixers/vdn.py`): `Q_tot = sum_i Q_i`, no parameters.
pub fn vdn_sum(q: &Array2<F>) -> Array2<F> {
    q.sum_axis(Axis(1)).insert_axis(Axis(1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::check::{assert_close, matrix, numeric_grad};

    fn mixer(layers: usize) -> QmixMixer {
        let mut rng = maal_shared::seeding::trainer_rng(3);
        QmixMixer::new(5, 3, 4, layers, 6, &mut rng)
    }

    #[test]
    fn vdn_is_the_sum() {
        let q = ndarray::array![[1.0, 2.0, -0.5], [0.0, -1.0, 4.0]];
        assert_eq!(vdn_sum(&q), ndarray::array![[2.5], [3.0]]);
    }

    #[test]
    fn qmix_is_monotone_in_every_agent_value() {
        for layers in [1, 2] {
            let m = mixer(layers);
            let mut rng = maal_shared::seeding::trainer_rng(9);
            for _ in 0..50 {
                let q = Array2::from_shape_simple_fn((4, 3), || rng.random_range(-5.0..5.0));
                let s = Array2::from_shape_simple_fn((4, 5), || rng.random_range(-2.0..2.0));
                let g = m.input_gradient(&q, &s);
                assert!(g.iter().all(|&x| x >= 0.0), "dQ_tot/dQ_i negative: {g:?}");
                // and raising one agent's value never lowers Q_tot
                let mut q2 = q.clone();
                q2.column_mut(1).mapv_inplace(|x| x + 0.7);
                let (a, b) = (m.forward(&q, &s), m.forward(&q2, &s));
                assert!(a.iter().zip(&b).all(|(a, b)| b >= a));
                // inference keeps nothing but gives the cached pass's numbers, bit for bit
                assert_eq!(a, m.forward_cached(&q, &s).out);
            }
        }
    }

    #[test]
    fn qmix_by_hand_with_one_agent_and_one_unit() {
        // N = 1, E = 1, one-layer hypernets with chosen weights: Q_tot = ELU(q |w1 s| + b1 s) |w2 s| + v
        let mut rng = maal_shared::seeding::trainer_rng(1);
        let mut m = QmixMixer::new(1, 1, 1, 1, 1, &mut rng);
        m.hyper_w1 = Mlp {
            layers: vec![Linear::from_weights(ndarray::array![[-2.0]], ndarray::array![0.0])],
            hidden: Activation::Relu,
            output: Activation::Identity,
        };
        m.hyper_b1 = Linear::from_weights(ndarray::array![[0.5]], ndarray::array![0.0]);
        m.hyper_w2 = Mlp {
            layers: vec![Linear::from_weights(ndarray::array![[3.0]], ndarray::array![0.0])],
            hidden: Activation::Relu,
            output: Activation::Identity,
        };
        m.hyper_v = Mlp {
            layers: vec![
                Linear::from_weights(ndarray::array![[1.0]], ndarray::array![0.0]),
                Linear::from_weights(ndarray::array![[1.0]], ndarray::array![0.25]),
            ],
            hidden: Activation::Relu,
            output: Activation::Identity,
        };
        let s = ndarray::array![[1.0]];
        // q = 1: pre = 1 * 2 + 0.5 = 2.5, hidden 2.5, Q_tot = 2.5 * 3 + (1 + 0.25) = 8.75
        assert!((m.forward(&ndarray::array![[1.0]], &s)[[0, 0]] - 8.75).abs() < 1e-6);
        // q = -1: pre = -1.5, hidden = e^-1.5 - 1, Q_tot = 3 (e^-1.5 - 1) + 1.25
        let want = 3.0 * ((-1.5f32).exp() - 1.0) + 1.25;
        assert!((m.forward(&ndarray::array![[-1.0]], &s)[[0, 0]] - want).abs() < 1e-6);
    }

    #[test]
    fn gradients_match_finite_differences() {
        for layers in [1, 2] {
            let m0 = mixer(layers);
            let q = matrix(3, 3, 1);
            let s = matrix(3, 5, 2);
            let w = matrix(3, 1, 3);
            let loss = |m: &QmixMixer, q: &Array2<F>| -> f64 {
                m.forward(q, &s).iter().zip(&w).map(|(a, b)| *a as f64 * *b as f64).sum()
            };
            // the agents' values
            let mut m = m0.clone();
            m.zero_grad();
            let c = m.forward_cached(&q, &s);
            let gq = m.backward(&c, &w);
            let num = numeric_grad(&q, 1e-3, |q| loss(&m0, q));
            assert_close(gq.as_slice().unwrap(), num.as_slice().unwrap(), 2e-2, "dL/dq");
            // every parameter
            let mut analytic = Vec::new();
            m.visit(&mut |_, g| analytic.extend_from_slice(g));
            let mut numeric = Vec::new();
            let n = m0.n_parameters();
            for k in 0..n {
                let bump = |h: F| {
                    let mut mm = m0.clone();
                    let mut at = 0;
                    mm.visit(&mut |p, _| {
                        if k >= at && k < at + p.len() {
                            p[k - at] += h;
                        }
                        at += p.len();
                    });
                    loss(&mm, &q)
                };
                numeric.push(((bump(1e-3) - bump(-1e-3)) / 2e-3) as F);
            }
            assert_close(&analytic, &numeric, 2e-2, "dL/dtheta");
        }
    }
}
