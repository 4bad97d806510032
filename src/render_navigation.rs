//! `maal render --run DIR --episode N`: one Simple Navigation episode of a run as a picture
//! (obstacles, landmarks with the target marked, the agents' trajectories, and the step at
//! which each observer first predicted correctly, for good), SVG and PNG; `--gif` adds an
//! animation.
//!
//! The episode is reproduced, not stored: a run is a function of its config and seed, so the
//! same agents are driven through episodes `0..=N` in this process exactly as training drove
//! them, and episode `N` is recorded. The recorded unshaped returns are checked against the
//! run's `metrics.csv` row `N`, so a picture never shows an episode other than the one trained.
//! `maal eval --gif` draws a greedy evaluation episode of a particle run (Simple Navigation or
//! simple-spread) the same way, watched as the evaluation played it, with every observer's
//! belief over the landmarks under the map.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

use maal_env_server::domains::navigation::SimpleNavigation;
use maal_env_server::domains::particle::World;
use maal_env_server::domains::spread::SpreadEnv;
use maal_env_server::env::{Environment, Observations, Outcome};
use maal_env_server::session::{write_wire_observations, AgentLink};
use maal_shared::belief::{Belief, Prediction};
use maal_shared::config::{EnvKind, TrainConfig};
use maal_shared::rundir::read_metrics_prefix;
use maal_shared::seeding::env_rng;
use maal_shared::wire::{ActionData, Observation, StepReport, MAX_AGENTS};

/// One recorded episode.
#[derive(Debug, Clone)]
pub struct NavEpisode {
    pub episode: u64,
    /// The target landmark (Simple Navigation's; simple-spread has none).
    pub target: Option<usize>,
    /// Agent positions at `t = 0..=T`.
    pub positions: Vec<Vec<[f64; 2]>>,
    /// At `t = 0..=T`, the rows of [`crate::render::BeliefRows::frame`]: every recognition
    /// pair's belief (the observer's over the landmarks as the watched agent's target), in the
    /// order of `recognised_from`, then every agent's `P^i` estimate; empty when it has none.
    pub beliefs: Vec<Vec<Vec<f64>>>,
    pub landmarks: Vec<[f64; 2]>,
    /// (position, radius) of every obstacle.
    pub obstacles: Vec<([f64; 2], f64)>,
    pub agent_radius: f64,
    /// Per recognition pair (observer, target): the first step from which the prediction is
    /// correct to the end, if it ends correct.
    pub recognised_from: Vec<(usize, usize, Option<usize>)>,
    pub success: bool,
    pub names: Vec<String>,
    pub returns: Vec<f64>,
}

/// Reproduce episode `n` of the run in `dir`.
pub fn reproduce(dir: &Path, n: u64) -> Result<NavEpisode> {
    let config: TrainConfig = crate::cli::config_of_run(dir)?;
    if config.env.kind != EnvKind::SimpleNavigation {
        bail!("{}: --episode draws a Simple Navigation run; for a maze run use --goal", dir.display());
    }
    let rows = read_metrics_prefix(&dir.join("metrics.csv"), n as usize + 1)?;
    let Some(row) = rows.get(n as usize) else {
        bail!("--episode {n}: {} has {} episodes", dir.join("metrics.csv").display(), rows.len());
    };
    let ep = record(&config, n)?;
    if ep.returns != row.returns || ep.success != row.success {
        bail!(
            "episode {n} of {} could not be reproduced (returns {:?}, metrics.csv {:?})",
            dir.display(),
            ep.returns,
            row.returns
        );
    }
    Ok(ep)
}

/// Play training episodes `0..=n` (fresh agents, the run's own generator) and record the last.
fn record(config: &TrainConfig, n: u64) -> Result<NavEpisode> {
    let mut env = SimpleNavigation::new(&config.env);
    let mut link = crate::runner::build_link(config, &mut env, None)?;
    let mut rng = env_rng(config.seed);
    let mut player = Recorder::new(&env);
    let mut rec = None;
    for j in 0..=n {
        env.reset(&mut rng, &mut player.env_obs);
        rec = player.play(config, &mut env, link.as_mut(), j, j == n)?;
    }
    Ok(rec.expect("episode n was played"))
}

/// The wire buffers of one recorded playthrough.
struct Recorder {
    k: usize,
    env_obs: Observations,
    obs: [Observation; MAX_AGENTS],
    actions: [ActionData; MAX_AGENTS],
    reports: [StepReport; MAX_AGENTS],
    state: Vec<f32>,
}

impl Recorder {
    fn new(env: &SimpleNavigation) -> Self {
        let spec = env.spec();
        let k = spec.n_agents();
        Recorder {
            k,
            env_obs: Observations::for_spec(spec),
            obs: [Observation::empty(0, k); MAX_AGENTS],
            actions: [ActionData::NONE; MAX_AGENTS],
            reports: [StepReport::empty(0); MAX_AGENTS],
            state: Vec::new(),
        }
    }

    /// Play the training episode `env` was just reset to, numbered `e`, and record it when
    /// `record`.
    fn play(
        &mut self,
        config: &TrainConfig,
        env: &mut SimpleNavigation,
        link: &mut dyn AgentLink,
        e: u64,
        record: bool,
    ) -> Result<Option<NavEpisode>> {
        let k = self.k;
        let mut out = Outcome::default();
        let mut ep = NavEpisode::begin(&*env, config, e).expect("a Simple Navigation episode");
        let mut t = 0u32;
        write_wire_observations(env, e, 0, &self.env_obs, &out, &self.actions, &mut self.obs[..k]);
        loop {
            if link.wants_state() {
                env.state(&mut self.state);
                link.observe_state(&self.state);
            }
            link.exchange(&self.obs[..k], &mut self.actions[..k], &mut self.reports[..k])?;
            if record {
                for (i, r) in ep.returns.iter_mut().enumerate() {
                    *r += self.obs[i].reward;
                }
                ep.step(&*env, t, &self.reports[..k], config);
            }
            if self.obs[0].done() {
                break;
            }
            env.step(&self.actions[..k], &mut self.env_obs, &mut out)?;
            t += 1;
            write_wire_observations(env, e, t, &self.env_obs, &out, &self.actions, &mut self.obs[..k]);
        }
        ep.success = out.success;
        Ok(record.then_some(ep))
    }
}

/// The particle world of a particle domain (Simple Navigation, simple-spread).
fn world_of(env: &dyn Environment) -> Option<&World> {
    let any = env.as_any();
    any.downcast_ref::<SimpleNavigation>()
        .map(|n| &n.world)
        .or_else(|| any.downcast_ref::<SpreadEnv>().map(|s| &s.scenario.world))
}

impl NavEpisode {
    /// An empty recording of episode `e` of `env` (a particle domain: `None` otherwise), its
    /// scenery read at the start: the landmarks, the target (Simple Navigation's), obstacles.
    fn begin(env: &dyn Environment, config: &TrainConfig, e: u64) -> Option<NavEpisode> {
        let spec = env.spec();
        let world = world_of(env)?;
        // Simple Navigation's target, landmarks and obstacles; simple-spread's landmarks
        let (target, landmarks, obstacles) = match env.as_any().downcast_ref::<SimpleNavigation>() {
            Some(n) => (
                Some(n.target()),
                (0..config.env.landmarks).map(|l| n.landmark(l).pos).collect(),
                (0..config.env.obstacles).map(|o| (n.obstacle(o).pos, n.obstacle(o).size)).collect(),
            ),
            None => (None, world.landmarks().iter().map(|b| b.pos).collect(), Vec::new()),
        };
        Some(NavEpisode {
            episode: e,
            target,
            positions: Vec::new(),
            beliefs: Vec::new(),
            landmarks,
            obstacles,
            agent_radius: world.agents().first().map_or(config.env.agent_radius, |b| b.size),
            recognised_from: spec.recognition.iter().map(|&(o, t)| (o, t, None)).collect(),
            success: false,
            names: spec.agent_names(),
            returns: vec![0.0; spec.n_agents()],
        })
    }

    /// The recognition pairs (observer, watched).
    fn pairs(&self) -> Vec<(usize, usize)> {
        self.recognised_from.iter().map(|&(o, t, _)| (o, t)).collect()
    }

    /// Record step `t`: where the agents are, every observer's belief and whether its
    /// prediction is right, every agent's `P^i` estimate.
    fn step(&mut self, env: &dyn Environment, t: u32, reports: &[StepReport], config: &TrainConfig) {
        let Some(world) = world_of(env) else { return };
        self.positions.push(world.agents().iter().map(|b| b.pos).collect());
        for (o, tgt, from) in &mut self.recognised_from {
            let b = reports[*o].beliefs[*tgt].probs_unchecked();
            let truth = env.true_goal(*tgt).unwrap_or(usize::MAX);
            let correct =
                b.is_some_and(|p| Belief::predict_slice(p, config.undecided_threshold) == Prediction::Goal(truth));
            match (correct, *from) {
                (true, None) => *from = Some(t as usize),
                (false, _) => *from = None,
                _ => {}
            }
        }
        self.beliefs.push(crate::render::BeliefRows::frame(&self.pairs(), reports));
    }
}

const COLORS: [RGBColor; 5] =
    [RGBColor(30, 90, 200), RGBColor(230, 120, 0), RGBColor(150, 40, 160), RGBColor(0, 150, 150), RGBColor(120, 60, 0)];
const PX: u32 = 640;

/// Draw `ep` up to step `upto` (all of it for `None`).
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    ep: &NavEpisode,
    title: &str,
    upto: Option<usize>,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("{x:?}");
    area.fill(&WHITE).map_err(e)?;
    let lim = 1.25;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 12))
        .margin(10)
        .build_cartesian_2d(-lim..lim, -lim..lim)
        .map_err(e)?;
    let plot_px = area.dim_in_pixel().0.saturating_sub(20) as f64;
    let px = |r: f64| ((r / (2.0 * lim)) * plot_px).max(2.0) as i32;
    let grey = RGBColor(110, 110, 120);
    chart
        .draw_series(ep.obstacles.iter().map(|&(p, r)| Circle::new((p[0], p[1]), px(r), grey.mix(0.8).filled())))
        .map_err(e)?;
    for (l, p) in ep.landmarks.iter().enumerate() {
        let target = Some(l) == ep.target;
        let color = if target { RGBColor(30, 160, 60) } else { RGBColor(60, 60, 60) };
        chart
            .draw_series(std::iter::once(Circle::new((p[0], p[1]), if target { 8 } else { 5 }, color.filled())))
            .map_err(e)?;
        let label = if target { format!("L{} (target)", l + 1) } else { format!("L{}", l + 1) };
        chart
            .draw_series(std::iter::once(Text::new(
                label,
                (p[0] + 0.04, p[1] + 0.04),
                ("sans-serif", 13).into_font().color(&color),
            )))
            .map_err(e)?;
    }
    let end = upto.map_or(ep.positions.len(), |u| (u + 1).min(ep.positions.len()));
    for a in 0..ep.names.len() {
        let color = COLORS[a % COLORS.len()];
        let pts: Vec<(f64, f64)> = ep.positions[..end].iter().map(|p| (p[a][0], p[a][1])).collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(e)?
            .label(ep.names[a].clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(3)));
        chart.draw_series(pts.first().map(|&p| Cross::new(p, 5, color.stroke_width(2)))).map_err(e)?;
        if let Some(&last) = pts.last() {
            chart
                .draw_series(std::iter::once(Circle::new(last, px(ep.agent_radius), color.mix(0.35).filled())))
                .map_err(e)?;
        }
    }
    // where each observer first predicted correctly, for good
    for &(o, t, from) in &ep.recognised_from {
        let Some(k) = from.filter(|&k| k < end) else { continue };
        let p = ep.positions[k][o];
        let color = COLORS[o % COLORS.len()];
        chart.draw_series(std::iter::once(TriangleMarker::new((p[0], p[1]), 9, color.filled()))).map_err(e)?;
        let label = format!("{} reads {} at t={k}", ep.names[o], ep.names[t]);
        chart
            .draw_series(std::iter::once(Text::new(label, (p[0] + 0.05, p[1] - 0.08), ("sans-serif", 12))))
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(e)?;
    Ok(())
}

fn title_of(dir: &Path, ep: &NavEpisode) -> Result<String> {
    let config = crate::cli::config_of_run(dir)?;
    let short = |s: &str| s.replace("agent", "a");
    let reads: Vec<String> = ep
        .recognised_from
        .iter()
        .map(|&(o, t, f)| match f {
            Some(k) => format!("{} reads {} from t={k}", short(&ep.names[o]), short(&ep.names[t])),
            None => format!("{} never reads {}", short(&ep.names[o]), short(&ep.names[t])),
        })
        .collect();
    let reads = if reads.is_empty() { String::new() } else { format!("; {}", reads.join(", ")) };
    Ok(format!(
        "{} episode {}: {}{reads}",
        crate::report::group_label(&config),
        ep.episode,
        if ep.success { "success" } else { "no success" },
    ))
}

/// Draw episode `n` of `dir` into `<out>.svg` and `<out>.png` (and `<out>.gif` with `gif`).
pub fn render(dir: &Path, n: u64, out: &Path, gif: bool) -> Result<Vec<PathBuf>> {
    let ep = reproduce(dir, n)?;
    let title = title_of(dir, &ep)?;
    crate::report::ensure_font()?;
    let size = (PX, PX + 30);
    let mut written = Vec::new();
    let svg = crate::render::with_suffix(out, "svg");
    let png = crate::render::with_suffix(out, "png");
    let (tmp_svg, tmp_png) = (crate::render::with_suffix(out, "svg.tmp"), crate::render::with_suffix(out, "tmp.png"));
    {
        let root = SVGBackend::new(&tmp_svg, size).into_drawing_area();
        panel(&root, &ep, &title, None)?;
        root.present().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    }
    {
        let root = BitMapBackend::new(&tmp_png, size).into_drawing_area();
        panel(&root, &ep, &title, None)?;
        root.present().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    }
    std::fs::rename(&tmp_svg, &svg).with_context(|| svg.display().to_string())?;
    std::fs::rename(&tmp_png, &png).with_context(|| png.display().to_string())?;
    written.extend([svg, png]);
    if gif {
        let path = crate::render::with_suffix(out, "gif");
        write_gif(&ep, &title, &path)?;
        written.push(path);
    }
    Ok(written)
}

/// An animated GIF of `ep`, one frame a step, with the rows of belief bars under the map (every
/// observer's belief over the landmarks, every agent's `P^i` estimate, where they exist),
/// written to a temporary file and renamed.
pub fn write_gif(ep: &NavEpisode, title: &str, path: &Path) -> Result<()> {
    crate::report::ensure_font()?;
    let rows =
        crate::render::BeliefRows::new(crate::render::BeliefRows::labels(&ep.pairs(), &ep.names), ep.beliefs.clone());
    let size = (PX, PX + 30 + rows.height());
    let goals: Vec<String> = (1..=ep.landmarks.len()).map(|l| format!("L{l}")).collect();
    let tmp = crate::render::with_suffix(path, "tmp.gif");
    {
        let root = BitMapBackend::gif(&tmp, size, 150).map_err(|e| anyhow::anyhow!("{e:?}"))?.into_drawing_area();
        for t in 0..ep.positions.len() {
            let (top, bottom) = root.split_vertically(PX + 30);
            panel(&top, ep, &format!("{title} (t={t})"), Some(t))?;
            rows.draw(&bottom, t, &goals, ep.target.unwrap_or(usize::MAX))?;
            root.present().map_err(|e| anyhow::anyhow!("{e:?}"))?;
        }
    }
    std::fs::rename(&tmp, path).with_context(|| path.display().to_string())?;
    Ok(())
}

/// `maal eval --gif` on a particle run (Simple Navigation, simple-spread): greedy episode `k`
/// of the evaluation block after `done` training episodes, as `maal eval` played it (watched
/// through the evaluation's own loop, [`crate::eval::replay_episode`]), drawn as an animation.
pub fn eval_gif(
    dir: &Path,
    done: u64,
    k: u64,
    expected: &maal_shared::metrics::EpisodeMetrics,
    path: &Path,
) -> Result<()> {
    let config: TrainConfig = crate::cli::config_of_run(dir)?;
    let mut ep: Option<NavEpisode> = None;
    crate::eval::replay_episode(dir, &config, done, k, expected, |t, env, reports| {
        if t == 0 {
            // numbered as the evaluation numbers its episodes: by the training episodes done
            ep = NavEpisode::begin(env, &config, done);
        }
        if let Some(ep) = ep.as_mut() {
            ep.step(env, t, reports, &config);
        }
    })?;
    let Some(mut ep) = ep else { bail!("{}: --gif on this run: its domain is not a particle domain", dir.display()) };
    ep.success = expected.success;
    ep.returns = expected.returns.clone();
    let title = title_of(dir, &ep)?.replacen(" episode ", &format!(" greedy episode {k} after "), 1);
    write_gif(&ep, &title, path)
}
