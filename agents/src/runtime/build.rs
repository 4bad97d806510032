//! The one place an agent is made from a run's config: the domain's agent for `env.kind`.

use maal_shared::config::{EnvKind, TrainConfig};
use maal_shared::rundir::RunDir;
use maal_shared::spec::EnvSpec;

use crate::maal::{Agent, AgentError, BuildError};

/// Agent `id` of a run on `spec`, fresh or from the checkpoint taken after `from.1` episodes.
pub fn build(
    id: usize,
    spec: &EnvSpec,
    config: &TrainConfig,
    from: Option<(&RunDir, u64)>,
) -> Result<Box<dyn Agent>, BuildError> {
    Ok(match config.env.kind {
        EnvKind::Maze => {
            // the maze's distances come with the spec the env-server announces
            let table = spec.goal_values.clone().ok_or_else(|| {
                BuildError::Agent(AgentError::Unsupported {
                    agent: id,
                    message: "the maze's spec carries no goal table".into(),
                })
            })?;
            Box::new(crate::domains::maze::build_agent(id, spec, Box::new(table), config, from)?)
        }
        EnvKind::SimpleNavigation => Box::new(crate::domains::navigation::NavAgent::build(id, spec, config, from)?),
        EnvKind::Cartpole | EnvKind::Pendulum => {
            Box::new(crate::domains::control::ControlAgent::build(id, spec, config, from)?)
        }
        EnvKind::SimpleSpread => {
            return Err(BuildError::Agent(AgentError::Unsupported {
                agent: id,
                message: "simple-spread runs the centralized baselines only (crate::marl)".into(),
            }))
        }
    })
}
