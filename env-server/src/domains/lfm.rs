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
use maal_shared::spec::{AgentSpec, EnvSpec, GoalModel, GoalTable, Role, Space};
use maal_shared::wire::{ActionData, MAX_AGENTS};
use rand::Rng as _;

use crate::env::{EnvError, Environment, Goals, Observations, Outcome};
use crate::maze::{Maze, ACTIONS, STAY};

/// Agent 0 is the leader; agents 1.. are the followers.
pub const LEADER: usize = 0;

/// The names of the agents for `followers` followers: `leader`, then `follower` (one) or
/// `follower1`.. (several). Every agent observes the cells of all agents.
pub fn agent_specs(followers: usize, n_cells: usize) -> Vec<AgentSpec> {
    let observation = Space::Box { low: 0.0, high: n_cells.saturating_sub(1) as f32, shape: followers + 1 };
    let action = Space::Discrete { n: ACTIONS.len() };
    let mut v = vec![AgentSpec {
        name: "leader".into(),
        role: Role::Leader,
        observation: observation.clone(),
        action: action.clone(),
    }];
    for k in 1..=followers {
        let name = if followers == 1 { "follower".to_string() } else { format!("follower{k}") };
        v.push(AgentSpec { name, role: Role::Follower, observation: observation.clone(), action: action.clone() });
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

/// The maze's spec. An observation is the cell of every agent, as `f32`s in agent order.
pub fn maze_spec(maze: &Maze, rules: &MazeRules) -> EnvSpec {
    let followers = maze.follower_starts.len();
    EnvSpec {
        domain: "maze".into(),
        agents: agent_specs(followers, maze.n_cells()),
        goal_names: maze.exit_letters.iter().map(|c| c.to_string()).collect(),
        recognition: (1..=followers).map(|k| (k, LEADER)).collect(),
        observes: (0..=followers).map(|i| (0..=followers).filter(|&j| j != i).collect()).collect(),
        n_cells: maze.n_cells(),
        max_steps: rules.max_steps,
        goal_values: Some(GoalTable::of(maze, maze.n_cells(), maze.exit_letters.len(), ACTIONS.len())),
    }
}

pub struct LeadFollowMaze {
    maze: Maze,
    rules: MazeRules,
    spec: EnvSpec,
    t: u32,
    goal: usize,
    cells: [u32; MAX_AGENTS],
    done: bool,
}

impl LeadFollowMaze {
    pub fn new(maze: Maze, rules: MazeRules) -> Self {
        let spec = maze_spec(&maze, &rules);
        LeadFollowMaze { maze, rules, spec, t: 0, goal: 0, cells: [0; MAX_AGENTS], done: true }
    }

    pub fn maze(&self) -> &Maze {
        &self.maze
    }

    /// The cell of every agent.
    pub fn cells(&self) -> &[u32] {
        &self.cells[..self.n()]
    }

    fn n(&self) -> usize {
        self.spec.agents.len()
    }

    fn write_obs(&self, obs: &mut Observations) {
        for i in 0..self.n() {
            for (o, &c) in obs.agent_mut(i).iter_mut().zip(&self.cells[..self.n()]) {
                *o = c as f32;
            }
        }
    }

    /// Start an episode with a chosen goal instead of a drawn one (for displays and tests).
    pub fn reset_with_goal(&mut self, goal: usize, obs: &mut Observations) {
        self.t = 0;
        self.done = false;
        self.goal = goal;
        self.cells = [0; MAX_AGENTS];
        self.cells[LEADER] = self.maze.leader_start;
        for (k, &c) in self.maze.follower_starts.iter().enumerate() {
            self.cells[1 + k] = c;
        }
        self.write_obs(obs);
    }
}

impl Goals for LeadFollowMaze {
    fn private_goal(&self, agent: usize) -> Option<usize> {
        (agent == LEADER).then_some(self.goal)
    }

    fn true_goal(&self, agent: usize) -> Option<usize> {
        self.private_goal(agent)
    }

    fn oracle_steps(&self) -> Option<u32> {
        Some(self.maze.oracle_steps(self.goal))
    }
}

impl Environment for LeadFollowMaze {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut Rng, obs: &mut Observations) {
        let goal = rng.random_range(0..self.maze.n_exits());
        self.reset_with_goal(goal, obs);
    }

    /// Evaluation episode `k` has goal `k mod exits`: a block covers the exits in turn.
    fn reset_eval(&mut self, k: u64, _rng: &mut Rng, obs: &mut Observations) {
        self.reset_with_goal((k % self.maze.n_exits() as u64) as usize, obs);
    }

    fn step(&mut self, actions: &[ActionData], obs: &mut Observations, out: &mut Outcome) -> Result<(), EnvError> {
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
        *out = Outcome::default();
        let rewards = &mut out.rewards;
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
        if any_wrong {
            out.terminated[..n].fill(true);
            rewards[..n].iter_mut().for_each(|r| *r += self.rules.failure_reward);
        } else if all_on_goal {
            out.terminated[..n].fill(true);
            out.success = true;
            rewards[..n].iter_mut().for_each(|r| *r += self.rules.success_reward);
        } else if self.t >= self.rules.max_steps {
            out.truncated = true;
        }
        self.done = out.done(n);
        self.write_obs(obs);
        Ok(())
    }

    /// The cell of every agent, then the leader's goal.
    fn state(&self, out: &mut Vec<f32>) {
        out.clear();
        out.extend(self.cells[..self.n()].iter().map(|&c| c as f32));
        out.push(self.goal as f32);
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

    struct Run {
        env: LeadFollowMaze,
        obs: Observations,
        out: Outcome,
    }

    impl Run {
        fn new(env: LeadFollowMaze) -> Self {
            let obs = Observations::for_spec(env.spec());
            Run { env, obs, out: Outcome::default() }
        }
        fn reset(&mut self, rng: &mut Rng) {
            self.env.reset(rng, &mut self.obs);
            self.out = Outcome::default();
        }
        fn play(&mut self, plan: &[[usize; 2]]) {
            for p in plan {
                let acts = [ActionData::discrete(p[0]), ActionData::discrete(p[1])];
                self.env.step(&acts, &mut self.obs, &mut self.out).unwrap();
            }
        }
        fn done(&self) -> bool {
            self.out.done(2)
        }
    }

    fn tiny() -> LeadFollowMaze {
        // L and F side by side, exits A left of F and B right of L
        LeadFollowMaze::new(Maze::parse("#####\n#AFLB\n#####\n", "tiny").unwrap(), MazeRules::default())
    }

    #[test]
    fn goal_is_private() {
        let mut r = Run::new(tiny());
        r.reset(&mut env_rng(1));
        let g = r.env.private_goal(0).unwrap();
        assert_eq!(r.env.private_goal(1), None);
        assert_eq!(r.env.true_goal(1), None);
        assert_eq!(r.obs.agent(1), &[r.env.maze().leader_start as f32, r.env.maze().follower_starts[0] as f32]);
        // both walk to the goal
        let (a, b) = if g == 0 { (2, 2) } else { (3, 3) };
        r.play(&[[a, b]]);
        assert!(!r.done());
        r.play(&[[a, b]]);
        assert!(r.done() && r.out.success && r.out.terminated[1] && !r.out.truncated);
        let mut st = Vec::new();
        r.env.state(&mut st);
        assert_eq!(st[2], g as f32);
    }

    #[test]
    fn success_failure_costs_and_truncation() {
        let mut r = Run::new(tiny());
        let mut rng = env_rng(3);
        // find a seed-drawn goal B (index 1) episode
        loop {
            r.reset(&mut rng);
            if r.env.private_goal(0) == Some(1) {
                break;
            }
        }
        // leader right onto B (cost), follower stays (free)
        r.play(&[[3, 4]]);
        assert!((r.out.rewards[0] + 0.01).abs() < 1e-12 && r.out.rewards[1] == 0.0);
        // leader on the exit: its moves are free and ignored
        r.play(&[[2, 3]]);
        assert_eq!(r.out.rewards[0], -0.01 * 0.0);
        assert_eq!(r.env.cells()[0], r.env.maze().exit_cells[1]);
        r.play(&[[2, 3]]);
        assert!(r.out.success);
        assert!((r.out.rewards[1] - (1.0 - 0.01)).abs() < 1e-12);
        let e = r.env.step(&[ActionData::discrete(4); 2], &mut r.obs, &mut r.out);
        assert!(e.is_err());

        // failure: the follower walks onto A
        r.reset(&mut rng);
        let g = r.env.private_goal(0).unwrap();
        let wrong_for_follower = if g == 0 { 3 } else { 2 };
        r.play(&[[4, wrong_for_follower]]);
        if g == 1 {
            assert!(r.out.terminated[0] && !r.out.success);
        }

        // truncation at max_steps
        let maze = r.env.maze().clone();
        let mut r = Run::new(LeadFollowMaze::new(maze, MazeRules { max_steps: 3, ..Default::default() }));
        r.reset(&mut rng);
        r.play(&[[4, 4], [4, 4]]);
        assert!(!r.done());
        r.play(&[[4, 4]]);
        assert!(r.out.truncated && !r.out.terminated[0]);
    }

    #[test]
    fn bad_action_names_the_agent() {
        let mut r = Run::new(tiny());
        r.reset(&mut env_rng(0));
        let e = r.env.step(&[ActionData::discrete(0), ActionData::discrete(9)], &mut r.obs, &mut r.out).unwrap_err();
        assert!(e.to_string().contains("agent 1 (follower)"), "{e}");
    }

    #[test]
    fn goals_are_uniform() {
        let mut r = Run::new(LeadFollowMaze::new(Maze::default_maze(), MazeRules::default()));
        let mut rng = env_rng(9);
        let mut counts = [0; 4];
        for _ in 0..4000 {
            r.reset(&mut rng);
            counts[r.env.private_goal(0).unwrap()] += 1;
        }
        assert!(counts.iter().all(|&c| (900..1100).contains(&c)), "{counts:?}");
    }
}
