//! Plan recognition in Simple Navigation (Eq. update_belief with the floor of
//! `maal_shared::belief`): an observer models a particle agent as heading for landmark `g` with
//! `p(a | s, g) ∝ exp(kappa * cos angle(u_a, l_g - p))`, `u_a` the action's unit control,
//! normalised over the 5 discrete moves; for continuous actions the density is a von Mises over
//! the control's angle, whose normaliser does not depend on `g`, so the likelihood is
//! `exp(kappa * cos)`, and 1 for a zero control.

use maal_shared::particle::{self as mpe, discrete_control};
use maal_shared::wire::MAX_GOALS;

/// The goal-directed Boltzmann model of a particle agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoltzmannRecognizer {
    pub kappa: f64,
    pub continuous: bool,
}

fn cos_angle(u: [f64; 2], d: [f64; 2]) -> f64 {
    let (nu, nd) = ((u[0] * u[0] + u[1] * u[1]).sqrt(), (d[0] * d[0] + d[1] * d[1]).sqrt());
    if nu == 0.0 || nd == 0.0 {
        0.0
    } else {
        (u[0] * d[0] + u[1] * d[1]) / (nu * nd)
    }
}

impl BoltzmannRecognizer {
    /// `exp(kappa * cos(u, d))`; `exp(kappa * 0)` is exactly 1, so the no-op needs no `exp`.
    fn score(&self, u: [f64; 2], d: [f64; 2]) -> f64 {
        if u == [0.0, 0.0] && self.kappa.is_finite() {
            1.0
        } else {
            (self.kappa * cos_angle(u, d)).exp()
        }
    }

    /// `p(u | from, g)` for every goal `g` at `directions[g] = l_g - p` into `out`.
    pub fn likelihoods(&self, u: [f64; 2], directions: &[[f64; 2]], out: &mut [f64]) {
        match (0..mpe::N_DISCRETE).find(|&a| discrete_control(a) == Some(u)) {
            // a discrete control: its term is one of the table's
            Some(a) => self.table(directions).likelihoods(a, out),
            None => {
                for (l, d) in out.iter_mut().zip(directions) {
                    *l = if self.continuous {
                        self.score(u, *d)
                    } else {
                        let z: f64 =
                            (0..mpe::N_DISCRETE).map(|b| self.score(discrete_control(b).expect("0..5"), *d)).sum();
                        self.score(u, *d) / z
                    };
                }
            }
        }
    }

    /// Every discrete control's terms at `directions`, computed once for all of them (a
    /// legible choice weighs each control against the same directions).
    pub fn table(&self, directions: &[[f64; 2]]) -> LikelihoodTable {
        let mut t = LikelihoodTable { continuous: self.continuous, n: directions.len(), ..Default::default() };
        for (g, d) in directions.iter().enumerate() {
            let mut z = 0.0;
            for a in 0..mpe::N_DISCRETE {
                t.terms[g][a] = self.score(discrete_control(a).expect("0..5"), *d);
                z += t.terms[g][a];
            }
            t.z[g] = z;
        }
        t
    }
}

/// The Boltzmann terms of every discrete control at one position, per goal.
#[derive(Debug, Clone, Copy, Default)]
pub struct LikelihoodTable {
    continuous: bool,
    n: usize,
    terms: [[f64; mpe::N_DISCRETE]; MAX_GOALS],
    z: [f64; MAX_GOALS],
}

impl LikelihoodTable {
    /// `p(discrete_control(a) | from, g)` for every goal, as [`BoltzmannRecognizer::likelihoods`]
    /// computes it (the same numbers).
    pub fn likelihoods(&self, a: usize, out: &mut [f64]) {
        for (g, l) in out.iter_mut().enumerate().take(self.n) {
            *l = if !self.continuous {
                self.terms[g][a] / self.z[g]
            } else if a == 0 {
                1.0
            } else {
                self.terms[g][a]
            };
        }
    }
}
