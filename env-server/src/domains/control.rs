//! Gymnasium's `CartPole-v1` and `Pendulum-v1` (gymnasium 1.4.0,
//! `gymnasium/envs/classic_control/{cartpole,pendulum}.py`, with the `TimeLimit` of their
//! registration), one agent each: the known-solvable tasks on which the neural learners are
//! checked before they are trusted on Simple Navigation (docs/control.md). They have no goals:
//! nothing to recognise and nothing to make legible.
//!
//! The physics is Gymnasium's operation for operation, in `f64` as NumPy computes it, with two
//! `f32` steps where NumPy 2's promotion rules put them (Pendulum's torque is a `float32`, so
//! `0.001 * u**2` and `3 / (m l^2) * u` are `float32` products); observations are `f32`.
//! [`replay`] checks it against traces that `tools/make_control_traces.py` recorded from
//! Gymnasium itself (`tests/fixtures/control/*.json`). The starts are Gymnasium's
//! distributions drawn from our generator, not NumPy's stream.
//!
//! - **cartpole**: observation `(x, x_dot, theta, theta_dot)`, actions 0 (push left) and 1
//!   (push right), reward 1 every step including the one that falls; terminated when `|x| >
//!   2.4` or `|theta| > 12 degrees`, truncated at 500 steps. Success: the pole still stands at
//!   step 500.
//! - **pendulum**: observation `(cos theta, sin theta, theta_dot)`, one torque in `[-2, 2]`
//!   (larger values are clipped, as Gymnasium does), reward `-(theta^2 + 0.1 theta_dot^2 +
//!   0.001 u^2)` with `theta` normalised to `[-pi, pi)`; never terminated, truncated at 200
//!   steps. No success condition (CleanRL and the literature report the return).

use std::f64::consts::PI;
use std::path::Path;

use serde::Deserialize;

use maal_shared::seeding::Rng;
use maal_shared::spec::{AgentSpec, EnvSpec, Role, Space};
use maal_shared::wire::ActionData;
use rand::Rng as _;

use crate::env::{EnvError, Environment, Goals, Observations, Outcome};

/// The one agent's name in both domains.
pub const AGENT: &str = "agent";

fn one_agent_spec(domain: &str, obs: usize, action: Space, max_steps: u32) -> EnvSpec {
    EnvSpec {
        domain: domain.into(),
        agents: vec![AgentSpec {
            name: AGENT.into(),
            role: Role::Follower,
            observation: Space::Box { low: f32::NEG_INFINITY, high: f32::INFINITY, shape: obs },
            action,
        }],
        goal_names: Vec::new(),
        recognition: Vec::new(),
        observes: vec![Vec::new()],
        n_cells: 0,
        goal_values: None,
        max_steps,
    }
}

/// CartPole-v1's constants (`CartPoleEnv.__init__`).
mod cp {
    pub const GRAVITY: f64 = 9.8;
    pub const MASSCART: f64 = 1.0;
    pub const MASSPOLE: f64 = 0.1;
    pub const LENGTH: f64 = 0.5;
    pub const FORCE_MAG: f64 = 10.0;
    pub const TAU: f64 = 0.02;
    pub const X_THRESHOLD: f64 = 2.4;
    pub const MAX_STEPS: u32 = 500;
    pub fn total_mass() -> f64 {
        MASSPOLE + MASSCART
    }
    pub fn polemass_length() -> f64 {
        MASSPOLE * LENGTH
    }
    pub fn theta_threshold() -> f64 {
        12.0 * 2.0 * std::f64::consts::PI / 360.0
    }
}

/// Pendulum-v1's constants (`PendulumEnv.__init__`, `g = 10`).
mod pd {
    pub const MAX_SPEED: f64 = 8.0;
    pub const MAX_TORQUE: f32 = 2.0;
    pub const DT: f64 = 0.05;
    pub const G: f64 = 10.0;
    pub const M: f64 = 1.0;
    pub const L: f64 = 1.0;
    pub const MAX_STEPS: u32 = 200;
}

/// NumPy's `x % m` for floats (the result takes the divisor's sign), as `angle_normalize` uses.
fn py_mod(x: f64, m: f64) -> f64 {
    let r = x % m;
    if r != 0.0 && (r < 0.0) != (m < 0.0) {
        r + m
    } else {
        r
    }
}

/// `x ** 2` for a NumPy `float64` scalar: Python's power, the C library's `pow(x, 2)`, which is
/// not always `x * x` (seen on glibc: one ulp apart for `x = -1.2201920770701402`). The
/// exponent is hidden from the optimiser, which would otherwise turn `pow(x, 2)` into `x * x`.
fn py_square(x: f64) -> f64 {
    x.powf(std::hint::black_box(2.0))
}

/// Pendulum's `angle_normalize`: `((x + pi) % (2 pi)) - pi`.
pub fn angle_normalize(x: f64) -> f64 {
    py_mod(x + PI, 2.0 * PI) - PI
}

/// CartPole-v1.
pub struct CartPole {
    spec: EnvSpec,
    /// `(x, x_dot, theta, theta_dot)`.
    pub state: [f64; 4],
    t: u32,
    done: bool,
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new()
    }
}

impl CartPole {
    pub fn new() -> Self {
        CartPole {
            spec: one_agent_spec("cartpole", 4, Space::Discrete { n: 2 }, cp::MAX_STEPS),
            state: [0.0; 4],
            t: 0,
            done: true,
        }
    }

    /// Start an episode from `state` (a trace's initial state).
    pub fn start_from(&mut self, state: [f64; 4]) {
        self.state = state;
        self.t = 0;
        self.done = false;
    }

    /// `CartPoleEnv.step`'s physics (Euler): the new state, and whether the pole fell.
    pub fn physics(&mut self, push_right: bool) -> bool {
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = if push_right { cp::FORCE_MAG } else { -cp::FORCE_MAG };
        let (costheta, sintheta) = (theta.cos(), theta.sin());
        let temp = (force + cp::polemass_length() * (theta_dot * theta_dot) * sintheta) / cp::total_mass();
        let thetaacc = (cp::GRAVITY * sintheta - costheta * temp)
            / (cp::LENGTH * (4.0 / 3.0 - cp::MASSPOLE * (costheta * costheta) / cp::total_mass()));
        let xacc = temp - cp::polemass_length() * thetaacc * costheta / cp::total_mass();
        self.state =
            [x + cp::TAU * x_dot, x_dot + cp::TAU * xacc, theta + cp::TAU * theta_dot, theta_dot + cp::TAU * thetaacc];
        let [x, _, theta, _] = self.state;
        let th = cp::theta_threshold();
        !(-cp::X_THRESHOLD..=cp::X_THRESHOLD).contains(&x) || !(-th..=th).contains(&theta)
    }

    pub fn observation(&self, out: &mut [f32]) {
        for (o, s) in out.iter_mut().zip(self.state) {
            *o = s as f32;
        }
    }
}

impl Goals for CartPole {}

fn bad_action(spec: &EnvSpec, a: &ActionData) -> EnvError {
    EnvError::BadAction { agent: 0, name: AGENT.into(), action: *a, space: spec.agents[0].action.describe() }
}

impl Environment for CartPole {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// Gymnasium's start: every state variable uniform in `[-0.05, 0.05)`.
    fn reset(&mut self, rng: &mut Rng, obs: &mut Observations) {
        let s = [(); 4].map(|_| rng.random_range(-0.05..0.05));
        self.start_from(s);
        self.observation(obs.agent_mut(0));
    }

    fn step(&mut self, actions: &[ActionData], obs: &mut Observations, out: &mut Outcome) -> Result<(), EnvError> {
        if self.done {
            return Err(EnvError::EpisodeOver);
        }
        let a = actions.first().ok_or(EnvError::EpisodeOver)?;
        let push_right = match (a.dim, a.discrete_index()) {
            (0, Some(k @ 0..=1)) => k == 1,
            _ => return Err(bad_action(&self.spec, a)),
        };
        let fell = self.physics(push_right);
        self.t += 1;
        *out = Outcome::default();
        out.rewards[0] = 1.0;
        out.terminated[0] = fell;
        // Gymnasium's TimeLimit truncates at step 500 whether or not the pole fell on it
        out.truncated = self.t >= cp::MAX_STEPS;
        out.success = !fell && out.truncated;
        self.done = out.done(1);
        self.observation(obs.agent_mut(0));
        Ok(())
    }

    fn state(&self, out: &mut Vec<f32>) {
        out.clear();
        out.extend(self.state.map(|v| v as f32));
    }
}

/// Pendulum-v1.
pub struct Pendulum {
    spec: EnvSpec,
    /// `(theta, theta_dot)`.
    pub state: [f64; 2],
    t: u32,
    done: bool,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Pendulum {
    pub fn new() -> Self {
        let action = Space::Box { low: -pd::MAX_TORQUE, high: pd::MAX_TORQUE, shape: 1 };
        Pendulum { spec: one_agent_spec("pendulum", 3, action, pd::MAX_STEPS), state: [0.0; 2], t: 0, done: true }
    }

    pub fn start_from(&mut self, state: [f64; 2]) {
        self.state = state;
        self.t = 0;
        self.done = false;
    }

    /// `PendulumEnv.step`'s physics for torque `u` (clipped to `[-2, 2]`): the new state and the
    /// reward.
    pub fn physics(&mut self, u: f32) -> f64 {
        let [th, thdot] = self.state;
        let u = u.clamp(-pd::MAX_TORQUE, pd::MAX_TORQUE);
        // `0.001 * (u**2)` and `3.0 / (m * l**2) * u` are float32 in NumPy 2 (u is float32)
        let cost_u = (0.001f32 * (u * u)) as f64;
        let push = ((3.0 / (pd::M * pd::L * pd::L)) as f32 * u) as f64;
        let costs = py_square(angle_normalize(th)) + 0.1 * py_square(thdot) + cost_u;
        let newthdot = thdot + (3.0 * pd::G / (2.0 * pd::L) * th.sin() + push) * pd::DT;
        let newthdot = newthdot.clamp(-pd::MAX_SPEED, pd::MAX_SPEED);
        self.state = [th + newthdot * pd::DT, newthdot];
        -costs
    }

    pub fn observation(&self, out: &mut [f32]) {
        let [th, thdot] = self.state;
        out[..3].copy_from_slice(&[th.cos() as f32, th.sin() as f32, thdot as f32]);
    }
}

impl Goals for Pendulum {}

impl Environment for Pendulum {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// Gymnasium's start: `theta` uniform in `[-pi, pi)`, `theta_dot` in `[-1, 1)`.
    fn reset(&mut self, rng: &mut Rng, obs: &mut Observations) {
        let th = rng.random_range(-PI..PI);
        let thdot = rng.random_range(-1.0..1.0);
        self.start_from([th, thdot]);
        self.observation(obs.agent_mut(0));
    }

    fn step(&mut self, actions: &[ActionData], obs: &mut Observations, out: &mut Outcome) -> Result<(), EnvError> {
        if self.done {
            return Err(EnvError::EpisodeOver);
        }
        let a = actions.first().ok_or(EnvError::EpisodeOver)?;
        // any finite torque is taken and clipped, as Gymnasium does; not a number is refused
        if a.dim != 1 || !a.continuous[0].is_finite() {
            return Err(bad_action(&self.spec, a));
        }
        let r = self.physics(a.continuous[0]);
        self.t += 1;
        *out = Outcome::default();
        out.rewards[0] = r;
        out.truncated = self.t >= pd::MAX_STEPS;
        self.done = out.done(1);
        self.observation(obs.agent_mut(0));
        Ok(())
    }

    fn state(&self, out: &mut Vec<f32>) {
        out.clear();
        out.extend(self.state.map(|v| v as f32));
    }
}

/// One recorded Gymnasium episode (`tools/make_control_traces.py`).
#[derive(Debug, Clone, Deserialize)]
pub struct TraceEpisode {
    pub initial_state: Vec<f64>,
    pub initial_obs: Vec<f64>,
    /// CartPole: `0`/`1`; Pendulum: `[u]`.
    pub actions: Vec<serde_json::Value>,
    pub states: Vec<Vec<f64>>,
    pub obs: Vec<Vec<f64>>,
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
}

/// A trace file: `env` is `CartPole-v1` or `Pendulum-v1`.
#[derive(Debug, Clone, Deserialize)]
pub struct Trace {
    pub env: String,
    pub gymnasium: String,
    pub episodes: Vec<TraceEpisode>,
}

#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    #[error("{path}: {message}")]
    Bad { path: String, message: String },
}

impl Trace {
    pub fn from_file(path: &Path) -> Result<Trace, TraceError> {
        let bad = |message: String| TraceError::Bad { path: path.display().to_string(), message };
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        serde_json::from_str(&text).map_err(|e| bad(format!("not a control trace: {e}")))
    }
}

/// The largest differences of a replay from its trace, and the flags that disagreed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayErrors {
    pub steps: usize,
    /// Largest absolute difference of the `f64` state.
    pub state: f64,
    pub reward: f64,
    /// Largest absolute difference of the `f32` observation.
    pub obs: f64,
    /// Steps whose terminated or truncated flag differs.
    pub flag_mismatches: usize,
}

fn max_diff(a: &[f64], b: impl IntoIterator<Item = f64>) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// What a replay needs beyond [`Environment`]: to start at a recorded state, and the exact
/// state to compare.
trait Traced: Environment {
    fn start_at(&mut self, s: &[f64], obs: &mut Observations) -> Result<(), String>;
    fn exact_state(&self) -> &[f64];
    /// The trace's action `a` as this domain's wire action.
    fn action_of(a: &serde_json::Value) -> Option<ActionData>;
}

impl Traced for CartPole {
    fn start_at(&mut self, s: &[f64], obs: &mut Observations) -> Result<(), String> {
        self.start_from(s.try_into().map_err(|_| "a cartpole state has 4 values")?);
        self.observation(obs.agent_mut(0));
        Ok(())
    }
    fn exact_state(&self) -> &[f64] {
        &self.state
    }
    fn action_of(a: &serde_json::Value) -> Option<ActionData> {
        a.as_u64().map(|k| ActionData::discrete(k as usize))
    }
}

impl Traced for Pendulum {
    fn start_at(&mut self, s: &[f64], obs: &mut Observations) -> Result<(), String> {
        self.start_from(s.try_into().map_err(|_| "a pendulum state has 2 values")?);
        self.observation(obs.agent_mut(0));
        Ok(())
    }
    fn exact_state(&self) -> &[f64] {
        &self.state
    }
    fn action_of(a: &serde_json::Value) -> Option<ActionData> {
        let v = a.as_array()?.iter().map(|x| x.as_f64().map(|x| x as f32)).collect::<Option<Vec<f32>>>()?;
        Some(ActionData::continuous(&v))
    }
}

/// Replay every episode of `trace` from its initial state with its actions, through the
/// domain's [`Environment::step`] (so the action checks, the clip and the time limit are the
/// ones a run uses).
pub fn replay(trace: &Trace) -> Result<ReplayErrors, String> {
    match trace.env.as_str() {
        "CartPole-v1" => replay_on(CartPole::new(), trace),
        "Pendulum-v1" => replay_on(Pendulum::new(), trace),
        other => Err(format!("unknown environment {other:?} (CartPole-v1 or Pendulum-v1)")),
    }
}

fn replay_on<E: Traced>(mut env: E, trace: &Trace) -> Result<ReplayErrors, String> {
    let mut e = ReplayErrors::default();
    let mut obs = Observations::for_spec(env.spec());
    let mut out = Outcome::default();
    let f64s = |o: &Observations| o.agent(0).iter().map(|&v| v as f64).collect::<Vec<f64>>();
    for (k, ep) in trace.episodes.iter().enumerate() {
        env.start_at(&ep.initial_state, &mut obs).map_err(|m| format!("episode {k}: {m}"))?;
        e.obs = e.obs.max(max_diff(&ep.initial_obs, f64s(&obs)));
        for (t, a) in ep.actions.iter().enumerate() {
            let action =
                E::action_of(a).ok_or_else(|| format!("episode {k} step {t}: action {a} is not {}'s", trace.env))?;
            env.step(&[action], &mut obs, &mut out).map_err(|err| format!("episode {k} step {t}: {err}"))?;
            let row =
                |v: &Vec<Vec<f64>>| v.get(t).cloned().ok_or_else(|| format!("episode {k}: no record of step {t}"));
            e.state = e.state.max(max_diff(&row(&ep.states)?, env.exact_state().iter().copied()));
            e.obs = e.obs.max(max_diff(&row(&ep.obs)?, f64s(&obs)));
            e.reward = e.reward.max((ep.rewards[t] - out.rewards[0]).abs());
            if out.terminated[0] != ep.terminated[t] || out.truncated != ep.truncated[t] {
                e.flag_mismatches += 1;
            }
            e.steps += 1;
        }
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use maal_shared::seeding::env_rng;

    fn fixture(name: &str) -> Trace {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/control").join(name);
        Trace::from_file(&p).unwrap()
    }

    /// Gymnasium's own trajectories, replayed: the state and reward bit for bit, the
    /// observation bit for bit (it is the state rounded to f32), every flag the same.
    #[test]
    fn cartpole_and_pendulum_replay_gymnasiums_traces_bit_for_bit() {
        for (name, steps) in [("cartpole.json", 1562), ("pendulum.json", 800)] {
            let e = replay(&fixture(name)).unwrap();
            assert_eq!(e, ReplayErrors { steps, ..Default::default() }, "{name}");
        }
    }

    #[test]
    fn python_modulo_and_angle_normalize() {
        assert_eq!(py_mod(-1.0, 3.0), 2.0);
        assert_eq!(py_mod(4.0, 3.0), 1.0);
        assert!((angle_normalize(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((angle_normalize(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
    }

    #[test]
    fn bad_actions_are_refused_and_time_runs_out() {
        let mut c = CartPole::new();
        let mut obs = Observations::for_spec(c.spec());
        let mut out = Outcome::default();
        c.reset(&mut env_rng(0), &mut obs);
        assert!(obs.agent(0).iter().all(|v| v.abs() < 0.05));
        for bad in [ActionData::discrete(2), ActionData::continuous(&[1.0]), ActionData::NONE] {
            assert!(matches!(c.step(&[bad], &mut obs, &mut out), Err(EnvError::BadAction { .. })), "{bad:?}");
        }
        // a balancing push keeps the pole up to the limit
        let mut t = 0;
        loop {
            let [_, _, th, thd] = c.state;
            c.step(&[ActionData::discrete((th + 0.5 * thd > 0.0) as usize)], &mut obs, &mut out).unwrap();
            t += 1;
            if out.done(1) {
                break;
            }
        }
        assert_eq!((t, out.truncated, out.terminated[0], out.success), (500, true, false, true));
        // a fall on the last step is both terminated and truncated, as under Gymnasium's TimeLimit
        c.reset(&mut env_rng(0), &mut obs);
        for _ in 0..499 {
            let [_, _, th, thd] = c.state;
            c.step(&[ActionData::discrete((th + 0.5 * thd > 0.0) as usize)], &mut obs, &mut out).unwrap();
        }
        c.state[2] = 0.3;
        c.step(&[ActionData::discrete(1)], &mut obs, &mut out).unwrap();
        assert_eq!((out.truncated, out.terminated[0], out.success), (true, true, false));
        assert!(matches!(c.step(&[ActionData::discrete(0)], &mut obs, &mut out), Err(EnvError::EpisodeOver)));

        let mut p = Pendulum::new();
        let mut obs = Observations::for_spec(p.spec());
        p.reset(&mut env_rng(1), &mut obs);
        assert!(p.step(&[ActionData::continuous(&[f32::NAN])], &mut obs, &mut out).is_err());
        assert!(p.step(&[ActionData::discrete(0)], &mut obs, &mut out).is_err());
        for t in 1..=200 {
            p.step(&[ActionData::continuous(&[5.0])], &mut obs, &mut out).unwrap();
            assert_eq!(out.truncated, t == 200);
            assert!(out.rewards[0] <= 0.0 && !out.terminated[0]);
        }
    }
}
