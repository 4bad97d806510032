//! # maal-agents
//!
//! The agent side of MAAL, in layers that name the paper's parts (each folder's doc says which
//! section or equation it implements); each layer uses only those before it:
//! - [`nn`]: our own small network layers, losses and optimisers on ndarray;
//! - [`learners`]: the single-agent learners MAAL trains on the shaped reward (Q-learning,
//!   SARSA, DQN, DDPG, TD3), which know nothing of goals;
//! - [`recognition`]: plan recognition `I^i` (the maze's learned counts, Simple Navigation's
//!   Boltzmann model and LSTM);
//! - [`maal`]: the [`maal::Agent`] seam of one lockstep step, [`maal::MaalCore`] (the step's
//!   beliefs, `P^i`, KLG, shaped reward and report), the generic [`maal::domain::DomainAgent`]
//!   over a [`maal::domain::Domain`], the `action-inference` estimator, the errors;
//! - [`domains`]: the `Domain`s of the maze, of Simple Navigation and of the CartPole/Pendulum
//!   checks of the learners;
//! - [`marl`], beside `domains` (neither uses the other): the centralized MARL baselines (one
//!   joint trainer for every agent);
//! - [`runtime`]: making a run's agent from its config, and the iceoryx2 event loop of an agent
//!   process.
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

    /// The first path segments after a `crate::`: one name, or each item of a `{...}` group.
    fn used_layers(after: &str) -> Vec<String> {
        let ident =
            |s: &str| s.trim_start().chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect::<String>();
        let Some(group) = after.strip_prefix('{') else { return vec![ident(after)] };
        let (mut depth, mut items, mut start) = (0, Vec::new(), 0);
        for (i, c) in group.char_indices() {
            match c {
                '{' => depth += 1,
                '}' if depth == 0 => {
                    items.push(ident(&group[start..i]));
                    break;
                }
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    items.push(ident(&group[start..i]));
                    start = i + 1;
                }
                _ => {}
            }
        }
        items.into_iter().filter(|n| !n.is_empty()).collect()
    }

    #[test]
    fn grouped_imports_name_each_layer() {
        assert_eq!(used_layers("maal::Agent;"), ["maal"]);
        assert_eq!(used_layers("{\n    maal::{Agent, MaalCore},\n    nn::F,\n};"), ["maal", "nn"]);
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
                    // the code without its comments, lines kept
                    let text = std::fs::read_to_string(&path).unwrap();
                    let code: String =
                        text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n");
                    for (at, _) in code.match_indices("crate::") {
                        let line = code[..at].matches('\n').count() + 1;
                        for name in used_layers(&code[at + "crate::".len()..]) {
                            if name == folder || !LAYERS.iter().any(|l| l.contains(&name.as_str())) {
                                continue;
                            }
                            checked += 1;
                            assert!(
                                rank(&name) < rank(folder),
                                "{}:{line}: {folder} uses crate::{name}, which is not a layer before it",
                                path.display()
                            );
                        }
                    }
                }
            }
        }
        assert!(checked > 30, "only {checked} uses of other layers found");
    }
}
