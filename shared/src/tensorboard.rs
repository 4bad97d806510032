//! TensorBoard event files beside `metrics.csv` (issue 30 item 3): `DIR/tensorboard/`, one
//! point per scalar every `tensorboard_every` training episodes (the mean over those episodes:
//! `train/success`, `train/score`, `train/pcr`, `train/ptr`, `train/oracle_gap`,
//! `train/return/<agent>`, Simple Navigation's `train/reached/<agent>`), and one per greedy
//! evaluation block (`eval/success`, `eval/score`, `eval/pcr`, `eval/ptr`), with the training
//! episodes done as the step. `tensorboard --logdir runs/` then shows every run.
//!
//! The format is written by the `syntaxdot-summary` crate (a small scalar-only writer, checked
//! against TensorFlow's output by its own tests). No maintained Rust crate writes the format:
//! `tensorboard-rs` says it is no longer active, `tfrecord` has not been released since 2023
//! and pulls in a protobuf toolchain; `syntaxdot-summary` is no more maintained than they are,
//! but it is small and does the one thing needed.
//!
//! Each scalar reaches the file when it is written (the crate flushes every event), so a
//! running run's curves are current.
//!
//! The files always show what `metrics.csv` and `eval.csv` hold: a resumed run removes the
//! event files and writes its kept rows again before it goes on, so the episodes a killed run
//! wrote past its checkpoint do not appear twice.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use syntaxdot_summary::SummaryWriter;

use crate::metrics::{EpisodeMetrics, WindowAccumulator, WindowSummary};
use crate::rundir::RunDirError;

/// The folder of a run's event files.
pub fn folder(run: &Path) -> PathBuf {
    run.join("tensorboard")
}

/// Episodes per point when `tensorboard_every` is 0: about 1,000 points per run.
pub fn auto_every(episodes: u64) -> u64 {
    episodes.div_ceil(1000).max(1)
}

/// Writes one run's scalars.
pub struct TensorBoardWriter {
    dir: PathBuf,
    out: SummaryWriter<BufWriter<File>>,
    agents: Vec<String>,
    every: u64,
    /// The training episodes of the point being gathered: the window's means, and per agent
    /// the sum of returns, the episodes it reached the target in, and whether every episode
    /// had an arrival for it (Simple Navigation's).
    window: WindowAccumulator,
    returns: Vec<f64>,
    reached: Vec<usize>,
    arrivals: Vec<bool>,
    /// Training episodes added so far (the step of the next point's last episode + 1).
    next_episode: u64,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RunDirError + '_ {
    move |source| RunDirError::Io { path: path.to_path_buf(), source }
}

impl TensorBoardWriter {
    /// Start the run's event files afresh (removing any earlier ones) with the rows it already
    /// has: `rows` of `metrics.csv` and the evaluation blocks of `eval.csv` (`eval_rows`, in
    /// blocks of `eval_episodes`).
    pub fn start(
        run: &Path,
        agents: &[String],
        every: u64,
        rows: &[EpisodeMetrics],
        eval_rows: &[EpisodeMetrics],
        eval_episodes: u64,
    ) -> Result<Self, RunDirError> {
        let dir = folder(run);
        if dir.exists() {
            for e in std::fs::read_dir(&dir).map_err(io(&dir))? {
                let p = e.map_err(io(&dir))?.path();
                if p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.contains(".tfevents.")) {
                    std::fs::remove_file(&p).map_err(io(&p))?;
                }
            }
        }
        let out = SummaryWriter::from_prefix(dir.join("events")).map_err(io(&dir))?;
        let n = agents.len();
        let mut w = TensorBoardWriter {
            dir,
            out,
            agents: agents.to_vec(),
            every: every.max(1),
            window: WindowAccumulator::new(),
            returns: vec![0.0; n],
            reached: vec![0; n],
            arrivals: vec![true; n],
            next_episode: 0,
        };
        // in the order the run wrote them: a block right after the episode it followed, each
        // summed as the session sums a live block
        let block_of = |b: &[EpisodeMetrics]| {
            let mut acc = WindowAccumulator::new();
            b.iter().for_each(|m| acc.add(m));
            (b[0].episode, acc.summary())
        };
        let mut blocks = eval_rows.chunks(eval_episodes.max(1) as usize).peekable();
        for m in rows {
            w.add(m)?;
            while let Some(b) = blocks.next_if(|b| b[0].episode <= m.episode + 1) {
                let (after, summary) = block_of(b);
                w.add_eval(after, &summary)?;
            }
        }
        for b in blocks {
            let (after, summary) = block_of(b);
            w.add_eval(after, &summary)?;
        }
        Ok(w)
    }

    fn scalar(&mut self, tag: &str, step: u64, v: f64) -> Result<(), RunDirError> {
        if !v.is_finite() {
            return Ok(());
        }
        self.out.write_scalar(tag, step as i64, v as f32).map_err(io(&self.dir))
    }

    /// One training episode; a point is written once `every` of them are gathered.
    pub fn add(&mut self, m: &EpisodeMetrics) -> Result<(), RunDirError> {
        self.window.add(m);
        for i in 0..self.agents.len() {
            self.returns[i] += m.returns.get(i).copied().unwrap_or(0.0);
            match m.arrivals.get(i) {
                Some(a) => self.reached[i] += a.reached as usize,
                None => self.arrivals[i] = false,
            }
        }
        self.next_episode = m.episode + 1;
        if !self.next_episode.is_multiple_of(self.every) {
            return Ok(());
        }
        self.point(self.next_episode)
    }

    /// The end of the training episodes: the episodes gathered since the last point (fewer
    /// than `every`, when the run's length is not a multiple of it) become a last point.
    pub fn finish(&mut self) -> Result<(), RunDirError> {
        if self.window.episodes() > 0 {
            self.point(self.next_episode)?;
        }
        Ok(())
    }

    /// Write the gathered window as the point at `step`, and start the next.
    fn point(&mut self, step: u64) -> Result<(), RunDirError> {
        let w = std::mem::replace(&mut self.window, WindowAccumulator::new()).summary();
        for (tag, v) in [
            ("train/success", w.success_rate),
            ("train/score", w.score),
            ("train/pcr", w.pcr),
            ("train/ptr", w.ptr),
            ("train/estimator_error", w.estimator_error),
            ("train/steps", w.mean_steps),
        ] {
            self.scalar(tag, step, v)?;
        }
        if let Some(g) = w.oracle_gap {
            self.scalar("train/oracle_gap", step, g)?;
        }
        let n = w.episodes as f64;
        for i in 0..self.agents.len() {
            let tag = format!("train/return/{}", self.agents[i]);
            self.scalar(&tag, step, self.returns[i] / n)?;
            if self.arrivals[i] {
                let tag = format!("train/reached/{}", self.agents[i]);
                self.scalar(&tag, step, self.reached[i] as f64 / n)?;
            }
        }
        self.returns.fill(0.0);
        self.reached.fill(0);
        self.arrivals.fill(true);
        Ok(())
    }

    /// One greedy evaluation block's summary, played after `after` training episodes.
    pub fn add_eval(&mut self, after: u64, w: &WindowSummary) -> Result<(), RunDirError> {
        for (tag, v) in
            [("eval/success", w.success_rate), ("eval/score", w.score), ("eval/pcr", w.pcr), ("eval/ptr", w.ptr)]
        {
            self.scalar(tag, after, v)?;
        }
        Ok(())
    }
}
