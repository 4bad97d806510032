//! Every domain the env-server can run, one module each:
//! - [`maze`] and [`lfm`]: the maze format and the paper's Lead-Follow Maze; [`maze_gen`]:
//!   generated mazes (`maal maze generate`); [`chance`]: how often an exploring team succeeds
//!   by chance (`maal maze chance`);
//! - [`particle`]: the particle world of PettingZoo's MPE (its physics, `simple_spread`, and
//!   the replay of PettingZoo traces that checks them);
//! - [`navigation`]: Simple Navigation, the paper's particle domain;
//! - [`spread`]: PettingZoo's `simple_spread_v3`, for the MARL baselines;
//! - [`control`]: Gymnasium's CartPole-v1 and Pendulum-v1, one agent, the known-solvable
//!   checks of the neural learners.
//!
//! [`build`] is the one place a run's domain is made from its config.

pub mod chance;
pub mod control;
pub mod lfm;
pub mod maze;
pub mod maze_gen;
pub mod navigation;
pub mod particle;
pub mod spread;

use maal_shared::config::{EnvKind, TrainConfig};

use crate::env::Environment;

/// Why a domain could not be built.
#[derive(Debug, thiserror::Error)]
pub enum DomainError {
    #[error(transparent)]
    Maze(#[from] maze::MazeError),
}

/// The domain a config names.
pub fn build(config: &TrainConfig) -> Result<Box<dyn Environment + Send>, DomainError> {
    Ok(match config.env.kind {
        EnvKind::Maze => Box::new(lfm::LeadFollowMaze::new(lfm::load_maze(config)?, config.rules)),
        EnvKind::SimpleNavigation => Box::new(navigation::SimpleNavigation::new(&config.env)),
        EnvKind::SimpleSpread => Box::new(spread::SpreadEnv::new(&config.env)),
        EnvKind::Cartpole => Box::new(control::CartPole::new()),
        EnvKind::Pendulum => Box::new(control::Pendulum::new()),
    })
}
