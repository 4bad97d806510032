//! # maal-agents
//!
//! The agent side of MAAL, in layers that name the paper's parts (each folder's doc says which
//! section or equation it implements); each layer uses only those before it:
//! - [`nn`]: our own small network layers, losses and optimisers on ndarray;
//! - [`learners`]: the single-agent learners MAAL trains on the shaped reward (Q-learning,
//!   SARSA, DQN, DDPG, TD3), which know nothing of goals;
//! - [`recognition`]: plan recognition `I^i` (the maze's learned counts, Simple Navigation's
//!   Boltzmann model and LSTM);
//! - [`maal`]: the [`maal::Agent`] seam of one lockstep step, the `P^i` estimators, the errors;
//! - [`domains`]: the maze's and Simple Navigation's MAAL agents, and the CartPole/Pendulum
//!   checks of the learners;
//! - [`runtime`]: making a run's agent from its config, and the iceoryx2 event loop of an agent
//!   process;
//! - [`marl`]: the centralized MARL baselines (one joint trainer for every agent).
//!
//! The state machines know no transport; an agent sees only the messages of
//! `maal_shared::wire` and the `EnvSpec` the env-server announces.

pub mod domains;
pub mod learners;
pub mod maal;
pub mod marl;
pub mod nn;
pub mod recognition;
pub mod runtime;

#[cfg(test)]
mod tests {
    /// The layers, lowest first; a folder may use its own layer and those before it. `marl`
    /// stands beside `domains` (both on the layers below; neither uses the other).
    const LAYERS: [&[&str]; 6] =
        [&["nn"], &["learners"], &["recognition"], &["maal"], &["domains", "marl"], &["runtime"]];

    fn rank(folder: &str) -> usize {
        LAYERS.iter().position(|l| l.contains(&folder)).unwrap_or_else(|| panic!("{folder} is in no layer"))
    }

    fn files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                files(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }

    /// No folder uses a later layer or a sibling (comments aside), so there is no import circle.
    #[test]
    fn every_folder_uses_only_the_layers_before_it() {
        let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut checked = 0;
        for layer in LAYERS {
            for &folder in layer {
                let mut all = Vec::new();
                files(&src.join(folder), &mut all);
                assert!(!all.is_empty(), "{folder} has no files");
                for path in all {
                    let text = std::fs::read_to_string(&path).unwrap();
                    for (n, line) in text.lines().enumerate() {
                        let code = line.split("//").next().unwrap_or("");
                        for used in code.split("crate::").skip(1) {
                            let name: String = used.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                            if name == folder || !LAYERS.iter().any(|l| l.contains(&name.as_str())) {
                                continue;
                            }
                            checked += 1;
                            assert!(
                                rank(&name) < rank(folder),
                                "{}:{}: {folder} uses crate::{name}, which is not a layer before it",
                                path.display(),
                                n + 1
                            );
                        }
                    }
                }
            }
        }
        assert!(checked > 30, "only {checked} uses of other layers found");
    }
}
