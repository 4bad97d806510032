//! One MAAL agent for any domain ([`DomainAgent`]), generic over a small [`Domain`] trait: the
//! agent sequences the lockstep step (docs/design.md §3) and drives the learner, the
//! domain says what its observations mean.
//!
//! At each step `t` the agent, in this order:
//! 1. `observe`: checks the observation ([`MaalCore::check`]); at step 0 the domain starts an
//!    episode ([`Domain::begin_episode`]: `b^j_0`, its estimator), later it updates `I^i` and
//!    its decentralized `P^i` from the actions at `t - 1` ([`Domain::recognise`]); at an
//!    episode's end its learned recognizers see the revealed goals ([`Domain::end_episode`]);
//! 2. (centralized `P^i`) receives the observers' beliefs ([`MaalCore`]);
//! 3. `act`: forms `b_hat^i_t` (Eq. p), takes the goal it is legible about
//!    ([`Domain::goal`]) and the shaped reward `r_tilde = r + beta * KLG` (Eq. delta_Dkl,
//!    Eq. reward_shaping); then, with a learner, records the transition `(x_{t-1}, a_{t-1},
//!    r_tilde_t, x_t)` ending at `t` (terminal only if the episode terminated: truncation
//!    bootstraps) with `x_t` the domain's policy input ([`Domain::input`]), and picks the action
//!    (exploring, or greedy in an evaluation episode); without one, the domain's own policy
//!    picks it ([`Domain::scripted`]);
//! 4. `report`: what it believed and estimated.
//!
//! **Hindsight** (a follower whose input holds its recognised goal, `[dqn]`/`[ddpg]`/`[td3]`
//! `hindsight`): at the end of a training episode every transition is stored once more with the
//! revealed goal in the input ([`Domain::relabel`]) and the legibility term recomputed for it.
//!
//! **Evaluation episodes** (`FLAG_EVAL`): recognition, `P^i` and the gain run as in training,
//! but nothing is learned and no random number is drawn, and the episode does not count
//! towards the next training episode.
//!
//! A new domain is one implementation of [`Domain`] and its arm in `crate::runtime::build`;
//! neither this file nor a learner changes.

use std::fmt::Debug;
use std::path::Path;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use maal_shared::belief::Belief;
use maal_shared::config::TrainConfig;
use maal_shared::legibility::{legibility_gain, shaped_reward};
use maal_shared::rundir::{save_checkpoint, RunDir, RunDirError};
use maal_shared::seeding::{eval_rng, Rng};
use maal_shared::spec::EnvSpec;
use maal_shared::wire::{ActionData, Observation, StepReport};

use crate::learners::neural::NeuralLearner;
use crate::learners::step::{Replay, ReplayStep, StepAt, StepLearner};
use crate::maal::agent::{load_agent_checkpoint, Agent};
use crate::maal::error::{AgentError, BuildError};
use crate::maal::MaalCore;

/// What one domain tells the generic agent whose learner is `L`. `core` is the agent's
/// [`MaalCore`]: its beliefs `b^j_t` are the domain's to update.
pub trait Domain<L: StepLearner>: Send {
    /// What of the domain survives episodes and goes into checkpoints (its learned
    /// recognizers; `()` when it has none).
    type State: Clone + Debug + PartialEq + Serialize + DeserializeOwned + Send;

    /// The networks of `state` by name, to refuse a checkpoint of another configuration (none by
    /// default).
    fn shape(_state: &Self::State) -> Vec<String> {
        Vec::new()
    }

    /// Step 0 of a new episode, observation `obs`: `b^j_0` ([`MaalCore::begin_episode`]) and the
    /// domain's per-episode state.
    fn begin_episode(&mut self, _state: &mut Self::State, core: &mut MaalCore, obs: &Observation) {
        core.begin_episode(obs.header.episode, [], 0);
    }

    /// Step `t > 0`: update `I^i` (`core.beliefs`) and the decentralized `P^i` estimate from the
    /// actions at `t - 1`, seen from `prev`, the observation at `t - 1`. `learner` is there to
    /// be read (an estimator that models the observers with the agent's own values); it may
    /// update its caches, never what it learned.
    fn recognise(
        &mut self,
        _state: &mut Self::State,
        _core: &mut MaalCore,
        _learner: Option<&mut L>,
        _prev: &Observation,
        _obs: &Observation,
    ) -> Result<(), AgentError> {
        Ok(())
    }

    /// `obs` ends the episode (`frozen`: an evaluation episode, or an agent frozen for good,
    /// which teaches nothing): learned recognizers learn from the revealed goals.
    fn end_episode(
        &mut self,
        _state: &mut Self::State,
        _obs: &Observation,
        _frozen: bool,
        _rng: &mut Rng,
    ) -> Result<(), AgentError> {
        Ok(())
    }

    /// The decentralized `b_hat^i_t` (asked only of an agent with observers, outside
    /// centralized mode; `core` aggregates per-observer estimates).
    fn estimate(&self, _core: &MaalCore) -> Belief {
        unreachable!("a domain with observers gives its decentralized estimate")
    }

    /// The goal the agent pursues and is legible about at `obs` (`None`: none, or undecided).
    fn goal(&self, core: &MaalCore, obs: &Observation) -> Option<usize>;

    /// The learner's input at `obs` into `x`, for `goal`.
    fn input(&self, core: &MaalCore, obs: &Observation, goal: Option<usize>, x: &mut L::Input);

    /// The wire action of what the learner took.
    fn action(&self, taken: &L::Taken) -> ActionData;

    /// Whether training episodes are relabelled in hindsight (see the module docs).
    fn hindsight(&self) -> bool {
        false
    }

    /// The goal revealed at the episode's end `obs` to relabel with (hindsight).
    fn revealed_goal(&self, _obs: &Observation) -> Option<usize> {
        None
    }

    /// Rewrite the goal part of an input `x` of the episode for goal `g` (hindsight).
    fn relabel(&self, _x: &mut L::Input, _g: usize) {}

    /// The domain's own policy, for an agent without a learner.
    fn scripted(
        &mut self,
        _core: &MaalCore,
        _obs: &Observation,
        _goal: Option<usize>,
        _estimate: Option<&Belief>,
    ) -> ActionData {
        unreachable!("a domain whose agents may have no learner gives its own policy")
    }

    /// Work for after the step message is out (see [`Agent::settle`]).
    fn settle(&mut self, _core: &MaalCore, _obs: &Observation) {}
}

/// What survives episodes (and goes into checkpoints): the generator, the learner (a table, or
/// networks, optimiser moments and replay buffer) and the domain's state, so that a resume
/// continues bit for bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DomainState<S, L = NeuralLearner> {
    pub id: usize,
    pub next_episode: u64,
    pub rng: Rng,
    pub learner: Option<L>,
    pub domain: S,
}

impl<S, L: StepLearner> DomainState<S, L> {
    /// The learner's and the domain's shapes, to refuse a checkpoint of another.
    pub fn shape<D: Domain<L, State = S>>(&self) -> String {
        let mut parts = vec![self.learner.as_ref().map_or("no learner".to_string(), L::shape)];
        parts.extend(D::shape(&self.domain));
        parts.join("; ")
    }
}

/// What a training episode keeps for hindsight relabelling: the policy inputs of steps
/// `0..=T` (the first `n` slots of `inputs`; the slots are reused, so a step allocates
/// nothing), the `T` transitions between them, the two estimates each one's legibility term
/// compares and its environment reward, and the action picked at `x_T`, if any.
#[derive(Debug, Clone)]
struct Hindsight<L: StepLearner> {
    on: bool,
    inputs: Vec<L::Input>,
    n: usize,
    steps: Vec<ReplayStep<L::Taken>>,
    gains: Vec<(f64, Option<Belief>, Option<Belief>)>,
    last: Option<L::Taken>,
}

impl<L: StepLearner> Hindsight<L> {
    fn clear(&mut self) {
        (self.n, self.last) = (0, None);
        self.steps.clear();
        self.gains.clear();
    }

    fn push_input(&mut self, x: &L::Input) {
        match self.inputs.get_mut(self.n) {
            Some(slot) => slot.clone_from(x),
            None => self.inputs.push(x.clone()),
        }
        self.n += 1;
    }
}

/// The MAAL agent of domain `D` with learner `L` (see the module docs).
pub struct DomainAgent<D: Domain<L>, L: StepLearner = NeuralLearner> {
    state: DomainState<D::State, L>,
    domain: D,
    spec: EnvSpec,
    config: TrainConfig,
    core: MaalCore,
    obs: Observation,
    /// The policy input and action of `t - 1`.
    prev: Option<(L::Input, L::Taken)>,
    /// Scratch for the policy input of `t`.
    input: L::Input,
    hindsight: Hindsight<L>,
    /// Greedy and learning nothing for good (`maal show`).
    frozen: bool,
    /// The generator of the current evaluation block, with the training episodes done when it
    /// began; while an evaluation episode runs it sits in `state.rng` and the training
    /// generator here.
    eval_rng: Option<(u64, Rng)>,
}

impl<D: Domain<L>, L: StepLearner> DomainAgent<D, L> {
    /// Agent `state.id` of `domain`, with its MAAL state `core` (observers and weights).
    pub fn from_parts(
        domain: D,
        state: DomainState<D::State, L>,
        core: MaalCore,
        spec: &EnvSpec,
        config: &TrainConfig,
    ) -> Self {
        let id = state.id;
        DomainAgent {
            hindsight: Hindsight {
                on: domain.hindsight(),
                inputs: Vec::new(),
                n: 0,
                steps: Vec::new(),
                gains: Vec::new(),
                last: None,
            },
            state,
            domain,
            spec: spec.clone(),
            config: config.clone(),
            core,
            obs: Observation::empty(id, spec.n_agents()),
            prev: None,
            input: L::Input::default(),
            frozen: false,
            eval_rng: None,
        }
    }

    /// The same agent with its state from the checkpoint taken after `from.1` episodes (when
    /// given), refused unless it has the fresh agent's shape.
    pub fn resumed(mut self, from: Option<(&RunDir, u64)>) -> Result<Self, BuildError> {
        if let Some((dir, episodes)) = from {
            let id = self.state.id;
            self.state =
                load_agent_checkpoint(dir, episodes, id, self.state.shape::<D>(), |s: &DomainState<D::State, L>| {
                    (s.id, s.next_episode, s.shape::<D>())
                })?;
            if let Some(l) = self.state.learner.as_mut() {
                l.after_load();
            }
        }
        Ok(self)
    }

    pub fn domain(&self) -> &D {
        &self.domain
    }

    pub fn state(&self) -> &DomainState<D::State, L> {
        &self.state
    }

    /// A learner's step: learn from the transition ending at `t`, then act (unless done).
    fn learn_and_act(
        &mut self,
        goal: Option<usize>,
        r_tilde: f64,
        estimates: (Option<Belief>, Option<Belief>),
    ) -> Result<Option<ActionData>, AgentError> {
        let id = self.state.id;
        let h = self.obs.header;
        let frozen = self.frozen || self.obs.is_eval();
        let at = StepAt {
            episode: h.episode,
            episodes: self.config.episodes,
            terminated: self.obs.terminated(),
            truncated: self.obs.truncated(),
            frozen,
        };
        self.domain.input(&self.core, &self.obs, goal, &mut self.input);
        let learner = self.state.learner.as_mut().expect("an agent with a learner");
        let failed = |message: String| AgentError::Learner { agent: id, episode: h.episode, message };
        let prev = self.prev.take().filter(|_| !frozen);
        let taken = learner.step(prev.as_ref().map(|(x, a)| (x, a)), r_tilde, &self.input, at, &mut self.state.rng);
        if let (Some((x0, a0)), true) = (prev.as_ref(), self.hindsight.on) {
            let hs = &mut self.hindsight;
            if hs.n == 0 {
                hs.push_input(x0);
            }
            hs.push_input(&self.input);
            hs.steps.push(ReplayStep { taken: a0.clone(), r: r_tilde, terminated: at.terminated });
            hs.gains.push((self.obs.reward, estimates.0, estimates.1));
        }
        let taken = taken.map_err(failed)?;
        if at.done() {
            if !frozen {
                self.hindsight.last = taken;
                self.end_episode().map_err(failed)?;
            }
            return Ok(None);
        }
        let taken = taken.ok_or_else(|| failed("no action picked while the episode goes on".into()))?;
        let action = self.domain.action(&taken);
        if !frozen {
            // the previous input's slot is reused for this step's, so a step allocates nothing
            let mut x = prev.map_or_else(L::Input::default, |(x, _)| x);
            x.clone_from(&self.input);
            self.prev = Some((x, taken));
        }
        Ok(Some(action))
    }

    /// A training episode is over: the learner takes it, with its transitions relabelled with
    /// the revealed goal when the domain relabels (see the module docs).
    fn end_episode(&mut self) -> Result<(), String> {
        let mut hs = std::mem::replace(
            &mut self.hindsight,
            Hindsight { on: false, inputs: Vec::new(), n: 0, steps: Vec::new(), gains: Vec::new(), last: None },
        );
        let learner = self.state.learner.as_mut().expect("an agent with a learner");
        let revealed = self.domain.revealed_goal(&self.obs).filter(|_| hs.on && !hs.steps.is_empty());
        let result = match revealed {
            Some(g) => {
                for x in &mut hs.inputs[..hs.n] {
                    self.domain.relabel(x, g);
                }
                for (step, &(reward, prev, estimate)) in hs.steps.iter_mut().zip(&hs.gains) {
                    let klg = estimate.map_or(0.0, |b| legibility_gain(prev.as_ref(), &b, g));
                    step.r = shaped_reward(reward, self.config.beta, klg);
                }
                learner.end_episode(Some(Replay {
                    inputs: &hs.inputs[..hs.n],
                    steps: &hs.steps,
                    last: hs.last.as_ref(),
                }))
            }
            None => learner.end_episode(None),
        };
        hs.clear();
        self.hindsight = hs;
        result
    }

    /// At step 0 of an evaluation episode the block's own generator stands in for the
    /// training one until the episode ends, so that evaluation draws nothing from training's.
    fn swap_in_eval_rng(&mut self, obs: &Observation) {
        let after = obs.header.episode;
        let mut rng = match self.eval_rng.take() {
            Some((a, rng)) if a == after => rng,
            _ => eval_rng(self.config.seed, after, Some(self.state.id)),
        };
        std::mem::swap(&mut rng, &mut self.state.rng);
        self.eval_rng = Some((after, rng));
    }

    fn settle_learner(&mut self) {
        if let Some(l) = self.state.learner.as_mut() {
            l.settle();
        }
    }
}

impl<D: Domain<L>, L: StepLearner> Agent for DomainAgent<D, L> {
    fn id(&self) -> usize {
        self.state.id
    }

    fn observe(&mut self, obs: &Observation) -> Result<(), AgentError> {
        self.settle_learner();
        self.core.check(&self.spec, obs, self.state.next_episode)?;
        if obs.header.step == 0 {
            if obs.is_eval() {
                self.swap_in_eval_rng(obs);
            }
            self.domain.begin_episode(&mut self.state.domain, &mut self.core, obs);
            if let Some(l) = self.state.learner.as_mut() {
                l.begin_episode(obs.header.episode, &self.config);
            }
            self.hindsight.clear();
        } else {
            let learner = self.state.learner.as_mut();
            self.domain.recognise(&mut self.state.domain, &mut self.core, learner, &self.obs, obs)?;
        }
        if obs.done() {
            let frozen = self.frozen || obs.is_eval();
            self.domain.end_episode(&mut self.state.domain, obs, frozen, &mut self.state.rng)?;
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
        self.settle_learner();
        if !self.core.ready_to_act() {
            return Err(AgentError::NoObservation { agent: self.state.id });
        }
        let estimate = self.core.estimate(|| self.domain.estimate(&self.core))?;
        let goal = self.domain.goal(&self.core, &self.obs);
        let (klg, r_tilde) = self.core.gain(goal, estimate.as_ref(), self.obs.reward);
        let h = self.obs.header;
        let done = self.obs.done();
        if h.step == 0 {
            self.prev = None;
        }
        let action = if self.state.learner.is_some() {
            self.learn_and_act(goal, r_tilde, (self.core.prev_estimate(), estimate))?
        } else {
            (!done).then(|| self.domain.scripted(&self.core, &self.obs, goal, estimate.as_ref()))
        };
        self.core.record(h, r_tilde, klg, estimate, self.spec.n_agents());
        if done {
            if self.obs.is_eval() {
                // the training generator comes back; the episode does not count
                let (_, rng) = self.eval_rng.as_mut().expect("set at the episode's start");
                std::mem::swap(rng, &mut self.state.rng);
            } else {
                self.state.next_episode = h.episode + 1;
            }
            return Ok(None);
        }
        Ok(action)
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

    fn settle(&mut self) {
        self.settle_learner();
        if self.core.has_acted() && !self.obs.done() {
            self.domain.settle(&self.core, &self.obs);
        }
    }

    fn set_evaluation(&mut self, on: bool) {
        self.frozen = on;
    }

    fn has_private_goal(&self) -> bool {
        self.spec.has_private_goal(self.state.id)
    }

    fn save_checkpoint(&self, path: &Path) -> Result<(), RunDirError> {
        save_checkpoint(path, &self.state)
    }

    fn learner_progress(&self) -> Option<(u64, Option<f64>)> {
        self.state.learner.as_ref().and_then(L::progress)
    }

    fn tabular_state(&self) -> Option<usize> {
        self.core.position()?;
        self.state.learner.as_ref()?;
        let mut x = L::Input::default();
        self.domain.input(&self.core, &self.obs, self.domain.goal(&self.core, &self.obs), &mut x);
        L::tabular_state(&x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learners::neural::Taken;
    use crate::nn::F;
    use maal_shared::config::PiMode;
    use maal_shared::observers::ObserverWeights;
    use maal_shared::seeding::agent_rng;
    use maal_shared::spec::{AgentSpec, Role, Space};
    use maal_shared::wire::{MessageHeader, FLAG_EVAL, FLAG_TERMINATED};

    /// A toy domain, to hold the generic agent to its sequence: two agents, two goals, two
    /// actions; action `a` says "goal `a`" with probability 0.9. It logs what it is asked.
    struct Toy {
        log: Vec<String>,
        own: Belief,
    }

    fn says(a: usize, g: usize) -> f64 {
        if a == g {
            0.9
        } else {
            0.1
        }
    }

    impl Domain<NeuralLearner> for Toy {
        type State = u32;

        fn begin_episode(&mut self, _state: &mut u32, core: &mut MaalCore, obs: &Observation) {
            self.log.push(format!("begin {}", obs.header.episode));
            core.begin_episode(obs.header.episode, [1], 2);
            self.own = Belief::uniform(2);
        }

        fn recognise(
            &mut self,
            _: &mut u32,
            core: &mut MaalCore,
            _learner: Option<&mut NeuralLearner>,
            _prev: &Observation,
            obs: &Observation,
        ) -> Result<(), AgentError> {
            self.log.push(format!("recognise {}", obs.header.step));
            let (mine, theirs) = (obs.last_actions[0].discrete as usize, obs.last_actions[1].discrete as usize);
            self.own.update(|g| says(mine, g));
            if let Some(b) = core.beliefs[1].as_mut() {
                b.update(|g| says(theirs, g));
            }
            Ok(())
        }

        fn end_episode(
            &mut self,
            state: &mut u32,
            _obs: &Observation,
            eval: bool,
            _rng: &mut Rng,
        ) -> Result<(), AgentError> {
            self.log.push(format!("end eval={eval}"));
            *state += u32::from(!eval);
            Ok(())
        }

        fn estimate(&self, _core: &MaalCore) -> Belief {
            self.own
        }

        fn goal(&self, _core: &MaalCore, obs: &Observation) -> Option<usize> {
            obs.own_goal()
        }

        fn input(&self, _core: &MaalCore, _obs: &Observation, _goal: Option<usize>, x: &mut Vec<F>) {
            x.clear();
        }

        fn action(&self, _taken: &Taken) -> ActionData {
            unreachable!("the toy agent has no learner")
        }

        /// Say the goal.
        fn scripted(&mut self, _: &MaalCore, obs: &Observation, goal: Option<usize>, _: Option<&Belief>) -> ActionData {
            self.log.push(format!("scripted {}", obs.header.step));
            ActionData::discrete(goal.unwrap_or(0))
        }
    }

    fn spec() -> EnvSpec {
        let agent = |name: &str, role| AgentSpec {
            name: name.into(),
            role,
            observation: Space::Box { low: 0.0, high: 1.0, shape: 1 },
            action: Space::Discrete { n: 2 },
        };
        EnvSpec {
            domain: "toy".into(),
            agents: vec![agent("leader", Role::Leader), agent("observer", Role::Follower)],
            goal_names: vec!["A".into(), "B".into()],
            recognition: vec![(1, 0), (0, 1)],
            observes: vec![vec![1], vec![0]],
            n_cells: 0,
            goal_values: None,
            max_steps: 10,
        }
    }

    fn obs(episode: u64, step: u32, flags: u32, reward: f64, actions: [usize; 2]) -> Observation {
        let mut o = Observation::empty(0, 2);
        o.header = MessageHeader { episode, step, agent: 0 };
        o.goal = 1;
        o.n_features = 1;
        o.flags = flags;
        o.reward = reward;
        if step > 0 {
            o.last_actions = [ActionData::NONE; maal_shared::wire::MAX_AGENTS];
            o.last_actions[0] = ActionData::discrete(actions[0]);
            o.last_actions[1] = ActionData::discrete(actions[1]);
        }
        o
    }

    /// The generic agent's sequence on a domain it knows nothing of: begin at step 0, recognise
    /// at every later step, the episode's end, the domain's own policy while the episode goes on;
    /// the observer-model estimate, KLG and `r_tilde = r + beta * KLG` by hand; an evaluation
    /// episode does not count towards the next training episode, and the domain's state is
    /// checkpointed with the agent's.
    #[test]
    fn the_generic_agent_drives_any_domain_in_the_lockstep_order() {
        let (spec, beta) = (spec(), 0.5);
        let config = TrainConfig { pi: PiMode::ObserverModel, beta, ..Default::default() };
        let core = MaalCore::new(0, vec![1], Some(ObserverWeights::uniform(1)), PiMode::ObserverModel, beta);
        let state = DomainState { id: 0, next_episode: 0, rng: agent_rng(0, 0), learner: None, domain: 0u32 };
        let toy = Toy { log: Vec::new(), own: Belief::uniform(2) };
        let mut agent = DomainAgent::from_parts(toy, state, core, &spec, &config);
        assert!(!agent.wants_observer_beliefs() && agent.observers() == [1] && agent.has_private_goal());

        agent.observe(&obs(0, 0, 0, 0.0, [0, 0])).unwrap();
        assert_eq!(agent.act().unwrap(), Some(ActionData::discrete(1)), "the scripted policy says the goal");
        assert_eq!((agent.report().legibility_gain, agent.report().shaped_reward), (0.0, 0.0));
        // the leader said its goal B, the observer said A: b_hat(B) = 0.9, KLG = ln(0.9 / 0.5)
        agent.observe(&obs(0, 1, 0, -0.01, [1, 0])).unwrap();
        assert_eq!(agent.belief_about(1).unwrap().prob(0), 0.9, "I^i: the observer's said goal");
        agent.act().unwrap();
        let klg = (0.9f64 / 0.5).ln();
        assert!((agent.report().legibility_gain - klg).abs() < 1e-12);
        assert!((agent.report().shaped_reward - (-0.01 + beta * klg)).abs() < 1e-12);
        assert_eq!(agent.report().estimate.decode().unwrap().unwrap().prob(1), 0.9);
        agent.observe(&obs(0, 2, FLAG_TERMINATED, 1.0, [1, 1])).unwrap();
        assert_eq!(agent.act().unwrap(), None, "no action after the episode's end");
        assert!(agent.act().is_err(), "one act per observation");
        assert_eq!(agent.state().next_episode, 1);

        // an evaluation episode: the same sequence, and it does not count
        agent.observe(&obs(1, 0, FLAG_EVAL, 0.0, [0, 0])).unwrap();
        agent.act().unwrap();
        agent.observe(&obs(1, 1, FLAG_EVAL | FLAG_TERMINATED, 0.0, [1, 1])).unwrap();
        agent.act().unwrap();
        assert_eq!((agent.state().next_episode, agent.state().domain), (1, 1));
        let log = agent.domain().log.join(", ");
        assert_eq!(
            log,
            "begin 0, scripted 0, recognise 1, scripted 1, recognise 2, end eval=false, \
             begin 1, scripted 0, recognise 1, end eval=true"
        );
        // out of order: the next training episode is 1 again
        assert!(matches!(
            agent.observe(&obs(2, 0, 0, 0.0, [0, 0])),
            Err(AgentError::OutOfOrder { expected_episode: 1, .. })
        ));
    }
}
