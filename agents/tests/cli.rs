//! The `agent` binary's own arguments (this test also makes `cargo test --workspace` build the
//! binary that the cross-process tests in the top-level `tests/` spawn).

use std::process::Command;

#[test]
fn checks_role_and_id_against_the_maze() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("config.toml"), "episodes = 10\n").unwrap();
    let bin = env!("CARGO_BIN_EXE_agent");
    let run = |args: &[&str]| {
        let out = Command::new(bin).args(["--run-dir", dir.path().to_str().unwrap()]).args(args).output().unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    assert!(run(&["--run-id", "x", "--id", "1", "--role", "leader"]).contains("agent 1 of this maze is the follower"));
    assert!(run(&["--run-id", "x", "--id", "5", "--role", "follower"]).contains("this maze has agents 0..2"));
    assert!(run(&["--run-id", "a/b", "--id", "0", "--role", "leader"]).contains("run id"));
}
