//! Elementwise activations, with their derivatives written from the output where possible.

use ndarray::{Array2, Zip};
use serde::{Deserialize, Serialize};

use super::F;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    Identity,
    Relu,
    Tanh,
    /// ELU with alpha = 1 (PyTorch's default).
    Elu,
}

impl Activation {
    pub fn apply(self, z: &mut Array2<F>) {
        match self {
            Activation::Identity => {}
            Activation::Relu => z.mapv_inplace(|x| x.max(0.0)),
            Activation::Tanh => z.mapv_inplace(F::tanh),
            Activation::Elu => z.mapv_inplace(|x| if x > 0.0 { x } else { x.exp_m1() }),
        }
    }

    /// Turn `g` (the gradient of the output `y = act(z)`) into the gradient of `z`.
    pub fn backward(self, z: &Array2<F>, y: &Array2<F>, g: &mut Array2<F>) {
        if self == Activation::Identity {
            return;
        }
        // contiguous slices when the three share one contiguous layout (the loops vectorise),
        // else ndarray's strided walk; the same formula either way
        let f = |g: &mut F, z: F, y: F| {
            *g = match self {
                Activation::Identity => *g,
                Activation::Relu => {
                    if z > 0.0 {
                        *g
                    } else {
                        0.0
                    }
                }
                Activation::Tanh => *g * (1.0 - y * y),
                Activation::Elu => {
                    if z > 0.0 {
                        *g
                    } else {
                        *g * (y + 1.0)
                    }
                }
            }
        };
        let same = z.strides() == g.strides() && y.strides() == g.strides() && z.dim() == g.dim() && y.dim() == g.dim();
        match (z.as_slice_memory_order(), y.as_slice_memory_order()) {
            (Some(zs), Some(ys)) if same && g.as_slice_memory_order().is_some() => {
                let gs = g.as_slice_memory_order_mut().expect("contiguous");
                match self {
                    Activation::Relu => gs.iter_mut().zip(zs).for_each(|(g, &z)| f(g, z, 0.0)),
                    Activation::Tanh => gs.iter_mut().zip(ys).for_each(|(g, &y)| f(g, 0.0, y)),
                    _ => gs.iter_mut().zip(zs).zip(ys).for_each(|((g, &z), &y)| f(g, z, y)),
                }
            }
            _ => Zip::from(g).and(z).and(y).for_each(|g, &z, &y| f(g, z, y)),
        }
    }
}
