//! In-process training end to end: learning on a maze whose optimum is known, determinism,
//! resume equality, and the CLI's errors on bad input.

use std::path::Path;
use std::process::Command;

use maal::runner::train_in_process;
use maal_env_server::session::SessionOptions;
use maal_shared::config::{Method, PiMode, TrainConfig};

fn tiny(method: Method, beta: f64, pi: PiMode, episodes: u64) -> TrainConfig {
    TrainConfig {
        beta,
        pi,
        episodes,
        seed: 3,
        maze: Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny.maze")),
        checkpoint_every: 500,
        ..TrainConfig::for_method(method)
    }
}

fn quiet() -> SessionOptions {
    SessionOptions { quiet: true, ..Default::default() }
}

/// Tiny maze `#AFLB#`. The follower cannot know the goal at t = 0, and stepping left onto A
/// fails when the goal is B, so no team finishes both goals in 2 steps (the oracle time).
/// The optimum takes 2.5 steps on average: either the follower waits one step for the leader's
/// first move (A in 2, B in 3), or it steps right at once, which is safe (B in 2, A in 3).
#[test]
fn learners_reach_the_known_optimum_on_the_tiny_maze() {
    for (method, beta) in [(Method::QlMaal, 0.01), (Method::SarsaMaal, 0.01), (Method::Ql, 0.0), (Method::Iql, 0.0)] {
        let dir = tempfile::tempdir().unwrap();
        let c = TrainConfig { eval_every: 20_000, ..tiny(method, beta, PiMode::ObserverModel, 20_000) };
        let s = train_in_process(&c, dir.path(), &quiet()).unwrap();
        // the last 10% of episodes (epsilon 0.01) behave optimally up to exploration noise
        let w = &s.last_window;
        assert!(w.success_rate > 0.97, "{method:?}: {w:?}");
        // independent learners settle on a convention: the 2.5-step optimum, or the follower
        // waiting for the leader's first move whatever the goal (3 steps); greedy, exactly so
        let greedy = &s.eval.as_ref().expect("evaluated at the end").window;
        assert!(greedy.success_rate == 1.0 && greedy.mean_steps <= 3.0, "{method:?}: greedy {greedy:?}");
        // and with exploration (two agents, epsilon 0.01 each, on 3 steps) a little above
        let bound = 3.2;
        assert!(w.mean_steps < bound, "{method:?}: mean team time {} (optimum 2.5)", w.mean_steps);
        assert!(w.pcr > 0.99, "{method:?}: the follower recognises the goal by the end: {w:?}");
        let (_, trajs) = maal::show::greedy_trajectories(dir.path()).unwrap();
        assert!(trajs.iter().all(|t| t.success), "{method:?}: greedy rollouts succeed for both goals");
    }
}

#[test]
fn same_seed_same_metrics_other_seed_other_metrics() {
    let run = |seed: u64, pi: PiMode| {
        let dir = tempfile::tempdir().unwrap();
        let mut c = TrainConfig { episodes: 1500, checkpoint_every: 1000, seed, pi, ..Default::default() };
        c.learner.epsilon_decay_fraction = 0.3;
        train_in_process(&c, dir.path(), &quiet()).unwrap();
        std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap()
    };
    for pi in PiMode::ALL {
        let a = run(5, pi);
        assert_eq!(a.lines().count(), 1501);
        assert_eq!(a, run(5, pi), "{pi:?}");
        assert_ne!(a, run(6, pi), "{pi:?}");
    }
}

#[test]
fn resumed_run_equals_uninterrupted_run() {
    for pi in [PiMode::Centralized, PiMode::ActionInference] {
        let c = TrainConfig {
            episodes: 2000,
            checkpoint_every: 500,
            seed: 11,
            pi,
            ..TrainConfig::for_method(Method::SarsaMaal)
        };
        let whole = tempfile::tempdir().unwrap();
        let full = train_in_process(&c, whole.path(), &quiet()).unwrap();
        let part = tempfile::tempdir().unwrap();
        // interrupted 130 episodes after the checkpoint at 1000: those rows must be redone
        train_in_process(
            &c,
            part.path(),
            &SessionOptions { quiet: true, stop_after: Some(1130), ..Default::default() },
        )
        .unwrap();
        let cut = std::fs::read_to_string(part.path().join("metrics.csv")).unwrap();
        assert_eq!(cut.lines().count(), 1131);
        // a kill can leave half a row behind; resuming must not trip over it
        use std::io::Write as _;
        std::fs::OpenOptions::new()
            .append(true)
            .open(part.path().join("metrics.csv"))
            .unwrap()
            .write_all(b"1130,C,0")
            .unwrap();
        let resumed =
            train_in_process(&c, part.path(), &SessionOptions { quiet: true, resume: true, ..Default::default() })
                .unwrap();
        assert_eq!(resumed.resumed_from, Some(1000));
        let a = std::fs::read_to_string(whole.path().join("metrics.csv")).unwrap();
        let b = std::fs::read_to_string(part.path().join("metrics.csv")).unwrap();
        assert_eq!(a, b, "{pi:?}");
        assert_eq!(full.last_window, resumed.last_window);
        // only the latest checkpoint is kept
        let kept: Vec<_> = std::fs::read_dir(part.path().join("checkpoints")).unwrap().collect();
        assert_eq!(kept.len(), 1);
    }
}

/// Greedy evaluation (`eval_every`) draws from its own generators and learns nothing: the
/// training episodes and the agents' checkpoints are those of the same run without it, the
/// blocks cover the goals in turn, and a resumed run writes the same `eval.csv`.
#[test]
fn greedy_evaluation_changes_no_training_episode_and_resumes_equal() {
    for method in [Method::QlMaal, Method::SarsaMaal, Method::DqnMaal, Method::Iql] {
        let off = TrainConfig {
            episodes: 1000,
            checkpoint_every: 500,
            seed: 2,
            pi: PiMode::ObserverModel,
            ..TrainConfig::for_method(method)
        };
        let off =
            if method == Method::DqnMaal { TrainConfig { episodes: 300, checkpoint_every: 150, ..off } } else { off };
        let on = TrainConfig { eval_every: off.episodes * 3 / 10, eval_episodes: 8, ..off.clone() };
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        train_in_process(&off, a.path(), &quiet()).unwrap();
        let s = train_in_process(&on, b.path(), &quiet()).unwrap();
        let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
        assert_eq!(read(a.path(), "metrics.csv"), read(b.path(), "metrics.csv"), "{method:?}");
        let ck = format!("checkpoints/ep-{:010}/agent-0.bin", off.episodes);
        assert_eq!(read(a.path(), &ck), read(b.path(), &ck), "{method:?}: evaluation changed the leader");
        assert!(!a.path().join("eval.csv").exists());
        let eval = maal_shared::rundir::read_metrics(&b.path().join("eval.csv")).unwrap();
        // blocks after 30%, 60%, 90% and at the end, 8 episodes each, goals A B C D A B C D
        let e = on.eval_every;
        let afters: Vec<u64> = eval.iter().map(|r| r.episode).collect();
        let expected: Vec<u64> = [e, 2 * e, 3 * e, off.episodes].iter().flat_map(|&x| [x; 8]).collect();
        assert_eq!(afters, expected, "{method:?}");
        let goals: String = eval.iter().map(|r| r.goal.as_str()).collect();
        assert_eq!(goals, "ABCDABCD".repeat(4), "{method:?}");
        let last = s.eval.as_ref().expect("summary.json has the last block");
        assert_eq!(last.after_episodes, off.episodes);
        assert_eq!(last.window, maal_shared::metrics::WindowSummary::of(&eval[24..]));
        // stopped after the second block and 100 episodes past the checkpoint, then resumed
        let c = tempfile::tempdir().unwrap();
        let stop = on.eval_every * 2 + off.episodes / 20;
        train_in_process(&on, c.path(), &SessionOptions { quiet: true, stop_after: Some(stop), ..Default::default() })
            .unwrap();
        let r = train_in_process(&on, c.path(), &SessionOptions { quiet: true, resume: true, ..Default::default() })
            .unwrap();
        assert_eq!(r.resumed_from, Some(off.checkpoint_every));
        assert_eq!(read(b.path(), "eval.csv"), read(c.path(), "eval.csv"), "{method:?}: resumed eval.csv");
        assert_eq!(read(b.path(), "metrics.csv"), read(c.path(), "metrics.csv"), "{method:?}");
    }
}

/// After learning the tiny maze, the greedy episodes succeed for both goals in the optimum's
/// time (no exploration), where training's last window still carries epsilon's noise.
#[test]
fn greedy_evaluation_shows_the_learned_policy() {
    let dir = tempfile::tempdir().unwrap();
    let c =
        TrainConfig { eval_every: 5000, eval_episodes: 4, ..tiny(Method::QlMaal, 0.01, PiMode::ObserverModel, 20_000) };
    let s = train_in_process(&c, dir.path(), &quiet()).unwrap();
    let w = &s.eval.as_ref().unwrap().window;
    assert_eq!(w.episodes, 4);
    assert_eq!(w.success_rate, 1.0, "{w:?}");
    assert!(w.mean_steps <= 3.0, "{w:?}");
    let text = s.to_text();
    assert!(text.contains("greedy evaluation after 20000 episodes (4 episodes): success 1.000"), "{text}");
}

#[test]
fn run_directory_holds_config_summary_and_named_columns() {
    let dir = tempfile::tempdir().unwrap();
    let c = TrainConfig { episodes: 300, followers: Some(2), pi: PiMode::Centralized, ..Default::default() };
    train_in_process(&c, dir.path(), &quiet()).unwrap();
    let back = TrainConfig::from_toml_file(&dir.path().join("config.toml")).unwrap();
    assert_eq!(back, c);
    // the maze's own keys only: no particle constants, no neural sections (issue 32)
    let written = std::fs::read_to_string(dir.path().join("config.toml")).unwrap();
    for foreign in ["agents =", "landmarks", "agent_radius", "max_steps = 25", "[dqn]", "[td3]", "[marl]", "[lstm]"] {
        assert!(!written.contains(foreign), "{foreign} in a maze run's config.toml:\n{written}");
    }
    let csv = std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "episode",
        "goal",
        "success",
        "steps",
        "ptr",
        "final_prediction_correct",
        "return_leader",
        "return_follower1",
        "return_follower2",
        "shaped_return_leader",
    ] {
        assert!(header.split(',').any(|h| h == col), "{col} missing from {header}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["episodes"], 300);
    assert!(summary["last_window"]["pcr"].as_f64().is_some());
    // centralized P^i reads the actual beliefs: the estimator error is zero
    assert!(
        csv.lines().skip(1).all(|l| l.split(',').nth(8) == Some("0")),
        "estimator_error must be 0 in centralized mode"
    );
}

fn maal(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_maal")).args(args).output().unwrap();
    (out.status.success(), format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
}

#[test]
fn cli_reports_bad_input_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.maze");
    std::fs::write(&bad, "#A#B#\n#L.F#\n#..#\n").unwrap();
    let (ok, msg) = maal(&[
        "train",
        "--maze",
        bad.to_str().unwrap(),
        "--episodes",
        "10",
        "--quiet",
        "--out",
        dir.path().join("r").to_str().unwrap(),
    ]);
    assert!(!ok && msg.contains("bad.maze:3:5: ragged row"), "{msg}");
    let (ok, msg) = maal(&["train", "--method", "dqn-plus"]);
    assert!(!ok && msg.contains("unknown method") && msg.contains("ql-maal"), "{msg}");
    let (ok, msg) = maal(&["train", "--method", "ql", "--beta", "0.1"]);
    assert!(!ok && msg.contains("beta = 0"), "{msg}");
    let (ok, msg) = maal(&["train", "--resume", dir.path().to_str().unwrap()]);
    assert!(!ok && msg.contains("config.toml is missing"), "{msg}");
    let (ok, msg) = maal(&["show", "--maze", bad.to_str().unwrap()]);
    assert!(!ok && msg.contains("ragged row"), "{msg}");
    let (ok, msg) = maal(&["train", "--eval-every", "100", "--eval-episodes", "0"]);
    assert!(!ok && msg.contains("eval_episodes"), "{msg}");
    // a key of another domain names its line and where it belongs (issue 32)
    let foreign = dir.path().join("foreign.toml");
    std::fs::write(&foreign, "beta = 0.1\n[env]\nkind = \"maze\"\nlandmarks = 4\n").unwrap();
    let (ok, msg) = maal(&["train", "--config", foreign.to_str().unwrap(), "--episodes", "10"]);
    assert!(!ok && msg.contains("foreign.toml:4: env.landmarks: configures the simple-navigation only"), "{msg}");
    // `maal config` prints what a run would write: the domain's and the method's keys only
    let (ok, text) = maal(&["config", "--env", "simple-navigation", "--method", "dqn-maal", "--beta", "0.1"]);
    assert!(ok && text.contains("[dqn]") && text.contains("landmarks = 6"), "{text}");
    assert!(!text.contains("[rules]") && !text.contains("[td3]") && !text.contains("followers"), "{text}");
    let printed = dir.path().join("printed.toml");
    std::fs::write(&printed, &text).unwrap();
    let (ok, msg) = maal(&["config", "--config", printed.to_str().unwrap()]);
    assert!(ok && msg == text, "the printed config reads back and prints the same: {msg}");
}

#[test]
fn cli_train_then_show_then_refuse_to_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let maze = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny.maze");
    let (ok, msg) = maal(&[
        "train",
        "--maze",
        maze.to_str().unwrap(),
        "--episodes",
        "8000",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{msg}");
    assert!(msg.contains("PCR") && msg.contains("episodes/s"), "{msg}");
    let (ok, msg) = maal(&["show", "--run", out.to_str().unwrap()]);
    assert!(ok && msg.contains("goal A: success in") && msg.contains("goal B: success in"), "{msg}");
    // the tiny maze has only start and exit cells, so the routes are also spelled out
    assert!(msg.contains("leader route: L(1,3)") && msg.contains("follower route: F(1,2)"), "{msg}");
    for goal in ["A", "B"] {
        let block = msg.split(&format!("goal {goal}: ")).nth(1).unwrap();
        let leader = block.lines().find(|l| l.starts_with("leader route:")).unwrap();
        assert!(leader.split_whitespace().last().unwrap().contains(&format!("={goal}")), "{leader}");
    }
    let (ok, msg) = maal(&[
        "train",
        "--maze",
        maze.to_str().unwrap(),
        "--episodes",
        "20",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && msg.contains("--resume"), "{msg}");
    // the default maze's oracle: each agent walks its own shortest route and pays for it
    let (ok, msg) = maal(&["show"]);
    assert!(
        ok && msg.contains("exit A: leader 12 steps, follower 5 steps, oracle team 12 steps, oracle score 0.9150"),
        "{msg}"
    );
    assert!(msg.contains("oracle on average over the exits: team 14.50 steps, score 0.8900"), "{msg}");
    // the follower's first move is blind: down costs B two steps over the oracle and C none
    assert!(
        msg.contains("its first move down): team A 12, B 20, C 17, D 11 steps, 15.00 on average, oracle gap 1.028; no team that reaches every goal beats it"),
        "{msg}"
    );
}

#[test]
fn a_shorthand_and_its_three_choices_are_the_same_run() {
    let dir = tempfile::tempdir().unwrap();
    let maze = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny.maze");
    let run = |name: &str, flags: &[&str]| {
        let out = dir.path().join(name);
        let base = ["train", "--maze", maze.to_str().unwrap(), "--episodes", "300", "--quiet", "--out"];
        let (ok, msg) = maal(&[&base[..], &[out.to_str().unwrap()], flags].concat());
        assert!(ok, "{name}: {msg}");
        let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
        (std::fs::read_to_string(out.join("metrics.csv")).unwrap(), summary)
    };
    let (short, s1) = run("short", &["--method", "sarsa-maal"]);
    let (long, s2) = run("long", &["--algorithm", "sarsa", "--recognizer", "dirichlet"]);
    assert_eq!(short, long);
    assert!(s1.contains("\"method\": \"sarsa-maal\"") && s2.contains("\"method\": \"sarsa-maal\""), "{s2}");
    let (iql, _) = run("iql", &["--method", "iql"]);
    let (no_input, s) = run("no-input", &["--no-recognition-input", "--beta", "0"]);
    assert_eq!(iql, no_input);
    assert!(s.contains("\"method\": \"iql\""), "{s}");
    let (ql, _) = run("ql", &["--method", "ql"]);
    assert_ne!(ql, iql, "the recognised goal in the follower's input changes the run");
    let (ok, msg) = maal(&["train", "--recognizer", "gru"]);
    assert!(!ok && msg.contains("unknown recognizer") && msg.contains("lstm"), "{msg}");
    let (ok, msg) = maal(&["train", "--recognizer", "lstm", "--episodes", "5"]);
    assert!(!ok && msg.contains("not available on the maze") && msg.contains("dirichlet"), "{msg}");
    let (ok, msg) = maal(&["train", "--recognizer", "boltzmann", "--episodes", "5"]);
    assert!(!ok && msg.contains("not available on the maze"), "{msg}");
    // a learner named on its own gets the domain's recognizer
    let out = dir.path().join("nav");
    let (ok, msg) = maal(&[
        "train",
        "--env",
        "simple-navigation",
        "--algorithm",
        "scripted",
        "--episodes",
        "5",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{msg}");
    let config = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(config.contains("recognizer = \"boltzmann\""), "{config}");
}

/// `--count-states` counts every training step's tabular state of every agent, exactly once,
/// and changes no episode: the counts add up to the steps of `metrics.csv`.
#[test]
fn counting_states_sees_every_step_and_changes_no_episode() {
    let c =
        TrainConfig { eval_every: 500, eval_episodes: 4, ..tiny(Method::QlMaal, 0.01, PiMode::ObserverModel, 2000) };
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    train_in_process(&c, a.path(), &quiet()).unwrap();
    let (_, v) = maal::visits::train_counting_states(&c, b.path(), &quiet()).unwrap();
    let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(read(a.path(), "metrics.csv"), read(b.path(), "metrics.csv"));
    let steps: u64 =
        maal_shared::rundir::read_metrics(&b.path().join("metrics.csv")).unwrap().iter().map(|r| r.steps as u64).sum();
    assert_eq!(v.agents.len(), 2);
    for a in &v.agents {
        // evaluation episodes are not counted: only training steps
        assert_eq!(a.visits, steps, "{}", a.agent);
        assert_eq!(a.states_by_visits.iter().sum::<usize>(), a.distinct_states, "{}", a.agent);
        assert!(a.distinct_states > 1 && a.first_visit_share_by_tenth.len() == 10, "{a:?}");
        // a new state is most likely early
        assert!(a.first_visit_share_by_tenth[0] >= a.first_visit_share_by_tenth[9], "{a:?}");
    }
    let back: maal::visits::StateVisits =
        serde_json::from_slice(&read(b.path(), "state_visits.json")).expect("state_visits.json");
    assert_eq!(back, v);
    let (ok, msg) = maal(&[
        "train",
        "--count-states",
        "--method",
        "dqn-maal",
        "--episodes",
        "5",
        "--out",
        a.path().join("d").to_str().unwrap(),
    ]);
    assert!(!ok && msg.contains("--count-states counts tabular states"), "{msg}");
    let (ok, msg) = maal(&["train", "--count-states", "--resume", a.path().to_str().unwrap()]);
    assert!(!ok && msg.contains("does not combine with --resume"), "{msg}");
}

/// The records of a TensorBoard event file (TFRecord framing: length, its CRC, the data, its
/// CRC), each as its bytes.
fn tfrecords(path: &Path) -> Vec<Vec<u8>> {
    let b = std::fs::read(path).unwrap();
    let (mut out, mut i) = (Vec::new(), 0);
    while i < b.len() {
        let n = u64::from_le_bytes(b[i..i + 8].try_into().unwrap()) as usize;
        out.push(b[i + 12..i + 12 + n].to_vec());
        i += 12 + n + 4;
    }
    assert_eq!(i, b.len(), "{}: a record is cut short", path.display());
    out
}

fn event_files(run: &Path) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(run.join("tensorboard"))
        .map(|d| d.map(|e| e.unwrap().path()).filter(|p| p.to_string_lossy().contains(".tfevents.")).collect())
        .unwrap_or_default();
    v.sort();
    v
}

/// Training writes TensorBoard event files beside metrics.csv (issue 30 item 3): one file, a
/// file-version record, then one record per scalar per point (every `tensorboard_every`
/// episodes: success, score, PCR, PTR, estimator error, steps, oracle gap once a window has a
/// success, a return per agent) and per evaluation block (4); a stopped and resumed run has one
/// file again with the same records (the kept rows written anew, none twice); `tensorboard =
/// false` writes none. The values are read back with the tensorboard Python package in .ci/run
/// (python/tests/test_tensorboard.py).
#[test]
fn training_writes_tensorboard_events_and_a_resume_rewrites_them() {
    let mut c = tiny(Method::QlMaal, 0.01, PiMode::ObserverModel, 600);
    (c.checkpoint_every, c.eval_every, c.eval_episodes, c.tensorboard_every) = (200, 300, 4, 50);
    let whole = tempfile::tempdir().unwrap();
    train_in_process(&c, whole.path(), &quiet()).unwrap();
    let files = event_files(whole.path());
    assert_eq!(files.len(), 1, "{files:?}");
    let records = tfrecords(&files[0]);
    let has = |r: &[u8], s: &str| r.windows(s.len()).any(|w| w == s.as_bytes());
    assert!(has(&records[0], "brain.Event:2"), "the first record is the file version");
    let count = |tag: &str| records.iter().filter(|r| has(r, tag)).count();
    // 600 / 50 points; two evaluation blocks (after 300 and 600)
    for tag in
        ["train/success", "train/score", "train/pcr", "train/ptr", "train/return/leader", "train/return/follower"]
    {
        assert_eq!(count(tag), 12, "{tag}");
    }
    for tag in ["eval/success", "eval/score", "eval/pcr", "eval/ptr"] {
        assert_eq!(count(tag), 2, "{tag}");
    }
    let strip = |rs: &[Vec<u8>]| -> Vec<Vec<u8>> {
        // an event is wall time (field 1, 8 bytes after its key byte 0x09), then the rest
        rs.iter().map(|r| if r[0] == 0x09 { r[9..].to_vec() } else { r.clone() }).collect()
    };
    // stopped 50 episodes past the checkpoint at 400, then resumed
    let part = tempfile::tempdir().unwrap();
    train_in_process(&c, part.path(), &SessionOptions { quiet: true, stop_after: Some(450), ..Default::default() })
        .unwrap();
    train_in_process(&c, part.path(), &SessionOptions { quiet: true, resume: true, ..Default::default() }).unwrap();
    let again = event_files(part.path());
    assert_eq!(again.len(), 1, "a resume leaves one event file: {again:?}");
    assert_eq!(strip(&tfrecords(&again[0])), strip(&records), "the resumed run's events, wall times aside");
    let off = tempfile::tempdir().unwrap();
    train_in_process(&TrainConfig { tensorboard: false, ..c.clone() }, off.path(), &quiet()).unwrap();
    assert!(!off.path().join("tensorboard").exists());
}

/// `maal maze generate`: the file it writes is the maze it prints, a run trains on that file,
/// the same flags give the same maze, and a bad flag is refused by name with nothing written.
#[test]
fn a_generated_maze_is_written_whole_and_trains() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("g.maze");
    let flags = ["maze", "generate", "--width", "9", "--height", "8", "--exits", "3", "--seed", "5"];
    let (ok, printed) = maal(&flags);
    assert!(ok && printed.starts_with("; maal maze generate --width 9 --height 8 --exits 3"), "{printed}");
    let mut to_file = flags.to_vec();
    to_file.extend(["--out", file.to_str().unwrap()]);
    let (ok, msg) = maal(&to_file);
    assert!(ok && msg.contains("3 exits"), "{msg}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), printed);
    let run = dir.path().join("run");
    let (ok, msg) = maal(&[
        "train",
        "--maze",
        file.to_str().unwrap(),
        "--method",
        "ql-maal",
        "--episodes",
        "3000",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(ok && msg.contains("success per goal: A ") && msg.contains(", C "), "{msg}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let per_goal = summary["last_window"]["per_goal"].as_array().unwrap();
    assert_eq!(per_goal.len(), 3, "{per_goal:?}");
    let episodes: u64 = per_goal.iter().map(|g| g["episodes"].as_u64().unwrap()).sum();
    assert_eq!(episodes, summary["last_window"]["episodes"].as_u64().unwrap());
    let (ok, msg) = maal(&["show", "--run", run.to_str().unwrap()]);
    assert!(ok && msg.contains("goal A:") && msg.contains("goal C:"), "{msg}");
    assert!(msg.contains("in training, the last") && msg.contains("episodes aimed at C succeeded"), "{msg}");
    let (ok, other) = maal(&["maze", "generate", "--width", "9", "--height", "8", "--exits", "3", "--seed", "6"]);
    assert!(ok && other != printed, "seeds 5 and 6 gave one maze");
    let bad = dir.path().join("bad.maze");
    for (flag, value, says) in [
        ("--width", "6", "--width: must be between 7 and 99"),
        ("--exits", "9", "--exits: must be between 2 and 7"),
        ("--loops", "-0.5", "--loops: must be a share between 0 and 1"),
    ] {
        let (ok, msg) = maal(&["maze", "generate", flag, value, "--out", bad.to_str().unwrap()]);
        assert!(!ok && msg.contains(says), "{flag} {value}: {msg}");
        assert!(!bad.exists(), "{flag} {value} wrote a file");
    }
}

/// Issue 31: on a generated maze whose two far exits (24 and 26 oracle steps) `ql-maal`
/// used to miss, the follower's shared values and backward replay (the defaults) reach every
/// exit in 250k episodes; one table per prediction slot without replay (the learner before)
/// stays near half the episodes, its far exits almost never reached.
#[test]
fn ql_maal_reaches_every_exit_of_a_generated_maze_it_used_to_miss() {
    let maze = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/mazes/generated/w11-h19-e4.maze");
    let run = |shared_values: bool, backward_replay: bool| {
        let mut c = TrainConfig {
            episodes: 250_000,
            seed: 0,
            maze: Some(maze.clone()),
            ..TrainConfig::for_method(Method::QlMaal)
        };
        c.learner.shared_values = shared_values;
        c.learner.backward_replay = backward_replay;
        let dir = tempfile::tempdir().unwrap();
        train_in_process(&c, dir.path(), &quiet()).unwrap().last_window
    };
    let now = run(true, true);
    assert!(now.success_rate > 0.9, "{now:?}");
    assert!(now.per_goal.iter().all(|g| g.success_rate > 0.8), "every exit: {:?}", now.per_goal);
    let before = run(false, false);
    assert!(before.success_rate < 0.7, "{before:?}");
    assert!(before.per_goal.iter().any(|g| g.success_rate < 0.1), "a far exit missed: {:?}", before.per_goal);
}

/// `maal bench scale` times one run per team size on both domains and prints each row's time
/// per episode against the table's first row (1.00x on that row).
#[test]
fn the_scale_bench_prints_a_row_per_team_size() {
    let o = crate::common::maal(&["bench", "scale", "--episodes", "20"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    for k in 1..=7 {
        assert!(text.contains(&format!("maze, {k} follower(s)")), "{text}");
    }
    for n in 2..=8 {
        assert!(text.contains(&format!("simple-navigation, {n} agents")), "{text}");
    }
    let firsts: Vec<&str> =
        text.lines().filter(|l| l.starts_with("maze, 1 ") || l.starts_with("simple-navigation, 2 ")).collect();
    assert_eq!(firsts.len(), 2, "{text}");
    assert!(firsts.iter().all(|l| l.trim_end().ends_with("1.00x")), "{text}");
    assert!(text.contains("20 maze episodes, 2 Simple Navigation episodes per row"), "{text}");
}
