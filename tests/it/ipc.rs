//! Cross-process tests: they spawn the real `maal launch`, `env-server` and `agent` binaries
//! (built by `cargo test --workspace`) and check equivalence with the in-process runner,
//! isolation of parallel runs, information hygiene, rejection of bad messages, and faults.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::*;

use maal_shared::transport::{remove_run_files, run_files, RunTransport};
use maal_shared::wire::{
    decode_spec, encode_step, step_len, ActionData, AgentMsg, MessageHeader, StepReport, WireBelief, FLAG_SHUTDOWN,
    NO_GOAL,
};

#[test]
fn multi_process_runs_equal_in_process_runs() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    for (tag, pi, k) in [
        ("c1", "centralized", "1"),
        ("o1", "observer-model", "1"),
        ("c2", "centralized", "2"),
        ("a2", "action-inference", "2"),
        ("c4", "centralized", "4"),
    ] {
        let (mp, ip) = both(
            tmp.path(),
            tag,
            &[
                "--episodes",
                "400",
                "--seed",
                "4",
                "--pi",
                pi,
                "--followers",
                k,
                "--checkpoint-every",
                "200",
                "--eval-every",
                "150",
                "--eval-episodes",
                "6",
            ],
        );
        assert_eq!(read(&mp.join("metrics.csv")), read(&ip.join("metrics.csv")), "{tag}: metrics.csv differs");
        // greedy evaluation blocks after 150, 300 and 400 episodes, the same across processes
        let eval = read(&mp.join("eval.csv"));
        assert_eq!(eval.lines().count(), 1 + 3 * 6, "{tag}");
        assert_eq!(eval, read(&ip.join("eval.csv")), "{tag}: eval.csv differs");
        for agent in 0..=k.parse::<usize>().unwrap() {
            let ck = format!("checkpoints/ep-{:010}/agent-{agent}.bin", 400);
            assert_eq!(
                std::fs::read(mp.join(&ck)).unwrap(),
                std::fs::read(ip.join(&ck)).unwrap(),
                "{tag}: {ck} differs"
            );
        }
        let leader = stats(&mp, 0);
        let observers = k.parse::<u64>().unwrap();
        if pi == "centralized" {
            // one question to every observer at every step
            assert_eq!(
                leader["queries_sent"].as_u64().unwrap(),
                leader["observations"].as_u64().unwrap() * observers,
                "{tag}"
            );
            let answered: u64 =
                (1..=observers as usize).map(|j| stats(&mp, j)["queries_answered"].as_u64().unwrap()).sum();
            assert_eq!(answered, leader["queries_sent"].as_u64().unwrap(), "{tag}");
        } else {
            for j in 0..=observers as usize {
                assert_eq!(stats(&mp, j)["queries_sent"], 0, "{tag}: decentralized modes send no query");
                assert_eq!(stats(&mp, j)["queries_answered"], 0, "{tag}");
            }
        }
    }
}

/// `maal bench ipc`'s raw baseline: a bare lockstep of the real shape (env + one process per
/// agent, the run's services and payload lengths) times every step, with and without the
/// centralized query, in both wait strategies, and leaves no process or file behind.
#[test]
fn the_raw_lockstep_baseline_runs_every_step_and_cleans_up() {
    use maal::bench_raw::{run_env, RawCase};
    use maal_shared::transport::WaitStrategy;
    let _serial = serial();
    let config = maal_shared::config::TrainConfig { followers: Some(2), ..Default::default() };
    let spec = maal_env_server::domains::build(&config).unwrap().spec().clone();
    let layout = maal_shared::wire::WireLayout::of(&spec);
    for (wait, query) in [(WaitStrategy::Yield, false), (WaitStrategy::Yield, true), (WaitStrategy::Event, true)] {
        let id = run_id(&format!("raw-{}-{query}", wait.name()));
        let case = RawCase { layout: layout.clone(), wait, query, steps: 500, work_ns: 0 };
        let l = run_env(&case, &id, &bin("maal")).unwrap();
        assert_eq!(l.samples, 500, "{wait:?} {query}");
        assert!(l.median > 0.0 && l.p99 >= l.median, "{l:?}");
        assert!(run_files(&id).is_empty(), "iceoryx2 files of {id} left: {:?}", run_files(&id));
        assert_eq!(processes_of(&id), 0, "raw agents of {id} still running");
    }
    // --raw-work-ns: every agent spins that long before it answers, so no step is shorter
    let id = run_id("raw-work");
    let case = RawCase { layout, wait: WaitStrategy::Yield, query: false, steps: 200, work_ns: 50_000 };
    let l = run_env(&case, &id, &bin("maal")).unwrap();
    assert!(l.median >= 50.0, "{l:?}");
    assert!(run_files(&id).is_empty() && processes_of(&id) == 0);
}

/// `maal bench ipc --rows R --repeat N`: only the rows named, each raw and maal pair N times
/// and the median of the ratios; a pattern that names no row is refused with the row names.
#[test]
fn the_ipc_bench_runs_the_rows_asked_for_as_often_as_asked() {
    let _serial = serial();
    let o = std::process::Command::new(bin("maal"))
        .args(["bench", "ipc", "--rows", "maze 1 observer-model yield", "--repeat", "2"])
        .env("MAAL_SMOKE_EPISODES", "20")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));
    let rows: Vec<&str> = text.lines().filter(|l| l.starts_with("maze")).collect();
    assert_eq!(rows.len(), 3, "two pairs and their median:\n{text}");
    assert!(rows[..2].iter().all(|l| l.contains("observer-model  yield") && l.ends_with('x')), "{text}");
    assert!(rows[2].contains("median of 2 pairs: med x"), "{text}");
    assert!(!text.contains("centralized") && !text.contains("default launch"), "{text}");
    let o = std::process::Command::new(bin("maal")).args(["bench", "ipc", "--rows", "maze 9"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("matches no row") && err.contains("nav 2 observer-model event"),
        "{err}"
    );
    let o = std::process::Command::new(bin("maal")).args(["bench", "--repeat", "2"]).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("bench ipc"));
}

/// Without `--quiet`, the launch prints the run's summary once (the launcher's, not the
/// env-server's too).
#[test]
fn a_launch_prints_its_summary_once() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let id = run_id("once");
    let out = tmp.path().join("r");
    let o = maal(&["launch", "--run-id", &id, "--episodes", "30", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(stdout.matches("wall time").count(), 1, "{stdout}");
    assert_eq!(stdout.matches("last 3 episodes").count(), 1, "{stdout}");
    // what to do next: a look at the run, and the same launch with the other P^i mode
    assert!(stdout.contains(&format!("maal show --run {}", out.display())), "{stdout}");
    assert!(
        stdout.contains(&format!(
            "maal launch --episodes 30 --pi centralized --out {}-centralized  (the same run with P^i centralized)",
            out.display()
        )),
        "{stdout}"
    );
}

#[test]
fn two_runs_at_once_do_not_see_each_other() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let go = |tag: &'static str, seed: &'static str| {
        let dir = tmp.path().join(tag);
        let id = run_id(tag);
        std::thread::spawn(move || {
            let o = maal(&[
                "launch",
                "--quiet",
                "--run-id",
                &id,
                "--episodes",
                "300",
                "--seed",
                seed,
                "--pi",
                "centralized",
                "--out",
                dir.to_str().unwrap(),
            ]);
            (o.status.success(), text(&o), dir)
        })
    };
    let (a, b) = (go("iso-a", "1"), go("iso-b", "2"));
    for (h, seed) in [(a, "1"), (b, "2")] {
        let (ok, msg, dir) = h.join().unwrap();
        assert!(ok, "{msg}");
        let solo = tmp.path().join(format!("solo-{seed}"));
        let o = maal(&[
            "train",
            "--quiet",
            "--episodes",
            "300",
            "--seed",
            seed,
            "--pi",
            "centralized",
            "--out",
            solo.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        assert_eq!(read(&dir.join("metrics.csv")), read(&solo.join("metrics.csv")), "seed {seed}");
    }
}

#[test]
fn a_follower_never_receives_the_leaders_goal_before_the_episode_ends() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let id = run_id("hygiene");
    let dir = tmp.path().join("run");
    // eavesdrop on both observation services from this process
    let t = RunTransport::new(&id, 2, "eavesdropper").unwrap();
    let (s0, s1) = (t.observations(0).unwrap(), t.observations(1).unwrap());
    let (leader_sub, follower_sub) =
        (s0.subscriber_builder().create().unwrap(), s1.subscriber_builder().create().unwrap());
    let mut child = Command::new(bin("maal"))
        .args(["launch", "--quiet", "--run-id", &id, "--episodes", "200", "--out", dir.to_str().unwrap()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (mut follower_seen, mut leader_with_goal, mut ends) = (0, 0, 0);
    let t0 = Instant::now();
    loop {
        let mut idle = true;
        while let Some(o) = follower_sub.receive().unwrap().map(|s| decoded(s.user_header(), s.payload())) {
            idle = false;
            follower_seen += 1;
            assert_eq!(o.goal, NO_GOAL, "the follower's observation carries a goal: {o:?}");
            if o.done() {
                ends += 1;
                assert_ne!(o.revealed_goals[0], NO_GOAL, "the goal is revealed at the end");
            } else if o.flags & FLAG_SHUTDOWN == 0 {
                assert!(o.revealed_goals.iter().all(|&g| g == NO_GOAL), "goal revealed before the end: {o:?}");
            }
        }
        while let Some(o) = leader_sub.receive().unwrap().map(|s| decoded(s.user_header(), s.payload())) {
            idle = false;
            leader_with_goal += (o.goal != NO_GOAL) as u32;
        }
        if idle {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "run did not finish");
    }
    let (status, _, err) = wait_exit(&mut child, Duration::from_secs(10));
    assert!(status.success(), "{err}");
    assert!(follower_seen > 100 && ends > 0, "saw {follower_seen} follower observations, {ends} episode ends");
    assert!(leader_with_goal > 0, "the eavesdropper sees the leader's goal on the leader's own service");
    assert_eq!(stats(&dir, 1)["foreign_goals_seen"], 0);
    drop((leader_sub, follower_sub, s0, s1, t));
    remove_run_files(&id);
}

/// An env-server alone, with this test process playing both agents.
struct Rogue {
    id: String,
    env: Child,
    _dir: tempfile::TempDir,
}

impl Rogue {
    fn start(tag: &str) -> Rogue {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("config.toml"), "episodes = 5\n").unwrap();
        let id = run_id(tag);
        let env = Command::new(bin("env-server"))
            .args(["--run-id", &id, "--run-dir", dir.path().to_str().unwrap(), "--quiet", "--connect-timeout", "20"])
            .stdin(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        Rogue { id, env, _dir: dir }
    }

    /// Join as both agents, take observation 0, send `act`, and return the env-server's error.
    fn play(mut self, act: Play) -> String {
        let t = RunTransport::new(&self.id, 2, "rogue").unwrap();
        let steps = t.steps().unwrap();
        let (o0, o1) = (t.observations(0).unwrap(), t.observations(1).unwrap());
        let subs = [o0.subscriber_builder().create().unwrap(), o1.subscriber_builder().create().unwrap()];
        // the env-server announced its domain, as every agent reads it at connect
        let spec_sub = t.spec().unwrap().subscriber_builder().create().unwrap();
        let t0 = Instant::now();
        let spec = loop {
            if let Some(s) = spec_sub.receive().unwrap() {
                break decode_spec(s.payload()).unwrap();
            }
            assert!(t0.elapsed() < Duration::from_secs(20), "no spec from the env-server");
            std::thread::sleep(Duration::from_millis(1));
        };
        assert_eq!((spec.domain.as_str(), spec.n_agents(), spec.n_goals()), ("maze", 2, 4));
        assert!(spec.goal_values.as_ref().is_some_and(|g| g.is_consistent()), "the maze's goal table");
        drop(spec_sub);
        // one publisher per agent it pretends to be, as real agents would have
        let p = steps.publisher_builder().initial_max_slice_len(64).create().unwrap();
        let _second = steps.publisher_builder().initial_max_slice_len(64).create().unwrap();
        let t0 = Instant::now();
        for s in &subs {
            while s.receive().unwrap().is_none() {
                assert!(t0.elapsed() < Duration::from_secs(20), "no observation from the env-server");
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        act(&|m, payload| {
            let mut full = vec![0.0; step_len(&m.action, &m.report, 4)];
            let h = encode_step(m.header, &m.action, &m.report, 4, &mut full);
            let body = payload.unwrap_or(&full);
            let mut s = p.loan_slice(body.len()).unwrap();
            s.payload_mut().copy_from_slice(body);
            *s.user_header_mut() = h;
            let _ = s.send();
        });
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = self.env.try_wait().unwrap() {
                break s;
            }
            assert!(t0.elapsed() < Duration::from_secs(20), "the env-server accepted the bad message");
            std::thread::sleep(Duration::from_millis(5));
        };
        let mut err = String::new();
        std::io::Read::read_to_string(self.env.stderr.as_mut().unwrap(), &mut err).unwrap();
        assert!(!status.success(), "{err}");
        drop((subs, o0, o1, p, _second, steps, t));
        remove_run_files(&self.id);
        err
    }
}

/// What the rogue does once it has observation 0: send step messages, each with the header
/// `AgentMsg` gives and, when given, a payload of its own instead of the one it gives.
type Play = Box<dyn FnOnce(&dyn Fn(AgentMsg, Option<&[f64]>))>;

/// Agent `agent`'s step message: action `a` and a report carrying `belief`.
fn message(agent: u32, episode: u64, step: u32, a: usize, belief: WireBelief) -> AgentMsg {
    let header = MessageHeader { episode, step, agent };
    let mut r = StepReport::empty(agent as usize);
    r.header = header;
    if agent == 1 {
        r.beliefs[0] = belief;
    } else {
        r.estimate = belief;
    }
    AgentMsg { header, action: ActionData::discrete(a), report: r }
}

#[test]
fn bad_messages_are_rejected_naming_the_sender() {
    let _serial = serial();
    let uniform = WireBelief { n_goals: 4, valid: 1, probs: [0.25, 0.25, 0.25, 0.25, 0.0, 0.0, 0.0, 0.0] };
    let absent = WireBelief::ABSENT;
    let mut cases: Vec<(&str, Play, &str)> = vec![
        (
            "step",
            Box::new(move |m| m(message(0, 0, 3, 0, absent), None)),
            "message from agent 0 (leader) for episode 0 step 3, expected episode 0 step 0",
        ),
        (
            "episode",
            Box::new(move |m| m(message(1, 5, 0, 0, absent), None)),
            "message from agent 1 (follower) for episode 5 step 0",
        ),
        ("unknown", Box::new(move |m| m(message(9, 0, 0, 0, absent), None)), "message from unknown agent id 9"),
        (
            "range",
            Box::new(move |m| m(message(1, 0, 0, 7, absent), None)),
            "agent 1 (follower) sent action Some(7), outside 0..5",
        ),
        (
            "twice",
            Box::new(move |m| {
                m(message(0, 0, 0, 4, uniform), None);
                m(message(0, 0, 0, 4, uniform), None);
            }),
            "agent 0 (leader) sent a second message for this step",
        ),
        (
            "nan",
            Box::new(move |m| {
                m(message(0, 0, 0, 4, uniform), None);
                let mut b = uniform;
                b.probs[0] = f64::NAN;
                m(message(1, 0, 0, 4, b), None);
            }),
            "report from agent 1 (follower): belief about agent 0: belief entry 0 is NaN",
        ),
        (
            "sum",
            Box::new(move |m| {
                let mut b = uniform;
                b.probs[0] = 0.55;
                m(message(0, 0, 0, 4, b), None);
                m(message(1, 0, 0, 4, uniform), None);
            }),
            "report from agent 0 (leader): estimate: belief sums to 1.3",
        ),
    ];
    cases.push((
        "short",
        // a follower's report announces a belief (bit 0) but its payload holds 2 of 4 values
        Box::new(move |m| {
            m(message(0, 0, 0, 4, absent), None);
            m(message(1, 0, 0, 4, uniform), Some(&[0.5, 0.5]));
        }),
        "agent 1 (follower) sent a malformed message: payload of 2 values, the header says 4",
    ));
    for (tag, act, want) in cases {
        let err = Rogue::start(tag).play(act);
        assert!(err.contains(want), "{tag}: expected {want:?} in {err:?}");
    }
}

fn launch_child(id: &str, dir: &Path) -> Child {
    Command::new(bin("maal"))
        .args([
            "launch",
            "--quiet",
            "--run-id",
            id,
            "--episodes",
            "6000",
            "--checkpoint-every",
            "500",
            "--seed",
            "9",
            "--out",
            dir.to_str().unwrap(),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn a_killed_agent_is_noticed_named_cleaned_up_and_the_run_resumes_equal() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let id = run_id("kill");
    let dir = tmp.path().join("run");
    let mut launcher = launch_child(&id, &dir);
    let rows = kill_agent_and_check(&mut launcher, &id, &dir, 1, "agent 1 (follower)");
    assert!(rows >= 500, "completed episodes are kept: {rows}");

    let o = maal(&["launch", "--quiet", "--run-id", &format!("{id}-r"), "--resume", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let whole = tmp.path().join("whole");
    let o = maal(&[
        "train",
        "--quiet",
        "--episodes",
        "6000",
        "--checkpoint-every",
        "500",
        "--seed",
        "9",
        "--out",
        whole.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(read(&dir.join("metrics.csv")), read(&whole.join("metrics.csv")));
}

#[test]
fn sigterm_and_ctrl_c_stop_every_process_cleanly() {
    let _serial = serial();
    for (tag, sig) in [("term", libc::SIGTERM), ("int", libc::SIGINT)] {
        let tmp = tempfile::tempdir().unwrap();
        let id = run_id(tag);
        let dir = tmp.path().join("run");
        let mut launcher = launch_child(&id, &dir);
        wait_for_checkpoint(&dir);
        // SAFETY: our own child.
        unsafe { libc::kill(launcher.id() as i32, sig) };
        let (status, _, err) = wait_exit(&mut launcher, Duration::from_secs(30));
        assert!(!status.success() && err.contains("interrupted"), "{tag}: {err}");
        assert!(err.contains("--resume"), "{tag}: says how to continue: {err}");
        assert_eq!(processes_of(&id), 0, "{tag}: every process stopped");
        assert!(run_files(&id).is_empty(), "{tag}: left behind: {:?}", run_files(&id));
    }
}

#[test]
fn event_waiting_gives_the_same_run() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let (mp, ip) = (tmp.path().join("mp"), tmp.path().join("ip"));
    let id = run_id("event");
    let flags = ["--episodes", "200", "--seed", "2", "--pi", "centralized"];
    let o = maal(
        &[&["launch", "--quiet", "--wait", "event", "--run-id", &id, "--out", mp.to_str().unwrap()][..], &flags]
            .concat(),
    );
    assert!(o.status.success(), "{}", text(&o));
    let o = maal(&[&["train", "--quiet", "--out", ip.to_str().unwrap()][..], &flags].concat());
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(read(&mp.join("metrics.csv")), read(&ip.join("metrics.csv")));
    assert!(run_files(&id).is_empty());
}

#[test]
fn the_env_server_names_agents_that_never_connect() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("config.toml"), "episodes = 5\n").unwrap();
    let id = run_id("lonely");
    let o = Command::new(bin("env-server"))
        .args(["--run-id", &id, "--run-dir", dir.path().to_str().unwrap(), "--quiet", "--connect-timeout", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("agents not connected after 1 s: 0 (leader), 1 (follower)"), "{err}");
    remove_run_files(&id);
    assert!(run_files(&id).is_empty());
}
