//! `[explore] count_bonus`: a count-based exploration bonus around any centralized baseline.
//! [`CountBonus`] is a [`JointTrainer`] that holds the baseline's trainer and the visit count
//! of every environment state reached in training; it adds `c / sqrt(n(s'))` to every agent's
//! reward for the step that reached `s'` before the trainer sees it. The baseline itself is
//! untouched: it learns from the reward it is handed. A greedy evaluation copy is the
//! baseline's own (no bonus, no counting), and the checkpoint holds the counts, so a resumed
//! run continues to the same episodes.

use std::collections::BTreeMap;
use std::path::Path;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use maal_shared::rundir::{save_checkpoint, RunDirError};
use maal_shared::wire::{ActionData, Observation};

use super::{JointTrainer, MarlError};

#[derive(Clone, Serialize, Deserialize)]
pub struct CountBonus<T> {
    pub inner: T,
    /// `count_bonus`, the bonus of a state's first visit.
    scale: f64,
    /// Training visits per state, keyed by the state's values' bits (ordered, so that a
    /// checkpoint is a function of the run).
    counts: BTreeMap<Vec<u32>, u64>,
    /// The observations handed on, with the bonus in their rewards.
    #[serde(skip)]
    shaped: Vec<Observation>,
}

impl<T> CountBonus<T> {
    pub fn new(inner: T, scale: f64) -> Self {
        CountBonus { inner, scale, counts: BTreeMap::new(), shaped: Vec::new() }
    }

    /// Count a visit to `state`; the bonus it earns.
    fn visit(&mut self, state: &[f32]) -> f64 {
        let n = self.counts.entry(state.iter().map(|x| x.to_bits()).collect()).or_insert(0);
        *n += 1;
        self.scale / (*n as f64).sqrt()
    }

    /// The number of distinct states seen in training.
    pub fn states_seen(&self) -> usize {
        self.counts.len()
    }
}

impl<T: JointTrainer + Serialize + DeserializeOwned> JointTrainer for CountBonus<T> {
    fn step(&mut self, obs: &[Observation], state: &[f32], actions: &mut [ActionData]) -> Result<(), MarlError> {
        if obs.first().is_some_and(|o| o.is_eval()) {
            // an evaluation block is played by the baseline's own copy (`evaluator`); should
            // one reach the trainer, it passes unshaped and uncounted
            return self.inner.step(obs, state, actions);
        }
        // an episode's first observation ends no step: nothing reached, nothing to reward
        let bonus = if obs.first().is_some_and(|o| o.header.step > 0) { self.visit(state) } else { 0.0 };
        self.shaped.clear();
        self.shaped.extend(obs.iter().map(|o| Observation { reward: o.reward + bonus, ..*o }));
        self.inner.step(&self.shaped, state, actions)
    }

    fn progress(&self) -> (u64, Option<f64>) {
        self.inner.progress()
    }

    fn save(&self, path: &Path) -> Result<(), RunDirError> {
        save_checkpoint(path, self)
    }

    fn evaluator(&mut self) -> Box<dyn JointTrainer> {
        self.inner.evaluator()
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::obs;
    use super::*;

    /// A trainer that records the rewards it is handed.
    #[derive(Clone, Default, Serialize, Deserialize)]
    struct Recorder {
        rewards: Vec<f64>,
    }

    impl JointTrainer for Recorder {
        fn step(&mut self, obs: &[Observation], _: &[f32], _: &mut [ActionData]) -> Result<(), MarlError> {
            self.rewards.extend(obs.iter().map(|o| o.reward));
            Ok(())
        }
        fn progress(&self) -> (u64, Option<f64>) {
            (0, None)
        }
        fn save(&self, _: &Path) -> Result<(), RunDirError> {
            Ok(())
        }
        fn evaluator(&mut self) -> Box<dyn JointTrainer> {
            Box::new(self.clone())
        }
    }

    /// The bonus is `c / sqrt(n)` of the state reached, the same for every agent, added to the
    /// environment's reward; a first observation earns none; evaluation is neither shaped nor
    /// counted.
    #[test]
    fn the_bonus_falls_with_the_visits_of_the_state_reached() {
        let mut t = CountBonus::new(Recorder::default(), 0.5);
        let mut a = [ActionData::NONE; 2];
        let (s1, s2) = ([1.0f32, 2.0], [1.0f32, 3.0]);
        t.step(&[obs(0, 0, 0, 0.0, false), obs(0, 0, 1, 0.0, false)], &s1, &mut a).unwrap();
        t.step(&[obs(0, 1, 0, -0.01, false), obs(0, 1, 1, 0.0, false)], &s1, &mut a).unwrap();
        t.step(&[obs(0, 2, 0, 0.0, false), obs(0, 2, 1, 0.0, false)], &s1, &mut a).unwrap();
        t.step(&[obs(0, 3, 0, 1.0, true), obs(0, 3, 1, 1.0, true)], &s2, &mut a).unwrap();
        let mut e = [obs(1, 1, 0, 0.0, false), obs(1, 1, 1, 0.0, false)];
        e.iter_mut().for_each(|o| o.flags |= maal_shared::wire::FLAG_EVAL);
        t.step(&e, &s2, &mut a).unwrap();
        let want = [0.0, 0.0, -0.01 + 0.5, 0.5, 0.5 / 2f64.sqrt(), 0.5 / 2f64.sqrt(), 1.5, 1.5, 0.0, 0.0];
        assert_eq!(t.inner.rewards.len(), want.len());
        for (k, (got, w)) in t.inner.rewards.iter().zip(want).enumerate() {
            assert!((got - w).abs() < 1e-12, "reward {k}: {got}, want {w}");
        }
        assert_eq!(t.states_seen(), 2);
        assert_eq!(t.counts[&vec![1f32.to_bits(), 2f32.to_bits()]], 2);
    }
}
