//! `maal train --count-states`: how often each visited tabular state repeats (issue 10's
//! question about the follower's table: joint cells x prediction, which the recogniser keeps
//! changing). Every training step's state of every tabular agent is counted over the whole
//! run, and the counts are summarised into `state_visits.json` in the run directory. Counting
//! changes no episode (it only reads the agents after each exchange).

use std::collections::HashMap;
use std::path::Path;

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

use maal_agents::maal::Agent;
use maal_env_server::session::{run_session, AgentLink, LinkError, RunSummary, SessionOptions};
use maal_shared::config::TrainConfig;
use maal_shared::rundir::{atomic_write, RunDir};
use maal_shared::wire::{ActionData, Observation, StepReport};

use crate::runner::InProcessLink;

/// Tenths of the run, for the share of first visits over time.
const PARTS: usize = 10;

/// The summary of one agent's counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentVisits {
    pub agent: String,
    /// Steps counted: one per action taken in a training episode.
    pub visits: u64,
    pub distinct_states: usize,
    pub mean_visits_per_state: f64,
    pub median_visits_per_state: u32,
    /// Distinct states by visit count: 1, 2-9, 10-99, 100-999, 1000 and more.
    pub states_by_visits: [usize; 5],
    /// Share of all visits that went to states visited fewer than 10 times in the whole run.
    pub share_of_visits_to_states_under_10: f64,
    /// Per tenth of the run: the share of its visits that were a state's first visit.
    pub first_visit_share_by_tenth: Vec<f64>,
}

/// `state_visits.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateVisits {
    pub episodes: u64,
    pub agents: Vec<AgentVisits>,
}

impl StateVisits {
    /// One line per agent for the terminal.
    pub fn to_text(&self) -> String {
        self.agents
            .iter()
            .map(|a| {
                format!(
                    "{}: {} distinct states in {} steps, {:.1} visits per state (median {}); {:.1}% of visits to states seen < 10 times\n",
                    a.agent,
                    a.distinct_states,
                    a.visits,
                    a.mean_visits_per_state,
                    a.median_visits_per_state,
                    100.0 * a.share_of_visits_to_states_under_10
                )
            })
            .collect()
    }
}

/// The in-process link, counting every agent's tabular state after each exchange.
struct CountingLink<A: Agent> {
    inner: InProcessLink<A>,
    episodes: u64,
    counts: Vec<HashMap<usize, u32>>,
    /// Per agent and tenth: (visits, first visits).
    parts: Vec<[(u64, u64); PARTS]>,
}

impl<A: Agent> AgentLink for CountingLink<A> {
    fn exchange(
        &mut self,
        obs: &[Observation],
        actions: &mut [ActionData],
        reports: &mut [StepReport],
    ) -> Result<(), LinkError> {
        self.inner.exchange(obs, actions, reports)?;
        // the state each agent acted from (none at the episode's end, none in evaluation)
        if obs[0].done() || obs[0].is_eval() {
            return Ok(());
        }
        let part = ((obs[0].header.episode * PARTS as u64) / self.episodes.max(1)).min(PARTS as u64 - 1) as usize;
        for (i, a) in self.inner.agents.iter().enumerate() {
            if let Some(s) = a.tabular_state() {
                let c = self.counts[i].entry(s).or_insert(0);
                self.parts[i][part].0 += 1;
                self.parts[i][part].1 += (*c == 0) as u64;
                *c += 1;
            }
        }
        Ok(())
    }

    fn checkpoint(&mut self, dir: &RunDir, episodes: u64) -> Result<(), LinkError> {
        self.inner.checkpoint(dir, episodes)
    }

    fn learner_note(&self) -> Option<String> {
        self.inner.learner_note()
    }

    fn beliefs_trusted(&self) -> bool {
        self.inner.beliefs_trusted()
    }
}

fn summarise(name: String, counts: &HashMap<usize, u32>, parts: &[(u64, u64); PARTS]) -> AgentVisits {
    let mut v: Vec<u32> = counts.values().copied().collect();
    v.sort_unstable();
    let visits: u64 = v.iter().map(|&c| c as u64).sum();
    let mut by = [0usize; 5];
    for &c in &v {
        by[match c {
            1 => 0,
            2..=9 => 1,
            10..=99 => 2,
            100..=999 => 3,
            _ => 4,
        }] += 1;
    }
    let rare: u64 = v.iter().filter(|&&c| c < 10).map(|&c| c as u64).sum();
    AgentVisits {
        agent: name,
        visits,
        distinct_states: v.len(),
        mean_visits_per_state: if v.is_empty() { 0.0 } else { visits as f64 / v.len() as f64 },
        median_visits_per_state: v.get(v.len() / 2).copied().unwrap_or(0),
        states_by_visits: by,
        share_of_visits_to_states_under_10: if visits == 0 { 0.0 } else { rare as f64 / visits as f64 },
        first_visit_share_by_tenth: parts
            .iter()
            .map(|&(n, f)| if n == 0 { 0.0 } else { f as f64 / n as f64 })
            .collect(),
    }
}

/// Train `config` in this process as `maal train` does, counting the tabular states; writes
/// `state_visits.json` beside `metrics.csv`. A fresh run only: counts do not survive a resume.
pub fn train_counting_states(
    config: &TrainConfig,
    out: &Path,
    opts: &SessionOptions,
) -> Result<(RunSummary, StateVisits)> {
    config.validate()?;
    if opts.resume {
        bail!("--count-states counts a whole run: it does not combine with --resume");
    }
    if !config.algorithm.is_tabular() {
        bail!(
            "--count-states counts tabular states: {} has none (use a tabular method on the maze)",
            config.method_name()
        );
    }
    let mut env = maal_env_server::domains::build(config)?;
    let spec = env.spec().clone();
    let dir = RunDir::create(out)?;
    let agents = (0..spec.n_agents())
        .map(|i| maal_agents::runtime::build(i, &spec, config, None))
        .collect::<Result<Vec<_>, _>>()?;
    let n = agents.len();
    let mut link = CountingLink {
        inner: InProcessLink { agents },
        episodes: config.episodes,
        counts: vec![HashMap::new(); n],
        parts: vec![[(0, 0); PARTS]; n],
    };
    let summary = run_session(config, env.as_mut(), &mut link, &dir, opts)?;
    let names = spec.agent_names();
    let visits = StateVisits {
        episodes: config.episodes,
        agents: (0..n).map(|i| summarise(names[i].clone(), &link.counts[i], &link.parts[i])).collect(),
    };
    let json = serde_json::to_vec_pretty(&visits).expect("the counts serialise");
    atomic_write(&dir.root.join("state_visits.json"), &json)?;
    Ok((summary, visits))
}
