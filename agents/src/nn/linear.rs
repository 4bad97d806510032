//! `y = x W^T + b`, PyTorch's `nn.Linear`.

use std::sync::Arc;

use ndarray::{Array1, Array2, Axis};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::optim::Parameters;
use super::F;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Linear {
    /// `(out, in)`.
    pub w: Array2<F>,
    pub b: Array1<F>,
    #[serde(skip)]
    pub gw: Array2<F>,
    #[serde(skip)]
    pub gb: Array1<F>,
}

/// At most one entry in 16 is nonzero: the one-hot inputs of the maze (its cells, goal and
/// agent id) through the first layer, where a dense product spent most of a baseline's time
/// multiplying zeros.
fn is_sparse(x: &Array2<F>) -> bool {
    // the first rows decide (either path gives the same numbers; this only picks the faster)
    let head = x.slice(ndarray::s![..x.nrows().min(8), ..]);
    // and enough rows to pay for the transposed copy of W the sparse product reads
    x.nrows() >= 32 && x.ncols() >= 64 && head.iter().filter(|&&v| v != 0.0).count() * 16 <= head.len()
}

/// `f(k, x[k])` for every nonzero entry of `x`, in order: a bit mask of the nonzero lanes of
/// each block of 16 (a comparison that vectorises), then its set bits.
#[inline]
fn for_nonzero(x: &[F], mut f: impl FnMut(usize, F)) {
    for (c, block) in x.chunks(16).enumerate() {
        let mut mask = block.iter().enumerate().fold(0u32, |m, (j, &v)| m | (((v != 0.0) as u32) << j));
        while mask != 0 {
            let j = mask.trailing_zeros() as usize;
            f(c * 16 + j, block[j]);
            mask &= mask - 1;
        }
    }
}

/// The nonzeros of a sparse matrix, row by row, in column order (the order of
/// [`for_nonzero`], so a product over them adds in the same order as a scan of the row).
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct SparseRows {
    /// Row `r`'s entries are `idx[starts[r]..starts[r + 1]]`, with their values in `val`.
    starts: Vec<usize>,
    idx: Vec<u32>,
    val: Vec<F>,
}

impl SparseRows {
    pub fn of(x: &Array2<F>) -> Self {
        let x = x.as_standard_layout();
        let mut m = SparseRows { starts: Vec::with_capacity(x.nrows() + 1), ..Default::default() };
        m.starts.push(0);
        // room for four nonzeros a row (the maze's inputs have two to five) before growing
        m.idx.reserve(4 * x.nrows());
        m.val.reserve(4 * x.nrows());
        if x.ncols() > 0 {
            for row in x.as_slice().expect("standard layout").chunks_exact(x.ncols()) {
                for_nonzero(row, |k, v| {
                    m.idx.push(k as u32);
                    m.val.push(v);
                });
                m.starts.push(m.idx.len());
            }
        } else {
            m.starts.resize(x.nrows() + 1, 0);
        }
        m
    }

    /// Row `r`'s (column, value) pairs.
    #[inline]
    pub fn row(&self, r: usize) -> impl Iterator<Item = (&u32, &F)> {
        let (a, b) = (self.starts[r], self.starts[r + 1]);
        self.idx[a..b].iter().zip(&self.val[a..b])
    }
}

/// A batch fed to one or several layers (QMIX's hypernetworks all read the state; a network
/// and its target read the same inputs): the matrix, shared, and if it is sparse its nonzeros,
/// found once for every product and weight gradient that reads it rather than once per layer.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    x: Arc<Array2<F>>,
    nz: Option<Arc<SparseRows>>,
}

impl Batch {
    pub fn new(x: Arc<Array2<F>>) -> Self {
        let nz = is_sparse(&x).then(|| Arc::new(SparseRows::of(&x)));
        Batch { x, nz }
    }

    pub fn matrix(&self) -> &Array2<F> {
        &self.x
    }

    pub fn is_sparse(&self) -> bool {
        self.nz.is_some()
    }
}

/// Where a sparse product finds its nonzeros: a scan of the rows (one use of the matrix) or a
/// [`SparseRows`] found before (a [`Batch`] read by several products). Both give them in
/// column order, so the products add in the same order and give the same bits.
enum Nonzeros<'a> {
    Scan { x: &'a [F], cols: usize },
    Rows(&'a SparseRows),
}

/// `f` of a one-use matrix's nonzeros: a scan of its rows when it is sparse, else `None` (the
/// dense product).
fn scanned<R>(x: &Array2<F>, f: impl FnOnce(Option<Nonzeros>) -> R) -> R {
    if !is_sparse(x) {
        return f(None);
    }
    let std = x.as_standard_layout();
    f(Some(Nonzeros::Scan { x: std.as_slice().expect("standard layout"), cols: x.ncols() }))
}

impl Nonzeros<'_> {
    #[inline]
    fn row(&self, r: usize, mut f: impl FnMut(usize, F)) {
        match self {
            Nonzeros::Scan { x, cols } => for_nonzero(&x[r * cols..(r + 1) * cols], f),
            Nonzeros::Rows(nz) => nz.row(r).for_each(|(&k, &v)| f(k as usize, v)),
        }
    }
}

/// `U(-bound, bound)` entries from `rng`.
pub(crate) fn uniform<R: Rng + ?Sized>(rng: &mut R, shape: (usize, usize), bound: F) -> Array2<F> {
    Array2::from_shape_simple_fn(shape, || rng.random_range(-bound..=bound))
}

impl Linear {
    /// PyTorch's default: weights by `kaiming_uniform_(a = sqrt(5))` and biases alike, which is
    /// `U(-1/sqrt(in), 1/sqrt(in))` for both.
    pub fn new<R: Rng + ?Sized>(inputs: usize, outputs: usize, rng: &mut R) -> Self {
        let bound = 1.0 / (inputs.max(1) as F).sqrt();
        let w = uniform(rng, (outputs, inputs), bound);
        let b = uniform(rng, (1, outputs), bound).into_shape_with_order(outputs).expect("a row");
        Self::from_weights(w, b)
    }

    pub fn from_weights(w: Array2<F>, b: Array1<F>) -> Self {
        let (gw, gb) = (Array2::zeros(w.raw_dim()), Array1::zeros(b.raw_dim()));
        Linear { w, b, gw, gb }
    }

    pub fn inputs(&self) -> usize {
        self.w.ncols()
    }

    pub fn outputs(&self) -> usize {
        self.w.nrows()
    }

    pub fn forward(&self, x: &Array2<F>) -> Array2<F> {
        scanned(x, |nz| self.forward_with(x, nz))
    }

    /// [`Linear::forward`] on a [`Batch`], whose nonzeros (if sparse) were found once for every
    /// layer it feeds.
    pub fn forward_batch(&self, x: &Batch) -> Array2<F> {
        self.forward_with(&x.x, x.nz.as_deref().map(Nonzeros::Rows))
    }

    fn forward_with(&self, x: &Array2<F>, nz: Option<Nonzeros>) -> Array2<F> {
        let mut y = if let Some(nz) = nz {
            // one-hot inputs (the maze's cells): only the columns of W the row switches on,
            // read as rows of W^T
            let o = self.outputs();
            let wt = self.w.t().as_standard_layout().into_owned();
            let wt = wt.as_slice().expect("standard layout");
            let mut y = Array2::zeros((x.nrows(), o));
            let ys = y.as_slice_mut().expect("standard layout");
            for (r, yr) in ys.chunks_exact_mut(o).enumerate() {
                nz.row(r, |k, v| {
                    for (a, &w) in yr.iter_mut().zip(&wt[k * o..(k + 1) * o]) {
                        *a += v * w;
                    }
                });
            }
            y
        } else {
            x.dot(&self.w.t())
        };
        y += &self.b;
        y
    }

    /// `gW += gy^T x`, skipping the zeros of a sparse `x` (its nonzeros `nz`).
    fn add_weight_grad(&mut self, x: &Array2<F>, nz: Option<Nonzeros>, gy: &Array2<F>) {
        if let Some(nz) = nz {
            // accumulate into rows of gW^T (contiguous), then add it to gW once
            let o = self.outputs();
            let mut gwt = Array2::<F>::zeros((self.inputs(), o));
            let g = gwt.as_slice_mut().expect("standard layout");
            let gy = gy.as_standard_layout();
            for (r, gr) in gy.as_slice().expect("standard layout").chunks_exact(o).enumerate() {
                nz.row(r, |k, v| {
                    for (a, &d) in g[k * o..(k + 1) * o].iter_mut().zip(gr) {
                        *a += v * d;
                    }
                });
            }
            self.gw += &gwt.t();
        } else {
            ndarray::linalg::general_mat_mul(1.0, &gy.t(), x, 1.0, &mut self.gw);
        }
    }

    fn add_grads(&mut self, x: &Array2<F>, nz: Option<Nonzeros>, gy: &Array2<F>) {
        self.ensure_grads();
        self.add_weight_grad(x, nz, gy);
        for row in gy.axis_iter(Axis(0)) {
            self.gb += &row;
        }
    }

    /// Add `dL/dW`, `dL/db` for input `x` and output gradient `gy`; return `dL/dx`.
    pub fn backward(&mut self, x: &Array2<F>, gy: &Array2<F>) -> Array2<F> {
        self.backward_params(x, gy);
        gy.dot(&self.w)
    }

    /// [`Linear::backward`] on a [`Batch`].
    pub fn backward_batch(&mut self, x: &Batch, gy: &Array2<F>) -> Array2<F> {
        self.backward_params_batch(x, gy);
        gy.dot(&self.w)
    }

    /// [`Linear::backward`] without the input's gradient (a network's first layer, whose input
    /// is data): the same parameter gradients, one matrix product fewer.
    pub fn backward_params(&mut self, x: &Array2<F>, gy: &Array2<F>) {
        scanned(x, |nz| self.add_grads(x, nz, gy))
    }

    /// [`Linear::backward_params`] on a [`Batch`].
    pub fn backward_params_batch(&mut self, x: &Batch, gy: &Array2<F>) {
        self.add_grads(&x.x, x.nz.as_deref().map(Nonzeros::Rows), gy);
    }

    /// Gradients are not checkpointed; a restored layer gets zeroed ones.
    pub(crate) fn ensure_grads(&mut self) {
        if self.gw.raw_dim() != self.w.raw_dim() {
            self.gw = Array2::zeros(self.w.raw_dim());
            self.gb = Array1::zeros(self.b.raw_dim());
        }
    }
}

impl Parameters for Linear {
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        self.ensure_grads();
        f(self.w.as_slice_mut().expect("standard layout"), self.gw.as_slice_mut().expect("standard layout"));
        f(self.b.as_slice_mut().expect("standard layout"), self.gb.as_slice_mut().expect("standard layout"));
    }

    fn values(&self, f: &mut dyn FnMut(&[F])) {
        f(self.w.as_slice().expect("standard layout"));
        f(self.b.as_slice().expect("standard layout"));
    }
}

#[cfg(test)]
mod tests {
    use super::super::check::*;
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn pytorch_initialisation_bounds_and_seeded() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let l = Linear::new(16, 8, &mut rng);
        assert_eq!((l.outputs(), l.inputs()), (8, 16));
        assert!(l.w.iter().chain(&l.b).all(|x| x.abs() <= 0.25));
        let spread = l.w.iter().fold(0.0 as F, |m, x| m.max(x.abs()));
        assert!(spread > 0.2, "uses the whole range: {spread}");
        let again = Linear::new(16, 8, &mut rand_pcg::Pcg64::seed_from_u64(1));
        assert_eq!(l, again);
    }

    /// The sparse product of one-hot inputs gives the dense product's numbers (a skipped
    /// column or a row paired with the wrong gradient moves them), and dense inputs keep the
    /// dense product.
    #[test]
    fn one_hot_inputs_take_the_sparse_product_with_the_same_numbers() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let l = Linear::new(100, 7, &mut rng);
        let mut x = Array2::zeros((40, 100));
        for r in 0..40 {
            x[[r, (r * 13) % 100]] = 1.0;
            x[[r, (r * 7 + 3) % 100]] = 0.5;
        }
        assert!(is_sparse(&x) && !is_sparse(&matrix(40, 100, 1)));
        let dense = x.dot(&l.w.t()) + &l.b;
        assert_close(l.forward(&x).as_slice().unwrap(), dense.as_slice().unwrap(), 1e-6, "y");
        let gy = matrix(40, 7, 5);
        let mut a = l.clone();
        let gx = a.backward(&x, &gy);
        let mut b = l.clone();
        b.backward_params(&x, &gy);
        let gw = gy.t().dot(&x);
        assert_close(a.gw.as_slice().unwrap(), gw.as_slice().unwrap(), 1e-5, "dW");
        assert_eq!(a.gw, b.gw);
        assert_close(gx.as_slice().unwrap(), gy.dot(&l.w).as_slice().unwrap(), 1e-6, "dx");
        let gb = gy.sum_axis(Axis(0));
        assert_close(a.gb.as_slice().unwrap(), gb.as_slice().unwrap(), 1e-5, "db");
    }

    /// A [`Batch`] finds the nonzeros once; every product and gradient over it gives the
    /// per-call numbers bit for bit, and a dense batch keeps the dense product.
    #[test]
    fn a_batch_gives_the_per_call_numbers_bit_for_bit() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
        let l = Linear::new(100, 7, &mut rng);
        let mut x = Array2::zeros((40, 100));
        for r in 0..40 {
            x[[r, (r * 13) % 100]] = 1.0;
            x[[r, (r * 7 + 3) % 100]] = 0.5;
        }
        let nz = SparseRows::of(&x);
        assert_eq!(nz.row(0).map(|(&k, &v)| (k, v)).collect::<Vec<_>>(), [(0, 1.0), (3, 0.5)]);
        assert_eq!(nz.row(9).map(|(&k, &v)| (k, v)).collect::<Vec<_>>(), [(17, 1.0), (66, 0.5)]);
        let gy = matrix(40, 7, 6);
        for (x, sparse) in [(x, true), (matrix(40, 100, 2), false)] {
            let b = Batch::new(Arc::new(x.clone()));
            assert_eq!(b.is_sparse(), sparse);
            assert_eq!(l.forward_batch(&b), l.forward(&x));
            let (mut one, mut two) = (l.clone(), l.clone());
            assert_eq!(one.backward_batch(&b, &gy), two.backward(&x, &gy));
            assert_eq!((&one.gw, &one.gb), (&two.gw, &two.gb));
            one.backward_params_batch(&b, &gy);
            two.backward_params(&x, &gy);
            assert_eq!((&one.gw, &one.gb), (&two.gw, &two.gb));
        }
    }

    #[test]
    fn backward_matches_finite_differences() {
        let l = Linear::from_weights(matrix(3, 4, 1), matrix(1, 3, 2).row(0).to_owned());
        let x = matrix(5, 4, 3);
        let dir = matrix(5, 3, 4);
        let mut a = l.clone();
        let gx = a.backward(&x, &dir);
        let num_x = numeric_grad(&x, 1e-2, |x| dot(&l.forward(x), &dir));
        assert_close(gx.as_slice().unwrap(), num_x.as_slice().unwrap(), 2e-3, "dx");
        let num_w = numeric_grad(&l.w, 1e-2, |w| dot(&Linear::from_weights(w.clone(), l.b.clone()).forward(&x), &dir));
        assert_close(a.gw.as_slice().unwrap(), num_w.as_slice().unwrap(), 2e-3, "dW");
        let b2 = l.b.clone().insert_axis(Axis(0));
        let num_b =
            numeric_grad(&b2, 1e-2, |b| dot(&Linear::from_weights(l.w.clone(), b.row(0).to_owned()).forward(&x), &dir));
        assert_close(a.gb.as_slice().unwrap(), num_b.as_slice().unwrap(), 2e-3, "db");
    }
}
