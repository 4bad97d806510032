//! What every process may know about a domain: its agents, goals and spaces (declared, not
//! inferred, as in PettingZoo), and the goal-directed model that the `action-inference`
//! estimator uses. The `Environment` trait itself lives in `maal-env-server`.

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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentSpec {
    /// `leader`, `follower`, `follower<k>`: used in file columns and messages.
    pub name: String,
    pub role: Role,
}

/// The action space of every agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ActionSpace {
    Discrete { n: usize },
    Continuous { dim: usize, low: f32, high: f32 },
}

/// The declared shape of a domain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    pub agents: Vec<AgentSpec>,
    /// Display names of the goals (the maze's exit letters).
    pub goal_names: Vec<String>,
    pub action_space: ActionSpace,
    /// Number of discrete positions (`Observation::cells` values are below it); 0 if none.
    pub n_cells: usize,
    /// Length of `Observation::features`; 0 if none.
    pub n_features: usize,
    pub max_steps: u32,
}

impl EnvSpec {
    pub fn n_agents(&self) -> usize {
        self.agents.len()
    }

    pub fn n_goals(&self) -> usize {
        self.goal_names.len()
    }

    pub fn n_actions(&self) -> usize {
        match self.action_space {
            ActionSpace::Discrete { n } => n,
            ActionSpace::Continuous { .. } => 0,
        }
    }

    /// Agents that carry a private goal (whose legibility is measured).
    pub fn has_private_goal(&self, agent: usize) -> bool {
        self.agents[agent].role == Role::Leader
    }

    pub fn agent_names(&self) -> Vec<String> {
        self.agents.iter().map(|a| a.name.clone()).collect()
    }
}

/// A goal-directed model of how an agent at a discrete position moves: `values[a]` is the value
/// of action `a` from `cell` toward `goal` (for the maze: minus the remaining distance). The
/// `action-inference` estimator turns it into a Boltzmann policy.
pub trait GoalModel {
    fn goal_action_values(&self, cell: u32, goal: usize, values: &mut [f64]);
}
