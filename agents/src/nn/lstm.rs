//! Recurrent layers as in PyTorch: [`Lstm`] (one layer, gates in PyTorch's order i, f, g, o)
//! with backpropagation through time, and [`GruCell`] (gates r, z, n) for one step.
//!
//! LSTM: `[i f g o] = x W_ih^T + b_ih + h W_hh^T + b_hh`, `i, f, o = sigmoid`, `g = tanh`,
//! `c' = f c + i g`, `h' = o tanh(c')`.
//! GRU: `r, z = sigmoid(x W_i{r,z}^T + b_i{r,z} + h W_h{r,z}^T + b_h{r,z})`,
//! `n = tanh(x W_in^T + b_in + r (h W_hn^T + b_hn))`, `h' = (1 - z) n + z h`.

use ndarray::{s, Array1, Array2, Axis, Zip};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::linear::uniform;
use super::{Parameters, F};

fn sigmoid(x: F) -> F {
    1.0 / (1.0 + (-x).exp())
}

/// `tanh` through one `exp` (libm's `tanhf` is several times slower), with a series near 0
/// where the quotient would cancel: within 2e-7 of `tanh` everywhere.
pub(crate) fn tanh(x: F) -> F {
    let a = x.abs();
    if a < 0.04 {
        let x2 = x * x;
        return x * (1.0 - x2 * (1.0 / 3.0 - x2 * (2.0 / 15.0)));
    }
    if a > 9.0 {
        return x.signum();
    }
    let t = 1.0 - 2.0 / ((2.0 * a).exp() + 1.0);
    t.copysign(x)
}

/// The weights of a recurrent layer with `k` gates: `w_ih (k H, in)`, `w_hh (k H, H)`, biases.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Gates {
    w_ih: Array2<F>,
    w_hh: Array2<F>,
    b_ih: Array1<F>,
    b_hh: Array1<F>,
    #[serde(skip)]
    g_w_ih: Array2<F>,
    #[serde(skip)]
    g_w_hh: Array2<F>,
    #[serde(skip)]
    g_b_ih: Array1<F>,
    #[serde(skip)]
    g_b_hh: Array1<F>,
}

impl Gates {
    /// PyTorch's default: every weight and bias `U(-1/sqrt(H), 1/sqrt(H))`.
    fn new<R: Rng + ?Sized>(k: usize, inputs: usize, hidden: usize, rng: &mut R) -> Self {
        let bound = 1.0 / (hidden.max(1) as F).sqrt();
        let w_ih = uniform(rng, (k * hidden, inputs), bound);
        let w_hh = uniform(rng, (k * hidden, hidden), bound);
        let b_ih = uniform(rng, (1, k * hidden), bound).into_shape_with_order(k * hidden).expect("a row");
        let b_hh = uniform(rng, (1, k * hidden), bound).into_shape_with_order(k * hidden).expect("a row");
        Self::from_weights(w_ih, w_hh, b_ih, b_hh)
    }

    fn from_weights(w_ih: Array2<F>, w_hh: Array2<F>, b_ih: Array1<F>, b_hh: Array1<F>) -> Self {
        let mut g = Gates {
            w_ih,
            w_hh,
            b_ih,
            b_hh,
            g_w_ih: Array2::zeros((0, 0)),
            g_w_hh: Array2::zeros((0, 0)),
            g_b_ih: Array1::zeros(0),
            g_b_hh: Array1::zeros(0),
        };
        g.ensure_grads();
        g
    }

    fn ensure_grads(&mut self) {
        if self.g_w_ih.raw_dim() != self.w_ih.raw_dim() {
            self.g_w_ih = Array2::zeros(self.w_ih.raw_dim());
            self.g_w_hh = Array2::zeros(self.w_hh.raw_dim());
            self.g_b_ih = Array1::zeros(self.b_ih.raw_dim());
            self.g_b_hh = Array1::zeros(self.b_hh.raw_dim());
        }
    }

    fn input_part(&self, x: &Array2<F>) -> Array2<F> {
        let mut a = x.dot(&self.w_ih.t());
        a += &self.b_ih;
        a
    }

    fn hidden_part(&self, h: &Array2<F>) -> Array2<F> {
        let mut a = h.dot(&self.w_hh.t());
        a += &self.b_hh;
        a
    }

    /// Add the weight gradients for pre-activation gradients `gi` (input side) and `gh`
    /// (hidden side); return `(dx, dh)`.
    fn backward(&mut self, x: &Array2<F>, h: &Array2<F>, gi: &Array2<F>, gh: &Array2<F>) -> (Array2<F>, Array2<F>) {
        self.ensure_grads();
        self.g_w_ih += &gi.t().dot(x);
        self.g_b_ih += &gi.sum_axis(Axis(0));
        self.g_w_hh += &gh.t().dot(h);
        self.g_b_hh += &gh.sum_axis(Axis(0));
        (gi.dot(&self.w_ih), gh.dot(&self.w_hh))
    }

    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        self.ensure_grads();
        f(self.w_ih.as_slice_mut().expect("layout"), self.g_w_ih.as_slice_mut().expect("layout"));
        f(self.w_hh.as_slice_mut().expect("layout"), self.g_w_hh.as_slice_mut().expect("layout"));
        f(self.b_ih.as_slice_mut().expect("layout"), self.g_b_ih.as_slice_mut().expect("layout"));
        f(self.b_hh.as_slice_mut().expect("layout"), self.g_b_hh.as_slice_mut().expect("layout"));
    }

    fn values(&self, f: &mut dyn FnMut(&[F])) {
        f(self.w_ih.as_slice().expect("layout"));
        f(self.w_hh.as_slice().expect("layout"));
        f(self.b_ih.as_slice().expect("layout"));
        f(self.b_hh.as_slice().expect("layout"));
    }
}

/// One LSTM layer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lstm {
    gates: Gates,
    pub hidden: usize,
}

/// `(h, c)`, each `(batch, hidden)`.
#[derive(Debug, Clone, PartialEq)]
pub struct LstmState {
    pub h: Array2<F>,
    pub c: Array2<F>,
}

impl LstmState {
    pub fn zeros(batch: usize, hidden: usize) -> Self {
        LstmState { h: Array2::zeros((batch, hidden)), c: Array2::zeros((batch, hidden)) }
    }
}

/// What BPTT needs from a forward pass over a sequence.
#[derive(Debug, Clone)]
pub struct LstmCache {
    /// The inputs of every step, stacked: `(T batch, in)`.
    x_all: Array2<F>,
    /// `states[t]` is the state before step `t` (`states[0]` the initial one).
    states: Vec<LstmState>,
    /// Gate activations `[i f g o]` of each step, `(batch, 4 H)`.
    acts: Vec<Array2<F>>,
    /// `tanh(c_t)` of each step.
    tcs: Vec<Array2<F>>,
    /// The outputs `h_1 .. h_T`.
    pub outputs: Vec<Array2<F>>,
}

impl Lstm {
    pub fn new<R: Rng + ?Sized>(inputs: usize, hidden: usize, rng: &mut R) -> Self {
        Lstm { gates: Gates::new(4, inputs, hidden, rng), hidden }
    }

    /// From PyTorch's `weight_ih_l0`, `weight_hh_l0`, `bias_ih_l0`, `bias_hh_l0`.
    pub fn from_weights(w_ih: Array2<F>, w_hh: Array2<F>, b_ih: Array1<F>, b_hh: Array1<F>) -> Self {
        let hidden = w_hh.ncols();
        Lstm { gates: Gates::from_weights(w_ih, w_hh, b_ih, b_hh), hidden }
    }

    pub fn inputs(&self) -> usize {
        self.gates.w_ih.ncols()
    }

    /// One step from the input side's pre-activation `a` (`x W_ih^T + b_ih`): the gate
    /// activations, the next state and `tanh(c')`.
    fn cell(&self, mut a: Array2<F>, s: &LstmState) -> (Array2<F>, LstmState, Array2<F>) {
        let hd = self.hidden;
        ndarray::linalg::general_mat_mul(1.0, &s.h, &self.gates.w_hh.t(), 1.0, &mut a);
        a += &self.gates.b_hh;
        for (k, mut col) in a.axis_chunks_iter_mut(Axis(1), hd).enumerate() {
            if k == 2 {
                col.mapv_inplace(tanh);
            } else {
                col.mapv_inplace(sigmoid);
            }
        }
        let (i, f, g, o) = (
            a.slice(s![.., ..hd]),
            a.slice(s![.., hd..2 * hd]),
            a.slice(s![.., 2 * hd..3 * hd]),
            a.slice(s![.., 3 * hd..]),
        );
        let c = Zip::from(&f).and(&s.c).and(&i).and(&g).map_collect(|&f, &c, &i, &g| f * c + i * g);
        let tc = c.mapv(tanh);
        let h = &o * &tc;
        (a, LstmState { h, c }, tc)
    }

    /// One step for inference.
    pub fn step(&self, x: &Array2<F>, s: &LstmState) -> LstmState {
        self.cell(self.gates.input_part(x), s).1
    }

    /// One step of one sequence, in place: `h`, `c` (`hidden` each) from input `x`, with
    /// `scratch` for the `4 hidden` pre-activations. Plain loops: for a batch of one they are
    /// several times faster than the matrix products of [`Lstm::step`] (the same formulas; the
    /// sums are taken in another order, so the last bits may differ).
    pub fn step_one(&self, x: &[F], h: &mut [F], c: &mut [F], scratch: &mut Vec<F>) {
        let hd = self.hidden;
        let g = &self.gates;
        let (w_ih, w_hh) = (g.w_ih.as_slice().expect("layout"), g.w_hh.as_slice().expect("layout"));
        let (b_ih, b_hh) = (g.b_ih.as_slice().expect("layout"), g.b_hh.as_slice().expect("layout"));
        let n_in = x.len();
        scratch.clear();
        scratch.extend((0..4 * hd).map(|j| {
            let wi = &w_ih[j * n_in..(j + 1) * n_in];
            let wh = &w_hh[j * hd..(j + 1) * hd];
            let xi: F = wi.iter().zip(x).map(|(w, v)| w * v).sum();
            let hh: F = wh.iter().zip(h.iter()).map(|(w, v)| w * v).sum();
            b_ih[j] + xi + b_hh[j] + hh
        }));
        for k in 0..hd {
            let i = sigmoid(scratch[k]);
            let f = sigmoid(scratch[hd + k]);
            let gg = tanh(scratch[2 * hd + k]);
            let o = sigmoid(scratch[3 * hd + k]);
            c[k] = f * c[k] + i * gg;
            h[k] = o * tanh(c[k]);
        }
    }

    /// Run over `xs` (each `(batch, in)`) from state `s0`, keeping what BPTT needs. The input
    /// side of every step is one matrix product over the whole sequence.
    pub fn forward_seq(&self, xs: &[Array2<F>], s0: LstmState) -> LstmCache {
        let batch = s0.h.nrows();
        let views: Vec<_> = xs.iter().map(|x| x.view()).collect();
        let x_all = ndarray::concatenate(Axis(0), &views).expect("steps of one batch size");
        let pre = self.gates.input_part(&x_all);
        let mut cache = LstmCache {
            x_all,
            states: vec![s0],
            acts: Vec::with_capacity(xs.len()),
            tcs: Vec::with_capacity(xs.len()),
            outputs: Vec::with_capacity(xs.len()),
        };
        for t in 0..xs.len() {
            let a = pre.slice(s![t * batch..(t + 1) * batch, ..]).to_owned();
            let (a, s, tc) = self.cell(a, cache.states.last().expect("a state"));
            cache.outputs.push(s.h.clone());
            cache.acts.push(a);
            cache.tcs.push(tc);
            cache.states.push(s);
        }
        cache
    }

    /// Backpropagation through time: `g_out[t]` is the loss's gradient of output `h_{t+1}`.
    /// Adds the weight gradients; returns the inputs' gradients.
    pub fn backward_seq(&mut self, cache: &LstmCache, g_out: &[Array2<F>]) -> Vec<Array2<F>> {
        let hd = self.hidden;
        let t_len = cache.acts.len();
        let batch = cache.states[0].h.nrows();
        let mut dh = Array2::<F>::zeros((batch, hd));
        let mut dc = Array2::<F>::zeros((batch, hd));
        // the gates' pre-activation gradients of every step, stacked like the inputs
        let mut da_all = Array2::<F>::zeros((t_len * batch, 4 * hd));
        for t in (0..t_len).rev() {
            dh += &g_out[t];
            let a = &cache.acts[t];
            let prev = &cache.states[t];
            let tc = &cache.tcs[t];
            let (i, f, g, o) = (
                a.slice(s![.., ..hd]),
                a.slice(s![.., hd..2 * hd]),
                a.slice(s![.., 2 * hd..3 * hd]),
                a.slice(s![.., 3 * hd..]),
            );
            // dc_t = dc_{t+1} f_{t+1} (carried in dc) + dh o (1 - tanh^2 c)
            Zip::from(&mut dc).and(&dh).and(&o).and(tc).for_each(|dc, &dh, &o, &tc| *dc += dh * o * (1.0 - tc * tc));
            let mut da = da_all.slice_mut(s![t * batch..(t + 1) * batch, ..]);
            Zip::from(da.slice_mut(s![.., ..hd]))
                .and(&dc)
                .and(&g)
                .and(&i)
                .for_each(|d, &dc, &g, &i| *d = dc * g * i * (1.0 - i));
            Zip::from(da.slice_mut(s![.., hd..2 * hd]))
                .and(&dc)
                .and(&prev.c)
                .and(&f)
                .for_each(|d, &dc, &c, &f| *d = dc * c * f * (1.0 - f));
            Zip::from(da.slice_mut(s![.., 2 * hd..3 * hd]))
                .and(&dc)
                .and(&i)
                .and(&g)
                .for_each(|d, &dc, &i, &g| *d = dc * i * (1.0 - g * g));
            Zip::from(da.slice_mut(s![.., 3 * hd..]))
                .and(&dh)
                .and(tc)
                .and(&o)
                .for_each(|d, &dh, &tc, &o| *d = dh * tc * o * (1.0 - o));
            dh = da.dot(&self.gates.w_hh);
            Zip::from(&mut dc).and(&f).for_each(|dc, &f| *dc *= f);
        }
        // the weights' gradients and the inputs' gradients, one product each over all steps
        let h_views: Vec<_> = cache.states[..t_len].iter().map(|s| s.h.view()).collect();
        let h_all = ndarray::concatenate(Axis(0), &h_views).expect("states of one batch size");
        let gates = &mut self.gates;
        gates.ensure_grads();
        ndarray::linalg::general_mat_mul(1.0, &da_all.t(), &cache.x_all, 1.0, &mut gates.g_w_ih);
        ndarray::linalg::general_mat_mul(1.0, &da_all.t(), &h_all, 1.0, &mut gates.g_w_hh);
        let db = da_all.sum_axis(Axis(0));
        gates.g_b_ih += &db;
        gates.g_b_hh += &db;
        let dx_all = da_all.dot(&gates.w_ih);
        (0..t_len).map(|t| dx_all.slice(s![t * batch..(t + 1) * batch, ..]).to_owned()).collect()
    }
}

impl Parameters for Lstm {
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        self.gates.visit(f)
    }
    fn values(&self, f: &mut dyn FnMut(&[F])) {
        self.gates.values(f)
    }
}

/// A GRU cell (PyTorch's `nn.GRUCell`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GruCell {
    gates: Gates,
    pub hidden: usize,
}

/// What the backward pass of one GRU step needs.
#[derive(Debug, Clone)]
pub struct GruCache {
    x: Array2<F>,
    h: Array2<F>,
    /// `r, z, n`, each `(batch, H)`.
    r: Array2<F>,
    z: Array2<F>,
    n: Array2<F>,
    /// `h W_hn^T + b_hn`.
    hn: Array2<F>,
    pub out: Array2<F>,
}

impl GruCell {
    pub fn new<R: Rng + ?Sized>(inputs: usize, hidden: usize, rng: &mut R) -> Self {
        GruCell { gates: Gates::new(3, inputs, hidden, rng), hidden }
    }

    pub fn from_weights(w_ih: Array2<F>, w_hh: Array2<F>, b_ih: Array1<F>, b_hh: Array1<F>) -> Self {
        let hidden = w_hh.ncols();
        GruCell { gates: Gates::from_weights(w_ih, w_hh, b_ih, b_hh), hidden }
    }

    pub fn forward_cached(&self, x: &Array2<F>, h: &Array2<F>) -> GruCache {
        let hd = self.hidden;
        let ai = self.gates.input_part(x);
        let ah = self.gates.hidden_part(h);
        let r = (&ai.slice(s![.., ..hd]) + &ah.slice(s![.., ..hd])).mapv(sigmoid);
        let z = (&ai.slice(s![.., hd..2 * hd]) + &ah.slice(s![.., hd..2 * hd])).mapv(sigmoid);
        let hn = ah.slice(s![.., 2 * hd..]).to_owned();
        let n = (&ai.slice(s![.., 2 * hd..]) + &(&r * &hn)).mapv(tanh);
        let out = &(&n * &z.mapv(|z| 1.0 - z)) + &(&z * h);
        GruCache { x: x.clone(), h: h.clone(), r, z, n, hn, out }
    }

    pub fn forward(&self, x: &Array2<F>, h: &Array2<F>) -> Array2<F> {
        self.forward_cached(x, h).out
    }

    /// Add the weight gradients for output gradient `g`; return `(dx, dh)`.
    pub fn backward(&mut self, c: &GruCache, g: &Array2<F>) -> (Array2<F>, Array2<F>) {
        let hd = self.hidden;
        let batch = g.nrows();
        let mut gi = Array2::<F>::zeros((batch, 3 * hd));
        let mut gh = Array2::<F>::zeros((batch, 3 * hd));
        // pre-activation of n, then r and z
        let dan = Zip::from(g).and(&c.z).and(&c.n).map_collect(|&g, &z, &n| g * (1.0 - z) * (1.0 - n * n));
        Zip::from(gi.slice_mut(s![.., ..hd]))
            .and(&dan)
            .and(&c.hn)
            .and(&c.r)
            .for_each(|d, &dan, &hn, &r| *d = dan * hn * r * (1.0 - r));
        Zip::from(gi.slice_mut(s![.., hd..2 * hd]))
            .and(g)
            .and(&c.h)
            .and(&c.n)
            .and(&c.z)
            .for_each(|d, &g, &h, &n, &z| *d = g * (h - n) * z * (1.0 - z));
        gi.slice_mut(s![.., 2 * hd..]).assign(&dan);
        gh.slice_mut(s![.., ..2 * hd]).assign(&gi.slice(s![.., ..2 * hd]));
        Zip::from(gh.slice_mut(s![.., 2 * hd..])).and(&dan).and(&c.r).for_each(|d, &dan, &r| *d = dan * r);
        let (dx, mut dh) = self.gates.backward(&c.x, &c.h, &gi, &gh);
        dh += &(g * &c.z);
        (dx, dh)
    }
}

impl Parameters for GruCell {
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        self.gates.visit(f)
    }
    fn values(&self, f: &mut dyn FnMut(&[F])) {
        self.gates.values(f)
    }
}

#[cfg(test)]
mod tests {
    use super::super::check::*;
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn step_one_is_step() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let l = Lstm::new(3, 5, &mut rng);
        let x = [0.3, -1.2, 0.7];
        let mut s = LstmState::zeros(1, 5);
        let (mut h, mut c, mut scratch) = (vec![0.0; 5], vec![0.0; 5], Vec::new());
        for _ in 0..4 {
            s = l.step(&Array2::from_shape_vec((1, 3), x.to_vec()).unwrap(), &s);
            l.step_one(&x, &mut h, &mut c, &mut scratch);
        }
        for k in 0..5 {
            assert!((s.h[[0, k]] - h[k]).abs() < 1e-6 && (s.c[[0, k]] - c[k]).abs() < 1e-6, "{k}");
        }
    }

    #[test]
    fn fast_tanh_is_tanh() {
        let mut worst: F = 0.0;
        for i in -200_000..=200_000 {
            let x = i as F * 1e-4;
            worst = worst.max((tanh(x) - x.tanh()).abs());
        }
        assert!(worst < 2e-7, "{worst}");
        assert_eq!((tanh(30.0), tanh(-30.0), tanh(0.0)), (1.0, -1.0, 0.0));
    }

    fn seq_loss(l: &Lstm, xs: &[Array2<F>], dirs: &[Array2<F>]) -> f64 {
        let c = l.forward_seq(xs, LstmState::zeros(xs[0].nrows(), l.hidden));
        c.outputs.iter().zip(dirs).map(|(o, d)| dot(o, d)).sum()
    }

    #[test]
    fn lstm_bptt_matches_finite_differences() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let l = Lstm::new(3, 4, &mut rng);
        let xs: Vec<_> = (0..5).map(|t| matrix(2, 3, t)).collect();
        let dirs: Vec<_> = (0..5).map(|t| matrix(2, 4, 10 + t)).collect();
        let mut a = l.clone();
        let cache = a.forward_seq(&xs, LstmState::zeros(2, 4));
        assert_eq!(cache.outputs.last().unwrap(), &{
            let mut s = LstmState::zeros(2, 4);
            for x in &xs {
                s = l.step(x, &s);
            }
            s.h
        });
        let dxs = a.backward_seq(&cache, &dirs);
        for t in [0, 2, 4] {
            let num = numeric_grad(&xs[t], 1e-2, |x| {
                let mut v = xs.clone();
                v[t] = x.clone();
                seq_loss(&l, &v, &dirs)
            });
            assert_close(dxs[t].as_slice().unwrap(), num.as_slice().unwrap(), 3e-3, &format!("dx[{t}]"));
        }
        for (name, get) in [
            ("w_ih", (|g: &Gates| g.w_ih.clone()) as fn(&Gates) -> Array2<F>),
            ("w_hh", |g: &Gates| g.w_hh.clone()),
            ("b_hh", |g: &Gates| g.b_hh.clone().insert_axis(Axis(0))),
        ] {
            let num = numeric_grad(&get(&l.gates), 1e-2, |w| {
                let mut m = l.clone();
                match name {
                    "w_ih" => m.gates.w_ih = w.clone(),
                    "w_hh" => m.gates.w_hh = w.clone(),
                    _ => m.gates.b_hh = w.row(0).to_owned(),
                }
                seq_loss(&m, &xs, &dirs)
            });
            let got = match name {
                "w_ih" => a.gates.g_w_ih.clone(),
                "w_hh" => a.gates.g_w_hh.clone(),
                _ => a.gates.g_b_hh.clone().insert_axis(Axis(0)),
            };
            assert_close(got.as_slice().unwrap(), num.as_slice().unwrap(), 3e-3, name);
        }
    }

    #[test]
    fn gru_backward_matches_finite_differences() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let cell = GruCell::new(3, 4, &mut rng);
        let (x, h, dir) = (matrix(2, 3, 1), matrix(2, 4, 2), matrix(2, 4, 3));
        let mut a = cell.clone();
        let c = a.forward_cached(&x, &h);
        let (dx, dh) = a.backward(&c, &dir);
        let num_x = numeric_grad(&x, 1e-2, |x| dot(&cell.forward(x, &h), &dir));
        assert_close(dx.as_slice().unwrap(), num_x.as_slice().unwrap(), 3e-3, "dx");
        let num_h = numeric_grad(&h, 1e-2, |h| dot(&cell.forward(&x, h), &dir));
        assert_close(dh.as_slice().unwrap(), num_h.as_slice().unwrap(), 3e-3, "dh");
        let num_w = numeric_grad(&cell.gates.w_hh, 1e-2, |w| {
            let mut m = cell.clone();
            m.gates.w_hh = w.clone();
            dot(&m.forward(&x, &h), &dir)
        });
        assert_close(a.gates.g_w_hh.as_slice().unwrap(), num_w.as_slice().unwrap(), 3e-3, "dW_hh");
        let num_b = numeric_grad(&cell.gates.b_ih.clone().insert_axis(Axis(0)), 1e-2, |b| {
            let mut m = cell.clone();
            m.gates.b_ih = b.row(0).to_owned();
            dot(&m.forward(&x, &h), &dir)
        });
        assert_close(a.gates.g_b_ih.as_slice().unwrap(), num_b.as_slice().unwrap(), 3e-3, "db_ih");
    }
}
