//! DDPG (Lillicrap et al. 2016) as CleanRL's `ddpg_continuous_action.py` has it: a
//! deterministic `tanh` actor, one critic `Q(o, a)`, Gaussian exploration noise 0.1, soft
//! targets (tau 0.005), the actor updated every second step. The update is TD3's
//! ([`crate::learners::td3`]) without its two additions, twin critics and target policy smoothing; the
//! other defaults are the same in both CleanRL files.

use rand::Rng;

use crate::learners::td3::{Td3, Td3Config};

/// A DDPG learner for observations of `obs_dim` and actions in `[-1, 1]^act_dim`, with `config`
/// (start from [`Td3Config::ddpg`]; its twin critics and smoothing are switched off here).
pub fn ddpg<R: Rng + ?Sized>(obs_dim: usize, act_dim: usize, config: Td3Config, rng: &mut R) -> Td3 {
    Td3::new(obs_dim, act_dim, Td3Config { twin_critics: false, policy_noise: 0.0, ..config }, rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learners::td3::tests::{bandit, small};
    use rand::SeedableRng;

    #[test]
    fn ddpg_finds_the_best_action_with_one_critic() {
        let d = Td3Config::ddpg();
        assert!(!d.twin_critics && d.policy_noise == 0.0 && d.tau == 0.005 && d.exploration_noise == 0.1);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(2);
        let (learner, mu) = bandit(ddpg(1, 1, small(), &mut rng), 2);
        assert_eq!(learner.critics.len(), 1);
        assert!((mu - 0.5).abs() < 0.1, "mu(o) = {mu}");
    }
}
