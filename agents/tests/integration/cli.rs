//! The `agent` binary's own arguments, checked against the spec an env-server announces (this
//! test plays the env-server's part of the handshake; it also makes `cargo test --workspace`
//! build the binary that the cross-process tests in the top-level `tests/` spawn).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::port::update_connections::UpdateConnections as _;
use maal_shared::spec::{AgentSpec, EnvSpec, Role, Space};
use maal_shared::transport::{remove_run_files, RunTransport};
use maal_shared::wire::encode_spec;

fn maze_like_spec() -> EnvSpec {
    let agent = |name: &str, role| AgentSpec {
        name: name.into(),
        role,
        observation: Space::Box { low: 0.0, high: 9.0, shape: 2 },
        action: Space::Discrete { n: 5 },
    };
    EnvSpec {
        domain: "maze".into(),
        agents: vec![agent("leader", Role::Leader), agent("follower", Role::Follower)],
        goal_names: vec!["A".into(), "B".into()],
        recognition: vec![(1, 0)],
        observes: vec![vec![1], vec![0]],
        n_cells: 10,
        max_steps: 5,
        goal_values: None,
    }
}

#[test]
fn checks_role_and_id_against_the_announced_spec() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("config.toml"), "episodes = 10\n").unwrap();
    let bin = env!("CARGO_BIN_EXE_agent");
    let run_id = format!("agentcli-{}", std::process::id());
    let t = RunTransport::new(&run_id, 2, "announcer").unwrap();
    let svc = t.spec().unwrap();
    let bytes = encode_spec(&maze_like_spec());
    let publisher = svc.publisher_builder().initial_max_slice_len(bytes.len()).create().unwrap();
    let mut sample = publisher.loan_slice(bytes.len()).unwrap();
    sample.payload_mut().copy_from_slice(&bytes);
    sample.send().unwrap();
    let run = |args: &[&str]| {
        let mut child = Command::new(bin)
            .args(["--run-dir", dir.path().to_str().unwrap(), "--connect-timeout", "2"])
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        let status = loop {
            // as the env-server does while agents connect: hand them the announcement
            let _ = publisher.update_connections();
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            assert!(t0.elapsed() < Duration::from_secs(20), "the agent did not exit");
            std::thread::sleep(Duration::from_millis(1));
        };
        assert!(!status.success());
        let mut err = String::new();
        std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
        err
    };
    let e = run(&["--run-id", &run_id, "--id", "1", "--role", "leader"]);
    assert!(e.contains("agent 1 of this maze is the follower"), "{e}");
    let e = run(&["--run-id", &run_id, "--id", "5", "--role", "follower"]);
    assert!(e.contains("this maze has agents 0..2"), "{e}");
    let e = run(&["--run-id", "a/b", "--id", "0", "--role", "leader"]);
    assert!(e.contains("run id"), "{e}");
    // a run without an env-server: the agent gives up, naming what it waited for
    let e = run(&["--run-id", &format!("{run_id}-alone"), "--id", "0", "--role", "leader"]);
    assert!(e.contains("no spec from the env-server within 2 s"), "{e}");
    drop((publisher, svc, t));
    remove_run_files(&run_id);
    remove_run_files(&format!("{run_id}-alone"));
}
