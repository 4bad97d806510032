//! # maal-env-server
//!
//! The environment side of MAAL: the [`env::Environment`] trait every domain implements, the
//! Lead-Follow Maze ([`maze`] for the map format, [`lfm`] for the rules), and (with the
//! multi-process runtime) the env-server that runs the lockstep. It knows nothing of learning:
//! agents are reached only through the messages of `maal_shared::wire`.

pub mod env;
pub mod ipc_link;
pub mod lfm;
pub mod maze;
pub mod session;
