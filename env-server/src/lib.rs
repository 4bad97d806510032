//! # maal-env-server
//!
//! The environment side of MAAL: the [`env::Environment`] trait every domain implements, the
//! domains themselves under [`domains`] (the Lead-Follow Maze, the particle world), and the
//! env-server that runs the lockstep ([`session`], [`ipc_link`]). It knows nothing of learning:
//! agents are reached only through the messages of `maal_shared::wire`.

pub mod domains;
pub mod env;
pub mod ipc_link;
pub mod session;

pub use domains::{lfm, maze, maze_gen};
