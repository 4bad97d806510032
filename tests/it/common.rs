//! Helpers of the end-to-end tests (most of all the cross-process ones, `ipc`, `navigation`): the real binaries, run ids,
//! and the processes of a run.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use maal_shared::transport::run_files;

/// The tests here start many busy processes each; they take turns so that a 2-core machine runs
/// one scenario at a time (the isolation test still runs two runs at once, on purpose).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

pub fn bin(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_BIN_EXE_maal")).parent().unwrap().join(name);
    assert!(p.exists(), "{} is missing: run the tests with cargo test --workspace", p.display());
    p
}

pub fn run_id(tag: &str) -> String {
    format!("t{}-{tag}", std::process::id())
}

pub fn maal(args: &[&str]) -> Output {
    Command::new(bin("maal")).args(args).stdin(Stdio::null()).output().unwrap()
}

pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

pub fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `maal launch` and `maal train` with the same flags; returns (multi-process dir, in-process dir).
pub fn both(tmp: &Path, tag: &str, flags: &[&str]) -> (PathBuf, PathBuf) {
    let (mp, ip) = (tmp.join(format!("{tag}-mp")), tmp.join(format!("{tag}-ip")));
    let id = run_id(tag);
    let mut a = vec!["launch", "--quiet", "--run-id", &id, "--out", mp.to_str().unwrap()];
    a.extend_from_slice(flags);
    let o = maal(&a);
    assert!(o.status.success(), "{}", text(&o));
    assert!(run_files(&id).is_empty(), "iceoryx2 files of {id} left: {:?}", run_files(&id));
    let mut b = vec!["train", "--quiet", "--out", ip.to_str().unwrap()];
    b.extend_from_slice(flags);
    let o = maal(&b);
    assert!(o.status.success(), "{}", text(&o));
    (mp, ip)
}

pub fn stats(dir: &Path, k: usize) -> serde_json::Value {
    serde_json::from_str(&read(&dir.join(format!("ipc-agent-{k}.json")))).unwrap()
}

pub fn agent_pid(id: &str, k: usize) -> Option<i32> {
    for e in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else { continue };
        let args: Vec<String> = cmd.split(|&b| b == 0).map(|a| String::from_utf8_lossy(a).to_string()).collect();
        let has = |flag: &str, v: &str| args.windows(2).any(|w| w[0] == flag && w[1] == v);
        if args.first().is_some_and(|a| a.ends_with("/agent")) && has("--run-id", id) && has("--id", &k.to_string()) {
            return Some(pid);
        }
    }
    None
}

pub fn processes_of(id: &str) -> usize {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter(|e| {
            std::fs::read(e.path().join("cmdline")).is_ok_and(|c| c.split(|&b| b == 0).any(|a| a == id.as_bytes()))
        })
        .count()
}

pub fn wait_for_checkpoint(dir: &Path) {
    let t0 = Instant::now();
    while !std::fs::read_dir(dir.join("checkpoints"))
        .is_ok_and(|mut d| d.any(|e| e.is_ok_and(|e| e.path().join("env.bin").exists())))
    {
        assert!(t0.elapsed() < Duration::from_secs(60), "no checkpoint appeared");
        std::thread::sleep(Duration::from_millis(5));
    }
}

pub fn wait_exit(child: &mut Child, limit: Duration) -> (std::process::ExitStatus, Duration, String) {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
            return (s, t0.elapsed(), err);
        }
        assert!(t0.elapsed() < limit, "the launcher did not exit");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A received observation sample, decoded (an eavesdropper's view of the wire).
pub fn decoded(h: &maal_shared::wire::ObsHeader, payload: &[f32]) -> maal_shared::wire::Observation {
    let mut o = maal_shared::wire::Observation::default();
    o.decode(h, payload).expect("a well-formed observation");
    o
}

/// Once the launched run `id` (writing `dir`) has a checkpoint, SIGKILL its agent `k` and check
/// that the launcher fails naming it (`named`, as the launcher's errors name agents: "agent 1
/// (follower)") within 5 s and leaves no process or iceoryx2 file. Returns the episodes kept in
/// metrics.csv.
pub fn kill_agent_and_check(launcher: &mut Child, id: &str, dir: &Path, k: usize, named: &str) -> usize {
    wait_for_checkpoint(dir);
    let pid = agent_pid(id, k).unwrap_or_else(|| panic!("agent {k}'s process"));
    // SAFETY: a process of the calling test's own run.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let (status, took, err) = wait_exit(launcher, Duration::from_secs(30));
    assert!(!status.success(), "{err}");
    assert!(err.contains(&format!("{named} died")), "{err}");
    assert!(took < Duration::from_secs(5), "noticed after {took:?}");
    assert_eq!(processes_of(id), 0, "every process of the run stopped");
    assert!(run_files(id).is_empty(), "left behind: {:?}", run_files(id));
    read(&dir.join("metrics.csv")).lines().count() - 1
}
