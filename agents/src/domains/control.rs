//! The one agent of Gymnasium's `cartpole` and `pendulum` (env-server's `domains::control`):
//! a neural learner on the environment's reward and nothing else (one agent, no goals, so no
//! recognition, no `P^i`, no legibility term). It exists to prove the learners that the MAAL
//! agents drive ([`crate::learners::dqn`], [`crate::learners::td3`], [`crate::learners::ddpg`]) on tasks with published
//! results, through the same runtime (the lockstep, checkpoints, resume, greedy evaluation)
//! as every other run (docs/control.md).
//!
//! Each step records the transition `(o_{t-1}, a_{t-1}, r_t, o_t)`, terminal only if the episode
//! terminated (CartPole's fall; the time limit bootstraps), then acts: DQN epsilon-greedy,
//! DDPG/TD3 `mu(o)` plus Gaussian noise. The actor's `[-1, 1]^d` is mapped onto the action box
//! as CleanRL's `action_scale` and `action_bias` do (Pendulum: `[-2, 2]`). In a greedy
//! evaluation episode (`FLAG_EVAL`) nothing is recorded and no random number is drawn: DQN's
//! argmax, the actor's `mu(o)`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use maal_shared::config::{Algorithm, TrainConfig};
use maal_shared::rundir::{save_checkpoint, RunDir, RunDirError};
use maal_shared::seeding::{agent_rng, Rng};
use maal_shared::spec::{EnvSpec, Space};
use maal_shared::wire::{ActionData, MessageHeader, Observation, StepReport};

use crate::learners::dqn::{argmax, Dqn};
use crate::learners::neural::NeuralLearner;
use crate::learners::td3::Td3;
use crate::maal::agent::{check_observation, load_agent_checkpoint, Agent, Progress};
use crate::maal::error::{AgentError, BuildError};
use crate::nn::F;

/// What survives episodes: the generator and the learner (networks, optimiser moments, replay
/// buffer), so that a resume continues bit for bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControlState {
    pub id: usize,
    pub next_episode: u64,
    pub rng: Rng,
    pub learner: NeuralLearner,
}

pub struct ControlAgent {
    state: ControlState,
    spec: EnvSpec,
    config: TrainConfig,
    /// The action box `[low, high]` (continuous actions).
    bounds: (F, F),
    progress: Progress,
    obs: Observation,
    /// The input and the learner's action (in `[-1, 1]^d` for DDPG/TD3) of `t - 1`.
    prev: Option<(Vec<F>, Vec<F>)>,
    report: StepReport,
}

impl ControlAgent {
    pub fn new(id: usize, spec: &EnvSpec, config: &TrainConfig) -> Result<Self, AgentError> {
        let unsupported = |message: String| AgentError::Unsupported { agent: id, message };
        let me = spec.agents.get(id).ok_or_else(|| unsupported(format!("{} has one agent", spec.domain)))?;
        let obs_dim = me.observation.dim();
        let mut rng = agent_rng(config.seed, id);
        let (learner, bounds) = match (config.algorithm, &me.action) {
            (Algorithm::Dqn, Space::Discrete { n }) => {
                (NeuralLearner::Dqn(Box::new(Dqn::new(obs_dim, *n, config.dqn.clone(), &mut rng))), (0.0, 0.0))
            }
            (Algorithm::Ddpg, Space::Box { low, high, shape }) => (
                NeuralLearner::Td3(Box::new(crate::learners::ddpg::ddpg(
                    obs_dim,
                    *shape,
                    config.ddpg.clone(),
                    &mut rng,
                ))),
                (*low, *high),
            ),
            (Algorithm::Td3, Space::Box { low, high, shape }) => {
                (NeuralLearner::Td3(Box::new(Td3::new(obs_dim, *shape, config.td3.clone(), &mut rng))), (*low, *high))
            }
            (a, space) => {
                return Err(unsupported(format!(
                    "{} does not run on {}'s actions ({})",
                    a.name(),
                    spec.domain,
                    space.describe()
                )))
            }
        };
        Ok(ControlAgent {
            state: ControlState { id, next_episode: 0, rng, learner },
            spec: spec.clone(),
            config: config.clone(),
            bounds,
            progress: Progress::default(),
            obs: Observation::empty(id, spec.n_agents()),
            prev: None,
            report: StepReport::empty(id),
        })
    }

    /// Agent `id`, fresh or from the checkpoint taken after `from.1` episodes.
    pub fn build(
        id: usize,
        spec: &EnvSpec,
        config: &TrainConfig,
        from: Option<(&RunDir, u64)>,
    ) -> Result<Self, BuildError> {
        let mut a = ControlAgent::new(id, spec, config)?;
        if let Some((dir, episodes)) = from {
            a.state = load_agent_checkpoint(dir, episodes, id, a.state.learner.shape(), |s: &ControlState| {
                (s.id, s.next_episode, s.learner.shape())
            })?;
        }
        Ok(a)
    }

    /// The learner's action in `[-1, 1]` mapped onto the action box (CleanRL's
    /// `action * action_scale + action_bias`).
    fn to_box(&self, a: F) -> F {
        let (low, high) = self.bounds;
        a * (high - low) / 2.0 + (high + low) / 2.0
    }
}

impl Agent for ControlAgent {
    fn id(&self) -> usize {
        self.state.id
    }

    fn observe(&mut self, obs: &Observation) -> Result<(), AgentError> {
        check_observation(self.state.id, &self.spec, obs, self.progress, self.state.next_episode)?;
        let h = obs.header;
        if h.step == 0 {
            self.prev = None;
        }
        self.obs = *obs;
        self.progress = Progress { observed: true, episode: h.episode, step: h.step, done: obs.done(), acted: false };
        Ok(())
    }

    fn wants_observer_beliefs(&self) -> bool {
        false
    }

    fn observers(&self) -> &[usize] {
        &[]
    }

    fn belief_about(&self, _j: usize) -> Option<&maal_shared::belief::Belief> {
        None
    }

    fn receive_observer_beliefs(&mut self, _beliefs: &[maal_shared::belief::Belief]) -> Result<(), AgentError> {
        Err(AgentError::Unsupported { agent: self.state.id, message: "a control domain has no observers".into() })
    }

    fn act(&mut self) -> Result<Option<ActionData>, AgentError> {
        let id = self.state.id;
        if !self.progress.observed || self.progress.acted {
            return Err(AgentError::NoObservation { agent: id });
        }
        self.progress.acted = true;
        let h = self.obs.header;
        let (eval, done) = (self.obs.is_eval(), self.obs.done());
        let failed = |message: String| AgentError::Learner { agent: id, episode: h.episode, message };
        let x = self.obs.values();
        let r = if h.step == 0 { 0.0 } else { self.obs.reward };
        let rng = &mut self.state.rng;
        if let (Some((x0, a0)), false) = (self.prev.take(), eval) {
            let terminated = self.obs.terminated();
            match &mut self.state.learner {
                NeuralLearner::Dqn(d) => {
                    d.record(&x0, a0[0] as usize, r, x, terminated, rng).map_err(|e| e.to_string())
                }
                NeuralLearner::Td3(t) => t.record(&x0, &a0, r, x, terminated, rng).map_err(|e| e.to_string()),
            }
            .map_err(failed)?;
        }
        let r_report = &mut self.report;
        r_report.header = MessageHeader { episode: h.episode, step: h.step, agent: id as u32 };
        r_report.shaped_reward = r;
        if done {
            if !eval {
                self.state.next_episode = h.episode + 1;
            }
            return Ok(None);
        }
        let (taken, action) = match &self.state.learner {
            NeuralLearner::Dqn(d) => {
                let a = if eval {
                    argmax(&d.q_values(x).map_err(|e| failed(e.to_string()))?)
                } else {
                    let eps = d.config.epsilon_at(h.episode, self.config.episodes, d.steps);
                    d.act(x, eps, rng).map_err(|e| failed(e.to_string()))?
                };
                (vec![a as F], ActionData::discrete(a))
            }
            NeuralLearner::Td3(t) => {
                let a = if eval { t.policy(x) } else { t.act(x, rng) }.map_err(|e| failed(e.to_string()))?;
                let u: Vec<F> = a.iter().map(|&v| self.to_box(v)).collect();
                (a, ActionData::continuous(&u))
            }
        };
        if !eval {
            self.prev = Some((x.to_vec(), taken));
        }
        Ok(Some(action))
    }

    fn report(&self) -> &StepReport {
        &self.report
    }

    fn position(&self) -> Option<(u64, u32)> {
        self.progress.observed.then_some((self.progress.episode, self.progress.step))
    }

    fn config(&self) -> &TrainConfig {
        &self.config
    }

    fn has_private_goal(&self) -> bool {
        false
    }

    fn save_checkpoint(&self, path: &Path) -> Result<(), RunDirError> {
        save_checkpoint(path, &self.state)
    }

    fn learner_progress(&self) -> Option<(u64, Option<f64>)> {
        Some(self.state.learner.progress())
    }
}
