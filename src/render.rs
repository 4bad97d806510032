//! `maal render --run DIR [--run DIR2 ...] --goal B`: the maze as a picture with the trained
//! agents' greedy trajectories for one goal, one panel per run, side by side, in the spirit of
//! the paper's Figure 1 (an illegible route against a legible one).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

use maal_env_server::maze::Maze;
use maal_shared::belief::Prediction;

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

/// `maal eval --gif` on a maze run: greedy evaluation episode `k` (its goal the exit
/// `expected.goal`, as the evaluation block cycles through the exits) as an animated GIF, one
/// frame a step, each titled with the follower's prediction of the goal at that step. The
/// episode is played again from the latest checkpoint (`maal show`'s greedy rollout) and must
/// agree with the row `maal eval` computed for it (steps, success), or nothing is written.
pub fn maze_eval_gif(dir: &Path, k: u64, expected: &maal_shared::metrics::EpisodeMetrics, path: &Path) -> Result<()> {
    let (maze, trajs) = greedy_trajectories(dir)?;
    let Some(g) = maze.exit_letters.iter().position(|l| l.to_string() == expected.goal) else {
        bail!("greedy episode {k}: goal {:?} is not an exit of the maze of {}", expected.goal, dir.display());
    };
    let t = &trajs[g];
    let steps = t.cells.len() - 1;
    if steps != expected.steps as usize || t.success != expected.success {
        bail!(
            "greedy episode {k} (goal {}) played again took {steps} steps (success {}), its row says {} (success {}): \
             the episode cannot be drawn",
            expected.goal,
            t.success,
            expected.steps,
            expected.success
        );
    }
    let config = crate::cli::config_of_run(dir)?;
    let label = crate::report::group_label(&config);
    let letter = |p: &Prediction| match p {
        Prediction::Goal(x) => format!("predicts {}", maze.exit_letters[*x]),
        Prediction::Undecided => "undecided".to_string(),
    };
    crate::report::ensure_font()?;
    let size = (maze.cols as u32 * CELL_PX, maze.rows as u32 * CELL_PX + 40);
    let tmp = with_suffix(path, "tmp.gif");
    {
        let root = BitMapBackend::gif(&tmp, size, 300).map_err(|e| anyhow::anyhow!("{e:?}"))?.into_drawing_area();
        for s in 0..=steps {
            let follower = t.predictions.get(s).map_or(String::new(), |p| format!(", follower {}", letter(p)));
            let end = if s == steps {
                if t.success {
                    ", success"
                } else {
                    ", no success"
                }
            } else {
                ""
            };
            let title =
                format!("{label}: greedy episode {k}, goal {}, step {s} of {steps}{follower}{end}", expected.goal);
            panel(&root, &maze, t, &title, Some(s))?;
            root.present().map_err(|e| anyhow::anyhow!("{e:?}"))?;
        }
    }
    std::fs::rename(&tmp, path).with_context(|| path.display().to_string())?;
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
