//! Optimisers with PyTorch's formulas, gradient clipping, and target-network updates, over any
//! network that lists its parameters ([`Parameters`]).

use serde::{Deserialize, Serialize};

use super::F;

/// A network's parameters, each with its gradient, always visited in the same order.
pub trait Parameters {
    /// Each parameter with its gradient.
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F]));
    /// Each parameter's values.
    fn values(&self, f: &mut dyn FnMut(&[F]));

    fn zero_grad(&mut self) {
        self.visit(&mut |_, g| g.fill(0.0));
    }

    /// Number of parameters.
    fn n_parameters(&self) -> usize {
        let mut n = 0;
        self.values(&mut |p| n += p.len());
        n
    }

    /// Whether every parameter is finite (a diverged network is refused, not trained on).
    fn all_finite(&self) -> bool {
        let mut ok = true;
        self.values(&mut |p| ok &= p.iter().all(|x| x.is_finite()));
        ok
    }
}

/// Adam (PyTorch's `torch.optim.Adam`, no weight decay, no amsgrad):
/// `m = b1 m + (1 - b1) g`, `v = b2 v + (1 - b2) g^2`,
/// `p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    pub lr: F,
    pub beta1: F,
    pub beta2: F,
    pub eps: F,
    pub t: u64,
    m: Vec<Vec<F>>,
    v: Vec<Vec<F>>,
}

impl Adam {
    /// PyTorch's defaults besides `lr`: betas (0.9, 0.999), eps 1e-8.
    pub fn new(lr: F) -> Self {
        Adam { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, t: 0, m: Vec::new(), v: Vec::new() }
    }

    pub fn with_eps(mut self, eps: F) -> Self {
        self.eps = eps;
        self
    }

    pub fn step(&mut self, net: &mut dyn Parameters) {
        self.t += 1;
        let bc1 = 1.0 - self.beta1.powi(self.t as i32);
        let bc2_sqrt = (1.0 - self.beta2.powi(self.t as i32)).sqrt();
        let step_size = self.lr / bc1;
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let (ms, vs) = (&mut self.m, &mut self.v);
        let mut k = 0;
        net.visit(&mut |p, g| {
            if ms.len() == k {
                ms.push(vec![0.0; p.len()]);
                vs.push(vec![0.0; p.len()]);
            }
            let (m, v) = (&mut ms[k][..p.len()], &mut vs[k][..p.len()]);
            // zipped slices, no bounds checks: the loop vectorises (the same operations in the
            // same order per element, so the same bits as the indexed loop)
            for (((p, &g), m), v) in p.iter_mut().zip(&*g).zip(m.iter_mut()).zip(v.iter_mut()) {
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                let denom = v.sqrt() / bc2_sqrt + eps;
                *p -= step_size * *m / denom;
            }
            k += 1;
        });
    }
}

/// RMSprop (PyTorch's `torch.optim.RMSprop`, not centered, no momentum):
/// `v = alpha v + (1 - alpha) g^2`, `p -= lr g / (sqrt(v) + eps)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RmsProp {
    pub lr: F,
    pub alpha: F,
    pub eps: F,
    v: Vec<Vec<F>>,
}

impl RmsProp {
    /// PyTorch's defaults besides `lr`: alpha 0.99, eps 1e-8 (PyMARL uses alpha 0.99, eps 1e-5).
    pub fn new(lr: F) -> Self {
        RmsProp { lr, alpha: 0.99, eps: 1e-8, v: Vec::new() }
    }

    pub fn with(mut self, alpha: F, eps: F) -> Self {
        self.alpha = alpha;
        self.eps = eps;
        self
    }

    pub fn step(&mut self, net: &mut dyn Parameters) {
        let (lr, alpha, eps) = (self.lr, self.alpha, self.eps);
        let vs = &mut self.v;
        let mut k = 0;
        net.visit(&mut |p, g| {
            if vs.len() == k {
                vs.push(vec![0.0; p.len()]);
            }
            for ((p, &g), v) in p.iter_mut().zip(&*g).zip(vs[k].iter_mut()) {
                *v = alpha * *v + (1.0 - alpha) * g * g;
                *p -= lr * g / (v.sqrt() + eps);
            }
            k += 1;
        });
    }
}

/// Scale the gradients so their global L2 norm is at most `max_norm` (PyTorch's
/// `clip_grad_norm_`: factor `max_norm / (norm + 1e-6)` when below 1). Returns the norm before.
pub fn clip_grad_norm(net: &mut dyn Parameters, max_norm: F) -> F {
    let mut sq = 0.0f64;
    net.visit(&mut |_, g| sq += g.iter().map(|&x| x as f64 * x as f64).sum::<f64>());
    let norm = sq.sqrt() as F;
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        net.visit(&mut |_, g| g.iter_mut().for_each(|x| *x *= coef));
    }
    norm
}

/// `target = tau * online + (1 - tau) * target`, parameter by parameter.
pub fn soft_update(target: &mut dyn Parameters, online: &dyn Parameters, tau: F) {
    let mut src: Vec<F> = Vec::new();
    online.values(&mut |p| src.extend_from_slice(p));
    let mut at = 0;
    target.visit(&mut |p, _| {
        let n = p.len();
        for (t, &o) in p.iter_mut().zip(&src[at..at + n]) {
            *t = tau * o + (1.0 - tau) * *t;
        }
        at += n;
    });
}

/// `target = online`.
pub fn hard_update(target: &mut dyn Parameters, online: &dyn Parameters) {
    let mut src: Vec<Vec<F>> = Vec::new();
    online.values(&mut |p| src.push(p.to_vec()));
    let mut k = 0;
    target.visit(&mut |p, _| {
        p.copy_from_slice(&src[k]);
        k += 1;
    });
}

#[cfg(test)]
mod tests {
    use super::super::{Activation, Linear, Mlp};
    use super::*;
    use ndarray::{Array1, Array2};
    use rand::SeedableRng;

    #[test]
    fn adam_first_steps_by_hand() {
        // after one step every parameter moves by lr * sign(g) (m_hat / sqrt(v_hat) = sign g)
        let mut l = Linear::from_weights(Array2::from_elem((1, 2), 1.0), Array1::zeros(1));
        l.gw.assign(&Array2::from_shape_vec((1, 2), vec![0.5, -2.0]).unwrap());
        l.gb[0] = 0.0;
        let mut opt = Adam::new(0.1);
        opt.step(&mut l);
        assert!((l.w[[0, 0]] - 0.9).abs() < 1e-6 && (l.w[[0, 1]] - 1.1).abs() < 1e-6, "{:?}", l.w);
        assert_eq!(l.b[0], 0.0);
    }

    #[test]
    fn rmsprop_step_by_hand() {
        let mut l = Linear::from_weights(Array2::from_elem((1, 1), 1.0), Array1::zeros(1));
        l.gw[[0, 0]] = 2.0;
        let mut opt = RmsProp::new(0.01);
        opt.step(&mut l);
        // v = 0.01 * 4, step = 0.01 * 2 / 0.2
        assert!((l.w[[0, 0]] - 0.9).abs() < 1e-5, "{}", l.w[[0, 0]]);
    }

    #[test]
    fn clipping_and_target_updates() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(2);
        let mut a = Mlp::new(&[2, 3, 1], Activation::Relu, Activation::Identity, &mut rng);
        a.visit(&mut |_, g| g.fill(1.0));
        let n = a.n_parameters() as F;
        assert!((clip_grad_norm(&mut a, 1.0) - n.sqrt()).abs() < 1e-4);
        let mut sq = 0.0;
        a.visit(&mut |_, g| sq += g.iter().map(|x| x * x).sum::<F>());
        assert!((sq.sqrt() - 1.0).abs() < 1e-4);
        assert!(clip_grad_norm(&mut a, 10.0) < 10.0, "below the limit nothing changes");
        let b = Mlp::new(&[2, 3, 1], Activation::Relu, Activation::Identity, &mut rng);
        let mut t = a.clone();
        soft_update(&mut t, &b, 0.25);
        let expect = a.layers[0].w[[0, 0]] * 0.75 + b.layers[0].w[[0, 0]] * 0.25;
        assert!((t.layers[0].w[[0, 0]] - expect).abs() < 1e-6);
        hard_update(&mut t, &b);
        let (mut tv, mut bv) = (Vec::new(), Vec::new());
        t.values(&mut |p| tv.extend_from_slice(p));
        b.values(&mut |p| bv.extend_from_slice(p));
        assert_eq!(tv, bv);
    }

    #[test]
    fn a_small_regression_learns() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let mut net = Mlp::new(&[1, 16, 1], Activation::Tanh, Activation::Identity, &mut rng);
        let x = Array2::from_shape_fn((32, 1), |(i, _)| i as F / 16.0 - 1.0);
        let y = x.mapv(|v| v * v);
        let mut opt = Adam::new(0.01);
        let first = super::super::loss::mse(&net.forward(&x), &y).0;
        for _ in 0..500 {
            net.zero_grad();
            let c = net.forward_cached(&x);
            let (_, g) = super::super::loss::mse(&c.out, &y);
            net.backward(&c, &g);
            opt.step(&mut net);
        }
        let last = super::super::loss::mse(&net.forward(&x), &y).0;
        assert!(last < first / 10.0, "loss {first} -> {last}");
    }
}
