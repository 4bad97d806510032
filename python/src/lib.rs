//! # maal-py
//!
//! The Python side of the project's environments: one class, `RawEnv`, that owns a domain
//! built by `maal_env_server::domains::build` from a run's config (the same code a training run
//! steps, so a seed gives the same episodes here as under `maal train`). The PettingZoo
//! `ParallelEnv` around it, with the dicts and the spaces, is `maal_envs/__init__.py`.
//!
//! Bad input from Python is a Python exception, never a panic: a config the project refuses is
//! a `ValueError` with the project's message (naming the key), an action outside an agent's
//! space a `ValueError` naming the agent, an action of the wrong type a `TypeError`.

use std::path::Path;

use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;

use maal_env_server::domains;
use maal_env_server::domains::spread::SpreadEnv;
use maal_env_server::env::{Environment, Observations, Outcome};
use maal_shared::config::TrainConfig;
use maal_shared::seeding::{env_rng, Rng};
use maal_shared::spec::Space;
use maal_shared::wire::{ActionData, MAX_ACTION_DIM};

/// One step's results: every agent's observation, reward and `terminated`, then `truncated`
/// and `success` for the team.
type StepResult = (Vec<Vec<f32>>, Vec<f64>, Vec<bool>, bool, bool);

/// A domain, stepped from Python.
#[pyclass(unsendable)]
struct RawEnv {
    env: Box<dyn Environment + Send>,
    obs: Observations,
    out: Outcome,
    rng: Rng,
    actions: Vec<ActionData>,
    /// `reset` has run and the episode has not ended.
    running: bool,
}

impl RawEnv {
    fn observations(&self) -> Vec<Vec<f32>> {
        let spec = self.env.spec();
        (0..spec.n_agents()).map(|i| self.obs.agent(i)[..spec.agents[i].observation.dim()].to_vec()).collect()
    }

    fn action_of(&self, i: usize, a: &Bound<'_, PyAny>) -> PyResult<ActionData> {
        let agent = &self.env.spec().agents[i];
        match agent.action {
            Space::Discrete { n } => {
                let v: i64 = a.extract().map_err(|_| {
                    PyTypeError::new_err(format!(
                        "agent {i} ({}): a discrete action is an int in 0..{n}, got {}",
                        agent.name,
                        a.repr().map_or_else(|_| "?".into(), |r| r.to_string())
                    ))
                })?;
                if !(0..n as i64).contains(&v) {
                    return Err(PyValueError::new_err(format!(
                        "agent {i} ({}): action {v} is outside its action space ({})",
                        agent.name,
                        agent.action.describe()
                    )));
                }
                Ok(ActionData::discrete(v as usize))
            }
            Space::Box { shape, .. } => {
                let v: Vec<f32> = a.extract().map_err(|_| {
                    PyTypeError::new_err(format!(
                        "agent {i} ({}): a continuous action is a sequence of {shape} floats, got {}",
                        agent.name,
                        a.repr().map_or_else(|_| "?".into(), |r| r.to_string())
                    ))
                })?;
                if v.len() != shape || shape > MAX_ACTION_DIM {
                    return Err(PyValueError::new_err(format!(
                        "agent {i} ({}): a continuous action has {shape} values, got {}",
                        agent.name,
                        v.len()
                    )));
                }
                Ok(ActionData::continuous(&v))
            }
        }
    }
}

#[pymethods]
impl RawEnv {
    /// Build the domain that the config text (a run's TOML) names; `origin` names the text in
    /// errors.
    #[new]
    #[pyo3(signature = (config_toml, origin = "maal_envs config"))]
    fn new(config_toml: &str, origin: &str) -> PyResult<Self> {
        let config = TrainConfig::from_toml_text(config_toml, Path::new(origin))
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let env = domains::build(&config).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let obs = Observations::for_spec(env.spec());
        let n = env.spec().n_agents();
        Ok(RawEnv {
            env,
            obs,
            out: Outcome::default(),
            rng: env_rng(config.seed),
            actions: vec![ActionData::discrete(0); n],
            running: false,
        })
    }

    /// The domain's spec (agents, spaces, goals, who recognises whom) as JSON.
    fn spec_json(&self) -> PyResult<String> {
        serde_json::to_string(self.env.spec()).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// Start an episode: with a seed, from the environment generator a `maal` run of that seed
    /// uses (so episode k after `reset(seed=s)` is episode k of such a run); without one, the
    /// next episode of the current generator. Every agent's observation.
    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, seed: Option<u64>) -> Vec<Vec<f32>> {
        if let Some(s) = seed {
            self.rng = env_rng(s);
        }
        self.env.reset(&mut self.rng, &mut self.obs);
        self.out = Outcome::default();
        self.running = true;
        self.observations()
    }

    /// simple-spread only: start an episode with the agents and the landmarks at these
    /// positions, at rest, instead of drawing them (a PettingZoo trace's start); with a seed,
    /// the generator of later `reset`s is seeded first. Every agent's observation.
    #[pyo3(signature = (agents, landmarks, seed = None))]
    fn reset_at(
        &mut self,
        agents: Vec<[f64; 2]>,
        landmarks: Vec<[f64; 2]>,
        seed: Option<u64>,
    ) -> PyResult<Vec<Vec<f32>>> {
        let Some(spread) = self.env.as_mut().as_any_mut().downcast_mut::<SpreadEnv>() else {
            return Err(PyValueError::new_err("reset with positions: only simple-spread starts from given positions"));
        };
        spread.reset_at(&agents, &landmarks, &mut self.obs).map_err(PyValueError::new_err)?;
        if let Some(s) = seed {
            self.rng = env_rng(s);
        }
        self.out = Outcome::default();
        self.running = true;
        Ok(self.observations())
    }

    /// Apply one action per agent (in spec order: an int for a discrete space, a sequence of
    /// floats for a box): `(observations, rewards, terminated, truncated, success)`.
    fn step(&mut self, actions: Vec<Bound<'_, PyAny>>) -> PyResult<StepResult> {
        if !self.running {
            return Err(PyRuntimeError::new_err("step() before reset() or after the episode ended: call reset()"));
        }
        let n = self.env.spec().n_agents();
        if actions.len() != n {
            return Err(PyValueError::new_err(format!("expected {n} actions (one per agent), got {}", actions.len())));
        }
        for (i, a) in actions.iter().enumerate() {
            self.actions[i] = self.action_of(i, a)?;
        }
        self.env.step(&self.actions, &mut self.obs, &mut self.out).map_err(|e| PyValueError::new_err(e.to_string()))?;
        if self.out.done(n) {
            self.running = false;
        }
        Ok((
            self.observations(),
            self.out.rewards[..n].to_vec(),
            self.out.terminated[..n].to_vec(),
            self.out.truncated,
            self.out.success,
        ))
    }

    /// The global state a centralized trainer sees (the domain's layout).
    fn state(&self) -> Vec<f32> {
        let mut s = Vec::new();
        self.env.state(&mut s);
        s
    }

    /// The goal agent `i` is told (the leader's private goal), or `None`.
    fn private_goal(&self, i: usize) -> Option<usize> {
        self.env.private_goal(i)
    }

    /// The goal agent `i`'s behaviour is recognised as (revealed at the episode's end in a
    /// training run), or `None`.
    fn true_goal(&self, i: usize) -> Option<usize> {
        self.env.true_goal(i)
    }
}

#[pymodule]
fn _maal(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RawEnv>()?;
    Ok(())
}
