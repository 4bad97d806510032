//! What every process may know about a domain: its agents with their observation and action
//! spaces (declared, not inferred, as in PettingZoo), its goals, and who recognises whom. The
//! `Environment` trait itself lives in `maal-env-server`.

use serde::{Deserialize, Serialize};

/// An agent's part in the domain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Knows a private goal; its legibility is what MAAL rewards.
    Leader,
    /// Shares the leader's goal without being told it.
    Follower,
}

/// A space of observations or actions (PettingZoo's `Discrete` and `Box`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Space {
    /// `0..n`.
    Discrete { n: usize },
    /// `shape` numbers, each in `[low, high]` (infinite bounds allowed).
    Box { low: f32, high: f32, shape: usize },
}

impl Space {
    /// Number of discrete values (0 for a box).
    pub fn n(&self) -> usize {
        match *self {
            Space::Discrete { n } => n,
            Space::Box { .. } => 0,
        }
    }

    /// Number of `f32`s a value of this space takes (1 for a discrete value).
    pub fn dim(&self) -> usize {
        match *self {
            Space::Discrete { .. } => 1,
            Space::Box { shape, .. } => shape,
        }
    }

    pub fn describe(&self) -> String {
        match *self {
            Space::Discrete { n } => format!("discrete 0..{n}"),
            Space::Box { low, high, shape } => format!("box [{low}, {high}]^{shape}"),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentSpec {
    /// `leader`, `follower`, `follower<k>`, `agent1`..: used in file columns and messages.
    pub name: String,
    pub role: Role,
    pub observation: Space,
    pub action: Space,
}

/// The declared shape of a domain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// `maze` or `simple-navigation`.
    pub domain: String,
    pub agents: Vec<AgentSpec>,
    /// Display names of the goals (the maze's exit letters, the landmarks' numbers).
    pub goal_names: Vec<String>,
    /// `(observer, target)`: `observer` runs plan recognition on `target`'s moves. In the maze
    /// every follower recognises the leader; in Simple Navigation agent 2 recognises agent 1
    /// and agent 3 recognises agent 2.
    pub recognition: Vec<(usize, usize)>,
    /// `observes[i]`: the agents whose moves agent `i` sees (their last actions reach it); in the
    /// maze everyone sees everyone.
    pub observes: Vec<Vec<usize>>,
    /// Number of discrete positions (the maze's cells, the observation's first `n_agents`
    /// values); 0 if none.
    pub n_cells: usize,
    pub max_steps: u32,
    /// The domain's goal-directed model of a move (the maze's distances), announced with the
    /// spec so an agent process can run the `action-inference` estimator without knowing the
    /// domain's code; `None` when the domain has none.
    #[serde(default)]
    pub goal_values: Option<GoalTable>,
}

impl EnvSpec {
    pub fn n_agents(&self) -> usize {
        self.agents.len()
    }

    pub fn n_goals(&self) -> usize {
        self.goal_names.len()
    }

    /// Number of discrete actions of agent 0 (0 when its actions are continuous).
    pub fn n_actions(&self) -> usize {
        self.agents.first().map_or(0, |a| a.action.n())
    }

    /// Agents that carry a private goal (whose legibility is measured).
    pub fn has_private_goal(&self, agent: usize) -> bool {
        self.agents[agent].role == Role::Leader
    }

    pub fn agent_names(&self) -> Vec<String> {
        self.agents.iter().map(|a| a.name.clone()).collect()
    }

    /// The agents that recognise `target`, in ascending order.
    pub fn observers_of(&self, target: usize) -> Vec<usize> {
        let mut v: Vec<usize> = self.recognition.iter().filter(|&&(_, t)| t == target).map(|&(o, _)| o).collect();
        v.sort_unstable();
        v
    }

    /// The agents that `observer` recognises, in ascending order.
    pub fn targets_of(&self, observer: usize) -> Vec<usize> {
        let mut v: Vec<usize> = self.recognition.iter().filter(|&&(o, _)| o == observer).map(|&(_, t)| t).collect();
        v.sort_unstable();
        v
    }

    /// Largest observation length over the agents.
    pub fn max_obs_dim(&self) -> usize {
        self.agents.iter().map(|a| a.observation.dim()).max().unwrap_or(0)
    }
}

/// [`GoalModel`] as a table: `values[(cell * n_goals + goal) * n_actions + a]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalTable {
    pub n_cells: usize,
    pub n_goals: usize,
    pub n_actions: usize,
    pub values: Vec<f64>,
}

impl GoalTable {
    /// Tabulate `model` over every cell, goal and action.
    pub fn of(model: &dyn GoalModel, n_cells: usize, n_goals: usize, n_actions: usize) -> Self {
        let mut values = vec![0.0; n_cells * n_goals * n_actions];
        for (k, chunk) in values.chunks_mut(n_actions.max(1)).enumerate() {
            model.goal_action_values((k / n_goals.max(1)) as u32, k % n_goals.max(1), chunk);
        }
        GoalTable { n_cells, n_goals, n_actions, values }
    }

    /// Whether the table has the size its dimensions say (a check on an announced spec).
    pub fn is_consistent(&self) -> bool {
        self.n_cells.checked_mul(self.n_goals).and_then(|x| x.checked_mul(self.n_actions)) == Some(self.values.len())
    }
}

impl GoalModel for GoalTable {
    fn goal_action_values(&self, cell: u32, goal: usize, values: &mut [f64]) {
        let at = (cell as usize * self.n_goals + goal) * self.n_actions;
        values.copy_from_slice(&self.values[at..at + self.n_actions]);
    }
}

/// A goal-directed model of how an agent at a discrete position moves: `values[a]` is the value
/// of action `a` from `cell` toward `goal` (for the maze: minus the remaining distance). The
/// `action-inference` estimator turns it into a Boltzmann policy.
pub trait GoalModel {
    fn goal_action_values(&self, cell: u32, goal: usize, values: &mut [f64]);
}
