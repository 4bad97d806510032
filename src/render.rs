//! `maal render --run DIR [--run DIR2 ...] --goal B`: the maze as a picture with the trained
//! agents' greedy trajectories for one goal, one panel per run, side by side, in the spirit of
//! the paper's Figure 1 (an illegible route against a legible one).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

use maal_env_server::maze::Maze;
use maal_shared::belief::{Belief, Prediction};
use maal_shared::wire::StepReport;

use crate::show::{greedy_trajectories, Trajectory};

const CELL_PX: u32 = 40;

/// Draw the maze with `t`'s trajectories up to step `upto` (all of them for `None`; a frame
/// of an animation also marks where each agent stands at `upto`).
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    maze: &Maze,
    t: &Trajectory,
    title: &str,
    upto: Option<usize>,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("{x:?}");
    area.fill(&WHITE).map_err(e)?;
    let (rows, cols) = (maze.rows as f64, maze.cols as f64);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(8)
        .build_cartesian_2d(0.0..cols, 0.0..rows)
        .map_err(e)?;
    // row r is drawn from the top
    let y = |r: usize| rows - r as f64;
    let wall = RGBColor(60, 60, 70);
    let floor = RGBColor(240, 240, 235);
    for r in 0..maze.rows {
        for c in 0..maze.cols {
            let color = if maze.is_wall(r, c) { wall } else { floor };
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(c as f64, y(r)), (c as f64 + 1.0, y(r) - 1.0)],
                    color.filled(),
                )))
                .map_err(e)?;
        }
    }
    let centre = |cell: u32, dx: f64| {
        let (r, c) = maze.position(cell);
        (c as f64 + 0.5 + dx, y(r) - 0.5 + dx)
    };
    for (g, &cell) in maze.exit_cells.iter().enumerate() {
        let (x, yy) = centre(cell, 0.0);
        let color = if g == t.goal { RGBColor(40, 160, 60) } else { RGBColor(200, 60, 60) };
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x - 0.5, yy + 0.5), (x + 0.5, yy - 0.5)],
                color.mix(0.5).filled(),
            )))
            .map_err(e)?;
        chart
            .draw_series(std::iter::once(Text::new(
                maze.exit_letters[g].to_string(),
                (x - 0.2, yy + 0.3),
                ("sans-serif", 20),
            )))
            .map_err(e)?;
    }
    let n = t.cells.first().map_or(0, |c| c.len());
    let colors = [BLUE, RGBColor(230, 120, 0), MAGENTA, CYAN, RGBColor(120, 60, 0)];
    for a in 0..n {
        let dx = if a == 0 { -0.12 } else { 0.12 };
        let color = colors[a.min(colors.len() - 1)];
        let last = upto.unwrap_or(t.cells.len() - 1).min(t.cells.len() - 1);
        let pts: Vec<(f64, f64)> = t.cells[..=last].iter().map(|c| centre(c[a], dx)).collect();
        chart.draw_series(LineSeries::new(pts.clone(), color.stroke_width(3))).map_err(e)?;
        chart.draw_series(pts.first().map(|&p| Circle::new(p, 6, color.filled()))).map_err(e)?;
        if upto.is_some() {
            let here = pts.last().copied();
            chart.draw_series(here.map(|p| Circle::new(p, 11, color.filled()))).map_err(e)?;
            chart.draw_series(here.map(|p| Circle::new(p, 11, BLACK.stroke_width(2)))).map_err(e)?;
        }
        let label = if a == 0 { "L".to_string() } else { "F".to_string() };
        chart
            .draw_series(
                pts.first().map(|&(x, yy)| Text::new(label.clone(), (x + 0.15, yy + 0.45), ("sans-serif", 14))),
            )
            .map_err(e)?;
    }
    Ok(())
}

/// `maal eval --gif` on a maze run: greedy evaluation episode `k` of the block after `done`
/// training episodes, as `maal eval` played it (the block's episodes `0..=k` through the same
/// session loop, watched step by step; [`crate::eval::replay_episode`] checks the row), as an
/// animated GIF: one frame a step, the agents' routes so far, and under the maze every
/// follower's belief over the exits and the leader's `P^i` estimate at that step, the true
/// exit's bar green.
pub fn maze_eval_gif(
    dir: &Path,
    done: u64,
    k: u64,
    expected: &maal_shared::metrics::EpisodeMetrics,
    path: &Path,
) -> Result<()> {
    let config = crate::cli::config_of_run(dir)?;
    let maze = crate::runner::load_maze(&config)?;
    let Some(g) = maze.exit_letters.iter().position(|l| l.to_string() == expected.goal) else {
        bail!("greedy episode {k}: goal {:?} is not an exit of the maze of {}", expected.goal, dir.display());
    };
    let mut t = Trajectory { goal: g, cells: Vec::new(), predictions: Vec::new(), success: expected.success };
    // per step, every follower's belief about the leader and every agent's P^i estimate
    let mut frames: Vec<Vec<Vec<f64>>> = Vec::new();
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    crate::eval::replay_episode(dir, &config, done, k, expected, |_, env, reports| {
        let Some(m) = env.as_any().downcast_ref::<maal_env_server::lfm::LeadFollowMaze>() else { return };
        t.cells.push(m.cells().to_vec());
        if pairs.is_empty() {
            pairs = (1..reports.len()).map(|f| (f, 0)).collect();
        }
        frames.push(BeliefRows::frame(&pairs, reports));
        let first = reports.get(1).and_then(|r| r.beliefs[0].probs_unchecked());
        t.predictions
            .push(first.map_or(Prediction::Undecided, |p| Belief::predict_slice(p, config.undecided_threshold)));
    })?;
    if t.cells.is_empty() {
        bail!("{}: the evaluation's domain is not a maze", dir.display());
    }
    let steps = t.cells.len() - 1;
    let rows = BeliefRows::new(BeliefRows::labels(&pairs, &crate::show::agent_names(&t)), frames);
    let recognises = t.predictions.iter().any(|p| *p != Prediction::Undecided) || rows.height() > 0;
    let label = crate::report::group_label(&config);
    let letter = |p: &Prediction| match p {
        Prediction::Goal(x) => format!("predicts {}", maze.exit_letters[*x]),
        Prediction::Undecided => "undecided".to_string(),
    };
    let exits: Vec<String> = maze.exit_letters.iter().map(|l| l.to_string()).collect();
    crate::report::ensure_font()?;
    let maze_h = maze.rows as u32 * CELL_PX + 40;
    let size = ((maze.cols as u32 * CELL_PX).max(360), maze_h + rows.height());
    let tmp = with_suffix(path, "tmp.gif");
    {
        let root = BitMapBackend::gif(&tmp, size, 300).map_err(|e| anyhow::anyhow!("{e:?}"))?.into_drawing_area();
        for s in 0..=steps {
            let follower = t
                .predictions
                .get(s)
                .filter(|_| recognises)
                .map_or(String::new(), |p| format!(", follower {}", letter(p)));
            let end = match (s == steps, t.success) {
                (true, true) => ", success",
                (true, false) => ", no success",
                _ => "",
            };
            let title =
                format!("{label}: greedy episode {k}, goal {}, step {s} of {steps}{follower}{end}", expected.goal);
            let (top, bottom) = root.split_vertically(maze_h);
            panel(&top, &maze, &t, &title, Some(s))?;
            rows.draw(&bottom, s, &exits, g)?;
            root.present().map_err(|e| anyhow::anyhow!("{e:?}"))?;
        }
    }
    std::fs::rename(&tmp, path).with_context(|| path.display().to_string())?;
    Ok(())
}

/// Height of one row of belief bars in an animation.
pub const STRIP_ROW_PX: u32 = 56;

/// The rows of belief bars under an animation, one frame a step: each recognition pair's
/// belief (the observer's over the watched agent's goal) and each agent's `P^i` estimate (how
/// it thinks the others see its own goal). A row empty at every step (a baseline recognises
/// nothing; an agent without a private goal has no estimate) is dropped.
pub struct BeliefRows {
    labels: Vec<String>,
    frames: Vec<Vec<Vec<f64>>>,
}

impl BeliefRows {
    /// The rows' labels for `pairs` (observer, watched) of agents `names`, then one per agent.
    pub fn labels(pairs: &[(usize, usize)], names: &[String]) -> Vec<String> {
        let pairs = pairs.iter().map(|&(o, w)| format!("{} on {}", names[o], names[w]));
        pairs.chain(names.iter().map(|n| format!("{n}'s P^i"))).collect()
    }

    /// One frame of [`Self::labels`]' rows from the agents' reports of a step.
    pub fn frame(pairs: &[(usize, usize)], reports: &[StepReport]) -> Vec<Vec<f64>> {
        let probs = |b: &maal_shared::wire::WireBelief| b.probs_unchecked().map_or(Vec::new(), <[f64]>::to_vec);
        let beliefs = pairs.iter().map(|&(o, w)| probs(&reports[o].beliefs[w]));
        beliefs.chain(reports.iter().map(|r| probs(&r.estimate))).collect()
    }

    /// The rows with something to show.
    pub fn new(labels: Vec<String>, frames: Vec<Vec<Vec<f64>>>) -> Self {
        let keep: Vec<usize> =
            (0..labels.len()).filter(|&r| frames.iter().any(|f| f.get(r).is_some_and(|b| !b.is_empty()))).collect();
        BeliefRows {
            labels: keep.iter().map(|&r| labels[r].clone()).collect(),
            frames: frames.into_iter().map(|f| keep.iter().map(|&r| f[r].clone()).collect()).collect(),
        }
    }

    /// The strip's height in pixels.
    pub fn height(&self) -> u32 {
        STRIP_ROW_PX * self.labels.len() as u32
    }

    /// Frame `t`'s bars over `goals` (the true goal `truth` green) into `area`.
    pub fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        t: usize,
        goals: &[String],
        truth: usize,
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        if self.labels.is_empty() {
            return Ok(());
        }
        let rows: Vec<(String, &[f64])> =
            self.labels.iter().zip(&self.frames[t]).map(|(l, b)| (l.clone(), b.as_slice())).collect();
        belief_strip(area, &rows, goals, truth)
    }
}

/// One row of bars per observer (`(label, belief)`, an empty belief drawn as "no belief yet"):
/// its probability of each goal (`goals` names them) at this frame, the true goal's bar green.
pub fn belief_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rows: &[(String, &[f64])],
    goals: &[String],
    truth: usize,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("{x:?}");
    area.fill(&WHITE).map_err(e)?;
    let (w, _) = area.dim_in_pixel();
    let row_h = STRIP_ROW_PX as i32;
    let label_w = 130;
    let cell_w = ((w as i32 - label_w - 8) / goals.len().max(1) as i32).max(8);
    let bar_max = row_h - 20;
    for (r, (name, probs)) in rows.iter().enumerate() {
        let y0 = r as i32 * row_h + 2;
        area.draw(&Text::new(name.clone(), (6, y0 + bar_max / 2), ("sans-serif", 13))).map_err(e)?;
        if probs.is_empty() {
            area.draw(&Text::new("no belief yet", (label_w, y0 + bar_max / 2), ("sans-serif", 13))).map_err(e)?;
            continue;
        }
        for (g, goal) in goals.iter().enumerate() {
            let x0 = label_w + g as i32 * cell_w;
            let p = probs.get(g).copied().unwrap_or(0.0).clamp(0.0, 1.0);
            let h = (p * bar_max as f64).round() as i32;
            let color = if g == truth { RGBColor(40, 160, 60) } else { RGBColor(120, 120, 130) };
            let (x1, x2) = (x0 + 2, x0 + cell_w - 2);
            area.draw(&Rectangle::new([(x1, y0 + bar_max - h), (x2, y0 + bar_max)], color.filled())).map_err(e)?;
            area.draw(&Rectangle::new([(x1, y0), (x2, y0 + bar_max)], BLACK.mix(0.3))).map_err(e)?;
            area.draw(&Text::new(format!("{goal} {p:.2}"), (x1, y0 + bar_max + 3), ("sans-serif", 11))).map_err(e)?;
        }
    }
    Ok(())
}

/// `<out>.<suffix>`: the suffix is appended, never replacing a dot already in the name
/// (`runs/beta0.1` gives `runs/beta0.1.svg`).
pub fn with_suffix(out: &Path, suffix: &str) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".");
    s.push(suffix);
    PathBuf::from(s)
}

/// Draw the greedy trajectories for `goal` of every run in `runs`, side by side, into
/// `<out>.svg` and `<out>.png`. Returns the two paths.
pub fn render(runs: &[PathBuf], goal: &str, out: &Path) -> Result<(PathBuf, PathBuf)> {
    if runs.is_empty() {
        bail!("give at least one --run DIR");
    }
    let mut panels = Vec::new();
    for dir in runs {
        let (maze, trajs) = greedy_trajectories(dir)?;
        let Some(g) = maze.exit_letters.iter().position(|l| l.to_string() == goal) else {
            bail!(
                "--goal {goal}: the maze of {} has exits {}",
                dir.display(),
                maze.exit_letters.iter().collect::<String>()
            );
        };
        let config = crate::cli::config_of_run(dir)?;
        let t = trajs.into_iter().nth(g).expect("a trajectory per goal");
        let steps = t.cells.len() - 1;
        let first = t.predictions.iter().rposition(|p| !p.is_correct(g)).map_or(0, |k| k + 1);
        let known =
            if first > steps { "never recognised".to_string() } else { format!("recognised from step {first}") };
        let title = format!(
            "{}: goal {goal}, {} in {steps} steps, {known}",
            crate::report::group_label(&config),
            if t.success { "success" } else { "no success" }
        );
        panels.push((maze, t, title));
    }
    crate::report::ensure_font()?;
    let (w, h) = (panels[0].0.cols as u32 * CELL_PX, panels[0].0.rows as u32 * CELL_PX + 40);
    let size = (w * panels.len() as u32, h);
    let svg = crate::render::with_suffix(out, "svg");
    let png = crate::render::with_suffix(out, "png");
    let tmp_svg = crate::render::with_suffix(out, "svg.tmp");
    let tmp_png = crate::render::with_suffix(out, "tmp.png");
    {
        let root = SVGBackend::new(&tmp_svg, size).into_drawing_area();
        for (area, (maze, t, title)) in root.split_evenly((1, panels.len())).iter().zip(&panels) {
            panel(area, maze, t, title, None)?;
        }
        root.present().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    }
    {
        let root = BitMapBackend::new(&tmp_png, size).into_drawing_area();
        for (area, (maze, t, title)) in root.split_evenly((1, panels.len())).iter().zip(&panels) {
            panel(area, maze, t, title, None)?;
        }
        root.present().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    }
    std::fs::rename(&tmp_svg, &svg).with_context(|| svg.display().to_string())?;
    std::fs::rename(&tmp_png, &png).with_context(|| png.display().to_string())?;
    Ok((svg, png))
}
