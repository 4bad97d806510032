//! `maal sweep`: expansion, resumption of an interrupted sweep, and errors naming the line.

use std::path::Path;

use maal::sweep::{expand, progress, run, status_lines, RunState, SweepOptions};
use maal_env_server::session::SessionOptions;
use maal_shared::config::Method;

/// `text` written to `file`, and the error its expansion gives.
fn expand_error(file: &Path, text: &str) -> String {
    std::fs::write(file, text).unwrap();
    format!("{:#}", expand(file).unwrap_err())
}

fn opts(out: &Path) -> SweepOptions {
    SweepOptions { out: out.to_path_buf(), jobs: 2, processes: false, quiet: true }
}

#[test]
fn the_bundled_quick_sweep_expands_to_the_papers_grid() {
    let runs = expand(&Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/quick.toml")).unwrap();
    // iql and ql: 2 seeds each; ql-maal: 2 betas x 2 P^i modes x 2 seeds
    assert_eq!(runs.len(), 2 + 2 + 8);
    let mut names: Vec<_> = runs.iter().map(|r| r.name.clone()).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), runs.len(), "run names are unique");
    assert!(runs.iter().filter(|r| !r.config.is_maal()).all(|r| r.config.beta == 0.0));
    assert_eq!(runs.iter().filter(|r| r.config.method == Some(Method::QlMaal) && r.config.beta == 0.1).count(), 4);
    assert!(runs.iter().all(|r| r.config.episodes == 100_000));
    let lfm = expand(&Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/lfm.toml")).unwrap();
    assert_eq!(lfm.len(), 5 * (1 + 1 + 6 + 6));
    // the Simple Navigation study, and its recognizer comparison, whose Boltzmann runs are the
    // study's (the neural learners' default recognizer since issue 26)
    let sn = expand(&Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/simple-navigation.toml")).unwrap();
    assert_eq!(sn.len(), 6 * 5);
    assert!(sn.iter().all(|r| r.config.episodes == 40_000 && r.config.recognizer.name() == "boltzmann"));
    let rec =
        expand(&Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/simple-navigation-recognizers.toml")).unwrap();
    assert_eq!(rec.len(), 2 * 5);
    let shared: Vec<_> = rec.iter().filter(|r| r.config.recognizer.name() == "boltzmann").collect();
    assert_eq!(shared.len(), 5);
    assert!(shared.iter().all(|r| sn.iter().any(|s| s.name == r.name && s.config == r.config)));
    // the baselines' studies and their quick variants: every baseline is a centralized trainer
    // named without beta or P^i, and runs at the paper's episode counts
    for (file, runs, episodes) in [
        ("baselines-maze.toml", 6 * 5, 250_000),
        ("baselines-maze-quick.toml", 10 * 2, 3000),
        ("baselines-navigation.toml", 10 * 5, 40_000),
        ("baselines-navigation-quick.toml", 10 * 2, 500),
    ] {
        let r = expand(&Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments").join(file)).unwrap();
        assert_eq!(r.len(), runs, "{file}");
        assert!(r.iter().all(|r| r.config.episodes == episodes), "{file}");
        for run in r.iter().filter(|r| r.config.algorithm.is_joint()) {
            assert!(
                run.name.ends_with(&format!("_{}_seed{}", run.config.method_name(), run.config.seed)),
                "{}",
                run.name
            );
        }
        assert!(r.iter().any(|r| r.config.algorithm.is_joint()) && r.iter().any(|r| r.config.is_maal()), "{file}");
    }
}

#[test]
fn recognizers_are_a_sweep_axis_and_a_base_recognizer_is_kept() {
    use maal_shared::config::RecognizerKind;
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("s.toml");
    let nav = "episodes = 50\n[base.env]\nkind = \"simple-navigation\"\n";
    // each neural method with both recognizers; the scripted agents take only Boltzmann
    std::fs::write(
        &file,
        format!("methods = [\"ddpg-maal\", \"scripted\"]\nrecognizers = [\"lstm\", \"boltzmann\"]\n{nav}"),
    )
    .unwrap();
    let runs = expand(&file).unwrap();
    let got: Vec<_> = runs.iter().map(|r| (r.name.as_str(), r.config.recognizer, r.config.method_name())).collect();
    assert_eq!(got.len(), 3, "{got:?}");
    // since issue 26 the shorthand ddpg-maal recognises with the Boltzmann model: the LSTM run
    // is the other one, named by its parts; the Boltzmann run keeps the study's name
    assert_eq!(got[0].1, RecognizerKind::Lstm);
    assert!(got[0].0.contains("ddpg-maal_lstm_"), "{got:?}");
    assert_eq!(got[0].2, "ddpg+lstm-maal", "named by its parts, not as the shorthand");
    assert_eq!(got[1].1, RecognizerKind::Boltzmann);
    assert!(got[1].0.contains("_ddpg-maal_beta") && !got[1].0.contains("boltzmann"), "{got:?}");
    assert_eq!(got[1].2, "ddpg-maal");
    assert_eq!((got[2].1, got[2].2.as_str()), (RecognizerKind::Boltzmann, "scripted"));
    // without the axis, [base]'s recognizer is kept (it was replaced by the method's own)
    std::fs::write(
        &file,
        "methods = [\"ddpg\"]\nepisodes = 50\n[base]\nrecognizer = \"boltzmann\"\n[base.env]\nkind = \"simple-navigation\"\n",
    )
    .unwrap();
    let runs = expand(&file).unwrap();
    assert_eq!(runs[0].config.recognizer, RecognizerKind::Boltzmann);
    // one listed recognizer a method does not take is an error naming the line
    std::fs::write(&file, format!("methods = [\"ddpg\"]\n\nrecognizers = [\"dirichlet\"]\n{nav}")).unwrap();
    let e = format!("{:#}", expand(&file).unwrap_err());
    assert!(e.contains("s.toml, line 3") && e.contains("takes the recognizer"), "{e}");
    std::fs::write(&file, format!("methods = [\"ddpg\"]\nrecognizers = [\"oracle\"]\n{nav}")).unwrap();
    let e = format!("{:#}", expand(&file).unwrap_err());
    assert!(e.contains("line 2") && e.contains("unknown recognizer \"oracle\""), "{e}");
}

/// A sweep's Simple Navigation runs get the domain's discount for their learner (0.95) unless
/// [base] or the variant sets it; the maze's keep CleanRL's 0.99.
#[test]
fn a_sweep_gives_simple_navigation_its_discount_unless_it_sets_one() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("g.toml");
    std::fs::write(
        &file,
        "methods = [\"dqn-maal\", \"td3\"]\nepisodes = 50\n[base.env]\nkind = \"simple-navigation\"\n\
         [variants.own]\nenv = {}\n[variants.set]\ntd3 = { gamma = 0.9 }\n",
    )
    .unwrap();
    let got: Vec<_> =
        expand(&file).unwrap().iter().map(|r| (r.name.clone(), r.config.dqn.gamma, r.config.td3.gamma)).collect();
    let find = |part: &str| got.iter().find(|g| g.0.contains(part)).unwrap_or_else(|| panic!("{part}: {got:?}"));
    assert_eq!(find("_own_dqn-maal").1, 0.95);
    assert_eq!(find("_own_td3_").2, 0.95);
    assert_eq!(find("_set_dqn-maal").1, 0.95);
    assert_eq!(find("_set_td3_").2, 0.9);
    std::fs::write(&file, "methods = [\"dqn-maal\"]\nepisodes = 50\n").unwrap();
    assert_eq!(expand(&file).unwrap()[0].config.dqn.gamma, 0.99);
}

#[test]
fn an_interrupted_sweep_finishes_with_the_same_results() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("s.toml");
    std::fs::write(&file, "methods = [\"ql-maal\"]\nbetas = [0.1]\npi = [\"centralized\"]\nseeds = [0, 1]\nepisodes = 600\n[base]\ncheckpoint_every = 200\n").unwrap();
    let runs = expand(&file).unwrap();
    let (whole, part) = (tmp.path().join("whole"), tmp.path().join("part"));
    run(&runs, &opts(&whole)).unwrap();
    // interrupt the first run after 330 episodes (its last checkpoint is at 200)
    let first = &runs[0];
    maal::runner::train_in_process(
        &first.config,
        &part.join(&first.name),
        &SessionOptions { quiet: true, stop_after: Some(330), ..Default::default() },
    )
    .unwrap();
    let states = run(&runs, &opts(&part)).unwrap();
    assert_eq!(states.iter().map(|s| s.1).collect::<Vec<_>>(), vec![RunState::Resumable, RunState::Fresh]);
    for r in &runs {
        let a = std::fs::read_to_string(whole.join(&r.name).join("metrics.csv")).unwrap();
        let b = std::fs::read_to_string(part.join(&r.name).join("metrics.csv")).unwrap();
        assert_eq!(a, b, "{}", r.name);
    }
    // a finished sweep is skipped, run by run
    let again = run(&runs, &opts(&part)).unwrap();
    assert!(again.iter().all(|s| s.1 == RunState::Finished));
}

/// `[variants.NAME]` lays its fields over `[base]` (tables merge key by key), names the runs
/// and tags their configs, so `maal report` keeps the variants apart.
#[test]
fn variants_lay_their_fields_over_base_and_are_reported_apart() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("v.toml");
    std::fs::write(
        &file,
        "methods = [\"ql-maal\", \"iql\"]\nseeds = [0, 1]\nepisodes = 300\n[base]\neval_every = 100\n[base.learner]\nalpha = 0.3\ngamma = 0.9\n\
         [variants.paper]\nlearner = { alpha = 0.1 }\n[variants.fast]\nlearner = { alpha = 0.5, hindsight = true }\n",
    )
    .unwrap();
    let runs = expand(&file).unwrap();
    assert_eq!(runs.len(), 2 * 2 * 2);
    let paper = runs.iter().find(|r| r.name == "default_paper_ql-maal_beta0.01_observer-model_seed1").unwrap();
    assert_eq!((paper.config.learner.alpha, paper.config.learner.gamma, paper.config.eval_every), (0.1, 0.9, 100));
    assert_eq!(paper.config.tag.as_deref(), Some("paper"));
    let fast = runs.iter().find(|r| r.name == "default_fast_iql_beta0_observer-model_seed0").unwrap();
    assert_eq!((fast.config.learner.alpha, fast.config.learner.gamma), (0.5, 0.9));
    run(&runs, &opts(tmp.path().join("out").as_path())).unwrap();
    let rows = maal::report::table(&maal::report::load_runs(&tmp.path().join("out")).unwrap());
    let labels: Vec<&str> = rows.iter().map(|r| r.label.as_str()).collect();
    assert_eq!(
        labels,
        [
            "iql {fast}",
            "iql {paper}",
            "ql-maal beta=0.01 observer-model {fast}",
            "ql-maal beta=0.01 observer-model {paper}"
        ]
    );
    assert!(rows.iter().all(|r| r.seeds == 2 && r.greedy.is_some()));
    let e = expand_error(&file, "methods = [\"ql\"]\n[variants.\"a b\"]\nlearner = { alpha = 0.5 }\n");
    assert!(e.contains("variant name \"a b\""), "{e}");
    let e = expand_error(&file, "methods = [\"ql\"]\n[variants.x]\nlearner = { alpah = 0.5 }\n");
    assert!(e.contains("[variants.x] over [base]") && e.contains("alpah"), "{e}");
    // a field that the grid sets for every run is refused where the file sets it, not dropped
    let e = expand_error(&file, "methods = [\"ql-maal\"]\nbetas = [0.01]\n[variants.x]\n\nbeta = 0.0\n");
    assert!(e.contains("v.toml, line 5: [variants.x] sets `beta`") && e.contains("`betas`"), "{e}");
    let e = expand_error(&file, "methods = [\"ql\"]\n[base]\nseed = 3\n[variants.x]\n");
    assert!(e.contains("v.toml, line 3: [base] sets `seed`") && e.contains("`seeds`"), "{e}");
    let e = expand_error(&file, "methods = [\"ql\"]\nepisodes = 10\n[base]\nepisodes = 20\n");
    assert!(e.contains("v.toml, line 4: [base] sets `episodes`"), "{e}");
    // without a top-level `episodes`, [base] sets them
    std::fs::write(&file, "methods = [\"ql\"]\n[base]\nepisodes = 20\n").unwrap();
    assert_eq!(expand(&file).unwrap()[0].config.episodes, 20);
    // a policy input the variant chooses stays, where the method's shorthand would set its own
    std::fs::write(&file, "methods = [\"ql-maal\"]\n[variants.norip]\nrecognition_in_policy = false\n[variants.own]\n")
        .unwrap();
    let runs = expand(&file).unwrap();
    let input: Vec<bool> = runs.iter().map(|r| r.config.recognition_in_policy).collect();
    assert_eq!(input, [false, true]);
    assert_eq!((runs[0].config.method, runs[1].config.method), (None, Some(Method::QlMaal)));
}

#[test]
fn bad_sweep_files_name_the_line() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("bad.toml");
    let e = expand_error(&file, "# a sweep\nmethods = [\"ql\",\n  \"dqn-plus\"]\n");
    assert!(e.contains("bad.toml, line 3") && e.contains("unknown method \"dqn-plus\""), "{e}");
    let e = expand_error(&file, "methods = [\"ql-maal\"]\n\nbetas = [0.01, -0.5]\n");
    assert!(e.contains("bad.toml, line 3") && e.contains("beta -0.5"), "{e}");
    let e = expand_error(&file, "methods = [\"ql-maal\"]\npi = [\"psychic\"]\n");
    assert!(e.contains("line 2") && e.contains("unknown P^i mode"), "{e}");
    let e = expand_error(&file, "methods = [\"ql-maal\"]\nbetaz = [1.0]\n");
    assert!(e.contains("betaz") && e.contains("line 2"), "{e}");
    // a key of another domain under [base], or under a variant, as a config file refuses it
    std::fs::write(
        &file,
        "methods = [\"ql-maal\"]\n[base]\nepisodes = 10\n[base.env]\nkind = \"maze\"\nlandmarks = 4\n",
    )
    .unwrap();
    let e = format!("{:#}", expand(&file).unwrap_err());
    assert!(e.contains("bad.toml:6: base.env.landmarks: configures the simple-navigation only"), "{e}");
    std::fs::write(
        &file,
        "methods = [\"td3-maal\"]\n[base.env]\nkind = \"simple-navigation\"\n[variants.a]\nfollowers = 2\n",
    )
    .unwrap();
    let e = format!("{:#}", expand(&file).unwrap_err());
    assert!(e.contains("bad.toml:5: variants.a.followers: configures the maze only"), "{e}");
    // at its default value a foreign key changes nothing and is let through, as in a config file
    std::fs::write(&file, "methods = [\"ql-maal\"]\n[base.env]\nkind = \"maze\"\nlandmarks = 6\n").unwrap();
    assert!(expand(&file).is_ok());
}

#[test]
fn a_sweep_across_processes_equals_the_in_process_sweep() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("s.toml");
    std::fs::write(
        &file,
        "methods = [\"ql-maal\"]\nbetas = [0.1]\npi = [\"centralized\", \"observer-model\"]\nepisodes = 200\n",
    )
    .unwrap();
    let runs = expand(&file).unwrap();
    let (mp, ip) = (tmp.path().join("mp"), tmp.path().join("ip"));
    {
        // `maal sweep --processes` as its own process: the launcher installs SIGINT/SIGTERM
        // handlers, which in this test binary would outlive the test
        let _serial = crate::common::serial();
        let o = crate::common::maal(&[
            "sweep",
            file.to_str().unwrap(),
            "--processes",
            "--jobs",
            "1",
            "--quiet",
            "--out",
            mp.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", crate::common::text(&o));
    }
    run(&runs, &opts(&ip)).unwrap();
    for r in &runs {
        let a = std::fs::read_to_string(mp.join(&r.name).join("metrics.csv")).unwrap();
        assert_eq!(a, std::fs::read_to_string(ip.join(&r.name).join("metrics.csv")).unwrap(), "{}", r.name);
    }
}

/// `maal sweep FILE --status` reads each run's folder: a finished run (its wall time and
/// score), a partial one (its episodes, how long ago it wrote them, and the checkpoint a resume
/// starts from), one with rows but no checkpoint, and one not started; then the episodes kept.
#[test]
fn the_status_tells_finished_partial_and_not_started_runs_apart() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("s.toml");
    std::fs::write(&file, "methods = [\"ql\"]\nseeds = [0, 1, 2, 3]\nepisodes = 300\n[base]\ncheckpoint_every = 100\n")
        .unwrap();
    let runs = expand(&file).unwrap();
    let out = tmp.path().join("out");
    let quiet = SessionOptions { quiet: true, ..Default::default() };
    maal::runner::train_in_process(&runs[0].config, &out.join(&runs[0].name), &quiet).unwrap();
    let stop = SessionOptions { stop_after: Some(250), ..quiet.clone() };
    maal::runner::train_in_process(&runs[1].config, &out.join(&runs[1].name), &stop).unwrap();
    // stopped before its first checkpoint
    let early = SessionOptions { stop_after: Some(60), ..quiet };
    maal::runner::train_in_process(&runs[2].config, &out.join(&runs[2].name), &early).unwrap();
    let _ = std::fs::remove_dir_all(out.join(&runs[2].name).join("checkpoints"));

    let now = std::time::SystemTime::now();
    let p = progress(&runs, &out, now);
    use RunState::*;
    assert_eq!(p.iter().map(|r| r.state).collect::<Vec<_>>(), [Finished, Resumable, Fresh, Fresh]);
    assert_eq!(p.iter().map(|r| r.episodes).collect::<Vec<_>>(), [300, 250, 60, 0]);
    assert_eq!(p.iter().map(|r| r.checkpoint).collect::<Vec<_>>(), [Some(300), Some(200), None, None]);
    assert_eq!(p.iter().map(|r| r.kept()).collect::<Vec<_>>(), [300, 200, 0, 0]);
    assert!(p[0].wall_s.is_some_and(|w| w > 0.0) && p[0].score.is_some());
    assert!(p[1].wall_s.is_none() && p[1].idle_s.is_some_and(|a| a < 60.0) && p[3].idle_s.is_none());
    let text = status_lines(&out, &p);
    let line = |k: usize| text.lines().find(|l| l.starts_with(&runs[k].name)).unwrap().to_string();
    assert!(line(0).contains("finished") && line(0).contains("score"), "{text}");
    assert!(
        line(1).contains("partial") && line(1).contains("250/300") && line(1).contains("resumes from episode 200"),
        "{text}"
    );
    assert!(line(2).contains("partial") && line(2).contains("no checkpoint yet: if stopped, starts again"), "{text}");
    assert!(line(3).contains("not started"), "{text}");
    assert!(
        text.contains("4 runs in")
            && text.contains(
                "1 finished, 2 partial, 1 not started; 500 of 1200 episodes finished or checkpointed (41.7%)"
            ),
        "{text}"
    );
    // an hour later the partial run says so
    let later = status_lines(&out, &progress(&runs, &out, now + std::time::Duration::from_secs(3600)));
    assert!(later.contains("metrics.csv written 1 h 0 min ago; if stopped, resumes from episode 200"), "{later}");

    // the command prints the same and runs nothing; a folder that is not there is named
    let bin = env!("CARGO_BIN_EXE_maal");
    let o = std::process::Command::new(bin).args(["sweep", "--status", "--out"]).arg(&out).arg(&file).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("500 of 1200 episodes"));
    assert!(!out.join(&runs[3].name).exists());
    let missing = tmp.path().join("nowhere");
    let o =
        std::process::Command::new(bin).args(["sweep", "--status", "--out"]).arg(&missing).arg(&file).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("nowhere"), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `maal sweep FILE --emit slurm` (issue 30 item 4): a job-array script with one task per
/// run, and each task, run here with the index Slurm would give it, runs exactly that run into
/// the sweep's folder, every index in turn (and `maal report` reads the folder); a second run
/// of the same task finds it done and leaves it as it was.
#[test]
fn a_slurm_array_task_runs_exactly_its_run() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("s.toml");
    std::fs::write(&file, "methods = [\"ql\", \"iql\"]\nseeds = [0, 1]\nepisodes = 200\n").unwrap();
    let runs = expand(&file).unwrap();
    assert_eq!(runs.len(), 4);
    let out = tmp.path().join("out");
    let maal = env!("CARGO_BIN_EXE_maal");
    let o = std::process::Command::new(maal)
        .args(["sweep", file.to_str().unwrap(), "--emit", "slurm", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let script = String::from_utf8(o.stdout).unwrap();
    for line in ["#!/bin/bash", "#SBATCH --array=0-3", "#SBATCH --cpus-per-task=1", "--index \"$SLURM_ARRAY_TASK_ID\""]
    {
        assert!(script.contains(line), "{line} in:\n{script}");
    }
    assert!(script.contains(&format!("#SBATCH --output={}/slurm-%A_%a.out", out.display())), "{script}");
    assert!(!out.exists(), "emitting runs nothing");
    let path = tmp.path().join("job.sh");
    std::fs::write(&path, &script).unwrap();
    let task = |k: usize| {
        let o =
            std::process::Command::new("bash").arg(&path).env("SLURM_ARRAY_TASK_ID", k.to_string()).output().unwrap();
        assert!(o.status.success(), "task {k}: {}", String::from_utf8_lossy(&o.stderr));
    };
    let made = || {
        let mut v: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .flatten()
            .filter(|e| e.path().is_dir())
            .map(|e| e.file_name().to_string_lossy().to_string())
            .collect();
        v.sort();
        v
    };
    task(2);
    assert_eq!(made(), vec![runs[2].name.clone()], "task 2 ran run 2 only");
    let metrics = out.join(&runs[2].name).join("metrics.csv");
    let first = (std::fs::read(&metrics).unwrap(), std::fs::metadata(&metrics).unwrap().modified().unwrap());
    task(2);
    let again = (std::fs::read(&metrics).unwrap(), std::fs::metadata(&metrics).unwrap().modified().unwrap());
    assert_eq!(first, again, "task 2 again finds its run done and leaves it");
    let summary = std::fs::read_to_string(out.join(&runs[2].name).join("summary.json")).unwrap();
    assert!(summary.contains("\"episodes\": 200"), "{summary}");
    // every other index adds exactly its own run
    for k in [0, 3, 1] {
        let before = made();
        task(k);
        let mut want = before.clone();
        want.push(runs[k].name.clone());
        want.sort();
        assert_eq!(made(), want, "task {k} ran run {k} only");
    }
    // the layout maal report reads: one row per method over its two seeds
    let o = std::process::Command::new(maal).args(["report", out.to_str().unwrap()]).output().unwrap();
    let table = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(table.lines().any(|l| l.starts_with("| ql ") && l.contains("| 2 |")), "{table}");
    assert!(table.lines().any(|l| l.starts_with("| iql ") && l.contains("| 2 |")), "{table}");
    // across processes: a task's CPUs are the env-server and one per agent (the maze's 2)
    let o = std::process::Command::new(maal)
        .args(["sweep", file.to_str().unwrap(), "--emit", "slurm", "--processes", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let script = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success() && script.contains("#SBATCH --cpus-per-task=3"), "{script}");
    assert!(script.contains("--index \"$SLURM_ARRAY_TASK_ID\"") && script.contains(" --processes"), "{script}");
    let o = std::process::Command::new(maal).args(["sweep", file.to_str().unwrap(), "--index", "4"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--index 4") && err.contains("has 4 runs (0 to 3)"), "{err}");
}

/// A run whose lock another live process of this host holds is left to it: the sweep runs
/// the rest, then names the run and the lock. Once that process is gone, the lock is taken
/// over and the run made; no lock is left behind.
#[test]
fn a_run_locked_by_another_live_process_is_left_to_it() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("l.toml");
    std::fs::write(&file, "methods = [\"ql-maal\"]\nseeds = [0, 1]\nepisodes = 50\n").unwrap();
    let runs = expand(&file).unwrap();
    let out = tmp.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    let mut holder = std::process::Command::new("sleep").arg("30").spawn().unwrap();
    let mut host = [0u8; 256];
    // SAFETY: the buffer is valid for its length
    assert_eq!(unsafe { libc::gethostname(host.as_mut_ptr().cast(), host.len()) }, 0);
    let host = String::from_utf8_lossy(&host[..host.iter().position(|&b| b == 0).unwrap()]).into_owned();
    let lock = out.join(format!("{}.lock", runs[0].name));
    std::fs::write(&lock, format!("{} {host}\n", holder.id())).unwrap();
    let e = format!("{:#}", run(&runs, &opts(&out)).unwrap_err());
    assert!(e.contains("1 run(s) left to another process") && e.contains(&runs[0].name), "{e}");
    assert!(e.contains(&format!("process {} on this host", holder.id())), "{e}");
    assert!(out.join(&runs[1].name).join("summary.json").exists(), "the other run ran");
    assert!(!out.join(&runs[0].name).exists(), "the locked run was not touched");
    holder.kill().unwrap();
    holder.wait().unwrap();
    // its process is gone: the lock is stale, taken over, and removed at the end
    let states = run(&runs, &opts(&out)).unwrap();
    assert!(out.join(&runs[0].name).join("summary.json").exists());
    assert_eq!(states.iter().map(|s| s.1).collect::<Vec<_>>(), vec![RunState::Fresh, RunState::Finished]);
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "lock"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
