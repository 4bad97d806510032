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

use std::path::Path;

use serde::{Deserialize, Serialize};

use maal_shared::belief::{Belief, Prediction};
use maal_shared::config::{Algorithm, PiMode, PolicyInput, RecognizerKind, TrainConfig};
use maal_shared::legibility::{legibility_gain, shaped_reward};
use maal_shared::observers::ObserverWeights;
use maal_shared::particle::{self as mpe, continuous_action_of, continuous_control, discrete_control};
use maal_shared::rundir::{save_checkpoint, RunDir, RunDirError};
use maal_shared::seeding::{agent_rng, Rng};
use maal_shared::spec::{EnvSpec, Space};
use maal_shared::wire::{ActionData, Observation, StepReport, MAX_AGENTS, MAX_GOALS, NO_GOAL};

use crate::learners::dqn::Dqn;
use crate::learners::neural::{NeuralLearner, Taken};
use crate::learners::td3::Td3;
use crate::maal::agent::Agent;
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

/// What survives episodes: the generator and, for a neural agent, its learner (networks,
/// optimiser moments, replay buffer), so that a resume continues bit for bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavState {
    pub id: usize,
    pub next_episode: u64,
    pub rng: Rng,
    pub learner: Option<NeuralLearner>,
    /// `lstm[j]`: the LSTM recognizer of agent `j`'s target (`recognizer = "lstm"`).
    pub lstm: Vec<Option<LstmRecognizer>>,
    /// `observer-model` with the LSTM: this agent's own copy of its observers' recognizer.
    pub self_lstm: Option<LstmRecognizer>,
}

impl NavState {
    /// The learner's and the recognizers' network shapes, to refuse a checkpoint of another.
    pub fn shape(&self) -> String {
        let mut parts = vec![self.learner.as_ref().map_or("no learner".to_string(), NeuralLearner::shape)];
        for (j, r) in self.lstm.iter().enumerate() {
            if let Some(r) = r {
                parts.push(format!("recognizer of agent {j}: {}", r.shape()));
            }
        }
        if let Some(r) = &self.self_lstm {
            parts.push(format!("own recognizer copy: {}", r.shape()));
        }
        parts.join("; ")
    }
}

/// One transition of a training episode, kept for hindsight relabelling: the action, the
/// environment reward, `terminated`, and the two estimates of `P^i` its legibility term
/// compares (the inputs are [`Hindsight::inputs`]).
#[derive(Debug, Clone)]
struct HindStep {
    taken: Taken,
    reward: f64,
    terminated: bool,
    prev_estimate: Option<Belief>,
    estimate: Option<Belief>,
}

/// A follower's training episode for hindsight relabelling (`[dqn]`/`[ddpg]`/`[td3]`
/// `hindsight`): the policy inputs of steps `0..=T`, one after another, and the `T` transitions
/// between them. Cleared at every episode's start; the buffers keep their capacity.
#[derive(Debug, Clone, Default)]
struct Hindsight {
    on: bool,
    inputs: Vec<F>,
    steps: Vec<HindStep>,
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
    /// Lockstep, `I^i`'s beliefs, `P^i`, the gain and the report ([`MaalCore`]).
    core: MaalCore,
    // the current episode
    obs: Observation,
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
    /// The policy input and action of `t - 1` (neural agents).
    prev: Option<(Vec<F>, Taken)>,
    /// Scratch for the policy input of `t`.
    input: Vec<F>,
    /// The LSTM recognizers' running states this episode (by target; and the own copy's).
    tracks: Vec<Option<Track>>,
    self_track: Option<Track>,
    hindsight: Hindsight,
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
        Ok(NavAgent {
            state: NavState { id, next_episode: 0, rng, learner, lstm, self_lstm },
            spec: spec.clone(),
            config: config.clone(),
            recognizer: BoltzmannRecognizer {
                kappa: config.env.kappa,
                continuous: matches!(spec.agents[id].action, Space::Box { .. }),
            },
            n_landmarks: n_goals,
            n_obstacles: config.env.obstacles,
            targets,
            core: MaalCore::new(id, observers, weights, config.pi, config.beta),
            obs: Observation::empty(id, spec.n_agents()),
            self_model: Belief::uniform(n_goals),
            own_table: None,
            target_tables: [None; MAX_AGENTS],
            prefetch_hits: 0,
            prev: None,
            input: Vec::with_capacity(input_dim),
            tracks: vec![None; spec.n_agents()],
            self_track: None,
            hindsight: Hindsight { on: hindsight, ..Default::default() },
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
            a.state = crate::maal::agent::load_agent_checkpoint(dir, episodes, id, a.state.shape(), |s: &NavState| {
                (s.id, s.next_episode, s.shape())
            })?;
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

    /// How many recognition updates used the terms [`Agent::settle`] computed ahead.
    pub fn prefetch_hits(&self) -> u64 {
        self.prefetch_hits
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
    fn own_goal(&self) -> Option<usize> {
        if let Some(g) = self.obs.own_goal() {
            return Some(g);
        }
        let (t, _) = *self.targets.first()?;
        match self.core.beliefs[t]?.predict(self.config.undecided_threshold) {
            Prediction::Goal(g) => Some(g),
            Prediction::Undecided => None,
        }
    }

    /// `b_hat^i_t` (Eq. p): decentralized, the agent's own run of its observers' recognizer.
    fn current_estimate(&self) -> Result<Option<Belief>, AgentError> {
        self.core.estimate(|| self.self_model)
    }

    /// The neural policy's input `[o^i, goal part]` into `self.input` (see the module docs).
    fn fill_input(&mut self, goal: Option<usize>) {
        let ng = self.n_landmarks;
        self.input.clear();
        self.input.extend_from_slice(self.obs.values());
        let id = self.state.id;
        if self.spec.has_private_goal(id) || self.config.recognition_in_policy {
            let start = self.input.len();
            self.input.resize(start + ng, 0.0);
            let belief = self.targets.first().and_then(|&(t, _)| self.core.beliefs[t]);
            match (self.obs.own_goal(), self.config.policy_input, belief) {
                (None, PolicyInput::Belief, Some(b)) => {
                    for g in 0..ng {
                        self.input[start + g] = b.prob(g) as F;
                    }
                }
                _ => {
                    if let Some(g) = goal {
                        self.input[start + g] = 1.0;
                    }
                }
            }
            if self.config.policy_input == PolicyInput::Aim {
                let l = self.aim(goal).unwrap_or([0.0; 2]);
                self.input.extend([l[0] as F, l[1] as F]);
            }
        }
    }

    /// A neural agent's step: record the transition ending at `t`, then act (unless done).
    fn learn_and_act(
        &mut self,
        goal: Option<usize>,
        r_tilde: f64,
        estimates: (Option<Belief>, Option<Belief>),
    ) -> Result<Option<ActionData>, AgentError> {
        let id = self.state.id;
        let h = self.obs.header;
        let (done, terminated, eval) = (self.obs.done(), self.obs.terminated(), self.obs.is_eval());
        self.fill_input(goal);
        let learner = self.state.learner.as_mut().expect("a neural agent");
        let rng = &mut self.state.rng;
        let failed = |message: String| AgentError::Learner { agent: id, episode: h.episode, message };
        // the previous input's buffer is reused for this step's, so a step allocates nothing
        let mut spare = Vec::new();
        if let Some((x0, a0)) = self.prev.take().filter(|_| !eval) {
            if self.hindsight.on {
                let hs = &mut self.hindsight;
                if hs.steps.is_empty() {
                    hs.inputs.clear();
                    hs.inputs.extend_from_slice(&x0);
                }
                hs.inputs.extend_from_slice(&self.input);
                hs.steps.push(HindStep {
                    taken: a0.clone(),
                    reward: self.obs.reward,
                    terminated,
                    prev_estimate: estimates.0,
                    estimate: estimates.1,
                });
            }
            learner.record(&x0, &a0, r_tilde, &self.input, terminated, rng).map_err(failed)?;
            spare = x0;
        }
        if done {
            if !eval {
                self.relabel_episode()?;
            }
            return Ok(None);
        }
        let taken = learner.act(&self.input, eval, h.episode, self.config.episodes, rng).map_err(failed)?;
        let action = match &taken {
            Taken::Discrete(a) => ActionData::discrete(*a),
            Taken::Continuous(f) => ActionData::continuous(&continuous_action_of([f[0] as f64, f[1] as f64])),
        };
        if !eval {
            spare.clear();
            spare.extend_from_slice(&self.input);
            self.prev = Some((spare, taken));
        }
        Ok(Some(action))
    }

    /// The episode is over: store its transitions once more, relabelled with the revealed
    /// goal of the agent this one recognises as its recognised goal (see [`Hindsight`]).
    fn relabel_episode(&mut self) -> Result<(), AgentError> {
        let id = self.state.id;
        let episode = self.obs.header.episode;
        let mut hs = std::mem::take(&mut self.hindsight);
        let revealed = self.targets.first().map(|&(t, _)| self.obs.revealed_goals[t]).filter(|&g| g != NO_GOAL);
        if let (true, Some(g), false) = (hs.on, revealed, hs.steps.is_empty()) {
            let g = g as usize;
            let n = self.input.len();
            let start = self.obs.values().len();
            let (ng, aim) = (self.n_landmarks, self.config.policy_input == PolicyInput::Aim);
            // the goal part of every input: onehot(g) and, with the aim, landmark g's position
            // relative to the agent (observation values 4 + 2g, 5 + 2g)
            for x in hs.inputs.chunks_exact_mut(n) {
                x[start..start + ng].fill(0.0);
                x[start + g] = 1.0;
                if aim {
                    (x[start + ng], x[start + ng + 1]) = (x[4 + 2 * g], x[5 + 2 * g]);
                }
            }
            let learner = self.state.learner.as_mut().expect("a neural agent");
            let failed = |message: String| AgentError::Learner { agent: id, episode, message };
            for (t, step) in hs.steps.iter().enumerate() {
                let (x0, x1) = (&hs.inputs[t * n..(t + 1) * n], &hs.inputs[(t + 1) * n..(t + 2) * n]);
                let klg = step.estimate.map_or(0.0, |b| legibility_gain(step.prev_estimate.as_ref(), &b, g));
                let r = shaped_reward(step.reward, self.config.beta, klg);
                learner.remember(x0, &step.taken, r, x1, step.terminated).map_err(failed)?;
            }
        }
        hs.steps.clear();
        hs.inputs.clear();
        self.hindsight = hs;
        Ok(())
    }

    /// Obstacle `k` relative to this agent in observation `o`.
    fn obstacle(&self, o: &Observation, k: usize) -> [f64; 2] {
        let base = 4 + 2 * (self.n_landmarks + k);
        [Self::value(o, base), Self::value(o, base + 1)]
    }

    /// Where an agent heads: its goal's landmark, or while undecided its best guess of the
    /// target, the landmarks weighted by its belief about the agent it recognises (`None`
    /// for an agent that recognises no one).
    fn aim(&self, goal: Option<usize>) -> Option<[f64; 2]> {
        if let Some(g) = goal {
            return Some(Self::landmark(&self.obs, g));
        }
        let (t, _) = *self.targets.first()?;
        let b = self.core.beliefs[t]?;
        let mut p = [0.0; 2];
        for g in 0..self.n_landmarks {
            let l = Self::landmark(&self.obs, g);
            p = [p[0] + b.prob(g) * l[0], p[1] + b.prob(g) * l[1]];
        }
        Some(p)
    }

    /// The lookahead policy: the discrete move with the best one-step objective, the path
    /// length to the aim around the obstacles (see [`path_length`]) plus beta times the KLG
    /// of the move.
    fn choose(&mut self, goal: Option<usize>, estimate: Option<&Belief>) -> usize {
        let Some(l) = self.aim(goal) else { return 0 };
        let o = &self.obs;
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

impl Agent for NavAgent {
    fn id(&self) -> usize {
        self.state.id
    }

    fn observe(&mut self, obs: &Observation) -> Result<(), AgentError> {
        let id = self.state.id;
        let h = obs.header;
        self.core.check(&self.spec, obs, self.state.next_episode)?;
        let ng = self.n_landmarks;
        if h.step == 0 {
            self.core.begin_episode(h.episode, self.targets.iter().map(|&(t, _)| t), ng);
            for &(t, _) in &self.targets {
                self.tracks[t] = self.state.lstm[t].as_ref().map(LstmRecognizer::begin);
            }
            self.self_track = self.state.self_lstm.as_ref().map(LstmRecognizer::begin);
            self.self_model = Belief::uniform(ng);
        } else {
            let prev = self.obs;
            for &(t, slot) in &self.targets {
                let Some(u) = control_of(&obs.last_actions[t]) else {
                    return Err(AgentError::Unsupported {
                        agent: id,
                        message: format!("no action of agent {t} at step {}", h.step),
                    });
                };
                let from = self.observed_pos(&prev, slot);
                if self.tracks[t].is_some() {
                    let x = self.lstm_input(&prev, from, self.observed_vel(&prev, slot), u);
                    let (rec, track) = (
                        self.state.lstm[t].as_ref().expect("a track has its recognizer"),
                        self.tracks[t].as_mut().expect("checked"),
                    );
                    let b = rec.step(track, &x).map_err(|e| lstm_failed(id, h.episode, e))?;
                    self.core.beliefs[t] = Some(b);
                    continue;
                }
                let mut b = self.core.beliefs[t].expect("set at step 0");
                // the terms `settle` computed at this position while the step was out
                if self.update_at(&mut b, u, &prev, from, self.target_tables[t]) {
                    self.prefetch_hits += 1;
                }
                self.core.beliefs[t] = Some(b);
            }
            if self.core.estimates() && self.config.pi == PiMode::ObserverModel {
                if let Some(u) = control_of(&obs.last_actions[id]) {
                    let vel = [Self::value(&prev, 0), Self::value(&prev, 1)];
                    let x = self.lstm_input(&prev, [0.0, 0.0], vel, u);
                    if let (Some(rec), Some(track)) = (self.state.self_lstm.as_ref(), self.self_track.as_mut()) {
                        self.self_model = rec.step(track, &x).map_err(|e| lstm_failed(id, h.episode, e))?;
                    } else {
                        let mut b = self.self_model;
                        // the terms the choice at the previous step computed at this position
                        self.update_at(&mut b, u, &prev, [0.0, 0.0], self.own_table);
                        self.self_model = b;
                    }
                }
            }
        }
        if obs.done() && obs.is_eval() {
            // a greedy episode teaches no recognizer
            self.tracks.iter_mut().for_each(|t| *t = None);
            self.self_track = None;
        } else if obs.done() {
            // the target is revealed: every LSTM recognizer keeps the episode and trains
            let rng = &mut self.state.rng;
            for (t, rec) in self.state.lstm.iter_mut().enumerate() {
                if let (Some(rec), Some(track)) = (rec.as_mut(), self.tracks[t].take()) {
                    if obs.revealed_goals[t] != NO_GOAL {
                        rec.reveal(track, obs.revealed_goals[t] as usize, rng)
                            .map_err(|e| lstm_failed(id, h.episode, e))?;
                    }
                }
            }
            if let (Some(rec), Some(track)) = (self.state.self_lstm.as_mut(), self.self_track.take()) {
                if obs.revealed_goals[id] != NO_GOAL {
                    rec.reveal(track, obs.revealed_goals[id] as usize, rng)
                        .map_err(|e| lstm_failed(id, h.episode, e))?;
                }
            }
        }
        self.obs = *obs;
        self.core.observed(obs);
        Ok(())
    }

    fn wants_observer_beliefs(&self) -> bool {
        self.core.wants_observer_beliefs()
    }

    fn observers(&self) -> &[usize] {
        self.core.observers()
    }

    fn belief_about(&self, j: usize) -> Option<&Belief> {
        self.core.belief_about(j)
    }

    fn receive_observer_beliefs(&mut self, beliefs: &[Belief]) -> Result<(), AgentError> {
        self.core.receive_observer_beliefs(beliefs)
    }

    fn act(&mut self) -> Result<Option<ActionData>, AgentError> {
        let id = self.state.id;
        if !self.core.ready_to_act() {
            return Err(AgentError::NoObservation { agent: id });
        }
        let estimate = self.current_estimate()?;
        let goal = self.own_goal();
        let (klg, r_tilde) = self.core.gain(goal, estimate.as_ref(), self.obs.reward);
        let h = self.obs.header;
        let done = self.obs.done();
        if h.step == 0 {
            self.prev = None;
            self.hindsight.steps.clear();
        }
        let neural = if self.state.learner.is_some() {
            Some(self.learn_and_act(goal, r_tilde, (self.core.prev_estimate(), estimate))?)
        } else {
            None
        };
        let action = (!done && neural.is_none()).then(|| self.choose(goal, estimate.as_ref()));
        self.core.record(h, r_tilde, klg, estimate, self.spec.n_agents());
        if done {
            if !self.obs.is_eval() {
                self.state.next_episode = h.episode + 1;
            }
            return Ok(None);
        }
        if let Some(a) = neural {
            return Ok(a);
        }
        let a = action.expect("not done");
        Ok(Some(if self.recognizer.continuous {
            ActionData::continuous(&continuous_action_of(discrete_control(a).expect("0..5")))
        } else {
            ActionData::discrete(a)
        }))
    }

    fn report(&self) -> &StepReport {
        self.core.report()
    }

    fn position(&self) -> Option<(u64, u32)> {
        self.core.position()
    }

    fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// Once the step message is out: the Boltzmann terms at each target's position in this
    /// observation, which the next one's recognition needs (a discrete-action target's control
    /// then picks a column). Skipping it changes nothing: `observe` computes what is missing.
    fn settle(&mut self) {
        if !self.core.has_acted() || self.obs.done() {
            return;
        }
        let key = (self.obs.header.episode, self.obs.header.step);
        let mut directions = [[0.0; 2]; MAX_GOALS];
        for i in 0..self.targets.len() {
            let (t, slot) = self.targets[i];
            let discrete = matches!(self.spec.agents[t].action, Space::Discrete { .. });
            if !discrete || self.tracks[t].is_some() || self.target_tables[t].is_some_and(|(k, _)| k == key) {
                continue;
            }
            let from = self.observed_pos(&self.obs, slot);
            self.directions_from(&self.obs, from, &mut directions);
            self.target_tables[t] = Some((key, self.recognizer.table(&directions[..self.n_landmarks])));
        }
    }

    fn has_private_goal(&self) -> bool {
        self.spec.has_private_goal(self.state.id)
    }

    fn save_checkpoint(&self, path: &Path) -> Result<(), RunDirError> {
        save_checkpoint(path, &self.state)
    }

    fn learner_progress(&self) -> Option<(u64, Option<f64>)> {
        self.state.learner.as_ref().map(NeuralLearner::progress)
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
