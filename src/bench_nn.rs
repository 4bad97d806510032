//! `maal bench nn`: our `nn` layers against PyTorch on the work the learners do, measured in the
//! same command (PyTorch when `MAAL_PYTHON`, default `python3`, can import torch; "skipped"
//! otherwise). Both sides run one thread; five rounds of each, taken in turn, and the medians
//! compared (this machine's speed drifts by 2x between runs).
//! - a DQN update: a 2x64 MLP (ReLU) on a batch of 64, the target network's forward, Huber
//!   loss on the taken actions, backward, Adam;
//! - an LSTM(64) step of the recognizer: 25 steps, batch 32, a linear head with softmax
//!   cross-entropy at every step, BPTT, Adam.
//!
//! Then two lines of our layers alone: the sparse one-hot first layer of a maze baseline against
//! the dense product, and QMIX's four hypernetworks on one batch of one-hot states with its
//! nonzeros found once ([`Batch`]) against a scan per product.

use crate::bench::median;
use std::fmt::Write as _;
use std::time::Instant;

use anyhow::{Context, Result};
use ndarray::{Array2, Axis};
use rand::{Rng, SeedableRng};

use maal_agents::nn::{loss, Activation, Adam, Batch, Linear, Lstm, LstmState, Mlp, Parameters, F};

const OBS: usize = 32;
const ACTIONS: usize = 5;
const BATCH: usize = 64;
const SEQ: usize = 25;
const SEQ_BATCH: usize = 32;
const SEQ_IN: usize = 16;
const HIDDEN: usize = 64;
const GOALS: usize = 6;

fn random(rng: &mut rand_pcg::Pcg64, r: usize, c: usize) -> Array2<F> {
    Array2::from_shape_simple_fn((r, c), || rng.random_range(-1.0..1.0))
}

/// Seconds per DQN update, over `n` updates.
fn dqn_updates(n: u32) -> f64 {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let mut q = Mlp::new(&[OBS, 64, 64, ACTIONS], Activation::Relu, Activation::Identity, &mut rng);
    let target = q.clone();
    let mut opt = Adam::new(2.5e-4);
    let (obs, next) = (random(&mut rng, BATCH, OBS), random(&mut rng, BATCH, OBS));
    let actions: Vec<usize> = (0..BATCH).map(|_| rng.random_range(0..ACTIONS)).collect();
    let rewards: Vec<F> = (0..BATCH).map(|_| rng.random_range(-1.0..1.0)).collect();
    let t0 = Instant::now();
    for _ in 0..n {
        let next_q = target.forward(&next);
        let c = q.forward_cached(&obs);
        // the TD target on the taken action, the other entries their own prediction (no gradient)
        let mut goal = c.out.clone();
        for (b, row) in next_q.axis_iter(Axis(0)).enumerate() {
            let best = row.fold(F::NEG_INFINITY, |m, &x| m.max(x));
            goal[[b, actions[b]]] = rewards[b] + 0.99 * best;
        }
        let (_, g) = loss::huber(&c.out, &goal);
        q.zero_grad();
        q.backward(&c, &g);
        opt.step(&mut q);
    }
    std::hint::black_box(&q);
    t0.elapsed().as_secs_f64() / n as f64
}

/// Seconds per LSTM recognizer step, over `n` steps.
fn lstm_steps(n: u32) -> f64 {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(2);
    let mut lstm = Lstm::new(SEQ_IN, HIDDEN, &mut rng);
    let mut head = Linear::new(HIDDEN, GOALS, &mut rng);
    let (mut opt_l, mut opt_h) = (Adam::new(1e-3), Adam::new(1e-3));
    let xs: Vec<Array2<F>> = (0..SEQ).map(|_| random(&mut rng, SEQ_BATCH, SEQ_IN)).collect();
    let targets: Vec<Option<usize>> = (0..SEQ_BATCH).map(|_| Some(rng.random_range(0..GOALS))).collect();
    let all_targets: Vec<Option<usize>> = (0..SEQ).flat_map(|_| targets.iter().copied()).collect();
    let t0 = Instant::now();
    for _ in 0..n {
        lstm.zero_grad();
        head.zero_grad();
        let cache = lstm.forward_seq(&xs, LstmState::zeros(SEQ_BATCH, HIDDEN));
        // the head over every step at once, as PyTorch's line does
        let views: Vec<_> = cache.outputs.iter().map(|h| h.view()).collect();
        let h_all = ndarray::concatenate(Axis(0), &views).expect("one batch size");
        let logits = head.forward(&h_all);
        let (_, g) = loss::cross_entropy(&logits, &all_targets);
        let g_h = head.backward(&h_all, &g);
        let g_out: Vec<Array2<F>> =
            (0..SEQ).map(|t| g_h.slice(ndarray::s![t * SEQ_BATCH..(t + 1) * SEQ_BATCH, ..]).to_owned()).collect();
        lstm.backward_seq_weights(&cache, &g_out);
        opt_l.step(&mut lstm);
        opt_h.step(&mut head);
    }
    std::hint::black_box(&lstm);
    t0.elapsed().as_secs_f64() / n as f64
}

const TORCH_BENCH: &str = r#"
import sys, time, torch
torch.set_num_threads(1)
torch.manual_seed(0)
n_dqn, n_lstm = int(sys.argv[1]), int(sys.argv[2])
OBS, A, B = 32, 5, 64
q = torch.nn.Sequential(torch.nn.Linear(OBS, 64), torch.nn.ReLU(), torch.nn.Linear(64, 64), torch.nn.ReLU(), torch.nn.Linear(64, A))
tq = torch.nn.Sequential(torch.nn.Linear(OBS, 64), torch.nn.ReLU(), torch.nn.Linear(64, 64), torch.nn.ReLU(), torch.nn.Linear(64, A))
opt = torch.optim.Adam(q.parameters(), lr=2.5e-4)
obs, nxt = torch.rand(B, OBS) * 2 - 1, torch.rand(B, OBS) * 2 - 1
acts, rew = torch.randint(0, A, (B,)), torch.rand(B) * 2 - 1
def dqn():
    with torch.no_grad():
        target = rew + 0.99 * tq(nxt).max(1).values
    pred = q(obs).gather(1, acts.unsqueeze(1)).squeeze(1)
    loss = torch.nn.functional.huber_loss(pred, target)
    opt.zero_grad(); loss.backward(); opt.step()
lstm, head = torch.nn.LSTM(16, 64), torch.nn.Linear(64, 6)
opt2 = torch.optim.Adam(list(lstm.parameters()) + list(head.parameters()), lr=1e-3)
xs, ys = torch.rand(25, 32, 16) * 2 - 1, torch.randint(0, 6, (32,))
def rec():
    out, _ = lstm(xs)
    logits = head(out)
    loss = torch.nn.functional.cross_entropy(logits.reshape(-1, 6), ys.repeat(25))
    opt2.zero_grad(); loss.backward(); opt2.step()
for _ in range(20): dqn()
for _ in range(3): rec()
print("ready", flush=True)
# one round per line on stdin, so that the caller interleaves its own rounds with ours
for line in sys.stdin:
    t0 = time.perf_counter()
    for _ in range(n_dqn): dqn()
    t_dqn = (time.perf_counter() - t0) / n_dqn
    t0 = time.perf_counter()
    for _ in range(n_lstm): rec()
    print(t_dqn, (time.perf_counter() - t0) / n_lstm, flush=True)
"#;

/// PyTorch in a child process that times one round per line it reads.
struct Torch {
    child: std::process::Child,
    out: std::io::BufReader<std::process::ChildStdout>,
    python: String,
}

impl Torch {
    /// Start it, or say why it could not start.
    fn start(n_dqn: u32, n_lstm: u32) -> std::result::Result<Torch, String> {
        use std::io::BufRead as _;
        use std::process::{Command, Stdio};
        let python = std::env::var("MAAL_PYTHON").unwrap_or_else(|_| "python3".into());
        let mut child = Command::new(&python)
            .args(["-c", TORCH_BENCH, &n_dqn.to_string(), &n_lstm.to_string()])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("{python} not found ({e})"))?;
        let mut out = std::io::BufReader::new(child.stdout.take().expect("piped"));
        let mut line = String::new();
        let _ = out.read_line(&mut line);
        if line.trim() != "ready" {
            let _ = child.kill();
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut e, &mut err);
            }
            let _ = child.wait();
            return Err(format!("{python}: {}", err.lines().last().unwrap_or("failed to start")));
        }
        Ok(Torch { child, out, python })
    }

    /// PyTorch's seconds per DQN update and per LSTM step, over one round.
    fn round(&mut self) -> std::result::Result<(f64, f64), String> {
        use std::io::{BufRead as _, Write as _};
        let stdin = self.child.stdin.as_mut().expect("piped");
        writeln!(stdin, "go").and_then(|_| stdin.flush()).map_err(|e| format!("{}: {e}", self.python))?;
        let mut text = String::new();
        self.out.read_line(&mut text).map_err(|e| format!("{}: {e}", self.python))?;
        let v: Vec<f64> = text.split_whitespace().filter_map(|x| x.parse().ok()).collect();
        match v[..] {
            [a, b] => Ok((a, b)),
            _ => Err(format!("{}: bad output {text:?}", self.python)),
        }
    }
}

impl Drop for Torch {
    fn drop(&mut self) {
        drop(self.child.stdin.take());
        let _ = self.child.wait();
    }
}

/// A maze baseline's first layer: a batch of 32 episodes x 2 agents x about 50 steps of
/// one-hot inputs (2 cells of 100, a goal of 4, an agent id of 2), forward and the weight
/// gradient. Returns seconds per pass of our layer (its sparse product) and of the dense
/// products (`ndarray`'s matrix multiply) on the same data.
fn one_hot_layer(n: u32) -> (f64, f64) {
    const ROWS: usize = 3200;
    const CELLS: usize = 100;
    let inputs = 2 * CELLS + 4 + 2;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    let mut layer = Linear::new(inputs, HIDDEN, &mut rng);
    let mut x = Array2::<F>::zeros((ROWS, inputs));
    for (r, mut row) in x.rows_mut().into_iter().enumerate() {
        row[rng.random_range(0..CELLS)] = 1.0;
        row[CELLS + rng.random_range(0..CELLS)] = 1.0;
        row[2 * CELLS + rng.random_range(0..4)] = 1.0;
        row[2 * CELLS + 4 + r % 2] = 1.0;
    }
    let gy = random(&mut rng, ROWS, HIDDEN);
    let t0 = Instant::now();
    for _ in 0..n {
        std::hint::black_box(layer.forward(&x));
        layer.backward_params(&x, &gy);
    }
    let sparse = t0.elapsed().as_secs_f64() / n as f64;
    let mut gw = Array2::<F>::zeros(layer.w.raw_dim());
    let t0 = Instant::now();
    for _ in 0..n {
        let mut y = x.dot(&layer.w.t());
        y += &layer.b;
        std::hint::black_box(y);
        ndarray::linalg::general_mat_mul(1.0, &gy.t(), &x, 1.0, &mut gw);
    }
    (sparse, t0.elapsed().as_secs_f64() / n as f64)
}

/// QMIX's four hypernetwork first layers on one batch of one-hot maze states (1600 rows, the
/// 2-cell state of 206), forward and the weight gradient: one [`Batch`], its nonzeros found
/// once (what the mixer does), against a scan of the matrix in every product and gradient.
/// Returns seconds per pass of each; fails if their gradients differ.
fn shared_batch(n: u32) -> Result<(f64, f64)> {
    const ROWS: usize = 1600;
    const CELLS: usize = 100;
    let inputs = 2 * CELLS + 4 + 2;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let layers: Vec<Linear> = [64, 32, 64, 32].iter().map(|&o| Linear::new(inputs, o, &mut rng)).collect();
    let mut x = Array2::<F>::zeros((ROWS, inputs));
    for mut row in x.rows_mut() {
        row[rng.random_range(0..CELLS)] = 1.0;
        row[CELLS + rng.random_range(0..CELLS)] = 1.0;
        row[2 * CELLS + rng.random_range(0..4)] = 1.0;
    }
    let gys: Vec<Array2<F>> = layers.iter().map(|l| random(&mut rng, ROWS, l.outputs())).collect();
    let (mut shared, mut apart) = (layers.clone(), layers);
    let t0 = Instant::now();
    for _ in 0..n {
        let b = Batch::new(std::sync::Arc::new(x.clone()));
        for (l, gy) in shared.iter_mut().zip(&gys) {
            std::hint::black_box(l.forward_batch(&b));
            l.backward_params_batch(&b, gy);
        }
    }
    let one = t0.elapsed().as_secs_f64() / n as f64;
    let t0 = Instant::now();
    for _ in 0..n {
        let x = x.clone();
        for (l, gy) in apart.iter_mut().zip(&gys) {
            std::hint::black_box(l.forward(&x));
            l.backward_params(&x, gy);
        }
    }
    let each = t0.elapsed().as_secs_f64() / n as f64;
    if shared.iter().zip(&apart).any(|(a, b)| a.gw != b.gw || a.gb != b.gb) {
        anyhow::bail!("the shared batch's gradients differ from the per-layer ones");
    }
    Ok((one, each))
}

/// Rounds of each side, interleaved (the machine's speed drifts between runs).
const ROUNDS: usize = 5;

/// The speed-up of each interleaved round (`theirs[i] / ours[i]`): its smallest, median and
/// largest, so a reader sees how stable the median is.
pub fn round_speedups(ours: &[f64], theirs: &[f64]) -> (f64, f64, f64) {
    let r: Vec<f64> = ours.iter().zip(theirs).map(|(o, t)| t / o).collect();
    let lo = r.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (lo, median(&r), hi)
}

/// `maal bench nn`.
/// The medians over [`ROUNDS`] runs of a timing that gives two figures.
fn median_pair(mut time: impl FnMut() -> Result<(f64, f64)>) -> Result<(f64, f64)> {
    let (mut a, mut b) = (vec![], vec![]);
    for _ in 0..ROUNDS {
        let (x, y) = time()?;
        a.push(x);
        b.push(y);
    }
    Ok((median(&a), median(&b)))
}

/// A header and one row: `ours` against `theirs` (seconds), and their ratio with `digits`
/// decimals.
fn comparison(out: &mut String, heads: [&str; 2], name: &str, ours: f64, theirs: f64, digits: usize) -> Result<()> {
    writeln!(out, "{:<58} {:>12} {:>12} {:>12}", "work", heads[0], heads[1], "speed-up")?;
    writeln!(
        out,
        "{:<58} {:>12} {:>12} {:>12}",
        name,
        format!("{:.1} us", ours * 1e6),
        format!("{:.1} us", theirs * 1e6),
        format!("{:.digits$}x", theirs / ours)
    )?;
    Ok(())
}

pub fn bench(updates: u32) -> Result<String> {
    let n_lstm = (updates / 20).max(10);
    let mut out =
        format!("maal bench nn --updates {updates}   (one thread; time per DQN update over {updates}, per LSTM step over {n_lstm}, per layer pass below; the median of {ROUNDS} interleaved rounds)\n");
    // warm up, then time rounds of ours and PyTorch's in turn; the medians are compared
    dqn_updates(20);
    let mut torch = Torch::start(updates, n_lstm);
    let (mut ours_dqn, mut ours_lstm, mut their_dqn, mut their_lstm) = (vec![], vec![], vec![], vec![]);
    for _ in 0..ROUNDS {
        ours_dqn.push(dqn_updates(updates));
        ours_lstm.push(lstm_steps(n_lstm));
        if let Ok(t) = torch.as_mut() {
            match t.round() {
                Ok((d, l)) => {
                    their_dqn.push(d);
                    their_lstm.push(l);
                }
                Err(e) => torch = Err(e),
            }
        }
    }
    let ours = (median(&ours_dqn), median(&ours_lstm));
    let theirs = torch.map(|_| (median(&their_dqn), median(&their_lstm)));
    writeln!(out, "{:<58} {:>12} {:>12} {:>12} {:>14}", "work", "ours", "PyTorch", "speed-up", "rounds")?;
    let line = |name: &str, us: f64, them: Option<f64>, rounds: (&[f64], &[f64])| {
        let (t, r, spread) = match them {
            Some(t) => {
                let (lo, _, hi) = round_speedups(rounds.0, rounds.1);
                (format!("{:.1} us", t * 1e6), format!("{:.1}x", t / us), format!("{lo:.1}-{hi:.1}x"))
            }
            None => ("skipped".into(), "-".into(), "-".into()),
        };
        format!("{name:<58} {:>12} {t:>12} {r:>12} {spread:>14}\n", format!("{:.1} us", us * 1e6))
    };
    out += &line(
        "DQN update: 2x64 MLP, batch 64, Huber, Adam",
        ours.0,
        theirs.as_ref().ok().map(|t| t.0),
        (&ours_dqn, &their_dqn),
    );
    out += &line(
        "LSTM(64) recognizer: 25 steps, batch 32, CE, BPTT, Adam",
        ours.1,
        theirs.as_ref().ok().map(|t| t.1),
        (&ours_lstm, &their_lstm),
    );
    writeln!(
        out,
        "speed-up: the ratio of the medians; rounds: the smallest and largest speed-up of the {ROUNDS} interleaved rounds"
    )?;
    if let Err(e) = &theirs {
        writeln!(out, "PyTorch skipped: {e}")?;
    }
    let n_layer = (updates / 10).max(10);
    let (sparse, dense) = median_pair(|| Ok(one_hot_layer(n_layer)))?;
    comparison(
        &mut out,
        ["ours", "dense GEMM"],
        "maze first layer: 3200 one-hot rows (206 -> 64), fwd + dW",
        sparse,
        dense,
        1,
    )?;
    let (one, each) = median_pair(|| shared_batch(n_layer))?;
    comparison(
        &mut out,
        ["one batch", "per layer"],
        "QMIX hypernets: 4 layers on 1600 one-hot states, fwd + dW",
        one,
        each,
        2,
    )?;
    writeln!(out, "targets: DQN update >= 7x PyTorch, LSTM step >= 1x")?;
    writeln!(out, "reproduce: maal bench nn --updates {updates}   (MAAL_PYTHON=path/to/python with torch)")
        .context("format")?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::round_speedups;

    /// Each round's ratio, then their smallest, median and largest.
    #[test]
    fn round_speedups_by_hand() {
        let ours = [1.0, 2.0, 1.0, 4.0, 1.0];
        let theirs = [7.0, 10.0, 9.0, 24.0, 8.0];
        // ratios 7, 5, 9, 6, 8
        assert_eq!(round_speedups(&ours, &theirs), (5.0, 7.0, 9.0));
    }
}
