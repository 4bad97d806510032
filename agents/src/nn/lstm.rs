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

/// `e^x` without branches or calls, so that loops over slices of it vectorise (libm's `expf`
/// is a call per element): Cephes' `expf`, `x = n ln2 + r` with `|r| <= ln2 / 2`, a degree-5
/// polynomial for `e^r`, and `2^n` from the exponent bits. Inputs are clamped to
/// `[-87.3, 88.3]`, so the result is finite and normal; within 2 ulp of `expf` (a test checks).
#[inline(always)]
pub(crate) fn exp(x: F) -> F {
    const LOG2E: F = std::f32::consts::LOG2_E;
    // adding and removing 1.5 * 2^23 rounds to the nearest integer (SSE2 has no `round`)
    const ROUND: F = 12_582_912.0;
    let x = x.clamp(-87.3, 88.3);
    let n = (x * LOG2E + ROUND) - ROUND;
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let z = r * r;
    let p = ((((1.987_569_1e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r + 1.666_666_5e-1)
        * r
        + 0.5;
    let y = p * z + r + 1.0;
    y * F::from_bits(((n as i32 + 127) as u32) << 23)
}

#[inline(always)]
fn sigmoid(x: F) -> F {
    1.0 / (1.0 + exp(-x))
}

/// `tanh` through one [`exp`] (libm's `tanhf` is several times slower), with a series near 0
/// where the quotient would cancel: within 2e-7 of `tanh` everywhere. Both sides are computed
/// and one is selected, so loops of it vectorise.
#[inline(always)]
pub(crate) fn tanh(x: F) -> F {
    let a = x.abs();
    let a2 = a * a;
    let series = a * (1.0 - a2 * (1.0 / 3.0 - a2 * (2.0 / 15.0)));
    let quotient = 1.0 - 2.0 / (exp(2.0 * a) + 1.0);
    let t = if a < 0.04 { series } else { quotient };
    t.copysign(x)
}

/// The gate nonlinearities of one row of pre-activations `[i f g o]`, in place.
#[inline]
fn activate_gates(row: &mut [F], hd: usize) {
    let (ifg, o) = row.split_at_mut(3 * hd);
    let (i_f, g) = ifg.split_at_mut(2 * hd);
    i_f.iter_mut().for_each(|v| *v = sigmoid(*v));
    o.iter_mut().for_each(|v| *v = sigmoid(*v));
    g.iter_mut().for_each(|v| *v = tanh(*v));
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
        if !a.is_standard_layout() {
            a = a.as_standard_layout().into_owned();
        }
        let batch = a.nrows();
        let c_prev = s.c.as_standard_layout();
        let c_prev = c_prev.as_slice().expect("standard layout");
        let (mut c, mut tc, mut h) = (vec![0.0; batch * hd], vec![0.0; batch * hd], vec![0.0; batch * hd]);
        let rows = a.as_slice_mut().expect("standard layout").chunks_exact_mut(4 * hd);
        for (r, row) in rows.enumerate() {
            activate_gates(row, hd);
            let (i, rest) = row.split_at(hd);
            let (f, rest) = rest.split_at(hd);
            let (g, o) = rest.split_at(hd);
            let span = r * hd..(r + 1) * hd;
            let (c, tc, h, cp) = (&mut c[span.clone()], &mut tc[span.clone()], &mut h[span.clone()], &c_prev[span]);
            for k in 0..hd {
                c[k] = f[k] * cp[k] + i[k] * g[k];
                tc[k] = tanh(c[k]);
                h[k] = o[k] * tc[k];
            }
        }
        let shape = (batch, hd);
        let array = |v: Vec<F>| Array2::from_shape_vec(shape, v).expect("batch x hidden");
        (a, LstmState { h: array(h), c: array(c) }, array(tc))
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
            b_ih[j] + super::dot(wi, x) + b_hh[j] + super::dot(wh, h)
        }));
        activate_gates(scratch, hd);
        for k in 0..hd {
            let (i, f, gg, o) = (scratch[k], scratch[hd + k], scratch[2 * hd + k], scratch[3 * hd + k]);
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
        self.bptt(cache, g_out, true)
    }

    /// [`Lstm::backward_seq`] for inputs that need no gradient (a recognizer's observations):
    /// the weight gradients only, without the inputs' product.
    pub fn backward_seq_weights(&mut self, cache: &LstmCache, g_out: &[Array2<F>]) {
        self.bptt(cache, g_out, false);
    }

    fn bptt(&mut self, cache: &LstmCache, g_out: &[Array2<F>], want_dx: bool) -> Vec<Array2<F>> {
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
        if !want_dx {
            return Vec::new();
        }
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

    #[test]
    fn fast_exp_is_expf() {
        // relative error against f64's exp, over the range the gates see and beyond
        let mut worst = 0.0f64;
        for i in -870_000..=880_000 {
            let x = i as F * 1e-4;
            let exact = (x as f64).exp();
            worst = worst.max(((exp(x) as f64) - exact).abs() / exact);
        }
        assert!(worst < 2.5e-7, "{worst}");
        assert_eq!(exp(0.0), 1.0);
        assert!(exp(-1000.0) > 0.0 && exp(-1000.0) < 1e-37 && exp(1000.0).is_finite());
        assert!(exp(F::NAN).is_nan() || exp(F::NAN) > 0.0, "no panic on NaN");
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
