//! A multilayer perceptron: `Linear` layers with one hidden activation between them and an
//! output activation after the last (identity for Q-values, tanh for a DDPG actor).

use std::sync::Arc;

use ndarray::Array2;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::{Activation, Batch, Linear, Parameters, F};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    pub hidden: Activation,
    pub output: Activation,
}

/// What the backward pass needs: the network's input (shared, so that several networks fed the
/// same batch, such as QMIX's hypernetworks over the state, hold one copy), each hidden layer's
/// output, and the network's output. No pre-activation is kept: every [`Activation`]'s
/// derivative is written from its output.
#[derive(Debug, Clone, Default)]
pub struct MlpCache {
    input: Batch,
    /// The output of layer `k` for `k` below the last.
    hidden: Vec<Array2<F>>,
    /// The network's output.
    pub out: Array2<F>,
}

impl MlpCache {
    /// The input of layer `k > 0`.
    fn input_of(&self, k: usize) -> &Array2<F> {
        &self.hidden[k - 1]
    }

    /// The output of layer `k`.
    fn output_of(&self, k: usize) -> &Array2<F> {
        self.hidden.get(k).unwrap_or(&self.out)
    }
}

impl Mlp {
    /// `sizes = [in, hidden.., out]`.
    pub fn new<R: Rng + ?Sized>(sizes: &[usize], hidden: Activation, output: Activation, rng: &mut R) -> Self {
        assert!(sizes.len() >= 2, "an MLP needs an input and an output size");
        let layers = sizes.windows(2).map(|w| Linear::new(w[0], w[1], rng)).collect();
        Mlp { layers, hidden, output }
    }

    pub fn inputs(&self) -> usize {
        self.layers[0].inputs()
    }

    pub fn outputs(&self) -> usize {
        self.layers.last().expect("layers").outputs()
    }

    fn activation(&self, k: usize) -> Activation {
        if k + 1 == self.layers.len() {
            self.output
        } else {
            self.hidden
        }
    }

    /// Inference.
    pub fn forward(&self, x: &Array2<F>) -> Array2<F> {
        self.forward_from(self.layers[0].forward(x))
    }

    /// [`Mlp::forward`] on a [`Batch`] (its nonzeros found once for every network it feeds).
    pub fn forward_batch(&self, x: &Batch) -> Array2<F> {
        self.forward_from(self.layers[0].forward_batch(x))
    }

    /// The rest of the forward pass from the first layer's output.
    fn forward_from(&self, mut h: Array2<F>) -> Array2<F> {
        self.activation(0).apply(&mut h);
        for (k, l) in self.layers.iter().enumerate().skip(1) {
            h = l.forward(&h);
            self.activation(k).apply(&mut h);
        }
        h
    }

    /// The forward pass, keeping what [`Mlp::backward`] needs (a copy of `x`).
    pub fn forward_cached(&self, x: &Array2<F>) -> MlpCache {
        self.forward_cached_shared(Arc::new(x.clone()))
    }

    /// [`Mlp::forward_cached`] on an input the cache shares rather than copies.
    pub fn forward_cached_shared(&self, x: Arc<Array2<F>>) -> MlpCache {
        self.forward_cached_batch(&Batch::new(x))
    }

    /// [`Mlp::forward_cached`] on a [`Batch`], which the cache shares.
    pub fn forward_cached_batch(&self, x: &Batch) -> MlpCache {
        let mut hidden = Vec::with_capacity(self.layers.len() - 1);
        let mut h = self.layers[0].forward_batch(x);
        self.activation(0).apply(&mut h);
        for (k, l) in self.layers.iter().enumerate().skip(1) {
            let mut y = l.forward(&h);
            self.activation(k).apply(&mut y);
            hidden.push(std::mem::replace(&mut h, y));
        }
        MlpCache { input: x.clone(), hidden, out: h }
    }

    /// Add the parameter gradients for output gradient `gy`; return the input's gradient.
    pub fn backward(&mut self, cache: &MlpCache, gy: &Array2<F>) -> Array2<F> {
        let mut g = gy.clone();
        for k in (0..self.layers.len()).rev() {
            self.activation(k).backward(cache.output_of(k), &mut g);
            g = if k == 0 {
                self.layers[0].backward_batch(&cache.input, &g)
            } else {
                self.layers[k].backward(cache.input_of(k), &g)
            };
        }
        g
    }

    /// [`Mlp::backward`] for a network whose input is data: the same parameter gradients,
    /// without the input's gradient (the largest product for a wide one-hot input).
    pub fn backward_params(&mut self, cache: &MlpCache, gy: &Array2<F>) {
        let mut g = gy.clone();
        for k in (0..self.layers.len()).rev() {
            self.activation(k).backward(cache.output_of(k), &mut g);
            if k == 0 {
                self.layers[0].backward_params_batch(&cache.input, &g);
            } else {
                g = self.layers[k].backward(cache.input_of(k), &g);
            }
        }
    }

    /// The input's gradient for output gradient `gy`, leaving the parameter gradients alone
    /// (the DDPG actor's loss reaches the actor through the critic, whose weights it does not
    /// train): the same numbers as [`Mlp::backward`]'s return value.
    pub fn backward_input(&self, cache: &MlpCache, gy: &Array2<F>) -> Array2<F> {
        let mut g = gy.clone();
        for k in (0..self.layers.len()).rev() {
            self.activation(k).backward(cache.output_of(k), &mut g);
            g = g.dot(&self.layers[k].w);
        }
        g
    }

    /// Whether `other` has the same layer sizes (a checkpoint check).
    pub fn same_shape(&self, other: &Mlp) -> bool {
        self.layers.len() == other.layers.len()
            && self.layers.iter().zip(&other.layers).all(|(a, b)| a.w.dim() == b.w.dim() && a.b.dim() == b.b.dim())
    }

    /// `in-h1-..-out`, for error messages.
    pub fn shape_name(&self) -> String {
        let mut v = vec![self.inputs().to_string()];
        v.extend(self.layers.iter().map(|l| l.outputs().to_string()));
        v.join("-")
    }
}

impl Parameters for Mlp {
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        for l in &mut self.layers {
            l.visit(f);
        }
    }

    fn values(&self, f: &mut dyn FnMut(&[F])) {
        for l in &self.layers {
            l.values(f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::check::*;
    use super::*;
    use rand::SeedableRng;

    fn flat(m: &mut Mlp) -> Vec<F> {
        let mut v = Vec::new();
        m.visit(&mut |_, g| v.extend_from_slice(g));
        v
    }

    /// Two networks fed one sparse [`Batch`] (QMIX's hypernetworks on the state, a network
    /// and its target on the inputs) each get the numbers of their own per-call passes.
    #[test]
    fn a_shared_batch_gives_each_network_its_own_numbers() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(8);
        let nets = [
            Mlp::new(&[96, 8, 3], Activation::Relu, Activation::Identity, &mut rng),
            Mlp::new(&[96, 5, 2], Activation::Elu, Activation::Tanh, &mut rng),
        ];
        let mut x = Array2::zeros((48, 96));
        for r in 0..48 {
            x[[r, (r * 5) % 96]] = 1.0;
        }
        let b = Batch::new(Arc::new(x.clone()));
        assert!(b.is_sparse());
        for net in nets {
            assert_eq!(net.forward_batch(&b), net.forward(&x));
            let (mut p, mut q) = (net.clone(), net.clone());
            let (cp, cq) = (p.forward_cached_batch(&b), q.forward_cached(&x));
            assert_eq!(cp.out, cq.out);
            let gy = matrix(48, net.outputs(), 3);
            assert_eq!(p.backward(&cp, &gy), q.backward(&cq, &gy));
            p.backward_params(&cp, &gy);
            q.backward_params(&cq, &gy);
            assert_eq!(flat(&mut p), flat(&mut q));
        }
    }

    #[test]
    fn backward_matches_finite_differences_for_every_activation() {
        for (hidden, output) in [
            (Activation::Tanh, Activation::Identity),
            (Activation::Elu, Activation::Tanh),
            (Activation::Relu, Activation::Identity),
        ] {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
            let net = Mlp::new(&[4, 6, 5, 3], hidden, output, &mut rng);
            let x = matrix(5, 4, 1);
            let dir = matrix(5, 3, 2);
            let mut a = net.clone();
            let cache = a.forward_cached(&x);
            assert_eq!(cache.out, net.forward(&x));
            let gx = a.backward(&cache, &dir);
            assert_eq!(net.backward_input(&cache, &dir), gx, "backward_input is backward's dx");
            let mut b = net.clone();
            b.backward_params(&cache, &dir);
            assert_eq!(flat(&mut b), flat(&mut a), "backward_params is backward's parameter part");
            // a smaller step for ReLU, whose kink a wide step may straddle
            let h = if hidden == Activation::Relu { 1e-3 } else { 1e-2 };
            let num = numeric_grad(&x, h, |x| dot(&net.forward(x), &dir));
            assert_close(gx.as_slice().unwrap(), num.as_slice().unwrap(), 3e-3, &format!("{hidden:?} dx"));
            // every weight of the first layer (the longest chain)
            let num_w = numeric_grad(&net.layers[0].w, h, |w| {
                let mut n = net.clone();
                n.layers[0].w = w.clone();
                dot(&n.forward(&x), &dir)
            });
            let gw = flat(&mut a);
            assert_close(&gw[..num_w.len()], num_w.as_slice().unwrap(), 3e-3, &format!("{hidden:?} dW0"));
        }
    }
}
