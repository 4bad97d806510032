//! The end-to-end tests, one binary: each module was its own test binary before issue 32, and
//! linking 13 of them with the release profile took most of `cargo test`'s time. Modules that
//! start many busy processes take turns through [`common::serial`]; the rest run beside them.

mod common;

mod baselines;
mod control;
mod fuzz;
mod guard;
mod ipc;
mod memory;
mod navigation;
mod neural;
mod reliability;
mod report;
mod sweep;
mod train;
