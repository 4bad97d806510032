//! The LSTM plan recognizer of the paper's Simple Navigation section:
//! `LSTM(o^k_t ⊙ a^j_t, ...) -> belief over the targets`, a softmax at every step, trained at
//! episode end on the revealed target with the cross-entropy of every prefix, in minibatches
//! of revealed episodes (hyperparameters: [`LstmConfig`], the `[lstm]` table).
//!
//! **Input.** The paper feeds observer `k`'s observation with agent `j`'s action. We feed the
//! part of `o^k` that concerns `j`, re-expressed around `j` and taken from the observation at
//! which `j` acted: for every landmark `g`, a few numbers of `j`'s move relative to it (the
//! caller's choice; Simple Navigation's are in `crate::domains::navigation`). These are numbers `k` has;
//! and `j` can compute the same numbers from its own observation, which is what the
//! `observer-model` estimate needs: `j` trains its own copy of the recognizer on its own
//! moves and revealed target, and reads its estimate `b^{j|k}` off that copy. The belief at
//! step 0 (no action seen yet) is uniform; step `t` sees the moves `1..=t`.
//!
//! **One LSTM per landmark, shared** (since issue 26). The same LSTM reads each landmark's
//! numbers as its own sequence, and a linear head turns its state into that landmark's score:
//! `logit_g = w . h^g_t + b`. So the recognizer treats the landmarks alike, whatever their
//! order, as the Boltzmann model does, and every revealed episode trains it on six sequences.
//! The first version, one LSTM over all landmarks' positions at once with a head per landmark,
//! had to learn which inputs belong to which output and stayed at chance (cross-entropy ln 6)
//! for 3,000 Simple Navigation episodes (docs/simple-navigation.md).
//!
//! **Belief.** `softmax(logit)` in `f32`, then in `f64` with every entry at least
//! `1e-6` and renormalised, so that the KL terms stay finite. Until `learning_starts` episodes
//! have been revealed the belief stays uniform (an untrained network's softmax would be noise
//! that the legibility reward chases).

use ndarray::Array2;
use rand::Rng;
use serde::{Deserialize, Serialize};

use maal_shared::belief::Belief;
use maal_shared::neural::LstmConfig;

use crate::nn::{clip_grad_norm, loss, Adam, Linear, Lstm, LstmState, Parameters, F};

/// The smallest probability a belief entry gets (before renormalising).
const MIN_PROB: f64 = 1e-6;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LstmError {
    #[error("LSTM recognizer loss is not finite ({loss}) at update {update}: the network diverged")]
    NonFinite { update: u64, loss: f64 },
    #[error("LSTM recognizer input of {got} values, it takes {expected}")]
    Shape { got: usize, expected: usize },
}

/// The recognizer: the shared LSTM, its score head, Adam, and the revealed episodes it trains
/// on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LstmRecognizer {
    pub config: LstmConfig,
    lstm: Lstm,
    head: Linear,
    lstm_opt: Adam,
    head_opt: Adam,
    n_goals: usize,
    /// Numbers per landmark and step (the LSTM's input width).
    features: usize,
    /// Revealed episodes: each a `(steps x inputs)` sequence and its target.
    episodes: Vec<(Vec<F>, usize)>,
    /// Where the next revealed episode goes once the buffer is full.
    next: usize,
    pub revealed: u64,
    pub updates: u64,
    pub last_loss: Option<f64>,
}

/// The running state of one episode: the LSTM's `(h, c)` per landmark and the inputs seen so
/// far.
#[derive(Debug, Clone)]
pub struct Track {
    h: Vec<F>,
    c: Vec<F>,
    scratch: Vec<F>,
    logits: Vec<F>,
    inputs: Vec<F>,
    steps: usize,
}

impl LstmRecognizer {
    /// A recognizer of `n_goals` landmarks reading `features` numbers per landmark and step.
    pub fn new<R: Rng + ?Sized>(features: usize, n_goals: usize, config: LstmConfig, rng: &mut R) -> Self {
        let lstm = Lstm::new(features, config.hidden, rng);
        let head = Linear::new(config.hidden, 1, rng);
        let lr = config.learning_rate as F;
        LstmRecognizer {
            lstm,
            head,
            lstm_opt: Adam::new(lr),
            head_opt: Adam::new(lr),
            n_goals,
            features,
            episodes: Vec::new(),
            next: 0,
            revealed: 0,
            updates: 0,
            last_loss: None,
            config,
        }
    }

    /// The numbers of one step: `features` for every landmark, landmark by landmark.
    pub fn inputs(&self) -> usize {
        self.features * self.n_goals
    }

    /// The networks' shapes by name (`lstm 4-64 per landmark x 6, head 64-1`), to refuse a
    /// checkpoint of another.
    pub fn shape(&self) -> String {
        format!(
            "lstm {}-{} per landmark x {}, head {}-{}",
            self.lstm.inputs(),
            self.lstm.hidden,
            self.n_goals,
            self.head.inputs(),
            self.head.outputs()
        )
    }

    /// A new episode's track (belief uniform until the first move).
    pub fn begin(&self) -> Track {
        let hd = self.config.hidden;
        Track {
            h: vec![0.0; hd * self.n_goals],
            c: vec![0.0; hd * self.n_goals],
            scratch: Vec::with_capacity(4 * hd),
            logits: vec![0.0; self.n_goals],
            inputs: Vec::new(),
            steps: 0,
        }
    }

    /// Take one move `x` (see the module docs) and return the belief after it.
    pub fn step(&self, track: &mut Track, x: &[F]) -> Result<Belief, LstmError> {
        if x.len() != self.inputs() {
            return Err(LstmError::Shape { got: x.len(), expected: self.inputs() });
        }
        track.inputs.extend_from_slice(x);
        track.steps += 1;
        if self.revealed < self.config.learning_starts {
            return Ok(Belief::uniform(self.n_goals));
        }
        let w = self.head.w.as_slice().expect("layout");
        let (hd, k) = (self.config.hidden, self.features);
        for (g, z) in track.logits.iter_mut().enumerate() {
            let (h, c) = (&mut track.h[g * hd..(g + 1) * hd], &mut track.c[g * hd..(g + 1) * hd]);
            self.lstm.step_one(&x[g * k..(g + 1) * k], h, c, &mut track.scratch);
            *z = self.head.b[0] + w.iter().zip(h.iter()).map(|(w, h)| w * h).sum::<F>();
        }
        Ok(belief_of(&track.logits))
    }

    /// The episode is over and its target revealed: keep it, and train on schedule.
    pub fn reveal<R: Rng + ?Sized>(&mut self, track: Track, goal: usize, rng: &mut R) -> Result<(), LstmError> {
        if track.steps == 0 {
            return Ok(());
        }
        let item = (track.inputs, goal);
        if self.episodes.len() < self.config.buffer_episodes {
            self.episodes.push(item);
        } else {
            self.episodes[self.next] = item;
        }
        self.next = (self.next + 1) % self.config.buffer_episodes.max(1);
        self.revealed += 1;
        if self.revealed >= self.config.learning_starts && self.revealed.is_multiple_of(self.config.train_every.max(1))
        {
            self.train(rng)?;
        }
        Ok(())
    }

    /// One minibatch of revealed episodes of one length (Simple Navigation's are all
    /// `max_steps` long; a batch takes the episodes of the first one drawn's length).
    fn train<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Result<(), LstmError> {
        let d = self.inputs();
        let picks: Vec<usize> =
            (0..self.config.batch_episodes).map(|_| rng.random_range(0..self.episodes.len())).collect();
        let steps = self.episodes[picks[0]].0.len() / d;
        let picks: Vec<usize> = picks.into_iter().filter(|&i| self.episodes[i].0.len() == steps * d).collect();
        let (b, ng) = (picks.len(), self.n_goals);
        // row `p * ng + g` of a step: landmark g's numbers in pick p (each episode's steps hold
        // the landmarks one after the other, so a step is `ng` rows of `features`)
        let xs: Vec<Array2<F>> = (0..steps)
            .map(|t| {
                let mut rows = Vec::with_capacity(b * d);
                for &k in &picks {
                    rows.extend_from_slice(&self.episodes[k].0[t * d..(t + 1) * d]);
                }
                Array2::from_shape_vec((b * ng, self.features), rows).expect("b ng x features")
            })
            .collect();
        let targets: Vec<Option<usize>> = picks.iter().map(|&i| Some(self.episodes[i].1)).collect();
        let cache = self.lstm.forward_seq(&xs, LstmState::zeros(b * ng, self.config.hidden));
        self.lstm.zero_grad();
        self.head.zero_grad();
        let mut total = 0.0;
        let mut g_out = Vec::with_capacity(steps);
        for h in &cache.outputs {
            let logits = self.head.forward(h).into_shape_with_order((b, ng)).expect("b x ng");
            let (l, g) = loss::cross_entropy(&logits, &targets);
            total += l;
            // the mean over the prefixes: each step's loss weighs 1 / steps
            let g = g.mapv(|v| v / steps as F).into_shape_with_order((b * ng, 1)).expect("b ng x 1");
            g_out.push(self.head.backward(h, &g));
        }
        let l = total / steps as f64;
        self.updates += 1;
        if !l.is_finite() {
            return Err(LstmError::NonFinite { update: self.updates, loss: l });
        }
        self.lstm.backward_seq_weights(&cache, &g_out);
        if self.config.max_grad_norm > 0.0 {
            let norm = self.config.max_grad_norm as F;
            let mut both = Both(&mut self.lstm, &mut self.head);
            clip_grad_norm(&mut both, norm);
        }
        self.lstm_opt.step(&mut self.lstm);
        self.head_opt.step(&mut self.head);
        self.last_loss = Some(l);
        Ok(())
    }
}

/// Two parameter sets clipped as one (the global norm covers the LSTM and its head).
struct Both<'a>(&'a mut Lstm, &'a mut Linear);

impl Parameters for Both<'_> {
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        self.0.visit(f);
        self.1.visit(f);
    }
    fn values(&self, f: &mut dyn FnMut(&[F])) {
        self.0.values(f);
        self.1.values(f);
    }
}

/// `softmax(logits)` as a belief, every entry at least [`MIN_PROB`], renormalised in `f64`.
fn belief_of(logits: &[F]) -> Belief {
    let m = logits.iter().fold(F::NEG_INFINITY, |a, &b| a.max(b));
    let e: Vec<f64> = logits.iter().map(|&z| ((z - m) as f64).exp()).collect();
    let s: f64 = e.iter().sum();
    let p: Vec<f64> = e.iter().map(|v| (v / s).max(MIN_PROB)).collect();
    let s: f64 = p.iter().sum();
    let p: Vec<f64> = p.iter().map(|v| v / s).collect();
    Belief::from_probs(&p).unwrap_or_else(|_| Belief::uniform(logits.len()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Two targets; the move points at the target (+x or -x) with noise: after training, the
    /// belief puts most mass on the true target within a few steps.
    #[test]
    fn learns_to_read_a_noisy_heading_and_is_a_function_of_its_seed() {
        let run = |seed: u64| {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let cfg = LstmConfig {
                hidden: 16,
                learning_starts: 20,
                train_every: 1,
                learning_rate: 1e-2,
                ..Default::default()
            };
            let mut r = LstmRecognizer::new(1, 2, cfg, &mut rng);
            let mut last = (0.0, 0.0);
            for e in 0..400 {
                let g = e % 2;
                let mut t = r.begin();
                let mut b = Belief::uniform(2);
                for _ in 0..8 {
                    let sign = if g == 0 { 1.0 } else { -1.0 };
                    // one number per target: the move's push towards it, with noise
                    let x =
                        [sign * 0.5 + rng.random_range(-1.0..1.0) as F, -sign * 0.5 + rng.random_range(-1.0..1.0) as F];
                    b = r.step(&mut t, &x).unwrap();
                }
                last = if g == 0 { (b.prob(0), last.1) } else { (last.0, b.prob(1)) };
                r.reveal(t, g, &mut rng).unwrap();
            }
            (r, last)
        };
        let (r, (p0, p1)) = run(3);
        assert!(r.updates > 300 && r.last_loss.unwrap() < 0.5, "{:?}", r.last_loss);
        assert!(p0 > 0.8 && p1 > 0.8, "belief in the true target after 8 moves: {p0}, {p1}");
        assert_eq!(bincode::serialize(&run(3).0).unwrap(), bincode::serialize(&r).unwrap());
        // a checkpoint round trip (gradients are not part of it)
        let bytes = bincode::serialize(&r).unwrap();
        let back: LstmRecognizer = bincode::deserialize(&bytes).unwrap();
        assert_eq!(bincode::serialize(&back).unwrap(), bytes);
        assert_eq!(r.step(&mut r.begin(), &[0.0]).unwrap_err(), LstmError::Shape { got: 1, expected: 2 });
        // the landmarks are read alike: swapping their numbers swaps the belief, exactly
        let (mut t, mut swapped) = (r.begin(), r.begin());
        let (mut b, mut c) = (Belief::uniform(2), Belief::uniform(2));
        for k in 0..5 {
            let x = [0.3 * k as F - 0.4, 0.2 - 0.1 * k as F];
            b = r.step(&mut t, &x).unwrap();
            c = r.step(&mut swapped, &[x[1], x[0]]).unwrap();
        }
        assert_eq!((b.prob(0), b.prob(1)), (c.prob(1), c.prob(0)));
        assert!(r.shape().contains("per landmark x 2"), "{}", r.shape());
    }

    #[test]
    fn beliefs_stay_finite_and_normalised() {
        let b = belief_of(&[100.0, -100.0, 0.0]);
        assert!((b.probs().iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(b.prob(1) > 0.0 && b.prob(0) > 0.99);
    }
}
