//! What runs agents: [`build`] makes a run's agent from its config, and [`process`] is one agent
//! as its own OS process, its iceoryx2 event loop around the [`crate::maal::Agent`] state
//! machine (the in-process runtime is the `maal` crate's runner, over the same seam).

pub mod build;
pub mod process;

pub use build::build;
