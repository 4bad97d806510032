//! Every domain the env-server can run, one module each:
//! - [`maze`] and [`lfm`]: the maze format and the paper's Lead-Follow Maze;
//! - [`particle`]: the particle world of PettingZoo's MPE (its physics, `simple_spread`, and
//!   the replay of PettingZoo traces that checks them).

pub mod lfm;
pub mod maze;
pub mod particle;
