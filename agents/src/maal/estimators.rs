//! Decentralized estimators of `b^{i|j}`: how agent `i` believes observer `j` sees its goal,
//! computed without asking `j` (the centralized mode reads `j`'s actual belief instead).
//!
//! - `observer-model`: `i` runs the Bayesian update an observer would run (Eq. update_belief) on
//!   its own actions, with its own current softmax policy `softmax(Q_i(s, g, .) / tau)` as the
//!   observer's `pi_hat`. Every observer sees the same actions, so one estimate serves all. It
//!   needs the agent's own values, so the maze asks its learner (`crate::domains::maze::MazeLearner::own_policy`:
//!   the table's softmax with a per-state policy cache, or the network's).
//! - `action-inference`: `i` infers what `j` believes from `j`'s moves. It models `j` as
//!   goal-directed and Boltzmann-rational toward the goal `j` believes in,
//!   `P(a^j | s^j, g) = softmax(V(s^j, a^j, g) / tau)` with `V` the domain's goal model (minus the
//!   remaining distance in the maze), and updates a belief over the goal `j` is heading for.

use maal_shared::belief::Belief;
use maal_shared::spec::GoalModel;
use maal_shared::wire::MAX_GOALS;

use crate::learners::tabular::softmax;

/// Likelihood of the observed action under each goal, written into `lik[..n_goals]`:
/// the Boltzmann policy over `values_of(g)` evaluated at `action`.
fn boltzmann_likelihoods(
    n_goals: usize,
    n_actions: usize,
    temperature: f64,
    action: usize,
    mut values_of: impl FnMut(usize, &mut [f64]),
    lik: &mut [f64; MAX_GOALS],
) {
    let mut values = [0.0; 8];
    let mut probs = [0.0; 8];
    for (g, l) in lik.iter_mut().enumerate().take(n_goals) {
        values_of(g, &mut values[..n_actions]);
        softmax(&values[..n_actions], temperature, &mut probs[..n_actions]);
        *l = probs[action];
    }
}

/// `action-inference`: update `estimate` of what observer `j` believes with `j`'s action from
/// `cell`, under a goal-directed Boltzmann model of `j`.
pub fn action_inference_update(
    estimate: &mut Belief,
    model: &dyn GoalModel,
    n_actions: usize,
    temperature: f64,
    cell: u32,
    action: usize,
) {
    let mut lik = [0.0; MAX_GOALS];
    boltzmann_likelihoods(
        estimate.len(),
        n_actions,
        temperature,
        action,
        |g, out| model.goal_action_values(cell, g, out),
        &mut lik,
    );
    estimate.update(|g| lik[g]);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A corridor: cell c, goal 0 at the left end (0), goal 1 at the right end (10);
    /// actions 0 = left, 1 = right.
    struct Corridor;
    impl GoalModel for Corridor {
        fn goal_action_values(&self, cell: u32, goal: usize, values: &mut [f64]) {
            let target = if goal == 0 { 0.0 } else { 10.0 };
            for (a, v) in values.iter_mut().enumerate() {
                let next = cell as f64 + if a == 0 { -1.0 } else { 1.0 };
                *v = -(next - target).abs();
            }
        }
    }

    #[test]
    fn action_inference_by_hand() {
        let mut b = Belief::uniform(2);
        // at cell 5 moving right: under goal 1 values (-6, -4) -> P(right) = e^2/(1+e^2) (tau 1);
        // under goal 0 values (-4, -6) -> P(right) = 1/(1+e^2).
        action_inference_update(&mut b, &Corridor, 2, 1.0, 5, 1);
        let p1 = 1.0 / (1.0 + (-2f64).exp());
        assert!((b.prob(1) - p1).abs() < 1e-12, "{}", b.prob(1));
    }
}
