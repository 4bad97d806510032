//! A tabular learner as the generic MAAL agent drives it ([`StepLearner`]): Q-learning or
//! SARSA over a [`QTable`], epsilon-greedy with the run's schedules of the step size and the
//! exploration rate, its update applied once the step's message is out, with three options of
//! `[learner]`:
//! - `backward_replay`: at an episode's end its transitions are learned once more, from the
//!   last to the first, so that the final reward reaches the first state at once;
//! - hindsight (`hindsight`): the transitions relabelled with the revealed goal (given by the
//!   agent) are learned in the same backward pass;
//! - `shared_values` (a follower whose state is `joint * slots + prediction`): the value is a
//!   goal-blind part by joint index plus a part by state, each TD step moving both by half.
//!
//! It also answers the observer-model's `softmax(Q(s, .) / tau)[a]` ([`TabularLearner::softmax_prob`]),
//! kept up to date one update at a time ([`PolicyCache`]).

use serde::{Deserialize, Serialize};

use maal_shared::config::TrainConfig;
use maal_shared::seeding::Rng;

use crate::learners::policy_cache::PolicyCache;
use crate::learners::q_learning::QLearning;
use crate::learners::sarsa::Sarsa;
use crate::learners::step::{Replay, StepAt, StepLearner};
use crate::learners::tabular::{epsilon_greedy_row, softmax, QTable};

/// The update rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Rule {
    Q { gamma: f64 },
    Sarsa { gamma: f64 },
}

/// One tabular transition `(s, a, r, s', a')`; `next = None` when `s'` is terminal, `a'`
/// when the learner picked one at `s'`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Transition {
    s: usize,
    a: usize,
    r: f64,
    next: Option<(usize, Option<usize>)>,
}

/// See the module docs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TabularLearner {
    pub q: QTable,
    /// The goal-blind part by joint index (`shared_values`; `q` then holds the part by state).
    pub shared: Option<QTable>,
    /// States per joint index (`shared_values`).
    pub slots: usize,
    pub rule: Rule,
    pub backward_replay: bool,
    /// This episode's step size and exploration rate.
    #[serde(skip)]
    alpha: f64,
    #[serde(skip)]
    epsilon: f64,
    /// The update `step` chose where the episode goes on, applied by `settle`.
    #[serde(skip)]
    pending: Option<Transition>,
    /// The episode's transitions (`backward_replay`).
    #[serde(skip)]
    trace: Vec<Transition>,
    #[serde(skip)]
    policy: PolicyCache,
    /// Scratch for a sparse table's softmax, and for the summed values under `shared_values`.
    #[serde(skip)]
    scratch: Vec<f64>,
}

impl PartialEq for TabularLearner {
    fn eq(&self, o: &Self) -> bool {
        (&self.q, &self.shared, self.slots, self.rule, self.backward_replay)
            == (&o.q, &o.shared, o.slots, o.rule, o.backward_replay)
    }
}

/// The value of state `s` under `shared_values`: the goal-blind part at its joint index plus
/// the part at `s`.
#[inline]
fn shared_value(blind: &QTable, q: &QTable, slots: usize, s: usize, a: usize) -> f64 {
    blind.get(s / slots, a) + q.get(s, a)
}

impl TabularLearner {
    /// `states x actions` values starting at `config.learner.initial_q` (SARSA under
    /// `algorithm = "sarsa"`, else Q-learning); `shared_slots`: the states per joint index of a
    /// follower under `shared_values` (the goal-blind part then holds `initial_q`, the other 0).
    pub fn new(states: usize, actions: usize, config: &TrainConfig, shared_slots: Option<usize>) -> Self {
        let l = &config.learner;
        let rule = match config.algorithm {
            maal_shared::config::Algorithm::Sarsa => Rule::Sarsa { gamma: l.gamma },
            _ => Rule::Q { gamma: l.gamma },
        };
        let shared = shared_slots.map(|slots| QTable::filled(states / slots, actions, l.initial_q));
        let q0 = if shared.is_some() { 0.0 } else { l.initial_q };
        TabularLearner {
            q: QTable::filled(states, actions, q0),
            shared,
            slots: shared_slots.unwrap_or(1),
            rule,
            backward_replay: l.backward_replay,
            alpha: config.alpha(0),
            epsilon: config.epsilon(0),
            pending: None,
            trace: Vec::new(),
            policy: PolicyCache::default(),
            scratch: Vec::new(),
        }
    }

    /// The value of `(s, a)` (the sum of both parts under `shared_values`).
    pub fn value(&self, s: usize, a: usize) -> f64 {
        match &self.shared {
            None => self.q.get(s, a),
            Some(blind) => shared_value(blind, &self.q, self.slots, s, a),
        }
    }

    /// `softmax(Q(s, .) / tau)[a]`, the observer-model's `pi_hat` (of a table without a
    /// goal-blind part, the leader's).
    pub fn softmax_prob(&mut self, s: usize, a: usize, tau: f64) -> f64 {
        let n = self.q.actions();
        if matches!(self.q, QTable::Sparse(_)) {
            // too many states to cache: compute it
            self.scratch.resize(n, 0.0);
            softmax(self.q.row(s), tau, &mut self.scratch);
            return self.scratch[a];
        }
        if self.policy.is_empty() {
            self.policy = PolicyCache::new(self.q.states(), n);
        }
        self.policy.prob(&self.q, s, a, tau)
    }

    /// Epsilon-greedy at `s` over the values.
    fn choose(&mut self, s: usize, epsilon: f64, rng: &mut Rng) -> usize {
        match &self.shared {
            None => self.q.epsilon_greedy(s, epsilon, rng),
            Some(blind) => {
                let (q, slots) = (&self.q, self.slots);
                self.scratch.clear();
                self.scratch.extend((0..q.actions()).map(|a| shared_value(blind, q, slots, s, a)));
                epsilon_greedy_row(&self.scratch, epsilon, rng)
            }
        }
    }

    /// One update for `t`.
    fn learn(&mut self, t: Transition) {
        self.policy.touch(t.s, t.a);
        let alpha = self.alpha;
        let sarsa_next = |a: Option<usize>| a.expect("SARSA picks an action on truncation");
        if let Some(blind) = self.shared.as_mut() {
            // the TD error of the sum, half of the step to each part (two active features of
            // a linear value, each with half the step size)
            let (q, slots) = (&mut self.q, self.slots);
            let value = |blind: &QTable, q: &QTable, s: usize, a: usize| shared_value(blind, q, slots, s, a);
            let next = match (self.rule, t.next) {
                (_, None) => 0.0,
                (Rule::Q { gamma }, Some((s2, _))) => {
                    gamma * (0..q.actions()).map(|a| value(blind, q, s2, a)).fold(f64::NEG_INFINITY, f64::max)
                }
                (Rule::Sarsa { gamma }, Some((s2, a2))) => gamma * value(blind, q, s2, sarsa_next(a2)),
            };
            let half = 0.5 * alpha * (t.r + next - value(blind, q, t.s, t.a));
            let j = t.s / slots;
            blind.set(j, t.a, blind.get(j, t.a) + half);
            q.set(t.s, t.a, q.get(t.s, t.a) + half);
            return;
        }
        let q = &mut self.q;
        match self.rule {
            Rule::Q { gamma } => QLearning { alpha, gamma }.update(q, t.s, t.a, t.r, t.next.map(|(s, _)| s)),
            Rule::Sarsa { gamma } => {
                Sarsa { alpha, gamma }.update(q, t.s, t.a, t.r, t.next.map(|(s, a)| (s, sarsa_next(a))))
            }
        }
    }
}

impl StepLearner for TabularLearner {
    type Input = usize;
    type Taken = usize;

    fn begin_episode(&mut self, episode: u64, config: &TrainConfig) {
        self.alpha = config.alpha(episode);
        self.epsilon = config.epsilon(episode);
        self.trace.clear();
    }

    fn step(
        &mut self,
        prev: Option<(&usize, &usize)>,
        r: f64,
        &s: &usize,
        at: StepAt,
        rng: &mut Rng,
    ) -> Result<Option<usize>, String> {
        self.settle();
        let epsilon = if at.frozen { 0.0 } else { self.epsilon };
        // SARSA's target at a truncation is the action it would take there
        let sarsa = matches!(self.rule, Rule::Sarsa { .. });
        let action = (!at.done() || (at.truncated && sarsa)).then(|| self.choose(s, epsilon, rng));
        if let (Some((&s0, &a0)), false) = (prev, at.frozen) {
            let step = Transition { s: s0, a: a0, r, next: (!at.terminated).then_some((s, action)) };
            if at.done() {
                // at the episode's end at once: the checkpoint that may follow holds it
                self.learn(step);
                if self.backward_replay {
                    self.trace.push(step);
                }
            } else {
                // Q(s, .) was read above, before this update of Q(s0, a0), as always: so the
                // update can wait until the step message is sent
                self.pending = Some(step);
            }
        }
        Ok(action)
    }

    fn settle(&mut self) {
        if let Some(step) = self.pending.take() {
            self.learn(step);
            if self.backward_replay {
                self.trace.push(step);
            }
        }
    }

    /// The episode's transitions from the last to the first: each as it happened
    /// (`backward_replay`), then relabelled (`replay`).
    fn end_episode(&mut self, replay: Option<Replay<'_, usize, usize>>) -> Result<(), String> {
        let mut trace = std::mem::take(&mut self.trace);
        let n = replay.map_or(trace.len(), |r| r.steps.len());
        if self.backward_replay && trace.len() != n {
            return Err(format!("{} transitions kept for the backward replay, {n} relabelled", trace.len()));
        }
        for t in (0..n).rev() {
            if self.backward_replay {
                self.learn(trace[t]);
            }
            if let Some(replay) = replay {
                let (&s, step, &s2, next) = replay.transition(t);
                let next = (!step.terminated).then_some((s2, next.copied()));
                self.learn(Transition { s, a: step.taken, r: step.r, next });
            }
        }
        trace.clear();
        self.trace = trace;
        Ok(())
    }

    fn progress(&self) -> Option<(u64, Option<f64>)> {
        None
    }

    fn shape(&self) -> String {
        format!("{} states x {} actions", self.q.states(), self.q.actions())
    }

    fn after_load(&mut self) {
        self.q.after_load();
        if let Some(blind) = self.shared.as_mut() {
            blind.after_load();
        }
    }

    fn tabular_state(&x: &usize) -> Option<usize> {
        Some(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maal_shared::config::{Algorithm, LearnerConfig};
    use maal_shared::seeding::agent_rng;

    fn config(algorithm: Algorithm) -> TrainConfig {
        let learner = LearnerConfig {
            alpha: 1.0,
            gamma: 1.0,
            epsilon_start: 0.0,
            epsilon_end: 0.0,
            initial_q: 0.0,
            backward_replay: false,
            shared_values: false,
            ..Default::default()
        };
        TrainConfig { algorithm, learner, ..Default::default() }
    }

    fn at(terminated: bool, truncated: bool) -> StepAt {
        StepAt { episode: 0, episodes: 1, terminated, truncated, frozen: false }
    }

    /// The action at `s_t` is read before `Q(s_{t-1}, a_{t-1})` changes, and the update waits
    /// for `settle` (or the next step); at an episode's end it is applied at once. SARSA picks
    /// an action at a truncation (its target), Q-learning none.
    #[test]
    fn the_update_waits_for_settle_and_only_sarsa_acts_at_a_truncation() {
        for algorithm in [Algorithm::QLearning, Algorithm::Sarsa] {
            let c = config(algorithm);
            let mut rng = agent_rng(0, 0);
            let mut l = TabularLearner::new(3, 2, &c, None);
            l.q.set(2, 1, 5.0);
            l.begin_episode(0, &c);
            let a0 = l.step(None, 0.0, &0, at(false, false), &mut rng).unwrap().unwrap();
            let a1 = l.step(Some((&0, &a0)), 1.0, &2, at(false, false), &mut rng).unwrap().unwrap();
            assert_eq!(a1, 1, "greedy at state 2");
            assert_eq!(l.q.get(0, a0), 0.0, "{algorithm:?}: pending until settled");
            l.settle();
            assert_eq!(l.q.get(0, a0), 1.0 + 5.0, "{algorithm:?}: r + gamma * Q(2, 1)");
            l.settle();
            assert_eq!(l.q.get(0, a0), 6.0, "{algorithm:?}: settled once");
            let last = l.step(Some((&2, &a1)), -1.0, &0, at(false, true), &mut rng).unwrap();
            assert_eq!(last.is_some(), algorithm == Algorithm::Sarsa, "{algorithm:?}");
            assert_eq!(l.q.get(2, 1), -1.0 + 6.0, "{algorithm:?}: applied at once, bootstrapping from state 0");
            l.step(Some((&0, &a0)), 2.0, &1, at(true, false), &mut rng).unwrap();
            assert_eq!(l.q.get(0, a0), 2.0, "{algorithm:?}: no bootstrap from a terminal state");
        }
    }

    /// The backward replay learns the episode from its last transition to its first, each one
    /// as it happened and then relabelled (here: state `s` as `s + 3`).
    #[test]
    fn the_backward_replay_runs_from_the_last_transition_and_relabels_each() {
        let mut c = config(Algorithm::QLearning);
        c.learner.backward_replay = true;
        let mut rng = agent_rng(0, 0);
        let mut l = TabularLearner::new(6, 1, &c, None);
        l.begin_episode(0, &c);
        l.step(None, 0.0, &0, at(false, false), &mut rng).unwrap();
        l.step(Some((&0, &0)), 0.0, &1, at(false, false), &mut rng).unwrap();
        l.step(Some((&1, &0)), 1.0, &2, at(true, false), &mut rng).unwrap();
        assert_eq!((l.q.get(0, 0), l.q.get(1, 0)), (0.0, 1.0), "one-step learning");
        let inputs = [3, 4, 5];
        let steps = [
            crate::learners::step::ReplayStep { taken: 0, r: 0.0, terminated: false },
            crate::learners::step::ReplayStep { taken: 0, r: 2.0, terminated: true },
        ];
        l.end_episode(Some(Replay { inputs: &inputs, steps: &steps, last: None })).unwrap();
        assert_eq!(l.q.get(0, 0), 1.0, "replayed backward: the reward reached the first state");
        assert_eq!((l.q.get(3, 0), l.q.get(4, 0)), (2.0, 2.0), "relabelled, also backward");
        // an episode of one transition with two relabelled: refused, not misaligned
        l.begin_episode(1, &c);
        l.step(None, 0.0, &0, at(false, false), &mut rng).unwrap();
        l.step(Some((&0, &0)), 0.0, &1, at(true, false), &mut rng).unwrap();
        assert!(l.end_episode(Some(Replay { inputs: &inputs, steps: &steps, last: None })).is_err());
    }
}
