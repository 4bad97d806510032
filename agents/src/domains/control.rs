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
use maal_shared::wire::{ActionData, Observation, StepReport};

use crate::learners::dqn::Dqn;
use crate::learners::neural::{NeuralLearner, Taken};
use crate::learners::td3::Td3;
use crate::maal::agent::{load_agent_checkpoint, Agent};
use crate::maal::error::{AgentError, BuildError};
use crate::maal::MaalCore;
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
    /// The lockstep and the report ([`MaalCore`] with no observers and no goals: no `P^i`, no
    /// legibility term).
    core: MaalCore,
    obs: Observation,
    /// The input and the learner's action (in `[-1, 1]^d` for DDPG/TD3) of `t - 1`.
    prev: Option<(Vec<F>, Taken)>,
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
            core: MaalCore::new(id, Vec::new(), None, config.pi, 0.0),
            obs: Observation::empty(id, spec.n_agents()),
            prev: None,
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
        self.core.check(&self.spec, obs, self.state.next_episode)?;
        if obs.header.step == 0 {
            self.prev = None;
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

    fn belief_about(&self, j: usize) -> Option<&maal_shared::belief::Belief> {
        self.core.belief_about(j)
    }

    fn receive_observer_beliefs(&mut self, beliefs: &[maal_shared::belief::Belief]) -> Result<(), AgentError> {
        self.core.receive_observer_beliefs(beliefs)
    }

    fn act(&mut self) -> Result<Option<ActionData>, AgentError> {
        let id = self.state.id;
        if !self.core.ready_to_act() {
            return Err(AgentError::NoObservation { agent: id });
        }
        let h = self.obs.header;
        let (eval, done) = (self.obs.is_eval(), self.obs.done());
        let failed = |message: String| AgentError::Learner { agent: id, episode: h.episode, message };
        let x = self.obs.values();
        let r = if h.step == 0 { 0.0 } else { self.obs.reward };
        let rng = &mut self.state.rng;
        if let (Some((x0, a0)), false) = (self.prev.take(), eval) {
            self.state.learner.record(&x0, &a0, r, x, self.obs.terminated(), rng).map_err(failed)?;
        }
        // the environment's reward, unshaped
        self.core.record(h, r, 0.0, None, self.spec.n_agents());
        if done {
            if !eval {
                self.state.next_episode = h.episode + 1;
            }
            return Ok(None);
        }
        let taken = self.state.learner.act(x, eval, h.episode, self.config.episodes, rng).map_err(failed)?;
        let action = match &taken {
            Taken::Discrete(a) => ActionData::discrete(*a),
            Taken::Continuous(a) => ActionData::continuous(&a.iter().map(|&v| self.to_box(v)).collect::<Vec<F>>()),
        };
        if !eval {
            self.prev = Some((x.to_vec(), taken));
        }
        Ok(Some(action))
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
