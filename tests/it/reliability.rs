//! A run that cannot be wedged or clobbered: a stopped agent is named within the step deadline
//! and the run stops resumable, with no process or shared memory left; a centralized query to a
//! stopped observer names that observer; a second launch under a live run's id refuses and
//! leaves the live run alone; a dead run's id is cleaned and reused.

use crate::common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::{agent_pid, bin, maal, processes_of, read, run_id, text, wait_exit, wait_for_checkpoint};
use maal_shared::transport::run_files;

fn spawn_launch(id: &str, out: &Path, flags: &[&str]) -> std::process::Child {
    Command::new(bin("maal"))
        .args(["launch", "--quiet", "--run-id", id, "--out", out.to_str().unwrap()])
        .args(flags)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_agent(id: &str, k: usize) -> i32 {
    let t0 = Instant::now();
    loop {
        if let Some(p) = agent_pid(id, k) {
            return p;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "agent {k} of {id} never started");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn signal(pid: i32, sig: i32) {
    // SAFETY: kill(2) on a process of the run under test.
    unsafe {
        libc::kill(pid, sig);
    }
}

#[test]
fn a_stopped_agent_is_named_and_the_run_resumes_to_the_same_episodes() {
    let _serial = common::serial();
    let tmp = tempfile::tempdir().unwrap();
    let (mp, ip) = (tmp.path().join("mp"), tmp.path().join("ip"));
    let id = run_id("stall");
    let flags = ["--episodes", "4000", "--checkpoint-every", "200", "--step-timeout", "2", "--wait", "event"];
    let mut child = spawn_launch(&id, &mp, &flags);
    wait_for_checkpoint(&mp);
    let follower = wait_agent(&id, 1);
    signal(follower, libc::SIGSTOP);
    let (status, took, err) = wait_exit(&mut child, Duration::from_secs(30));
    assert!(!status.success(), "the run stopped with a failure");
    assert!(
        err.contains("agent 1 (follower) has not answered episode") && err.contains("for 2 s: stopped or hung"),
        "{err}"
    );
    assert!(took < Duration::from_secs(15), "named within the deadline and a teardown, took {took:?}");
    assert_eq!(processes_of(&id), 0, "no process of the run is left (the stopped one included)");
    assert!(run_files(&id).is_empty(), "iceoryx2 files left: {:?}", run_files(&id));
    // resumable, and the resumed run has the uninterrupted run's episodes
    let o = maal(&["launch", "--quiet", "--run-id", &id, "--wait", "event", "--resume", mp.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let o =
        maal(&["train", "--quiet", "--out", ip.to_str().unwrap(), "--episodes", "4000", "--checkpoint-every", "200"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(read(&mp.join("metrics.csv")), read(&ip.join("metrics.csv")));
}

#[test]
fn a_centralized_query_to_a_stopped_observer_names_it() {
    let _serial = common::serial();
    let tmp = tempfile::tempdir().unwrap();
    // SIGSTOP lands where it lands: usually while the leader waits for the follower's belief
    // (the leader names it after half the step deadline), sometimes after the follower has
    // answered and before it sent its action (then the env-server names it). Both name the
    // follower; the query path must show at least once in a few tries.
    let mut named_by_query = false;
    for attempt in 0..4 {
        let id = run_id(&format!("qstall{attempt}"));
        let out = tmp.path().join(format!("mp{attempt}"));
        let flags = ["--episodes", "100000", "--pi", "centralized", "--step-timeout", "2", "--wait", "event"];
        let mut child = spawn_launch(&id, &out, &flags);
        let follower = wait_agent(&id, 1);
        // let it run, then stop the observer the leader asks every step
        std::thread::sleep(Duration::from_millis(500 + 97 * attempt));
        signal(follower, libc::SIGSTOP);
        let (status, _, err) = wait_exit(&mut child, Duration::from_secs(30));
        assert!(!status.success());
        assert_eq!(processes_of(&id), 0, "no process of the run is left");
        assert!(run_files(&id).is_empty());
        if err.contains("for agent 1's belief at episode") && err.contains("agent 1 stopped or hung") {
            named_by_query = true;
            break;
        }
        assert!(
            err.contains("agent 1 (follower) has not answered episode") && err.contains("stopped or hung"),
            "the stopped follower is named either way: {err}"
        );
    }
    assert!(named_by_query, "the leader's query never named the stopped observer in 4 tries");
}

#[test]
fn a_live_run_id_is_refused_and_a_dead_one_reused() {
    let _serial = common::serial();
    let tmp = tempfile::tempdir().unwrap();
    let id = run_id("same");
    let (first, second, solo) = (tmp.path().join("first"), tmp.path().join("second"), tmp.path().join("solo"));
    let flags = ["--episodes", "5000", "--wait", "event"];
    let mut child = spawn_launch(&id, &first, &flags);
    wait_agent(&id, 1);
    let o = maal(&["launch", "--quiet", "--run-id", &id, "--out", second.to_str().unwrap(), "--episodes", "5000"]);
    let t = text(&o);
    assert!(!o.status.success());
    assert!(t.contains(&format!("run id {id} belongs to a live run")) && t.contains(first.to_str().unwrap()), "{t}");
    assert!(t.contains(&format!("process {}", child.id())), "names the live run's launcher: {t}");
    assert!(!second.exists(), "the refused launch wrote nothing");
    let (status, _, err) = wait_exit(&mut child, Duration::from_secs(120));
    assert!(status.success(), "the live run was not disturbed: {err}");
    let o = maal(&["train", "--quiet", "--out", solo.to_str().unwrap(), "--episodes", "5000"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(read(&first.join("metrics.csv")), read(&solo.join("metrics.csv")), "byte-identical to a solo run");

    // a run killed outright (launcher and every process) leaves a stale id: cleaned and reused
    let killed = tmp.path().join("killed");
    let mut child = spawn_launch(&id, &killed, &flags);
    let follower = wait_agent(&id, 1);
    let leader = wait_agent(&id, 0);
    // once the lockstep runs (before it, the env-server waits out its connect timeout)
    let t0 = Instant::now();
    while !std::fs::read_to_string(killed.join("metrics.csv")).is_ok_and(|t| t.lines().count() > 2) {
        assert!(t0.elapsed() < Duration::from_secs(30), "the run never started");
        std::thread::sleep(Duration::from_millis(5));
    }
    signal(child.id() as i32, libc::SIGKILL);
    for p in [follower, leader] {
        signal(p, libc::SIGKILL);
    }
    let _ = child.wait();
    // the env-server notices its agents are gone and exits by itself
    let t0 = Instant::now();
    while processes_of(&id) > 0 {
        assert!(t0.elapsed() < Duration::from_secs(20), "the env-server of the killed run is still up");
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = maal(&["launch", "--quiet", "--run-id", &id, "--out", second.to_str().unwrap(), "--episodes", "500"]);
    assert!(o.status.success(), "the stale id is reused: {}", text(&o));
    assert!(run_files(&id).is_empty());
}

#[test]
fn a_full_disk_is_named_and_the_run_resumes_once_there_is_space() {
    use std::os::unix::process::CommandExt as _;
    let tmp = tempfile::tempdir().unwrap();
    let (run, whole) = (tmp.path().join("run"), tmp.path().join("whole"));
    let flags = ["--episodes", "20000", "--checkpoint-every", "2000", "--quiet"];
    // files of the run may not grow past 2 MB, as on a full disk (root ignores a read-only
    // folder, and a tmpfs needs a mount): writes past it fail with EFBIG, SIGXFSZ ignored
    let mut cmd = Command::new(bin("maal"));
    cmd.args(["train", "--out", run.to_str().unwrap()]).args(flags);
    // SAFETY: async-signal-safe calls only, between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            let lim = libc::rlimit { rlim_cur: 2 << 20, rlim_max: 2 << 20 };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let o = cmd.output().unwrap();
    let t = text(&o);
    assert!(!o.status.success(), "the run stops: {t}");
    assert!(t.contains(&run.join("metrics.csv").display().to_string()), "the error names the file: {t}");
    assert!(!t.contains("panicked"), "{t}");
    // the completed episodes are kept; a half row after the checkpoint is not one of them
    let o = maal(&["train", "--resume", run.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "resumes once there is space: {}", text(&o));
    let o = maal(&[
        "train",
        "--out",
        whole.to_str().unwrap(),
        "--episodes",
        "20000",
        "--checkpoint-every",
        "2000",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(read(&run.join("metrics.csv")), read(&whole.join("metrics.csv")));
}
