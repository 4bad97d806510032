//! Losses, each returning the mean loss (as `f64`) and its gradient with respect to the
//! prediction, with PyTorch's `reduction = "mean"`.

use ndarray::{Array2, Axis, Zip};

use super::F;

/// `mean((pred - target)^2)` over every entry.
pub fn mse(pred: &Array2<F>, target: &Array2<F>) -> (f64, Array2<F>) {
    let n = pred.len() as F;
    let d = pred - target;
    let loss = d.iter().map(|&x| x as f64 * x as f64).sum::<f64>() / n as f64;
    (loss, d * (2.0 / n))
}

/// Huber loss with `delta = 1` (PyTorch's `smooth_l1_loss` with beta 1, and `huber_loss`):
/// `0.5 d^2` where `|d| < 1`, `|d| - 0.5` elsewhere.
pub fn huber(pred: &Array2<F>, target: &Array2<F>) -> (f64, Array2<F>) {
    let n = pred.len() as F;
    let mut loss = 0.0f64;
    let grad = Zip::from(pred).and(target).map_collect(|&p, &t| {
        let d = p - t;
        if d.abs() < 1.0 {
            loss += 0.5 * d as f64 * d as f64;
            d / n
        } else {
            loss += d.abs() as f64 - 0.5;
            d.signum() / n
        }
    });
    (loss / n as f64, grad)
}

/// Row-wise softmax (max-shifted).
pub fn softmax(logits: &Array2<F>) -> Array2<F> {
    let mut p = logits.clone();
    for mut row in p.axis_iter_mut(Axis(0)) {
        let m = row.fold(F::NEG_INFINITY, |m, &x| m.max(x));
        row.mapv_inplace(|x| (x - m).exp());
        let s = row.sum();
        row.mapv_inplace(|x| x / s);
    }
    p
}

/// Softmax cross-entropy `mean_b(-log softmax(logits_b)[target_b])` over the rows with a
/// target (`None` rows are left out of the mean and get no gradient).
pub fn cross_entropy(logits: &Array2<F>, targets: &[Option<usize>]) -> (f64, Array2<F>) {
    let p = softmax(logits);
    let n = targets.iter().filter(|t| t.is_some()).count().max(1) as F;
    let mut grad = Array2::zeros(logits.raw_dim());
    let mut loss = 0.0f64;
    for (b, t) in targets.iter().enumerate() {
        let Some(t) = *t else { continue };
        loss -= (p[[b, t]].max(F::MIN_POSITIVE) as f64).ln();
        let mut g = grad.row_mut(b);
        g.assign(&p.row(b));
        g[t] -= 1.0;
        g.mapv_inplace(|x| x / n);
    }
    (loss / n as f64, grad)
}

#[cfg(test)]
mod tests {
    use super::super::check::*;
    use super::*;

    #[test]
    fn gradients_match_finite_differences() {
        let (p, t) = (matrix(3, 4, 1) * 2.0, matrix(3, 4, 2));
        for (name, f) in [("mse", mse as fn(&Array2<F>, &Array2<F>) -> (f64, Array2<F>)), ("huber", huber)] {
            let (_, g) = f(&p, &t);
            let num = numeric_grad(&p, 1e-3, |p| f(p, &t).0);
            assert_close(g.as_slice().unwrap(), num.as_slice().unwrap(), 3e-3, name);
        }
        let targets = [Some(2), None, Some(0)];
        let (l, g) = cross_entropy(&p, &targets);
        assert!(l > 0.0);
        assert!(g.row(1).iter().all(|&x| x == 0.0));
        let num = numeric_grad(&p, 1e-2, |p| cross_entropy(p, &targets).0);
        assert_close(g.as_slice().unwrap(), num.as_slice().unwrap(), 3e-3, "cross-entropy");
    }

    #[test]
    fn values_by_hand() {
        let p = Array2::from_shape_vec((1, 3), vec![0.0, 2.0, -3.0]).unwrap();
        let t = Array2::zeros((1, 3));
        assert!((mse(&p, &t).0 - 13.0 / 3.0).abs() < 1e-6);
        assert!((huber(&p, &t).0 - (1.5 + 2.5) / 3.0).abs() < 1e-6);
        let uniform = Array2::zeros((1, 4));
        assert!((cross_entropy(&uniform, &[Some(1)]).0 - 4f64.ln()).abs() < 1e-6);
        let s = softmax(&Array2::from_shape_vec((1, 2), vec![1000.0, 1000.0]).unwrap());
        assert_eq!(s.as_slice().unwrap(), &[0.5, 0.5]);
    }
}
