//! Memory stays flat in the number of episodes. The peak RSS that `maal train` records in
//! `summary.json` for 1M episodes is within 1.5x of the one for 50k. The sum of the peaks of
//! the processes of `maal launch` (env-server and agents), which the launcher prints, does the
//! same for 40k against 2k episodes. And the launcher's figure is the run's own, not that of a
//! memory-hungry command run before it in the same shell (`launch.sh` builds, then `exec`s).

use crate::common;

use crate::common::{maal, read, run_id, text};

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
    assert!(large <= 1.5 * small, "maal launch: the processes' peaks {small} KiB at 2k episodes, {large} KiB at 40k");
}

/// What `launch.sh` does, with a stand-in for the compiler: a command that holds 390 MiB runs
/// and exits, then the shell `exec`s the launcher. The printed peak must be the run's (a few
/// tens of MiB, within a small factor of the same run in one process: measured 31.1 MiB for
/// the three processes against 12.7 in one), each process named.
#[test]
fn the_launchers_peak_memory_is_the_runs_own_after_a_hungry_command() {
    let _serial = common::serial();
    let tmp = tempfile::tempdir().unwrap();
    let (ip, mp) = (tmp.path().join("ip"), tmp.path().join("mp"));
    let o = maal(&["train", "--episodes", "2000", "--out", ip.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", text(&o));
    let in_process = peak_of_train(&ip);
    // awk doubles a string to 2^28 bytes: about 390 MiB resident at its peak
    let script = format!(
        "awk 'BEGIN {{ s = \"a\"; for (i = 0; i < 28; i++) s = s s; print length(s) }}' && exec {} launch --episodes 2000 --run-id {} --out {} --quiet",
        common::bin("maal").display(),
        run_id("hungry"),
        mp.display()
    );
    let o =
        std::process::Command::new("bash").args(["-c", &script]).stdin(std::process::Stdio::null()).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.starts_with("268435456"), "the stand-in did not build its 256 MiB string: {out}");
    let launched = peak_of_output(&out);
    assert!(
        launched < 200.0 * 1024.0,
        "the launcher printed {launched} KiB: the stand-in's 400 MiB, not the run's\n{out}"
    );
    assert!(
        launched <= 4.0 * in_process && launched >= in_process,
        "launched {launched} KiB against {in_process} KiB in one process\n{out}"
    );
    let line = out.lines().find(|l| l.starts_with("peak memory ")).unwrap();
    for name in ["env-server", "agent 0", "agent 1"] {
        assert!(line.contains(name), "{name} is not named: {line}");
    }
    let s: serde_json::Value = serde_json::from_str(&read(&mp.join("summary.json"))).unwrap();
    let recorded = s["peak_rss_kib"].as_f64().unwrap();
    assert!(
        (recorded - launched).abs() <= 0.05 * 1024.0 + 1.0,
        "summary.json has {recorded} KiB, the launcher printed {launched}"
    );
}
