//! The Lead-Follow Maze (the paper's LFM) as an [`Environment`].
//!
//! Rules: actions up, down, left, right, stay; deterministic moves; a move into a wall leaves the
//! agent in place; agents may share a cell; an agent on an exit stays there. At reset the leader's
//! goal is drawn uniformly from the exits and told to the leader only. The episode terminates
//! with success when every agent stands on the leader's goal (each agent then receives
//! `success_reward`), with failure when any agent stands on another exit (`failure_reward`), and
//! is truncated at `max_steps`. Every move action (not stay, not while on an exit) costs
//! `move_cost`. The last observation reveals the leader's goal to everyone.

use maal_shared::config::MazeRules;
use maal_shared::seeding::Rng;
use maal_shared::spec::{ActionSpace, AgentSpec, EnvSpec, GoalModel, Role};
use maal_shared::wire::{
    ActionData, MessageHeader, Observation, FLAG_SUCCESS, FLAG_TERMINATED, FLAG_TRUNCATED, MAX_AGENTS, NO_GOAL,
};
use rand::Rng as _;

use crate::env::{EnvError, Environment};
use crate::maze::{Maze, ACTIONS, STAY};

/// Agent 0 is the leader; agents 1.. are the followers.
pub const LEADER: usize = 0;

/// The names of the agents for `followers` followers: `leader`, then `follower` (one) or
/// `follower1`.. (several).
pub fn agent_specs(followers: usize) -> Vec<AgentSpec> {
    let mut v = vec![AgentSpec { name: "leader".into(), role: Role::Leader }];
    for k in 1..=followers {
        let name = if followers == 1 { "follower".to_string() } else { format!("follower{k}") };
        v.push(AgentSpec { name, role: Role::Follower });
    }
    v
}

/// The maze a config names (its file, or the embedded default), with its follower count.
pub fn load_maze(config: &maal_shared::config::TrainConfig) -> Result<Maze, crate::maze::MazeError> {
    let maze = match &config.maze {
        Some(p) => Maze::from_file(p)?,
        None => Maze::default_maze(),
    };
    Ok(match config.followers {
        Some(k) => maze.with_followers(k),
        None => maze,
    })
}

/// The maze's spec, for processes that know the maze but do not run it.
pub fn maze_spec(maze: &Maze, rules: &MazeRules) -> EnvSpec {
    EnvSpec {
        agents: agent_specs(maze.follower_starts.len()),
        goal_names: maze.exit_letters.iter().map(|c| c.to_string()).collect(),
        action_space: ActionSpace::Discrete { n: ACTIONS.len() },
        n_cells: maze.n_cells(),
        n_features: 0,
        max_steps: rules.max_steps,
    }
}

pub struct LeadFollowMaze {
    maze: Maze,
    rules: MazeRules,
    spec: EnvSpec,
    episode: u64,
    t: u32,
    goal: usize,
    cells: [u32; MAX_AGENTS],
    done: bool,
}

impl LeadFollowMaze {
    pub fn new(maze: Maze, rules: MazeRules) -> Self {
        let spec = maze_spec(&maze, &rules);
        LeadFollowMaze { maze, rules, spec, episode: 0, t: 0, goal: 0, cells: [0; MAX_AGENTS], done: true }
    }

    pub fn maze(&self) -> &Maze {
        &self.maze
    }

    fn n(&self) -> usize {
        self.spec.agents.len()
    }

    fn write_obs(&self, obs: &mut [Observation], actions: &[ActionData], rewards: &[f64], flags: u32) {
        let n = self.n();
        for (i, o) in obs.iter_mut().enumerate().take(n) {
            o.header = MessageHeader { episode: self.episode, step: self.t, agent: i as u32 };
            o.n_agents = n as u32;
            o.goal = if i == LEADER { self.goal as u32 } else { NO_GOAL };
            o.flags = flags;
            o.n_features = 0;
            o.reward = rewards[i];
            o.cells = self.cells;
            o.last_actions[..n].copy_from_slice(&actions[..n]);
            o.revealed_goals = [NO_GOAL; MAX_AGENTS];
            if flags & (FLAG_TERMINATED | FLAG_TRUNCATED) != 0 {
                o.revealed_goals[LEADER] = self.goal as u32;
            }
        }
    }
}

impl LeadFollowMaze {
    /// Start an episode with a chosen goal instead of a drawn one (for displays and tests).
    pub fn reset_with_goal(&mut self, episode: u64, goal: usize, obs: &mut [Observation]) {
        self.episode = episode;
        self.t = 0;
        self.done = false;
        self.goal = goal;
        self.cells = [0; MAX_AGENTS];
        self.cells[LEADER] = self.maze.leader_start;
        for (k, &c) in self.maze.follower_starts.iter().enumerate() {
            self.cells[1 + k] = c;
        }
        self.write_obs(obs, &[ActionData::NONE; MAX_AGENTS], &[0.0; MAX_AGENTS], 0);
    }
}

impl Environment for LeadFollowMaze {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, episode: u64, rng: &mut Rng, obs: &mut [Observation]) {
        let goal = rng.random_range(0..self.maze.n_exits());
        self.reset_with_goal(episode, goal, obs);
    }

    fn step(&mut self, actions: &[ActionData], obs: &mut [Observation]) -> Result<(), EnvError> {
        if self.done {
            return Err(EnvError::EpisodeOver);
        }
        let n = self.n();
        for (i, a) in actions.iter().enumerate().take(n) {
            if !matches!(a.discrete_index(), Some(k) if k < ACTIONS.len()) || a.dim != 0 {
                return Err(EnvError::BadAction {
                    agent: i,
                    name: self.spec.agents[i].name.clone(),
                    action: *a,
                    space: format!("discrete 0..{}", ACTIONS.len()),
                });
            }
        }
        let mut rewards = [0.0; MAX_AGENTS];
        for i in 0..n {
            let a = actions[i].discrete as usize;
            if self.maze.exit_of(self.cells[i]).is_some() {
                continue; // an agent on an exit stays there, at no cost
            }
            if a != STAY {
                rewards[i] += self.rules.move_cost;
            }
            self.cells[i] = self.maze.step(self.cells[i], a);
        }
        self.t += 1;
        let goal_cell = self.maze.exit_cells[self.goal];
        let all_on_goal = self.cells[..n].iter().all(|&c| c == goal_cell);
        let any_wrong = self.cells[..n].iter().any(|&c| c != goal_cell && self.maze.exit_of(c).is_some());
        let mut flags = 0;
        if any_wrong {
            flags = FLAG_TERMINATED;
            rewards[..n].iter_mut().for_each(|r| *r += self.rules.failure_reward);
        } else if all_on_goal {
            flags = FLAG_TERMINATED | FLAG_SUCCESS;
            rewards[..n].iter_mut().for_each(|r| *r += self.rules.success_reward);
        } else if self.t >= self.rules.max_steps {
            flags = FLAG_TRUNCATED;
        }
        self.done = flags != 0;
        self.write_obs(obs, actions, &rewards, flags);
        Ok(())
    }

    fn goals(&self) -> Vec<Option<usize>> {
        (0..self.n()).map(|i| (i == LEADER).then_some(self.goal)).collect()
    }

    fn oracle_steps(&self) -> Option<u32> {
        Some(self.maze.oracle_steps(self.goal))
    }
}

impl GoalModel for Maze {
    /// Minus the remaining distance to `goal` after each action (-1e6 where unreachable).
    fn goal_action_values(&self, cell: u32, goal: usize, values: &mut [f64]) {
        for (a, v) in values.iter_mut().enumerate() {
            let d = self.distance(goal, self.step(cell, a));
            *v = if d == crate::maze::UNREACHABLE { -1e6 } else { -(d as f64) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maal_shared::seeding::env_rng;

    fn run(env: &mut LeadFollowMaze, obs: &mut [Observation], plan: &[[usize; 2]]) {
        for p in plan {
            let acts = [ActionData::discrete(p[0]), ActionData::discrete(p[1])];
            env.step(&acts, obs).unwrap();
        }
    }

    fn tiny() -> LeadFollowMaze {
        // L and F side by side, exits A left of F and B right of L
        LeadFollowMaze::new(Maze::parse("#####\n#AFLB\n#####\n", "tiny").unwrap(), MazeRules::default())
    }

    #[test]
    fn goal_is_private_and_revealed_at_the_end() {
        let mut env = tiny();
        let mut obs = [Observation::empty(0, 2); 2];
        let mut rng = env_rng(1);
        env.reset(0, &mut rng, &mut obs);
        let g = env.goals()[0].unwrap();
        assert_eq!(obs[0].own_goal(), Some(g));
        assert_eq!(obs[1].own_goal(), None);
        assert!(obs[1].revealed_goals.iter().all(|&v| v == NO_GOAL));
        // both walk to the goal
        let (a, b) = if g == 0 { (2, 2) } else { (3, 3) };
        run(&mut env, &mut obs, &[[a, b]]);
        assert!(!obs[0].done());
        run(&mut env, &mut obs, &[[a, b]]);
        assert!(obs[1].done() && obs[1].success() && obs[1].terminated());
        assert_eq!(obs[1].revealed_goals[0], g as u32);
    }

    #[test]
    fn success_failure_costs_and_truncation() {
        let mut env = tiny();
        let mut obs = [Observation::empty(0, 2); 2];
        let mut rng = env_rng(3);
        // find a seed-drawn goal B (index 1) episode
        loop {
            env.reset(0, &mut rng, &mut obs);
            if env.goals()[0] == Some(1) {
                break;
            }
        }
        // leader right onto B (cost), follower stays (free)
        run(&mut env, &mut obs, &[[3, 4]]);
        assert!((obs[0].reward + 0.01).abs() < 1e-12 && obs[1].reward == 0.0);
        // leader on the exit: its moves are free and ignored
        run(&mut env, &mut obs, &[[2, 3]]);
        assert_eq!(obs[0].reward, -0.01 * 0.0);
        assert_eq!(obs[0].cells[0], env.maze().exit_cells[1]);
        run(&mut env, &mut obs, &[[2, 3]]);
        assert!(obs[0].success());
        assert!((obs[1].reward - (1.0 - 0.01)).abs() < 1e-12);
        assert!(env.step(&[ActionData::discrete(4); 2], &mut obs).is_err());

        // failure: the follower walks onto A
        env.reset(1, &mut rng, &mut obs);
        let g = env.goals()[0].unwrap();
        let wrong_for_follower = if g == 0 { 3 } else { 2 };
        run(&mut env, &mut obs, &[[4, wrong_for_follower]]);
        if g == 1 {
            assert!(obs[0].terminated() && !obs[0].success());
        }

        // truncation at max_steps
        let mut env = LeadFollowMaze::new(env.maze().clone(), MazeRules { max_steps: 3, ..Default::default() });
        env.reset(2, &mut rng, &mut obs);
        run(&mut env, &mut obs, &[[4, 4], [4, 4]]);
        assert!(!obs[0].done());
        run(&mut env, &mut obs, &[[4, 4]]);
        assert!(obs[0].truncated() && !obs[0].terminated());
        assert_eq!(obs[0].header.step, 3);
    }

    #[test]
    fn bad_action_names_the_agent() {
        let mut env = tiny();
        let mut obs = [Observation::empty(0, 2); 2];
        env.reset(0, &mut env_rng(0), &mut obs);
        let e = env.step(&[ActionData::discrete(0), ActionData::discrete(9)], &mut obs).unwrap_err();
        assert!(e.to_string().contains("agent 1 (follower)"), "{e}");
    }

    #[test]
    fn goals_are_uniform() {
        let mut env = LeadFollowMaze::new(Maze::default_maze(), MazeRules::default());
        let mut obs = [Observation::empty(0, 2); 2];
        let mut rng = env_rng(9);
        let mut counts = [0; 4];
        for e in 0..4000 {
            env.reset(e, &mut rng, &mut obs);
            counts[env.goals()[0].unwrap()] += 1;
        }
        assert!(counts.iter().all(|&c| (900..1100).contains(&c)), "{counts:?}");
    }
}
