//! Per-episode and windowed metrics (see docs/design.md §2): success, PCR, PTR, score, oracle gap and
//! the `P^i` estimator error, all computed from the agents' [`StepReport`]s so the in-process
//! and the multi-process runtime measure the same thing.
//!
//! - prediction of observer `j` about agent `i` at step `t`: `argmax b^{i|j}_t`, `undecided`
//!   below the threshold; `undecided` is never correct.
//! - PTR of one (agent, observer) pair: `k / T`, `k` the first step from which the prediction is
//!   correct and stays correct to the end, `T` the episode length; 1 if the last prediction is
//!   wrong. The episode's PTR is the mean over pairs; `final_prediction_correct` the fraction of
//!   pairs whose last prediction is correct (0 or 1 with one follower). PCR over a window is the
//!   mean of `final_prediction_correct`.
//! - the estimator error is `KL(b_actual || b_hat)`, with `b_actual` the mean of the observers'
//!   actual beliefs, averaged over the episode's steps `t = 0..T`.
//! - the oracle gap is `T / T_oracle` over successful episodes only.

use serde::{Deserialize, Serialize};

use crate::belief::{kl_divergence, Belief, Prediction};
use crate::observers::ObserverWeights;
use crate::spec::EnvSpec;
use crate::wire::{Observation, StepReport, MAX_AGENTS};

/// One row of `metrics.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    pub episode: u64,
    /// Name of the leader's goal.
    pub goal: String,
    pub success: bool,
    pub terminated: bool,
    pub truncated: bool,
    pub steps: u32,
    pub ptr: f64,
    pub final_prediction_correct: f64,
    pub estimator_error: f64,
    pub oracle_steps: Option<u32>,
    pub oracle_gap: Option<f64>,
    /// Unshaped return of every agent, in spec order.
    pub returns: Vec<f64>,
    /// Shaped return `sum r_tilde` of every agent.
    pub shaped_returns: Vec<f64>,
    /// Domains scored per step (Simple Navigation): the episode's mean per-step team reward.
    /// `None` where the score is the mean return per agent (the maze).
    pub score: Option<f64>,
    /// Per (observer, target) pair, in the spec's recognition order, where the domain keeps
    /// them (Simple Navigation; empty for the maze, whose `ptr` is already per pair).
    pub pairs: Vec<PairOutcome>,
    /// Per agent, in spec order, where the domain has a place every agent heads for (Simple
    /// Navigation's target): how far it ended from it and whether it ever touched it. Empty
    /// elsewhere.
    pub arrivals: Vec<Arrival>,
    /// Per recognition pair and prefix length of the layout (pair by pair): the observer's
    /// prediction after that many moves was the true goal. Empty where the layout has none.
    pub prefix_correct: Vec<bool>,
}

/// Where one agent ended its episode relative to the place it heads for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Arrival {
    /// Distance from the agent's centre to the target at the last step.
    pub final_distance: f64,
    /// The agent came within the domain's touch distance at some step.
    pub reached: bool,
}

/// PTR and final correctness of one (observer, target) pair in one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PairOutcome {
    pub ptr: f64,
    pub correct: bool,
}

impl EpisodeMetrics {
    /// The episode's score: its own `score`, or the mean unshaped return per agent.
    pub fn score_value(&self) -> f64 {
        self.score.unwrap_or_else(|| self.returns.iter().sum::<f64>() / self.returns.len().max(1) as f64)
    }
}

/// How a domain's episodes are scored and which per-pair columns `metrics.csv` has.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MetricsLayout {
    /// Score = mean per-step team reward (a `score` column), instead of the mean return.
    pub step_score: bool,
    /// `(observer, target)` names of the pairs with their own columns.
    pub pair_names: Vec<(String, String)>,
    /// `final_distance_<agent>` and `reached_<agent>` columns (Simple Navigation).
    pub arrivals: bool,
    /// Prefix lengths (moves seen) at which each pair's prediction is kept, as
    /// `correct_at<t>_<observer>_on_<target>` columns (Simple Navigation: a quarter, half and
    /// three quarters of the episode; the end is `correct_<observer>_on_<target>`).
    pub prefix_steps: Vec<u32>,
}

/// At most this many prefix lengths per pair.
pub const MAX_PREFIXES: usize = 4;

impl MetricsLayout {
    /// The maze keeps the columns it always had; other domains score per step and keep every
    /// recognition pair.
    pub fn of(spec: &EnvSpec) -> Self {
        // the maze, and the one-agent control domains, whose score is the episode's return
        if matches!(spec.domain.as_str(), "maze" | "cartpole" | "pendulum") {
            return MetricsLayout::default();
        }
        let name = |i: usize| spec.agents[i].name.clone();
        MetricsLayout {
            step_score: true,
            pair_names: spec.recognition.iter().map(|&(o, t)| (name(o), name(t))).collect(),
            arrivals: spec.domain == "simple-navigation",
            prefix_steps: if spec.domain == "simple-navigation" { Self::prefixes(spec.max_steps) } else { Vec::new() },
        }
    }

    /// The prefix lengths kept for episodes of `max_steps`: a quarter, half and three quarters.
    pub fn prefixes(max_steps: u32) -> Vec<u32> {
        let m = max_steps;
        let mut v: Vec<u32> = [m / 4, m / 2, 3 * m / 4].into_iter().filter(|&t| t > 0 && t < m).collect();
        v.dedup();
        v
    }
}

#[derive(Debug, Clone, Copy)]
struct PairTrack {
    target: usize,
    observer: usize,
    correct_from: Option<u32>,
    last_correct: bool,
    /// The prediction at each of the layout's prefix lengths.
    at: [bool; MAX_PREFIXES],
}

/// Accumulates one episode's metrics step by step without allocating.
#[derive(Debug, Clone)]
pub struct EpisodeRecorder {
    threshold: f64,
    goal_names: Vec<String>,
    n_agents: usize,
    pairs: Vec<PairTrack>,
    /// Every recognised agent with its observers (ascending) and their equal weights.
    targets: Vec<(usize, Vec<usize>, ObserverWeights)>,
    layout: MetricsLayout,
    goals: [Option<usize>; MAX_AGENTS],
    returns: [f64; MAX_AGENTS],
    shaped: [f64; MAX_AGENTS],
    error_sum: f64,
    error_n: u32,
}

impl EpisodeRecorder {
    pub fn new(spec: &EnvSpec, threshold: f64) -> Self {
        Self::with_weights(spec, threshold, &[])
    }

    /// As [`Self::new`], with the observer weights `w_ij` of Eq. p (`observer_weights` of the
    /// config) for every recognised agent with that many observers, so the estimator error
    /// compares `P^i` with the same weighted mean the agent forms; equal weights otherwise.
    pub fn with_weights(spec: &EnvSpec, threshold: f64, observer_weights: &[f64]) -> Self {
        let n = spec.n_agents();
        let pairs = spec
            .recognition
            .iter()
            .map(|&(observer, target)| PairTrack {
                target,
                observer,
                correct_from: None,
                last_correct: false,
                at: [false; MAX_PREFIXES],
            })
            .collect();
        let mut targets: Vec<usize> = spec.recognition.iter().map(|&(_, t)| t).collect();
        targets.sort_unstable();
        targets.dedup();
        let targets: Vec<(usize, Vec<usize>, ObserverWeights)> = targets
            .into_iter()
            .map(|t| {
                let obs = spec.observers_of(t);
                let w = ObserverWeights::configured_or_uniform(observer_weights, obs.len());
                (t, obs, w)
            })
            .collect();
        let layout = MetricsLayout::of(spec);
        EpisodeRecorder {
            threshold,
            goal_names: spec.goal_names.clone(),
            n_agents: n,
            pairs,
            targets,
            layout,
            goals: [None; MAX_AGENTS],
            returns: [0.0; MAX_AGENTS],
            shaped: [0.0; MAX_AGENTS],
            error_sum: 0.0,
            error_n: 0,
        }
    }

    /// Start an episode; `goals[i]` is agent `i`'s private goal.
    pub fn begin(&mut self, goals: &[Option<usize>]) {
        self.goals = [None; MAX_AGENTS];
        self.goals[..goals.len()].copy_from_slice(goals);
        self.returns = [0.0; MAX_AGENTS];
        self.shaped = [0.0; MAX_AGENTS];
        self.error_sum = 0.0;
        self.error_n = 0;
        for p in &mut self.pairs {
            p.correct_from = None;
            p.last_correct = false;
            p.at = [false; MAX_PREFIXES];
        }
    }

    /// Record observation `t` (unshaped rewards for `t - 1`) and the reports made at `t`.
    /// Reports must have been validated (`WireBelief::decode`) by whoever received them.
    pub fn record_step(&mut self, t: u32, obs: &[Observation], reports: &[StepReport]) {
        for i in 0..self.n_agents {
            self.returns[i] += obs[i].reward;
            self.shaped[i] += reports[i].shaped_reward;
        }
        for p in &mut self.pairs {
            let correct = match (self.goals[p.target], reports[p.observer].beliefs[p.target].probs_unchecked()) {
                (Some(g), Some(b)) => Belief::predict_slice(b, self.threshold).is_correct(g),
                _ => false,
            };
            if correct && p.correct_from.is_none() {
                p.correct_from = Some(t);
            } else if !correct {
                p.correct_from = None;
            }
            p.last_correct = correct;
            if let Some(k) = self.layout.prefix_steps.iter().position(|&s| s == t) {
                p.at[k] = correct;
            }
        }
        let mut actual = [Belief::uniform(1); MAX_AGENTS];
        for (target, observers, weights) in &self.targets {
            let Some(estimate) = reports[*target].estimate.decode_unchecked() else {
                continue;
            };
            let mut k = 0;
            for &j in observers {
                if let Some(b) = reports[j].beliefs[*target].decode_unchecked() {
                    actual[k] = b;
                    k += 1;
                }
            }
            if k == observers.len() && k > 0 {
                let mean = weights.aggregate(&actual[..k]);
                self.error_sum += kl_divergence(&mean, &estimate);
                self.error_n += 1;
            }
        }
    }

    /// Close the episode of length `steps` (the number of joint actions taken).
    pub fn finish(&self, episode: u64, steps: u32, last: &Observation, oracle_steps: Option<u32>) -> EpisodeMetrics {
        let mut ptr_sum = 0.0;
        let mut correct = 0.0;
        for p in &self.pairs {
            ptr_sum += pair_ptr(p.correct_from.filter(|_| p.last_correct), steps);
            if p.last_correct {
                correct += 1.0;
            }
        }
        let n_pairs = self.pairs.len().max(1) as f64;
        let success = last.success();
        let goal =
            self.goals.iter().flatten().next().map(|&g| self.goal_names[g].clone()).unwrap_or_else(|| "-".into());
        let n = self.n_agents;
        let score = self.layout.step_score.then(|| {
            let total: f64 = self.returns[..n].iter().sum();
            total / n as f64 / steps.max(1) as f64
        });
        let pairs = if self.layout.pair_names.is_empty() {
            Vec::new()
        } else {
            self.pairs
                .iter()
                .map(|p| PairOutcome {
                    ptr: pair_ptr(p.correct_from.filter(|_| p.last_correct), steps),
                    correct: p.last_correct,
                })
                .collect()
        };
        EpisodeMetrics {
            episode,
            goal,
            success,
            terminated: last.terminated(),
            truncated: last.truncated(),
            steps,
            ptr: ptr_sum / n_pairs,
            final_prediction_correct: correct / n_pairs,
            estimator_error: if self.error_n > 0 { self.error_sum / self.error_n as f64 } else { 0.0 },
            oracle_steps,
            oracle_gap: match (success, oracle_steps) {
                (true, Some(o)) if o > 0 => Some(steps as f64 / o as f64),
                _ => None,
            },
            returns: self.returns[..self.n_agents].to_vec(),
            shaped_returns: self.shaped[..self.n_agents].to_vec(),
            score,
            pairs,
            arrivals: Vec::new(),
            prefix_correct: self
                .pairs
                .iter()
                .flat_map(|p| p.at[..self.layout.prefix_steps.len()].iter().copied())
                .collect(),
        }
    }
}

/// PTR of one pair: `k / T` if correct from step `k` to the end, else 1.
pub fn pair_ptr(correct_from: Option<u32>, steps: u32) -> f64 {
    match correct_from {
        Some(k) if steps > 0 => k as f64 / steps as f64,
        Some(_) => 0.0,
        None => 1.0,
    }
}

/// PTR from a sequence of per-step predictions `t = 0..=T` (used by tests and reports).
pub fn ptr_of_predictions(predictions: &[Prediction], goal: usize) -> f64 {
    let steps = predictions.len().saturating_sub(1) as u32;
    let mut from = None;
    for (t, p) in predictions.iter().enumerate() {
        if p.is_correct(goal) {
            from.get_or_insert(t as u32);
        } else {
            from = None;
        }
    }
    pair_ptr(from, steps)
}

/// Metrics over a window of episodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowSummary {
    pub episodes: usize,
    pub first_episode: u64,
    pub success_rate: f64,
    /// Mean unshaped return per agent.
    pub score: f64,
    /// Mean shaped return per agent.
    pub shaped_score: f64,
    pub pcr: f64,
    pub ptr: f64,
    /// Mean over the window's successful episodes; `None` if there were none.
    pub oracle_gap: Option<f64>,
    pub estimator_error: f64,
    pub mean_steps: f64,
    /// Per recognition pair (domains that keep them): PCR and PTR, in the spec's order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pair_pcr: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pair_ptr: Vec<f64>,
    /// Per goal (domains with goals; by goal name): the episodes with that goal and their
    /// success rate, so a goal the team never reaches shows without a script (issue 31).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_goal: Vec<GoalSuccess>,
}

/// One goal's episodes in a window and how often they succeeded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalSuccess {
    pub goal: String,
    pub episodes: usize,
    pub success_rate: f64,
}

/// Episodes and successes per goal name, the goal-less (`-`) left out.
fn count_goals(counts: &mut std::collections::BTreeMap<String, (usize, usize)>, goal: &str, success: bool) {
    if goal == "-" {
        return;
    }
    // every episode passes here: a goal's name is copied only the first time it is seen
    if !counts.contains_key(goal) {
        counts.insert(goal.to_string(), (0, 0));
    }
    let c = counts.get_mut(goal).expect("inserted above");
    c.0 += 1;
    c.1 += success as usize;
}

fn goal_successes(counts: &std::collections::BTreeMap<String, (usize, usize)>) -> Vec<GoalSuccess> {
    counts
        .iter()
        .map(|(g, &(n, k))| GoalSuccess { goal: g.clone(), episodes: n, success_rate: k as f64 / n as f64 })
        .collect()
}

impl WindowSummary {
    /// `success per goal: A 0.998 (512), B ...` with a leading two spaces, or nothing for a
    /// domain without goals.
    pub fn per_goal_text(&self) -> String {
        if self.per_goal.is_empty() {
            return String::new();
        }
        let parts: Vec<String> =
            self.per_goal.iter().map(|g| format!("{} {:.3} ({})", g.goal, g.success_rate, g.episodes)).collect();
        format!("  success per goal: {}\n", parts.join(", "))
    }

    pub fn of(rows: &[EpisodeMetrics]) -> Self {
        let n = rows.len().max(1) as f64;
        let mean = |f: &dyn Fn(&EpisodeMetrics) -> f64| rows.iter().map(f).sum::<f64>() / n;
        let per_agent = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let n_pairs = rows.first().map_or(0, |r| r.pairs.len());
        let pair_mean = |f: &dyn Fn(&PairOutcome) -> f64| -> Vec<f64> {
            (0..n_pairs).map(|k| mean(&|r| r.pairs.get(k).map_or(0.0, f))).collect()
        };
        let gaps: Vec<f64> = rows.iter().filter_map(|r| r.oracle_gap).collect();
        let mut goals = std::collections::BTreeMap::new();
        for r in rows {
            count_goals(&mut goals, &r.goal, r.success);
        }
        WindowSummary {
            episodes: rows.len(),
            first_episode: rows.first().map(|r| r.episode).unwrap_or(0),
            success_rate: mean(&|r| r.success as u8 as f64),
            score: mean(&|r| r.score_value()),
            shaped_score: mean(&|r| per_agent(&r.shaped_returns)),
            pcr: mean(&|r| r.final_prediction_correct),
            ptr: mean(&|r| r.ptr),
            oracle_gap: (!gaps.is_empty()).then(|| gaps.iter().sum::<f64>() / gaps.len() as f64),
            estimator_error: mean(&|r| r.estimator_error),
            mean_steps: mean(&|r| r.steps as f64),
            pair_pcr: pair_mean(&|p| p.correct as u8 as f64),
            pair_ptr: pair_mean(&|p| p.ptr),
            per_goal: goal_successes(&goals),
        }
    }

    /// The last `fraction` of `rows` (at least one episode).
    pub fn of_tail(rows: &[EpisodeMetrics], fraction: f64) -> Self {
        let k = tail_len(rows.len(), fraction);
        Self::of(&rows[rows.len() - k..])
    }
}

/// How many of `n` episodes the last `fraction` holds (at least one, if there are any).
pub fn tail_len(n: usize, fraction: f64) -> usize {
    ((n as f64 * fraction).ceil() as usize).clamp(1.min(n), n)
}

/// Running sums of a window's metrics, fed in episode order: [`WindowSummary::of`] over the
/// same rows, to the bit (the sums are taken in the same order from the same start, `-0.0`
/// as Rust's `Sum` for floats), without keeping the rows. A run's memory stays flat in its
/// episode count.
#[derive(Debug, Clone, Default)]
pub struct WindowAccumulator {
    episodes: usize,
    first_episode: Option<u64>,
    sums: [f64; 7],
    gaps: (f64, usize),
    n_pairs: Option<usize>,
    pair_correct: Vec<f64>,
    pair_ptr: Vec<f64>,
    goals: std::collections::BTreeMap<String, (usize, usize)>,
}

impl WindowAccumulator {
    const ZERO: f64 = -0.0;

    pub fn new() -> Self {
        WindowAccumulator { sums: [Self::ZERO; 7], gaps: (Self::ZERO, 0), ..Default::default() }
    }

    pub fn add(&mut self, r: &EpisodeMetrics) {
        let per_agent = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        self.first_episode.get_or_insert(r.episode);
        self.episodes += 1;
        count_goals(&mut self.goals, &r.goal, r.success);
        let values = [
            r.success as u8 as f64,
            r.score_value(),
            per_agent(&r.shaped_returns),
            r.final_prediction_correct,
            r.ptr,
            r.estimator_error,
            r.steps as f64,
        ];
        for (s, v) in self.sums.iter_mut().zip(values) {
            *s += v;
        }
        if let Some(g) = r.oracle_gap {
            self.gaps.0 += g;
            self.gaps.1 += 1;
        }
        let n_pairs = *self.n_pairs.get_or_insert(r.pairs.len());
        if self.pair_correct.len() != n_pairs {
            self.pair_correct = vec![Self::ZERO; n_pairs];
            self.pair_ptr = vec![Self::ZERO; n_pairs];
        }
        for k in 0..n_pairs {
            self.pair_correct[k] += r.pairs.get(k).map_or(0.0, |p| p.correct as u8 as f64);
            self.pair_ptr[k] += r.pairs.get(k).map_or(0.0, |p| p.ptr);
        }
    }

    pub fn episodes(&self) -> usize {
        self.episodes
    }

    pub fn summary(&self) -> WindowSummary {
        let n = self.episodes.max(1) as f64;
        let [success, score, shaped, pcr, ptr, est, steps] = self.sums.map(|s| s / n);
        WindowSummary {
            episodes: self.episodes,
            first_episode: self.first_episode.unwrap_or(0),
            success_rate: success,
            score,
            shaped_score: shaped,
            pcr,
            ptr,
            oracle_gap: (self.gaps.1 > 0).then(|| self.gaps.0 / self.gaps.1 as f64),
            estimator_error: est,
            mean_steps: steps,
            pair_pcr: self.pair_correct.iter().map(|s| s / n).collect(),
            pair_ptr: self.pair_ptr.iter().map(|s| s / n).collect(),
            per_goal: goal_successes(&self.goals),
        }
    }
}

/// A run's two summaries, streamed: every episode, and the last `fraction` of the `total` the
/// run will have.
#[derive(Debug, Clone)]
pub struct RunAccumulator {
    pub all: WindowAccumulator,
    pub tail: WindowAccumulator,
    tail_from: usize,
}

impl RunAccumulator {
    pub fn new(total: usize, fraction: f64) -> Self {
        let tail_from = total - tail_len(total, fraction);
        RunAccumulator { all: WindowAccumulator::new(), tail: WindowAccumulator::new(), tail_from }
    }

    /// The run's next episode.
    pub fn add(&mut self, r: &EpisodeMetrics) {
        if self.all.episodes() >= self.tail_from {
            self.tail.add(r);
        }
        self.all.add(r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streamed_summaries_equal_the_summaries_of_the_rows() {
        // rows with every field varying, pairs and gaps on some
        let rows: Vec<EpisodeMetrics> = (0..1003u64)
            .map(|i| {
                let x = ((i * 7919) % 1000) as f64 / 997.0;
                let mut r = row(i % 3 == 0, x);
                r.episode = i;
                r.goal = ["A", "B", "-", "C"][(i % 4) as usize].into();
                r.steps = (i % 17) as u32;
                r.estimator_error = x * x;
                r.oracle_gap = (i % 5 == 0).then_some(1.0 + x);
                r.returns = vec![x, -x / 3.0];
                r.shaped_returns = vec![x + 0.1, x * 0.7];
                r.score = (i % 2 == 0).then_some(-x);
                r.pairs =
                    vec![PairOutcome { ptr: x / 2.0, correct: i % 4 == 0 }, PairOutcome { ptr: x, correct: true }];
                r
            })
            .collect();
        for (n, fraction) in [(1003, 0.1), (1003, 1.0), (10, 0.01), (1, 0.5), (0, 0.1)] {
            let mut acc = RunAccumulator::new(n, fraction);
            rows[..n].iter().for_each(|r| acc.add(r));
            assert_eq!(acc.all.summary(), WindowSummary::of(&rows[..n]), "all of {n}");
            assert_eq!(acc.tail.summary(), WindowSummary::of_tail(&rows[..n], fraction), "tail of {n} at {fraction}");
        }
    }

    #[test]
    fn success_per_goal_counts_each_goals_episodes() {
        let mut rows: Vec<EpisodeMetrics> = Vec::new();
        for (goal, success) in [("B", true), ("A", false), ("B", false), ("B", true), ("-", true), ("A", false)] {
            let mut r = row(success, 0.0);
            r.goal = goal.into();
            rows.push(r);
        }
        let s = WindowSummary::of(&rows);
        let g = |name: &str, n: usize, rate: f64| GoalSuccess { goal: name.into(), episodes: n, success_rate: rate };
        assert_eq!(s.per_goal, vec![g("A", 2, 0.0), g("B", 3, 2.0 / 3.0)]);
        assert_eq!(s.per_goal_text(), "  success per goal: A 0.000 (2), B 0.667 (3)\n");
        let mut acc = WindowAccumulator::new();
        rows.iter().for_each(|r| acc.add(r));
        assert_eq!(acc.summary().per_goal, s.per_goal);
        // no goals, no line, no key in summary.json
        rows.iter_mut().for_each(|r| r.goal = "-".into());
        let none = WindowSummary::of(&rows);
        assert!(none.per_goal.is_empty() && none.per_goal_text().is_empty());
        assert!(!serde_json::to_string(&none).unwrap().contains("per_goal"));
    }

    fn row(correct: bool, ptr: f64) -> EpisodeMetrics {
        EpisodeMetrics {
            episode: 0,
            goal: "A".into(),
            success: correct,
            terminated: true,
            truncated: false,
            steps: 10,
            ptr,
            final_prediction_correct: correct as u8 as f64,
            estimator_error: 0.0,
            oracle_steps: Some(5),
            oracle_gap: correct.then_some(2.0),
            returns: vec![1.0, 0.5],
            shaped_returns: vec![1.5, 0.5],
            score: None,
            pairs: Vec::new(),
            arrivals: Vec::new(),
            prefix_correct: Vec::new(),
        }
    }

    #[test]
    fn pcr_of_the_papers_example() {
        let rows: Vec<_> = (0..1000).map(|i| row(i < 415, 0.5)).collect();
        let s = WindowSummary::of(&rows);
        assert!((s.pcr - 0.415).abs() < 1e-12);
        assert!((s.success_rate - 0.415).abs() < 1e-12);
        assert!((s.score - 0.75).abs() < 1e-12);
        assert!((s.shaped_score - 1.0).abs() < 1e-12);
        assert_eq!(s.oracle_gap, Some(2.0));
    }

    #[test]
    fn ptr_of_the_papers_example() {
        // correct from step 15 to the end of a 50-step episode: 15 / 50
        let preds: Vec<_> =
            (0..=50).map(|t| if t >= 15 || t % 2 == 1 { Prediction::Goal(2) } else { Prediction::Undecided }).collect();
        assert!((ptr_of_predictions(&preds, 2) - 0.3).abs() < 1e-12);
        assert!((pair_ptr(Some(15), 50) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn wrong_last_prediction_is_ptr_one() {
        let mut preds = vec![Prediction::Goal(1); 10];
        preds.push(Prediction::Goal(0));
        assert_eq!(ptr_of_predictions(&preds, 1), 1.0);
        preds.push(Prediction::Undecided);
        assert_eq!(ptr_of_predictions(&preds, 0), 1.0);
    }

    /// A leader and a follower who recognises it, with two goals, A and B.
    fn two_agents(domain: &str, names: [&str; 2], n_cells: usize, max_steps: u32) -> EnvSpec {
        use crate::spec::{AgentSpec, Role, Space};
        let agent = |name: &str, role| AgentSpec {
            name: name.into(),
            role,
            observation: Space::Box { low: 0.0, high: 3.0, shape: 2 },
            action: Space::Discrete { n: 5 },
        };
        EnvSpec {
            domain: domain.into(),
            agents: vec![agent(names[0], Role::Leader), agent(names[1], Role::Follower)],
            goal_names: vec!["A".into(), "B".into()],
            recognition: vec![(1, 0)],
            observes: vec![vec![1], vec![0]],
            n_cells,
            goal_values: None,
            max_steps,
        }
    }

    #[test]
    fn recorder_from_reports_by_hand() {
        use crate::wire::{WireBelief, FLAG_SUCCESS, FLAG_TERMINATED};
        let spec = two_agents("maze", ["leader", "follower"], 4, 50);
        let mut rec = EpisodeRecorder::new(&spec, 0.5);
        rec.begin(&[Some(1), None]);
        // follower's belief about the leader at t = 0..=4: undecided, B, A, B, B -> PTR 3/4
        let follower_beliefs = [[0.5, 0.5], [0.3, 0.7], [0.6, 0.4], [0.2, 0.8], [0.1, 0.9]];
        // the leader's estimate is the actual belief except at t = 1
        for (t, fb) in follower_beliefs.iter().enumerate() {
            let actual = Belief::from_probs(fb).unwrap();
            let estimate = if t == 1 { Belief::uniform(2) } else { actual };
            let mut obs = [Observation::empty(0, 2), Observation::empty(1, 2)];
            obs[0].reward = if t > 0 { -0.01 } else { 0.0 };
            obs[1].reward = 0.5 * t as f64;
            let mut reports = [StepReport::empty(0), StepReport::empty(1)];
            reports[0].estimate = WireBelief::from(&estimate);
            reports[0].shaped_reward = 1.0;
            reports[1].beliefs[0] = WireBelief::from(&actual);
            if t == 4 {
                obs[0].flags = FLAG_TERMINATED | FLAG_SUCCESS;
            }
            rec.record_step(t as u32, &obs, &reports);
            if t == 4 {
                let m = rec.finish(7, 4, &obs[0], Some(2));
                assert_eq!(m.goal, "B");
                assert!((m.ptr - 0.75).abs() < 1e-12, "{}", m.ptr);
                assert_eq!(m.final_prediction_correct, 1.0);
                assert!((m.returns[0] + 0.04).abs() < 1e-12);
                assert!((m.returns[1] - 5.0).abs() < 1e-12);
                assert_eq!(m.shaped_returns[0], 5.0);
                assert_eq!(m.oracle_gap, Some(2.0));
                let err = kl_divergence(&Belief::from_probs(&[0.3, 0.7]).unwrap(), &Belief::uniform(2)) / 5.0;
                assert!((m.estimator_error - err).abs() < 1e-12);
            }
        }
    }

    /// Simple Navigation keeps each pair's prediction at a quarter, half and three quarters of
    /// the episode (here 4 steps: after 1, 2 and 3 moves) and has per-agent arrival columns.
    #[test]
    fn the_prediction_at_each_prefix_length() {
        use crate::wire::WireBelief;
        let spec = two_agents("simple-navigation", ["agent1", "agent2"], 0, 4);
        let layout = MetricsLayout::of(&spec);
        assert_eq!((layout.prefix_steps.clone(), layout.arrivals), (vec![1, 2, 3], true));
        let mut rec = EpisodeRecorder::new(&spec, 0.5);
        for episode in 0..2 {
            rec.begin(&[Some(1), Some(1)]);
            // after 0..=4 moves: undecided, B, A, B, A (the second episode: B throughout)
            let beliefs = [[0.5, 0.5], [0.3, 0.7], [0.6, 0.4], [0.2, 0.8], [0.9, 0.1]];
            let obs = [Observation::empty(0, 2), Observation::empty(1, 2)];
            for (t, b) in beliefs.iter().enumerate() {
                let b = if episode == 1 { [0.2, 0.8] } else { *b };
                let mut reports = [StepReport::empty(0), StepReport::empty(1)];
                reports[1].beliefs[0] = WireBelief::from(&Belief::from_probs(&b).unwrap());
                rec.record_step(t as u32, &obs, &reports);
            }
            let m = rec.finish(episode, 4, &obs[0], None);
            let want = if episode == 0 { vec![true, false, true] } else { vec![true; 3] };
            assert_eq!(m.prefix_correct, want, "episode {episode}");
            assert_eq!(m.pairs[0].correct, episode == 1);
        }
    }

    /// With observer weights set, the estimator error compares P^i with the weighted mean of
    /// the observers' beliefs, the one the agent forms (Eq. p), not the equal-weight mean.
    #[test]
    fn estimator_error_uses_the_observer_weights() {
        use crate::spec::{AgentSpec, Role, Space};
        use crate::wire::WireBelief;
        let agent = |name: &str, role| AgentSpec {
            name: name.into(),
            role,
            observation: Space::Box { low: 0.0, high: 3.0, shape: 3 },
            action: Space::Discrete { n: 5 },
        };
        let spec = EnvSpec {
            domain: "maze".into(),
            agents: vec![agent("leader", Role::Leader), agent("f1", Role::Follower), agent("f2", Role::Follower)],
            goal_names: vec!["A".into(), "B".into()],
            recognition: vec![(1, 0), (2, 0)],
            observes: vec![vec![1, 2], vec![0, 2], vec![0, 1]],
            n_cells: 4,
            goal_values: None,
            max_steps: 50,
        };
        let (b1, b2) = (Belief::from_probs(&[0.9, 0.1]).unwrap(), Belief::from_probs(&[0.1, 0.9]).unwrap());
        // weights 3 : 1 -> the leader's centralized P^i is (0.7, 0.3)
        let estimate = Belief::from_probs(&[0.7, 0.3]).unwrap();
        let mut reports = [StepReport::empty(0), StepReport::empty(1), StepReport::empty(2)];
        reports[0].estimate = WireBelief::from(&estimate);
        reports[1].beliefs[0] = WireBelief::from(&b1);
        reports[2].beliefs[0] = WireBelief::from(&b2);
        let obs = [Observation::empty(0, 3), Observation::empty(1, 3), Observation::empty(2, 3)];
        let error = |rec: &mut EpisodeRecorder| {
            rec.begin(&[Some(0), None, None]);
            rec.record_step(0, &obs, &reports);
            rec.finish(0, 0, &obs[0], None).estimator_error
        };
        assert!(error(&mut EpisodeRecorder::with_weights(&spec, 0.5, &[3.0, 1.0])).abs() < 1e-12);
        assert!(error(&mut EpisodeRecorder::new(&spec, 0.5)) > 0.05, "equal weights see a gap");
    }

    #[test]
    fn tail_window() {
        let rows: Vec<_> = (0..20).map(|i| row(i >= 18, 0.5)).collect();
        let s = WindowSummary::of_tail(&rows, 0.1);
        assert_eq!(s.episodes, 2);
        assert_eq!(s.pcr, 1.0);
    }
}
