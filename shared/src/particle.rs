//! What both sides of a particle run agree on: MPE's constants and how an action becomes a
//! force (PettingZoo 1.24.3, `SimpleEnv._set_action` and `core.World`). The env-server's
//! particle world uses them for its physics, the agents for their goal-directed models.

/// Integration step `dt`.
pub const DT: f64 = 0.1;
/// Velocity damping per step.
pub const DAMPING: f64 = 0.25;
/// A unit action is this force (MPE's default when an agent's `accel` is unset).
pub const SENSITIVITY: f64 = 5.0;
/// Contact force constant.
pub const CONTACT_FORCE: f64 = 100.0;
/// Contact margin of the soft penetration.
pub const CONTACT_MARGIN: f64 = 1e-3;
/// MPE's discrete moves: 0 none, 1 -x, 2 +x, 3 -y, 4 +y.
pub const N_DISCRETE: usize = 5;
/// Length of MPE's continuous action.
pub const CONTINUOUS_DIM: usize = 5;

/// Discrete MPE action -> unit control. `None` outside 0..5.
#[inline]
pub fn discrete_control(action: usize) -> Option<[f64; 2]> {
    Some(match action {
        0 => [0.0, 0.0],
        1 => [-1.0, 0.0],
        2 => [1.0, 0.0],
        3 => [0.0, -1.0],
        4 => [0.0, 1.0],
        _ => return None,
    })
}

/// Continuous MPE action (5 numbers, each in [0, 1] by the space) -> unit control:
/// `u_x = a2 - a1`, `u_y = a4 - a3` (`a0`, "no-op", is ignored, as in `_set_action`). The
/// differences are taken in `f32`, as numpy does for the `float32` actions of the Box space.
#[inline]
pub fn continuous_control(action: &[f32]) -> [f64; 2] {
    [(action[2] - action[1]) as f64, (action[4] - action[3]) as f64]
}

/// The continuous action whose control is the unit control `u`:
/// `[0, max(-ux, 0), max(ux, 0), max(-uy, 0), max(uy, 0)]`.
pub fn continuous_action_of(u: [f64; 2]) -> [f32; CONTINUOUS_DIM] {
    [0.0, (-u[0]).max(0.0) as f32, u[0].max(0.0) as f32, (-u[1]).max(0.0) as f32, u[1].max(0.0) as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_decoding() {
        assert_eq!(discrete_control(2), Some([1.0, 0.0]));
        assert_eq!(discrete_control(3), Some([0.0, -1.0]));
        assert_eq!(discrete_control(5), None);
        assert_eq!(continuous_control(&[0.9, 0.25, 1.0, 0.5, 0.0]), [0.75, -0.5]);
        for a in 0..N_DISCRETE {
            let u = discrete_control(a).unwrap();
            assert_eq!(continuous_control(&continuous_action_of(u)), u);
        }
    }
}
