//! Simple Navigation, the paper's particle domain, on PettingZoo's MPE physics
//! ([`super::particle`]). The paper gives a caption and a figure; the details are ours and
//! are documented in `docs/simple-navigation.md`.
//!
//! - `agents` agents (3), `landmarks` landmarks (6, radius 0.05, not colliding) and `obstacles`
//!   immovable colliding discs (3, radius 0.2), placed uniformly in `[-arena, arena]^2` each
//!   episode, with rejection so that no landmark or agent starts inside an obstacle: obstacles
//!   first, then landmarks, then agents, then the target, all from the env generator.
//! - agent1 (the leader) is told the target landmark; the others are not.
//! - observation of agent `i` (`f32`): own velocity, own position, every landmark and every
//!   obstacle relative to it, then for every agent it observes (the `[env] observes` graph):
//!   that agent's relative position, velocity and last unit control.
//! - reward, shared: `r_t = -(1/N) sum_i |p_i - p_target|`; no termination; truncation at
//!   `max_steps`. Success (`success`): every agent has touched the target (within
//!   `touch_distance`) by the last step, or with `at-end` touches it at the last step.
//! - with `oracle`, every agent is told the target (the team success is calibrated on).
//! - at the end the target is revealed to everyone as every agent's true goal.

use rand::Rng as _;

use maal_shared::config::{EnvConfig, NavReward, SuccessRule};
use maal_shared::metrics::Arrival;
use maal_shared::particle::{self as mpe, continuous_control, discrete_control};
use maal_shared::seeding::Rng;
use maal_shared::spec::{AgentSpec, EnvSpec, Role, Space};
use maal_shared::wire::{ActionData, MAX_AGENTS};

use super::particle::{distance, Body, Physics, World};
use crate::env::{EnvError, Environment, Goals, Observations, Outcome};

/// Draws before a placement gives up on rejection (the config check keeps obstacles sparse
/// enough that this is never reached in practice).
const MAX_DRAWS: usize = 100_000;

/// The length of agent `i`'s observation.
pub fn obs_dim(config: &EnvConfig, observes: usize) -> usize {
    4 + 2 * (config.landmarks + config.obstacles) + 6 * observes
}

/// The domain's spec (what the agents learn from the env-server).
pub fn navigation_spec(config: &EnvConfig) -> EnvSpec {
    let graph = config.observation_graph().expect("validated config");
    let n = config.agents;
    let action = if config.continuous {
        Space::Box { low: 0.0, high: 1.0, shape: mpe::CONTINUOUS_DIM }
    } else {
        Space::Discrete { n: mpe::N_DISCRETE }
    };
    let agents = (0..n)
        .map(|i| AgentSpec {
            name: EnvConfig::agent_name(i),
            role: if i == 0 { Role::Leader } else { Role::Follower },
            observation: Space::Box {
                low: f32::NEG_INFINITY,
                high: f32::INFINITY,
                shape: obs_dim(config, graph[i].len()),
            },
            action: action.clone(),
        })
        .collect();
    // followers recognise the agents they observe; the leader knows the target
    let recognition = (1..n).flat_map(|o| graph[o].iter().map(move |&t| (o, t))).collect();
    EnvSpec {
        domain: "simple-navigation".into(),
        agents,
        goal_names: (1..=config.landmarks).map(|k| format!("L{k}")).collect(),
        recognition,
        observes: graph,
        n_cells: 0,
        goal_values: None,
        max_steps: config.max_steps(),
    }
}

pub struct SimpleNavigation {
    config: EnvConfig,
    spec: EnvSpec,
    pub world: World,
    target: usize,
    t: u32,
    done: bool,
    controls: [[f64; 2]; MAX_AGENTS],
    /// Which agents have touched the target this episode.
    reached: [bool; MAX_AGENTS],
}

impl SimpleNavigation {
    pub fn new(config: &EnvConfig) -> Self {
        let spec = navigation_spec(config);
        let agents = (0..config.agents).map(|_| Body::agent([0.0; 2], config.agent_radius)).collect();
        let mut landmarks: Vec<Body> =
            (0..config.landmarks).map(|_| Body::landmark([0.0; 2], config.landmark_radius, false)).collect();
        landmarks.extend((0..config.obstacles).map(|_| Body::landmark([0.0; 2], config.obstacle_radius, true)));
        SimpleNavigation {
            config: config.clone(),
            spec,
            world: World::new(Physics { integration: config.integration, ..Physics::default() }, agents, landmarks),
            target: 0,
            t: 0,
            done: true,
            controls: [[0.0; 2]; MAX_AGENTS],
            reached: [false; MAX_AGENTS],
        }
    }

    pub fn target(&self) -> usize {
        self.target
    }

    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    fn n(&self) -> usize {
        self.config.agents
    }

    pub fn landmark(&self, k: usize) -> &Body {
        &self.world.bodies[self.n() + k]
    }

    pub fn obstacle(&self, k: usize) -> &Body {
        &self.world.bodies[self.n() + self.config.landmarks + k]
    }

    fn draw(&self, rng: &mut Rng) -> [f64; 2] {
        let a = self.config.arena;
        [rng.random_range(-a..a), rng.random_range(-a..a)]
    }

    /// A point at least `clearance` from every obstacle's edge, by rejection.
    fn place(&self, rng: &mut Rng, radius: f64) -> [f64; 2] {
        let mut p = self.draw(rng);
        for _ in 0..MAX_DRAWS {
            let clear = (0..self.config.obstacles).all(|k| {
                let o = self.obstacle(k);
                distance(p, o.pos) > o.size + radius
            });
            if clear {
                break;
            }
            p = self.draw(rng);
        }
        p
    }

    /// Start an episode with a chosen target after drawing the placements (for displays).
    pub fn reset_placements(&mut self, rng: &mut Rng) {
        let (n, l) = (self.n(), self.config.landmarks);
        for k in 0..self.config.obstacles {
            let p = self.draw(rng);
            self.world.bodies[n + l + k].pos = p;
        }
        for k in 0..l {
            let p = self.place(rng, self.config.landmark_radius);
            self.world.bodies[n + k].pos = p;
        }
        for i in 0..n {
            let p = self.place(rng, self.config.agent_radius);
            self.world.bodies[i] = Body::agent(p, self.config.agent_radius);
        }
        self.t = 0;
        self.done = false;
        self.controls = [[0.0; 2]; MAX_AGENTS];
        self.reached = [false; MAX_AGENTS];
    }

    fn write_obs(&self, obs: &mut Observations) {
        let n = self.n();
        for i in 0..n {
            let me = self.world.bodies[i];
            let o = obs.agent_mut(i);
            let mut k = 0;
            let mut put = |v: f64| {
                o[k] = v as f32;
                k += 1;
            };
            put(me.vel[0]);
            put(me.vel[1]);
            put(me.pos[0]);
            put(me.pos[1]);
            for b in &self.world.bodies[n..] {
                put(b.pos[0] - me.pos[0]);
                put(b.pos[1] - me.pos[1]);
            }
            for &j in &self.spec.observes[i] {
                let other = self.world.bodies[j];
                put(other.pos[0] - me.pos[0]);
                put(other.pos[1] - me.pos[1]);
                put(other.vel[0]);
                put(other.vel[1]);
                put(self.controls[j][0]);
                put(self.controls[j][1]);
            }
        }
    }

    fn control_of(&self, i: usize, a: &ActionData) -> Result<[f64; 2], EnvError> {
        let bad = || EnvError::BadAction {
            agent: i,
            name: self.spec.agents[i].name.clone(),
            action: *a,
            space: self.spec.agents[i].action.describe(),
        };
        if self.config.continuous {
            let v = &a.continuous[..(a.dim as usize).min(a.continuous.len())];
            if a.dim as usize != mpe::CONTINUOUS_DIM || !v.iter().all(|x| (0.0..=1.0).contains(x)) {
                return Err(bad());
            }
            Ok(continuous_control(v))
        } else {
            match a.discrete_index() {
                Some(k) if a.dim == 0 => discrete_control(k).ok_or_else(bad),
                _ => Err(bad()),
            }
        }
    }
}

impl Goals for SimpleNavigation {
    fn private_goal(&self, agent: usize) -> Option<usize> {
        (agent == 0 || self.config.oracle).then_some(self.target)
    }

    fn true_goal(&self, _agent: usize) -> Option<usize> {
        Some(self.target)
    }

    fn arrival(&self, agent: usize) -> Option<Arrival> {
        let a = self.world.agents().get(agent)?;
        Some(Arrival { final_distance: distance(a.pos, self.landmark(self.target).pos), reached: self.reached[agent] })
    }
}

impl Environment for SimpleNavigation {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut Rng, obs: &mut Observations) {
        self.reset_placements(rng);
        self.target = rng.random_range(0..self.config.landmarks);
        self.write_obs(obs);
    }

    /// The landmarks take turns as the target (episode `k` of a block heads for landmark
    /// `k mod landmarks`), so a block of a multiple of `landmarks` episodes weighs them alike;
    /// the placements are drawn from the block's generator.
    fn reset_eval(&mut self, k: u64, rng: &mut Rng, obs: &mut Observations) {
        self.reset_placements(rng);
        self.target = (k % self.config.landmarks as u64) as usize;
        self.write_obs(obs);
    }

    fn step(&mut self, actions: &[ActionData], obs: &mut Observations, out: &mut Outcome) -> Result<(), EnvError> {
        if self.done {
            return Err(EnvError::EpisodeOver);
        }
        let n = self.n();
        for (i, a) in actions.iter().enumerate().take(n) {
            self.controls[i] = self.control_of(i, a)?;
        }
        self.world.step_with(&self.controls[..n], self.config.agent_contacts);
        self.t += 1;
        *out = Outcome::default();
        let target = self.landmark(self.target).pos;
        // no allocation on the step path
        let mut dists = [0.0; MAX_AGENTS];
        for (d, a) in dists.iter_mut().zip(self.world.agents()) {
            *d = distance(a.pos, target);
        }
        let dists = &dists[..n];
        let r = -dists.iter().sum::<f64>() / n as f64;
        match self.config.reward {
            NavReward::Team => out.rewards[..n].fill(r),
            NavReward::Own => {
                for (out, &d) in out.rewards.iter_mut().zip(dists) {
                    *out = -d;
                }
            }
        }
        let touch = self.config.touch_distance;
        for (reached, &d) in self.reached.iter_mut().zip(dists) {
            *reached |= d < touch;
        }
        if self.t >= self.config.max_steps() {
            out.truncated = true;
            out.success = match self.config.success {
                SuccessRule::Reached => self.reached[..n].iter().all(|&r| r),
                SuccessRule::AtEnd => dists.iter().all(|&d| d < touch),
            };
        }
        self.done = out.done(n);
        self.write_obs(obs);
        Ok(())
    }

    /// Every agent's position and velocity, every landmark's and obstacle's position, the target.
    fn state(&self, out: &mut Vec<f32>) {
        out.clear();
        for b in self.world.agents() {
            out.extend([b.pos[0], b.pos[1], b.vel[0], b.vel[1]].map(|v| v as f32));
        }
        for b in self.world.landmarks() {
            out.extend([b.pos[0] as f32, b.pos[1] as f32]);
        }
        out.push(self.target as f32);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use maal_shared::config::EnvKind;
    use maal_shared::seeding::env_rng;

    fn config() -> EnvConfig {
        EnvConfig { kind: EnvKind::SimpleNavigation, ..Default::default() }
    }

    #[test]
    fn spec_layout_and_chain() {
        let s = navigation_spec(&config());
        assert_eq!(s.n_agents(), 3);
        assert_eq!(s.n_goals(), 6);
        assert_eq!(s.recognition, vec![(1, 0), (2, 1)]);
        assert_eq!(s.observes, vec![vec![1, 2], vec![0], vec![1]]);
        assert_eq!(s.agents[0].observation.dim(), 4 + 18 + 12);
        assert_eq!(s.agents[2].observation.dim(), 4 + 18 + 6);
    }

    #[test]
    fn placement_reward_success_and_observation() {
        let c = config();
        let mut env = SimpleNavigation::new(&c);
        let mut obs = Observations::for_spec(env.spec());
        let mut rng = env_rng(4);
        for _ in 0..200 {
            env.reset(&mut rng, &mut obs);
            for k in 0..c.obstacles {
                let o = env.obstacle(k).pos;
                for b in env.world.agents() {
                    assert!(distance(b.pos, o) > c.obstacle_radius + c.agent_radius);
                }
                for l in 0..c.landmarks {
                    assert!(distance(env.landmark(l).pos, o) > c.obstacle_radius + c.landmark_radius);
                }
            }
        }
        // agent 3 (id 2) sees agent 2's relative position at the end of its observation
        let me = env.world.bodies[2].pos;
        let other = env.world.bodies[1].pos;
        let o = obs.agent(2);
        assert_eq!(o[22], (other[0] - me[0]) as f32);
        assert_eq!(o[2], me[0] as f32);
        let mut out = Outcome::default();
        let stay = [ActionData::discrete(0); 3];
        for t in 1..=c.max_steps() {
            env.step(&stay, &mut obs, &mut out).unwrap();
            assert_eq!(out.truncated, t == c.max_steps());
        }
        let target = env.landmark(env.target()).pos;
        // the default reward: each agent's own distance
        let want = -distance(env.world.agents()[1].pos, target);
        assert!((out.rewards[1] - want).abs() < 1e-12);
        assert!(env.step(&stay, &mut obs, &mut out).is_err());
        // everyone on the target at the end: success (small agents, so they do not push apart)
        let mut env = SimpleNavigation::new(&EnvConfig { agent_radius: 0.02, ..c.clone() });
        env.reset(&mut rng, &mut obs);
        let target = env.landmark(env.target()).pos;
        for i in 0..3 {
            env.world.bodies[i].pos = [target[0] + 0.05 * i as f64, target[1]];
        }
        for _ in 0..c.max_steps() {
            env.step(&stay, &mut obs, &mut out).unwrap();
        }
        assert!(out.success && out.truncated);
    }

    /// `reached`: every agent touched the target at some step; `at-end`: at the last step.
    /// `oracle`: every agent is told the target.
    #[test]
    fn the_success_rules_and_the_oracle() {
        let mut obs = Observations::for_spec(&navigation_spec(&config()));
        let mut out = Outcome::default();
        for (rule, want) in [(SuccessRule::Reached, true), (SuccessRule::AtEnd, false)] {
            let mut env = SimpleNavigation::new(&EnvConfig { success: rule, max_steps: Some(3), ..config() });
            env.reset(&mut env_rng(1), &mut obs);
            let target = env.landmark(env.target()).pos;
            // agent i is put on the target before step i + 1 only, away from it otherwise
            for t in 0..3 {
                for i in 0..3 {
                    let on = t == i;
                    env.world.bodies[i].pos = if on { target } else { [target[0] + 0.5 + 0.4 * i as f64, target[1]] };
                    env.world.bodies[i].vel = [0.0; 2];
                }
                env.step(&[ActionData::discrete(0); 3], &mut obs, &mut out).unwrap();
            }
            assert!(out.truncated);
            assert_eq!(out.success, want, "{rule:?}");
        }
        let env = SimpleNavigation::new(&config());
        assert_eq!((env.private_goal(0).is_some(), env.private_goal(1)), (true, None));
        let env = SimpleNavigation::new(&EnvConfig { oracle: true, ..config() });
        assert!((0..3).all(|i| env.private_goal(i) == Some(env.target())));
        assert_eq!(config().max_steps(), maal_shared::config::NAVIGATION_MAX_STEPS);
    }

    /// `reward`: own distance or the team's mean (their mean is the same); `agent_contacts`:
    /// two overlapping agents push apart only when on, an obstacle pushes either way; the
    /// arrival read after a step.
    #[test]
    fn rewards_contacts_and_arrivals() {
        let mut obs = Observations::for_spec(&navigation_spec(&config()));
        let mut out = Outcome::default();
        let stay = [ActionData::discrete(0); 3];
        let mut rewards = Vec::new();
        for reward in [NavReward::Own, NavReward::Team] {
            let mut env = SimpleNavigation::new(&EnvConfig { reward, ..config() });
            env.reset(&mut env_rng(2), &mut obs);
            env.step(&stay, &mut obs, &mut out).unwrap();
            let target = env.landmark(env.target()).pos;
            let d: Vec<f64> = env.world.agents().iter().map(|a| distance(a.pos, target)).collect();
            let r = &out.rewards[..3];
            match reward {
                NavReward::Own => (0..3).for_each(|i| assert_eq!(r[i], -d[i])),
                NavReward::Team => assert!(r.iter().all(|&x| (x + d.iter().sum::<f64>() / 3.0).abs() < 1e-12)),
            }
            rewards.push(r.iter().sum::<f64>());
        }
        assert!((rewards[0] - rewards[1]).abs() < 1e-12, "the team's mean is the same: {rewards:?}");
        for contacts in [false, true] {
            let mut env = SimpleNavigation::new(&EnvConfig { agent_contacts: contacts, ..config() });
            env.reset(&mut env_rng(3), &mut obs);
            let far = env.obstacle(0).pos;
            let free = |env: &SimpleNavigation, p: [f64; 2]| (0..3).all(|k| distance(env.obstacle(k).pos, p) > 0.6);
            let spot = (0..100)
                .map(|k| [-0.9 + 0.018 * k as f64, 0.9 - 0.018 * k as f64])
                .find(|&p| free(&env, p))
                .expect("a free spot");
            env.world.bodies[0].pos = spot;
            env.world.bodies[1].pos = [spot[0] + 0.1, spot[1]];
            env.world.bodies[2].pos = [far[0] + 0.1, far[1]];
            for b in &mut env.world.bodies[..3] {
                b.vel = [0.0; 2];
            }
            env.step(&stay, &mut obs, &mut out).unwrap();
            env.step(&stay, &mut obs, &mut out).unwrap();
            let moved = env.world.bodies[0].pos != spot;
            assert_eq!(moved, contacts, "agents push each other only with agent_contacts");
            assert!(distance(env.world.bodies[2].pos, far) > 0.1 + 1e-9, "the obstacle pushes the agent away");
            let target = env.landmark(env.target()).pos;
            let a = env.arrival(1).unwrap();
            assert_eq!(a.final_distance, distance(env.world.bodies[1].pos, target));
            assert_eq!(a.reached, env.reached[1]);
            assert!(env.arrival(3).is_none());
        }
        let mut env = SimpleNavigation::new(&config());
        env.reset(&mut env_rng(3), &mut obs);
        let target = env.landmark(env.target()).pos;
        env.world.bodies[1].pos = target;
        env.step(&stay, &mut obs, &mut out).unwrap();
        let a = env.arrival(1).unwrap();
        assert!(a.reached && a.final_distance < 0.2, "{a:?}");
    }

    #[test]
    fn bad_actions_are_named() {
        let mut env = SimpleNavigation::new(&config());
        let mut obs = Observations::for_spec(env.spec());
        env.reset(&mut env_rng(0), &mut obs);
        let mut out = Outcome::default();
        let e =
            env.step(&[ActionData::discrete(0), ActionData::discrete(5), ActionData::discrete(0)], &mut obs, &mut out);
        assert!(e.unwrap_err().to_string().contains("agent 1 (agent2)"));
        let mut c = config();
        c.continuous = true;
        let mut env = SimpleNavigation::new(&c);
        env.reset(&mut env_rng(0), &mut obs);
        let ok = ActionData::continuous(&[0.0, 0.0, 1.0, 0.0, 0.5]);
        let bad = ActionData::continuous(&[0.0, 0.0, 1.5, 0.0, 0.5]);
        assert!(env.step(&[ok, ok, ok], &mut obs, &mut out).is_ok());
        assert!(env.step(&[ok, bad, ok], &mut obs, &mut out).is_err());
    }
}
