//! `maal eval --run DIR`: greedy episodes of a run's trained agents, from its latest
//! checkpoint, without touching the run (issue 30, item 1). The agents act without
//! exploration and learn nothing, recognition and `P^i` run as in training, and the episodes
//! are those of the evaluation block a run with `eval_every` would play at that checkpoint
//! (the same generators: `eval_rng(seed, episodes done)`), so for the same number of
//! episodes the rows equal that block's in the run's `eval.csv`. `--gif` draws one of the
//! episodes as an animation: on Simple Navigation the agents, landmarks with the target
//! marked, obstacles, and when each observer's prediction became right for good; on the maze
//! the agents' routes step by step with the follower's prediction of the goal at each step.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use maal_env_server::env::Environment;
use maal_env_server::session::{evaluate, evaluate_watched, EvalSummary};
use maal_shared::config::TrainConfig;
use maal_shared::metrics::{EpisodeMetrics, MetricsLayout, WindowSummary};
use maal_shared::rundir::{MetricsWriter, RunDir};
use maal_shared::wire::StepReport;

/// The greedy episodes played from one checkpoint.
pub struct Evaluation {
    pub run: PathBuf,
    /// The method's name, as the run's summary gives it.
    pub method: String,
    /// Training episodes done at the checkpoint.
    pub after_episodes: u64,
    pub rows: Vec<EpisodeMetrics>,
    /// Whether the method recognises goals (a centralized baseline does not: no PCR, no PTR).
    pub recognition: bool,
    agents: Vec<String>,
    layout: MetricsLayout,
}

impl Evaluation {
    /// What `maal eval` prints.
    pub fn to_text(&self) -> String {
        let block = EvalSummary { after_episodes: self.after_episodes, window: WindowSummary::of(&self.rows) };
        format!("run {} ({})\n{}", self.run.display(), self.method, block.to_text(self.recognition))
    }

    /// Greedy episode `k` as an animated GIF at `path` (maze and particle runs): played again
    /// from the checkpoint through the evaluation's own loop and checked against the row
    /// `maal eval` computed for it.
    pub fn write_gif(&self, k: u64, path: &Path) -> Result<()> {
        let Some(row) = self.rows.get(k as usize) else {
            bail!(
                "--gif-episode {k}: the evaluation played {} episodes (0 to {})",
                self.rows.len(),
                self.rows.len() - 1
            );
        };
        use maal_shared::config::EnvKind;
        match crate::cli::config_of_run(&self.run)?.env.kind {
            EnvKind::Maze => crate::render::maze_eval_gif(&self.run, self.after_episodes, k, row, path),
            EnvKind::SimpleNavigation | EnvKind::SimpleSpread => {
                crate::render_navigation::eval_gif(&self.run, self.after_episodes, k, row, path)
            }
            kind @ (EnvKind::Cartpole | EnvKind::Pendulum) => {
                bail!("--gif draws the maze and the particle domains, not {}", kind.name())
            }
        }
    }

    /// The episodes as rows of `eval.csv`'s columns, written atomically to `path`.
    pub fn write_csv(&self, path: &Path) -> Result<()> {
        MetricsWriter::start_eval(path, &self.agents, &self.layout, &self.rows)
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(())
    }
}

/// Play the evaluation block after `done` training episodes of the run in `dir` (its `config`) again, up to
/// its episode `k`, through the loop `maal eval` runs, and show `each_step` every step of
/// episode `k` (its step, the domain before the joint action, every agent's report). The
/// episode's row must equal `expected` (what `maal eval` computed), or nothing is returned.
pub fn replay_episode(
    dir: &Path,
    config: &TrainConfig,
    done: u64,
    k: u64,
    expected: &EpisodeMetrics,
    mut each_step: impl FnMut(u32, &dyn Environment, &[StepReport]),
) -> Result<()> {
    let rd = RunDir { root: dir.to_path_buf() };
    let mut env = maal_env_server::domains::build(config)?;
    let mut link = crate::runner::build_link(config, env.as_mut(), Some((&rd, done)))
        .with_context(|| format!("loading the agents of {} at episode {done}", dir.display()))?;
    let mut watch = |e: u64, t: u32, env: &dyn Environment, reports: &[StepReport]| {
        if e == k {
            each_step(t, env, reports)
        }
    };
    let rows = evaluate_watched(config, env.as_mut(), link.as_mut(), done, k + 1, &mut watch)?;
    let row = &rows[k as usize];
    if (row.steps, row.success, &row.returns) != (expected.steps, expected.success, &expected.returns) {
        bail!(
            "greedy episode {k} of {} played again took {} steps (success {}), its row says {} (success {})",
            dir.display(),
            row.steps,
            row.success,
            expected.steps,
            expected.success
        );
    }
    Ok(())
}

/// Play `episodes` greedy episodes (`None`: the run's `eval_episodes`) from the latest
/// checkpoint of the run in `dir`.
pub fn evaluate_run(dir: &Path, episodes: Option<u64>) -> Result<Evaluation> {
    let config = crate::cli::config_of_run(dir)?;
    let episodes = episodes.unwrap_or(config.eval_episodes);
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let rd = RunDir { root: dir.to_path_buf() };
    let Some(done) = rd.latest_checkpoint()? else {
        bail!("{} has no complete checkpoint to evaluate (checkpoints/ep-N/ with env.bin)", dir.display());
    };
    let mut env = maal_env_server::domains::build(&config)?;
    let spec = env.spec().clone();
    let mut link = crate::runner::build_link(&config, env.as_mut(), Some((&rd, done)))
        .with_context(|| format!("loading the agents of {} at episode {done}", dir.display()))?;
    let rows = evaluate(&config, env.as_mut(), link.as_mut(), done, episodes)?;
    Ok(Evaluation {
        run: dir.to_path_buf(),
        method: config.method_name(),
        after_episodes: done,
        rows,
        recognition: !config.algorithm.is_joint(),
        agents: spec.agent_names(),
        layout: MetricsLayout::of(&spec),
    })
}
