//! The MAAL agent as a plain state machine: `observe`, (answer queries), `act`, `report`.
//!
//! One step `t` of the lockstep, as every runtime drives it:
//! 1. [`MaalAgent::observe`] takes observation `t` (the others' actions at `t - 1`) and updates
//!    plan recognition `I^i` (beliefs about the others' goals) and, in decentralized modes, the
//!    estimate `b^{i|j}` of how each observer sees this agent;
//! 2. in centralized mode the runtime asks the observers for their actual beliefs
//!    ([`MaalAgent::belief_about`]) and hands them over ([`MaalAgent::receive_observer_beliefs`]);
//! 3. [`MaalAgent::act`] forms `b_hat^i_t` (Eq. p), the legibility gain and the shaped reward
//!    `r_tilde = r + beta * KLG` (Eq. reward_shaping), learns from the transition that ends at
//!    `t`, and picks the action for `t` (none once the episode is over);
//! 4. [`MaalAgent::report`] says what it believed and estimated, for the metrics.
//!
//! The agent knows nothing of transport; the in-process runner and the agent process drive this
//! same type. Tabular policy inputs (docs/design.md §1): the joint cells of all agents, plus the
//! leader's own goal (leader) or the follower's predicted goal or `undecided` (follower; under
//! `iql` the joint cells only). DQN (`dqn-maal` on the maze) sees the same state as one-hot
//! vectors: each agent's cell, then the goal part (the leader's goal, or the follower's
//! prediction with a last entry for `undecided`); its `observer-model` estimate uses the
//! softmax of the network's Q-values in place of the table's.

use serde::{Deserialize, Serialize};

use maal_shared::belief::{Belief, Prediction};
use maal_shared::config::{PiMode, TrainConfig};
use maal_shared::observers::ObserverWeights;
use maal_shared::seeding::{agent_rng, Rng};
use maal_shared::spec::{EnvSpec, GoalModel};
use maal_shared::wire::{
    ActionData, MessageHeader, Observation, StepReport, FLAG_TERMINATED, FLAG_TRUNCATED, MAX_AGENTS, MAX_GOALS, NO_GOAL,
};

use crate::learners::dqn::Dqn;
use crate::learners::policy_cache::PolicyCache;
use crate::learners::q_learning::QLearning;
use crate::learners::sarsa::Sarsa;
use crate::learners::tabular::{epsilon_greedy_row, softmax, QTable};
use crate::maal::error::{AgentError, BuildError};
use crate::maal::estimators::action_inference_update;
use crate::maal::MaalCore;
use crate::nn::F;
use crate::recognition::counts::Recognizer;

/// A follower's value under `shared_values`: the goal-blind part at the joint index of `s`
/// (the state is `joint * (goals + 1) + prediction`) plus the part at `s`.
#[inline]
fn shared_value(blind: &QTable, q: &QTable, slots: usize, s: usize, a: usize) -> f64 {
    blind.get(s / slots, a) + q.get(s, a)
}

/// The learner of a maze agent (DQN's network lives in [`AgentState::dqn`]).
#[derive(Debug, Clone, Copy)]
enum Learner {
    Q(QLearning),
    Sarsa(Sarsa),
    Dqn,
}

/// What survives episodes (and goes into checkpoints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentState {
    pub id: usize,
    /// The next episode this agent expects.
    pub next_episode: u64,
    pub q: QTable,
    /// The goal-blind part of a follower's values, by joint index (`learner.shared_values`;
    /// `q` then holds the part by joint index and prediction, and the value is their sum).
    pub shared: Option<QTable>,
    /// `recognizers[j]`: the model of agent `j`'s goal-conditioned policy (agents with goals).
    pub recognizers: Vec<Option<Recognizer>>,
    pub rng: Rng,
    /// DQN's networks, optimiser and replay buffer (`dqn-maal`; the table is then empty).
    pub dqn: Option<Box<Dqn>>,
}

/// Per-episode working state, rebuilt at every step 0.
#[derive(Debug, Clone)]
struct Episode {
    episode: u64,
    obs: Seen,
    goal: Option<usize>,
    /// Decentralized `b^{i|j}` estimates, by observer.
    estimates: [Belief; MAX_AGENTS],
    /// (state, action) taken at `t - 1`.
    prev: Option<(usize, usize)>,
    /// A greedy evaluation episode (`FLAG_EVAL`): nothing is learned, nothing counted.
    eval: bool,
    /// The episode's tabular transitions, for `backward_replay` and `hindsight`.
    trace: Vec<Transition>,
    /// The tabular update `act` chose at a step that does not end the episode, applied by
    /// [`MaalAgent::settle`] once the step message is out (before anything reads Q again).
    pending: Option<Transition>,
    /// The step size and exploration rate of this episode (`TrainConfig::alpha`, `epsilon`).
    alpha: f64,
    epsilon: f64,
    /// DQN: the input at `t - 1`, and scratch for the input at `t`.
    prev_input: Vec<F>,
    input: Vec<F>,
}

/// One tabular transition `(s, a, r_tilde, s', a')`; `next = None` when `s'` is terminal.
#[derive(Debug, Clone, Copy)]
struct Transition {
    s: usize,
    a: usize,
    r: f64,
    next: Option<(usize, Option<usize>)>,
}

/// What the agent keeps of its last observation: not the whole wire message, and the cells
/// decoded once.
#[derive(Debug, Clone, Copy)]
struct Seen {
    header: MessageHeader,
    flags: u32,
    reward: f64,
    cells: [u32; MAX_AGENTS],
    revealed_goals: [u32; MAX_AGENTS],
}

impl Seen {
    fn empty(id: usize) -> Self {
        Seen {
            header: MessageHeader { agent: id as u32, ..Default::default() },
            flags: 0,
            reward: 0.0,
            cells: [0; MAX_AGENTS],
            revealed_goals: [NO_GOAL; MAX_AGENTS],
        }
    }

    fn of(obs: &Observation) -> Self {
        Seen {
            header: obs.header,
            flags: obs.flags,
            reward: obs.reward,
            cells: cells_of(obs),
            revealed_goals: obs.revealed_goals,
        }
    }

    fn terminated(&self) -> bool {
        self.flags & FLAG_TERMINATED != 0
    }
    fn truncated(&self) -> bool {
        self.flags & FLAG_TRUNCATED != 0
    }
    fn done(&self) -> bool {
        self.terminated() || self.truncated()
    }
}

pub struct MaalAgent {
    state: AgentState,
    spec: EnvSpec,
    config: TrainConfig,
    learner: Learner,
    /// Lockstep, `I^i`'s beliefs, `P^i`, the gain and the report ([`MaalCore`]).
    core: MaalCore,
    /// The agent whose cell and goal a follower's tabular state includes.
    leader: Option<usize>,
    goal_model: Option<Box<dyn GoalModel + Send>>,
    /// Whether the episode's transitions are kept for [`MaalAgent::replay_episode`]
    /// (`backward_replay`, or `hindsight` for a follower whose policy sees the prediction).
    replays: bool,
    /// Greedy and frozen for good (`maal show`).
    evaluation: bool,
    /// The generator of the current evaluation block, with the training episodes done when it
    /// began; while an evaluation episode runs it sits in `state.rng` and the training
    /// generator here.
    eval_rng: Option<(u64, Rng)>,
    ep: Episode,
    /// `softmax(Q(s, .) / tau)` per state for the `observer-model` estimator, updated only
    /// where `Q(s, .)` changed (exactly the same numbers as computing it every step).
    policy: PolicyCache,
    /// Scratch for a sparse table's softmax (too many states to cache), and for a follower's
    /// summed values under `shared_values`.
    scratch: Vec<f64>,
}

impl MaalAgent {
    /// A fresh agent `id` for the domain `spec` under `config`. `goal_model` is required by the
    /// `action-inference` estimator (the domain's goal-directed model of the observers).
    pub fn new(
        id: usize,
        spec: &EnvSpec,
        config: &TrainConfig,
        goal_model: Option<Box<dyn GoalModel + Send>>,
    ) -> Result<Self, AgentError> {
        let n = spec.n_agents();
        let (n_cells, n_goals, n_actions) = (spec.n_cells, spec.n_goals(), spec.n_actions());
        if n_cells == 0 || n_actions == 0 {
            return Err(AgentError::Unsupported {
                agent: id,
                message: "tabular learners need discrete cells and actions".into(),
            });
        }
        let leader = (0..n).find(|&j| spec.has_private_goal(j));
        let has_goal = spec.has_private_goal(id);
        let joint =
            n_cells.checked_pow(n as u32).filter(|&j| j.checked_mul(n_goals + 1).is_some()).ok_or_else(|| {
                AgentError::Unsupported {
                    agent: id,
                    message: format!("{n} agents on {n_cells} cells: the joint state index overflows"),
                }
            })?;
        let states = if has_goal {
            joint * n_goals
        } else if config.recognition_in_policy {
            joint * (n_goals + 1)
        } else {
            joint
        };
        let recognizers = (0..n)
            .map(|j| {
                (j != id && spec.has_private_goal(j)).then(|| {
                    Recognizer::new(n_cells, n_goals, n_actions, config.recognizer_prior)
                        .with_decay(config.recognizer_decay)
                })
            })
            .collect();
        let observers: Vec<usize> = (0..n).filter(|&j| j != id).collect();
        let weights = if has_goal {
            Some(if config.observer_weights.is_empty() {
                ObserverWeights::uniform(observers.len())
            } else {
                ObserverWeights::new(&config.observer_weights, observers.len())
                    .map_err(|e| AgentError::Weights { agent: id, message: e.to_string() })?
            })
        } else {
            None
        };
        if has_goal && config.pi == PiMode::ActionInference && goal_model.is_none() {
            return Err(AgentError::Unsupported {
                agent: id,
                message: "action-inference needs the domain's goal model".into(),
            });
        }
        let mut rng = agent_rng(config.seed, id);
        let (learner, dqn) = match config.algorithm {
            maal_shared::config::Algorithm::Sarsa => (Learner::Sarsa(Sarsa::from(&config.learner)), None),
            maal_shared::config::Algorithm::Dqn => {
                let goal_part = if has_goal {
                    n_goals
                } else if config.recognition_in_policy {
                    n_goals + 1
                } else {
                    0
                };
                let dim = n * n_cells + goal_part;
                (Learner::Dqn, Some(Box::new(Dqn::new(dim, n_actions, config.dqn.clone(), &mut rng))))
            }
            _ => (Learner::Q(QLearning::from(&config.learner)), None),
        };
        let states = if dqn.is_some() { 0 } else { states };
        // the sum starts at initial_q: the goal-blind part holds it, the other part 0
        let shared = (dqn.is_none()
            && !has_goal
            && config.recognition_in_policy
            && leader.is_some()
            && config.learner.shared_values)
            .then(|| QTable::filled(joint, n_actions, config.learner.initial_q));
        let q0 = if shared.is_some() { 0.0 } else { config.learner.initial_q };
        Ok(MaalAgent {
            state: AgentState {
                id,
                next_episode: 0,
                q: QTable::filled(states, n_actions, q0),
                shared,
                recognizers,
                rng,
                dqn,
            },
            spec: spec.clone(),
            config: config.clone(),
            learner,
            core: MaalCore::new(id, observers, weights, config.pi, config.beta),
            leader,
            goal_model,
            replays: config.learner.backward_replay
                || (config.learner.hindsight && !has_goal && config.recognition_in_policy && leader.is_some()),
            evaluation: false,
            eval_rng: None,
            policy: PolicyCache::default(),
            scratch: Vec::new(),
            ep: Episode {
                episode: 0,
                obs: Seen::empty(id),
                goal: None,
                estimates: [Belief::uniform(n_goals); MAX_AGENTS],
                prev: None,
                eval: false,
                trace: Vec::new(),
                pending: None,
                alpha: config.alpha(0),
                epsilon: config.epsilon(0),
                prev_input: Vec::new(),
                input: Vec::new(),
            },
        })
    }

    /// Rebuild an agent from its checkpointed state.
    pub fn restore(
        spec: &EnvSpec,
        config: &TrainConfig,
        goal_model: Option<Box<dyn GoalModel + Send>>,
        state: AgentState,
    ) -> Result<Self, AgentError> {
        let mut a = MaalAgent::new(state.id, spec, config, goal_model)?;
        let shape = |s: &AgentState| {
            let net = s.dqn.as_ref().map_or(String::new(), |d| format!(", network q {}", d.q.shape_name()));
            format!("{} states x {} actions{net}", s.q.states(), s.q.actions())
        };
        let (found, expected) = (shape(&state), shape(&a.state));
        if found != expected {
            return Err(AgentError::CheckpointShape { agent: state.id, found, expected });
        }
        a.state = state;
        a.state.q.after_load();
        Ok(a)
    }

    pub fn state(&self) -> &AgentState {
        &self.state
    }

    pub fn id(&self) -> usize {
        self.state.id
    }

    /// Greedy actions, no learning, no recognizer updates (for `maal show`).
    pub fn set_evaluation(&mut self, on: bool) {
        self.evaluation = on;
    }

    /// No learning and epsilon 0: under `maal show`, and in evaluation episodes.
    fn frozen(&self) -> bool {
        self.evaluation || self.ep.eval
    }

    fn has_goal(&self) -> bool {
        self.spec.has_private_goal(self.state.id)
    }

    /// Whether this agent carries a private goal (the leader).
    pub fn has_private_goal(&self) -> bool {
        self.has_goal()
    }

    /// Whether `act` needs the observers' actual beliefs first (centralized `P^i`).
    pub fn wants_observer_beliefs(&self) -> bool {
        self.core.wants_observer_beliefs()
    }

    /// The agents whose beliefs about this agent make up `P^i`, in the order
    /// [`Self::receive_observer_beliefs`] expects them.
    pub fn observers(&self) -> &[usize] {
        self.core.observers()
    }

    /// This agent's current belief `b^j_t` about agent `j`'s goal (the answer to a query).
    pub fn belief_about(&self, j: usize) -> Option<&Belief> {
        self.core.belief_about(j)
    }

    /// The (episode, step) of the last observation taken, if any.
    pub fn position(&self) -> Option<(u64, u32)> {
        self.core.position()
    }

    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// Take observation `t`.
    pub fn observe(&mut self, obs: &Observation) -> Result<(), AgentError> {
        self.settle();
        let id = self.state.id;
        let h = obs.header;
        self.core.check(&self.spec, obs, self.state.next_episode)?;
        let n = self.spec.n_agents();
        let n_actions = self.spec.n_actions();
        if h.step == 0 {
            self.start_episode(obs);
        } else {
            for j in 0..n {
                let a = obs.last_actions[j].discrete;
                if a as usize >= n_actions {
                    return Err(AgentError::BadAction { agent: id, other: j, action: a, n_actions });
                }
            }
            self.update_beliefs(obs);
        }
        if obs.done() {
            let frozen = self.frozen();
            for (j, rec) in self.state.recognizers.iter_mut().enumerate() {
                if let Some(rec) = rec {
                    match obs.revealed_goal(j) {
                        Some(g) if !frozen => rec.reveal(g),
                        _ => rec.discard_episode(),
                    }
                }
            }
        }
        self.ep.obs = Seen::of(obs);
        self.core.observed(obs);
        Ok(())
    }

    fn start_episode(&mut self, obs: &Observation) {
        let n = self.spec.n_agents();
        let ng = self.spec.n_goals();
        self.ep.episode = obs.header.episode;
        self.ep.goal = obs.own_goal();
        self.ep.eval = obs.is_eval();
        if self.ep.eval {
            // the block's own generator stands in for the training one until the episode ends
            let after = obs.header.episode;
            let mut rng = match self.eval_rng.take() {
                Some((a, rng)) if a == after => rng,
                _ => maal_shared::seeding::eval_rng(self.config.seed, after, Some(self.state.id)),
            };
            std::mem::swap(&mut rng, &mut self.state.rng);
            self.eval_rng = Some((after, rng));
        }
        let recognised = (0..n).filter(|&j| self.state.recognizers[j].is_some());
        self.core.begin_episode(obs.header.episode, recognised, ng);
        for j in 0..n {
            self.ep.estimates[j] = Belief::uniform(ng);
        }
        self.ep.prev = None;
        self.ep.trace.clear();
        self.ep.alpha = self.config.alpha(self.ep.episode);
        self.ep.epsilon = self.config.epsilon(self.ep.episode);
        for rec in self.state.recognizers.iter_mut().flatten() {
            rec.discard_episode();
        }
    }

    /// Plan recognition on the others' actions at `t - 1`, and the decentralized estimates.
    fn update_beliefs(&mut self, obs: &Observation) {
        let prev_cells = self.ep.obs.cells;
        for (j, rec) in self.state.recognizers.iter_mut().enumerate() {
            if let (Some(rec), Some(b)) = (rec.as_mut(), self.core.beliefs[j].as_mut()) {
                rec.observe(b, prev_cells[j], obs.last_actions[j].discrete as usize);
            }
        }
        let Some(_) = self.ep.goal else { return };
        let id = self.state.id;
        let n_actions = self.spec.n_actions();
        let n_goals = self.spec.n_goals();
        match self.config.pi {
            PiMode::Centralized => {}
            PiMode::ObserverModel => {
                // every observer sees the same actions: one estimate, kept in slot 0
                let action = obs.last_actions[id].discrete as usize;
                let joint = self.joint_index(&prev_cells);
                let mut lik = [0.0; MAX_GOALS];
                if self.state.dqn.is_some() {
                    let tau = self.config.observer_model_temperature;
                    for (g, l) in lik.iter_mut().enumerate().take(n_goals) {
                        self.fill_input(&prev_cells, Some(g));
                        let q = self.state.dqn.as_ref().expect("checked").q_values(&self.ep.input).expect("sized");
                        let q: Vec<f64> = q.iter().map(|&v| v as f64).collect();
                        let mut p = vec![0.0; q.len()];
                        softmax(&q, tau, &mut p);
                        *l = p[action];
                    }
                    self.ep.estimates[0].update(|g| lik[g]);
                    return;
                }
                for (g, l) in lik.iter_mut().enumerate().take(n_goals) {
                    *l = self.observer_prob(joint * n_goals + g, action);
                }
                self.ep.estimates[0].update(|g| lik[g]);
            }
            PiMode::ActionInference => {
                let model = self.goal_model.as_deref().expect("checked in new");
                for &j in self.core.observers() {
                    action_inference_update(
                        &mut self.ep.estimates[j],
                        model,
                        n_actions,
                        self.config.action_inference_temperature,
                        prev_cells[j],
                        obs.last_actions[j].discrete as usize,
                    );
                }
            }
        }
    }

    /// The leader's softmax policy in tabular state `s` at `action` (the observer-model's
    /// `pi_hat`).
    fn observer_prob(&mut self, s: usize, action: usize) -> f64 {
        let a = self.spec.n_actions();
        let tau = self.config.observer_model_temperature;
        if matches!(self.state.q, QTable::Sparse(_)) {
            // too many states to cache: compute it
            self.scratch.resize(a, 0.0);
            softmax(self.state.q.row(s), tau, &mut self.scratch);
            return self.scratch[action];
        }
        if self.policy.is_empty() {
            self.policy = PolicyCache::new(self.state.q.states(), a);
        }
        self.policy.prob(&self.state.q, s, action, tau)
    }

    /// Centralized `P^i`: the observers' actual beliefs about this agent at the current step,
    /// in the order of [`Self::observers`].
    pub fn receive_observer_beliefs(&mut self, beliefs: &[Belief]) -> Result<(), AgentError> {
        self.core.receive_observer_beliefs(beliefs)
    }

    /// `b_hat^i_t` for the current step (Eq. p): the decentralized estimators' here
    /// (`observer-model` keeps its one estimate in slot 0; `action-inference` one per
    /// observer, aggregated with their weights).
    fn current_estimate(&self) -> Result<Option<Belief>, AgentError> {
        if self.ep.goal.is_none() {
            return Ok(None);
        }
        self.core.estimate(|| match self.config.pi {
            PiMode::ActionInference => {
                let observers = self.core.observers();
                let per: [Belief; MAX_AGENTS] =
                    std::array::from_fn(|k| self.ep.estimates[observers.get(k).copied().unwrap_or(0)]);
                self.core.aggregate(&per[..observers.len()]).expect("an agent with an estimate has weights")
            }
            _ => self.ep.estimates[0],
        })
    }

    /// Mixed-radix index of the joint positions of all agents.
    fn joint_index(&self, cells: &[u32; MAX_AGENTS]) -> usize {
        let n_cells = self.spec.n_cells;
        cells[..self.spec.n_agents()].iter().rev().fold(0usize, |acc, &c| acc * n_cells + c as usize)
    }

    /// The tabular state of the current observation: the joint positions of all agents, then
    /// the agent's own goal (leader) or its predicted goal (follower; not under `iql`).
    fn encode_state(&self) -> usize {
        let joint = self.joint_index(&self.ep.obs.cells);
        let ng = self.spec.n_goals();
        if let Some(g) = self.ep.goal {
            return joint * ng + g;
        }
        if !self.config.recognition_in_policy {
            return joint;
        }
        let pred =
            match self.leader.and_then(|l| self.core.beliefs[l]).map(|b| b.predict(self.config.undecided_threshold)) {
                Some(Prediction::Goal(g)) => g,
                _ => ng,
            };
        joint * (ng + 1) + pred
    }

    /// DQN's input for `cells` into `self.ep.input`: one-hot cells, then the goal part; `slot`
    /// is the goal (leader) or the prediction, `n_goals` for undecided (follower).
    fn fill_input(&mut self, cells: &[u32; MAX_AGENTS], slot: Option<usize>) {
        let (n, nc, ng) = (self.spec.n_agents(), self.spec.n_cells, self.spec.n_goals());
        let part = if self.has_goal() {
            ng
        } else if self.config.recognition_in_policy {
            ng + 1
        } else {
            0
        };
        let x = &mut self.ep.input;
        x.clear();
        x.resize(n * nc + part, 0.0);
        for (i, &c) in cells[..n].iter().enumerate() {
            x[i * nc + c as usize] = 1.0;
        }
        if let (Some(s), true) = (slot, part > 0) {
            x[n * nc + s] = 1.0;
        }
    }

    /// The goal slot of DQN's input at the current observation (see [`Self::fill_input`]).
    fn goal_slot(&self) -> Option<usize> {
        if let Some(g) = self.ep.goal {
            return Some(g);
        }
        if !self.config.recognition_in_policy {
            return None;
        }
        let ng = self.spec.n_goals();
        Some(match self.leader.and_then(|l| self.core.beliefs[l]).map(|b| b.predict(self.config.undecided_threshold)) {
            Some(Prediction::Goal(g)) => g,
            _ => ng,
        })
    }

    /// DQN's step: record the transition ending at `t`, then pick the action (unless done).
    fn dqn_step(&mut self, r_tilde: f64, status: &Seen) -> Result<Option<usize>, AgentError> {
        let id = self.state.id;
        let episode = status.header.episode;
        let cells = self.ep.obs.cells;
        let slot = self.goal_slot();
        self.fill_input(&cells, slot);
        let dqn = self.state.dqn.as_mut().expect("a DQN agent");
        let failed =
            |e: crate::learners::dqn::DqnError| AgentError::Learner { agent: id, episode, message: e.to_string() };
        if let (Some((_, a0)), false) = (self.ep.prev, self.evaluation || self.ep.eval) {
            dqn.record(&self.ep.prev_input, a0, r_tilde, &self.ep.input, status.terminated(), &mut self.state.rng)
                .map_err(failed)?;
        }
        if status.done() {
            return Ok(None);
        }
        let eps = if self.evaluation || self.ep.eval {
            0.0
        } else {
            dqn.config.epsilon_at(episode, self.config.episodes, dqn.steps)
        };
        let a = dqn.act(&self.ep.input, eps, &mut self.state.rng).map_err(failed)?;
        std::mem::swap(&mut self.ep.prev_input, &mut self.ep.input);
        Ok(Some(a))
    }

    /// Learn from the transition ending at observation `t` and choose the action for `t`
    /// (`None` when the episode is over).
    pub fn act(&mut self) -> Result<Option<ActionData>, AgentError> {
        self.settle();
        let id = self.state.id;
        if !self.core.ready_to_act() {
            return Err(AgentError::NoObservation { agent: id });
        }
        let estimate = self.current_estimate()?;
        let obs = self.ep.obs;
        let header = obs.header;
        let (klg, r_tilde) = self.core.gain(self.ep.goal, estimate.as_ref(), obs.reward);
        if matches!(self.learner, Learner::Dqn) {
            if header.step == 0 {
                self.ep.prev = None;
            }
            let action = self.dqn_step(r_tilde, &obs)?;
            self.ep.prev = action.map(|a| (0, a));
            return Ok(self.finish_act(&obs, r_tilde, klg, estimate, action));
        }
        let s = self.encode_state();
        let epsilon = if self.frozen() { 0.0 } else { self.ep.epsilon };
        let done = obs.done();
        let action = if done && !(obs.truncated() && matches!(self.learner, Learner::Sarsa(_))) {
            None
        } else {
            Some(match &self.state.shared {
                None => self.state.q.epsilon_greedy(s, epsilon, &mut self.state.rng),
                Some(blind) => {
                    let (q, slots) = (&self.state.q, self.spec.n_goals() + 1);
                    self.scratch.clear();
                    self.scratch.extend((0..q.actions()).map(|a| shared_value(blind, q, slots, s, a)));
                    epsilon_greedy_row(&self.scratch, epsilon, &mut self.state.rng)
                }
            })
        };
        if let (Some((s0, a0)), false) = (self.ep.prev, self.frozen()) {
            let step = Transition { s: s0, a: a0, r: r_tilde, next: (!obs.terminated()).then_some((s, action)) };
            if done {
                // at the episode's end at once: the checkpoint that may follow holds it
                self.learn(step);
                if self.replays {
                    self.ep.trace.push(step);
                    self.replay_episode();
                }
            } else {
                // Q(s, .) was read above, before this update of Q(s0, a0), as always: so the
                // update can wait until the step message is sent (`settle`)
                self.ep.pending = Some(step);
            }
        }
        self.ep.prev = action.map(|a| (s, a));
        Ok(self.finish_act(&obs, r_tilde, klg, estimate, action))
    }

    /// Apply the update `act` left pending (a no-op when there is none). `observe` and `act`
    /// call it first, so the order of updates and reads is the same whether or not the caller
    /// settles after sending; the process does, to keep the update off the step's round trip.
    pub fn settle(&mut self) {
        if let Some(step) = self.ep.pending.take() {
            self.learn(step);
            if self.replays {
                self.ep.trace.push(step);
            }
        }
    }

    /// One tabular update (Q-learning or SARSA) for `t`.
    fn learn(&mut self, t: Transition) {
        self.policy.touch(t.s, t.a);
        let alpha = self.ep.alpha;
        if let Some(blind) = self.state.shared.as_mut() {
            // the TD error of the sum, half of the step to each part (two active features of
            // a linear value, each with half the step size)
            let (q, ng1) = (&mut self.state.q, self.spec.n_goals() + 1);
            let value = |blind: &QTable, q: &QTable, s: usize, a: usize| shared_value(blind, q, ng1, s, a);
            let next = match (self.learner, t.next) {
                (_, None) => 0.0,
                (Learner::Q(l), Some((s2, _))) => {
                    l.gamma * (0..q.actions()).map(|a| value(blind, q, s2, a)).fold(f64::NEG_INFINITY, f64::max)
                }
                (Learner::Sarsa(l), Some((s2, a2))) => {
                    l.gamma * value(blind, q, s2, a2.expect("SARSA picks an action on truncation"))
                }
                (Learner::Dqn, _) => unreachable!("DQN steps in dqn_step"),
            };
            let half = 0.5 * alpha * (t.r + next - value(blind, q, t.s, t.a));
            let j = t.s / ng1;
            blind.set(j, t.a, blind.get(j, t.a) + half);
            q.set(t.s, t.a, q.get(t.s, t.a) + half);
            return;
        }
        let q = &mut self.state.q;
        match self.learner {
            Learner::Q(l) => QLearning { alpha, ..l }.update(q, t.s, t.a, t.r, t.next.map(|(s, _)| s)),
            Learner::Sarsa(l) => {
                let l = Sarsa { alpha, ..l };
                l.update(q, t.s, t.a, t.r, t.next.map(|(s, a)| (s, a.expect("SARSA picks an action on truncation"))))
            }
            Learner::Dqn => unreachable!("DQN steps in dqn_step"),
        }
    }

    /// The episode is over: replay its transitions from the last to the first
    /// (`backward_replay`), and for a follower also relabelled with the revealed goal as its
    /// prediction (`hindsight`; the state is `joint * (goals + 1) + prediction`).
    fn replay_episode(&mut self) {
        let mut trace = std::mem::take(&mut self.ep.trace);
        let ng = self.spec.n_goals();
        let hindsight = self.config.learner.hindsight && self.config.recognition_in_policy;
        let revealed = match (self.has_goal(), self.leader) {
            (false, Some(l)) if hindsight => {
                Some(self.ep.obs.revealed_goals[l]).filter(|&g| g != NO_GOAL).map(|g| g as usize)
            }
            _ => None,
        };
        let relabel = |s: usize, g: usize| s - s % (ng + 1) + g;
        for &t in trace.iter().rev() {
            if self.config.learner.backward_replay {
                self.learn(t);
            }
            if let Some(g) = revealed {
                self.learn(Transition { s: relabel(t.s, g), next: t.next.map(|(s, a)| (relabel(s, g), a)), ..t });
            }
        }
        trace.clear();
        self.ep.trace = trace;
    }

    /// The bookkeeping after the action is chosen: the report, and the episode's end.
    fn finish_act(
        &mut self,
        obs: &Seen,
        r_tilde: f64,
        klg: f64,
        estimate: Option<Belief>,
        action: Option<usize>,
    ) -> Option<ActionData> {
        let done = obs.done();
        self.core.record(obs.header, r_tilde, klg, estimate, self.spec.n_agents());
        if done {
            if self.ep.eval {
                // the training generator comes back; the episode does not count
                let (after, rng) = self.eval_rng.as_mut().expect("set at the episode's start");
                debug_assert_eq!(*after, obs.header.episode);
                std::mem::swap(rng, &mut self.state.rng);
            } else {
                self.state.next_episode = obs.header.episode + 1;
            }
            return None;
        }
        action.map(ActionData::discrete)
    }

    /// What the agent believed and estimated at the step it last acted on.
    pub fn report(&self) -> &StepReport {
        self.core.report()
    }
}

impl crate::maal::agent::Agent for MaalAgent {
    fn id(&self) -> usize {
        MaalAgent::id(self)
    }
    fn observe(&mut self, obs: &Observation) -> Result<(), AgentError> {
        MaalAgent::observe(self, obs)
    }
    fn wants_observer_beliefs(&self) -> bool {
        MaalAgent::wants_observer_beliefs(self)
    }
    fn observers(&self) -> &[usize] {
        MaalAgent::observers(self)
    }
    fn belief_about(&self, j: usize) -> Option<&Belief> {
        MaalAgent::belief_about(self, j)
    }
    fn receive_observer_beliefs(&mut self, beliefs: &[Belief]) -> Result<(), AgentError> {
        MaalAgent::receive_observer_beliefs(self, beliefs)
    }
    fn act(&mut self) -> Result<Option<ActionData>, AgentError> {
        MaalAgent::act(self)
    }
    fn report(&self) -> &StepReport {
        MaalAgent::report(self)
    }
    fn position(&self) -> Option<(u64, u32)> {
        MaalAgent::position(self)
    }
    fn config(&self) -> &TrainConfig {
        MaalAgent::config(self)
    }
    fn has_private_goal(&self) -> bool {
        MaalAgent::has_private_goal(self)
    }
    fn save_checkpoint(&self, path: &std::path::Path) -> Result<(), maal_shared::rundir::RunDirError> {
        // checkpoints are taken where episodes end, and an episode's last update is never
        // left pending
        assert!(self.ep.pending.is_none(), "agent {}: a checkpoint with a Q update pending", self.state.id);
        maal_shared::rundir::save_checkpoint(path, self.state())
    }
    fn settle(&mut self) {
        MaalAgent::settle(self)
    }
    fn tabular_state(&self) -> Option<usize> {
        (!matches!(self.learner, Learner::Dqn) && self.core.position().is_some()).then(|| self.encode_state())
    }

    fn learner_progress(&self) -> Option<(u64, Option<f64>)> {
        self.state.dqn.as_ref().map(|d| (d.updates, d.last_loss))
    }
}

/// The maze's observation: the cell of every agent, as `f32`s.
fn cells_of(obs: &Observation) -> [u32; MAX_AGENTS] {
    let mut cells = [0; MAX_AGENTS];
    for (c, &v) in cells.iter_mut().zip(obs.values()) {
        *c = v as u32;
    }
    cells
}

/// Agent `id` of a run, fresh or from the checkpoint taken after `from.1` episodes in `from.0`.
pub fn build_agent(
    id: usize,
    spec: &EnvSpec,
    model: Box<dyn GoalModel + Send>,
    config: &TrainConfig,
    from: Option<(&maal_shared::rundir::RunDir, u64)>,
) -> Result<MaalAgent, BuildError> {
    Ok(match from {
        None => MaalAgent::new(id, spec, config, Some(model))?,
        Some((dir, episodes)) => {
            let path = dir.agent_checkpoint(episodes, id);
            let state: AgentState = maal_shared::rundir::load_checkpoint(&path)?;
            if state.next_episode != episodes {
                return Err(BuildError::Mismatch {
                    path: path.display().to_string(),
                    found: state.next_episode,
                    expected: episodes,
                });
            }
            MaalAgent::restore(spec, config, Some(model), state).map_err(|e| match e {
                AgentError::CheckpointShape { found, expected, .. } => {
                    BuildError::Shape { path: path.display().to_string(), found, expected }
                }
                e => e.into(),
            })?
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use maal_shared::spec::{AgentSpec, Role, Space};

    fn spec() -> EnvSpec {
        let agent = |name: &str, role| AgentSpec {
            name: name.into(),
            role,
            observation: Space::Box { low: 0.0, high: 2.0, shape: 2 },
            action: Space::Discrete { n: 2 },
        };
        EnvSpec {
            domain: "maze".into(),
            agents: vec![agent("leader", Role::Leader), agent("follower", Role::Follower)],
            goal_names: vec!["A".into(), "B".into()],
            recognition: vec![(1, 0)],
            observes: vec![vec![1], vec![0]],
            n_cells: 3,
            goal_values: None,
            max_steps: 10,
        }
    }

    fn obs(step: u32, cells: [u32; 2], actions: [usize; 2]) -> Observation {
        let mut o = Observation::empty(0, 2);
        o.header = MessageHeader { episode: 0, step, agent: 0 };
        o.goal = 1;
        o.n_features = 2;
        o.features[0] = cells[0] as f32;
        o.features[1] = cells[1] as f32;
        if step > 0 {
            o.last_actions[0] = ActionData::discrete(actions[0]);
            o.last_actions[1] = ActionData::discrete(actions[1]);
        }
        o
    }

    /// The observer-model estimate uses the leader's Q rows of the *joint* state it acted from.
    #[test]
    fn observer_model_estimate_by_hand() {
        let spec = spec();
        let config =
            TrainConfig { pi: PiMode::ObserverModel, observer_model_temperature: 1.0, beta: 0.5, ..Default::default() };
        let mut state = MaalAgent::new(0, &spec, &config, None).unwrap().state().clone();
        // joint state: leader cell 2, follower cell 1 -> 2 + 3 * 1 = 5; states are joint * 2 + goal
        state.q = QTable::filled(state.q.states(), 2, 0.0);
        state.q.set(5 * 2, 1, 1.0); // goal A: action 1 has value 1
        state.q.set(5 * 2 + 1, 0, 2f64.ln()); // goal B: action 0 has value ln 2
        let mut agent = MaalAgent::restore(&spec, &config, None, state).unwrap();
        agent.observe(&obs(0, [2, 1], [0, 0])).unwrap();
        agent.act().unwrap();
        assert_eq!(agent.report().legibility_gain, 0.0);
        // the leader took action 0 from joint state 5
        agent.observe(&obs(1, [1, 1], [0, 0])).unwrap();
        agent.act().unwrap();
        // pi_hat(0 | A) = 1 / (1 + e), pi_hat(0 | B) = 2 / 3; posterior of B from (1/2, 1/2)
        let (pa, pb) = (1.0 / (1.0 + 1f64.exp()), 2.0 / 3.0);
        let b = pb / (pa + pb);
        let est = agent.report().estimate.decode().unwrap().unwrap();
        assert!((est.prob(1) - b).abs() < 1e-12, "{} vs {b}", est.prob(1));
        // KLG = ln b(B) - ln 0.5; the shaped reward adds beta * KLG to the reward 0
        let klg = (b / 0.5f64).ln();
        assert!((agent.report().legibility_gain - klg).abs() < 1e-12);
        assert!((agent.report().shaped_reward - 0.5 * klg).abs() < 1e-12);
    }

    /// A 2-step episode ending in reward 1, seen by agent `id` (the follower sees no goal; the
    /// last observation reveals goal B).
    fn play_episode(agent: &mut MaalAgent, id: usize) {
        for (t, cells) in [[0, 0], [1, 1], [2, 2]].into_iter().enumerate() {
            let mut o = obs(t as u32, cells, [1, 1]);
            o.header.agent = id as u32;
            if id != 0 {
                o.goal = NO_GOAL;
            }
            if t == 2 {
                o.reward = 1.0;
                o.flags = FLAG_TERMINATED;
                o.revealed_goals[0] = 1;
            }
            agent.observe(&o).unwrap();
            agent.act().unwrap();
        }
    }

    fn replay_config(backward_replay: bool, hindsight: bool) -> TrainConfig {
        let mut c = TrainConfig { beta: 0.0, undecided_threshold: 0.9, ..Default::default() };
        c.learner = maal_shared::config::LearnerConfig {
            alpha: 1.0,
            gamma: 1.0,
            epsilon_start: 0.0,
            epsilon_end: 0.0,
            initial_q: 0.0,
            backward_replay,
            hindsight,
            shared_values: false,
            ..Default::default()
        };
        c
    }

    /// One-step Q-learning moves the final reward back one state per episode; the backward
    /// replay carries it to the first state at once. Leader states are `joint * 2 + goal`, the
    /// joint cell `leader + 3 * follower`.
    #[test]
    fn backward_replay_carries_the_reward_to_the_first_state() {
        for replay in [false, true] {
            let mut a = MaalAgent::new(0, &spec(), &replay_config(replay, false), None).unwrap();
            play_episode(&mut a, 0);
            let q = &a.state().q;
            let (s0, s1) = (1, (1 + 3) * 2 + 1); // joint 0 and 4, goal B
            let a0 = (0..2).find(|&k| q.get(s1, k) == 1.0).expect("the last step learned its reward");
            assert_eq!(q.max(s0), if replay { 1.0 } else { 0.0 }, "replay {replay}: {a0}");
        }
    }

    /// A follower that stayed undecided learns, in hindsight, what to do when it predicts the
    /// revealed goal: states `joint * 3 + B` gain the episode's values; the undecided ones keep
    /// only what the episode itself taught.
    #[test]
    fn hindsight_teaches_the_revealed_goal_slot() {
        for hindsight in [false, true] {
            let mut f = MaalAgent::new(1, &spec(), &replay_config(false, hindsight), None).unwrap();
            play_episode(&mut f, 1);
            let q = &f.state().q;
            let best = |s: usize| q.max(s);
            let (j0, j1) = (0, 1 + 3);
            // what happened: undecided (slot 2) at both steps
            assert_eq!(best(j1 * 3 + 2), 1.0);
            assert_eq!(best(j0 * 3 + 2), 0.0, "one-step learning");
            // relabelled with goal B (slot 1), replayed from the last step
            assert_eq!((best(j1 * 3 + 1), best(j0 * 3 + 1)), if hindsight { (1.0, 1.0) } else { (0.0, 0.0) });
            assert_eq!(best(j0 * 3), 0.0, "goal A's slot is untouched");
        }
    }

    /// Under `shared_values` a follower's value is the goal-blind part plus the part by
    /// prediction, each TD step moving both by half: the last step's reward 1 (alpha 1, from
    /// 0) gives 0.5 + 0.5 in the slot it was in (undecided) and 0.5 in every other slot of
    /// the same joint cells, which the single table leaves at 0.
    #[test]
    fn shared_values_split_each_step_between_the_goal_blind_and_the_predicted_parts() {
        let mut c = replay_config(false, false);
        c.learner.shared_values = true;
        let mut f = MaalAgent::new(1, &spec(), &c, None).unwrap();
        play_episode(&mut f, 1);
        let (q, blind) = (&f.state().q, f.state().shared.as_ref().expect("a follower with recognition"));
        let j1 = 1 + 3;
        let a = (0..2).find(|&a| q.get(j1 * 3 + 2, a) != 0.0).expect("the last step learned");
        assert_eq!((blind.get(j1, a), q.get(j1 * 3 + 2, a)), (0.5, 0.5));
        for slot in [0, 1] {
            assert_eq!(shared_value(blind, q, 3, j1 * 3 + slot, a), 0.5, "slot {slot} shares the goal-blind half");
        }
        // the leader and the single table have no goal-blind part
        assert!(MaalAgent::new(0, &spec(), &c, None).unwrap().state().shared.is_none());
        c.learner.shared_values = false;
        assert!(MaalAgent::new(1, &spec(), &c, None).unwrap().state().shared.is_none());
    }

    #[test]
    fn out_of_order_observations_are_rejected() {
        let spec = spec();
        let mut agent = MaalAgent::new(0, &spec, &TrainConfig::default(), None).unwrap();
        let e = agent.observe(&obs(1, [2, 1], [0, 0])).unwrap_err();
        assert!(matches!(e, AgentError::OutOfOrder { expected_step: 0, step: 1, .. }), "{e}");
        let mut wrong = obs(0, [2, 1], [0, 0]);
        wrong.header.agent = 1;
        assert!(matches!(agent.observe(&wrong), Err(AgentError::WrongAddressee { addressee: 1, .. })));
        agent.observe(&obs(0, [2, 1], [0, 0])).unwrap();
        // a second observation before acting is out of order
        assert!(agent.observe(&obs(1, [2, 1], [0, 0])).is_err());
        agent.act().unwrap();
        let mut bad = obs(1, [2, 1], [0, 0]);
        bad.last_actions[1] = ActionData::discrete(7);
        assert!(matches!(agent.observe(&bad), Err(AgentError::BadAction { other: 1, action: 7, .. })));
    }
}
