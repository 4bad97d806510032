//! How often a team that only explores reaches the maze's success by chance (`maal maze
//! chance`): each agent takes a uniform action with probability `epsilon` and stands still
//! otherwise. Epsilon 1 is the uniform random team that a value learner's first episodes play;
//! epsilon 0.05 is the team of a learner that has settled on standing still and explores at
//! its floor. Played through [`LeadFollowMaze`] itself, so the rules are the environment's:
//! an agent on an exit stays there, any agent on another exit ends the episode in failure, and
//! the limit truncates it. This is the measure behind issue 27's "the success reward is never
//! seen" (docs/baselines.md, "What is not reached").

use maal_shared::config::MazeRules;
use maal_shared::seeding::Rng;
use maal_shared::wire::ActionData;
use rand::Rng as _;

use crate::env::{Environment, Observations, Outcome};
use crate::lfm::LeadFollowMaze;
use crate::maze::{Maze, ACTIONS, STAY};

/// What an exploring team did in its episodes with one goal.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalChance {
    /// The exit's letter.
    pub letter: char,
    /// The oracle team's steps to it.
    pub oracle_steps: u32,
    pub episodes: u64,
    /// Episodes that ended with every agent on the goal.
    pub successes: u64,
    /// Episodes that ended with an agent on another exit.
    pub wrong_exits: u64,
    /// Episodes truncated at the limit.
    pub timeouts: u64,
}

impl GoalChance {
    pub fn success_rate(&self) -> f64 {
        self.successes as f64 / self.episodes.max(1) as f64
    }
}

/// Play `episodes_per_goal` episodes with each goal, every agent exploring with probability
/// `epsilon` (a uniform action over all five, stay included) and standing still otherwise,
/// episodes truncated at `rules.max_steps`. Deterministic in `rng`.
pub fn explore(maze: &Maze, rules: &MazeRules, epsilon: f64, episodes_per_goal: u64, rng: &mut Rng) -> Vec<GoalChance> {
    let mut env = LeadFollowMaze::new(maze.clone(), *rules);
    let n = env.spec().agents.len();
    let mut obs = Observations::for_spec(env.spec());
    let mut actions = vec![ActionData::NONE; n];
    let mut out = Outcome::default();
    (0..maze.n_exits())
        .map(|goal| {
            let mut g = GoalChance {
                letter: maze.exit_letters[goal],
                oracle_steps: maze.oracle_steps(goal),
                episodes: episodes_per_goal,
                successes: 0,
                wrong_exits: 0,
                timeouts: 0,
            };
            for _ in 0..episodes_per_goal {
                env.reset_with_goal(goal, &mut obs);
                loop {
                    for a in actions.iter_mut() {
                        let k = if rng.random_bool(epsilon) { rng.random_range(0..ACTIONS.len()) } else { STAY };
                        *a = ActionData::discrete(k);
                    }
                    env.step(&actions, &mut obs, &mut out).expect("valid actions in a running episode");
                    if out.success {
                        g.successes += 1;
                    } else if out.truncated {
                        g.timeouts += 1;
                    } else if out.done(n) {
                        g.wrong_exits += 1;
                    } else {
                        continue;
                    }
                    break;
                }
            }
            g
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Maze {
        Maze::parse("#AFLB#\n", "tiny").unwrap()
    }

    /// `#AFLB#` (exits A and B, the follower at 2, the leader at 3). One step: no success is
    /// possible (the follower cannot reach B, nor the leader A), and a wrong exit is one agent's
    /// one move (goal B: the follower left; goal A: the leader right), 1/5. Two steps, goal B:
    /// the follower must move right twice (1/25); the leader must be on B, right at once (1/5)
    /// or after a move that keeps it at 3 (up, down, stay: 3/5 x 1/5), 8/25 in all; so
    /// 8/625. Goal A mirrors it.
    #[test]
    fn chances_on_the_tiny_maze_are_the_joint_actions_share() {
        let mut rng = maal_shared::seeding::maze_rng(1);
        for (limit, success, wrong) in [(1, 0.0, Some(0.2)), (2, 8.0 / 625.0, None)] {
            let rules = MazeRules { max_steps: limit, ..MazeRules::default() };
            let g = explore(&tiny(), &rules, 1.0, 60_000, &mut rng);
            assert_eq!(g.len(), 2);
            for c in &g {
                assert_eq!(c.successes + c.wrong_exits + c.timeouts, c.episodes);
                assert!((c.success_rate() - success).abs() < 0.0015, "limit {limit}: {c:?}");
                if let Some(w) = wrong {
                    assert!((c.wrong_exits as f64 / c.episodes as f64 - w).abs() < 0.01, "limit {limit}: {c:?}");
                }
            }
        }
    }

    /// A team that never explores stands still to the limit; the generator decides the rest.
    #[test]
    fn standing_still_never_succeeds_and_the_seed_decides() {
        let maze = Maze::default_maze();
        let rules = MazeRules::default();
        let still = explore(&maze, &rules, 0.0, 50, &mut maal_shared::seeding::maze_rng(0));
        assert!(still.iter().all(|c| c.timeouts == 50 && c.successes == 0));
        let a = explore(&maze, &rules, 1.0, 300, &mut maal_shared::seeding::maze_rng(4));
        let b = explore(&maze, &rules, 1.0, 300, &mut maal_shared::seeding::maze_rng(4));
        assert_eq!(a, b);
        let letters: String = a.iter().map(|c| c.letter).collect();
        assert_eq!(letters, "ABCD");
    }
}
