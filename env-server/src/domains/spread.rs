//! PettingZoo's `simple_spread_v3` as an [`Environment`] (the scenario of
//! [`super::particle::spread`], checked against PettingZoo traces by `maal particle replay`):
//! `env.agents` agents cover as many landmarks; reward of agent `i` `0.5 * global + 0.5 *
//! local_i`, or the original MPE's shared reward with `env.spread_reward = "mpe-shared"` (the
//! EPyMARL benchmark's task); truncation at `env.max_steps` (25, `max_cycles`); discrete (5 moves) or
//! continuous (`env.continuous`) actions as MPE's. It has no private goals: nothing to
//! recognise and nothing to make legible, so it runs the MARL baselines only, as the field's
//! standard small cooperative check. Success is not defined by PettingZoo; it is never set.
//! State: every agent's position and velocity, then every landmark's position.

use maal_shared::config::{EnvConfig, SpreadReward, TimeLimit};
use maal_shared::particle::{self as mpe, continuous_control, discrete_control};
use maal_shared::seeding::Rng;
use maal_shared::spec::{AgentSpec, EnvSpec, Role, Space};
use maal_shared::wire::{ActionData, MAX_AGENTS};

use super::particle::distance;
use super::particle::spread::SimpleSpread;
use crate::env::{EnvError, Environment, Goals, Observations, Outcome};

pub fn spread_spec(config: &EnvConfig) -> EnvSpec {
    let n = config.agents;
    let action = if config.continuous {
        Space::Box { low: 0.0, high: 1.0, shape: mpe::CONTINUOUS_DIM }
    } else {
        Space::Discrete { n: mpe::N_DISCRETE }
    };
    let obs = 4 + 2 * n + 4 * (n - 1);
    EnvSpec {
        domain: "simple-spread".into(),
        agents: (0..n)
            .map(|i| AgentSpec {
                name: EnvConfig::agent_name(i),
                role: Role::Follower,
                observation: Space::Box { low: f32::NEG_INFINITY, high: f32::INFINITY, shape: obs },
                action: action.clone(),
            })
            .collect(),
        goal_names: Vec::new(),
        recognition: Vec::new(),
        observes: (0..n).map(|i| (0..n).filter(|&j| j != i).collect()).collect(),
        n_cells: 0,
        goal_values: None,
        max_steps: config.max_steps(),
    }
}

pub struct SpreadEnv {
    config: EnvConfig,
    spec: EnvSpec,
    pub scenario: SimpleSpread,
    t: u32,
    done: bool,
}

impl SpreadEnv {
    pub fn new(config: &EnvConfig) -> Self {
        let mut rng = maal_shared::seeding::env_rng(0);
        SpreadEnv {
            config: config.clone(),
            spec: spread_spec(config),
            scenario: SimpleSpread::random(config.agents, &mut rng).integrated(config.integration),
            t: 0,
            done: true,
        }
    }

    /// Start an episode with the agents at `agents` and the landmarks at `landmarks`, at rest,
    /// instead of drawing them (so a PettingZoo trace can be stepped from its own start).
    /// `Err` names what is wrong: a count other than the run's agents, or a position that is
    /// not finite.
    pub fn reset_at(
        &mut self,
        agents: &[[f64; 2]],
        landmarks: &[[f64; 2]],
        obs: &mut Observations,
    ) -> Result<(), String> {
        let n = self.config.agents;
        if agents.len() != n || landmarks.len() != n {
            return Err(format!(
                "simple-spread with {n} agents starts from {n} agent and {n} landmark positions, got {} and {}",
                agents.len(),
                landmarks.len()
            ));
        }
        if let Some(p) = agents.iter().chain(landmarks).find(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(format!("positions must be finite, got {p:?}"));
        }
        self.scenario = SimpleSpread::at(agents, landmarks).integrated(self.config.integration);
        self.t = 0;
        self.done = false;
        self.write_obs(obs);
        Ok(())
    }

    fn write_obs(&self, obs: &mut Observations) {
        let len = self.scenario.obs_len();
        for i in 0..self.config.agents {
            self.scenario.observation(i, &mut obs.agent_mut(i)[..len]);
        }
    }
}

impl Goals for SpreadEnv {}

impl Environment for SpreadEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut Rng, obs: &mut Observations) {
        // agents first, then landmarks, uniform in [-1, 1]^2 (`reset_world`)
        self.scenario = SimpleSpread::random(self.config.agents, rng).integrated(self.config.integration);
        self.t = 0;
        self.done = false;
        self.write_obs(obs);
    }

    fn step(&mut self, actions: &[ActionData], obs: &mut Observations, out: &mut Outcome) -> Result<(), EnvError> {
        if self.done {
            return Err(EnvError::EpisodeOver);
        }
        let n = self.config.agents;
        let mut controls = [[0.0; 2]; MAX_AGENTS];
        for (i, a) in actions.iter().enumerate().take(n) {
            let bad = || EnvError::BadAction {
                agent: i,
                name: self.spec.agents[i].name.clone(),
                action: *a,
                space: self.spec.agents[i].action.describe(),
            };
            controls[i] = if self.config.continuous {
                let v = &a.continuous[..(a.dim as usize).min(a.continuous.len())];
                if a.dim as usize != mpe::CONTINUOUS_DIM || !v.iter().all(|x| (0.0..=1.0).contains(x)) {
                    return Err(bad());
                }
                continuous_control(v)
            } else {
                match a.discrete_index() {
                    Some(k) if a.dim == 0 => discrete_control(k).ok_or_else(bad)?,
                    _ => return Err(bad()),
                }
            };
        }
        self.scenario.world.step(&controls[..n]);
        self.t += 1;
        *out = Outcome::default();
        match self.config.spread_reward {
            SpreadReward::Pettingzoo => self.scenario.rewards(&mut out.rewards[..n]),
            SpreadReward::MpeShared => out.rewards[..n].fill(self.scenario.mpe_shared_reward()),
            SpreadReward::OwnLandmark => {
                let (a, l) = (self.scenario.world.agents(), self.scenario.world.landmarks());
                for (i, r) in out.rewards[..n].iter_mut().enumerate() {
                    *r = -distance(a[i].pos, l[i].pos);
                }
            }
        }
        let out_of_time = self.t >= self.config.max_steps();
        match self.config.time_limit {
            TimeLimit::Truncation => out.truncated = out_of_time,
            TimeLimit::Termination => out.terminated[..n].fill(out_of_time),
        }
        self.done = out.done(n);
        self.write_obs(obs);
        Ok(())
    }

    fn state(&self, out: &mut Vec<f32>) {
        out.clear();
        for b in self.scenario.world.agents() {
            out.extend([b.pos[0], b.pos[1], b.vel[0], b.vel[1]].map(|v| v as f32));
        }
        for b in self.scenario.world.landmarks() {
            out.extend([b.pos[0] as f32, b.pos[1] as f32]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maal_shared::config::{EnvKind, Integration, TimeLimit};
    use maal_shared::seeding::env_rng;

    #[test]
    fn an_episode_is_truncated_at_max_steps_with_the_scenarios_rewards() {
        let config = EnvConfig { kind: EnvKind::SimpleSpread, agents: 2, ..Default::default() };
        let mut env = SpreadEnv::new(&config);
        let mut obs = Observations::for_spec(env.spec());
        let mut out = Outcome::default();
        env.reset(&mut env_rng(3), &mut obs);
        assert_eq!(env.spec().max_obs_dim(), 4 + 4 + 4);
        let mut state = Vec::new();
        env.state(&mut state);
        assert_eq!(state.len(), 2 * 4 + 2 * 2);
        for t in 1..=25 {
            env.step(&[ActionData::discrete(2), ActionData::discrete(0)], &mut obs, &mut out).unwrap();
            let mut want = [0.0; 2];
            env.scenario.rewards(&mut want);
            assert_eq!(&out.rewards[..2], &want);
            assert_eq!(out.truncated, t == 25);
            assert!(!out.success);
        }
        assert!(env.step(&[ActionData::discrete(0); 2], &mut obs, &mut out).is_err());
    }

    #[test]
    fn the_mpe_shared_reward_gives_every_agent_the_teams_sum() {
        let config = EnvConfig {
            kind: EnvKind::SimpleSpread,
            agents: 3,
            spread_reward: SpreadReward::MpeShared,
            ..Default::default()
        };
        let mut env = SpreadEnv::new(&config);
        let mut obs = Observations::for_spec(env.spec());
        let mut out = Outcome::default();
        // agents 0 and 1 start touching: every step counts each agent's own contact too
        env.reset_at(&[[0.0, 0.0], [0.1, 0.0], [0.9, 0.9]], &[[0.0, 0.5], [1.0, 0.0], [1.0, 1.0]], &mut obs).unwrap();
        env.step(&[ActionData::discrete(0); 3], &mut obs, &mut out).unwrap();
        let want = env.scenario.mpe_shared_reward();
        let g = env.scenario.global_reward();
        let a = env.scenario.world.agents();
        let pairs = [(0, 1), (0, 2), (1, 2)]
            .iter()
            .filter(|&&(i, j)| distance(a[i].pos, a[j].pos) < a[i].size + a[j].size)
            .count();
        assert_eq!(pairs, 1, "agents 0 and 1 still touch after one step");
        assert!((want - (3.0 * g - 3.0 - 2.0 * pairs as f64)).abs() < 1e-12, "{want} with global {g}");
        assert_eq!(&out.rewards[..3], &[want; 3]);
        // own-landmark: each agent its own distance to its own landmark
        env.config.spread_reward = SpreadReward::OwnLandmark;
        env.step(&[ActionData::discrete(0); 3], &mut obs, &mut out).unwrap();
        let (a, l) = (env.scenario.world.agents(), env.scenario.world.landmarks());
        for i in 0..3 {
            assert_eq!(out.rewards[i], -distance(a[i].pos, l[i].pos));
        }
        assert!(out.rewards[0] != out.rewards[2]);
    }

    /// `env.time_limit = "termination"`: the 25th step terminates every agent instead of
    /// truncating the episode, and nothing before it does.
    #[test]
    fn the_time_limit_can_terminate() {
        let config = EnvConfig {
            kind: EnvKind::SimpleSpread,
            agents: 2,
            time_limit: TimeLimit::Termination,
            ..Default::default()
        };
        let mut env = SpreadEnv::new(&config);
        let mut obs = Observations::for_spec(env.spec());
        let mut out = Outcome::default();
        env.reset(&mut env_rng(3), &mut obs);
        for t in 1..=25 {
            env.step(&[ActionData::discrete(1), ActionData::discrete(0)], &mut obs, &mut out).unwrap();
            assert!(!out.truncated);
            assert_eq!(&out.terminated[..2], &[t == 25; 2], "step {t}");
            assert_eq!(out.done(2), t == 25);
        }
        assert!(env.step(&[ActionData::discrete(0); 2], &mut obs, &mut out).is_err());
    }

    /// `env.integration = "mpe"`: the first push moves the agent in its own step (PettingZoo's
    /// order moves it one step later), in a fresh episode and in one started from given places.
    #[test]
    fn the_original_mpe_order_moves_an_agent_at_once() {
        for integration in [Integration::Pettingzoo, Integration::Mpe] {
            let config = EnvConfig { kind: EnvKind::SimpleSpread, agents: 2, integration, ..Default::default() };
            let mut env = SpreadEnv::new(&config);
            let mut obs = Observations::for_spec(env.spec());
            let mut out = Outcome::default();
            for from_given in [false, true] {
                if from_given {
                    env.reset_at(&[[0.0, 0.0], [0.9, 0.9]], &[[0.5, 0.0], [-0.5, 0.0]], &mut obs).unwrap();
                } else {
                    env.reset(&mut env_rng(1), &mut obs);
                }
                let x0 = env.scenario.world.agents()[0].pos[0];
                env.step(&[ActionData::discrete(2), ActionData::discrete(0)], &mut obs, &mut out).unwrap();
                let moved = env.scenario.world.agents()[0].pos[0] - x0;
                let want = if integration == Integration::Mpe { 0.05 } else { 0.0 };
                assert!((moved - want).abs() < 1e-12, "{integration:?}: moved {moved}");
            }
        }
    }
}
