//! The legibility reward: the KL term, its gain KLG (Eq. delta_Dkl) and the shaped reward
//! (Eq. reward_shaping).
//!
//! Departure from the paper, on purpose: the paper writes `D_KL(b_hat || g)` with `g` one-hot,
//! which is infinite whenever `b_hat` puts any mass off the true goal. We use the finite
//! direction `D_t = KL(onehot(g^i) || b_hat^i_t) = -ln b_hat^i_t(g^i)`, so that
//! `KLG_t = D_{t-1} - D_t = ln b_hat^i_t(g^i) - ln b_hat^i_{t-1}(g^i)` and `KLG_0 = 0`.
//! `b_hat` is floored at [`LIKELIHOOD_FLOOR`] inside the logarithm so KLG stays finite.

use crate::belief::{Belief, LIKELIHOOD_FLOOR};

/// `D_t = KL(onehot(goal) || b_hat) = -ln b_hat(goal)`.
pub fn kl_to_goal(b_hat: &Belief, goal: usize) -> f64 {
    -b_hat.prob(goal).max(LIKELIHOOD_FLOOR).ln()
}

/// `KLG_t = D_{t-1} - D_t`: positive when the observers' estimate moved toward the true goal.
/// Pass `previous = None` at t = 0, where KLG is 0 by definition.
pub fn legibility_gain(previous: Option<&Belief>, current: &Belief, goal: usize) -> f64 {
    match previous {
        None => 0.0,
        Some(prev) => kl_to_goal(prev, goal) - kl_to_goal(current, goal),
    }
}

/// Eq. reward_shaping: `r_tilde = r + beta * KLG`.
pub fn shaped_reward(reward: f64, beta: f64, klg: f64) -> f64 {
    reward + beta * klg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kl_is_minus_log_of_goal_mass() {
        let b = Belief::from_probs(&[0.25, 0.5, 0.25]).unwrap();
        assert!((kl_to_goal(&b, 1) - 2f64.ln()).abs() < 1e-12);
        assert_eq!(kl_to_goal(&Belief::one_hot(3, 2), 2), 0.0);
    }

    #[test]
    fn gain_by_hand() {
        // 0.25 -> 0.5 on the true goal: KLG = ln 0.5 - ln 0.25 = ln 2.
        let prev = Belief::uniform(4);
        let cur = Belief::from_probs(&[0.5, 0.2, 0.2, 0.1]).unwrap();
        let klg = legibility_gain(Some(&prev), &cur, 0);
        assert!((klg - 2f64.ln()).abs() < 1e-12);
        // moving away from the goal is a loss: ln 0.1 - ln 0.25
        let loss = legibility_gain(Some(&prev), &cur, 3);
        assert!((loss - (0.1f64 / 0.25).ln()).abs() < 1e-12);
        assert_eq!(legibility_gain(None, &cur, 0), 0.0);
        assert!((shaped_reward(-0.01, 0.1, klg) - (-0.01 + 0.1 * 2f64.ln())).abs() < 1e-15);
    }

    #[test]
    fn gains_telescope_over_an_episode() {
        let bs =
            [Belief::uniform(2), Belief::from_probs(&[0.6, 0.4]).unwrap(), Belief::from_probs(&[0.9, 0.1]).unwrap()];
        let total: f64 = bs.windows(2).map(|w| legibility_gain(Some(&w[0]), &w[1], 0)).sum();
        assert!((total - (0.9f64 / 0.5).ln()).abs() < 1e-12);
    }

    #[test]
    fn zero_mass_stays_finite() {
        let prev = Belief::uniform(2);
        let cur = Belief::one_hot(2, 1);
        let klg = legibility_gain(Some(&prev), &cur, 0);
        assert!(klg.is_finite() && klg < 0.0);
    }
}
