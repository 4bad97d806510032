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

    /// Turn `g` (the gradient of the output `y = act(z)`) into the gradient of `z`, from `y`
    /// alone: ReLU's and ELU's `z > 0` is `y > 0` (ELU's `y` is at most 0 where `z` is), and
    /// ELU's `exp(z)` below 0 is `y + 1`. So a cache needs no pre-activations.
    pub fn backward(self, y: &Array2<F>, g: &mut Array2<F>) {
        let f = |g: &mut F, y: F| {
            *g = match self {
                Activation::Identity => *g,
                Activation::Relu => {
                    if y > 0.0 {
                        *g
                    } else {
                        0.0
                    }
                }
                Activation::Tanh => *g * (1.0 - y * y),
                Activation::Elu => {
                    if y > 0.0 {
                        *g
                    } else {
                        *g * (y + 1.0)
                    }
                }
            }
        };
        if self == Activation::Identity {
            return;
        }
        // contiguous slices when both share one contiguous layout (the loop vectorises), else
        // ndarray's strided walk; the same formula either way
        match y.as_slice_memory_order() {
            Some(ys) if y.strides() == g.strides() && y.dim() == g.dim() && g.as_slice_memory_order().is_some() => {
                let gs = g.as_slice_memory_order_mut().expect("contiguous");
                gs.iter_mut().zip(ys).for_each(|(g, &y)| f(g, y));
            }
            _ => Zip::from(g).and(y).for_each(|g, &y| f(g, y)),
        }
    }
}
