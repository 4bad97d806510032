//! Simple Navigation end to end: scripted agents in process and across processes (the same
//! `metrics.csv`, byte for byte), information hygiene of the observation chain, a killed agent
//! named and resumed, and the legibility effect the domain must show.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::*;
use maal_shared::transport::{remove_run_files, RunTransport};
use maal_shared::wire::{ActionData, FLAG_SHUTDOWN, NO_GOAL};

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&read(&dir.join("summary.json"))).unwrap()
}

#[test]
fn navigation_across_processes_equals_in_process() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let cont = tmp.path().join("continuous.toml");
    std::fs::write(&cont, "[env]\nkind = \"simple-navigation\"\ncontinuous = true\n").unwrap();
    let cases: [(&str, u64, Vec<&str>); 3] = [
        ("c", 300, vec!["--env", "simple-navigation", "--beta", "0.1", "--pi", "centralized", "--episodes", "300"]),
        (
            "om",
            300,
            vec![
                "--env",
                "simple-navigation",
                "--beta",
                "0.1",
                "--pi",
                "observer-model",
                "--episodes",
                "300",
                "--seed",
                "3",
            ],
        ),
        (
            "cont",
            200,
            vec!["--config", cont.to_str().unwrap(), "--beta", "0.1", "--pi", "centralized", "--episodes", "200"],
        ),
    ];
    for (tag, episodes, flags) in &cases {
        let (mp, ip) = both(tmp.path(), tag, flags);
        let m = read(&mp.join("metrics.csv"));
        assert_eq!(m, read(&ip.join("metrics.csv")), "{tag}: metrics.csv differs across processes");
        // the recognition pairs, then (since issue 26) their predictions by prefix length and
        // each agent's final distance and touch
        let header = m.lines().next().unwrap();
        assert!(m.starts_with("episode,goal,") && header.contains(",correct_agent3_on_agent2,"), "{header}");
        assert!(header.contains(",correct_at10_agent2_on_agent1,") && header.ends_with(",reached_agent3"), "{header}");
        assert_eq!(m.lines().count() as u64, episodes + 1);
        if tag == &"c" || tag == &"cont" {
            // agent1 asks agent2, agent2 asks agent3, at every step; agent3 asks nobody
            let steps = summary(&ip)["all_episodes"]["mean_steps"].as_f64().unwrap();
            let episodes = summary(&ip)["episodes"].as_u64().unwrap();
            let per_run = (steps as u64 + 1) * episodes;
            assert_eq!(stats(&mp, 0)["queries_sent"], per_run);
            assert_eq!(stats(&mp, 1)["queries_sent"], per_run);
            assert_eq!(stats(&mp, 2)["queries_sent"], 0);
            assert_eq!(stats(&mp, 2)["queries_answered"], per_run);
        }
    }
}

#[test]
fn observers_never_see_the_target_before_the_end() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let id = run_id("navhyg");
    let dir = tmp.path().join("run");
    let t = RunTransport::new(&id, 3, "eavesdropper").unwrap();
    let svcs = [t.observations(0).unwrap(), t.observations(1).unwrap(), t.observations(2).unwrap()];
    let subs: Vec<_> = svcs.iter().map(|s| s.subscriber_builder().create().unwrap()).collect();
    let mut child = Command::new(bin("maal"))
        .args(["launch", "--quiet", "--run-id", &id, "--env", "simple-navigation", "--episodes", "100"])
        .args(["--beta", "0.1", "--out", dir.to_str().unwrap()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (mut seen, mut ends, mut leader_with_goal) = ([0u32; 3], 0, 0);
    let t0 = Instant::now();
    loop {
        let mut idle = true;
        for (k, sub) in subs.iter().enumerate() {
            while let Some(o) = sub.receive().unwrap().map(|s| decoded(s.user_header(), s.payload())) {
                idle = false;
                if o.flags & FLAG_SHUTDOWN != 0 {
                    continue;
                }
                seen[k] += 1;
                if k == 0 {
                    leader_with_goal += (o.goal != NO_GOAL) as u32;
                    continue;
                }
                assert_eq!(o.goal, NO_GOAL, "agent{}'s observation carries the target: {o:?}", k + 1);
                if o.done() {
                    ends += 1;
                    assert!(o.revealed_goals[..3].iter().all(|&g| g != NO_GOAL), "the target is revealed at the end");
                } else {
                    assert!(o.revealed_goals.iter().all(|&g| g == NO_GOAL), "target revealed early: {o:?}");
                }
                if k == 2 {
                    // agent3 observes agent2 only: agent1's moves never reach it
                    assert_eq!(o.last_actions[0], ActionData::NONE, "agent3 saw agent1's action");
                }
            }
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
    // The eavesdropper polls beside the run and may miss samples on a slow machine (CI saw
    // about 900 of each agent's observations): it needs enough to have looked, not all of them.
    assert!(seen[1] > 100 && seen[2] > 100 && ends > 0, "saw {seen:?} observations, {ends} ends");
    assert!(leader_with_goal > 100, "the eavesdropper sees the target on agent1's own service");
    assert_eq!(stats(&dir, 1)["foreign_goals_seen"], 0);
    assert_eq!(stats(&dir, 2)["foreign_goals_seen"], 0);
    drop((subs, svcs, t));
    remove_run_files(&id);
}

#[test]
fn a_killed_navigation_agent_is_named_and_the_run_resumes_equal() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let id = run_id("navkill");
    let dir = tmp.path().join("run");
    let flags = ["--env", "simple-navigation", "--beta", "0.1", "--pi", "centralized", "--episodes", "20000"];
    let flags = [&flags[..], &["--checkpoint-every", "200", "--seed", "5"]].concat();
    let mut launcher = Command::new(bin("maal"))
        .args(["launch", "--quiet", "--run-id", &id, "--out", dir.to_str().unwrap()])
        .args(&flags)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let rows = kill_agent_and_check(&mut launcher, &id, &dir, 2, "agent 2 (agent3)");
    assert!((200..20000).contains(&rows), "completed episodes are kept, the run was cut: {rows}");

    let o = maal(&["launch", "--quiet", "--run-id", &format!("{id}-r"), "--resume", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let whole = tmp.path().join("whole");
    let o = maal(&[&["train", "--quiet", "--out", whole.to_str().unwrap()][..], &flags].concat());
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(read(&dir.join("metrics.csv")), read(&whole.join("metrics.csv")));
}

/// The domain must show the paper's effect with scripted agents: the legibility term makes the
/// leader readable (PCR up, PTR down, for the observer of agent1 and at the chain's end).
#[test]
fn legibility_raises_recognition_along_the_chain() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |beta: &str| {
        let out = tmp.path().join(format!("b{beta}"));
        let o = maal(&[
            "train",
            "--quiet",
            "--env",
            "simple-navigation",
            "--beta",
            beta,
            "--pi",
            "observer-model",
            "--episodes",
            "800",
            "--seed",
            "1",
            "--force",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        summary(&out)["all_episodes"].clone()
    };
    let (plain, legible) = (run("0"), run("0.1"));
    let f = |s: &serde_json::Value, k: &str| s[k].as_f64().unwrap();
    let pair = |s: &serde_json::Value, k: &str, i: usize| s[k][i].as_f64().unwrap();
    assert!(f(&legible, "pcr") > f(&plain, "pcr") + 0.2, "PCR {} -> {}", f(&plain, "pcr"), f(&legible, "pcr"));
    assert!(f(&legible, "ptr") < f(&plain, "ptr") - 0.1, "PTR {} -> {}", f(&plain, "ptr"), f(&legible, "ptr"));
    assert!(pair(&legible, "pair_pcr", 0) > pair(&plain, "pair_pcr", 0) + 0.2, "agent2 on agent1");
    assert!(pair(&legible, "pair_pcr", 1) > pair(&plain, "pair_pcr", 1), "agent3 on agent2 (the chain's end)");
    // the same seed gives the same run
    let again = run("0.1");
    assert_eq!(legible, again);
}

#[test]
fn bad_navigation_configs_name_the_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("nav.toml");
    std::fs::write(&p, "[env]\nkind = \"simple-navigation\"\nagent_radius = -1.0\n").unwrap();
    let o = maal(&["train", "--config", p.to_str().unwrap(), "--episodes", "10"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("nav.toml:3: env.agent_radius: must be a positive number"), "{}", text(&o));
    let o = maal(&["train", "--env", "simple-navigation", "--method", "ql", "--episodes", "10"]);
    assert!(!o.status.success() && text(&o).contains("tabular"), "{}", text(&o));
    let o = maal(&["train", "--env", "simple-navigation", "--pi", "action-inference", "--episodes", "10"]);
    assert!(!o.status.success() && text(&o).contains("action-inference"), "{}", text(&o));
}

#[test]
fn render_reproduces_an_episode_and_draws_it() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let o = maal(&[
        "train",
        "--quiet",
        "--env",
        "simple-navigation",
        "--beta",
        "0.1",
        "--episodes",
        "60",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let out = tmp.path().join("beta0.1_ep");
    let o =
        maal(&["render", "--run", run.to_str().unwrap(), "--episode", "41", "--gif", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let svg = read(&tmp.path().join("beta0.1_ep.svg"));
    assert!(
        svg.starts_with("<svg") && svg.contains("episode 41") && svg.contains("(target)"),
        "{}",
        &svg[..200.min(svg.len())]
    );
    let png = std::fs::read(tmp.path().join("beta0.1_ep.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let gif = std::fs::read(tmp.path().join("beta0.1_ep.gif")).unwrap();
    assert_eq!(&gif[..6], b"GIF89a");
    // the picture is of the trained episode: its returns are checked against metrics.csv
    let ep = maal::render_navigation::reproduce(&run, 41).unwrap();
    let row = &maal_shared::rundir::read_metrics(&run.join("metrics.csv")).unwrap()[41];
    assert_eq!(ep.returns, row.returns);
    let steps = maal_shared::config::NAVIGATION_MAX_STEPS as usize;
    assert_eq!(ep.positions.len(), steps + 1);
    for (k, &(_, _, from)) in ep.recognised_from.iter().enumerate() {
        let p = row.pairs[k];
        assert_eq!(from, p.correct.then(|| (p.ptr * steps as f64).round() as usize), "pair {k}: {p:?}");
    }
    let o = maal(&["render", "--run", run.to_str().unwrap(), "--episode", "60"]);
    assert!(!o.status.success() && text(&o).contains("has 60 episodes"), "{}", text(&o));
}
