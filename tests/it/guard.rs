//! The guard of the runtime reshape (issue 7) and of the agents' reshape (issue 28): `metrics.csv`
//! (and `eval.csv`) of a fixed set of configurations (the tabular maze; DQN on the maze; the
//! scripted, DQN, DDPG+LSTM and TD3 MAAL agents of Simple Navigation; CartPole and Pendulum;
//! four baselines), recorded with the build before the reshape (`tests/fixtures/guard/`, made by
//! `tools/make_guard_fixtures.sh`), must come out byte for byte the same in process and across
//! processes. A commit that changes learning on purpose regenerates them and says why.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use crate::common::bin;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// (name, flags) of every line of the manifest.
fn manifest() -> Vec<(String, Vec<String>)> {
    let text = std::fs::read_to_string(root().join("tests/fixtures/guard/MANIFEST")).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let mut w = l.split_whitespace().map(String::from);
            (w.next().unwrap(), w.collect())
        })
        .collect()
}

/// `metrics.csv` of the run, then `eval.csv` where it wrote one.
fn run(sub: &[&str], name: &str, flags: &[String], out: &Path) -> String {
    let o = Command::new(bin("maal"))
        .args(sub)
        .args(["--quiet", "--out", out.to_str().unwrap()])
        .args(flags)
        .current_dir(root())
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(o.status.success(), "{name}: {}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let eval = std::fs::read_to_string(out.join("eval.csv")).unwrap_or_default();
    std::fs::read_to_string(out.join("metrics.csv")).unwrap() + &eval
}

/// The fixture's `metrics.csv`, then its `eval.csv` where the run writes one.
fn expected(name: &str) -> String {
    let dir = root().join("tests/fixtures/guard");
    let eval = std::fs::read_to_string(dir.join(format!("{name}.eval.csv"))).unwrap_or_default();
    std::fs::read_to_string(dir.join(format!("{name}.csv"))).unwrap() + &eval
}

fn first_difference(a: &str, b: &str) -> String {
    match a.lines().zip(b.lines()).enumerate().find(|(_, (x, y))| x != y) {
        Some((i, (x, y))) => format!("line {}:\n  got      {x}\n  expected {y}", i + 1),
        None => format!("lengths differ: {} vs {} lines", a.lines().count(), b.lines().count()),
    }
}

#[test]
fn every_run_in_process_equals_its_fixture() {
    let tmp = tempfile::tempdir().unwrap();
    let all = manifest();
    assert!(all.len() >= 25, "the manifest lists {} fixtures", all.len());
    for (name, flags) in &all {
        let got = run(&["train"], name, flags, &tmp.path().join(name));
        let want = expected(name);
        assert!(got == want, "{name}: {}", first_difference(&got, &want));
    }
}

#[test]
fn maal_agents_across_processes_equal_their_fixtures() {
    let _serial = crate::common::serial();
    let tmp = tempfile::tempdir().unwrap();
    // the maze: one per P^i mode, with one and two followers; Simple Navigation: a neural and
    // a scripted team
    for name in ["ql-maal-c-k2-s1", "ql-maal-om-k1-s0", "ql-maal-ai-k2-s0", "nav-dqn-maal-c-s0", "nav-scripted-om-s1"] {
        let (_, flags) = manifest().into_iter().find(|(n, _)| n == name).unwrap();
        let id = format!("g{}-{name}", std::process::id());
        let got = run(&["launch", "--run-id", &id], name, &flags, &tmp.path().join(name));
        let want = expected(name);
        assert!(got == want, "{name} across processes: {}", first_difference(&got, &want));
    }
}
