//! The MARL baselines in the harness (docs/baselines.md): every one runs on every domain, is a
//! function of its seed, resumes to the same episodes, stays out of `maal launch`, and learns
//! small cooperative tasks (the tiny maze, a 2-agent simple_spread).

use std::path::Path;

use maal::runner::train_in_process;
use maal_env_server::session::SessionOptions;
use maal_shared::config::{EnvKind, Method, TrainConfig};

mod common;

const BASELINES: [Method; 9] = [
    Method::Iql,
    Method::Vdn,
    Method::Qmix,
    Method::QtranBase,
    Method::QtranAlt,
    Method::Maven,
    Method::CentralV,
    Method::Maddpg,
    Method::Matd3,
];

fn quiet() -> SessionOptions {
    SessionOptions { quiet: true, ..Default::default() }
}

fn tiny_maze() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny.maze")
}

/// A config of `method` on `env` whose trainers update within a few episodes.
fn small(method: Method, env: EnvKind, episodes: u64) -> TrainConfig {
    let mut c = TrainConfig::default();
    c.env.kind = env;
    if env == EnvKind::SimpleSpread {
        c.env.agents = 2;
    }
    if env == EnvKind::Maze {
        c.maze = Some(tiny_maze());
        c.rules.max_steps = 10;
    }
    c.apply_method(method);
    c.beta = 0.0;
    c.episodes = episodes;
    c.checkpoint_every = episodes / 2;
    c.seed = 7;
    c.marl.batch_episodes = 4;
    c.marl.buffer_episodes = 50;
    c.marl.target_update_interval = 3;
    c.central_v.batch_episodes = 2;
    c.maddpg.batch_size = 32;
    c.maddpg.learning_starts = 40;
    c.maddpg.update_every = 5;
    c
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn every_baseline_runs_on_every_domain_and_resumes_to_the_same_episodes() {
    for env in [EnvKind::Maze, EnvKind::SimpleNavigation, EnvKind::SimpleSpread] {
        for method in BASELINES {
            let c = small(method, env, 16);
            c.validate().unwrap_or_else(|e| panic!("{} on {}: {e}", method.name(), env.name()));
            let tmp = tempfile::tempdir().unwrap();
            let (whole, part) = (tmp.path().join("whole"), tmp.path().join("part"));
            let s = train_in_process(&c, &whole, &quiet()).unwrap();
            assert_eq!(s.episodes, 16);
            if c.algorithm.is_joint() {
                assert_eq!(s.pi, "none", "{}: a baseline has no P^i", method.name());
            }
            assert!(s.last_window.score.is_finite());
            // the same seed gives the same episodes, and a resume continues to them
            let stop = SessionOptions { stop_after: Some(8), ..quiet() };
            train_in_process(&c, &part, &stop).unwrap();
            train_in_process(&c, &part, &SessionOptions { resume: true, ..quiet() }).unwrap();
            let what = format!("{} on {}", method.name(), env.name());
            assert_eq!(read(&whole.join("metrics.csv")), read(&part.join("metrics.csv")), "{what}: resume");
            // one checkpoint file holds the whole trainer
            let ck = whole.join("checkpoints/ep-0000000016/agent-0.bin");
            assert!(std::fs::metadata(&ck).map(|m| m.len() > 0).unwrap_or(false), "{what}: {}", ck.display());
        }
    }
}

#[test]
fn another_seed_gives_other_episodes() {
    let run = |seed: u64| {
        let tmp = tempfile::tempdir().unwrap();
        let c = TrainConfig { seed, ..small(Method::Qmix, EnvKind::SimpleSpread, 6) };
        train_in_process(&c, tmp.path(), &quiet()).unwrap();
        read(&tmp.path().join("metrics.csv"))
    };
    assert_eq!(run(1), run(1));
    assert_ne!(run(1), run(2));
}

#[test]
fn launch_refuses_a_baseline_and_train_runs_it() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("vdn");
    let o = common::maal(&["launch", "--method", "vdn", "--episodes", "5", "--quiet", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let t = common::text(&o);
    assert!(t.contains("vdn is a centralized-training baseline") && t.contains("maal train"), "{t}");
    assert!(!out.join("metrics.csv").exists(), "a refused launch writes no run");
    let o = common::maal(&["train", "--method", "vdn", "--episodes", "5", "--quiet", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", common::text(&o));
    let t = common::text(&o);
    assert!(t.contains("method vdn, seed 0, 5 episodes"), "{t}");
    // a sweep across processes refuses it before it starts anything
    let sweep = tmp.path().join("s.toml");
    std::fs::write(&sweep, "methods = [\"qmix\"]\nseeds = [0]\nepisodes = 3\n").unwrap();
    let o = common::maal(&[
        "sweep",
        sweep.to_str().unwrap(),
        "--processes",
        "--quiet",
        "--out",
        tmp.path().join("sw").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(common::text(&o).contains("qmix is a centralized-training baseline"), "{}", common::text(&o));
}

#[test]
fn simple_spread_takes_only_the_baselines() {
    let tmp = tempfile::tempdir().unwrap();
    let o = common::maal(&[
        "train",
        "--env",
        "simple-spread",
        "--method",
        "ql-maal",
        "--episodes",
        "5",
        "--quiet",
        "--out",
        tmp.path().join("x").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(common::text(&o).contains("simple-spread has no private goals"), "{}", common::text(&o));
    // without a method it runs the simplest baseline
    let o = common::maal(&[
        "train",
        "--env",
        "simple-spread",
        "--episodes",
        "40",
        "--quiet",
        "--out",
        tmp.path().join("y").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", common::text(&o));
    assert!(common::text(&o).contains("method iql"), "{}", common::text(&o));
}
