//! Memory stays flat in the number of episodes. The peak RSS that `maal train` records in
//! `summary.json` for 1M episodes is within 1.5x of the one for 50k. The largest peak of the
//! processes of `maal launch` (env-server and agents), which the launcher prints, does the same
//! for 40k against 2k episodes.

mod common;

use common::{maal, read, run_id, text};

fn peak_of_train(dir: &std::path::Path) -> f64 {
    let s: serde_json::Value = serde_json::from_str(&read(&dir.join("summary.json"))).unwrap();
    s["peak_rss_kib"].as_f64().unwrap_or_else(|| panic!("no peak_rss_kib in {}", dir.display()))
}

/// "peak memory X MiB" from a launcher's output, in KiB.
fn peak_of_output(out: &str) -> f64 {
    let line = out.lines().find(|l| l.starts_with("peak memory ")).unwrap_or_else(|| panic!("no peak memory in {out}"));
    line.split_whitespace().nth(2).unwrap().parse::<f64>().unwrap() * 1024.0
}

#[test]
fn peak_memory_does_not_grow_with_the_episode_count() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = |name: &str| tmp.path().join(name);
    let train = |episodes: &str, name: &str| {
        let o = maal(&[
            "train",
            "--episodes",
            episodes,
            "--checkpoint-every",
            episodes,
            "--out",
            &dir(name).display().to_string(),
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        peak_of_train(&dir(name))
    };
    let (small, large) = (train("50000", "small"), train("1000000", "large"));
    assert!(large <= 1.5 * small, "maal train: peak RSS {small} KiB at 50k episodes, {large} KiB at 1M");

    let _serial = common::serial();
    let launch = |episodes: &str, name: &str| {
        let id = run_id(name);
        let o = maal(&[
            "launch",
            "--episodes",
            episodes,
            "--run-id",
            &id,
            "--out",
            &dir(name).display().to_string(),
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        peak_of_output(&String::from_utf8_lossy(&o.stdout))
    };
    let (small, large) = (launch("2000", "lsmall"), launch("40000", "llarge"));
    assert!(large <= 1.5 * small, "maal launch: largest process peak {small} KiB at 2k episodes, {large} KiB at 40k");
}
