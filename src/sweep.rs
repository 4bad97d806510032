//! `maal sweep FILE.toml`: methods x betas x P^i modes x seeds x mazes, run in parallel, each in
//! its own run directory, resumable (finished runs are skipped, interrupted ones resume from
//! their checkpoint), each run under a lock beside its folder ([`RunLock`]), with one progress
//! bar for the whole sweep. `--status` runs nothing and
//! prints each run's progress from its folder ([`progress`], [`status_lines`]).
//!
//! Expansion: every method runs for every seed and maze. The MAAL methods (`ql-maal`,
//! `sarsa-maal`) also run for every beta and every P^i mode. `iql` and `ql` have beta 0, so
//! they run once per seed and maze, with the first listed P^i mode; that mode only decides which
//! estimator's error is logged. `recognizers = ["lstm", "boltzmann"]` runs each method with each
//! listed recognizer it takes (a run with another than the method's own is named
//! `..._<method>_<recognizer>_...` and reported as `<algorithm>+<recognizer>`); without the list,
//! a `recognizer` under `[base]` is kept, else each method brings its own; so is a
//! `recognition_in_policy` (the run is then named by its variant, not the shorthand). Any other
//! `TrainConfig` field goes under `[base]`, except those the grid sets for every run (`method`,
//! `algorithm`, `beta`, `pi`, `seed`, `maze`, and `episodes` when the top level sets it): they
//! are refused there by line, since the grid would overwrite them.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Deserialize;
use toml::Spanned;

use maal_env_server::session::SessionOptions;
use maal_shared::config::{Method, PiMode, RecognizerKind, TrainConfig};

/// The sweep file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    methods: Vec<Spanned<String>>,
    #[serde(default)]
    betas: Vec<Spanned<f64>>,
    #[serde(default)]
    pi: Vec<Spanned<String>>,
    /// Plan recognizers to compare (Simple Navigation's neural learners: `lstm`, `boltzmann`);
    /// each method runs with each one it takes.
    #[serde(default)]
    recognizers: Vec<Spanned<String>>,
    #[serde(default)]
    seeds: Vec<u64>,
    /// Maze files (relative to the sweep file); `"default"` is the embedded maze.
    #[serde(default)]
    mazes: Vec<String>,
    episodes: Option<u64>,
    #[serde(default)]
    base: Option<toml::Table>,
    /// Named variants of `[base]` (an ablation): `[variants.NAME]` holds `TrainConfig` fields
    /// laid over `[base]` (tables merge key by key); every other axis runs for each variant.
    #[serde(default)]
    variants: Option<toml::Table>,
}

/// `over`'s keys laid over `into`, merging tables key by key.
fn merge(into: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (into.get_mut(k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            _ => {
                into.insert(k.clone(), v.clone());
            }
        }
    }
}

/// One run of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepRun {
    /// Folder name inside the sweep's output folder.
    pub name: String,
    pub config: TrainConfig,
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Each name of `items` parsed with `parse`, with its place in the file; an unknown one is an
/// error naming the line (`what` is the kind of name, `choices` the known ones).
fn parse_names<T>(
    items: &[Spanned<String>],
    parse: impl Fn(&str) -> Option<T>,
    what: &str,
    choices: &[&str],
    at: &dyn Fn(std::ops::Range<usize>) -> String,
) -> Result<Vec<(T, std::ops::Range<usize>)>> {
    items
        .iter()
        .map(|x| match parse(x.get_ref()) {
            Some(v) => Ok((v, x.span())),
            None => bail!("{}: unknown {what} {:?}; choose from {}", at(x.span()), x.get_ref(), choices.join(", ")),
        })
        .collect()
}

/// Read and expand a sweep file; errors name the file and line.
pub fn expand(path: &Path) -> Result<Vec<SweepRun>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read sweep file {}", path.display()))?;
    let f: SweepFile = toml::from_str(&text).map_err(|e| anyhow::anyhow!("sweep file {}: {e}", path.display()))?;
    let at = |span: std::ops::Range<usize>| format!("{}, line {}", path.display(), line_of(&text, span.start));
    let methods: Vec<Method> = parse_names(&f.methods, Method::parse, "method", &Method::ALL.map(|m| m.name()), &at)?
        .into_iter()
        .map(|(m, _)| m)
        .collect();
    if methods.is_empty() {
        bail!("{}: `methods` lists no method", path.display());
    }
    let mut betas = Vec::new();
    for b in &f.betas {
        let v = *b.get_ref();
        if !(v.is_finite() && v >= 0.0) {
            bail!("{}: beta {v} must be a non-negative number", at(b.span()));
        }
        betas.push(v);
    }
    if betas.is_empty() {
        betas.push(TrainConfig::default().beta);
    }
    let mut pis: Vec<PiMode> = parse_names(&f.pi, PiMode::parse, "P^i mode", &PiMode::ALL.map(|m| m.name()), &at)?
        .into_iter()
        .map(|(p, _)| p)
        .collect();
    if pis.is_empty() {
        pis.push(TrainConfig::default().pi);
    }
    let recognizers =
        parse_names(&f.recognizers, RecognizerKind::parse, "recognizer", &RecognizerKind::ALL.map(|m| m.name()), &at)?;
    let seeds = if f.seeds.is_empty() { vec![0] } else { f.seeds.clone() };
    let mazes = if f.mazes.is_empty() { vec!["default".to_string()] } else { f.mazes.clone() };
    let base_table = f.base.clone().unwrap_or_default();
    // one unnamed variant without `[variants]`
    let mut variants: Vec<(Option<String>, toml::Table)> = Vec::new();
    match &f.variants {
        None => variants.push((None, base_table.clone())),
        Some(v) => {
            if v.is_empty() {
                bail!("{}: [variants] names no variant", path.display());
            }
            for (name, over) in v {
                let ok = !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || "-.".contains(c));
                if !ok {
                    bail!("{}: variant name {name:?}: use letters, digits, '-' and '.'", path.display());
                }
                let toml::Value::Table(over) = over else {
                    bail!("{}: [variants.{name}] must be a table of TrainConfig fields", path.display());
                };
                let mut t = base_table.clone();
                merge(&mut t, over);
                variants.push((Some(name.clone()), t));
            }
        }
    }
    let mut runs = Vec::new();
    for (variant, table) in &variants {
        let what = variant.as_ref().map_or("[base]".to_string(), |v| format!("[variants.{v}] over [base]"));
        refuse_grid_keys(table, &text, path, variant.as_deref(), f.episodes.is_some())?;
        let base: TrainConfig =
            table.clone().try_into().map_err(|e| anyhow::anyhow!("sweep file {}: {what}: {e}", path.display()))?;
        // a key of another domain is refused as in a config file, named where the file sets it
        let prefixes = match variant {
            Some(v) => vec![format!("variants.{v}."), "base.".to_string()],
            None => vec!["base.".to_string()],
        };
        let prefixes: Vec<&str> = prefixes.iter().map(String::as_str).collect();
        base.refuse_foreign_keys_in(table, &text, path, &prefixes)
            .map_err(|e| anyhow::anyhow!("{}", e.to_string().replacen("config file", "sweep file", 1)))?;
        let base = TrainConfig { tag: variant.clone(), ..base };
        let base_recognizer = table.contains_key("recognizer").then_some(base.recognizer);
        expand_variant(
            path,
            &text,
            &f,
            table,
            &base,
            base_recognizer,
            &methods,
            &betas,
            &pis,
            &recognizers,
            &seeds,
            &mazes,
            &mut runs,
        )?;
    }
    Ok(runs)
}

/// The fields that the sweep's grid sets for every run, each with the top-level key that sets
/// it: under `[base]` or a variant they would be overwritten without a word, so they are refused.
const GRID_KEYS: [(&str, &str); 7] = [
    ("method", "methods"),
    ("algorithm", "methods"),
    ("beta", "betas"),
    ("pi", "pi"),
    ("seed", "seeds"),
    ("maze", "mazes"),
    ("episodes", "episodes"),
];

/// An error naming the line where `[base]` or `[variants.NAME]` sets a field of the grid
/// (`episodes` only when the top level sets it too).
fn refuse_grid_keys(
    table: &toml::Table,
    text: &str,
    path: &Path,
    variant: Option<&str>,
    top_episodes: bool,
) -> Result<()> {
    for (key, axis) in GRID_KEYS {
        if !table.contains_key(key) || (key == "episodes" && !top_episodes) {
            continue;
        }
        let sections = variant.map(|v| format!("variants.{v}")).into_iter().chain(["base".to_string()]);
        let (section, line) = sections
            .filter_map(|s| maal_shared::config::key_line(text, &format!("{s}.{key}")).map(|l| (s, l)))
            .next()
            .unwrap_or(("base".to_string(), 1));
        bail!(
            "{}, line {line}: [{section}] sets `{key}`, which the sweep's grid sets for every run \
             (the top-level `{axis}`): list it there, or run the value as a sweep of its own",
            path.display()
        );
    }
    Ok(())
}

/// The runs of one variant (`base` already holds it), appended to `runs`.
#[allow(clippy::too_many_arguments)]
fn expand_variant(
    path: &Path,
    text: &str,
    f: &SweepFile,
    table: &toml::Table,
    base: &TrainConfig,
    base_recognizer: Option<RecognizerKind>,
    methods: &[Method],
    betas: &[f64],
    pis: &[PiMode],
    recognizers: &[(RecognizerKind, std::ops::Range<usize>)],
    seeds: &[u64],
    mazes: &[String],
    runs: &mut Vec<SweepRun>,
) -> Result<()> {
    let at = |span: std::ops::Range<usize>| format!("{}, line {}", path.display(), line_of(text, span.start));
    let variant = base.tag.as_ref().map_or(String::new(), |v| format!("_{v}"));
    let dir = path.parent().unwrap_or(Path::new("."));
    for maze in mazes {
        // a domain without mazes is named by its kind
        let (maze_path, maze_tag) = if base.env.kind != maal_shared::config::EnvKind::Maze {
            (None, base.env.kind.name().to_string())
        } else if maze == "default" {
            (None, "default".to_string())
        } else {
            let p = dir.join(maze);
            let tag = p.file_stem().map_or("maze".into(), |s| s.to_string_lossy().to_string());
            (Some(p), tag)
        };
        for &method in methods {
            let combos: Vec<(f64, PiMode)> = if method.is_maal() {
                betas.iter().flat_map(|&b| pis.iter().map(move |&p| (b, p))).collect()
            } else {
                vec![(0.0, pis[0])]
            };
            let (algorithm, own, _) = method.parts(base.env.kind);
            let offered = base.env.kind.recognizers(algorithm);
            let method_recognizers: Vec<RecognizerKind> = if recognizers.is_empty() {
                vec![base_recognizer.filter(|r| offered.contains(r)).unwrap_or(own)]
            } else {
                let mut v = Vec::new();
                for (kind, span) in recognizers {
                    if offered.contains(kind) {
                        v.push(*kind);
                    } else if recognizers.len() == 1 {
                        bail!(
                            "{}: method {} on {} takes the recognizer {}, not {}",
                            at(span.clone()),
                            method.name(),
                            base.env.kind.name(),
                            offered.iter().map(|r| r.name()).collect::<Vec<_>>().join(" or "),
                            kind.name()
                        );
                    }
                }
                // a method that takes none of several listed ones keeps its own
                if v.is_empty() {
                    v.push(own);
                }
                v
            };
            for (beta, pi) in combos {
                for &recognizer in &method_recognizers {
                    for &seed in seeds {
                        let mut c = base.clone();
                        c.apply_method(method);
                        // the domain's discount for the learner, unless the file sets it
                        c.fit_discount(Some(table));
                        c.recognizer = recognizer;
                        // a policy input the file chooses itself stays (as in a config file)
                        let own_input = table.contains_key("recognition_in_policy")
                            && base.recognition_in_policy != c.recognition_in_policy;
                        if own_input {
                            c.recognition_in_policy = base.recognition_in_policy;
                        }
                        if recognizer != own || own_input {
                            // the shorthand names its own recognizer and policy input; this
                            // run is another
                            c.method = None;
                        }
                        c.beta = beta;
                        c.pi = pi;
                        c.seed = seed;
                        c.maze = maze_path.clone();
                        if let Some(e) = f.episodes {
                            c.episodes = e;
                        }
                        c.apply_smoke_cap();
                        c.validate().map_err(|e| anyhow::anyhow!("sweep file {}: {e}", path.display()))?;
                        let tag = if recognizer == own { String::new() } else { format!("_{}", recognizer.name()) };
                        let name = if algorithm.is_joint() {
                            // a baseline has no beta, no P^i and no recognizer
                            format!("{maze_tag}{variant}_{}_seed{seed}", method.name())
                        } else {
                            format!("{maze_tag}{variant}_{}{tag}_beta{beta}_{}_seed{seed}", method.name(), pi.name())
                        };
                        runs.push(SweepRun { name, config: c });
                    }
                }
            }
        }
    }
    Ok(())
}

/// What to do with a run's folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunState {
    Finished,
    Resumable,
    Fresh,
}

/// A run is finished when its summary covers all its episodes, resumable when it has a
/// complete checkpoint.
pub fn run_state(dir: &Path, config: &TrainConfig) -> RunState {
    let summary = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    if summary.and_then(|s| s["episodes"].as_u64()) == Some(config.episodes) {
        return RunState::Finished;
    }
    let rd = maal_shared::rundir::RunDir { root: dir.to_path_buf() };
    if matches!(rd.latest_checkpoint(), Ok(Some(_))) && dir.join("config.toml").exists() {
        RunState::Resumable
    } else {
        RunState::Fresh
    }
}

/// Options of `maal sweep`.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    pub out: PathBuf,
    pub jobs: usize,
    /// Run every training across processes (`maal launch`) instead of in this process.
    pub processes: bool,
    pub quiet: bool,
}

/// Run every run of the sweep that is not finished; returns (run, finished now) pairs.
pub fn run(runs: &[SweepRun], opts: &SweepOptions) -> Result<Vec<(String, RunState)>> {
    if opts.processes {
        for r in runs {
            crate::joint::refuse_across_processes(&r.config).with_context(|| format!("--processes: run {}", r.name))?;
        }
    }
    std::fs::create_dir_all(&opts.out).with_context(|| format!("creating {}", opts.out.display()))?;
    let states: Vec<RunState> = runs.iter().map(|r| run_state(&opts.out.join(&r.name), &r.config)).collect();
    let total: u64 = runs.iter().map(|r| r.config.episodes).sum();
    // episodes already behind us: finished runs in full, resumable ones up to their checkpoint
    let done_already: u64 = runs
        .iter()
        .zip(&states)
        .map(|(r, s)| match s {
            RunState::Finished => r.config.episodes,
            RunState::Resumable => {
                let rd = maal_shared::rundir::RunDir { root: opts.out.join(&r.name) };
                rd.latest_checkpoint().ok().flatten().unwrap_or(0)
            }
            RunState::Fresh => 0,
        })
        .sum();
    let progress = Arc::new(AtomicU64::new(done_already));
    let bar = if opts.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(total);
        b.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} episodes of the sweep, eta {eta} {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b
    };
    // seed by seed (the file's order within a seed), so that a sweep stopped early has every
    // method for its first seeds
    let mut order: Vec<usize> = (0..runs.len()).collect();
    order.sort_by_key(|&i| runs[i].config.seed);
    let next = AtomicUsize::new(0);
    let errors = Mutex::new(Vec::new());
    // runs whose lock another live process on this host holds: (name, what holds it)
    let busy = Mutex::new(Vec::new());
    let finished = AtomicUsize::new(states.iter().filter(|s| **s == RunState::Finished).count());
    std::thread::scope(|scope| {
        for _ in 0..opts.jobs.max(1) {
            scope.spawn(|| {
                while let Some(&i) = order.get(next.fetch_add(1, Ordering::Relaxed)) {
                    let r = &runs[i];
                    if states[i] == RunState::Finished {
                        continue;
                    }
                    let dir = opts.out.join(&r.name);
                    let _lock = match RunLock::acquire(&opts.out, &r.name) {
                        Ok(Ok(lock)) => lock,
                        Ok(Err(holder)) => {
                            busy.lock().unwrap_or_else(|p| p.into_inner()).push((r.name.clone(), holder));
                            continue;
                        }
                        Err(e) => {
                            errors.lock().unwrap_or_else(|p| p.into_inner()).push(format!("{}: {e:#}", r.name));
                            continue;
                        }
                    };
                    // with the lock, the run's folder as it is now (another sweep may have
                    // finished or started it since this one looked)
                    let state = run_state(&dir, &r.config);
                    if state == RunState::Finished {
                        finished.fetch_add(1, Ordering::Relaxed);
                        continue;
                    }
                    let resume = state == RunState::Resumable;
                    if !resume {
                        let _ = std::fs::remove_dir_all(&dir);
                    }
                    match run_one(r, &dir, resume, opts, &progress) {
                        Ok(()) => {
                            finished.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(e) => {
                            errors.lock().unwrap_or_else(|p| p.into_inner()).push(format!("{}: {e:#}", r.name));
                        }
                    }
                }
            });
        }
        let settled = || {
            finished.load(Ordering::Relaxed) + errors.lock().map_or(0, |e| e.len()) + busy.lock().map_or(0, |b| b.len())
        };
        while settled() < runs.len() {
            bar.set_position(progress.load(Ordering::Relaxed).min(total));
            bar.set_message(format!("{}/{} runs", finished.load(Ordering::Relaxed), runs.len()));
            std::thread::sleep(Duration::from_millis(100));
        }
    });
    bar.finish_and_clear();
    let errors = errors.into_inner().unwrap_or_else(|p| p.into_inner());
    if !errors.is_empty() {
        bail!("{} run(s) failed:\n{}", errors.len(), errors.join("\n"));
    }
    // a run another process held may have finished meanwhile; the others are named
    let busy: Vec<String> = busy
        .into_inner()
        .unwrap_or_else(|p| p.into_inner())
        .into_iter()
        .filter_map(|(name, holder)| {
            let r = runs.iter().find(|r| r.name == name).expect("a run of this sweep");
            (run_state(&opts.out.join(&name), &r.config) != RunState::Finished).then(|| format!("{name}: {holder}"))
        })
        .collect();
    if !busy.is_empty() {
        bail!(
            "{} run(s) left to another process that is running them (each run's lock file is \
             {}/<run>.lock):\n{}\nrun the sweep again once it is done; the other runs are finished",
            busy.len(),
            opts.out.display(),
            busy.join("\n")
        );
    }
    Ok(runs.iter().zip(states).map(|(r, s)| (r.name.clone(), s)).collect())
}

/// A run's lock, `OUT/<run>.lock` beside its folder (a fresh run empties the folder itself),
/// holding the pid and host of the sweep that runs it; removed when dropped. Two sweeps into
/// one `--out` then never run the same run at once: the second leaves it to the first. A lock
/// whose process is gone (the same host, no such pid) or that another host wrote is taken
/// over: a Slurm task resubmitted on another node resumes its run without a hand to clear it.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
}

impl RunLock {
    /// The lock, or (`Err`) what holds it: a live process of this host other than this one.
    pub fn acquire(out: &Path, name: &str) -> Result<std::result::Result<RunLock, String>> {
        let path = out.join(format!("{name}.lock"));
        let me = format!("{} {}", std::process::id(), host_name());
        for _ in 0..2 {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut f) => {
                    use std::io::Write as _;
                    writeln!(f, "{me}").with_context(|| format!("writing {}", path.display()))?;
                    return Ok(Ok(RunLock { path }));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let text = std::fs::read_to_string(&path).unwrap_or_default();
                    let mut w = text.split_whitespace();
                    let (pid, host) = (w.next().and_then(|p| p.parse::<i32>().ok()), w.next().unwrap_or(""));
                    let alive = |pid: i32| {
                        // signal 0 checks that the process exists; EPERM means it does
                        // SAFETY: kill with signal 0 sends nothing
                        pid > 0
                            && (unsafe { libc::kill(pid, 0) } == 0
                                || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM))
                    };
                    match pid {
                        Some(p) if host == host_name() && p as u32 != std::process::id() && alive(p) => {
                            return Ok(Err(format!("process {p} on this host holds {}", path.display())));
                        }
                        // gone, another host's, or unreadable: take it over
                        _ => {
                            let _ = std::fs::remove_file(&path);
                        }
                    }
                }
                Err(e) => return Err(e).with_context(|| format!("creating the lock {}", path.display())),
            }
        }
        Ok(Err(format!("another process took {} at the same time", path.display())))
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// This machine's host name (empty if it cannot be read).
fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname writes at most that many bytes
    let ok = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0;
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    if ok {
        String::from_utf8_lossy(&buf[..end]).into_owned()
    } else {
        String::new()
    }
}

fn run_one(r: &SweepRun, dir: &Path, resume: bool, opts: &SweepOptions, progress: &Arc<AtomicU64>) -> Result<()> {
    if opts.processes {
        let plan = crate::launch::LaunchPlan {
            config: r.config.clone(),
            out: dir.to_path_buf(),
            resume,
            run_id: format!("{}-{}", crate::launch::fresh_run_id(), progress.load(Ordering::Relaxed) % 100_000),
            wait: maal_shared::transport::WaitStrategy::Yield,
            quiet: true,
            bin_dir: crate::launch::sibling_bin_dir()?,
            measure_exchange: false,
        };
        let start = if resume {
            maal_shared::rundir::RunDir { root: dir.to_path_buf() }.latest_checkpoint()?.unwrap_or(0)
        } else {
            0
        };
        crate::launch::launch(&plan)?;
        progress.fetch_add(r.config.episodes - start, Ordering::Relaxed);
    } else {
        let o = SessionOptions { quiet: true, resume, progress: Some(Arc::clone(progress)), ..Default::default() };
        crate::runner::train_in_process(&r.config, dir, &o)?;
    }
    Ok(())
}

/// A line per run: its state before this invocation and its last-window metrics.
pub fn report_lines(out: &Path, results: &[(String, RunState)]) -> String {
    let mut s = format!("{:<60} {:>9} {:>8} {:>8} {:>6} {:>6}\n", "run", "was", "success", "score", "PCR", "PTR");
    for (name, state) in results {
        let v = std::fs::read_to_string(out.join(name).join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
        let w = v.as_ref().map(|v| &v["last_window"]);
        let f = |k: &str| w.and_then(|w| w[k].as_f64()).map_or("-".to_string(), |x| format!("{x:.3}"));
        let was = match state {
            RunState::Finished => "finished",
            RunState::Resumable => "resumed",
            RunState::Fresh => "new",
        };
        s.push_str(&format!(
            "{name:<60} {was:>9} {:>8} {:>8} {:>6} {:>6}\n",
            f("success_rate"),
            f("score"),
            f("pcr"),
            f("ptr")
        ));
    }
    s
}

/// One run's progress as `maal sweep FILE --status` sees it, from its folder alone (nothing
/// is written and no lock is taken, so it can be asked while the sweep runs).
#[derive(Debug, Clone, PartialEq)]
pub struct RunProgress {
    pub name: String,
    pub state: RunState,
    /// Complete rows in `metrics.csv`: the episodes run so far (a running run flushes its rows
    /// at least every [`maal_shared::rundir::FLUSH_EVERY`]).
    pub episodes: u64,
    pub total: u64,
    /// The latest complete checkpoint: where a resume starts (rows after it are run again).
    pub checkpoint: Option<u64>,
    /// Seconds since `metrics.csv` was last written: a few while the run runs.
    pub idle_s: Option<f64>,
    /// A finished run's wall time and last-window score, from its `summary.json`.
    pub wall_s: Option<f64>,
    pub score: Option<f64>,
}

impl RunProgress {
    /// Episodes that stay done whatever happens next: all of a finished run's, a partial
    /// one's up to its checkpoint.
    pub fn kept(&self) -> u64 {
        match self.state {
            RunState::Finished => self.total,
            _ => self.checkpoint.unwrap_or(0).min(self.total),
        }
    }
}

fn complete_rows(path: &Path) -> u64 {
    // the header line, then one line per episode; a line being written has no newline yet
    std::fs::read(path).map_or(0, |b| (b.iter().filter(|&&c| c == b'\n').count() as u64).saturating_sub(1))
}

fn age_s(path: &Path, now: std::time::SystemTime) -> Option<f64> {
    let m = std::fs::metadata(path).and_then(|m| m.modified()).ok()?;
    Some(now.duration_since(m).map_or(0.0, |d| d.as_secs_f64()))
}

/// The progress of every run of the sweep under `out`.
pub fn progress(runs: &[SweepRun], out: &Path, now: std::time::SystemTime) -> Vec<RunProgress> {
    runs.iter()
        .map(|r| {
            let dir = out.join(&r.name);
            let state = run_state(&dir, &r.config);
            let rd = maal_shared::rundir::RunDir { root: dir.clone() };
            let finished = state == RunState::Finished;
            let summary = finished
                .then(|| std::fs::read_to_string(rd.summary()).ok())
                .flatten()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
            let metrics = rd.metrics();
            RunProgress {
                name: r.name.clone(),
                state,
                episodes: if finished { r.config.episodes } else { complete_rows(&metrics).min(r.config.episodes) },
                total: r.config.episodes,
                checkpoint: rd.latest_checkpoint().ok().flatten(),
                idle_s: age_s(&metrics, now),
                wall_s: summary.as_ref().and_then(|s| s["wall_time_s"].as_f64()),
                score: summary.as_ref().and_then(|s| s["last_window"]["score"].as_f64()),
            }
        })
        .collect()
}

fn duration_text(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {} s", s / 60, s % 60),
        _ => format!("{} h {} min", s / 3600, s % 3600 / 60),
    }
}

/// `maal sweep FILE --status`: a line per run and the sweep's totals.
pub fn status_lines(out: &Path, progress: &[RunProgress]) -> String {
    let mut s = format!("{:<50} {:>12} {:>21} {:>11}  detail\n", "run", "state", "episodes", "checkpoint");
    let mut counts = [0usize; 3];
    for p in progress {
        let pct = 100.0 * p.episodes as f64 / p.total.max(1) as f64;
        let (state, detail) = match p.state {
            RunState::Finished => {
                counts[0] += 1;
                let wall = p.wall_s.map_or("-".into(), duration_text);
                let score = p.score.map_or("-".into(), |x| format!("{x:.3}"));
                ("finished", format!("wall {wall}, score {score}"))
            }
            _ if p.episodes > 0 || p.checkpoint.is_some() => {
                counts[1] += 1;
                let written = p.idle_s.map_or("metrics.csv not written".into(), |a| {
                    format!("metrics.csv written {} ago", duration_text(a))
                });
                let resume = match p.checkpoint {
                    Some(c) => format!("if stopped, resumes from episode {c}"),
                    None => "no checkpoint yet: if stopped, starts again".into(),
                };
                ("partial", format!("{written}; {resume}"))
            }
            _ => {
                counts[2] += 1;
                ("not started", String::new())
            }
        };
        let ck = p.checkpoint.map_or("-".to_string(), |c| c.to_string());
        let eps = format!("{}/{} {pct:>3.0}%", p.episodes, p.total);
        s.push_str(format!("{:<50} {state:>12} {eps:>21} {ck:>11}  {detail}", p.name).trim_end());
        s.push('\n');
    }
    let kept: u64 = progress.iter().map(RunProgress::kept).sum();
    let total: u64 = progress.iter().map(|p| p.total).sum();
    s.push_str(&format!(
        "{} runs in {}: {} finished, {} partial, {} not started; {kept} of {total} episodes finished or checkpointed ({:.1}%)\n",
        progress.len(),
        out.display(),
        counts[0],
        counts[1],
        counts[2],
        100.0 * kept as f64 / total.max(1) as f64
    ));
    s
}

/// `maal sweep FILE --emit slurm`: a Slurm job-array script with one array task per run of
/// `runs` (task `k` runs `maal sweep FILE --index k`), every path absolute, the results in
/// `out` as a local sweep writes them (so `maal report OUT` reads them). A task that is
/// resubmitted resumes its run from its last checkpoint, and a finished run is skipped.
pub fn slurm_script(
    file: &Path,
    stem: &str,
    out: &Path,
    runs: &[SweepRun],
    processes: bool,
    maal: &Path,
) -> Result<String> {
    let abs = |p: &Path| -> Result<std::path::PathBuf> {
        Ok(if p.is_absolute() { p.to_path_buf() } else { std::env::current_dir()?.join(p) })
    };
    let (file, out) = (abs(file)?, abs(out)?);
    let cwd = std::env::current_dir()?;
    if runs.is_empty() {
        anyhow::bail!("{} has no runs to schedule", file.display());
    }
    // across processes a run has the env-server and one process per agent
    let processes_of = |c: &TrainConfig| match c.env.kind {
        maal_shared::config::EnvKind::Maze => c.followers.unwrap_or(1) + 2,
        _ => c.env.agents + 1,
    };
    let cpus = if processes { runs.iter().map(|r| processes_of(&r.config)).max().unwrap_or(3) } else { 1 };
    let q = |p: &Path| crate::cli::shell_word(&p.display().to_string());
    let flags = if processes { " --processes" } else { "" };
    Ok(format!(
        "#!/bin/bash
# {n} runs of {file}: one array task per run; written by `maal sweep {file} --emit slurm`.
# Submit: mkdir -p {out} && sbatch THIS_FILE (Slurm opens the log below before the script runs).
# Resubmitting resumes every unfinished run from its checkpoint; a finished one is skipped.
# Then: {maal} report {out}
#SBATCH --job-name=maal-{stem}
#SBATCH --array=0-{last}
#SBATCH --cpus-per-task={cpus}
#SBATCH --output={out_log}/slurm-%A_%a.out
set -euo pipefail
mkdir -p {out_q}
cd {cwd}
exec {maal} sweep {file_q} --out {out_q} --index \"$SLURM_ARRAY_TASK_ID\" --jobs 1 --quiet{flags}
",
        n = runs.len(),
        file = file.display(),
        maal = q(maal),
        out = q(&out),
        stem = stem,
        last = runs.len() - 1,
        cpus = cpus,
        out_log = out.display(),
        out_q = q(&out),
        cwd = q(&cwd),
        file_q = q(&file),
        flags = flags,
    ))
}
