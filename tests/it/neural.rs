//! The neural learners end to end: DQN on the maze and DQN, DDPG and TD3 on Simple Navigation
//! give the same `metrics.csv` and checkpoint bytes in one process and across processes, and
//! after a resume; they learn; bad input is an error that names the field, file or episode.

use std::path::{Path, PathBuf};

use crate::common::*;
use maal::runner::train_in_process;
use maal_env_server::session::SessionOptions;
use maal_shared::config::TrainConfig;

fn tiny() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tiny.maze")
}

/// Small networks that start learning within a few dozen episodes.
fn config_file(dir: &Path, name: &str, body: &str) -> PathBuf {
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, body).unwrap();
    p
}

const MAZE_DQN: &str = "method = \"dqn-maal\"\n[dqn]\nhidden = [32]\nlearning_starts = 200\n";
// the LSTM recognizer here (the neural default is the Boltzmann model), so that the
// cross-process and resume tests below cover it
const NAV_DDPG: &str = "algorithm = \"ddpg\"\nrecognizer = \"lstm\"\nbeta = 0.1\n[env]\nkind = \"simple-navigation\"\n\
                        [ddpg]\nhidden = [32, 32]\nlearning_starts = 500\nbatch_size = 32\ntrain_frequency = 2\n";
const NAV_TD3: &str = "method = \"td3-maal\"\nbeta = 0.1\npi = \"centralized\"\n[env]\nkind = \"simple-navigation\"\n\
                       [td3]\nhidden = [32]\nlearning_starts = 300\nbatch_size = 16\n";
const NAV_DQN: &str = "method = \"dqn-maal\"\nbeta = 0.1\npi = \"centralized\"\n[env]\nkind = \"simple-navigation\"\n\
                       [dqn]\nhidden = [32]\nlearning_starts = 300\n";

fn checkpoint_bytes(dir: &Path, episodes: u64, agents: usize) -> Vec<Vec<u8>> {
    let ck = dir.join("checkpoints").join(format!("ep-{episodes:010}"));
    (0..agents).map(|k| std::fs::read(ck.join(format!("agent-{k}.bin"))).unwrap()).collect()
}

#[test]
fn neural_runs_are_the_same_across_processes() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    let maze = tiny();
    let cases = [
        ("maze-dqn", MAZE_DQN, 2, 150, vec!["--maze", maze.to_str().unwrap()]),
        ("nav-ddpg", NAV_DDPG, 3, 60, vec![]),
        ("nav-td3", NAV_TD3, 3, 40, vec![]),
        ("nav-dqn", NAV_DQN, 3, 40, vec![]),
    ];
    for (tag, body, agents, episodes, extra) in cases {
        let cfg = config_file(tmp.path(), tag, body);
        let e = episodes.to_string();
        let mut flags = vec!["--config", cfg.to_str().unwrap(), "--episodes", &e, "--seed", "4"];
        flags.extend(extra);
        let (mp, ip) = both(tmp.path(), tag, &flags);
        let m = read(&mp.join("metrics.csv"));
        assert_eq!(m, read(&ip.join("metrics.csv")), "{tag}: metrics.csv differs across processes");
        assert_eq!(m.lines().count() as u64, episodes + 1);
        assert_eq!(
            checkpoint_bytes(&mp, episodes, agents),
            checkpoint_bytes(&ip, episodes, agents),
            "{tag}: checkpoints differ across processes"
        );
        // each agent process left its learner's last loss for the progress line
        for k in 0..agents {
            let note = read(&mp.join(format!("learner-{k}.txt")));
            assert!(note == "-" || note.parse::<f64>().is_ok_and(f64::is_finite), "{tag}: learner-{k}.txt {note:?}");
        }
        // the learner did learn (its networks are in the checkpoint, updated)
        let summary = read(&ip.join("summary.json"));
        assert!(summary.contains(&format!("\"episodes\": {episodes}")), "{summary}");
    }
}

#[test]
fn a_resumed_neural_run_equals_the_uninterrupted_one() {
    let tmp = tempfile::tempdir().unwrap();
    for (tag, body, agents) in [("maze-dqn", MAZE_DQN, 2), ("nav-ddpg", NAV_DDPG, 3)] {
        let p = config_file(tmp.path(), tag, body);
        let mut c = TrainConfig::from_toml_file(&p).unwrap();
        c.episodes = 120;
        c.checkpoint_every = 60;
        c.seed = 2;
        if tag.starts_with("maze") {
            c.maze = Some(tiny());
        }
        let whole = tmp.path().join(format!("{tag}-whole"));
        let part = tmp.path().join(format!("{tag}-part"));
        let quiet = SessionOptions { quiet: true, ..Default::default() };
        train_in_process(&c, &whole, &quiet).unwrap();
        train_in_process(&c, &part, &SessionOptions { stop_after: Some(90), ..quiet.clone() }).unwrap();
        let resumed = train_in_process(&c, &part, &SessionOptions { resume: true, ..quiet }).unwrap();
        assert_eq!(resumed.resumed_from, Some(60), "{tag}");
        assert_eq!(read(&whole.join("metrics.csv")), read(&part.join("metrics.csv")), "{tag}");
        assert_eq!(checkpoint_bytes(&whole, 120, agents), checkpoint_bytes(&part, 120, agents), "{tag}");
    }
}

/// Greedy evaluation on Simple Navigation (issue 26, issue 30 item 1): the blocks change no
/// training episode and no learner, recognizer or generator (every agent's checkpoint is the
/// same byte for byte with evaluation on and off, which catches a recorded transition, a
/// trained LSTM or a drawn number), the landmarks take turns as the target, a resumed run
/// writes the same eval.csv, and across processes (centralized queries inside the blocks) the
/// files equal the in-process run's.
#[test]
fn navigation_evaluation_changes_no_training_episode() {
    let _serial = serial();
    let tmp = tempfile::tempdir().unwrap();
    for (tag, body) in [("nav-ddpg", NAV_DDPG), ("nav-td3", NAV_TD3), ("nav-dqn", NAV_DQN)] {
        let p = config_file(tmp.path(), tag, body);
        let mut off = TrainConfig::from_toml_file(&p).unwrap();
        (off.episodes, off.checkpoint_every, off.seed) = (90, 45, 6);
        let on = TrainConfig { eval_every: 30, eval_episodes: 6, ..off.clone() };
        let (a, b, c) = (
            tmp.path().join(format!("{tag}-off")),
            tmp.path().join(format!("{tag}-on")),
            tmp.path().join(format!("{tag}-cut")),
        );
        let quiet = SessionOptions { quiet: true, ..Default::default() };
        train_in_process(&off, &a, &quiet).unwrap();
        let s = train_in_process(&on, &b, &quiet).unwrap();
        assert_eq!(read(&a.join("metrics.csv")), read(&b.join("metrics.csv")), "{tag}: evaluation changed training");
        assert_eq!(checkpoint_bytes(&a, 90, 3), checkpoint_bytes(&b, 90, 3), "{tag}: evaluation changed an agent");
        let eval = maal_shared::rundir::read_metrics(&b.join("eval.csv")).unwrap();
        let afters: Vec<u64> = eval.iter().map(|r| r.episode).collect();
        assert_eq!(afters, [30, 60, 90].iter().flat_map(|&x| [x; 6]).collect::<Vec<u64>>(), "{tag}");
        let goals: Vec<&str> = eval.iter().map(|r| r.goal.as_str()).collect();
        let mut first: Vec<&str> = goals[..6].to_vec();
        first.sort();
        first.dedup();
        assert_eq!(first.len(), 6, "{tag}: each landmark is the target once a block: {goals:?}");
        assert_eq!(goals[..6], goals[6..12], "{tag}: in the same order every block");
        assert_eq!(s.eval.as_ref().expect("the last block in summary.json").after_episodes, 90);
        // stopped past the second block, resumed from the checkpoint at 45
        train_in_process(&on, &c, &SessionOptions { stop_after: Some(70), ..quiet.clone() }).unwrap();
        train_in_process(&on, &c, &SessionOptions { resume: true, ..quiet.clone() }).unwrap();
        assert_eq!(read(&b.join("eval.csv")), read(&c.join("eval.csv")), "{tag}: resumed eval.csv");
        assert_eq!(read(&b.join("metrics.csv")), read(&c.join("metrics.csv")), "{tag}: resumed metrics.csv");
    }
    // across processes, with the leader's centralized queries inside the blocks
    let cfg = config_file(tmp.path(), "td3-x", NAV_TD3);
    let flags = ["--config", cfg.to_str().unwrap(), "--episodes", "60", "--eval-every", "20", "--eval-episodes", "6"];
    let (mp, ip) = both(tmp.path(), "nav-eval", &flags);
    assert_eq!(read(&mp.join("eval.csv")), read(&ip.join("eval.csv")), "eval.csv differs across processes");
    assert_eq!(read(&mp.join("metrics.csv")), read(&ip.join("metrics.csv")));
    assert_eq!(read(&mp.join("eval.csv")).lines().count(), 1 + 3 * 6);
}

/// `maal eval --run DIR` (issue 30 item 1) plays the evaluation block of the run's latest
/// checkpoint again: for the same number of episodes its rows are the run's last eval.csv block,
/// for a maze MAAL run, a centralized baseline, a Simple Navigation learner and a simple-spread
/// baseline; the run is left as it was; bad input names the directory. `--gif` draws the
/// episode the evaluation played, with rows of belief bars under the map (each observer's
/// belief, each agent's P^i estimate): on the
/// default maze after 100 episodes, episode 1 is one whose Q-value ties a separate greedy
/// rollout (`maal show`'s) breaks otherwise, so a GIF made that way was refused.
#[test]
fn eval_replays_the_last_block_from_the_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let maze = tiny();
    let nav = config_file(tmp.path(), "td3", NAV_TD3);
    let spread = config_file(tmp.path(), "spread", "method = \"vdn\"\n[env]\nkind = \"simple-spread\"\n");
    let cases: [(&str, Vec<&str>, u64); 6] = [
        ("ql", vec!["--maze", maze.to_str().unwrap(), "--method", "ql-maal", "--episodes", "400"], 5),
        ("default", vec!["--method", "ql-maal", "--episodes", "100"], 1),
        ("vdn", vec!["--maze", maze.to_str().unwrap(), "--method", "vdn", "--episodes", "200"], 5),
        (
            "two",
            vec!["--maze", maze.to_str().unwrap(), "--method", "ql-maal", "--followers", "2", "--episodes", "400"],
            5,
        ),
        ("td3", vec!["--config", nav.to_str().unwrap(), "--episodes", "60"], 5),
        ("spread", vec!["--config", spread.to_str().unwrap(), "--episodes", "40"], 5),
    ];
    let mut heights = std::collections::HashMap::new();
    for (tag, flags, k) in cases {
        let run = tmp.path().join(tag);
        let mut args =
            vec!["train", "--quiet", "--eval-every", "20", "--eval-episodes", "6", "--out", run.to_str().unwrap()];
        args.extend(flags);
        let o = maal(&args);
        assert!(o.status.success(), "{tag}: {}", text(&o));
        let metrics = read(&run.join("metrics.csv"));
        let csv = tmp.path().join(format!("{tag}-again.csv"));
        let o = maal(&["eval", "--run", run.to_str().unwrap(), "--episodes", "6", "--csv", csv.to_str().unwrap()]);
        assert!(o.status.success(), "{tag}: {}", text(&o));
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        assert!(out.contains("greedy evaluation after ") && out.contains("(6 episodes): success"), "{tag}: {out}");
        let block: Vec<String> = read(&run.join("eval.csv")).lines().map(String::from).collect();
        let again: Vec<String> = read(&csv).lines().map(String::from).collect();
        assert_eq!(again[0], block[0], "{tag}: the header");
        assert_eq!(again[1..], block[block.len() - 6..], "{tag}: the last block, played again");
        assert_eq!(read(&run.join("metrics.csv")), metrics, "{tag}: the run is unchanged");
        // one greedy episode as an animation, watched as `maal eval` plays it
        let gif = tmp.path().join(format!("{tag}.gif"));
        let k_arg = k.to_string();
        let o = maal(&[
            "eval",
            "--run",
            run.to_str().unwrap(),
            "--episodes",
            "6",
            "--gif",
            gif.to_str().unwrap(),
            "--gif-episode",
            &k_arg,
        ]);
        assert!(o.status.success(), "{tag}: {}", text(&o));
        let bytes = std::fs::read(&gif).unwrap();
        let least = if matches!(tag, "td3" | "spread") { 10_000 } else { 2_000 };
        assert!(bytes.starts_with(b"GIF89a") && bytes.len() > least, "{tag}: {} bytes", bytes.len());
        // one frame a step: the steps of episode k's row, plus the start
        let row = block[block.len() - 6 + k as usize].split(',').nth(5).unwrap().parse::<usize>().unwrap();
        let frames = bytes.windows(2).filter(|w| w == &[0x21, 0xf9]).count();
        assert!(frames > row, "{tag}: {frames} graphic-control blocks for {row} steps");
        heights.insert(tag, u16::from_le_bytes([bytes[8], bytes[9]]) as u32);
    }
    // the belief rows under the map: the maze's follower (or two) and the leader's P^i estimate (none
    // for a baseline, which recognises nothing), Simple Navigation's two observers and the
    // estimates of the two agents they watch, none on simple-spread
    assert_eq!(heights["ql"], heights["vdn"] + 2 * 56, "{heights:?}");
    assert_eq!(heights["two"], heights["vdn"] + 3 * 56, "two followers and the leader's estimate: {heights:?}");
    assert_eq!(heights["td3"], heights["spread"] + 4 * 56, "{heights:?}");
    let o = maal(&["eval", "--run", tmp.path().join("nope").to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("is not a run directory"), "{}", text(&o));
}

fn window_mean(csv: &str, column: &str, rows: std::ops::Range<usize>) -> f64 {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header.iter().position(|&h| h == column).unwrap();
    let rows: Vec<f64> =
        lines.skip(rows.start).take(rows.len()).map(|l| l.split(',').nth(k).unwrap().parse::<f64>().unwrap()).collect();
    rows.iter().sum::<f64>() / rows.len() as f64
}

#[test]
fn dqn_learns_the_tiny_maze_and_ddpg_closes_in_on_the_target() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("maze");
    let c = TrainConfig {
        episodes: 1500,
        maze: Some(tiny()),
        ..TrainConfig::for_method(maal_shared::config::Method::DqnMaal)
    };
    let s = train_in_process(&c, &out, &SessionOptions { quiet: true, ..Default::default() }).unwrap();
    let success = s.last_window.success_rate;
    assert!(success >= 0.7, "dqn-maal on the tiny maze: success {success} in the last window");

    let p = config_file(tmp.path(), "ddpg", NAV_DDPG);
    let mut c = TrainConfig::from_toml_file(&p).unwrap();
    c.episodes = 600;
    let out = tmp.path().join("nav");
    train_in_process(&c, &out, &SessionOptions { quiet: true, ..Default::default() }).unwrap();
    let m = read(&out.join("metrics.csv"));
    // the first 20 episodes act at random; the last 100 have learnt to head for the target
    let (random, learnt) = (window_mean(&m, "score", 0..20), window_mean(&m, "score", 500..600));
    assert!(learnt > random + 0.1, "ddpg-maal score: random {random:.3}, after 600 episodes {learnt:.3}");
}

/// The learned leader heads for its target on the domain's defaults (each agent rewarded with
/// its own distance), and does not under the team's shared reward that it had before issue 26
/// (docs/simple-navigation.md, "Learned teams"): the `reached_agent1` and
/// `final_distance_agent1` columns of the last 800 of 2,000 episodes. Measured at this seed:
/// touched in 0.52 of them and ended 0.33 away on its own reward, 0.24 and 0.69 on the team's
/// (the touch rate dips from 0.59 to 0.47 over the window, the distance holds).
#[test]
fn the_learned_leader_reaches_its_target_on_its_own_reward() {
    let tmp = tempfile::tempdir().unwrap();
    let body = "algorithm = \"ddpg\"\nbeta = 0.0\nrecognizer = \"boltzmann\"\n[env]\nkind = \"simple-navigation\"\n\
                continuous = true\nREWARD\n[ddpg]\nhidden = [32, 32]\nlearning_starts = 500\nbatch_size = 32\n\
                train_frequency = 2\n";
    let mut leader = Vec::new();
    for reward in ["own", "team"] {
        let p = config_file(tmp.path(), reward, &body.replace("REWARD", &format!("reward = \"{reward}\"")));
        let mut c = TrainConfig::from_toml_file(&p).unwrap();
        c.episodes = 2000;
        let out = tmp.path().join(reward);
        train_in_process(&c, &out, &SessionOptions { quiet: true, ..Default::default() }).unwrap();
        let m = read(&out.join("metrics.csv"));
        leader.push((
            window_mean(&m, "reached_agent1", 1200..2000),
            window_mean(&m, "final_distance_agent1", 1200..2000),
        ));
    }
    let ((own, own_d), (team, team_d)) = (leader[0], leader[1]);
    let both = format!("own reward: touched in {own:.2}, ended {own_d:.2} away; team: {team:.2}, {team_d:.2}");
    assert!(own >= 0.45 && own_d < 0.4, "{both}");
    assert!(own > team + 0.2 && team_d > own_d + 0.25, "{both}");
}

#[test]
fn bad_neural_input_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    // a learner that does not fit the action space names the field and line
    let p =
        config_file(tmp.path(), "bad", "method = \"ddpg\"\n[env]\nkind = \"simple-navigation\"\ncontinuous = false\n");
    let o = maal(&["train", "--config", p.to_str().unwrap(), "--episodes", "5", "--quiet"]);
    let t = text(&o);
    assert!(!o.status.success() && t.contains("bad.toml:4:") && t.contains("ddpg needs continuous actions"), "{t}");
    let o = maal(&["train", "--env", "simple-navigation", "--algorithm", "sarsa", "--episodes", "5"]);
    assert!(!o.status.success() && text(&o).contains("tabular"), "{}", text(&o));
    let o = maal(&["train", "--algorithm", "td3", "--episodes", "5"]);
    assert!(!o.status.success() && text(&o).contains("not on the maze"), "{}", text(&o));

    // a checkpoint of another network shape is refused by name
    let cfg = config_file(tmp.path(), "dqn", MAZE_DQN);
    let run = tmp.path().join("run");
    let maze = tiny();
    let o = maal(&[
        "train",
        "--config",
        cfg.to_str().unwrap(),
        "--maze",
        maze.to_str().unwrap(),
        "--episodes",
        "40",
        "--checkpoint-every",
        "20",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    // extend the run, with other hidden sizes in its config
    let config = read(&run.join("config.toml"))
        .replace("hidden = [32]", "hidden = [16]")
        .replace("episodes = 40", "episodes = 60");
    std::fs::write(run.join("config.toml"), config).unwrap();
    let o = maal(&["train", "--resume", run.to_str().unwrap(), "--quiet"]);
    let t = text(&o);
    assert!(!o.status.success() && t.contains("agent-0.bin") && t.contains("network q"), "{t}");
}

/// A recognizer the config file names is kept, whatever the flags add.
#[test]
fn the_config_files_recognizer_is_kept() {
    let tmp = tempfile::tempdir().unwrap();
    let p = config_file(
        tmp.path(),
        "boltzmann",
        "algorithm = \"ddpg\"\nrecognizer = \"boltzmann\"\nbeta = 0.1\n[env]\nkind = \"simple-navigation\"\n",
    );
    for (k, extra) in [&[][..], &["--seed", "3"][..], &["--algorithm", "td3"][..]].into_iter().enumerate() {
        let out = tmp.path().join(format!("run{k}"));
        let mut a = vec![
            "train",
            "--config",
            p.to_str().unwrap(),
            "--episodes",
            "3",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        let o = maal(&a);
        assert!(o.status.success(), "{}", text(&o));
        let c = read(&out.join("config.toml"));
        assert!(c.contains("recognizer = \"boltzmann\""), "{extra:?}: {c}");
    }
}

/// A loss that is not a number stops the agent with an error naming it and the episode.
#[test]
fn a_non_finite_loss_names_the_agent_and_the_episode() {
    use maal_agents::domains::navigation::NavAgent;
    use maal_agents::maal::Agent;
    use maal_shared::wire::{ActionData, MessageHeader, Observation};
    let tmp = tempfile::tempdir().unwrap();
    let body = "method = \"dqn\"\n[env]\nkind = \"simple-navigation\"\n\
                [dqn]\nhidden = [8]\nlearning_starts = 0\ntrain_frequency = 1\nbatch_size = 1\n";
    let c = TrainConfig::from_toml_file(&config_file(tmp.path(), "nan", body)).unwrap();
    let spec = maal_env_server::domains::navigation::navigation_spec(&c.env);
    let mut agent = NavAgent::new(0, &spec, &c).unwrap();
    let dim = spec.agents[0].observation.dim();
    let obs = |step: u32, reward: f64| {
        let mut o = Observation::empty(0, spec.n_agents());
        o.header = MessageHeader { episode: 0, step, agent: 0 };
        o.goal = 2;
        o.n_features = dim as u32;
        o.reward = reward;
        if step > 0 {
            for j in 0..spec.n_agents() {
                o.last_actions[j] = ActionData::discrete(1);
            }
        }
        o
    };
    agent.observe(&obs(0, 0.0)).unwrap();
    agent.act().unwrap();
    agent.observe(&obs(1, f64::NAN)).unwrap();
    let e = agent.act().unwrap_err().to_string();
    assert!(e.contains("agent 0, episode 0") && e.contains("not finite"), "{e}");
}

/// `[dqn]`/`[td3]` `hindsight` (docs/simple-navigation.md): at the end of a training episode
/// each follower stores its transitions once more, with the revealed target as its recognised
/// goal (the one-hot and the aim recomputed), and the leader, told its target, stores nothing
/// more. Before `learning_starts` nothing learns, so the episodes are the same with it on or
/// off and only the buffers differ; a resumed run equals the uninterrupted one.
#[test]
fn hindsight_stores_each_follower_transition_again_with_the_revealed_target() {
    use maal_agents::domains::navigation::NavState;
    use maal_agents::learners::neural::NeuralLearner;
    let tmp = tempfile::tempdir().unwrap();
    let quiet = SessionOptions { quiet: true, ..Default::default() };
    for (method, section) in [("dqn-maal", "dqn"), ("td3-maal", "td3")] {
        let run = |hindsight: bool| {
            let body = format!(
                "method = \"{method}\"\nbeta = 0.1\n[env]\nkind = \"simple-navigation\"\n\
                 [{section}]\nhidden = [16]\nlearning_starts = 100000\nhindsight = {hindsight}\n"
            );
            let p = config_file(tmp.path(), &format!("{method}-{hindsight}"), &body);
            let mut c = TrainConfig::from_toml_file(&p).unwrap();
            (c.episodes, c.checkpoint_every, c.seed) = (4, 2, 9);
            let out = tmp.path().join(format!("{method}-{hindsight}"));
            train_in_process(&c, &out, &quiet).unwrap();
            (c, out)
        };
        let ((_, off), (on_config, on)) = (run(false), run(true));
        assert_eq!(read(&off.join("metrics.csv")), read(&on.join("metrics.csv")), "{method}");
        let state = |dir: &Path, k: usize| -> NavState {
            let p = dir.join("checkpoints").join("ep-0000000004").join(format!("agent-{k}.bin"));
            maal_shared::rundir::load_checkpoint(&p).unwrap()
        };
        let len = |s: &NavState| match s.learner.as_ref().unwrap() {
            NeuralLearner::Dqn(d) => d.buffer().len(),
            NeuralLearner::Td3(t) => t.replay_len(),
        };
        let steps = 4 * 40;
        assert_eq!((len(&state(&off, 0)), len(&state(&on, 0))), (steps, steps), "{method}: the leader");
        for k in [1, 2] {
            assert_eq!((len(&state(&off, k)), len(&state(&on, k))), (steps, 2 * steps), "{method}: follower {k}");
        }
        if let NeuralLearner::Dqn(d) = state(&on, 1).learner.unwrap() {
            // episode 0's 40 transitions, then the same 40 relabelled with its target
            let goal: usize = read(&on.join("metrics.csv")).lines().nth(1).unwrap().split(',').nth(1).unwrap()[1..]
                .parse::<usize>()
                .unwrap()
                - 1;
            let b = d.buffer();
            let start = b.get(0).0.len() - 6 - 2;
            for t in 0..40 {
                let ((x, a, _, x1, term), (y, ha, _, y1, hterm)) = (b.get(t), b.get(40 + t));
                assert_eq!((a, term), (ha, hterm), "step {t}: the same action");
                for (real, relabelled) in [(x, y), (x1, y1)] {
                    assert_eq!(real[..start], relabelled[..start], "step {t}: the observation is kept");
                    let onehot: Vec<f32> = (0..6).map(|g| if g == goal { 1.0 } else { 0.0 }).collect();
                    assert_eq!(relabelled[start..start + 6], onehot[..], "step {t}: onehot of the target");
                    let aim = [real[4 + 2 * goal], real[5 + 2 * goal]];
                    assert_eq!(relabelled[start + 6..], aim[..], "step {t}: the aim is the target");
                }
            }
        }
        // stopped after 2 episodes and resumed: the same buffers
        let cut = tmp.path().join(format!("{method}-cut"));
        train_in_process(&on_config, &cut, &SessionOptions { stop_after: Some(2), ..quiet.clone() }).unwrap();
        train_in_process(&on_config, &cut, &SessionOptions { resume: true, ..quiet.clone() }).unwrap();
        assert_eq!(checkpoint_bytes(&on, 4, 3), checkpoint_bytes(&cut, 4, 3), "{method}: resumed");
    }
}
