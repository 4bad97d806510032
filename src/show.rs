//! `maal show`: the maze in the terminal, and with a run, the greedy trajectory of the trained
//! agents for each goal drawn on it.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};

use maal_env_server::env::{Environment, Observations, Outcome};
use maal_env_server::lfm::{maze_spec, LeadFollowMaze};
use maal_env_server::maze::Maze;
use maal_env_server::session::{write_wire_observations, AgentLink};
use maal_shared::belief::Prediction;
use maal_shared::config::TrainConfig;
use maal_shared::rundir::RunDir;
use maal_shared::wire::{ActionData, Observation, StepReport, MAX_AGENTS};

use crate::runner::{build_agent, load_maze, InProcessLink};

/// One greedy episode of trained agents with a chosen goal.
#[derive(Debug, Clone)]
pub struct Trajectory {
    pub goal: usize,
    /// Cells of every agent at t = 0..=T.
    pub cells: Vec<Vec<u32>>,
    /// The (first) follower's prediction of the leader's goal at t = 0..=T (empty for a MARL
    /// baseline, which recognises nothing).
    pub predictions: Vec<Prediction>,
    pub success: bool,
}

/// Roll out the greedy policy of the run in `dir` for every goal.
pub fn greedy_trajectories(dir: &Path) -> Result<(Maze, Vec<Trajectory>)> {
    let config = crate::cli::config_of_run(dir)?;
    let rd = RunDir { root: dir.to_path_buf() };
    let done = rd.latest_checkpoint()?.with_context(|| format!("{}: no complete checkpoint to show", dir.display()))?;
    let maze = load_maze(&config)?;
    let spec = maze_spec(&maze, &config.rules);
    let mut out = Vec::new();
    for goal in 0..maze.n_exits() {
        if config.algorithm.is_joint() {
            // a MARL baseline: its trainer's greedy copy acts for the whole team
            let env = LeadFollowMaze::new(maze.clone(), config.rules);
            let mut state = Vec::new();
            env.state(&mut state);
            let mut trainer =
                maal_agents::marl::build(&spec, &config, state.len(), Some(&rd.agent_checkpoint(done, 0)))?;
            let mut link = crate::joint::JointLink::new(trainer.evaluator());
            out.push(rollout(&config, &maze, &mut link, done, goal, false)?);
            continue;
        }
        let agents = (0..spec.n_agents())
            .map(|i| build_agent(i, &spec, Box::new(maze.clone()), &config, Some((&rd, done))))
            .collect::<Result<Vec<_>, _>>()?;
        let mut link = InProcessLink { agents };
        link.agents.iter_mut().for_each(|a| a.set_evaluation(true));
        out.push(rollout(&config, &maze, &mut link, done, goal, true)?);
    }
    Ok((maze, out))
}

/// One greedy episode with `goal` through `link`, the same lockstep exchange as training;
/// `recognition` reads the follower's predictions from its reports.
fn rollout(
    config: &TrainConfig,
    maze: &Maze,
    link: &mut dyn AgentLink,
    episode: u64,
    goal: usize,
    recognition: bool,
) -> Result<Trajectory> {
    let mut env = LeadFollowMaze::new(maze.clone(), config.rules);
    let n = env.spec().n_agents();
    let mut state = Vec::new();
    let mut env_obs = Observations::for_spec(env.spec());
    let mut outcome = Outcome::default();
    let mut obs = [Observation::empty(0, n); MAX_AGENTS];
    env.reset_with_goal(goal, &mut env_obs);
    let mut t = Trajectory { goal, cells: Vec::new(), predictions: Vec::new(), success: false };
    let mut actions = [ActionData::NONE; MAX_AGENTS];
    let mut reports = [StepReport::empty(0); MAX_AGENTS];
    let mut step = 0;
    write_wire_observations(&env, episode, step, &env_obs, &outcome, &actions, &mut obs[..n]);
    loop {
        t.cells.push(env.cells().to_vec());
        if link.wants_state() {
            env.state(&mut state);
            link.observe_state(&state);
        }
        link.exchange(&obs[..n], &mut actions[..n], &mut reports[..n])?;
        if recognition {
            // the (first) follower's belief about the leader at this step
            let belief = if n > 1 { reports[1].beliefs[0].decode()? } else { None };
            t.predictions.push(belief.map_or(Prediction::Undecided, |b| b.predict(config.undecided_threshold)));
        }
        if obs[0].done() {
            t.success = obs[0].success();
            break;
        }
        env.step(&actions[..n], &mut env_obs, &mut outcome)?;
        step += 1;
        write_wire_observations(&env, episode, step, &env_obs, &outcome, &actions, &mut obs[..n]);
    }
    Ok(t)
}

/// The map with the leader's route (`*`), the follower's (`+`), shared cells (`@`).
pub fn draw(maze: &Maze, t: &Trajectory) -> String {
    let mut marks = Vec::new();
    let n = t.cells.first().map_or(0, |c| c.len());
    let mut leader = std::collections::HashSet::new();
    let mut follower = std::collections::HashSet::new();
    for c in &t.cells {
        leader.insert(c[0]);
        for &f in &c[1..n] {
            follower.insert(f);
        }
    }
    for &c in &leader {
        marks.push((c, if follower.contains(&c) { '@' } else { '*' }));
    }
    for &c in &follower {
        if !leader.contains(&c) {
            marks.push((c, '+'));
        }
    }
    marks.push((maze.leader_start, 'L'));
    for &f in &maze.follower_starts {
        marks.push((f, 'F'));
    }
    for (g, &c) in maze.exit_cells.iter().enumerate() {
        marks.push((c, maze.exit_letters[g]));
    }
    marks.sort_by_key(|m| m.0);
    maze.render(&marks)
}

/// The agents' names in a trajectory: `leader`, then `follower` or `follower1`...
pub(crate) fn agent_names(t: &Trajectory) -> Vec<String> {
    let n = t.cells.first().map_or(0, |c| c.len());
    (0..n)
        .map(|k| match (k, n) {
            (0, _) => "leader".to_string(),
            (_, 2) => "follower".to_string(),
            _ => format!("follower{k}"),
        })
        .collect()
}

/// A route as `(row,col)` cells (an exit as its letter, a start as `L`/`F` with its cell), a
/// stay of several steps as `x<steps>`: `L(1,3) (1,4)=B`.
pub fn route(maze: &Maze, cells: impl Iterator<Item = u32>) -> String {
    let mut parts: Vec<(u32, usize)> = Vec::new();
    for c in cells {
        match parts.last_mut() {
            Some((last, k)) if *last == c => *k += 1,
            _ => parts.push((c, 1)),
        }
    }
    parts
        .iter()
        .map(|&(c, k)| {
            let (r, col) = maze.position(c);
            let mut p = format!("({r},{col})");
            if let Some(g) = maze.exit_of(c) {
                p.push_str(&format!("={}", maze.exit_letters[g]));
            } else if c == maze.leader_start {
                p = format!("L{p}");
            } else if maze.follower_starts.contains(&c) {
                p = format!("F{p}");
            }
            if k > 1 {
                p.push_str(&format!("x{k}"));
            }
            p
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The text `maal show` prints.
/// The run's training success per goal over its summary's last window (empty without a
/// summary.json, or for a run from before issue 31).
fn training_success_per_goal(dir: &Path) -> Vec<maal_shared::metrics::GoalSuccess> {
    let Ok(text) = std::fs::read_to_string(dir.join("summary.json")) else { return Vec::new() };
    serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|v| serde_json::from_value(v["last_window"]["per_goal"].clone()).ok())
        .unwrap_or_default()
}

/// `maal maze chance`: per goal, the share of episodes an exploring team ends in success, on
/// a wrong exit and at the limit, for each epsilon and limit
/// ([`maal_env_server::domains::chance`]), and what that share makes of the paper's 250,000
/// training episodes (a quarter of them per goal on a four-exit maze).
pub fn chance_table(
    maze_file: Option<&Path>,
    epsilons: &[f64],
    limits: &[u32],
    episodes: u64,
    seed: u64,
) -> Result<String> {
    use maal_env_server::domains::chance::explore;
    let maze = match maze_file {
        Some(p) => Maze::from_file(p)?,
        None => Maze::default_maze(),
    };
    let mut out = format!(
        "{}: {} exits; each agent explores with probability epsilon (a uniform action), else stands still; {episodes} episodes per goal and row, seed {seed}\n\n",
        maze_file.map_or("the default maze".to_string(), |p| p.display().to_string()),
        maze.n_exits()
    );
    out += "| epsilon | limit | goal | oracle steps | success | wrong exit | at the limit | successes in 250k episodes played so |\n";
    out += "|---|---|---|---|---|---|---|---|\n";
    for &epsilon in epsilons {
        for &limit in limits {
            let rules = maal_shared::config::MazeRules { max_steps: limit, ..Default::default() };
            let mut rng = maal_shared::seeding::maze_rng(seed);
            let goals = explore(&maze, &rules, epsilon, episodes, &mut rng);
            let share = |k: u64| k as f64 / episodes as f64;
            for g in &goals {
                let expected = share(g.successes) * 250_000.0 / goals.len() as f64;
                out += &format!(
                    "| {epsilon} | {limit} | {} | {} | {:.6} | {:.4} | {:.4} | {expected:.1} |\n",
                    g.letter,
                    g.oracle_steps,
                    share(g.successes),
                    share(g.wrong_exits),
                    share(g.timeouts)
                );
            }
        }
    }
    Ok(out)
}

pub fn show_text(maze_file: Option<&Path>, run: Option<&Path>) -> Result<String> {
    let mut s = String::new();
    match run {
        None => {
            let maze = match maze_file {
                Some(p) => Maze::from_file(p)?,
                None => Maze::default_maze(),
            };
            let marks: Vec<_> = std::iter::once((maze.leader_start, 'L'))
                .chain(maze.follower_starts.iter().map(|&f| (f, 'F')))
                .collect();
            writeln!(
                s,
                "{}x{} maze, exits {}, {} follower(s)",
                maze.rows,
                maze.cols,
                maze.exit_letters.iter().collect::<String>(),
                maze.follower_starts.len()
            )?;
            s.push_str(&maze.render(&marks));
            let rules = maal_shared::config::MazeRules::default();
            let follower = |g: usize| {
                maze.follower_starts.iter().map(|&f| maze.distance(g, f).to_string()).collect::<Vec<_>>().join(", ")
            };
            for (g, &e) in maze.exit_letters.iter().enumerate() {
                writeln!(
                    s,
                    "exit {e}: leader {} steps, follower {} steps, oracle team {} steps, oracle score {:.4}",
                    maze.distance(g, maze.leader_start),
                    follower(g),
                    maze.oracle_steps(g),
                    maze.oracle_score(g, &rules)
                )?;
            }
            let k = maze.n_exits() as f64;
            writeln!(
                s,
                "oracle on average over the exits: team {:.2} steps, score {:.4} (move cost {}, success reward {})",
                (0..maze.n_exits()).map(|g| maze.oracle_steps(g) as f64).sum::<f64>() / k,
                (0..maze.n_exits()).map(|g| maze.oracle_score(g, &rules)).sum::<f64>() / k,
                rules.move_cost,
                rules.success_reward
            )?;
            let b = maze.first_move_bound();
            let moves: Vec<&str> = b.moves.iter().map(|&a| maal_env_server::maze::ACTIONS[a]).collect();
            let steps: Vec<String> = maze.exit_letters.iter().zip(&b.steps).map(|(e, n)| format!("{e} {n}")).collect();
            writeln!(
                s,
                "first-move bound (the follower learns the goal from the leader's first move at the earliest; \
                 its first move {}): team {} steps, {:.2} on average, oracle gap {:.3}; no team that reaches every goal beats it",
                moves.join(", "),
                steps.join(", "),
                b.steps.iter().map(|&n| n as f64).sum::<f64>() / k,
                b.gap
            )?;
        }
        Some(dir) => {
            let (maze, trajs) = greedy_trajectories(dir)?;
            let trained = training_success_per_goal(dir);
            for t in &trajs {
                let letter = maze.exit_letters[t.goal];
                let steps = t.cells.len() - 1;
                let first_correct = t.predictions.iter().rposition(|p| !p.is_correct(t.goal)).map_or(0, |k| k + 1);
                writeln!(
                    s,
                    "goal {letter}: {} in {steps} steps (oracle {}); follower {}",
                    if t.success { "success" } else { "no success" },
                    maze.oracle_steps(t.goal),
                    if t.predictions.is_empty() {
                        "recognises nothing (a MARL baseline)".to_string()
                    } else if first_correct > steps {
                        format!("never settles on {letter}")
                    } else {
                        format!("predicts {letter} from step {first_correct}")
                    }
                )?;
                if let Some(g) = trained.iter().find(|g| g.goal == letter.to_string()) {
                    writeln!(
                        s,
                        "  in training, the last {} episodes aimed at {letter} succeeded {:.3} of the time",
                        g.episodes, g.success_rate
                    )?;
                }
                s.push_str(&draw(&maze, t));
                // every cell in words too: a route over start and exit cells leaves no mark
                for (k, name) in agent_names(t).iter().enumerate() {
                    writeln!(s, "{name} route: {}", route(&maze, t.cells.iter().map(|c| c[k])))?;
                }
                s.push('\n');
            }
            s.push_str("* leader, + follower, @ both\n");
        }
    }
    Ok(s)
}
