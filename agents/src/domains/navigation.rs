//! Simple Navigation's agents: plan recognition with a goal-directed Boltzmann model, `P^i`
//! (centralized or `observer-model`), the legibility gain, and a policy: the scripted one-step
//! lookahead (`--method scripted`) or a neural learner (DQN, DDPG, TD3) trained on the shaped
//! reward.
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
//! path length around the obstacles ([`path_length`]) to the agent's aim after the move takes
//! effect (MPE moves the position with the
//! old velocity first, so a move shows two steps on: `p + v dt + (v (1 - damping) + 5 u dt)
//! dt`), plus `beta` times the KLG that the agent's `P^i` predicts for that move. The aim is the
//! agent's goal: the leader's target, a follower's predicted target; undecided, a follower
//! heads for its best guess, the landmarks weighted by its belief (no legibility term then).
//! Ties go to the lower index.
//!
//! **Neural policies** (DQN, DDPG, TD3): the input is `[o^i, onehot(g), aim]` (`policy_input =
//! "aim"`, the default), `g` the leader's target or an observer's predicted target (zeros while
//! undecided), `aim` where the agent heads relative to it (the scripted agents' aim); with
//! `"one-hot"` the paper's `[o^i, onehot(g)]`; with `"belief"` an observer gets its belief
//! vector instead of the one-hot; under
//! `recognition_in_policy = false` an observer gets nothing after `o^i`). Each step the agent
//! records the transition `(x_{t-1}, a_{t-1}, r_tilde_t, x_t)` that ends at observation `t`,
//! terminal only if the episode terminated (truncation bootstraps), and learns on its
//! learner's schedule. DQN's epsilon falls over episodes ([`maal_shared::neural::DqnConfig`]).
//! DDPG and TD3 act in `[-1, 1]^2`, a force `(f_x, f_y)`, which becomes MPE's five numbers
//! `[0, max(-f_x, 0), max(f_x, 0), max(-f_y, 0), max(f_y, 0)]` here, in
//! [`maal_shared::particle::continuous_action_of`]; MPE's `_set_action` turns them back into
//! `u = (a2 - a1, a4 - a3) = (f_x, f_y)`.
//!
//! **Greedy evaluation** (`eval_every`, an episode flagged `FLAG_EVAL`): recognition, `P^i` and
//! the legibility gain run as in training (they are what the episode measures), but nothing is
//! learned and no random number is drawn: no transition is recorded, DQN takes its argmax and
//! DDPG/TD3 the actor's `mu(x)`, an LSTM recognizer keeps no episode, and the episode does not
//! count towards the agent's next training episode. A training run therefore plays the same
//! training episodes with evaluation on or off.

use serde::{Deserialize, Serialize};

use maal_shared::belief::{Belief, Prediction};
use maal_shared::config::{Algorithm, PiMode, PolicyInput, RecognizerKind, TrainConfig};
use maal_shared::legibility::legibility_gain;
use maal_shared::observers::ObserverWeights;
use maal_shared::particle::{self as mpe, continuous_action_of, continuous_control, discrete_control};
use maal_shared::rundir::RunDir;
use maal_shared::seeding::{agent_rng, Rng};
use maal_shared::spec::{EnvSpec, Space};
use maal_shared::wire::{ActionData, Observation, MAX_AGENTS, MAX_GOALS};

use crate::learners::dqn::Dqn;
use crate::learners::neural::{NeuralLearner, Taken};
use crate::learners::td3::Td3;
use crate::maal::domain::{Domain, DomainAgent, DomainState};
use crate::maal::error::{AgentError, BuildError};
use crate::maal::MaalCore;
use crate::nn::F;
use crate::recognition::boltzmann::{BoltzmannRecognizer, LikelihoodTable};
use crate::recognition::lstm::{LstmRecognizer, Track};

/// Numbers per landmark and step in the LSTM recognizer's input (see `NavAgent::lstm_input`).
const LSTM_FEATURES: usize = 4;

/// The unit control an action carries on the wire, `None` before the first step.
fn control_of(a: &ActionData) -> Option<[f64; 2]> {
    if a.dim as usize == mpe::CONTINUOUS_DIM {
        Some(continuous_control(&a.continuous[..mpe::CONTINUOUS_DIM]))
    } else {
        a.discrete_index().and_then(discrete_control)
    }
}

/// What of Simple Navigation survives episodes besides the generator and the learner: the
/// LSTM recognizers (`recognizer = "lstm"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavRecognizers {
    /// `lstm[j]`: the LSTM recognizer of agent `j`'s target.
    pub lstm: Vec<Option<LstmRecognizer>>,
    /// `observer-model` with the LSTM: this agent's own copy of its observers' recognizer.
    pub self_lstm: Option<LstmRecognizer>,
}

/// A Simple Navigation agent's checkpointed state.
pub type NavState = DomainState<NavRecognizers>;

/// A Simple Navigation agent: the generic MAAL agent over [`Navigation`].
pub type NavAgent = DomainAgent<Navigation>;

/// What Simple Navigation's observations mean to agent `id` (see the module docs).
pub struct Navigation {
    id: usize,
    spec: EnvSpec,
    config: TrainConfig,
    recognizer: BoltzmannRecognizer,
    n_landmarks: usize,
    n_obstacles: usize,
    /// The agents this one recognises, and where each sits in its observation.
    targets: Vec<(usize, usize)>,
    /// Whether training episodes are relabelled in hindsight.
    hindsight: bool,
    /// `observer-model`: the agent's own run of its observers' recognizer.
    self_model: Belief,
    /// The Boltzmann terms at this agent's own position, computed by the legible choice at
    /// (episode, step): the next observation's self-model update needs the same terms.
    own_table: Option<((u64, u32), LikelihoodTable)>,
    /// The Boltzmann terms at each Boltzmann target's position in the observation of
    /// (episode, step), computed by `settle` after the step message is out: the next
    /// observation's update of the belief about that target needs only its control's column.
    target_tables: [Option<((u64, u32), LikelihoodTable)>; MAX_AGENTS],
    /// How many recognition updates used a table of `target_tables`.
    prefetch_hits: u64,
    /// The LSTM recognizers' running states this episode (by target; and the own copy's).
    tracks: Vec<Option<Track>>,
    self_track: Option<Track>,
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
        let targets_of = spec.targets_of(id);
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
        let mut rng = agent_rng(config.seed, id);
        let continuous = matches!(spec.agents[id].action, Space::Box { .. });
        let obs_dim = spec.agents[id].observation.dim();
        let has_goal_input = spec.has_private_goal(id) || config.recognition_in_policy;
        let aim_input = if config.policy_input == PolicyInput::Aim { 2 } else { 0 };
        let input_dim = obs_dim + if has_goal_input { n_goals + aim_input } else { 0 };
        let learner = match config.algorithm {
            Algorithm::Dqn if continuous => {
                return Err(unsupported("dqn needs discrete actions (env.continuous = false)"));
            }
            Algorithm::Ddpg | Algorithm::Td3 if !continuous => {
                return Err(unsupported("ddpg and td3 need continuous actions (env.continuous = true)"));
            }
            Algorithm::Dqn => {
                let n_actions = spec.agents[id].action.n();
                Some(NeuralLearner::Dqn(Box::new(Dqn::new(input_dim, n_actions, config.dqn.clone(), &mut rng))))
            }
            Algorithm::Ddpg => Some(NeuralLearner::Td3(Box::new(crate::learners::ddpg::ddpg(
                input_dim,
                2,
                config.ddpg.clone(),
                &mut rng,
            )))),
            Algorithm::Td3 => Some(NeuralLearner::Td3(Box::new(Td3::new(input_dim, 2, config.td3.clone(), &mut rng)))),
            Algorithm::Scripted => None,
            a => return Err(unsupported(&format!("{} is a tabular learner (the maze's)", a.name()))),
        };
        // relabelling needs a recognised goal in the policy's input and no goal of its own
        let hindsight = !spec.has_private_goal(id)
            && config.recognition_in_policy
            && !spec.targets_of(id).is_empty()
            && match config.algorithm {
                Algorithm::Dqn => config.dqn.hindsight,
                Algorithm::Ddpg => config.ddpg.hindsight,
                Algorithm::Td3 => config.td3.hindsight,
                _ => false,
            };
        let lstm_dim = LSTM_FEATURES;
        let lstm_of = |rng: &mut Rng| LstmRecognizer::new(lstm_dim, n_goals, config.lstm.clone(), rng);
        let use_lstm = config.recognizer == RecognizerKind::Lstm;
        let lstm: Vec<Option<LstmRecognizer>> =
            (0..spec.n_agents()).map(|j| (use_lstm && targets_of.contains(&j)).then(|| lstm_of(&mut rng))).collect();
        let self_lstm =
            (use_lstm && !observers.is_empty() && config.pi == PiMode::ObserverModel).then(|| lstm_of(&mut rng));
        let domain = Navigation {
            id,
            spec: spec.clone(),
            config: config.clone(),
            recognizer: BoltzmannRecognizer {
                kappa: config.env.kappa,
                continuous: matches!(spec.agents[id].action, Space::Box { .. }),
            },
            n_landmarks: n_goals,
            n_obstacles: config.env.obstacles,
            targets,
            hindsight,
            self_model: Belief::uniform(n_goals),
            own_table: None,
            target_tables: [None; MAX_AGENTS],
            prefetch_hits: 0,
            tracks: vec![None; spec.n_agents()],
            self_track: None,
        };
        let state = NavState { id, next_episode: 0, rng, learner, domain: NavRecognizers { lstm, self_lstm } };
        let core = MaalCore::new(id, observers, weights, config.pi, config.beta);
        Ok(DomainAgent::from_parts(domain, state, core, spec, config))
    }

    pub fn build(
        id: usize,
        spec: &EnvSpec,
        config: &TrainConfig,
        from: Option<(&RunDir, u64)>,
    ) -> Result<Self, BuildError> {
        NavAgent::new(id, spec, config)?.resumed(from)
    }

    /// How many recognition updates used the terms [`crate::maal::Agent::settle`] computed ahead.
    pub fn prefetch_hits(&self) -> u64 {
        self.domain().prefetch_hits
    }
}

impl Navigation {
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

    /// The LSTM recognizer's input for an agent at `from` (relative to the observation's
    /// owner) with velocity `vel` and control `u`: for every landmark `g`, with `e` the unit
    /// vector from the agent to it, the push towards it `u . e`, the velocity towards it
    /// `vel . e`, its distance, and the push's size `|u|` ([`LSTM_FEATURES`] numbers).
    fn lstm_input(&self, o: &Observation, from: [f64; 2], vel: [f64; 2], u: [f64; 2]) -> Vec<F> {
        let mut x = Vec::with_capacity(LSTM_FEATURES * self.n_landmarks);
        let push = (u[0] * u[0] + u[1] * u[1]).sqrt();
        for g in 0..self.n_landmarks {
            let l = Self::landmark(o, g);
            let d = [l[0] - from[0], l[1] - from[1]];
            let dist = (d[0] * d[0] + d[1] * d[1]).sqrt();
            let e = if dist > 0.0 { [d[0] / dist, d[1] / dist] } else { [0.0; 2] };
            let toward = |w: [f64; 2]| (w[0] * e[0] + w[1] * e[1]) as F;
            x.extend([toward(u), toward(vel), dist as F, push as F]);
        }
        x
    }

    /// The observed agent in `slot`: its velocity.
    fn observed_vel(&self, o: &Observation, slot: usize) -> [f64; 2] {
        let base = 4 + 2 * (self.n_landmarks + self.n_obstacles) + 6 * slot;
        [Self::value(o, base + 2), Self::value(o, base + 3)]
    }

    fn update(&self, belief: &mut Belief, u: [f64; 2], directions: &[[f64; 2]]) {
        let mut lik = [0.0; MAX_GOALS];
        self.recognizer.likelihoods(u, &directions[..self.n_landmarks], &mut lik[..self.n_landmarks]);
        belief.update(|g| lik[g]);
    }

    /// [`Self::update`] for control `u` of an agent at `from` in observation `o`, reading the
    /// column of `cached` when it holds the terms at `o`'s (episode, step) and `u` is a discrete
    /// control (the same numbers: `update` makes the same table then); true when it did.
    fn update_at(
        &self,
        belief: &mut Belief,
        u: [f64; 2],
        o: &Observation,
        from: [f64; 2],
        cached: Option<((u64, u32), LikelihoodTable)>,
    ) -> bool {
        let key = (o.header.episode, o.header.step);
        let taken = (0..mpe::N_DISCRETE).find(|&a| discrete_control(a) == Some(u));
        if let (Some((_, table)), Some(a)) = (cached.filter(|(k, _)| *k == key), taken) {
            let mut lik = [0.0; MAX_GOALS];
            table.likelihoods(a, &mut lik[..self.n_landmarks]);
            belief.update(|g| lik[g]);
            return true;
        }
        let mut directions = [[0.0; 2]; MAX_GOALS];
        self.directions_from(o, from, &mut directions);
        self.update(belief, u, &directions);
        false
    }

    /// The goal this agent pursues and is legible about: the leader's target, a follower's
    /// prediction of the first agent it recognises (`None` while undecided).
    fn own_goal(&self, core: &MaalCore, obs: &Observation) -> Option<usize> {
        if let Some(g) = obs.own_goal() {
            return Some(g);
        }
        let (t, _) = *self.targets.first()?;
        match core.beliefs[t]?.predict(self.config.undecided_threshold) {
            Prediction::Goal(g) => Some(g),
            Prediction::Undecided => None,
        }
    }

    /// Obstacle `k` relative to this agent in observation `o`.
    fn obstacle(&self, o: &Observation, k: usize) -> [f64; 2] {
        let base = 4 + 2 * (self.n_landmarks + k);
        [Self::value(o, base), Self::value(o, base + 1)]
    }

    /// Where an agent heads: its goal's landmark, or while undecided its best guess of the
    /// target, the landmarks weighted by its belief about the agent it recognises (`None`
    /// for an agent that recognises no one).
    fn aim(&self, core: &MaalCore, obs: &Observation, goal: Option<usize>) -> Option<[f64; 2]> {
        if let Some(g) = goal {
            return Some(Self::landmark(obs, g));
        }
        let (t, _) = *self.targets.first()?;
        let b = core.beliefs[t]?;
        let mut p = [0.0; 2];
        for g in 0..self.n_landmarks {
            let l = Self::landmark(obs, g);
            p = [p[0] + b.prob(g) * l[0], p[1] + b.prob(g) * l[1]];
        }
        Some(p)
    }

    /// The lookahead policy: the discrete move with the best one-step objective, the path
    /// length to the aim around the obstacles (see [`path_length`]) plus beta times the KLG
    /// of the move.
    fn choose(&mut self, core: &MaalCore, o: &Observation, goal: Option<usize>, estimate: Option<&Belief>) -> usize {
        let Some(l) = self.aim(core, o, goal) else { return 0 };
        let v = [Self::value(o, 0), Self::value(o, 1)];
        // obstacles grown by the agent's radius and the contact margin: the agent's centre
        // must stay out of them
        let grow = self.config.env.agent_radius + CLEARANCE;
        let mut obstacles = [([0.0; 2], 0.0); MAX_OBSTACLES];
        let n_obstacles = self.n_obstacles.min(MAX_OBSTACLES);
        for (k, ob) in obstacles.iter_mut().enumerate().take(n_obstacles) {
            *ob = (self.obstacle(o, k), self.config.env.obstacle_radius + grow);
        }
        let obstacles = &obstacles[..n_obstacles];
        let keep = 1.0 - mpe::DAMPING;
        let mut directions = [[0.0; 2]; MAX_GOALS];
        self.directions_from(o, [0.0, 0.0], &mut directions);
        let legible = estimate.is_some() && goal.is_some() && self.config.beta > 0.0;
        let table = legible.then(|| self.recognizer.table(&directions[..self.n_landmarks]));
        if let Some(t) = table {
            self.own_table = Some(((o.header.episode, o.header.step), t));
        }
        let mut lik = [0.0; MAX_GOALS];
        let mut best = (f64::NEG_INFINITY, 0);
        for a in 0..mpe::N_DISCRETE {
            let u = discrete_control(a).expect("0..5");
            let v1 = [v[0] * keep + u[0] * mpe::SENSITIVITY * mpe::DT, v[1] * keep + u[1] * mpe::SENSITIVITY * mpe::DT];
            let p2 = [v[0] * mpe::DT + v1[0] * mpe::DT, v[1] * mpe::DT + v1[1] * mpe::DT];
            let mut j = -path_length(p2, l, obstacles);
            if let (Some(b), Some(table), Some(g)) = (estimate, &table, goal) {
                let mut next = *b;
                table.likelihoods(a, &mut lik[..self.n_landmarks]);
                next.update(|g| lik[g]);
                j += self.config.beta * legibility_gain(Some(b), &next, g);
            }
            if j > best.0 {
                best = (j, a);
            }
        }
        best.1
    }
}

impl Domain<NeuralLearner> for Navigation {
    type State = NavRecognizers;

    fn shape(state: &NavRecognizers) -> Vec<String> {
        let mut parts = Vec::new();
        for (j, r) in state.lstm.iter().enumerate() {
            if let Some(r) = r {
                parts.push(format!("recognizer of agent {j}: {}", r.shape()));
            }
        }
        if let Some(r) = &state.self_lstm {
            parts.push(format!("own recognizer copy: {}", r.shape()));
        }
        parts
    }

    fn begin_episode(&mut self, state: &mut NavRecognizers, core: &mut MaalCore, obs: &Observation) {
        let ng = self.n_landmarks;
        core.begin_episode(obs.header.episode, self.targets.iter().map(|&(t, _)| t), ng);
        for &(t, _) in &self.targets {
            self.tracks[t] = state.lstm[t].as_ref().map(LstmRecognizer::begin);
        }
        self.self_track = state.self_lstm.as_ref().map(LstmRecognizer::begin);
        self.self_model = Belief::uniform(ng);
    }

    fn recognise(
        &mut self,
        state: &mut NavRecognizers,
        core: &mut MaalCore,
        _learner: Option<&mut NeuralLearner>,
        prev: &Observation,
        obs: &Observation,
    ) -> Result<(), AgentError> {
        let (id, h) = (self.id, obs.header);
        for &(t, slot) in &self.targets {
            let Some(u) = control_of(&obs.last_actions[t]) else {
                return Err(AgentError::Unsupported {
                    agent: id,
                    message: format!("no action of agent {t} at step {}", h.step),
                });
            };
            let from = self.observed_pos(prev, slot);
            if self.tracks[t].is_some() {
                let x = self.lstm_input(prev, from, self.observed_vel(prev, slot), u);
                let (rec, track) = (
                    state.lstm[t].as_ref().expect("a track has its recognizer"),
                    self.tracks[t].as_mut().expect("checked"),
                );
                let b = rec.step(track, &x).map_err(|e| lstm_failed(id, h.episode, e))?;
                core.beliefs[t] = Some(b);
                continue;
            }
            let mut b = core.beliefs[t].expect("set at step 0");
            // the terms `settle` computed at this position while the step was out
            if self.update_at(&mut b, u, prev, from, self.target_tables[t]) {
                self.prefetch_hits += 1;
            }
            core.beliefs[t] = Some(b);
        }
        if core.estimates() && self.config.pi == PiMode::ObserverModel {
            if let Some(u) = control_of(&obs.last_actions[id]) {
                let vel = [Self::value(prev, 0), Self::value(prev, 1)];
                let x = self.lstm_input(prev, [0.0, 0.0], vel, u);
                if let (Some(rec), Some(track)) = (state.self_lstm.as_ref(), self.self_track.as_mut()) {
                    self.self_model = rec.step(track, &x).map_err(|e| lstm_failed(id, h.episode, e))?;
                } else {
                    let mut b = self.self_model;
                    // the terms the choice at the previous step computed at this position
                    self.update_at(&mut b, u, prev, [0.0, 0.0], self.own_table);
                    self.self_model = b;
                }
            }
        }
        Ok(())
    }

    fn end_episode(
        &mut self,
        state: &mut NavRecognizers,
        obs: &Observation,
        eval: bool,
        rng: &mut Rng,
    ) -> Result<(), AgentError> {
        let (id, episode) = (self.id, obs.header.episode);
        if eval {
            // a greedy episode teaches no recognizer
            self.tracks.iter_mut().for_each(|t| *t = None);
            self.self_track = None;
            return Ok(());
        }
        // the target is revealed: every LSTM recognizer keeps the episode and trains
        for (t, rec) in state.lstm.iter_mut().enumerate() {
            if let (Some(rec), Some(track)) = (rec.as_mut(), self.tracks[t].take()) {
                if let Some(g) = obs.revealed_goal(t) {
                    rec.reveal(track, g, rng).map_err(|e| lstm_failed(id, episode, e))?;
                }
            }
        }
        if let (Some(rec), Some(track)) = (state.self_lstm.as_mut(), self.self_track.take()) {
            if let Some(g) = obs.revealed_goal(id) {
                rec.reveal(track, g, rng).map_err(|e| lstm_failed(id, episode, e))?;
            }
        }
        Ok(())
    }

    /// `b_hat^i_t` (Eq. p), decentralized: the agent's own run of its observers' recognizer.
    fn estimate(&self, _core: &MaalCore) -> Belief {
        self.self_model
    }

    fn goal(&self, core: &MaalCore, obs: &Observation) -> Option<usize> {
        self.own_goal(core, obs)
    }

    /// The neural policy's input `[o^i, goal part]` (see the module docs).
    fn input(&self, core: &MaalCore, obs: &Observation, goal: Option<usize>, x: &mut Vec<F>) {
        let ng = self.n_landmarks;
        x.clear();
        x.extend_from_slice(obs.values());
        if self.spec.has_private_goal(self.id) || self.config.recognition_in_policy {
            let start = x.len();
            x.resize(start + ng, 0.0);
            let belief = self.targets.first().and_then(|&(t, _)| core.beliefs[t]);
            match (obs.own_goal(), self.config.policy_input, belief) {
                (None, PolicyInput::Belief, Some(b)) => {
                    for g in 0..ng {
                        x[start + g] = b.prob(g) as F;
                    }
                }
                _ => {
                    if let Some(g) = goal {
                        x[start + g] = 1.0;
                    }
                }
            }
            if self.config.policy_input == PolicyInput::Aim {
                let l = self.aim(core, obs, goal).unwrap_or([0.0; 2]);
                x.extend([l[0] as F, l[1] as F]);
            }
        }
    }

    /// DQN's move, or DDPG/TD3's force `(f_x, f_y)` as MPE's five numbers.
    fn action(&self, taken: &Taken) -> ActionData {
        match taken {
            Taken::Discrete(a) => ActionData::discrete(*a),
            Taken::Continuous(f) => ActionData::continuous(&continuous_action_of([f[0] as f64, f[1] as f64])),
        }
    }

    fn hindsight(&self) -> bool {
        self.hindsight
    }

    /// The revealed target of the first agent this one recognises.
    fn revealed_goal(&self, obs: &Observation) -> Option<usize> {
        self.targets.first().and_then(|&(t, _)| obs.revealed_goal(t))
    }

    /// The goal part of an input: `onehot(g)` and, with the aim, landmark `g`'s position
    /// relative to the agent (observation values `4 + 2g`, `5 + 2g`).
    fn relabel(&self, x: &mut Vec<F>, g: usize) {
        let start = self.spec.agents[self.id].observation.dim();
        let ng = self.n_landmarks;
        x[start..start + ng].fill(0.0);
        x[start + g] = 1.0;
        if self.config.policy_input == PolicyInput::Aim {
            (x[start + ng], x[start + ng + 1]) = (x[4 + 2 * g], x[5 + 2 * g]);
        }
    }

    /// The scripted agents' one-step lookahead (see the module docs).
    fn scripted(
        &mut self,
        core: &MaalCore,
        obs: &Observation,
        goal: Option<usize>,
        estimate: Option<&Belief>,
    ) -> ActionData {
        let a = self.choose(core, obs, goal, estimate);
        if self.recognizer.continuous {
            ActionData::continuous(&continuous_action_of(discrete_control(a).expect("0..5")))
        } else {
            ActionData::discrete(a)
        }
    }

    /// Once the step message is out: the Boltzmann terms at each target's position in this
    /// observation, which the next one's recognition needs (a discrete-action target's control
    /// then picks a column). Skipping it changes nothing: `recognise` computes what is missing.
    fn settle(&mut self, _core: &MaalCore, obs: &Observation) {
        let key = (obs.header.episode, obs.header.step);
        let mut directions = [[0.0; 2]; MAX_GOALS];
        for i in 0..self.targets.len() {
            let (t, slot) = self.targets[i];
            let discrete = matches!(self.spec.agents[t].action, Space::Discrete { .. });
            if !discrete || self.tracks[t].is_some() || self.target_tables[t].is_some_and(|(k, _)| k == key) {
                continue;
            }
            let from = self.observed_pos(obs, slot);
            self.directions_from(obs, from, &mut directions);
            self.target_tables[t] = Some((key, self.recognizer.table(&directions[..self.n_landmarks])));
        }
    }
}

/// The scripted agents plan around at most this many obstacles (the rest are not seen).
const MAX_OBSTACLES: usize = 8;

/// Distance kept from an obstacle's edge beyond the agent's radius when planning (MPE's
/// contact margin is 1e-3; a little more keeps the soft contact force from pushing).
const CLEARANCE: f64 = 0.02;

/// The length of the shortest path from `p` to `q` that stays out of each disc
/// `(centre, radius)` it meets, each detour taken on its own: along the tangent from `p`, the
/// arc and the tangent to `q` (the shortest path around one disc). A point inside a disc
/// leaves it straight (its tangent is 0 long). Detours around several discs add up, which is
/// the shortest path when the discs do not overlap. Grown by the agent's radius, two obstacles
/// overlap when their centres are within 0.74, and then each detour is taken alone, which can
/// aim into the gap between them. Merging overlapping discs into the one that holds both
/// was tried and did worse (the oracle team's success fell from 0.975 to 0.921: a merged disc
/// can hold the target, and an aim inside a disc is approached only to its edge).
pub fn path_length(p: [f64; 2], q: [f64; 2], discs: &[([f64; 2], f64)]) -> f64 {
    let sub = |a: [f64; 2], b: [f64; 2]| [a[0] - b[0], a[1] - b[1]];
    let norm = |a: [f64; 2]| (a[0] * a[0] + a[1] * a[1]).sqrt();
    let d = sub(q, p);
    let straight = norm(d);
    let mut extra = 0.0;
    for &(c, r) in discs {
        // the segment's nearest point to the centre
        let t =
            if straight > 0.0 { ((c[0] - p[0]) * d[0] + (c[1] - p[1]) * d[1]) / (straight * straight) } else { 0.0 };
        let t = t.clamp(0.0, 1.0);
        let near = [p[0] + t * d[0], p[1] + t * d[1]];
        if norm(sub(near, c)) >= r {
            continue;
        }
        let (dp, dq) = (norm(sub(p, c)).max(r), norm(sub(q, c)).max(r));
        let (tp, tq) = ((dp * dp - r * r).sqrt(), (dq * dq - r * r).sqrt());
        let (u, w) = (sub(p, c), sub(q, c));
        let cos = ((u[0] * w[0] + u[1] * w[1]) / (norm(u) * norm(w)).max(f64::MIN_POSITIVE)).clamp(-1.0, 1.0);
        let arc = (cos.acos() - (r / dp).acos() - (r / dq).acos()).max(0.0);
        extra += (tp + tq + r * arc - straight).max(0.0);
    }
    straight + extra
}

fn lstm_failed(agent: usize, episode: u64, e: crate::recognition::lstm::LstmError) -> AgentError {
    AgentError::Learner { agent, episode, message: e.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Around a unit disc at the origin from (-2, 0) to (2, 0): two tangents of sqrt(3) and
    /// the arc between the tangent points, pi - 2 * acos(1/2) = pi/3.
    #[test]
    fn path_length_goes_around_a_disc_by_hand() {
        let disc = [([0.0, 0.0], 1.0)];
        let want = 2.0 * 3f64.sqrt() + std::f64::consts::PI / 3.0;
        assert!((path_length([-2.0, 0.0], [2.0, 0.0], &disc) - want).abs() < 1e-12);
        // a segment that misses the disc is straight, and so is any path without discs
        assert_eq!(path_length([-2.0, 1.5], [2.0, 1.5], &disc), 4.0);
        assert_eq!(path_length([0.0, 0.0], [3.0, 4.0], &[]), 5.0);
        // shorter as the start moves round the disc: the planner's objective has no pit there
        let a = path_length([-2.0, 0.0], [2.0, 0.0], &disc);
        let b = path_length([-2.0, 0.3], [2.0, 0.0], &disc);
        assert!(b < a, "{b} < {a}");
    }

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
