//! The learners on Gymnasium's CartPole-v1 and Pendulum-v1 (docs/control.md): each learns a
//! known-solvable task on a small budget (the full benchmark is `experiments/cartpole.toml` and
//! `experiments/pendulum.toml`), a run is a function of its seed, a resumed run equals an
//! uninterrupted one, across processes equals in process, and bad configs are refused by name.

use crate::common;

use std::path::Path;

use maal::runner::train_in_process;
use maal_env_server::session::SessionOptions;
use maal_shared::config::{EnvKind, Method, TrainConfig};
use maal_shared::neural::TdLoss;

fn quiet() -> SessionOptions {
    SessionOptions { quiet: true, ..Default::default() }
}

/// CartPole with a small DQN budget: CleanRL's `dqn.py` settings (MSE, no double Q, a
/// 10,000-transition buffer) with the schedule scaled down about twenty-fold.
fn cartpole(episodes: u64) -> TrainConfig {
    let mut c = TrainConfig::for_method(Method::Dqn);
    c.env.kind = EnvKind::Cartpole;
    c.apply_method(Method::Dqn);
    c.episodes = episodes;
    c.seed = 1;
    c.eval_every = episodes;
    c.eval_episodes = 20;
    c.checkpoint_every = 100;
    let d = &mut c.dqn;
    d.learning_rate = 1e-3;
    d.buffer_size = 10_000;
    d.target_network_frequency = 250;
    d.batch_size = 64;
    d.learning_starts = 1_000;
    d.train_frequency = 2;
    d.exploration_steps = 10_000;
    d.loss = TdLoss::Mse;
    d.double = false;
    d.max_grad_norm = 0.0;
    d.hidden = vec![64, 64];
    c
}

/// Pendulum with a small budget: learning from step 2,000, an update every step.
fn pendulum(method: Method, episodes: u64) -> TrainConfig {
    let mut c = TrainConfig::for_method(method);
    c.env.kind = EnvKind::Pendulum;
    c.apply_method(method);
    c.episodes = episodes;
    c.seed = 2;
    c.eval_every = episodes;
    c.eval_episodes = 10;
    c.checkpoint_every = 10;
    for t in [&mut c.td3, &mut c.ddpg] {
        t.learning_starts = 2_000;
        t.train_frequency = 1;
        t.batch_size = 128;
        t.learning_rate = 1e-3;
    }
    c
}

fn greedy_return(dir: &Path) -> f64 {
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    s["eval"]["window"]["score"].as_f64().unwrap()
}

#[test]
fn dqn_balances_cartpole() {
    let dir = tempfile::tempdir().unwrap();
    let c = cartpole(CARTPOLE_EPISODES);
    train_in_process(&c, dir.path(), &quiet()).unwrap();
    let g = greedy_return(dir.path());
    // a constant action falls after about 9 steps, uniform actions after about 22
    assert!(g >= CARTPOLE_GREEDY, "greedy return {g}");
}

const CARTPOLE_EPISODES: u64 = 400;
const CARTPOLE_GREEDY: f64 = 195.0;

#[test]
fn ddpg_and_td3_swing_the_pendulum_up() {
    for method in [Method::Ddpg, Method::Td3] {
        let dir = tempfile::tempdir().unwrap();
        train_in_process(&pendulum(method, PENDULUM_EPISODES), dir.path(), &quiet()).unwrap();
        let g = greedy_return(dir.path());
        // uniform torques score about -1,200; a policy that swings up and holds, -150 to -200
        assert!(g >= PENDULUM_GREEDY, "{method:?}: greedy return {g}");
    }
}

const PENDULUM_EPISODES: u64 = 40;
const PENDULUM_GREEDY: f64 = -300.0;

/// Stopped past a checkpoint and resumed: the same metrics.csv and eval.csv, byte for byte.
#[test]
fn control_runs_resume_equal_and_are_functions_of_their_seed() {
    for (c, stop) in [(cartpole(150), 130), (pendulum(Method::Td3, 14), 12)] {
        let (full, part) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        train_in_process(&c, full.path(), &quiet()).unwrap();
        train_in_process(
            &c,
            part.path(),
            &SessionOptions { quiet: true, stop_after: Some(stop), ..Default::default() },
        )
        .unwrap();
        let r = train_in_process(&c, part.path(), &SessionOptions { quiet: true, resume: true, ..Default::default() })
            .unwrap();
        assert!(r.resumed_from.is_some());
        for f in ["metrics.csv", "eval.csv"] {
            assert_eq!(common::read(&full.path().join(f)), common::read(&part.path().join(f)), "{f}");
        }
        let other = tempfile::tempdir().unwrap();
        train_in_process(&TrainConfig { seed: c.seed + 1, ..c.clone() }, other.path(), &quiet()).unwrap();
        assert_ne!(common::read(&full.path().join("metrics.csv")), common::read(&other.path().join("metrics.csv")));
    }
}

/// env-server and agent as two processes over iceoryx2: the same episodes as in one process.
#[test]
fn a_control_run_across_processes_equals_the_in_process_run() {
    let _g = common::serial();
    let tmp = tempfile::tempdir().unwrap();
    for (tag, flags) in [
        ("cartpole", ["--env", "cartpole", "--method", "dqn", "--episodes", "30"]),
        ("pendulum", ["--env", "pendulum", "--method", "ddpg", "--episodes", "3"]),
    ] {
        let (mp, ip) = common::both(tmp.path(), tag, &flags);
        assert_eq!(common::read(&mp.join("metrics.csv")), common::read(&ip.join("metrics.csv")), "{tag}");
    }
}

#[test]
fn bad_control_configs_are_refused_by_name() {
    for (flags, says) in [
        (vec!["--env", "cartpole", "--method", "td3"], "cartpole runs dqn"),
        (vec!["--env", "pendulum", "--method", "dqn"], "pendulum runs ddpg or td3"),
        (vec!["--env", "cartpole", "--method", "dqn-maal"], "no goals"),
        (vec!["--env", "pendulum", "--algorithm", "td3", "--beta", "0.1"], "beta must be 0"),
        (vec!["--env", "pendulum", "--method", "td3", "--episodes", "0"], "episodes must be at least 1"),
    ] {
        let mut a = vec!["train", "--quiet", "--out", "/nonexistent/never-written"];
        a.extend(flags.iter().copied());
        let o = common::maal(&a);
        let t = common::text(&o);
        assert!(!o.status.success() && t.contains(says), "{flags:?}: {t}");
        assert!(!t.contains("panicked"), "{t}");
    }
    // the domain alone picks its learner
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = common::maal(&["train", "--quiet", "--env", "pendulum", "--episodes", "2", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", common::text(&o));
    let cfg = TrainConfig::from_toml_file(&out.join("config.toml")).unwrap();
    assert_eq!((cfg.env.kind, cfg.method, cfg.beta), (EnvKind::Pendulum, Some(Method::Td3), 0.0));
    // Gymnasium's time limit is the domain's own: the run's config holds no episode length
    assert_eq!(cfg.env.max_steps, None);
}

/// Gymnasium's own trajectories, replayed through the CLI.
#[test]
fn maal_control_replay_matches_gymnasium() {
    let fx = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/control");
    let o = common::maal(&[
        "control",
        "replay",
        fx.join("cartpole.json").to_str().unwrap(),
        fx.join("pendulum.json").to_str().unwrap(),
    ]);
    let t = common::text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("1562") && t.contains("800"), "{t}");
}
