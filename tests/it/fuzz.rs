//! Property-based fuzzing of the files users write or bring: maze files, config files and
//! particle trace files, valid and broken. Each one is accepted, or refused with an error that
//! names the file; none panics. An accepted maze is also built into a domain and stepped, and an
//! accepted trace replayed, since a panic there would be as bad as one in the parser.

use std::path::Path;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};

use maal_env_server::domains::particle::trace::{replay, Trace};
use maal_env_server::env::{Observations, Outcome};
use maal_env_server::maze::Maze;
use maal_shared::config::TrainConfig;
use maal_shared::seeding::env_rng;
use maal_shared::wire::ActionData;

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A maze-like text: rows over the maze alphabet, with a little of everything else.
fn maze_text() -> impl Strategy<Value = String> {
    let cell = prop_oneof![
        8 => Just('#'),
        8 => Just('.'),
        2 => prop::sample::select(vec!['A', 'B', 'C', 'H']),
        1 => Just('L'),
        1 => Just('F'),
        1 => prop::sample::select(vec!['x', ' ', '\t', 'Z', 'é', '\r']),
    ];
    let row = prop::collection::vec(cell, 0..14).prop_map(|v| v.into_iter().collect::<String>());
    let comment = prop::sample::select(vec!["", "; a comment\n", ";\n", "\n"]);
    (comment, prop::collection::vec(row, 0..12)).prop_map(|(c, rows)| format!("{c}{}", rows.join("\n")))
}

/// A walled rectangle with a leader, a follower, exits on the wall and some inner walls, then
/// perhaps one cell changed: mostly valid mazes, and their near misses.
fn structured_maze() -> impl Strategy<Value = String> {
    (4usize..12, 3usize..10, any::<u64>(), 0u8..4).prop_map(|(w, h, bits, mutate)| {
        let mut g = vec![vec!['#'; w]; h];
        let mut x = bits;
        let mut next = |m: usize| {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((x >> 33) as usize) % m.max(1)
        };
        for row in g.iter_mut().take(h - 1).skip(1) {
            for c in row.iter_mut().take(w - 1).skip(1) {
                *c = if next(5) == 0 { '#' } else { '.' };
            }
        }
        let inner = |n: &mut dyn FnMut(usize) -> usize| (1 + n(h - 2), 1 + n(w - 2));
        let (lr, lc) = inner(&mut next);
        g[lr][lc] = 'L';
        let (fr, fc) = inner(&mut next);
        g[fr][fc] = 'F';
        for exit in ['A', 'B'] {
            if next(2) == 0 {
                let c = 1 + next(w - 2);
                let r = if next(2) == 0 { 0 } else { h - 1 };
                g[r][c] = exit;
            } else {
                let r = 1 + next(h - 2);
                let c = if next(2) == 0 { 0 } else { w - 1 };
                g[r][c] = exit;
            }
        }
        if mutate == 0 {
            let (r, c) = (next(h), next(w));
            g[r][c] = ['L', 'F', '.', '#', 'A', '?'][next(6)];
        }
        g.iter().map(|r| r.iter().collect::<String>()).collect::<Vec<_>>().join("\n")
    })
}

#[test]
fn mazes_are_accepted_or_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let mut runner = TestRunner::new(Config { cases: 600, failure_persistence: None, ..Config::default() });
    let (accepted, refused) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
    runner
        .run(&prop_oneof![maze_text(), structured_maze()], |text| {
            let path = write(tmp.path(), "fuzz.maze", &text);
            match Maze::from_file(&path) {
                Err(e) => {
                    refused.set(refused.get() + 1);
                    prop_assert!(e.to_string().contains("fuzz.maze"), "{e} (for {text:?})");
                }
                Ok(_) => {
                    accepted.set(accepted.get() + 1);
                    // an accepted maze builds into a domain and runs
                    let config = TrainConfig { maze: Some(path.clone()), ..TrainConfig::default() };
                    match maal_env_server::domains::build(&config) {
                        Err(e) => prop_assert!(e.to_string().contains("fuzz.maze"), "{e}"),
                        Ok(mut env) => {
                            let spec = env.spec().clone();
                            let mut rng = env_rng(1);
                            let mut obs = Observations::for_spec(&spec);
                            env.reset(&mut rng, &mut obs);
                            let mut out = Outcome::default();
                            for t in 0..30usize {
                                let actions: Vec<ActionData> =
                                    (0..spec.n_agents()).map(|k| ActionData::discrete((t * 7 + k * 3) % 5)).collect();
                                if env.step(&actions, &mut obs, &mut out).is_err() {
                                    break;
                                }
                            }
                        }
                    }
                }
            }
            Ok(())
        })
        .unwrap();
    let (accepted, refused) = (accepted.get(), refused.get());
    assert!(accepted > 0 && refused > 0, "both kinds generated: {accepted} accepted, {refused} refused");
}

/// Config lines, right and wrong: known keys with good and bad values, unknown keys, sections.
fn config_text() -> impl Strategy<Value = String> {
    let line = prop::sample::select(vec![
        "episodes = 100",
        "episodes = -3",
        "episodes = \"many\"",
        "beta = 0.1",
        "beta = -1.0",
        "beta = nan",
        "seed = 7",
        "method = \"ddpg-maal\"",
        "method = \"dqn-plus\"",
        "algorithm = \"td3\"",
        "algorithm = \"sarsa\"",
        "recognizer = \"lstm\"",
        "recognizer = \"psychic\"",
        "pi = \"centralized\"",
        "pi = 3",
        "checkpoint_every = 0",
        "summary_window = 2.0",
        "step_timeout = 0",
        "step_timeout = 1.5",
        "undecided_threshold = 0.0",
        "observer_weights = [1.0, -2.0]",
        "policy_input = \"belief\"",
        "betaz = 1",
        "[env]",
        "kind = \"simple-navigation\"",
        "kind = \"chess\"",
        "continuous = true",
        "continuous = \"yes\"",
        "[dqn]",
        "learning_rate = 0.0",
        "hidden = []",
        "hidden = [64, 0]",
        "batch_size = 0",
        "[ddpg]",
        "tau = 2.0",
        "[lstm]",
        "hidden = 0",
        "[rules]",
        "max_steps = 0",
        "[[nonsense]]",
        "= 3",
        "\"unterminated",
    ]);
    prop::collection::vec(line, 0..8).prop_map(|v| v.join("\n"))
}

#[test]
fn config_files_are_accepted_or_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let mut runner = TestRunner::new(Config { cases: 400, failure_persistence: None, ..Config::default() });
    runner
        .run(&config_text(), |text| {
            let path = write(tmp.path(), "fuzz.toml", &text);
            match TrainConfig::from_toml_file(&path) {
                Err(e) => prop_assert!(e.to_string().contains("fuzz.toml"), "{e} (for {text:?})"),
                Ok(c) => {
                    // what the file leaves valid is checked again before a run (the CLI adds
                    // the file's name to that message); it must answer, not panic
                    let _ = c.validate();
                }
            }
            Ok(())
        })
        .unwrap();
}

/// A committed trace, cut, or with one byte or one number changed.
fn trace_text() -> impl Strategy<Value = String> {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/particle/obstacles_discrete.json"),
    )
    .unwrap();
    let n = base.len();
    let b1 = base.clone();
    let b2 = base.clone();
    let b3 = base.clone();
    prop_oneof![
        (0..n).prop_map(move |k| b1[..b1.floor_char_boundary(k)].to_string()),
        (0..n, prop::sample::select(vec!["[", "]", "{", "}", ",", "-", "9", "e", "\"", "null", "1e999", "[]"]))
            .prop_map(move |(k, s)| {
                let k = b2.floor_char_boundary(k);
                format!("{}{s}{}", &b2[..k], &b2[b2.ceil_char_boundary(k + 1).min(b2.len())..])
            }),
        // swap a number for another (shapes stay JSON, values go wild)
        (0..n, prop::sample::select(vec!["0", "-1", "1e308", "0.0", "5", "99999999"])).prop_map(move |(k, s)| {
            let k = b3.floor_char_boundary(k);
            let end = b3[k..].find([',', ']', '}']).map_or(b3.len(), |e| k + e);
            format!("{}{s}{}", &b3[..k], &b3[end..])
        }),
    ]
}

#[test]
fn trace_files_are_accepted_or_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let mut runner = TestRunner::new(Config { cases: 300, failure_persistence: None, ..Config::default() });
    runner
        .run(&trace_text(), |text| {
            let path = write(tmp.path(), "fuzz-trace.json", &text);
            match Trace::from_file(&path) {
                Err(e) => prop_assert!(e.to_string().contains("fuzz-trace.json"), "{e}"),
                Ok(t) => {
                    let _ = replay(&t);
                }
            }
            Ok(())
        })
        .unwrap();
}
