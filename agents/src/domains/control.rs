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
//!
//! The agent is the generic MAAL agent ([`crate::maal::domain`]) over [`Control`], a domain
//! with no goals and no observers: the whole domain is this file's `Domain` implementation.

use maal_shared::config::{Algorithm, TrainConfig};
use maal_shared::rundir::RunDir;
use maal_shared::seeding::agent_rng;
use maal_shared::spec::{EnvSpec, Space};
use maal_shared::wire::{ActionData, Observation};

use crate::learners::dqn::Dqn;
use crate::learners::neural::{NeuralLearner, Taken};
use crate::learners::td3::Td3;
use crate::maal::domain::{Domain, DomainAgent, DomainState};
use crate::maal::error::{AgentError, BuildError};
use crate::maal::MaalCore;
use crate::nn::F;

/// What survives episodes: the generator and the learner (networks, optimiser moments, replay
/// buffer); the domain keeps nothing.
pub type ControlState = DomainState<()>;

/// The CartPole/Pendulum agent: the generic MAAL agent over [`Control`].
pub type ControlAgent = DomainAgent<Control>;

/// What a control task's observations and actions mean: the observation is the learner's input
/// as it is; an action is DQN's index or the actor's output on the action box.
#[derive(Debug, Clone, Copy)]
pub struct Control {
    /// The action box `[low, high]` (continuous actions).
    bounds: (F, F),
}

impl Control {
    /// The learner's action in `[-1, 1]` mapped onto the action box (CleanRL's
    /// `action * action_scale + action_bias`).
    fn onto_box(&self, a: F) -> F {
        let (low, high) = self.bounds;
        a * (high - low) / 2.0 + (high + low) / 2.0
    }
}

impl Domain<NeuralLearner> for Control {
    type State = ();

    fn goal(&self, _core: &MaalCore, _obs: &Observation) -> Option<usize> {
        None
    }

    fn input(&self, _core: &MaalCore, obs: &Observation, _goal: Option<usize>, x: &mut Vec<F>) {
        x.clear();
        x.extend_from_slice(obs.values());
    }

    fn action(&self, taken: &Taken) -> ActionData {
        match taken {
            Taken::Discrete(a) => ActionData::discrete(*a),
            Taken::Continuous(a) => ActionData::continuous(&a.iter().map(|&v| self.onto_box(v)).collect::<Vec<F>>()),
        }
    }
}

impl DomainAgent<Control> {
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
        let state = ControlState { id, next_episode: 0, rng, learner: Some(learner), domain: () };
        // no observers and no goals: no P^i and no legibility term, the reward unshaped
        let core = MaalCore::new(id, Vec::new(), None, config.pi, 0.0);
        Ok(DomainAgent::from_parts(Control { bounds }, state, core, spec, config))
    }

    /// Agent `id`, fresh or from the checkpoint taken after `from.1` episodes.
    pub fn build(
        id: usize,
        spec: &EnvSpec,
        config: &TrainConfig,
        from: Option<(&RunDir, u64)>,
    ) -> Result<Self, BuildError> {
        ControlAgent::new(id, spec, config)?.resumed(from)
    }
}
