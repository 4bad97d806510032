//! The env-server's side of a training run: the lockstep loop of docs/design.md §3, metrics, the run
//! directory and checkpoints. Agents are reached only through an [`AgentLink`], so the same loop
//! runs with the agents in this process (the in-process runner) or in their own processes.
//!
//! One episode: reset; then for t = 0, 1, ...: hand observation `t` to every agent and collect
//! exactly one action and one report per agent (the link validates who sent what), record the
//! metrics of step `t`, and step the environment, until the episode terminates or is truncated
//! (the agents still take the last observation, to learn and to see the revealed goal).

use std::path::PathBuf;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use maal_shared::config::TrainConfig;
use maal_shared::metrics::{
    EpisodeMetrics, EpisodeRecorder, MetricsLayout, RunAccumulator, WindowAccumulator, WindowSummary,
};
use maal_shared::rundir::{load_checkpoint, read_metrics_prefix, save_checkpoint, MetricsWriter, RunDir, RunDirError};
use maal_shared::seeding::{env_rng, Rng};
use maal_shared::spec::EnvSpec;
use maal_shared::tensorboard::{auto_every, TensorBoardWriter};
use maal_shared::wire::{
    ActionData, MessageHeader, Observation, StepReport, FLAG_EVAL, FLAG_SUCCESS, FLAG_TERMINATED, FLAG_TRUNCATED,
    MAX_AGENTS, MAX_FEATURES, NO_GOAL,
};

use crate::env::{EnvError, Environment, Observations, Outcome};

/// A failure of the agents' side, with the agent it concerns where known.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct LinkError {
    /// The agent at fault, if one is.
    pub agent: Option<usize>,
    pub message: String,
}

impl LinkError {
    pub fn agent(agent: usize, message: impl Into<String>) -> Self {
        LinkError { agent: Some(agent), message: message.into() }
    }
}

/// How the env-server reaches its agents.
pub trait AgentLink {
    /// Deliver observation `t` to every agent and collect, per agent, its report for step `t`
    /// and (unless the episode is over) its action for step `t`.
    fn exchange(
        &mut self,
        obs: &[Observation],
        actions: &mut [ActionData],
        reports: &mut [StepReport],
    ) -> Result<(), LinkError>;

    /// Have every agent write its checkpoint for `episodes` completed episodes into `dir`.
    fn checkpoint(&mut self, dir: &RunDir, episodes: u64) -> Result<(), LinkError>;

    /// The learners' state for the progress line (`loss 0.012 0.034`), when the agents are
    /// in reach (in one process).
    fn learner_note(&self) -> Option<String> {
        None
    }

    /// Whether the link needs the environment's global `state()` at every step (a centralized
    /// trainer); then [`AgentLink::observe_state`] gets it before each exchange.
    fn wants_state(&self) -> bool {
        false
    }

    /// The global state at step `t`, just before the exchange of observation `t`.
    fn observe_state(&mut self, _state: &[f32]) {}

    /// Whether the reports' beliefs come from this process's own agents, normalised by
    /// construction: then the session checks only their headers and shaped rewards. A link
    /// that receives reports from elsewhere (another process) keeps the default: every belief
    /// is validated, as untrusted input.
    fn beliefs_trusted(&self) -> bool {
        false
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    RunDir(#[from] RunDirError),
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("report from agent {agent} ({name}): {message}")]
    BadReport { agent: usize, name: String, message: String },
    #[error("domain {0}")]
    Spec(String),
    #[error("cannot resume {dir}: {message}")]
    Resume { dir: PathBuf, message: String },
}

/// The env side's checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EnvCheckpoint {
    pub next_episode: u64,
    pub rng: Rng,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunSummary {
    pub method: String,
    pub beta: f64,
    pub pi: String,
    pub seed: u64,
    pub episodes: u64,
    pub agents: Vec<String>,
    /// Metrics over the last `summary_window` fraction of episodes.
    pub last_window: WindowSummary,
    /// Metrics over all episodes.
    pub all_episodes: WindowSummary,
    /// Wall time of this invocation's episode loop (every episode, its metrics row, the
    /// checkpoints and evaluation blocks; not the start-up: building the domain and agents,
    /// loading a checkpoint, starting processes). A resumed run counts only the resumed part.
    pub wall_time_s: f64,
    pub episodes_this_invocation: u64,
    pub episodes_per_s: f64,
    pub env_steps_per_s: f64,
    pub resumed_from: Option<u64>,
    /// Lockstep round trip (observation out, every action and report back), when measured.
    #[serde(default)]
    pub exchange_us: Option<LatencySummary>,
    /// Peak resident memory, KiB (`VmHWM`): of the process that ran the session in process;
    /// for `maal launch`, the sum of the run's processes' own peaks (each in
    /// `peak_rss_by_process`). Flat in the episode count.
    #[serde(default)]
    pub peak_rss_kib: Option<u64>,
    /// For `maal launch`: each process's own peak, the env-server first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub peak_rss_by_process: Vec<ProcessPeak>,
    /// The last block of greedy evaluation episodes (`eval_every > 0`; every block is in
    /// `eval.csv`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eval: Option<EvalSummary>,
}

/// One block of greedy evaluation episodes.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalSummary {
    /// Training episodes done when the block ran.
    pub after_episodes: u64,
    pub window: WindowSummary,
}

impl EvalSummary {
    /// The summary's line, ending in a newline; `recognition` false for a baseline (no PCR,
    /// no PTR).
    pub fn to_text(&self, recognition: bool) -> String {
        let w = &self.window;
        let gap = w.oracle_gap.map_or("n/a (no success)".into(), |g| format!("{g:.3}"));
        let recognised = if recognition { format!("  PCR {:.3}  PTR {:.3}", w.pcr, w.ptr) } else { String::new() };
        format!(
            "greedy evaluation after {} episodes ({} episodes): success {:.3}  score {:.4}{recognised}  oracle gap {gap}  steps {:.2}\n",
            self.after_episodes, w.episodes, w.success_rate, w.score, w.mean_steps
        )
    }
}

pub use maal_shared::heap::peak_rss_kib;

/// One process's own peak resident memory (`VmHWM`, KiB), as a run across processes reports it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ProcessPeak {
    /// `env-server` or `agent <id>`.
    pub process: String,
    pub kib: u64,
}

/// "peak memory ..." for a summary: the one process's peak in process; across processes the
/// sum of the run's processes, each named.
fn peak_text(total: Option<u64>, by_process: &[ProcessPeak]) -> String {
    let mib = |k: u64| k as f64 / 1024.0;
    match total {
        None => String::new(),
        Some(k) if by_process.is_empty() => format!("\npeak memory {:.1} MiB (this process)", mib(k)),
        Some(k) => {
            let each: Vec<String> = by_process.iter().map(|p| format!("{} {:.1}", p.process, mib(p.kib))).collect();
            format!(
                "\npeak memory {:.1} MiB (the sum of the run's processes, each its own peak: {} MiB)",
                mib(k),
                each.join(", ")
            )
        }
    }
}

/// Median and 99th percentile of the lockstep round trip, in microseconds.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct LatencySummary {
    pub median: f64,
    pub p99: f64,
    pub samples: u64,
}

/// A histogram of durations with 0.1 us bins up to 10 ms (longer ones land in the last bin).
struct Latency {
    bins: Vec<u32>,
    n: u64,
}

impl Latency {
    const BIN_NS: u64 = 100;
    fn new() -> Self {
        Latency { bins: vec![0; 100_000], n: 0 }
    }
    fn add(&mut self, d: std::time::Duration) {
        let b = ((d.as_nanos() as u64) / Self::BIN_NS).min(self.bins.len() as u64 - 1) as usize;
        self.bins[b] += 1;
        self.n += 1;
    }
    fn quantile(&self, q: f64) -> f64 {
        let target = (q * self.n as f64).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (i, &c) in self.bins.iter().enumerate() {
            seen += c as u64;
            if seen >= target {
                return (i as u64 * Self::BIN_NS) as f64 / 1000.0;
            }
        }
        0.0
    }
    fn summary(&self) -> Option<LatencySummary> {
        (self.n > 0).then(|| LatencySummary { median: self.quantile(0.5), p99: self.quantile(0.99), samples: self.n })
    }
}

impl RunSummary {
    /// A summary a person can read at the end of a run.
    pub fn to_text(&self) -> String {
        let w = &self.last_window;
        let gap = w.oracle_gap.map_or("n/a (no success)".into(), |g| format!("{g:.3}"));
        if self.pi == NO_PI {
            // a centralized baseline: no recognition, no shaping
            return format!(
                "method {}, seed {}, {} episodes\n\
                 last {} episodes: success {:.3}  score {:.4}  oracle gap {}  steps {:.2}\n{}{}\
                 wall time {:.2} s for the loop of {} episodes (start-up excluded): {:.0} episodes/s, {:.0} env steps/s{}",
                self.method,
                self.seed,
                self.episodes,
                w.episodes,
                w.success_rate,
                w.score,
                gap,
                w.mean_steps,
                w.per_goal_text(),
                self.eval.as_ref().map_or(String::new(), |e| e.to_text(false)),
                self.wall_time_s,
                self.episodes_this_invocation,
                self.episodes_per_s,
                self.env_steps_per_s,
                peak_text(self.peak_rss_kib, &self.peak_rss_by_process)
            );
        }
        format!(
            "method {} (beta {}, P^i {}), seed {}, {} episodes\n\
             last {} episodes: success {:.3}  score {:.4}  PCR {:.3}  PTR {:.3}  oracle gap {}  estimator error {:.4}  steps {:.2}\n{}{}\
             wall time {:.2} s for the loop of {} episodes (start-up excluded): {:.0} episodes/s, {:.0} env steps/s{}",
            self.method, self.beta, self.pi, self.seed, self.episodes,
            w.episodes, w.success_rate, w.score, w.pcr, w.ptr, gap, w.estimator_error, w.mean_steps,
            w.per_goal_text(),
            self.eval.as_ref().map_or(String::new(), |e| e.to_text(true)),
            self.wall_time_s, self.episodes_this_invocation, self.episodes_per_s, self.env_steps_per_s,
            peak_text(self.peak_rss_kib, &self.peak_rss_by_process)
        )
    }
}

/// `summary.json`'s `pi` for a method without `P^i` (the centralized baselines).
pub const NO_PI: &str = "none";

/// Options of a run that are not part of its config (they do not change its results).
#[derive(Debug, Clone, Default)]
pub struct SessionOptions {
    pub quiet: bool,
    /// Continue from the run directory's latest checkpoint.
    pub resume: bool,
    /// Stop after this many episodes in all (for tests of interrupted runs).
    pub stop_after: Option<u64>,
    /// Time every lockstep round trip (for the IPC benchmark; summary.json `exchange_us`).
    pub measure_exchange: bool,
    /// Counts finished episodes as they happen (for a sweep's shared progress bar).
    pub progress: Option<std::sync::Arc<std::sync::atomic::AtomicU64>>,
}

fn check_report(
    spec: &EnvSpec,
    obs: &Observation,
    i: usize,
    r: &StepReport,
    beliefs: bool,
) -> Result<(), SessionError> {
    let bad = |message: String| SessionError::BadReport { agent: i, name: spec.agents[i].name.clone(), message };
    let h = r.header;
    if h.agent as usize != i || h.episode != obs.header.episode || h.step != obs.header.step {
        return Err(bad(format!(
            "header (episode {}, step {}, agent {}) does not match (episode {}, step {}, agent {i})",
            h.episode, h.step, h.agent, obs.header.episode, obs.header.step
        )));
    }
    if beliefs {
        for (j, b) in r.beliefs.iter().enumerate().take(spec.n_agents()) {
            b.validate().map_err(|e| bad(format!("belief about agent {j}: {e}")))?;
        }
        r.estimate.validate().map_err(|e| bad(format!("estimate: {e}")))?;
    }
    if !r.shaped_reward.is_finite() {
        return Err(bad(format!("shaped reward {} is not finite", r.shaped_reward)));
    }
    Ok(())
}

/// Write observation `t` of every agent as its wire message: the header, the addressee's private
/// goal, the outcome of the joint action `actions` (rewards, flags; nothing at `t = 0`), and at
/// the episode's end every agent's true goal, revealed to all. The entries of agents `n..` in
/// `wire` are left alone: they stay as [`Observation::empty`] made them.
pub fn write_wire_observations(
    env: &dyn Environment,
    episode: u64,
    t: u32,
    obs: &Observations,
    out: &Outcome,
    actions: &[ActionData],
    wire: &mut [Observation],
) {
    let spec = env.spec();
    let n = spec.n_agents();
    let done = out.done(n);
    for (i, o) in wire.iter_mut().enumerate().take(n) {
        let values = &obs.agent(i)[..spec.agents[i].observation.dim()];
        o.header = MessageHeader { episode, step: t, agent: i as u32 };
        o.n_agents = n as u32;
        o.goal = env.private_goal(i).map_or(NO_GOAL, |g| g as u32);
        o.flags = (out.terminated[i] as u32 * FLAG_TERMINATED)
            | (out.truncated as u32 * FLAG_TRUNCATED)
            | (out.success as u32 * FLAG_SUCCESS);
        o.n_features = values.len().min(MAX_FEATURES) as u32;
        o.features[..values.len()].copy_from_slice(values);
        o.reward = out.rewards[i];
        // an agent sees its own last action and those of the agents it observes (the entries
        // of agents n.. stay as `Observation::empty` made them)
        o.last_actions[..n].fill(ActionData::NONE);
        if t > 0 {
            o.last_actions[i] = actions[i];
            for &j in &spec.observes[i] {
                o.last_actions[j] = actions[j];
            }
        }
        o.revealed_goals[..n].fill(NO_GOAL);
        if done {
            for (j, r) in o.revealed_goals.iter_mut().enumerate().take(n) {
                *r = env.true_goal(j).map_or(NO_GOAL, |g| g as u32);
            }
        }
    }
}

/// What watches one episode: its step `t`, the domain at that step, every agent's report.
type EpisodeWatch<'a> = dyn FnMut(u32, &dyn Environment, &[StepReport]) + 'a;

/// The buffers of the lockstep loop, and one episode of it.
struct Player {
    spec: EnvSpec,
    /// The run's seed (an evaluation block's generator is drawn from it).
    seed: u64,
    recorder: EpisodeRecorder,
    env_obs: Observations,
    true_goals: [Option<usize>; MAX_AGENTS],
    obs: [Observation; MAX_AGENTS],
    actions: [ActionData; MAX_AGENTS],
    reports: [StepReport; MAX_AGENTS],
    latency: Latency,
    measure: bool,
    wants_state: bool,
    state: Vec<f32>,
    /// The domain's layout has per-agent arrival columns.
    arrivals: bool,
}

impl Player {
    fn new(spec: &EnvSpec, config: &TrainConfig, wants_state: bool, measure: bool) -> Self {
        let n = spec.n_agents();
        Player {
            spec: spec.clone(),
            seed: config.seed,
            recorder: EpisodeRecorder::with_weights(spec, config.undecided_threshold, &config.observer_weights),
            env_obs: Observations::for_spec(spec),
            true_goals: [None; MAX_AGENTS],
            obs: [Observation::empty(0, n); MAX_AGENTS],
            actions: [ActionData::NONE; MAX_AGENTS],
            reports: [StepReport::empty(0); MAX_AGENTS],
            latency: Latency::new(),
            measure,
            wants_state,
            state: Vec::new(),
            arrivals: MetricsLayout::of(spec).arrivals,
        }
    }

    /// A block of `episodes` greedy episodes after `done` training episodes, from the block's
    /// own generator (`eval_rng(seed, done)`), each handed to `each`.
    fn eval_block(
        &mut self,
        done: u64,
        episodes: u64,
        env: &mut dyn Environment,
        link: &mut dyn AgentLink,
        watch: &mut StepWatch,
        mut each: impl FnMut(&EpisodeMetrics) -> Result<(), SessionError>,
    ) -> Result<(), SessionError> {
        let mut eval_rng = maal_shared::seeding::eval_rng(self.seed, done, None);
        for k in 0..episodes {
            env.reset_eval(k, &mut eval_rng, &mut self.env_obs);
            let (m, _) = self.episode(env, link, done, true, &mut |t, env, reports| watch(k, t, env, reports))?;
            each(&m)?;
        }
        Ok(())
    }

    /// Play the episode `env` was just reset to, numbered `e`; `eval` marks every observation
    /// as part of a greedy evaluation episode; `watch` sees every step `t` after the agents
    /// answered it. Returns its metrics and length.
    fn episode(
        &mut self,
        env: &mut dyn Environment,
        link: &mut dyn AgentLink,
        e: u64,
        eval: bool,
        watch: &mut EpisodeWatch,
    ) -> Result<(EpisodeMetrics, u32), SessionError> {
        let n = self.spec.n_agents();
        let mut outcome = Outcome::default();
        let flag = if eval { FLAG_EVAL } else { 0 };
        write_wire_observations(env, e, 0, &self.env_obs, &outcome, &self.actions, &mut self.obs[..n]);
        self.obs[..n].iter_mut().for_each(|o| o.flags |= flag);
        for (i, g) in self.true_goals.iter_mut().enumerate().take(n) {
            *g = env.true_goal(i);
        }
        self.recorder.begin(&self.true_goals[..n]);
        let mut t = 0u32;
        loop {
            if self.wants_state {
                env.state(&mut self.state);
                link.observe_state(&self.state);
            }
            let started = (self.measure && !eval).then(Instant::now);
            link.exchange(&self.obs[..n], &mut self.actions[..n], &mut self.reports[..n])?;
            if let Some(t) = started {
                self.latency.add(t.elapsed());
            }
            let beliefs = !link.beliefs_trusted();
            for i in 0..n {
                check_report(&self.spec, &self.obs[i], i, &self.reports[i], beliefs)?;
            }
            self.recorder.record_step(t, &self.obs[..n], &self.reports[..n]);
            watch(t, &*env, &self.reports[..n]);
            if self.obs[0].done() {
                break;
            }
            env.step(&self.actions[..n], &mut self.env_obs, &mut outcome)?;
            t += 1;
            write_wire_observations(env, e, t, &self.env_obs, &outcome, &self.actions, &mut self.obs[..n]);
            self.obs[..n].iter_mut().for_each(|o| o.flags |= flag);
        }
        let mut m = self.recorder.finish(e, t, &self.obs[0], env.oracle_steps());
        if self.arrivals {
            m.arrivals.extend((0..n).filter_map(|i| env.arrival(i)));
        }
        Ok((m, t))
    }
}

/// `maal eval`: `episodes` greedy episodes of the agents behind `link`, which hold the state
/// of the checkpoint after `done` training episodes. They are the episodes of the evaluation
/// block a run with `eval_every` plays after `done` (the same generators), so for a block of
/// the same size the rows equal that block's in `eval.csv`. Nothing is written or learned.
pub fn evaluate(
    config: &TrainConfig,
    env: &mut dyn Environment,
    link: &mut dyn AgentLink,
    done: u64,
    episodes: u64,
) -> Result<Vec<EpisodeMetrics>, SessionError> {
    evaluate_watched(config, env, link, done, episodes, &mut |_, _, _, _| {})
}

/// What watches an evaluation block: episode `k` of the block, its step `t`, the domain at that
/// step (before the joint action is applied) and every agent's report for it.
pub type StepWatch<'a> = dyn FnMut(u64, u32, &dyn Environment, &[StepReport]) + 'a;

/// [`evaluate`], with `watch` shown every step of every episode: how `maal eval --gif` draws
/// an evaluation episode as it was played, not a rollout that might break ties otherwise.
pub fn evaluate_watched(
    config: &TrainConfig,
    env: &mut dyn Environment,
    link: &mut dyn AgentLink,
    done: u64,
    episodes: u64,
    watch: &mut StepWatch,
) -> Result<Vec<EpisodeMetrics>, SessionError> {
    let spec = env.spec().clone();
    let mut play = Player::new(&spec, config, link.wants_state(), false);
    let mut rows = Vec::with_capacity(episodes as usize);
    play.eval_block(done, episodes, env, link, watch, |m| {
        rows.push(m.clone());
        Ok(())
    })?;
    Ok(rows)
}

/// Run (or resume) training to `config.episodes` episodes, writing the run directory.
pub fn run_session(
    config: &TrainConfig,
    env: &mut dyn Environment,
    link: &mut dyn AgentLink,
    dir: &RunDir,
    opts: &SessionOptions,
) -> Result<RunSummary, SessionError> {
    let spec = env.spec().clone();
    let names = spec.agent_names();
    let (start, mut rng, rows, resumed_from) = if opts.resume {
        let resume_err = |message: String| SessionError::Resume { dir: dir.root.clone(), message };
        let Some(done) = dir.latest_checkpoint()? else {
            return Err(resume_err("no complete checkpoint in checkpoints/".into()));
        };
        let ck: EnvCheckpoint = load_checkpoint(&dir.env_checkpoint(done))?;
        let mut rows = read_metrics_prefix(&dir.metrics(), ck.next_episode as usize)?;
        if (rows.len() as u64) < ck.next_episode {
            return Err(resume_err(format!(
                "metrics.csv has {} episodes, the checkpoint {}",
                rows.len(),
                ck.next_episode
            )));
        }
        rows.truncate(ck.next_episode as usize);
        let layout = MetricsLayout::of(&spec);
        let want = (layout.arrivals, layout.pair_names.len() * layout.prefix_steps.len());
        if let Some(r) = rows.first().filter(|r| (!r.arrivals.is_empty(), r.prefix_correct.len()) != want) {
            return Err(resume_err(format!(
                "its metrics.csv has {} arrival and {} prefix columns, this build writes {} and {} \
                 (Simple Navigation runs from before issue 26's part 3): start the run again",
                2 * r.arrivals.len(),
                r.prefix_correct.len(),
                if want.0 { 2 * spec.n_agents() } else { 0 },
                want.1
            )));
        }
        (ck.next_episode, ck.rng, rows, Some(ck.next_episode))
    } else {
        maal_shared::rundir::atomic_write(&dir.config(), config.to_toml().as_bytes())?;
        (0, env_rng(config.seed), Vec::new(), None)
    };
    let layout = MetricsLayout::of(&spec);
    let mut writer = MetricsWriter::start(&dir.metrics(), &names, &layout, &rows)?;
    // eval.csv keeps the blocks up to the checkpoint (a killed run may have written more)
    let kept = if config.eval_every > 0 && opts.resume && dir.eval().exists() {
        read_metrics_prefix(&dir.eval(), (config.eval_blocks_through(start) * config.eval_episodes) as usize)?
    } else {
        Vec::new()
    };
    let (mut eval_writer, eval_summary) = if config.eval_every > 0 {
        let last = kept.last().map(|r| r.episode);
        let summary = last.map(|after| EvalSummary {
            after_episodes: after,
            window: WindowSummary::of(&kept[kept.len() - config.eval_episodes as usize..]),
        });
        (Some(MetricsWriter::start_eval(&dir.eval(), &names, &layout, &kept)?), summary)
    } else {
        (None, None)
    };
    // TensorBoard's event files, rewritten from the kept rows on resume
    let mut tensorboard = if config.tensorboard {
        let every = if config.tensorboard_every > 0 { config.tensorboard_every } else { auto_every(config.episodes) };
        Some(TensorBoardWriter::start(&dir.root, &names, every, &rows, &kept, config.eval_episodes)?)
    } else {
        None
    };
    drop(kept);
    let end = opts.stop_after.map_or(config.episodes, |s| s.min(config.episodes));
    // the summaries are streamed: no episode is kept past its row in metrics.csv
    let mut summaries = RunAccumulator::new(end as usize, config.summary_window);
    rows.iter().for_each(|r| summaries.add(r));
    drop(rows);

    let bar = if opts.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(config.episodes);
        b.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} episodes, {per_sec}, eta {eta} {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b.set_position(start);
        b
    };

    if spec.max_obs_dim() > MAX_FEATURES {
        return Err(SessionError::Spec(format!(
            "observations of {} values exceed the wire's {MAX_FEATURES}",
            spec.max_obs_dim()
        )));
    }
    let mut play = Player::new(&spec, config, link.wants_state(), opts.measure_exchange);
    let mut recent_success = 0u32;
    let mut recent_score = (0.0, 0u32);
    let mut steps_total = 0u64;
    let mut last_eval = eval_summary;
    let t0 = Instant::now();
    for e in start..end {
        env.reset(&mut rng, &mut play.env_obs);
        let (m, t) = play.episode(env, link, e, false, &mut |_, _, _| {})?;
        steps_total += t as u64;
        recent_success += m.success as u32;
        if let Some(v) = m.score {
            recent_score = (recent_score.0 + v, recent_score.1 + 1);
        }
        writer.append(&m)?;
        if let Some(tb) = tensorboard.as_mut() {
            tb.add(&m)?;
        }
        summaries.add(&m);
        let done = e + 1;
        if done % 1000 == 0 {
            let note = link.learner_note().map_or(String::new(), |n| format!("  {n}"));
            let score = match recent_score {
                (_, 0) => String::new(),
                (v, k) => format!("  score {:.3}", v / k as f64),
            };
            bar.set_message(format!("success {:.2}{score}{note}", recent_success as f64 / 1000.0));
            recent_success = 0;
            recent_score = (0.0, 0);
        }
        bar.inc(1);
        if let Some(p) = &opts.progress {
            p.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        if config.is_eval(done) {
            let mut block = WindowAccumulator::new();
            let evals = eval_writer.as_mut().expect("opened when eval_every > 0");
            play.eval_block(done, config.eval_episodes, env, link, &mut |_, _, _, _| {}, |m| {
                evals.append(m)?;
                block.add(m);
                Ok(())
            })?;
            evals.flush()?;
            let window = block.summary();
            if let Some(tb) = tensorboard.as_mut() {
                tb.add_eval(done, &window)?;
            }
            last_eval = Some(EvalSummary { after_episodes: done, window });
        }
        if config.is_checkpoint(done) {
            writer.flush()?;
            dir.prepare_checkpoint(done)?;
            link.checkpoint(dir, done)?;
            save_checkpoint(&dir.env_checkpoint(done), &EnvCheckpoint { next_episode: done, rng: rng.clone() })?;
            dir.prune_checkpoints(done)?;
        }
    }
    writer.flush()?;
    if let Some(tb) = tensorboard.as_mut() {
        tb.finish()?;
    }
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    let ran = end - start;
    let summary = RunSummary {
        method: config.method_name(),
        beta: config.beta,
        pi: if config.algorithm.is_joint() { NO_PI.into() } else { config.pi.name().into() },
        seed: config.seed,
        episodes: summaries.all.episodes() as u64,
        agents: names,
        last_window: summaries.tail.summary(),
        all_episodes: summaries.all.summary(),
        wall_time_s: wall,
        episodes_this_invocation: ran,
        episodes_per_s: ran as f64 / wall.max(1e-9),
        env_steps_per_s: steps_total as f64 / wall.max(1e-9),
        resumed_from,
        exchange_us: play.latency.summary(),
        peak_rss_kib: peak_rss_kib(),
        peak_rss_by_process: Vec::new(),
        eval: last_eval,
    };
    let json = serde_json::to_vec_pretty(&summary).expect("a summary serialises");
    maal_shared::rundir::atomic_write(&dir.summary(), &json)?;
    Ok(summary)
}
