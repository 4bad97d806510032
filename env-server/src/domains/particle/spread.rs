//! PettingZoo's `simple_spread_v3` (`mpe/simple_spread/simple_spread.py`): N agents cover N
//! landmarks. It is here to check the physics against PettingZoo (`maal particle replay`) and
//! as the particle benchmark's second scenario; MAAL's own particle domain is Simple Navigation.
//!
//! - reward of agent `i`: `0.5 * global + 0.5 * local_i` (`local_ratio` 0.5), where `global =
//!   -sum over landmarks of the smallest agent distance` and `local_i = -(number of other
//!   agents whose disc overlaps i's)`;
//! - observation of agent `i` (`f32`): own velocity, own position, every landmark relative to
//!   it, every other agent relative to it, then the other agents' communication (2 zeros each:
//!   agents are silent).

use rand::Rng as _;

use maal_shared::seeding::Rng;

use super::{distance, Body, Physics, World};

/// PettingZoo's `local_ratio` default.
pub const LOCAL_RATIO: f64 = 0.5;
/// Communication channels per agent (`world.dim_c`), all zero.
pub const DIM_C: usize = 2;

/// `simple_spread` on a [`World`] whose agents come first, landmarks after.
#[derive(Debug, Clone)]
pub struct SimpleSpread {
    pub world: World,
    pub local_ratio: f64,
}

impl SimpleSpread {
    /// `n` agents and `n` landmarks placed uniformly in [-1, 1]^2, as `reset_world` does.
    pub fn random(n: usize, rng: &mut Rng) -> Self {
        let mut draw = || [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        let agents = (0..n).map(|_| Body::agent(draw(), 0.15)).collect();
        let landmarks = (0..n).map(|_| Body::landmark(draw(), 0.05, false)).collect();
        SimpleSpread { world: World::new(Physics::default(), agents, landmarks), local_ratio: LOCAL_RATIO }
    }

    /// Agents at `agents` and landmarks at `landmarks`, all at rest: the placements
    /// `reset_world` would have drawn given instead (a PettingZoo trace's, say).
    pub fn at(agents: &[[f64; 2]], landmarks: &[[f64; 2]]) -> Self {
        let agents = agents.iter().map(|&p| Body::agent(p, 0.15)).collect();
        let landmarks = landmarks.iter().map(|&p| Body::landmark(p, 0.05, false)).collect();
        SimpleSpread { world: World::new(Physics::default(), agents, landmarks), local_ratio: LOCAL_RATIO }
    }

    /// The same scenario stepped in `integration`'s order.
    pub fn integrated(mut self, integration: super::Integration) -> Self {
        self.world.physics.integration = integration;
        self
    }

    pub fn from_world(world: World) -> Self {
        SimpleSpread { world, local_ratio: LOCAL_RATIO }
    }

    /// `Scenario.is_collision`: the two discs overlap.
    fn is_collision(a: &Body, b: &Body) -> bool {
        distance(a.pos, b.pos) < a.size + b.size
    }

    /// `Scenario.global_reward`.
    pub fn global_reward(&self) -> f64 {
        let agents = self.world.agents();
        let mut rew = 0.0;
        for lm in self.world.landmarks() {
            let mut min = f64::INFINITY;
            for a in agents {
                min = min.min(distance(a.pos, lm.pos));
            }
            rew -= min;
        }
        rew
    }

    /// `Scenario.reward` of agent `i` (the local collision term).
    pub fn local_reward(&self, i: usize) -> f64 {
        let agents = self.world.agents();
        let me = &agents[i];
        let mut rew = 0.0;
        if me.collide {
            for (j, a) in agents.iter().enumerate() {
                if j != i && Self::is_collision(a, me) {
                    rew -= 1.0;
                }
            }
        }
        rew
    }

    /// The original MPE's shared reward (`world.collaborative`): the sum over agents `j` of
    /// `global - c_j`, with `c_j` the agents touching `j`, `j` itself included (the original
    /// `reward` loops over every agent and a disc always touches itself).
    pub fn mpe_shared_reward(&self) -> f64 {
        let agents = self.world.agents();
        let g = self.global_reward();
        let mut total = 0.0;
        for me in agents {
            total += g;
            if me.collide {
                total -= agents.iter().filter(|a| Self::is_collision(a, me)).count() as f64;
            }
        }
        total
    }

    /// Every agent's reward after a step, as `_execute_world_step` mixes them.
    pub fn rewards(&self, out: &mut [f64]) {
        let g = self.global_reward();
        for (i, r) in out.iter_mut().enumerate().take(self.world.n_agents) {
            *r = g * (1.0 - self.local_ratio) + self.local_reward(i) * self.local_ratio;
        }
    }

    /// Length of one agent's observation.
    pub fn obs_len(&self) -> usize {
        let n = self.world.n_agents;
        4 + 2 * self.world.landmarks().len() + 2 * (n - 1) + DIM_C * (n - 1)
    }

    /// Agent `i`'s observation, written into `out` (length [`Self::obs_len`]).
    pub fn observation(&self, i: usize, out: &mut [f32]) {
        let agents = self.world.agents();
        let me = &agents[i];
        let mut k = 0;
        let mut put = |v: f64| {
            out[k] = v as f32;
            k += 1;
        };
        put(me.vel[0]);
        put(me.vel[1]);
        put(me.pos[0]);
        put(me.pos[1]);
        for lm in self.world.landmarks() {
            put(lm.pos[0] - me.pos[0]);
            put(lm.pos[1] - me.pos[1]);
        }
        for (j, a) in agents.iter().enumerate() {
            if j != i {
                put(a.pos[0] - me.pos[0]);
                put(a.pos[1] - me.pos[1]);
            }
        }
        for _ in 0..DIM_C * (agents.len() - 1) {
            put(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rewards_and_observation_by_hand() {
        let agents = vec![Body::agent([0.0, 0.0], 0.15), Body::agent([0.2, 0.0], 0.15), Body::agent([1.0, 1.0], 0.15)];
        let landmarks = vec![
            Body::landmark([0.0, 0.5], 0.05, false),
            Body::landmark([1.0, 0.0], 0.05, false),
            Body::landmark([1.0, 1.0], 0.05, false),
        ];
        let s = SimpleSpread::from_world(World::new(Physics::default(), agents, landmarks));
        // nearest agents: landmark 0 -> agent 0 (0.5), landmark 1 -> agent 1 (0.8), landmark 2 -> agent 2 (0)
        assert!((s.global_reward() - (-1.3)).abs() < 1e-12);
        assert_eq!(s.local_reward(0), -1.0);
        assert_eq!(s.local_reward(2), 0.0);
        let mut r = [0.0; 3];
        s.rewards(&mut r);
        assert!((r[0] - (-0.65 - 0.5)).abs() < 1e-12 && (r[2] - (-0.65)).abs() < 1e-12, "{r:?}");
        assert_eq!(s.obs_len(), 18);
        // each agent's own -1, and agents 0 and 1 touch: 3 * -1.3 - 3 - 2
        assert!((s.mpe_shared_reward() - (-3.9 - 5.0)).abs() < 1e-12, "{}", s.mpe_shared_reward());
        let mut o = [9.0f32; 18];
        s.observation(1, &mut o);
        assert_eq!(&o[..6], &[0.0, 0.0, 0.2, 0.0, -0.2, 0.5]);
        assert_eq!(&o[10..14], &[-0.2, 0.0, 0.8, 1.0]);
        assert_eq!(&o[14..], &[0.0; 4]);
    }
}
