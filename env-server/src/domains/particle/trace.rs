//! PettingZoo traces of `simple_spread` and their replay (`maal particle replay`).
//!
//! A trace (written by `tools/make_particle_traces.py` from PettingZoo 1.24.3) gives the initial
//! positions, the landmarks (some may be obstacles: `landmark_collide`), and for every step the
//! joint action and what PettingZoo computed after it: positions, velocities, rewards and
//! (optionally) agent 0's observation. The replay runs the same actions through [`World`] and
//! [`SimpleSpread`] and reports the largest absolute error of each quantity. Unknown keys are
//! ignored; a malformed trace is an error naming the JSON path (`steps[3].acts.agent_1`).

use std::path::Path;

use serde_json::Value;

use super::spread::SimpleSpread;
use super::{continuous_control, discrete_control, Body, Physics, World};

/// Tolerances of the replay: states and rewards are `f64`, observations `f32`.
pub const STATE_TOLERANCE: f64 = 1e-9;
pub const OBS_TOLERANCE: f64 = 1e-6;

#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    #[error("cannot read trace {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}: not JSON: {message}")]
    Json { path: String, message: String },
    #[error("{file}: {at}: {message}")]
    Invalid { file: String, at: String, message: String },
}

/// One joint action of a trace.
#[derive(Debug, Clone, PartialEq)]
pub enum TraceAction {
    Discrete(usize),
    Continuous([f32; 5]),
}

#[derive(Debug, Clone, PartialEq)]
pub struct TraceStep {
    pub acts: Vec<TraceAction>,
    pub pos: Vec<[f64; 2]>,
    pub vel: Vec<[f64; 2]>,
    pub rew: Vec<f64>,
    pub obs_agent_0: Option<Vec<f64>>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    pub continuous: bool,
    pub agents0: Vec<[f64; 2]>,
    pub landmarks: Vec<[f64; 2]>,
    pub agent_size: f64,
    pub landmark_sizes: Vec<f64>,
    pub landmark_collide: Vec<bool>,
    pub steps: Vec<TraceStep>,
}

/// Reads JSON values with the path of every value kept for errors.
struct Reader<'a> {
    file: &'a str,
}

impl Reader<'_> {
    fn err(&self, at: &str, message: impl Into<String>) -> TraceError {
        TraceError::Invalid { file: self.file.into(), at: at.into(), message: message.into() }
    }

    fn field<'v>(&self, v: &'v Value, at: &str, key: &str) -> Result<&'v Value, TraceError> {
        v.get(key).ok_or_else(|| self.err(&join(at, key), "missing"))
    }

    fn number(&self, v: &Value, at: &str) -> Result<f64, TraceError> {
        v.as_f64().filter(|x| x.is_finite()).ok_or_else(|| self.err(at, format!("expected a number, got {v}")))
    }

    fn array<'v>(&self, v: &'v Value, at: &str) -> Result<&'v Vec<Value>, TraceError> {
        v.as_array().ok_or_else(|| self.err(at, format!("expected an array, got {}", kind(v))))
    }

    fn point(&self, v: &Value, at: &str) -> Result<[f64; 2], TraceError> {
        let a = self.array(v, at)?;
        if a.len() != 2 {
            return Err(self.err(at, format!("expected [x, y], got {} numbers", a.len())));
        }
        Ok([self.number(&a[0], &format!("{at}[0]"))?, self.number(&a[1], &format!("{at}[1]"))?])
    }

    fn points(&self, v: &Value, at: &str, n: Option<usize>) -> Result<Vec<[f64; 2]>, TraceError> {
        let a = self.array(v, at)?;
        if let Some(n) = n {
            if a.len() != n {
                return Err(self.err(at, format!("expected {n} points (one per agent), got {}", a.len())));
            }
        }
        a.iter().enumerate().map(|(i, p)| self.point(p, &format!("{at}[{i}]"))).collect()
    }

    /// `{"agent_0": x, ...}` for `n` agents.
    fn per_agent<'v>(&self, v: &'v Value, at: &str, n: usize) -> Result<Vec<(&'v Value, String)>, TraceError> {
        let o = v.as_object().ok_or_else(|| self.err(at, format!("expected an object, got {}", kind(v))))?;
        (0..n)
            .map(|i| {
                let key = format!("agent_{i}");
                let at = join(at, &key);
                o.get(&key).map(|x| (x, at.clone())).ok_or_else(|| self.err(&at, "missing"))
            })
            .collect()
    }
}

fn join(at: &str, key: &str) -> String {
    if at.is_empty() {
        key.into()
    } else {
        format!("{at}.{key}")
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

impl Trace {
    pub fn from_file(path: &Path) -> Result<Self, TraceError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| TraceError::Read { path: name.clone(), source })?;
        Self::parse(&text, &name)
    }

    /// Parse a trace; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, TraceError> {
        let root: Value =
            serde_json::from_str(text).map_err(|e| TraceError::Json { path: file.into(), message: e.to_string() })?;
        let r = Reader { file };
        if !root.is_object() {
            return Err(r.err("(top level)", format!("expected an object, got {}", kind(&root))));
        }
        let continuous = match root.get("continuous") {
            None => false,
            Some(v) => v.as_bool().ok_or_else(|| r.err("continuous", format!("expected a boolean, got {v}")))?,
        };
        let agents0 = r.points(r.field(&root, "", "agents0")?, "agents0", None)?;
        if agents0.is_empty() {
            return Err(r.err("agents0", "no agents"));
        }
        let n = agents0.len();
        let landmarks = r.points(r.field(&root, "", "landmarks")?, "landmarks", None)?;
        let opt_number = |key: &str, default: f64| -> Result<f64, TraceError> {
            match root.get(key) {
                None => Ok(default),
                Some(v) => {
                    let x = r.number(v, key)?;
                    if x > 0.0 {
                        Ok(x)
                    } else {
                        Err(r.err(key, format!("a radius must be positive, got {x}")))
                    }
                }
            }
        };
        let agent_size = opt_number("agent_size", 0.15)?;
        let landmark_size = opt_number("landmark_size", 0.05)?;
        let landmark_sizes = match root.get("landmark_sizes") {
            None => vec![landmark_size; landmarks.len()],
            Some(v) => {
                let a = r.array(v, "landmark_sizes")?;
                if a.len() != landmarks.len() {
                    return Err(r.err("landmark_sizes", format!("{} sizes for {} landmarks", a.len(), landmarks.len())));
                }
                a.iter()
                    .enumerate()
                    .map(|(i, x)| {
                        let at = format!("landmark_sizes[{i}]");
                        let s = r.number(x, &at)?;
                        if s > 0.0 {
                            Ok(s)
                        } else {
                            Err(r.err(&at, format!("a radius must be positive, got {s}")))
                        }
                    })
                    .collect::<Result<_, _>>()?
            }
        };
        let landmark_collide = match root.get("landmark_collide") {
            None => vec![false; landmarks.len()],
            Some(v) => {
                let a = r.array(v, "landmark_collide")?;
                if a.len() != landmarks.len() {
                    return Err(
                        r.err("landmark_collide", format!("{} flags for {} landmarks", a.len(), landmarks.len()))
                    );
                }
                a.iter()
                    .enumerate()
                    .map(|(i, x)| {
                        x.as_bool().ok_or_else(|| {
                            r.err(&format!("landmark_collide[{i}]"), format!("expected a boolean, got {x}"))
                        })
                    })
                    .collect::<Result<_, _>>()?
            }
        };
        let steps_v = r.array(r.field(&root, "", "steps")?, "steps")?;
        let mut steps = Vec::with_capacity(steps_v.len());
        for (t, s) in steps_v.iter().enumerate() {
            let at = format!("steps[{t}]");
            let acts = r
                .per_agent(r.field(s, &at, "acts")?, &join(&at, "acts"), n)?
                .into_iter()
                .map(|(v, at)| parse_action(&r, v, &at, continuous))
                .collect::<Result<_, _>>()?;
            let pos = r.points(r.field(s, &at, "pos")?, &join(&at, "pos"), Some(n))?;
            let vel = r.points(r.field(s, &at, "vel")?, &join(&at, "vel"), Some(n))?;
            let rew = r
                .per_agent(r.field(s, &at, "rew")?, &join(&at, "rew"), n)?
                .into_iter()
                .map(|(v, at)| r.number(v, &at))
                .collect::<Result<_, _>>()?;
            let obs_agent_0 = match s.get("obs_agent_0") {
                None => None,
                Some(v) => {
                    let oat = join(&at, "obs_agent_0");
                    Some(
                        r.array(v, &oat)?
                            .iter()
                            .enumerate()
                            .map(|(i, x)| r.number(x, &format!("{oat}[{i}]")))
                            .collect::<Result<_, _>>()?,
                    )
                }
            };
            steps.push(TraceStep { acts, pos, vel, rew, obs_agent_0 });
        }
        Ok(Trace { continuous, agents0, landmarks, agent_size, landmark_sizes, landmark_collide, steps })
    }

    /// The world at the trace's start (velocities 0).
    pub fn world(&self) -> World {
        let agents = self.agents0.iter().map(|&p| Body::agent(p, self.agent_size)).collect();
        let landmarks = self
            .landmarks
            .iter()
            .zip(&self.landmark_sizes)
            .zip(&self.landmark_collide)
            .map(|((&p, &s), &c)| Body::landmark(p, s, c))
            .collect();
        World::new(Physics::default(), agents, landmarks)
    }
}

fn parse_action(r: &Reader, v: &Value, at: &str, continuous: bool) -> Result<TraceAction, TraceError> {
    if continuous {
        let a = r.array(v, at)?;
        if a.len() != 5 {
            return Err(r.err(at, format!("a continuous MPE action has 5 numbers, got {}", a.len())));
        }
        let mut out = [0f32; 5];
        for (k, x) in a.iter().enumerate() {
            let at = format!("{at}[{k}]");
            let x = r.number(x, &at)?;
            if !(0.0..=1.0).contains(&x) {
                return Err(r.err(&at, format!("outside [0, 1]: {x}")));
            }
            out[k] = x as f32;
        }
        Ok(TraceAction::Continuous(out))
    } else {
        match v.as_u64() {
            Some(a) if a < 5 => Ok(TraceAction::Discrete(a as usize)),
            _ => Err(r.err(at, format!("expected a discrete action 0..4, got {v}"))),
        }
    }
}

/// The largest absolute errors of a replay.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReplayErrors {
    pub steps: usize,
    pub pos: f64,
    pub vel: f64,
    pub rew: f64,
    /// `None` when the trace has no observations.
    pub obs: Option<f64>,
}

impl ReplayErrors {
    /// Whether every error is within [`STATE_TOLERANCE`] (observations: [`OBS_TOLERANCE`]).
    pub fn within_tolerance(&self) -> bool {
        self.pos <= STATE_TOLERANCE
            && self.vel <= STATE_TOLERANCE
            && self.rew <= STATE_TOLERANCE
            && self.obs.is_none_or(|o| o <= OBS_TOLERANCE)
    }
}

/// Run the trace's actions through the particle world and `simple_spread`'s reward and
/// observation; NaN anywhere counts as an infinite error.
pub fn replay(trace: &Trace) -> ReplayErrors {
    let mut env = SimpleSpread::from_world(trace.world());
    let n = trace.agents0.len();
    let mut controls = vec![[0.0; 2]; n];
    let mut rewards = vec![0.0; n];
    let mut obs = vec![0f32; env.obs_len()];
    let mut e = ReplayErrors { steps: trace.steps.len(), ..Default::default() };
    let worst = |acc: &mut f64, a: f64, b: f64| {
        let d = (a - b).abs();
        *acc = if d.is_nan() { f64::INFINITY } else { acc.max(d) };
    };
    for step in &trace.steps {
        for (c, a) in controls.iter_mut().zip(&step.acts) {
            *c = match a {
                TraceAction::Discrete(k) => discrete_control(*k).expect("checked when parsed"),
                TraceAction::Continuous(v) => continuous_control(v),
            };
        }
        env.world.step(&controls);
        env.rewards(&mut rewards);
        for (i, (b, r)) in env.world.agents().iter().zip(&rewards).enumerate() {
            for d in 0..2 {
                worst(&mut e.pos, b.pos[d], step.pos[i][d]);
                worst(&mut e.vel, b.vel[d], step.vel[i][d]);
            }
            worst(&mut e.rew, *r, step.rew[i]);
        }
        if let Some(want) = &step.obs_agent_0 {
            env.observation(0, &mut obs);
            let acc = e.obs.get_or_insert(0.0);
            if want.len() != obs.len() {
                *acc = f64::INFINITY;
            } else {
                for (g, w) in obs.iter().zip(want) {
                    worst(acc, *g as f64, *w);
                }
            }
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/particle").join(name)
    }

    /// Every committed PettingZoo trace replays within the tolerances.
    #[test]
    fn pettingzoo_traces_replay_exactly() {
        let mut names: Vec<_> = std::fs::read_dir(fixture(""))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n.ends_with(".json"))
            .collect();
        names.sort();
        assert!(names.len() >= 4, "{names:?}");
        let mut kinds = (false, false, false);
        for name in &names {
            let t = Trace::from_file(&fixture(name)).unwrap();
            assert!(t.steps.len() >= 20, "{name}");
            kinds.0 |= t.continuous;
            kinds.1 |= !t.continuous;
            kinds.2 |= t.landmark_collide.iter().any(|&c| c);
            let e = replay(&t);
            assert!(e.within_tolerance(), "{name}: {e:?}");
            assert!(e.obs.is_some(), "{name} has no observations");
        }
        assert_eq!(kinds, (true, true, true), "traces need discrete, continuous and obstacle cases");
    }

    /// The replay notices a wrong physics constant (the check is not vacuous).
    #[test]
    fn a_changed_constant_is_caught() {
        let t = Trace::from_file(&fixture("crowded_discrete.json")).unwrap();
        let mut bent = t.clone();
        bent.agent_size = 0.151;
        assert!(!replay(&bent).within_tolerance());
        let mut bent = t.clone();
        bent.steps[3].rew[1] += 1e-6;
        let e = replay(&bent);
        assert!(e.rew > 9e-7 && e.pos <= STATE_TOLERANCE, "{e:?}");
    }

    #[test]
    fn malformed_traces_name_the_json_path() {
        let ok = r#"{"agents0": [[0, 0], [0.5, 0]], "landmarks": [[1, 1]], "steps": [
            {"acts": {"agent_0": 1, "agent_1": 2}, "pos": [[0, 0], [0.5, 0]], "vel": [[0, 0], [0, 0]],
             "rew": {"agent_0": 0, "agent_1": 0}, "extra": 1}]}"#;
        assert!(Trace::parse(ok, "t.json").is_ok());
        let cases = [
            (
                ok.replace(r#""agent_1": 2"#, r#""agent_1": 7"#),
                "t.json: steps[0].acts.agent_1: expected a discrete action",
            ),
            (ok.replace(r#""agent_1": 2}"#, r#""agent_9": 2}"#), "t.json: steps[0].acts.agent_1: missing"),
            (
                ok.replace(r#""pos": [[0, 0], [0.5, 0]]"#, r#""pos": [[0, 0]]"#),
                "t.json: steps[0].pos: expected 2 points",
            ),
            (
                ok.replace(r#""agent_0": 0, "agent_1": 0"#, r#""agent_0": "x", "agent_1": 0"#),
                "t.json: steps[0].rew.agent_0: expected a number",
            ),
            (ok.replace(r#""landmarks": [[1, 1]]"#, r#""landmarks": [[1]]"#), "t.json: landmarks[0]: expected [x, y]"),
            (ok.replace(r#""agents0""#, r#""agents""#), "t.json: agents0: missing"),
            (
                ok.replace(r#"{"agents0""#, r#"{"landmark_sizes": [-1], "agents0""#),
                "t.json: landmark_sizes[0]: a radius must be positive",
            ),
        ];
        for (text, want) in cases {
            let e = Trace::parse(&text, "t.json").unwrap_err().to_string();
            assert!(e.starts_with(want), "{e}\n  wanted {want}");
        }
        let e = Trace::parse("{", "t.json").unwrap_err().to_string();
        assert!(e.starts_with("t.json: not JSON"), "{e}");
    }
}
