//! What the generic MAAL agent (`crate::maal::domain::DomainAgent`) asks of any learner, one
//! lockstep step at a time: [`StepLearner`]. Each learner keeps its own order inside a step: a
//! network records the transition that ends at `t` and then picks the action at `t`
//! ([`crate::learners::neural::NeuralLearner`]); a table picks the action first (it reads
//! `Q(s_t, .)` before `Q(s_{t-1}, a_{t-1})` changes) and applies the update once the step's
//! message is out ([`StepLearner::settle`]; [`crate::learners::tabular_learner::TabularLearner`]).

use std::fmt::Debug;

use serde::de::DeserializeOwned;
use serde::Serialize;

use maal_shared::config::TrainConfig;
use maal_shared::seeding::Rng;

/// Where a step stands in its episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepAt {
    /// The training episode (for schedules), and how many the run has.
    pub episode: u64,
    pub episodes: u64,
    /// The episode ended in a terminal state here (no bootstrap).
    pub terminated: bool,
    /// The episode was cut off here (it bootstraps).
    pub truncated: bool,
    /// Greedy, and nothing learned: an evaluation episode, or an agent frozen for good.
    pub frozen: bool,
}

impl StepAt {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// One transition of a training episode for [`StepLearner::end_episode`]: the action taken at
/// `x_t`, the (relabelled) shaped reward that ends at `x_{t+1}`, and whether `x_{t+1}` is
/// terminal.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayStep<T> {
    pub taken: T,
    pub r: f64,
    pub terminated: bool,
}

/// A training episode relabelled in hindsight: the inputs `x_0..=x_T`, the `T` transitions
/// between them, and the action picked at `x_T` if the learner picked one there (SARSA at a
/// truncation).
#[derive(Debug, Clone, Copy)]
pub struct Replay<'a, I, T> {
    pub inputs: &'a [I],
    pub steps: &'a [ReplayStep<T>],
    pub last: Option<&'a T>,
}

impl<I, T> Replay<'_, I, T> {
    /// Transition `t`: `(x_t, step t, x_{t+1})`, and the action at `x_{t+1}` (a SARSA target).
    pub fn transition(&self, t: usize) -> (&I, &ReplayStep<T>, &I, Option<&T>) {
        let next = self.steps.get(t + 1).map(|s| &s.taken).or(self.last);
        (&self.inputs[t], &self.steps[t], &self.inputs[t + 1], next)
    }
}

/// A single-agent learner as the generic MAAL agent drives it (see the module docs).
pub trait StepLearner: Clone + Debug + PartialEq + Serialize + DeserializeOwned + Send {
    /// The policy input (a tabular state index, or a feature vector).
    type Input: Clone + Debug + Default + Send;
    /// What the learner took (an action index, or a network's action).
    type Taken: Clone + Debug + Send;

    /// A new episode starts (its step size and exploration rate).
    fn begin_episode(&mut self, _episode: u64, _config: &TrainConfig) {}

    /// The step at `x`: learn from `prev = (x_{t-1}, a_{t-1})` with the shaped reward `r`
    /// ending at `x` (`None`: none ends here, or the agent is frozen), and pick the action at
    /// `x`, exploring unless `at.frozen`. At an episode's end only a learner whose target
    /// needs it picks one.
    fn step(
        &mut self,
        prev: Option<(&Self::Input, &Self::Taken)>,
        r: f64,
        x: &Self::Input,
        at: StepAt,
        rng: &mut Rng,
    ) -> Result<Option<Self::Taken>, String>;

    /// Finish what [`StepLearner::step`] left for after the step's message is sent.
    fn settle(&mut self) {}

    /// A training episode is over: what the learner does with the whole episode, and its
    /// transitions once more relabelled in hindsight (`replay`, when the agent relabels).
    fn end_episode(&mut self, replay: Option<Replay<'_, Self::Input, Self::Taken>>) -> Result<(), String>;

    /// The update count and the last loss, for progress lines (`None`: a table's).
    fn progress(&self) -> Option<(u64, Option<f64>)>;

    /// The learner's shape by name, to refuse a checkpoint of another shape.
    fn shape(&self) -> String;

    /// Rebuild what a checkpoint does not hold (indices, caches).
    fn after_load(&mut self) {}

    /// The state index of a tabular input (`maal train --count-states`).
    fn tabular_state(_x: &Self::Input) -> Option<usize> {
        None
    }
}
