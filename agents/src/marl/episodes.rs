//! What every centralized trainer shares: the [`Featurizer`] (raw wire values to network
//! inputs), the [`Collector`] that turns the lockstep's joint observations into [`Episode`]s,
//! and the [`EpisodeBuffer`] they are sampled from (PyMARL's `EpisodeBatch` buffer, whole
//! episodes in a ring).
//!
//! Episodes keep the raw values (a maze observation is the agents' cells, two numbers, not
//! their one-hot codes), so a buffer of 5000 episodes and its checkpoint stay small; a batch
//! is featurized when it is drawn.

use std::sync::Arc;

use ndarray::Array2;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

use maal_shared::seeding::Rng;
use maal_shared::spec::{EnvSpec, Space};
use maal_shared::wire::{ActionData, Observation, NO_GOAL};

use crate::nn::F;

/// Network inputs from raw values. The maze's cells become one-hot codes (a cell index is not
/// a quantity); Simple Navigation's values are used as they are. Every agent input ends with
/// the agent's private goal one-hot (zeros for an agent without one: only the leader knows
/// it) and, for parameter-shared networks, the agent id one-hot (PyMARL `obs_agent_id`). The
/// state's trailing goal index becomes a one-hot code too.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Featurizer {
    pub n_agents: usize,
    /// Raw observation values per agent (the longest of the spec).
    pub raw_obs: usize,
    /// The maze's cell count: observations and state are cell indices (0: raw values).
    pub n_cells: usize,
    pub n_goals: usize,
    /// Raw state values (`Environment::state`).
    pub raw_state: usize,
    /// Append the agent id one-hot to agent inputs.
    pub with_id: bool,
}

impl Featurizer {
    pub fn new(spec: &EnvSpec, raw_state: usize, with_id: bool) -> Self {
        let n_cells = if spec.domain == "maze" { spec.n_cells } else { 0 };
        Featurizer {
            n_agents: spec.n_agents(),
            raw_obs: spec.max_obs_dim(),
            n_cells,
            n_goals: spec.goal_names.len(),
            raw_state,
            with_id,
        }
    }

    fn obs_features(&self) -> usize {
        if self.n_cells > 0 {
            self.raw_obs * self.n_cells
        } else {
            self.raw_obs
        }
    }

    /// Length of one agent's input.
    pub fn agent_dim(&self) -> usize {
        self.obs_features() + self.n_goals + if self.with_id { self.n_agents } else { 0 }
    }

    /// Agent `agent`'s input from its raw observation and private goal (`NO_GOAL` if none).
    pub fn agent_input(&self, raw: &[F], goal: u32, agent: usize, out: &mut [F]) {
        out.fill(0.0);
        let f = self.obs_features();
        if self.n_cells > 0 {
            for (k, &c) in raw.iter().enumerate().take(self.raw_obs) {
                out[k * self.n_cells + (c as usize).min(self.n_cells - 1)] = 1.0;
            }
        } else {
            out[..raw.len().min(f)].copy_from_slice(&raw[..raw.len().min(f)]);
        }
        if goal != NO_GOAL && (goal as usize) < self.n_goals {
            out[f + goal as usize] = 1.0;
        }
        if self.with_id {
            out[f + self.n_goals + agent] = 1.0;
        }
    }

    /// Raw state values before the trailing goal index (a domain without goals has none).
    fn state_body(&self) -> usize {
        if self.n_goals > 0 {
            self.raw_state - 1
        } else {
            self.raw_state
        }
    }

    /// Length of the featurized state.
    pub fn state_dim(&self) -> usize {
        if self.raw_state == 0 {
            return 0;
        }
        let body = self.state_body();
        if self.n_cells > 0 {
            body * self.n_cells + self.n_goals
        } else {
            body + self.n_goals
        }
    }

    /// The featurized state: the raw values (the maze's cells one-hot), then the goal one-hot
    /// from the last raw value.
    pub fn state(&self, raw: &[F], out: &mut [F]) {
        out.fill(0.0);
        if self.raw_state == 0 {
            return;
        }
        let body = self.state_body();
        let f = if self.n_cells > 0 {
            for (k, &c) in raw[..body].iter().enumerate() {
                out[k * self.n_cells + (c as usize).min(self.n_cells - 1)] = 1.0;
            }
            body * self.n_cells
        } else {
            out[..body].copy_from_slice(&raw[..body]);
            body
        };
        if self.n_goals > 0 {
            let g = raw[body];
            if g >= 0.0 && (g as usize) < self.n_goals {
                out[f + g as usize] = 1.0;
            }
        }
    }
}

/// One episode in raw values: `len` transitions, `len + 1` observations.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Episode {
    pub len: usize,
    /// `(len + 1) x n_agents x raw_obs`.
    pub obs: Vec<F>,
    /// Every agent's private goal (`NO_GOAL` when it has none).
    pub goals: Vec<u32>,
    /// `(len + 1) x raw_state` (empty when the trainer keeps no state).
    pub state: Vec<F>,
    /// `len x n_agents x action_dim`: one-hot codes of discrete actions, or the continuous
    /// vectors as executed.
    pub actions: Vec<F>,
    /// `len x n_agents`: discrete action indices (0 for continuous actions).
    pub action_index: Vec<u32>,
    /// `len x n_agents`: each agent's reward.
    pub rewards: Vec<F>,
    /// The last transition ended the task (no bootstrap); a truncated episode bootstraps.
    pub terminated: bool,
    /// MAVEN's latent for the episode (0 otherwise).
    pub z: usize,
}

impl Episode {
    /// Transition `t`'s team reward: the mean of the agents' rewards (the paper's score is
    /// the mean per-agent return; PyMARL environments give one team reward).
    pub fn team_reward(&self, t: usize, n: usize) -> F {
        self.rewards[t * n..(t + 1) * n].iter().sum::<F>() / n as F
    }
}

/// The action layout of a domain's agents.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Actions {
    /// Discrete actions (or the continuous vector's length).
    pub n: usize,
    pub continuous: bool,
}

impl Actions {
    pub fn of(spec: &EnvSpec) -> Result<Self, String> {
        let first = &spec.agents[0].action;
        if spec.agents.iter().any(|a| &a.action != first) {
            return Err("the baselines need every agent to have the same action space".into());
        }
        Ok(match *first {
            Space::Discrete { n } => Actions { n, continuous: false },
            Space::Box { shape, .. } => Actions { n: shape, continuous: true },
        })
    }
}

/// Builds the current episode from the lockstep's joint observations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Collector {
    pub n_agents: usize,
    pub raw_obs: usize,
    pub keep_state: bool,
    pub actions: Actions,
    pub current: Episode,
    /// Environment steps taken so far (PyMARL's `t_env`).
    pub env_steps: u64,
    pub episodes: u64,
}

impl Collector {
    pub fn new(f: &Featurizer, actions: Actions, keep_state: bool) -> Self {
        Collector {
            n_agents: f.n_agents,
            raw_obs: f.raw_obs,
            keep_state,
            actions,
            current: Episode::default(),
            env_steps: 0,
            episodes: 0,
        }
    }

    /// Take observation `t` of every agent and the state. Returns the finished episode when
    /// this observation ends it (then no action is wanted).
    pub fn observe(&mut self, obs: &[Observation], state: &[f32]) -> Option<Episode> {
        let n = self.n_agents;
        let t = obs[0].header.step;
        if t == 0 {
            self.current = Episode { goals: obs.iter().map(|o| o.goal).collect(), ..Default::default() };
        } else {
            self.current.rewards.extend(obs.iter().map(|o| o.reward as F));
            self.current.len += 1;
            self.env_steps += 1;
        }
        for o in &obs[..n] {
            let v = o.values();
            let at = self.current.obs.len();
            self.current.obs.resize(at + self.raw_obs, 0.0);
            self.current.obs[at..at + v.len()].copy_from_slice(v);
        }
        if self.keep_state {
            self.current.state.extend_from_slice(state);
        }
        if obs[0].done() {
            self.current.terminated = obs[..n].iter().all(|o| o.terminated());
            self.episodes += 1;
            let mut e = std::mem::take(&mut self.current);
            // a buffer holds thousands of these: no growth slack (it doubled the memory)
            for v in [&mut e.obs, &mut e.state, &mut e.actions, &mut e.rewards] {
                v.shrink_to_fit();
            }
            e.action_index.shrink_to_fit();
            return Some(e);
        }
        None
    }

    /// Record the joint action chosen for the current step.
    pub fn record(&mut self, actions: &[ActionData]) {
        let d = self.actions.n;
        for a in &actions[..self.n_agents] {
            let at = self.current.actions.len();
            self.current.actions.resize(at + d, 0.0);
            if self.actions.continuous {
                self.current.actions[at..at + d].copy_from_slice(&a.continuous[..d]);
                self.current.action_index.push(0);
            } else {
                let k = a.discrete as usize;
                self.current.actions[at + k] = 1.0;
                self.current.action_index.push(k as u32);
            }
        }
    }

    /// The current (last observed) step's raw observation of agent `i`.
    pub fn last_obs(&self, i: usize) -> &[F] {
        let row = (self.current.len * self.n_agents + i) * self.raw_obs;
        &self.current.obs[row..row + self.raw_obs]
    }
}

/// A ring of whole episodes (PyMARL's `ReplayBuffer` of `buffer_size` episodes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeBuffer {
    pub capacity: usize,
    episodes: Vec<Episode>,
    next: usize,
    /// Transitions stored (kept as episodes come and go).
    n_transitions: usize,
}

impl EpisodeBuffer {
    pub fn new(capacity: usize) -> Self {
        EpisodeBuffer { capacity: capacity.max(1), episodes: Vec::new(), next: 0, n_transitions: 0 }
    }

    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    pub fn push(&mut self, e: Episode) {
        self.n_transitions += e.len;
        if self.episodes.len() < self.capacity {
            self.episodes.push(e);
        } else {
            self.n_transitions -= self.episodes[self.next].len;
            self.episodes[self.next] = e;
        }
        self.next = (self.next + 1) % self.capacity;
    }

    pub fn get(&self, k: usize) -> &Episode {
        &self.episodes[k]
    }

    /// The slot (for [`EpisodeBuffer::get`] and [`Steps::gather`]) of the `j`-th newest stored
    /// episode (0: the last one stored; `j < len()`), whatever the ring's order.
    pub fn newest_slot(&self, j: usize) -> usize {
        let n = self.episodes.len();
        assert!(j < n, "episode {j} back of {n} stored");
        if n < self.capacity {
            n - 1 - j
        } else {
            (self.next + self.capacity - 1 - j) % self.capacity
        }
    }

    /// `n` distinct episodes drawn uniformly (PyMARL's `sample`: `np.random.choice(...,
    /// replace=False)`).
    pub fn sample(&self, n: usize, rng: &mut Rng) -> Vec<usize> {
        rand::seq::index::sample(rng, self.episodes.len(), n.min(self.episodes.len())).into_vec()
    }

    /// `n` transitions `(episode, t)` drawn uniformly with replacement over all transitions
    /// (openai/maddpg's `make_index`): an episode, then a step below `max_len`, again until the
    /// step exists (rejection keeps it uniform when lengths differ).
    pub fn sample_transitions(&self, n: usize, max_len: usize, rng: &mut Rng) -> Vec<(usize, usize)> {
        let mut out = Vec::with_capacity(n);
        while out.len() < n {
            let e = rng.random_range(0..self.episodes.len());
            let t = rng.random_range(0..max_len.max(1));
            if t < self.episodes[e].len {
                out.push((e, t));
            }
        }
        out
    }

    /// Transitions stored.
    pub fn transitions(&self) -> usize {
        self.n_transitions
    }
}

/// EPyMARL's `RunningMeanStd` (`utils/running_mean_std.py`): the mean and population variance
/// of every value seen, merged batch by batch (Chan et al.'s parallel update), starting from
/// mean 0, variance 1 and a count of 1e-4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    pub mean: f64,
    pub var: f64,
    pub count: f64,
}

impl Default for RunningMeanStd {
    fn default() -> Self {
        RunningMeanStd { mean: 0.0, var: 1.0, count: 1e-4 }
    }
}

impl RunningMeanStd {
    pub fn update(&mut self, values: &[F]) {
        if values.is_empty() {
            return;
        }
        let n = values.len() as f64;
        let mean = values.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var = values.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n;
        let delta = mean - self.mean;
        let total = self.count + n;
        let m2 = self.var * self.count + var * n + delta * delta * self.count * n / total;
        self.mean += delta * n / total;
        self.var = m2 / total;
        self.count = total;
    }

    /// `(v - mean) / sqrt(var)` in place.
    pub fn standardise(&self, values: &mut [F]) {
        let (m, sd) = (self.mean as F, (self.var.sqrt()) as F);
        for v in values {
            *v = (*v - m) / sd;
        }
    }
}

/// Every step of some episodes, featurized for the value-decomposition learners: agent inputs
/// for all `len + 1` steps (rows `step * n + agent`), states, and the transitions between them.
pub struct Steps {
    pub n: usize,
    /// Step rows in all.
    pub m: usize,
    /// `(m * n, agent_dim + latent)` ([`Steps::gather_with_latent`]; `latent` is 0 but for
    /// MAVEN), shared with the agent network's cache rather than copied into it.
    pub x: Arc<Array2<F>>,
    /// `(m, state_dim)`.
    pub s: Array2<F>,
    /// Per transition: its step row (the next step is the row after).
    pub row: Vec<usize>,
    /// Per transition and agent: the action taken (index), `k * n + i`.
    pub u: Vec<usize>,
    /// Per transition: the team reward.
    pub r: Vec<F>,
    /// Per transition: 1 when it ended the task (no bootstrap).
    pub terminal: Vec<F>,
    /// Per transition and agent: the agent's own reward, `k * n + i` (`common_reward = false`).
    pub own: Vec<F>,
    /// Per step row: the episode's latent (MAVEN).
    pub z: Vec<usize>,
    /// Per episode: its first step row and its length (a recurrent agent unrolls them).
    pub episodes: Vec<(usize, usize)>,
}

impl Steps {
    pub fn gather(f: &Featurizer, buffer: &EpisodeBuffer, which: &[usize]) -> Steps {
        Self::gather_with_latent(f, buffer, which, 0)
    }

    /// [`Steps::gather`] with `latent` more columns in `x`, the episode's latent one-hot
    /// (`x[row, agent_dim + z] = 1`): MAVEN's agent input `[x_i, onehot z]`, built in place
    /// rather than concatenated after.
    pub fn gather_with_latent(f: &Featurizer, buffer: &EpisodeBuffer, which: &[usize], latent: usize) -> Steps {
        let n = f.n_agents;
        let (ad, sd) = (f.agent_dim(), f.state_dim());
        let m: usize = which.iter().map(|&k| buffer.get(k).len + 1).sum();
        let k_total: usize = which.iter().map(|&k| buffer.get(k).len).sum();
        let mut x = Array2::zeros((m * n, ad + latent));
        let mut s = Array2::zeros((m, sd));
        let mut own = Vec::with_capacity(k_total * n);
        let (mut row, mut u, mut r, mut terminal, mut z) = (
            Vec::with_capacity(k_total),
            Vec::with_capacity(k_total * n),
            Vec::with_capacity(k_total),
            Vec::with_capacity(k_total),
            Vec::with_capacity(m),
        );
        let mut at = 0;
        let mut episodes = Vec::with_capacity(which.len());
        for &k in which {
            let e = buffer.get(k);
            episodes.push((at, e.len));
            for t in 0..=e.len {
                for i in 0..n {
                    let raw = &e.obs[(t * n + i) * f.raw_obs..(t * n + i + 1) * f.raw_obs];
                    let mut out = x.row_mut((at + t) * n + i);
                    let out = out.as_slice_mut().expect("standard layout");
                    f.agent_input(raw, e.goals[i], i, &mut out[..ad]);
                    if latent > 0 {
                        out[ad + e.z] = 1.0;
                    }
                }
                if sd > 0 {
                    let raw = &e.state[t * f.raw_state..(t + 1) * f.raw_state];
                    f.state(raw, s.row_mut(at + t).as_slice_mut().expect("standard layout"));
                }
                z.push(e.z);
                if t < e.len {
                    row.push(at + t);
                    u.extend(e.action_index[t * n..(t + 1) * n].iter().map(|&a| a as usize));
                    r.push(e.team_reward(t, n));
                    own.extend_from_slice(&e.rewards[t * n..(t + 1) * n]);
                    terminal.push((e.terminated && t + 1 == e.len) as u8 as F);
                }
            }
            at += e.len + 1;
        }
        Steps { n, m, x: Arc::new(x), s, row, u, r, terminal, own, z, episodes }
    }

    /// Transitions.
    pub fn k(&self) -> usize {
        self.row.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maal_shared::spec::{AgentSpec, Role};

    /// Batch by batch, the running statistics are those of all the values at once (up to the
    /// prior's count of 1e-4), and standardising leaves mean 0 and variance 1.
    #[test]
    fn running_mean_std_merges_batches() {
        let batches: [&[F]; 3] = [&[-7.0, -9.0, -8.0], &[-2.0], &[-10.0, -4.0, -6.0, -5.0]];
        let mut stats = RunningMeanStd::default();
        batches.iter().for_each(|b| stats.update(b));
        let all: Vec<f64> = batches.iter().flat_map(|b| b.iter().map(|&v| v as f64)).collect();
        let n = all.len() as f64;
        let mean = all.iter().sum::<f64>() / n;
        let var = all.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        assert!((stats.mean - mean).abs() < 1e-3 && (stats.var - var).abs() < 1e-3, "{stats:?} against {mean}, {var}");
        assert!((stats.count - (n + 1e-4)).abs() < 1e-12);
        let mut v: Vec<F> = all.iter().map(|&x| x as F).collect();
        stats.standardise(&mut v);
        let m2 = v.iter().map(|&x| x as f64).sum::<f64>() / n;
        let v2 = v.iter().map(|&x| (x as f64 - m2).powi(2)).sum::<f64>() / n;
        assert!(m2.abs() < 1e-3 && (v2 - 1.0).abs() < 1e-3, "{m2} {v2}");
    }

    pub fn tiny_spec(domain: &str, n_cells: usize) -> EnvSpec {
        let agent = |name: &str, role| AgentSpec {
            name: name.into(),
            role,
            observation: Space::Box { low: 0.0, high: 9.0, shape: 2 },
            action: Space::Discrete { n: 3 },
        };
        EnvSpec {
            domain: domain.into(),
            agents: vec![agent("leader", Role::Leader), agent("follower", Role::Follower)],
            goal_names: vec!["A".into(), "B".into()],
            recognition: vec![(1, 0)],
            observes: vec![vec![1], vec![0]],
            n_cells,
            max_steps: 5,
            goal_values: None,
        }
    }

    #[test]
    fn maze_inputs_are_one_hot_cells_goal_and_id() {
        let f = Featurizer::new(&tiny_spec("maze", 4), 3, true);
        assert_eq!(f.agent_dim(), 2 * 4 + 2 + 2);
        let mut out = vec![9.0; f.agent_dim()];
        f.agent_input(&[3.0, 1.0], 1, 0, &mut out);
        assert_eq!(out, vec![0., 0., 0., 1., 0., 1., 0., 0., 0., 1., 1., 0.]);
        f.agent_input(&[0.0, 2.0], NO_GOAL, 1, &mut out);
        assert_eq!(out, vec![1., 0., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1.]);
        let mut s = vec![9.0; f.state_dim()];
        f.state(&[2.0, 0.0, 1.0], &mut s);
        assert_eq!(s, vec![0., 0., 1., 0., 1., 0., 0., 0., 0., 1.]);
    }

    #[test]
    fn raw_inputs_pass_through() {
        let f = Featurizer::new(&tiny_spec("simple-navigation", 0), 3, false);
        let mut out = vec![0.0; f.agent_dim()];
        f.agent_input(&[0.5, -0.25], 0, 1, &mut out);
        assert_eq!(out, vec![0.5, -0.25, 1.0, 0.0]);
        let mut s = vec![0.0; f.state_dim()];
        f.state(&[0.1, 0.2, 1.0], &mut s);
        assert_eq!(s, vec![0.1, 0.2, 0.0, 1.0]);
    }

    #[test]
    fn transitions_are_drawn_uniformly_over_steps_of_unequal_episodes() {
        let mut b = EpisodeBuffer::new(2);
        b.push(Episode { len: 1, ..Default::default() });
        b.push(Episode { len: 3, ..Default::default() });
        let mut rng = maal_shared::seeding::trainer_rng(1);
        let draws = b.sample_transitions(40_000, 5, &mut rng);
        let first = draws.iter().filter(|(e, _)| *e == 0).count() as f64 / draws.len() as f64;
        assert!((first - 0.25).abs() < 0.01, "episode of 1 of 4 transitions drawn {first}");
        assert!(draws.iter().all(|&(e, t)| t < b.get(e).len));
    }

    #[test]
    fn the_ring_replaces_the_oldest_episode() {
        let mut b = EpisodeBuffer::new(2);
        for len in 1..=3 {
            b.push(Episode { len, ..Default::default() });
        }
        assert_eq!(b.len(), 2);
        assert_eq!(b.transitions(), 3 + 2);
        // newest first, before and after the ring wraps
        let mut b = EpisodeBuffer::new(3);
        for len in 1..=5 {
            b.push(Episode { len, ..Default::default() });
            let newest: Vec<usize> = (0..b.len()).map(|j| b.get(b.newest_slot(j)).len).collect();
            let want: Vec<usize> = (1..=len).rev().take(3).collect();
            assert_eq!(newest, want, "after {len} pushes");
        }
    }
}
