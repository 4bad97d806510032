//! The particle world of PettingZoo's MPE (PettingZoo 1.24.3, `mpe/_mpe_utils/core.py` and
//! `simple_env.py`), reproduced operation for operation so that a replayed PettingZoo trace
//! matches to rounding (`maal particle replay`; the traces and the script that makes them are in
//! `tests/fixtures/particle/` and `tools/`). `docs/mpe-physics.md` describes the model.
//!
//! One world step, as `World.step` does it:
//! 1. every movable agent's force is its control `u` (the decoded action times the sensitivity
//!    5; PettingZoo's action noise is off in `simple_spread`);
//! 2. for every pair `a < b` of entities (agents first, then landmarks), in that loop order,
//!    when both collide: `delta = p_a - p_b`, `d = |delta|`, `penetration = k * ln(1 +
//!    exp(-(d - (r_a + r_b)) / k))` (numpy's `logaddexp(0, x) * k`), `f = c * delta / d *
//!    penetration`; `+f` is added to `a`'s force and `-f` to `b`'s, each only if movable;
//! 3. every movable entity: `p += v * dt`, then `v = v * (1 - damping) + (f / m) * dt`
//!    (position before velocity, so an action moves an agent from the step after next).
//!    With `Physics::integration` = [`Integration::Mpe`] the original MPE's order instead
//!    (openai/multiagent-particle-envs, `multiagent/core.py`): the velocity first, then
//!    `p += v * dt` with the new velocity.
//!
//! State is `f64`, as numpy's; observations are cast to `f32` where PettingZoo casts them.
//! Submodules: [`spread`] (`simple_spread_v3`), [`trace`] (the replay of PettingZoo traces).

pub mod spread;
pub mod trace;

use serde::{Deserialize, Serialize};

pub use maal_shared::config::Integration;

/// The constants of MPE's `World` and `SimpleEnv._set_action`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Physics {
    /// Integration step `dt` (0.1).
    pub dt: f64,
    /// Velocity damping per step (0.25).
    pub damping: f64,
    /// Contact force constant `c` (100).
    pub contact_force: f64,
    /// Contact margin `k` of the soft penetration (1e-3).
    pub contact_margin: f64,
    /// Action sensitivity: a unit action is this force (5, MPE's default when `accel` is unset).
    pub sensitivity: f64,
    /// The integration order: PettingZoo's (position first) or the original MPE's.
    pub integration: Integration,
}

impl Default for Physics {
    fn default() -> Self {
        use maal_shared::particle as mpe;
        Physics {
            dt: mpe::DT,
            damping: mpe::DAMPING,
            contact_force: mpe::CONTACT_FORCE,
            contact_margin: mpe::CONTACT_MARGIN,
            sensitivity: mpe::SENSITIVITY,
            integration: Integration::Pettingzoo,
        }
    }
}

/// A disc of the world: an agent, a landmark, or an obstacle (an immovable colliding landmark,
/// PettingZoo's model of an obstacle).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Body {
    pub pos: [f64; 2],
    pub vel: [f64; 2],
    /// Radius (MPE's `size`).
    pub size: f64,
    pub mass: f64,
    pub movable: bool,
    pub collide: bool,
}

impl Body {
    /// A movable, colliding agent at rest (MPE's `Agent`, mass 1).
    pub fn agent(pos: [f64; 2], size: f64) -> Self {
        Body { pos, vel: [0.0; 2], size, mass: 1.0, movable: true, collide: true }
    }

    /// An immovable landmark; `collide` makes it an obstacle.
    pub fn landmark(pos: [f64; 2], size: f64, collide: bool) -> Self {
        Body { pos, vel: [0.0; 2], size, mass: 1.0, movable: false, collide }
    }
}

/// `|a - b|` as numpy computes `sqrt(sum(square(a - b)))`.
#[inline]
pub fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    (dx * dx + dy * dy).sqrt()
}

/// numpy's `logaddexp(0, x)` (`npy_logaddexp`), branch for branch: `ln(1 + e^x)` without
/// overflow.
#[inline]
fn log_add_exp0(x: f64) -> f64 {
    if x == 0.0 {
        return std::f64::consts::LN_2;
    }
    let tmp = 0.0 - x;
    if tmp > 0.0 {
        (-tmp).exp().ln_1p()
    } else {
        x + tmp.exp().ln_1p()
    }
}

/// The force on `a` from its contact with `b` (`World.get_collision_force`), `None` when either
/// does not collide.
#[inline]
pub fn contact_force(phys: &Physics, a: &Body, b: &Body) -> Option<[f64; 2]> {
    if !a.collide || !b.collide {
        return None;
    }
    let delta = [a.pos[0] - b.pos[0], a.pos[1] - b.pos[1]];
    let dist = (delta[0] * delta[0] + delta[1] * delta[1]).sqrt();
    let dist_min = a.size + b.size;
    let k = phys.contact_margin;
    let penetration = log_add_exp0(-(dist - dist_min) / k) * k;
    Some([phys.contact_force * delta[0] / dist * penetration, phys.contact_force * delta[1] / dist * penetration])
}

pub use maal_shared::particle::{continuous_control, discrete_control};

/// A particle world: the bodies (agents first, then landmarks and obstacles) and the scratch
/// space of one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    pub physics: Physics,
    pub bodies: Vec<Body>,
    pub n_agents: usize,
    #[serde(skip)]
    force: Vec<Option<[f64; 2]>>,
}

impl World {
    pub fn new(physics: Physics, agents: Vec<Body>, landmarks: Vec<Body>) -> Self {
        let n_agents = agents.len();
        let mut bodies = agents;
        bodies.extend(landmarks);
        let force = vec![None; bodies.len()];
        World { physics, bodies, n_agents, force }
    }

    pub fn agents(&self) -> &[Body] {
        &self.bodies[..self.n_agents]
    }

    pub fn landmarks(&self) -> &[Body] {
        &self.bodies[self.n_agents..]
    }

    /// One `World.step` with unit controls `controls[i]` for agent `i` (scaled here by the
    /// sensitivity, as `_set_action` does).
    pub fn step(&mut self, controls: &[[f64; 2]]) {
        self.step_with(controls, true)
    }

    /// [`World::step`], with the contacts between two agents left out unless `agent_contacts`
    /// (Simple Navigation's `agent_contacts = false`: agents still meet obstacles).
    pub fn step_with(&mut self, controls: &[[f64; 2]], agent_contacts: bool) {
        let n = self.bodies.len();
        self.force.clear();
        self.force.resize(n, None);
        let s = self.physics.sensitivity;
        for (i, u) in controls.iter().enumerate().take(self.n_agents) {
            if self.bodies[i].movable {
                // `u + noise` with the noise off is `u + 0.0`
                self.force[i] = Some([u[0] * s + 0.0, u[1] * s + 0.0]);
            }
        }
        for a in 0..n {
            for b in a + 1..n {
                if b < self.n_agents && !agent_contacts {
                    continue;
                }
                let (ba, bb) = (&self.bodies[a], &self.bodies[b]);
                let Some(f) = contact_force(&self.physics, ba, bb) else { continue };
                if ba.movable {
                    let p = self.force[a].get_or_insert([0.0; 2]);
                    *p = [f[0] + p[0], f[1] + p[1]];
                }
                if bb.movable {
                    let p = self.force[b].get_or_insert([0.0; 2]);
                    *p = [-f[0] + p[0], -f[1] + p[1]];
                }
            }
        }
        let (dt, keep) = (self.physics.dt, 1.0 - self.physics.damping);
        let position_first = self.physics.integration == Integration::Pettingzoo;
        for (body, force) in self.bodies.iter_mut().zip(&self.force) {
            if !body.movable {
                continue;
            }
            if position_first {
                body.pos = [body.pos[0] + body.vel[0] * dt, body.pos[1] + body.vel[1] * dt];
            }
            body.vel = [body.vel[0] * keep, body.vel[1] * keep];
            if let Some(f) = force {
                body.vel = [body.vel[0] + (f[0] / body.mass) * dt, body.vel[1] + (f[1] / body.mass) * dt];
            }
            if !position_first {
                body.pos = [body.pos[0] + body.vel[0] * dt, body.pos[1] + body.vel[1] * dt];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_add_exp_matches_its_definition() {
        for x in [-800.0, -30.0, -1.0, -1e-9, 0.0, 1e-9, 0.5, 30.0, 800.0] {
            let direct = if x < 30.0 { (1.0 + f64::exp(x)).ln() } else { x };
            assert!((log_add_exp0(x) - direct).abs() <= 1e-12 * direct.abs().max(1.0), "{x}");
        }
    }

    /// A free agent: position moves with the old velocity, the velocity is damped and pushed.
    #[test]
    fn free_agent_by_hand() {
        let mut w = World::new(Physics::default(), vec![Body::agent([0.0, 0.0], 0.15)], vec![]);
        w.step(&[[1.0, 0.0]]);
        assert_eq!(w.bodies[0].pos, [0.0, 0.0]);
        assert!((w.bodies[0].vel[0] - 0.5).abs() < 1e-15);
        w.step(&[[1.0, 0.0]]);
        assert!((w.bodies[0].pos[0] - 0.05).abs() < 1e-15);
        assert!((w.bodies[0].vel[0] - (0.5 * 0.75 + 0.5)).abs() < 1e-15);
    }

    /// The original MPE's order: the pushed velocity moves the agent in the same step.
    #[test]
    fn free_agent_by_hand_in_the_original_order() {
        let physics = Physics { integration: Integration::Mpe, ..Physics::default() };
        let mut w = World::new(physics, vec![Body::agent([0.0, 0.0], 0.15)], vec![]);
        w.step(&[[1.0, 0.0]]);
        assert!((w.bodies[0].vel[0] - 0.5).abs() < 1e-15);
        assert!((w.bodies[0].pos[0] - 0.05).abs() < 1e-15);
        w.step(&[[0.0, 1.0]]);
        assert!((w.bodies[0].vel[0] - 0.375).abs() < 1e-15 && (w.bodies[0].vel[1] - 0.5).abs() < 1e-15);
        assert!((w.bodies[0].pos[0] - 0.0875).abs() < 1e-15 && (w.bodies[0].pos[1] - 0.05).abs() < 1e-15);
    }

    /// Two overlapping agents push each other apart, equally and oppositely; an obstacle does
    /// not move and pushes an agent out.
    #[test]
    fn contacts_are_symmetric_and_obstacles_stay() {
        let agents = vec![Body::agent([0.0, 0.0], 0.15), Body::agent([0.2, 0.0], 0.15)];
        let mut w = World::new(Physics::default(), agents, vec![Body::landmark([0.0, 0.3], 0.2, true)]);
        w.step(&[[0.0, 0.0], [0.0, 0.0]]);
        let (a, b) = (w.bodies[0].vel, w.bodies[1].vel);
        assert!(a[0] < 0.0 && b[0] > 0.0, "{a:?} {b:?}");
        assert_eq!(w.bodies[2].pos, [0.0, 0.3]);
        assert!(a[1] < 0.0, "the obstacle above pushes agent 0 down: {a:?}");
        // f = c * k ln(1 + e^((0.3 - 0.2) / k)) ~ 10, so v = f * dt ~ 1 (the obstacle's pull on
        // agent 1, 0.36 away, is below 1e-6)
        let pen = 1e-3 * (1.0 + f64::exp(0.1 / 1e-3)).ln();
        assert!((b[0] - 100.0 * pen * 0.1).abs() < 1e-6, "{} vs {}", b[0], 100.0 * pen * 0.1);
    }
}
