//! `maal inspect CHECKPOINT`: what an IQL, VDN or QMIX checkpoint has learned, on the last
//! 200 episodes of its replay buffer: per agent, how often each action is greedy and the
//! spread of its values (max - min); for QMIX, the mixer's gain `dQ_tot/dQ_i` over the
//! buffer's states, taken at the agents' greedy values. Issue 27's diagnosis of QMIX's collapse on Spread (experiments/RESULTS.md)
//! is read off it: the gain grows without bound while the agents' values flatten.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context, Result};
use maal_agents::marl::episodes::Steps;
use maal_agents::marl::q_learner::QLearner;
use maal_agents::nn::F;
use ndarray::Array2;

pub fn inspect(path: &Path) -> Result<String> {
    let mut out = String::new();
    let l: QLearner = maal_shared::rundir::load_checkpoint(path)
        .with_context(|| format!("{}: not an iql, vdn or qmix checkpoint of this build", path.display()))?;
    if l.cfg.use_rnn {
        bail!(
            "{}: a GRU agent's values depend on each episode's history, which inspect does not replay; it reads feed-forward agents",
            path.display()
        );
    }
    let f = &l.featurizer;
    let (n, d) = (f.n_agents, f.agent_dim());
    let take = l.buffer.len().min(200);
    if take == 0 {
        bail!("{}: the replay buffer is empty", path.display());
    }
    // oldest first; the featurized inputs and states of training (`Steps::gather`), read at
    // the steps that begin a transition
    let slots: Vec<usize> = (0..take).rev().map(|j| l.buffer.newest_slot(j)).collect();
    let b = Steps::gather(f, &l.buffer, &slots);
    let steps = b.row.len();
    let x = Array2::from_shape_fn((steps * n, d), |(r, c)| b.x[[b.row[r / n] * n + r % n, c]]);
    let rows = steps * n;
    let q = l.agent.q(&x);
    writeln!(
        out,
        "{}: {} train steps, the last {take} of {} stored episodes, {} steps",
        path.display(),
        l.train_steps,
        l.buffer.len(),
        steps
    )?;
    for i in 0..n {
        let mut greedy = vec![0usize; q.ncols()];
        let (mut spread, mut mean) = (0.0, 0.0);
        for r in (i..rows).step_by(n) {
            let row = q.row(r);
            greedy[maal_agents::marl::argmax(row.as_slice().expect("a contiguous row"))] += 1;
            let (lo, hi) = row.iter().fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            spread += (hi - lo) as f64;
            mean += row.mean().unwrap_or(0.0) as f64;
        }
        let k = steps as f64;
        writeln!(
            out,
            "agent {i}: greedy action counts {greedy:?}, mean value {:.3}, mean spread {:.3}",
            mean / k,
            spread / k
        )?;
    }
    if let Some(m) = &l.mixer {
        let s = b.s.select(ndarray::Axis(0), &b.row);
        // the gain at the agents' greedy values, the point the TD target mixes
        let qq = Array2::from_shape_fn((steps, n), |(r, i)| q.row(r * n + i).fold(F::MIN, |a, &b| a.max(b)));
        let g = m.input_gradient(&qq, &s);
        for i in 0..n {
            let c = g.column(i);
            let (lo, hi) = c.iter().fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            writeln!(out, "mixer gain dQ_tot/dQ_{i}: mean {:.3}, min {lo:.3}, max {hi:.3}", c.mean().unwrap_or(0.0))?;
        }
    }
    Ok(out)
}
