//! The MAAL step that every domain's agent shares, written once:
//! where the agent stands in the lockstep, its beliefs `b^j_t` about the agents it recognises
//! (`I^i`; the domain's recognizer updates them, [`crate::recognition`]), `b_hat^i_t` (Eq. p:
//! the observers' actual beliefs aggregated with their weights in centralized mode, the
//! domain's own estimate otherwise), the legibility gain (Eq. delta_Dkl) and the shaped reward
//! (Eq. reward_shaping), and the step's report.
//!
//! `KLG_t = ln b_hat_t(g) - ln b_hat_{t-1}(g)` with `g` the goal the agent is legible about at
//! `t` (the leader's own; a follower's current prediction on Simple Navigation's chain), 0 at
//! the first step of an episode and whenever there is no goal or no estimate
//! (`maal_shared::legibility`, which says why the KL runs in this direction).
//!
//! A domain's agent owns a [`MaalCore`] and calls, at each step: [`MaalCore::check`] and
//! [`MaalCore::observed`] around its recognition update in `observe`;
//! [`MaalCore::receive_observer_beliefs`] when the runtime hands over the observers' beliefs;
//! and in `act`, [`MaalCore::estimate`], [`MaalCore::gain`], then [`MaalCore::record`] once the
//! action is chosen.

use maal_shared::belief::Belief;
use maal_shared::config::PiMode;
use maal_shared::legibility::{legibility_gain, shaped_reward};
use maal_shared::observers::ObserverWeights;
use maal_shared::spec::EnvSpec;
use maal_shared::wire::{MessageHeader, Observation, StepReport, MAX_AGENTS};

use crate::maal::agent::{check_observation, Progress};
use crate::maal::error::AgentError;

/// One agent's MAAL state for the current episode and step.
#[derive(Debug, Clone)]
pub struct MaalCore {
    id: usize,
    pi: PiMode,
    beta: f64,
    /// The agents whose beliefs about this one make up `P^i`.
    observers: Vec<usize>,
    /// Their weights in Eq. p (`None`: no one's beliefs about this agent are estimated).
    weights: Option<ObserverWeights>,
    /// `beliefs[j]`: `b^j_t`, this agent's belief about agent `j`'s goal (agents it recognises).
    pub beliefs: [Option<Belief>; MAX_AGENTS],
    /// Centralized `b_hat^i_t` as received for the current step.
    received: Option<Belief>,
    /// `b_hat^i_{t-1}`, the first term of the gain.
    prev_estimate: Option<Belief>,
    progress: Progress,
    report: StepReport,
}

impl MaalCore {
    /// Agent `id` with `observers` (weighted by `weights` in Eq. p; `None` for an agent whose
    /// `P^i` is not formed), `P^i` by `pi`, shaping weight `beta`.
    pub fn new(id: usize, observers: Vec<usize>, weights: Option<ObserverWeights>, pi: PiMode, beta: f64) -> Self {
        MaalCore {
            id,
            pi,
            beta,
            observers,
            weights,
            beliefs: [None; MAX_AGENTS],
            received: None,
            prev_estimate: None,
            progress: Progress::default(),
            report: StepReport::empty(id),
        }
    }

    /// Whether this agent forms `b_hat^i` (it has weighted observers).
    pub fn estimates(&self) -> bool {
        self.weights.is_some()
    }

    /// Whether `act` needs the observers' actual beliefs first (centralized `P^i`).
    pub fn wants_observer_beliefs(&self) -> bool {
        self.weights.is_some() && self.pi == PiMode::Centralized
    }

    /// The agents whose beliefs about this agent make up `P^i`, in the order
    /// [`Self::receive_observer_beliefs`] expects them.
    pub fn observers(&self) -> &[usize] {
        &self.observers
    }

    /// This agent's current belief `b^j_t` about agent `j`'s goal (the answer to a query).
    pub fn belief_about(&self, j: usize) -> Option<&Belief> {
        self.beliefs.get(j).and_then(|b| b.as_ref())
    }

    /// The (episode, step) of the last observation taken, if any.
    pub fn position(&self) -> Option<(u64, u32)> {
        self.progress.observed.then_some((self.progress.episode, self.progress.step))
    }

    /// Whether the last observation was taken and not yet acted on.
    pub fn ready_to_act(&self) -> bool {
        self.progress.observed && !self.progress.acted
    }

    /// Whether the last observation was taken, and acted on.
    pub fn has_acted(&self) -> bool {
        self.progress.observed && self.progress.acted
    }

    /// The checks before taking `obs` (see [`check_observation`]); `next_episode` is the
    /// episode a new one must be.
    pub fn check(&self, spec: &EnvSpec, obs: &Observation, next_episode: u64) -> Result<(), AgentError> {
        check_observation(self.id, spec, obs, self.progress, next_episode)
    }

    /// A new episode: `b^j_0` uniform over `n_goals` for every agent of `recognised`, none for
    /// the others, and no previous estimate.
    pub fn begin_episode(&mut self, episode: u64, recognised: impl IntoIterator<Item = usize>, n_goals: usize) {
        self.progress.episode = episode;
        self.beliefs = [None; MAX_AGENTS];
        for j in recognised {
            self.beliefs[j] = Some(Belief::uniform(n_goals));
        }
        self.prev_estimate = None;
    }

    /// `obs` is taken (after the domain's recognition update).
    pub fn observed(&mut self, obs: &Observation) {
        self.progress = Progress {
            observed: true,
            episode: obs.header.episode,
            step: obs.header.step,
            done: obs.done(),
            acted: false,
        };
        self.received = None;
    }

    /// Centralized `P^i`: the observers' actual beliefs about this agent at the current step,
    /// in the order of [`Self::observers`], aggregated with their weights (Eq. p).
    pub fn receive_observer_beliefs(&mut self, beliefs: &[Belief]) -> Result<(), AgentError> {
        let id = self.id;
        let w = self.weights.as_ref().ok_or(AgentError::Unsupported {
            agent: id,
            message: "no observers: only an agent whose goal others recognise has".into(),
        })?;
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

    /// Aggregate per-observer estimates with the observers' weights (Eq. p), for a
    /// decentralized estimator that keeps one per observer.
    pub fn aggregate(&self, per_observer: &[Belief]) -> Option<Belief> {
        self.weights.as_ref().map(|w| w.aggregate(per_observer))
    }

    /// `b_hat^i_t` for the current step (Eq. p): `None` for an agent that forms none; the
    /// received beliefs in centralized mode (an error if none came); else `decentralized()`,
    /// the domain's own estimate.
    pub fn estimate(&self, decentralized: impl FnOnce() -> Belief) -> Result<Option<Belief>, AgentError> {
        if self.weights.is_none() {
            return Ok(None);
        }
        Ok(Some(match self.pi {
            PiMode::Centralized => {
                self.received.ok_or(AgentError::MissingObserverBeliefs { agent: self.id, step: self.progress.step })?
            }
            _ => decentralized(),
        }))
    }

    /// `b_hat^i_{t-1}` (`None` at an episode's first step).
    pub fn prev_estimate(&self) -> Option<Belief> {
        self.prev_estimate
    }

    /// The legibility gain `KLG_t` about `goal` (Eq. delta_Dkl) and the shaped reward
    /// `r_tilde_t = r_t + beta * KLG_t` (Eq. reward_shaping; 0 at step 0, where no transition
    /// ends) of the current step, whose observation brought `reward`.
    pub fn gain(&self, goal: Option<usize>, estimate: Option<&Belief>, reward: f64) -> (f64, f64) {
        let klg = match (goal, estimate) {
            (Some(g), Some(b)) => legibility_gain(self.prev_estimate.as_ref(), b, g),
            _ => 0.0,
        };
        let r_tilde = if self.progress.step == 0 { 0.0 } else { shaped_reward(reward, self.beta, klg) };
        (klg, r_tilde)
    }

    /// The step is acted on: `estimate` becomes `b_hat^i_{t-1}` of the next, and the report
    /// says what the agent believed and estimated (`n_agents` beliefs).
    pub fn record(&mut self, header: MessageHeader, r_tilde: f64, klg: f64, estimate: Option<Belief>, n_agents: usize) {
        self.prev_estimate = estimate;
        self.progress.acted = true;
        let r = &mut self.report;
        r.header = MessageHeader { episode: header.episode, step: header.step, agent: self.id as u32 };
        r.shaped_reward = r_tilde;
        r.legibility_gain = klg;
        for j in 0..n_agents {
            r.beliefs[j].set(self.beliefs[j].as_ref());
        }
        r.estimate.set(estimate.as_ref());
    }

    /// What the agent believed and estimated at the step it last acted on.
    pub fn report(&self) -> &StepReport {
        &self.report
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maal_shared::wire::FLAG_TERMINATED;

    fn obs(step: u32, flags: u32) -> Observation {
        let mut o = Observation::empty(0, 2);
        o.header = MessageHeader { episode: 0, step, agent: 0 };
        o.flags = flags;
        o
    }

    /// Two observers weighted 3:1 (Eq. p), then the gain on goal 0 from the uniform belief
    /// (Eq. delta_Dkl) and the shaped reward (Eq. reward_shaping), by hand.
    #[test]
    fn centralized_estimate_gain_and_shaped_reward_by_hand() {
        let w = ObserverWeights::new(&[3.0, 1.0], 2).unwrap();
        let mut c = MaalCore::new(0, vec![1, 2], Some(w), PiMode::Centralized, 0.5);
        assert!(c.wants_observer_beliefs());
        c.begin_episode(0, [1], 2);
        c.observed(&obs(0, 0));
        assert!(matches!(c.estimate(|| unreachable!()), Err(AgentError::MissingObserverBeliefs { step: 0, .. })));
        let u = Belief::uniform(2);
        c.receive_observer_beliefs(&[u, u]).unwrap();
        let e0 = c.estimate(|| unreachable!()).unwrap();
        assert_eq!(c.gain(Some(0), e0.as_ref(), 7.0), (0.0, 0.0), "no gain and no transition at step 0");
        c.record(MessageHeader::default(), 0.0, 0.0, e0, 3);
        assert_eq!(c.report().beliefs[1].decode().unwrap(), Some(u));

        c.observed(&obs(1, FLAG_TERMINATED));
        assert!(c.estimate(|| unreachable!()).is_err(), "a new step needs new beliefs");
        let (a, b) = (Belief::from_probs(&[0.8, 0.2]).unwrap(), Belief::from_probs(&[0.4, 0.6]).unwrap());
        c.receive_observer_beliefs(&[a, b]).unwrap();
        let e1 = c.estimate(|| unreachable!()).unwrap().unwrap();
        let p0 = (3.0 * 0.8 + 0.4) / 4.0;
        assert!((e1.prob(0) - p0).abs() < 1e-12, "{}", e1.prob(0));
        let (klg, r) = c.gain(Some(0), Some(&e1), 1.0);
        assert!((klg - (p0 / 0.5f64).ln()).abs() < 1e-12);
        assert!((r - (1.0 + 0.5 * klg)).abs() < 1e-12);
        assert_eq!(c.gain(None, Some(&e1), 1.0), (0.0, 1.0), "no goal, no gain");
        assert!(matches!(
            c.receive_observer_beliefs(&[a]),
            Err(AgentError::WrongObserverCount { expected: 2, got: 1, .. })
        ));
    }

    /// An agent without weighted observers forms no estimate and refuses beliefs; a
    /// decentralized one forms its own.
    #[test]
    fn decentralized_and_unobserved_agents() {
        let mut none = MaalCore::new(1, vec![], None, PiMode::Centralized, 0.1);
        none.observed(&obs(0, 0));
        assert!(!none.wants_observer_beliefs());
        assert_eq!(none.estimate(|| unreachable!()).unwrap(), None);
        assert!(none.receive_observer_beliefs(&[]).is_err());
        let mut own = MaalCore::new(0, vec![1], Some(ObserverWeights::uniform(1)), PiMode::ObserverModel, 0.1);
        own.observed(&obs(0, 0));
        assert!(!own.wants_observer_beliefs());
        let b = Belief::from_probs(&[0.3, 0.7]).unwrap();
        assert_eq!(own.estimate(|| b).unwrap(), Some(b));
    }
}
