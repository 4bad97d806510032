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
        match self {
            Activation::Identity => {}
            Activation::Relu => Zip::from(g).and(z).for_each(|g, &z| {
                if z <= 0.0 {
                    *g = 0.0
                }
            }),
            Activation::Tanh => Zip::from(g).and(y).for_each(|g, &y| *g *= 1.0 - y * y),
            Activation::Elu => Zip::from(g).and(z).and(y).for_each(|g, &z, &y| {
                if z <= 0.0 {
                    *g *= y + 1.0
                }
            }),
        }
    }
}
