//! The Lead-Follow Maze as a [`Domain`] of the generic MAAL agent ([`DomainAgent`]), with a
//! tabular learner (Q-learning or SARSA, [`TabularLearner`]) or DQN ([`NeuralLearner`]).
//!
//! What the maze's observations mean to an agent:
//! - **Plan recognition `I^i`**: every other agent with a goal has a count-based recognizer of
//!   its goal-conditioned policy by cell ([`Recognizer`]), updated from its action at `t - 1`
//!   and taught by the goal revealed at the episode's end (nothing is taught by a frozen or
//!   evaluation episode).
//! - **Decentralized `P^i`** (the leader): `observer-model` runs the observers' model of the
//!   leader with the leader's own policy, `softmax(Q(s, .) / tau)` of the joint state it acted
//!   from (one estimate: every observer sees the same actions); `action-inference` keeps one
//!   estimate per observer from the observer's own moves under the domain's goal-directed
//!   model, aggregated with the observers' weights.
//! - **Policy inputs** (docs/design.md §1): the tabular state is the joint cells of all agents,
//!   then the leader's own goal (leader) or the follower's predicted goal or `undecided`
//!   (follower; under `iql` the joint cells only). DQN (`dqn-maal`) sees the same state as
//!   one-hot vectors: each agent's cell, then the goal part (the leader's goal, or the
//!   follower's prediction with a last entry for `undecided`); its `observer-model` uses the
//!   softmax of the network's Q-values in place of the table's.
//! - **Hindsight** (a tabular follower whose state holds its prediction, `learner.hindsight`):
//!   the episode's states are relabelled with the leader's revealed goal as the prediction.

use serde::{Deserialize, Serialize};

use maal_shared::belief::{Belief, Prediction};
use maal_shared::config::{Algorithm, PiMode, TrainConfig};
use maal_shared::observers::ObserverWeights;
use maal_shared::rundir::RunDir;
use maal_shared::seeding::{agent_rng, Rng};
use maal_shared::spec::{EnvSpec, GoalModel};
use maal_shared::wire::{ActionData, Observation, MAX_AGENTS, MAX_GOALS};

use crate::learners::dqn::Dqn;
use crate::learners::neural::{NeuralLearner, Taken};
use crate::learners::step::StepLearner;
use crate::learners::tabular::softmax;
use crate::learners::tabular_learner::TabularLearner;
use crate::maal::domain::{Domain, DomainAgent, DomainState};
use crate::maal::error::{AgentError, BuildError};
use crate::maal::estimators::action_inference_update;
use crate::maal::{Agent, MaalCore};
use crate::nn::F;
use crate::recognition::counts::Recognizer;

/// What of the maze survives episodes: `recognizers[j]`, the model of agent `j`'s
/// goal-conditioned policy (agents with goals).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MazeState {
    pub recognizers: Vec<Option<Recognizer>>,
}

/// A tabular maze agent, and one with DQN.
pub type MazeAgent = DomainAgent<Maze, TabularLearner>;
pub type MazeDqnAgent = DomainAgent<Maze, NeuralLearner>;
/// A tabular maze agent's checkpoint.
pub type MazeAgentState = DomainState<MazeState, TabularLearner>;

/// The maze as agent `id` sees it (see the module docs).
pub struct Maze {
    id: usize,
    n_agents: usize,
    n_cells: usize,
    n_goals: usize,
    n_actions: usize,
    /// The agent whose cell and goal a follower's state includes.
    leader: Option<usize>,
    has_goal: bool,
    recognition_in_policy: bool,
    undecided_threshold: f64,
    pi: PiMode,
    observer_model_temperature: f64,
    action_inference_temperature: f64,
    hindsight: bool,
    goal_model: Option<Box<dyn GoalModel + Send>>,
    /// The joint cells' count, `n_cells ^ n_agents`.
    joint: usize,
    /// This episode's goal, and the decentralized `b^{i|j}` estimates by observer.
    goal: Option<usize>,
    estimates: [Belief; MAX_AGENTS],
    /// Scratch for a network's input under the observer-model.
    scratch: Vec<F>,
}

/// What the maze asks of its learner beyond [`StepLearner`]: its input, its action, and the
/// observer-model's `pi_hat(a | s, g)` from its own values.
pub trait MazeLearner: StepLearner {
    fn input(maze: &Maze, core: &MaalCore, cells: &[u32; MAX_AGENTS], x: &mut Self::Input);
    fn action_index(taken: &Self::Taken) -> usize;
    /// `lik[g] = pi_hat(action | joint state of prev_cells, g)` for every goal.
    fn own_policy(&mut self, maze: &mut Maze, prev_cells: &[u32; MAX_AGENTS], action: usize, lik: &mut [f64]);
    /// Whether this learner relabels the episode in hindsight.
    fn hindsight(maze: &Maze) -> bool;
    fn relabel(maze: &Maze, x: &mut Self::Input, g: usize);
}

impl MazeLearner for TabularLearner {
    fn input(maze: &Maze, core: &MaalCore, cells: &[u32; MAX_AGENTS], x: &mut usize) {
        *x = maze.encode_state(core, cells);
    }

    fn action_index(&a: &usize) -> usize {
        a
    }

    fn own_policy(&mut self, maze: &mut Maze, prev_cells: &[u32; MAX_AGENTS], action: usize, lik: &mut [f64]) {
        let (joint, ng) = (maze.joint_index(prev_cells), maze.n_goals);
        for (g, l) in lik.iter_mut().enumerate().take(ng) {
            *l = self.softmax_prob(joint * ng + g, action, maze.observer_model_temperature);
        }
    }

    fn hindsight(maze: &Maze) -> bool {
        maze.hindsight && !maze.has_goal && maze.recognition_in_policy && maze.leader.is_some()
    }

    /// The state `joint * (goals + 1) + prediction` with the prediction `g`.
    fn relabel(maze: &Maze, s: &mut usize, g: usize) {
        *s = *s - *s % (maze.n_goals + 1) + g;
    }
}

impl MazeLearner for NeuralLearner {
    fn input(maze: &Maze, core: &MaalCore, cells: &[u32; MAX_AGENTS], x: &mut Vec<F>) {
        maze.fill_input(cells, maze.goal_slot(core), x);
    }

    fn action_index(taken: &Taken) -> usize {
        match taken {
            Taken::Discrete(a) => *a,
            Taken::Continuous(_) => unreachable!("the maze's DQN takes discrete actions"),
        }
    }

    fn own_policy(&mut self, maze: &mut Maze, prev_cells: &[u32; MAX_AGENTS], action: usize, lik: &mut [f64]) {
        let NeuralLearner::Dqn(dqn) = self else { unreachable!("the maze's network is DQN's") };
        let tau = maze.observer_model_temperature;
        let mut x = std::mem::take(&mut maze.scratch);
        for (g, l) in lik.iter_mut().enumerate().take(maze.n_goals) {
            maze.fill_input(prev_cells, Some(g), &mut x);
            let q = dqn.q_values(&x).expect("sized");
            let q: Vec<f64> = q.iter().map(|&v| v as f64).collect();
            let mut p = vec![0.0; q.len()];
            softmax(&q, tau, &mut p);
            *l = p[action];
        }
        maze.scratch = x;
    }

    fn hindsight(_maze: &Maze) -> bool {
        false
    }

    fn relabel(_maze: &Maze, _x: &mut Vec<F>, _g: usize) {}
}

/// The maze's observation: the cell of every agent.
fn cells_of(obs: &Observation) -> [u32; MAX_AGENTS] {
    let mut cells = [0; MAX_AGENTS];
    for (c, &v) in cells.iter_mut().zip(obs.values()) {
        *c = v as u32;
    }
    cells
}

impl Maze {
    /// Agent `id`'s view of the maze `spec` under `config`. `goal_model` is required by the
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
        let joint =
            n_cells.checked_pow(n as u32).filter(|&j| j.checked_mul(n_goals + 1).is_some()).ok_or_else(|| {
                AgentError::Unsupported {
                    agent: id,
                    message: format!("{n} agents on {n_cells} cells: the joint state index overflows"),
                }
            })?;
        let has_goal = spec.has_private_goal(id);
        if has_goal && config.pi == PiMode::ActionInference && goal_model.is_none() {
            return Err(AgentError::Unsupported {
                agent: id,
                message: "action-inference needs the domain's goal model".into(),
            });
        }
        Ok(Maze {
            id,
            n_agents: n,
            n_cells,
            n_goals,
            n_actions,
            leader: (0..n).find(|&j| spec.has_private_goal(j)),
            has_goal,
            recognition_in_policy: config.recognition_in_policy,
            undecided_threshold: config.undecided_threshold,
            pi: config.pi,
            observer_model_temperature: config.observer_model_temperature,
            action_inference_temperature: config.action_inference_temperature,
            hindsight: config.learner.hindsight,
            goal_model,
            joint,
            goal: None,
            estimates: [Belief::uniform(n_goals); MAX_AGENTS],
            scratch: Vec::new(),
        })
    }

    /// The agent's MAAL state: every other agent observes it; an agent with a goal weighs
    /// them (`observer_weights`, uniform by default).
    pub fn core(&self, config: &TrainConfig) -> Result<MaalCore, AgentError> {
        let id = self.id;
        let observers: Vec<usize> = (0..self.n_agents).filter(|&j| j != id).collect();
        let weights = if !self.has_goal {
            None
        } else if config.observer_weights.is_empty() {
            Some(ObserverWeights::uniform(observers.len()))
        } else {
            Some(
                ObserverWeights::new(&config.observer_weights, observers.len())
                    .map_err(|e| AgentError::Weights { agent: id, message: e.to_string() })?,
            )
        };
        Ok(MaalCore::new(id, observers, weights, config.pi, config.beta))
    }

    /// A recognizer of every other agent with a goal.
    pub fn initial_state(&self, spec: &EnvSpec, config: &TrainConfig) -> MazeState {
        let recognizers = (0..self.n_agents)
            .map(|j| {
                (j != self.id && spec.has_private_goal(j)).then(|| {
                    Recognizer::new(self.n_cells, self.n_goals, self.n_actions, config.recognizer_prior)
                        .with_decay(config.recognizer_decay)
                })
            })
            .collect();
        MazeState { recognizers }
    }

    /// The goal part of the policy input: the goals (leader), the prediction or `undecided`
    /// (a follower with recognition in its input), or nothing.
    fn goal_part(&self) -> usize {
        if self.has_goal {
            self.n_goals
        } else if self.recognition_in_policy {
            self.n_goals + 1
        } else {
            0
        }
    }

    /// The tabular learner's states and its goal-blind slots under `shared_values`.
    pub fn tabular_learner(&self, spec: &EnvSpec, config: &TrainConfig) -> TabularLearner {
        let states = self.joint * self.goal_part().max(1);
        let shared =
            (!self.has_goal && self.recognition_in_policy && self.leader.is_some() && config.learner.shared_values)
                .then_some(self.n_goals + 1);
        TabularLearner::new(states, spec.n_actions(), config, shared)
    }

    /// DQN over the one-hot input (its initial weights drawn from `rng`).
    pub fn dqn(&self, config: &TrainConfig, rng: &mut Rng) -> NeuralLearner {
        let dim = self.n_agents * self.n_cells + self.goal_part();
        NeuralLearner::Dqn(Box::new(Dqn::new(dim, self.n_actions, config.dqn.clone(), rng)))
    }

    /// Mixed-radix index of the joint positions of all agents.
    fn joint_index(&self, cells: &[u32; MAX_AGENTS]) -> usize {
        cells[..self.n_agents].iter().rev().fold(0usize, |acc, &c| acc * self.n_cells + c as usize)
    }

    /// The goal slot of the input: the goal (leader), the follower's prediction or `n_goals`
    /// for undecided, or none (no recognition in the input).
    fn goal_slot(&self, core: &MaalCore) -> Option<usize> {
        if let Some(g) = self.goal {
            return Some(g);
        }
        if !self.recognition_in_policy {
            return None;
        }
        Some(match self.leader.and_then(|l| core.beliefs[l]).map(|b| b.predict(self.undecided_threshold)) {
            Some(Prediction::Goal(g)) => g,
            _ => self.n_goals,
        })
    }

    /// The tabular state: the joint positions of all agents, then the goal slot.
    fn encode_state(&self, core: &MaalCore, cells: &[u32; MAX_AGENTS]) -> usize {
        let joint = self.joint_index(cells);
        match self.goal_slot(core) {
            None => joint,
            Some(slot) => joint * self.goal_part() + slot,
        }
    }

    /// DQN's input for `cells` into `x`: one-hot cells, then the goal part with `slot` set.
    fn fill_input(&self, cells: &[u32; MAX_AGENTS], slot: Option<usize>, x: &mut Vec<F>) {
        let (n, nc, part) = (self.n_agents, self.n_cells, self.goal_part());
        x.clear();
        x.resize(n * nc + part, 0.0);
        for (i, &c) in cells[..n].iter().enumerate() {
            x[i * nc + c as usize] = 1.0;
        }
        if let (Some(s), true) = (slot, part > 0) {
            x[n * nc + s] = 1.0;
        }
    }
}

impl<L: MazeLearner> Domain<L> for Maze {
    type State = MazeState;

    fn begin_episode(&mut self, state: &mut MazeState, core: &mut MaalCore, obs: &Observation) {
        self.goal = obs.own_goal();
        let recognised = (0..self.n_agents).filter(|&j| state.recognizers[j].is_some());
        core.begin_episode(obs.header.episode, recognised, self.n_goals);
        self.estimates = [Belief::uniform(self.n_goals); MAX_AGENTS];
        for rec in state.recognizers.iter_mut().flatten() {
            rec.discard_episode();
        }
    }

    /// Plan recognition on the others' actions at `t - 1`, and the decentralized estimates.
    fn recognise(
        &mut self,
        state: &mut MazeState,
        core: &mut MaalCore,
        learner: Option<&mut L>,
        prev: &Observation,
        obs: &Observation,
    ) -> Result<(), AgentError> {
        for j in 0..self.n_agents {
            let a = obs.last_actions[j].discrete;
            if a as usize >= self.n_actions {
                return Err(AgentError::BadAction { agent: self.id, other: j, action: a, n_actions: self.n_actions });
            }
        }
        let prev_cells = cells_of(prev);
        for (j, rec) in state.recognizers.iter_mut().enumerate() {
            if let (Some(rec), Some(b)) = (rec.as_mut(), core.beliefs[j].as_mut()) {
                rec.observe(b, prev_cells[j], obs.last_actions[j].discrete as usize);
            }
        }
        if self.goal.is_none() {
            return Ok(());
        }
        match self.pi {
            PiMode::Centralized => {}
            PiMode::ObserverModel => {
                // every observer sees the same actions: one estimate, kept in slot 0
                let action = obs.last_actions[self.id].discrete as usize;
                let mut lik = [0.0; MAX_GOALS];
                learner.expect("a maze agent has a learner").own_policy(self, &prev_cells, action, &mut lik);
                self.estimates[0].update(|g| lik[g]);
            }
            PiMode::ActionInference => {
                let model = self.goal_model.as_deref().expect("checked in new");
                for &j in core.observers() {
                    action_inference_update(
                        &mut self.estimates[j],
                        model,
                        self.n_actions,
                        self.action_inference_temperature,
                        prev_cells[j],
                        obs.last_actions[j].discrete as usize,
                    );
                }
            }
        }
        Ok(())
    }

    /// The recognizers learn from the revealed goals (unless `frozen`).
    fn end_episode(
        &mut self,
        state: &mut MazeState,
        obs: &Observation,
        frozen: bool,
        _rng: &mut Rng,
    ) -> Result<(), AgentError> {
        for (j, rec) in state.recognizers.iter_mut().enumerate() {
            if let Some(rec) = rec {
                match obs.revealed_goal(j) {
                    Some(g) if !frozen => rec.reveal(g),
                    _ => rec.discard_episode(),
                }
            }
        }
        Ok(())
    }

    /// `b_hat^i_t` (Eq. p), decentralized: `observer-model`'s one estimate (slot 0), or
    /// `action-inference`'s per observer, aggregated with their weights.
    fn estimate(&self, core: &MaalCore) -> Belief {
        match self.pi {
            PiMode::ActionInference => {
                let observers = core.observers();
                let per: [Belief; MAX_AGENTS] =
                    std::array::from_fn(|k| self.estimates[observers.get(k).copied().unwrap_or(0)]);
                core.aggregate(&per[..observers.len()]).expect("an agent with an estimate has weights")
            }
            _ => self.estimates[0],
        }
    }

    fn goal(&self, _core: &MaalCore, _obs: &Observation) -> Option<usize> {
        self.goal
    }

    fn input(&self, core: &MaalCore, obs: &Observation, _goal: Option<usize>, x: &mut L::Input) {
        L::input(self, core, &cells_of(obs), x);
    }

    fn action(&self, taken: &L::Taken) -> ActionData {
        ActionData::discrete(L::action_index(taken))
    }

    fn hindsight(&self) -> bool {
        L::hindsight(self)
    }

    /// The leader's revealed goal.
    fn revealed_goal(&self, obs: &Observation) -> Option<usize> {
        self.leader.and_then(|l| obs.revealed_goal(l))
    }

    fn relabel(&self, x: &mut L::Input, g: usize) {
        L::relabel(self, x, g);
    }
}

/// Agent `id` of a maze run, fresh or from the checkpoint taken after `from.1` episodes in
/// `from.0`: DQN under `algorithm = "dqn"`, else a table.
pub fn build_agent(
    id: usize,
    spec: &EnvSpec,
    model: Box<dyn GoalModel + Send>,
    config: &TrainConfig,
    from: Option<(&RunDir, u64)>,
) -> Result<Box<dyn Agent>, BuildError> {
    let maze = Maze::new(id, spec, config, Some(model))?;
    let core = maze.core(config)?;
    let domain = maze.initial_state(spec, config);
    let mut rng = agent_rng(config.seed, id);
    Ok(if config.algorithm == Algorithm::Dqn {
        let learner = Some(maze.dqn(config, &mut rng));
        let state = DomainState { id, next_episode: 0, rng, learner, domain };
        Box::new(MazeDqnAgent::from_parts(maze, state, core, spec, config).resumed(from)?)
    } else {
        let learner = Some(maze.tabular_learner(spec, config));
        let state = DomainState { id, next_episode: 0, rng, learner, domain };
        Box::new(MazeAgent::from_parts(maze, state, core, spec, config).resumed(from)?)
    })
}

/// A fresh tabular agent `id`.
#[cfg(test)]
fn tabular_agent(
    id: usize,
    spec: &EnvSpec,
    config: &TrainConfig,
    model: Option<Box<dyn GoalModel + Send>>,
) -> Result<MazeAgent, AgentError> {
    let maze = Maze::new(id, spec, config, model)?;
    let core = maze.core(config)?;
    let state = DomainState {
        id,
        next_episode: 0,
        rng: agent_rng(config.seed, id),
        learner: Some(maze.tabular_learner(spec, config)),
        domain: maze.initial_state(spec, config),
    };
    Ok(MazeAgent::from_parts(maze, state, core, spec, config))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learners::tabular::QTable;
    use maal_shared::spec::{AgentSpec, Role, Space};
    use maal_shared::wire::{MessageHeader, FLAG_EVAL, FLAG_TERMINATED, NO_GOAL};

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
        let maze = Maze::new(0, &spec, &config, None).unwrap();
        let mut learner = maze.tabular_learner(&spec, &config);
        // joint state: leader cell 2, follower cell 1 -> 2 + 3 * 1 = 5; states are joint * 2 + goal
        learner.q = QTable::filled(learner.q.states(), 2, 0.0);
        learner.q.set(5 * 2, 1, 1.0); // goal A: action 1 has value 1
        learner.q.set(5 * 2 + 1, 0, 2f64.ln()); // goal B: action 0 has value ln 2
        let (core, domain) = (maze.core(&config).unwrap(), maze.initial_state(&spec, &config));
        let state = DomainState { id: 0, next_episode: 0, rng: agent_rng(0, 0), learner: Some(learner), domain };
        let mut agent = MazeAgent::from_parts(maze, state, core, &spec, &config);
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
    fn play_episode(agent: &mut MazeAgent, id: usize) {
        play(agent, id, 0, 0);
    }

    /// [`play_episode`] as episode `episode` with `flags` (`FLAG_EVAL`) on every observation.
    fn play(agent: &mut MazeAgent, id: usize, episode: u64, flags: u32) {
        for (t, cells) in [[0, 0], [1, 1], [2, 2]].into_iter().enumerate() {
            let mut o = obs(t as u32, cells, [1, 1]);
            (o.header.agent, o.header.episode, o.flags) = (id as u32, episode, flags);
            if id != 0 {
                o.goal = NO_GOAL;
            }
            if t == 2 {
                o.reward = 1.0;
                o.flags |= FLAG_TERMINATED;
                o.revealed_goals[0] = 1;
            }
            agent.observe(&o).unwrap();
            agent.act().unwrap();
        }
    }

    /// An evaluation episode between two training episodes changes nothing the training
    /// episodes see: the table, the recognizers and the generator stay those of an agent that
    /// never ran it (its greedy ties are broken with the block's own generator, and every
    /// action is tied in a fresh table); an agent frozen for good (`maal show`) learns nothing.
    #[test]
    fn evaluation_episodes_and_frozen_agents_leave_training_untouched() {
        let config = TrainConfig { beta: 0.1, ..Default::default() };
        for id in [0, 1] {
            let (mut a, mut b) = (
                tabular_agent(id, &spec(), &config, None).unwrap(),
                tabular_agent(id, &spec(), &config, None).unwrap(),
            );
            play(&mut a, id, 0, 0);
            play(&mut b, id, 0, 0);
            play(&mut a, id, 1, FLAG_EVAL);
            assert_eq!(a.state(), b.state(), "agent {id}: the evaluation episode left a trace");
            play(&mut a, id, 1, 0);
            play(&mut b, id, 1, 0);
            assert_eq!(a.state(), b.state(), "agent {id}: the next training episode differs");
            let before = a.state().clone();
            a.set_evaluation(true);
            play(&mut a, id, 2, 0);
            assert_eq!(a.state().learner, before.learner, "agent {id}: a frozen agent learned");
            assert_eq!(a.state().domain, before.domain, "agent {id}: a frozen agent's recognizers learned");
            play(&mut b, id, 2, 0);
            assert_ne!(b.state().learner, before.learner, "agent {id}: training learns");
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
            let mut a = tabular_agent(0, &spec(), &replay_config(replay, false), None).unwrap();
            play_episode(&mut a, 0);
            let q = &a.state().learner.as_ref().unwrap().q;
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
            let mut f = tabular_agent(1, &spec(), &replay_config(false, hindsight), None).unwrap();
            play_episode(&mut f, 1);
            let q = &f.state().learner.as_ref().unwrap().q;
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
        let mut f = tabular_agent(1, &spec(), &c, None).unwrap();
        play_episode(&mut f, 1);
        let l = f.state().learner.as_ref().unwrap();
        let (q, blind) = (&l.q, l.shared.as_ref().expect("a follower with recognition"));
        let j1 = 1 + 3;
        let a = (0..2).find(|&a| q.get(j1 * 3 + 2, a) != 0.0).expect("the last step learned");
        assert_eq!((blind.get(j1, a), q.get(j1 * 3 + 2, a)), (0.5, 0.5));
        for slot in [0, 1] {
            assert_eq!(l.value(j1 * 3 + slot, a), 0.5, "slot {slot} shares the goal-blind half");
        }
        // the leader and the single table have no goal-blind part
        assert!(tabular_agent(0, &spec(), &c, None).unwrap().state().learner.as_ref().unwrap().shared.is_none());
        c.learner.shared_values = false;
        assert!(tabular_agent(1, &spec(), &c, None).unwrap().state().learner.as_ref().unwrap().shared.is_none());
    }

    #[test]
    fn out_of_order_observations_are_rejected() {
        let spec = spec();
        let mut agent = tabular_agent(0, &spec, &TrainConfig::default(), None).unwrap();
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
