//! The agents crate's integration tests, one binary: the `agent` binary's arguments (`cli`), and
//! the network module against PyTorch's fixtures (`nn_torch`).

mod cli;
mod nn_torch;
