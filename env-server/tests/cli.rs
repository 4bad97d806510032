//! The `env-server` binary's own arguments (this test also makes `cargo test --workspace` build
//! the binary that the cross-process tests in the top-level `tests/` spawn).

use std::process::Command;

#[test]
fn rejects_a_bad_wait_strategy_and_a_missing_run_dir() {
    let bin = env!("CARGO_BIN_EXE_env-server");
    let out =
        Command::new(bin).args(["--run-id", "x", "--run-dir", "/nonexistent", "--wait", "spin"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown wait strategy"));
    let out = Command::new(bin).args(["--run-id", "x", "--run-dir", "/nonexistent/run"]).output().unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("/nonexistent/run/config.toml"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
