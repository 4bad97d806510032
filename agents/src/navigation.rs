//! Simple Navigation's agents before any learner exists (`--method scripted`): plan
//! recognition with a goal-directed Boltzmann model, `P^i` (centralized or `observer-model`),
//! the legibility gain, and a one-step lookahead policy. It exercises every MAAL piece on the
//! particle domain.
//!
//! **Recognition** (Eq. update_belief with the floor of `maal_shared::belief`): observer `o`
//! models target `t` as heading for landmark `g` with
//! `p(a | s, g) ∝ exp(kappa * cos angle(u_a, l_g - p_t))`, `u_a` the action's unit control,
//! normalised over the 5 discrete moves; for continuous actions the density is a von Mises over
//! the control's angle, whose normaliser does not depend on `g`, so the likelihood is
//! `exp(kappa * cos)`, and 1 for a zero control. The geometry is `o`'s observation at the
//! step the action was taken (`t`'s relative position and the landmarks').
//!
//! **`P^i`** (Eq. p): `centralized`, the observers' actual beliefs; `observer-model`, the agent
//! runs its observers' recognizer on its own moves, from its own observation. With a fixed,
//! shared recognizer the two differ only by the `f32` rounding of the observations, which the
//! logged estimator error shows. `action-inference` is the maze's and is refused here.
//!
//! **KLG and shaping** (Eq. delta_Dkl, Eq. reward_shaping): `KLG_t = ln b_hat_t(g) -
//! ln b_hat_{t-1}(g)`, `r_tilde = r + beta * KLG`, with `g` the leader's target, or for a
//! follower its current prediction (no term while undecided).
//!
//! **Policy**: each step, the discrete move with the best one-step objective: minus the
//! distance to the agent's goal after the move takes effect (MPE moves the position with the
//! old velocity first, so a move shows two steps on: `p + v dt + (v (1 - damping) + 5 u dt)
//! dt`), plus `beta` times the KLG that the agent's `P^i` predicts for that move. A follower's
//! goal is its predicted target; undecided, it holds still. Ties go to the lower index.

use std::path::Path;

use serde::{Deserialize, Serialize};

use maal_shared::belief::{Belief, Prediction};
use maal_shared::config::{PiMode, TrainConfig};
use maal_shared::legibility::{legibility_gain, shaped_reward};
use maal_shared::observers::ObserverWeights;
use maal_shared::particle::{self as mpe, continuous_action_of, continuous_control, discrete_control};
use maal_shared::rundir::{save_checkpoint, RunDir, RunDirError};
use maal_shared::seeding::{agent_rng, Rng};
use maal_shared::spec::{EnvSpec, Space};
use maal_shared::wire::{ActionData, MessageHeader, Observation, StepReport, WireBelief, MAX_AGENTS, MAX_GOALS};

use crate::actor::Agent;
use crate::agent::{AgentError, BuildError};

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
    /// `p(u | from, g)` for every goal `g` at `directions[g] = l_g - p` into `out`.
    pub fn likelihoods(&self, u: [f64; 2], directions: &[[f64; 2]], out: &mut [f64]) {
        for (l, d) in out.iter_mut().zip(directions) {
            let score = (self.kappa * cos_angle(u, *d)).exp();
            *l = if self.continuous {
                if u == [0.0, 0.0] {
                    1.0
                } else {
                    score
                }
            } else {
                let z: f64 = (0..mpe::N_DISCRETE)
                    .map(|a| (self.kappa * cos_angle(discrete_control(a).expect("0..5"), *d)).exp())
                    .sum();
                score / z
            };
        }
    }
}

/// The unit control an action carries on the wire, `None` before the first step.
fn control_of(a: &ActionData) -> Option<[f64; 2]> {
    if a.dim as usize == mpe::CONTINUOUS_DIM {
        Some(continuous_control(&a.continuous[..mpe::CONTINUOUS_DIM]))
    } else {
        a.discrete_index().and_then(discrete_control)
    }
}

/// What survives episodes (the scripted agent learns nothing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavState {
    pub id: usize,
    pub next_episode: u64,
    pub rng: Rng,
}

pub struct NavAgent {
    state: NavState,
    spec: EnvSpec,
    config: TrainConfig,
    recognizer: BoltzmannRecognizer,
    n_landmarks: usize,
    n_obstacles: usize,
    /// The agents this one recognises, and where each sits in its observation.
    targets: Vec<(usize, usize)>,
    observers: Vec<usize>,
    weights: Option<ObserverWeights>,
    // the current episode
    episode: u64,
    step: u32,
    observed: bool,
    acted: bool,
    obs: Observation,
    beliefs: [Option<Belief>; MAX_AGENTS],
    /// `observer-model`: the agent's own run of its observers' recognizer.
    self_model: Belief,
    received: Option<Belief>,
    prev_estimate: Option<Belief>,
    report: StepReport,
}

impl NavAgent {
    pub fn new(id: usize, spec: &EnvSpec, config: &TrainConfig) -> Result<Self, AgentError> {
        let unsupported = |message: &str| AgentError::Unsupported { agent: id, message: message.into() };
        if config.pi == PiMode::ActionInference {
            return Err(unsupported(
                "P^i action-inference is the maze's estimator; Simple Navigation runs centralized or observer-model",
            ));
        }
        let observes = &spec.observes[id];
        let targets = spec
            .targets_of(id)
            .into_iter()
            .map(|t| (t, observes.iter().position(|&j| j == t).expect("a recognised agent is observed")))
            .collect();
        let observers = spec.observers_of(id);
        // Eq. p's weights: the config's when it gives one per observer, equal otherwise
        let weights = (!observers.is_empty())
            .then(|| ObserverWeights::configured_or_uniform(&config.observer_weights, observers.len()));
        let n_goals = spec.n_goals();
        Ok(NavAgent {
            state: NavState { id, next_episode: 0, rng: agent_rng(config.seed, id) },
            spec: spec.clone(),
            config: config.clone(),
            recognizer: BoltzmannRecognizer {
                kappa: config.env.kappa,
                continuous: matches!(spec.agents[id].action, Space::Box { .. }),
            },
            n_landmarks: n_goals,
            n_obstacles: config.env.obstacles,
            targets,
            observers,
            weights,
            episode: 0,
            step: 0,
            observed: false,
            acted: false,
            obs: Observation::empty(id, spec.n_agents()),
            beliefs: [None; MAX_AGENTS],
            self_model: Belief::uniform(n_goals),
            received: None,
            prev_estimate: None,
            report: StepReport::empty(id),
        })
    }

    pub fn build(
        id: usize,
        spec: &EnvSpec,
        config: &TrainConfig,
        from: Option<(&RunDir, u64)>,
    ) -> Result<Self, BuildError> {
        let mut a = NavAgent::new(id, spec, config)?;
        if let Some((dir, episodes)) = from {
            let path = dir.agent_checkpoint(episodes, id);
            let state: NavState = maal_shared::rundir::load_checkpoint(&path)?;
            if state.next_episode != episodes || state.id != id {
                return Err(BuildError::Mismatch {
                    path: path.display().to_string(),
                    found: state.next_episode,
                    expected: episodes,
                });
            }
            a.state = state;
        }
        Ok(a)
    }

    fn value(o: &Observation, k: usize) -> f64 {
        o.features[k] as f64
    }

    /// Landmark `g` relative to this agent in observation `o`.
    fn landmark(o: &Observation, g: usize) -> [f64; 2] {
        [Self::value(o, 4 + 2 * g), Self::value(o, 5 + 2 * g)]
    }

    /// The observed agent in slot `slot` of this agent's observation: relative position.
    fn observed_pos(&self, o: &Observation, slot: usize) -> [f64; 2] {
        let base = 4 + 2 * (self.n_landmarks + self.n_obstacles) + 6 * slot;
        [Self::value(o, base), Self::value(o, base + 1)]
    }

    fn directions_from(&self, o: &Observation, from: [f64; 2], out: &mut [[f64; 2]; MAX_GOALS]) {
        for (g, d) in out.iter_mut().enumerate().take(self.n_landmarks) {
            let l = Self::landmark(o, g);
            *d = [l[0] - from[0], l[1] - from[1]];
        }
    }

    fn update(&self, belief: &mut Belief, u: [f64; 2], directions: &[[f64; 2]]) {
        let mut lik = [0.0; MAX_GOALS];
        self.recognizer.likelihoods(u, &directions[..self.n_landmarks], &mut lik[..self.n_landmarks]);
        belief.update(|g| lik[g]);
    }

    /// The goal this agent pursues and is legible about: the leader's target, a follower's
    /// prediction of the first agent it recognises (`None` while undecided).
    fn own_goal(&self) -> Option<usize> {
        if let Some(g) = self.obs.own_goal() {
            return Some(g);
        }
        let (t, _) = *self.targets.first()?;
        match self.beliefs[t]?.predict(self.config.undecided_threshold) {
            Prediction::Goal(g) => Some(g),
            Prediction::Undecided => None,
        }
    }

    fn current_estimate(&self) -> Result<Option<Belief>, AgentError> {
        if self.observers.is_empty() {
            return Ok(None);
        }
        Ok(Some(match self.config.pi {
            PiMode::Centralized => {
                self.received.ok_or(AgentError::MissingObserverBeliefs { agent: self.state.id, step: self.step })?
            }
            _ => self.self_model,
        }))
    }

    /// The lookahead policy: the discrete move with the best one-step objective.
    fn choose(&self, goal: Option<usize>, estimate: Option<&Belief>) -> usize {
        let Some(g) = goal else { return 0 };
        let o = &self.obs;
        let v = [Self::value(o, 0), Self::value(o, 1)];
        let l = Self::landmark(o, g);
        let keep = 1.0 - mpe::DAMPING;
        let mut directions = [[0.0; 2]; MAX_GOALS];
        self.directions_from(o, [0.0, 0.0], &mut directions);
        let mut best = (f64::NEG_INFINITY, 0);
        for a in 0..mpe::N_DISCRETE {
            let u = discrete_control(a).expect("0..5");
            let v1 = [v[0] * keep + u[0] * mpe::SENSITIVITY * mpe::DT, v[1] * keep + u[1] * mpe::SENSITIVITY * mpe::DT];
            let p2 = [v[0] * mpe::DT + v1[0] * mpe::DT, v[1] * mpe::DT + v1[1] * mpe::DT];
            let mut j = -((l[0] - p2[0]).powi(2) + (l[1] - p2[1]).powi(2)).sqrt();
            if let (Some(b), true) = (estimate, self.config.beta > 0.0) {
                let mut next = *b;
                self.update(&mut next, u, &directions);
                j += self.config.beta * legibility_gain(Some(b), &next, g);
            }
            if j > best.0 {
                best = (j, a);
            }
        }
        best.1
    }
}

impl Agent for NavAgent {
    fn id(&self) -> usize {
        self.state.id
    }

    fn observe(&mut self, obs: &Observation) -> Result<(), AgentError> {
        let id = self.state.id;
        let h = obs.header;
        let last = crate::actor::Progress {
            observed: self.observed,
            episode: self.episode,
            step: self.step,
            done: self.obs.done(),
            acted: self.acted,
        };
        crate::actor::check_observation(id, &self.spec, obs, last, self.state.next_episode)?;
        let ng = self.n_landmarks;
        if h.step == 0 {
            self.episode = h.episode;
            self.beliefs = [None; MAX_AGENTS];
            for &(t, _) in &self.targets {
                self.beliefs[t] = Some(Belief::uniform(ng));
            }
            self.self_model = Belief::uniform(ng);
            self.prev_estimate = None;
        } else {
            let prev = self.obs;
            let mut directions = [[0.0; 2]; MAX_GOALS];
            for &(t, slot) in &self.targets {
                let Some(u) = control_of(&obs.last_actions[t]) else {
                    return Err(AgentError::Unsupported {
                        agent: id,
                        message: format!("no action of agent {t} at step {}", h.step),
                    });
                };
                let from = self.observed_pos(&prev, slot);
                self.directions_from(&prev, from, &mut directions);
                let mut b = self.beliefs[t].expect("set at step 0");
                self.update(&mut b, u, &directions);
                self.beliefs[t] = Some(b);
            }
            if !self.observers.is_empty() && self.config.pi == PiMode::ObserverModel {
                if let Some(u) = control_of(&obs.last_actions[id]) {
                    self.directions_from(&prev, [0.0, 0.0], &mut directions);
                    let mut b = self.self_model;
                    self.update(&mut b, u, &directions);
                    self.self_model = b;
                }
            }
        }
        self.obs = *obs;
        self.step = h.step;
        self.observed = true;
        self.acted = false;
        self.received = None;
        Ok(())
    }

    fn wants_observer_beliefs(&self) -> bool {
        !self.observers.is_empty() && self.config.pi == PiMode::Centralized
    }

    fn observers(&self) -> &[usize] {
        &self.observers
    }

    fn belief_about(&self, j: usize) -> Option<&Belief> {
        self.beliefs.get(j).and_then(|b| b.as_ref())
    }

    fn receive_observer_beliefs(&mut self, beliefs: &[Belief]) -> Result<(), AgentError> {
        let id = self.state.id;
        let w = self.weights.as_ref().ok_or(AgentError::Unsupported { agent: id, message: "no observers".into() })?;
        if beliefs.len() != self.observers.len() {
            return Err(AgentError::WrongObserverCount {
                agent: id,
                expected: self.observers.len(),
                got: beliefs.len(),
            });
        }
        self.received = Some(w.aggregate(beliefs));
        Ok(())
    }

    fn act(&mut self) -> Result<Option<ActionData>, AgentError> {
        let id = self.state.id;
        if !self.observed || self.acted {
            return Err(AgentError::NoObservation { agent: id });
        }
        let estimate = self.current_estimate()?;
        let goal = self.own_goal();
        let klg = match (goal, &estimate) {
            (Some(g), Some(b)) => legibility_gain(self.prev_estimate.as_ref(), b, g),
            _ => 0.0,
        };
        let h = self.obs.header;
        let r_tilde = if h.step == 0 { 0.0 } else { shaped_reward(self.obs.reward, self.config.beta, klg) };
        let done = self.obs.done();
        let action = (!done).then(|| self.choose(goal, estimate.as_ref()));
        self.prev_estimate = estimate;
        self.acted = true;
        let r = &mut self.report;
        r.header = MessageHeader { episode: h.episode, step: h.step, agent: id as u32 };
        r.shaped_reward = r_tilde;
        r.legibility_gain = klg;
        for j in 0..self.spec.n_agents() {
            r.beliefs[j] = WireBelief::from(self.beliefs[j].as_ref());
        }
        r.estimate = WireBelief::from(estimate.as_ref());
        if done {
            self.state.next_episode = h.episode + 1;
            return Ok(None);
        }
        let a = action.expect("not done");
        Ok(Some(if self.recognizer.continuous {
            ActionData::continuous(&continuous_action_of(discrete_control(a).expect("0..5")))
        } else {
            ActionData::discrete(a)
        }))
    }

    fn report(&self) -> &StepReport {
        &self.report
    }

    fn position(&self) -> Option<(u64, u32)> {
        self.observed.then_some((self.episode, self.step))
    }

    fn config(&self) -> &TrainConfig {
        &self.config
    }

    fn has_private_goal(&self) -> bool {
        self.spec.has_private_goal(self.state.id)
    }

    fn save_checkpoint(&self, path: &Path) -> Result<(), RunDirError> {
        save_checkpoint(path, &self.state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The likelihoods by hand: kappa 1, a target straight along +x.
    #[test]
    fn boltzmann_likelihoods_by_hand() {
        let r = BoltzmannRecognizer { kappa: 1.0, continuous: false };
        let dirs = [[1.0, 0.0], [0.0, 2.0]];
        let mut out = [0.0; 2];
        r.likelihoods([1.0, 0.0], &dirs, &mut out);
        // goal 0: cos = 1 for +x; normaliser over the moves: 1 (none) + e^-1 + e + 1 + 1
        let z = 3.0 + 1f64.exp() + (-1f64).exp();
        assert!((out[0] - 1f64.exp() / z).abs() < 1e-12);
        // goal 1 is straight up: +x is orthogonal, cos 0
        assert!((out[1] - 1.0 / z).abs() < 1e-12);
        let rc = BoltzmannRecognizer { kappa: 1.0, continuous: true };
        rc.likelihoods([0.5, 0.0], &dirs, &mut out);
        assert!((out[0] - 1f64.exp()).abs() < 1e-12 && (out[1] - 1.0).abs() < 1e-12);
        rc.likelihoods([0.0, 0.0], &dirs, &mut out);
        assert_eq!(out, [1.0, 1.0]);
    }
}
