//! QTRAN (Son et al. 2019): QTRAN-base as PyMARL @c971afd (`modules/mixers/qtran.py`,
//! `learners/qtran_learner.py`, `config/algs/qtran.yaml`) and QTRAN-alt as the MAVEN
//! repository @be975c5 (`maven_code/src/modules/mixers/qtran.py` `QTranAlt`,
//! `learners/qtran_learner.py`, `config/algs/qtran_smac.yaml`), on [`q_learner`]'s agents,
//! buffer and schedule (`[marl]`).
//!
//! **QTRAN-base.** `e_i = Linear(H+A, H+A) - ReLU - Linear(H+A, H+A)` of `[h_i, onehot(u_i)]`
//! (`h_i` the agent's hidden state), `Q_jt = MLP([s, sum_i e_i])` (`S+H+A - 64 - 64 - 1`),
//! `V_jt = MLP(s)` (`S - 64 - 64 - 1`), and
//! - `L_td = (Q_jt(tau, u) - [r + gamma (1 - d) Q_jt^-(tau', u_bar')])^2`, `u_bar'` the online
//!   agents' greedy actions at `t + 1` (double Q; the target network's hidden states);
//! - `L_opt = (sum_i max_a Q_i - sg[Q_jt(tau, u_bar)] + V_jt)^2`, `u_bar` greedy at `t`;
//! - `L_nopt = (min(0, sum_i Q_i(u_i) - sg[Q_jt(tau, u)] + V_jt))^2`;
//! - `L = L_td + opt_loss L_opt + nopt_min_loss L_nopt` (1 and 0.1), one optimiser, all means
//!   over transitions. `L_td` reaches the agents through their hidden states, as in PyMARL.
//!
//! **QTRAN-alt.** A counterfactual joint value per agent: `Q_alt(s, u_-i, i)` =
//! `MLP([s, joint one-hot actions with i's block zeroed, onehot(i)])` (`- 64 - 64 - A`), whose
//! `a`-th output is `Q_jt(s, a, u_-i)`; `V = Linear(S, 64) - ReLU - Linear(64, 1)`; per agent:
//! - `L_td = (Q_alt_i(s, u_-i)[u_i] - [r + gamma (1 - d) Q_alt_i^-(s', u_bar'_-i)[u_bar'_i]])^2`
//!   with `u_bar'` the *target* agents' greedy actions (the MAVEN code does not use double Q);
//! - `L_opt = (sum_j max Q_j - sg[Q_alt_i(s, u_bar_-i)[u_bar_i]] + V)^2`;
//! - `L_nopt_min = (min_a [Q_i(a) + sum_{j != i} Q_j(u_j) - sg[Q_alt_i(s, u_-i)[a]] + V])^2`, no
//!   clamp at 0;
//! - `L = L_td + opt_loss L_opt + alt_nopt_min_loss L_nopt_min` (1 and 1), means over agents and
//!   transitions.
//!
//! Choices where the references are ambiguous or buggy: the MAVEN code builds `sum_{j != i}`
//! with `qsums.scatter(1, ids, 0)`, which is not in place, so it sums over *all* agents,
//! `Q_i(u_i)` included; we sum over `j != i` as the QTRAN paper's Eq. (alt) means. `V` is one
//! network of the state shared by the agents' terms. The agents are [`q_learner`]'s MLPs, so
//! `h_i` is the output of their second hidden layer.
//!
//! [`q_learner`]: super::q_learner

use ndarray::Array2;
use serde::{Deserialize, Serialize};

use maal_shared::config::{Algorithm, MarlConfig, TrainConfig};
use maal_shared::seeding::{trainer_rng, Rng};
use maal_shared::spec::EnvSpec;
use maal_shared::wire::{ActionData, Observation};

use super::episodes::{Actions, Collector, Episode, EpisodeBuffer, Featurizer, Steps};
use super::trainer::{episode_batch_fields, EpisodeBatch};
use super::{act_epsilon_greedy, argmax, current_inputs, greedy_rows, AgentNet, Joint, MarlError, Optimiser};
use crate::nn::{clip_grad_norm, gather_rows, hcat, Activation, Batch, Mlp, Parameters, F};

/// QTRAN-base's joint networks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaseNets {
    /// `e_i` of `[h_i, onehot(u_i)]`.
    pub embed: Mlp,
    pub q_jt: Mlp,
    pub v_jt: Mlp,
}

/// QTRAN-alt's joint networks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AltNets {
    pub q_alt: Mlp,
    pub v: Mlp,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum JointNets {
    Base(BaseNets),
    Alt(AltNets),
}

impl Parameters for JointNets {
    fn visit(&mut self, f: &mut dyn FnMut(&mut [F], &mut [F])) {
        match self {
            JointNets::Base(b) => {
                b.embed.visit(f);
                b.q_jt.visit(f);
                b.v_jt.visit(f);
            }
            JointNets::Alt(a) => {
                a.q_alt.visit(f);
                a.v.visit(f);
            }
        }
    }
    fn values(&self, f: &mut dyn FnMut(&[F])) {
        match self {
            JointNets::Base(b) => {
                b.embed.values(f);
                b.q_jt.values(f);
                b.v_jt.values(f);
            }
            JointNets::Alt(a) => {
                a.q_alt.values(f);
                a.v.values(f);
            }
        }
    }
}

/// The three losses of one train step (before weighting), for tests and progress lines.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Losses {
    pub td: f64,
    pub opt: f64,
    pub nopt: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Qtran {
    pub alt: bool,
    pub cfg: MarlConfig,
    pub featurizer: Featurizer,
    pub collector: Collector,
    pub buffer: EpisodeBuffer,
    pub n_actions: usize,
    pub agent: AgentNet,
    pub target_agent: AgentNet,
    pub nets: JointNets,
    pub target_nets: JointNets,
    opt: Optimiser,
    rng: Rng,
    pub train_steps: u64,
    pub last_loss: Option<f64>,
    /// A frozen copy for greedy evaluation ([`JointTrainer::evaluator`]): acts without
    /// exploration, keeps no episode, learns nothing.
    #[serde(skip)]
    pub greedy: bool,
}

/// `(rows, A)` one-hot codes of `u`.
fn one_hot(u: &[usize], a: usize) -> Array2<F> {
    let mut m = Array2::zeros((u.len(), a));
    for (r, &k) in u.iter().enumerate() {
        m[[r, k]] = 1.0;
    }
    m
}

impl Qtran {
    pub fn new(spec: &EnvSpec, config: &TrainConfig, state_dim: usize) -> Result<Self, MarlError> {
        let alt = match config.algorithm {
            Algorithm::QtranBase => false,
            Algorithm::QtranAlt => true,
            a => return Err(MarlError::Spec(format!("{} is not qtran-base or qtran-alt", a.name()))),
        };
        let actions = Actions::of(spec).map_err(MarlError::Spec)?;
        if actions.continuous {
            return Err(MarlError::Spec("qtran needs discrete actions".into()));
        }
        let cfg = config.marl.clone();
        let featurizer = Featurizer::new(spec, state_dim, true);
        let mut rng = trainer_rng(config.seed);
        let (h, a, n, s, e) = (cfg.hidden, actions.n, featurizer.n_agents, featurizer.state_dim(), cfg.qtran_embed_dim);
        let agent = AgentNet::new(featurizer.agent_dim(), h, a, &mut rng);
        let relu = |sizes: &[usize], rng: &mut Rng| Mlp::new(sizes, Activation::Relu, Activation::Identity, rng);
        let nets = if alt {
            JointNets::Alt(AltNets { q_alt: relu(&[s + n * a + n, e, e, a], &mut rng), v: relu(&[s, e, 1], &mut rng) })
        } else {
            JointNets::Base(BaseNets {
                embed: relu(&[h + a, h + a, h + a], &mut rng),
                q_jt: relu(&[s + h + a, e, e, 1], &mut rng),
                v_jt: relu(&[s, e, e, 1], &mut rng),
            })
        };
        Ok(Qtran {
            alt,
            collector: Collector::new(&featurizer, actions, true),
            buffer: EpisodeBuffer::new(cfg.buffer_episodes),
            n_actions: a,
            target_agent: agent.clone(),
            agent,
            target_nets: nets.clone(),
            nets,
            opt: Optimiser::new(&cfg.optimizer, cfg.lr),
            featurizer,
            cfg,
            rng,
            train_steps: 0,
            last_loss: None,
            greedy: false,
        })
    }

    fn name(&self) -> &'static str {
        if self.alt {
            "qtran-alt"
        } else {
            "qtran-base"
        }
    }

    pub fn greedy(&self, x: &Array2<F>) -> Vec<usize> {
        greedy_rows(&self.agent.q(x))
    }

    /// One train step on sampled episodes: the losses (unweighted) and the total.
    pub fn train(&mut self) -> (Losses, f64) {
        let which = self.buffer.sample(self.cfg.batch_episodes, &mut self.rng);
        let b = Steps::gather(&self.featurizer, &self.buffer, &which);
        self.agent.zero_grad();
        self.nets.zero_grad();
        let losses = if self.alt { self.alt_losses(&b) } else { self.base_losses(&b) };
        let total = losses.td
            + self.cfg.opt_loss * losses.opt
            + if self.alt { self.cfg.alt_nopt_min_loss } else { self.cfg.nopt_min_loss } * losses.nopt;
        let mut joint = Joint(vec![&mut self.agent, &mut self.nets]);
        clip_grad_norm(&mut joint, self.cfg.grad_norm_clip as F);
        self.opt.step(&mut joint);
        self.train_steps += 1;
        super::update_target(&self.cfg, self.train_steps, &mut self.target_agent, &self.agent);
        super::update_target(&self.cfg, self.train_steps, &mut self.target_nets, &self.nets);
        (losses, total)
    }

    /// QTRAN-base: the three losses, with their gradients added (weighted) to the agent and the
    /// joint networks.
    fn base_losses(&mut self, b: &Steps) -> Losses {
        let (n, k, a, hd) = (b.n, b.k(), self.n_actions, self.cfg.hidden);
        let (w_opt, w_nopt) = (self.cfg.opt_loss as F, self.cfg.nopt_min_loss as F);
        let JointNets::Base(nets) = &mut self.nets else { unreachable!("base nets") };
        let JointNets::Base(tnets) = &self.target_nets else { unreachable!("base nets") };
        let xb = Batch::new(b.x.clone());
        let cache = self.agent.forward_cached_batch(&xb);
        let t_body = self.target_agent.body.forward_batch(&xb);
        let sd = b.s.ncols();
        let s_all = b.s.as_slice().expect("standard layout");
        let rows1: Vec<usize> = b.row.iter().map(|r| r + 1).collect();
        let s0 = gather_rows(s_all, sd, &b.row);
        let s1 = gather_rows(s_all, sd, &rows1);
        // agent rows of the transitions' steps, in (transition, agent) order
        let agent_rows =
            |rows: &[usize]| -> Vec<usize> { rows.iter().flat_map(|&r| (0..n).map(move |i| r * n + i)).collect() };
        let (ar0, ar1) = (agent_rows(&b.row), agent_rows(&rows1));
        let hidden = cache.hidden().as_slice().expect("standard layout");
        let h0 = gather_rows(hidden, hd, &ar0);
        let th1 = gather_rows(t_body.as_slice().expect("standard layout"), hd, &ar1);
        let greedy_of = |rows: &[usize]| -> Vec<usize> {
            rows.iter().map(|&r| argmax(cache.q.row(r).as_slice().expect("standard layout"))).collect()
        };
        let (u_bar0, u_bar1) = (greedy_of(&ar0), greedy_of(&ar1));
        // Q_jt(s, sum_i e([h_i, onehot u_i])): the embedding's rows summed per transition
        let q_jt_input = |embed: &Mlp, h: &Array2<F>, u: &[usize], s: &Array2<F>| {
            let ec = embed.forward_cached(&hcat(h, &one_hot(u, a)));
            let mut sum = Array2::zeros((k, hd + a));
            for j in 0..k {
                for i in 0..n {
                    let row = ec.out.row(j * n + i);
                    sum.row_mut(j).zip_mut_with(&row, |x, &y| *x += y);
                }
            }
            (ec, hcat(s, &sum))
        };
        // L_td
        let (ec, inp) = q_jt_input(&nets.embed, &h0, &b.u, &s0);
        let qc = nets.q_jt.forward_cached(&inp);
        let (_, tinp) = q_jt_input(&tnets.embed, &th1, &u_bar1, &s1);
        let y1 = tnets.q_jt.forward(&tinp);
        let gamma = self.cfg.gamma as F;
        let mut g_q = Array2::zeros((k, 1));
        let mut td = 0.0f64;
        for j in 0..k {
            let d = qc.out[[j, 0]] - (b.r[j] + gamma * (1.0 - b.terminal[j]) * y1[[j, 0]]);
            td += (d * d) as f64;
            g_q[[j, 0]] = 2.0 * d / k as F;
        }
        let g_inp = nets.q_jt.backward(&qc, &g_q);
        let g_sum = g_inp.slice(ndarray::s![.., sd..]).to_owned();
        let mut g_e = Array2::zeros((k * n, hd + a));
        for j in 0..k {
            for i in 0..n {
                g_e.row_mut(j * n + i).assign(&g_sum.row(j));
            }
        }
        let g_eh = nets.embed.backward(&ec, &g_e);
        let mut gh = Array2::zeros(cache.hidden().raw_dim());
        for (r, &ar) in ar0.iter().enumerate() {
            let src = g_eh.slice(ndarray::s![r, ..hd]);
            gh.row_mut(ar).zip_mut_with(&src, |x, &y| *x += y);
        }
        // sg[Q_jt(tau, u_bar)], and sg[Q_jt(tau, u)] is qc.out
        let (_, binp) = q_jt_input(&nets.embed, &h0, &u_bar0, &s0);
        let q_bar = nets.q_jt.forward(&binp);
        let vc = nets.v_jt.forward_cached(&s0);
        let mut g_v = Array2::zeros((k, 1));
        let mut gq = Array2::zeros(cache.q.raw_dim());
        let (mut opt, mut nopt) = (0.0f64, 0.0f64);
        for j in 0..k {
            let mut max_sum = 0.0;
            let mut chosen_sum = 0.0;
            for i in 0..n {
                let r = ar0[j * n + i];
                max_sum += cache.q[[r, u_bar0[j * n + i]]];
                chosen_sum += cache.q[[r, b.u[j * n + i]]];
            }
            let v = vc.out[[j, 0]];
            let d_opt = max_sum - q_bar[[j, 0]] + v;
            opt += (d_opt * d_opt) as f64;
            let d_nopt = (chosen_sum - qc.out[[j, 0]] + v).min(0.0);
            nopt += (d_nopt * d_nopt) as f64;
            let (go, gn) = (w_opt * 2.0 * d_opt / k as F, w_nopt * 2.0 * d_nopt / k as F);
            g_v[[j, 0]] = go + gn;
            for i in 0..n {
                let r = ar0[j * n + i];
                gq[[r, u_bar0[j * n + i]]] += go;
                gq[[r, b.u[j * n + i]]] += gn;
            }
        }
        nets.v_jt.backward_params(&vc, &g_v);
        self.agent.backward(&cache, &gq, Some(&gh));
        Losses { td: td / k as f64, opt: opt / k as f64, nopt: nopt / k as f64 }
    }

    /// `[s, joint one-hot actions with agent i's block zeroed, onehot(i)]` for every
    /// (transition, agent), in that order.
    fn alt_inputs(&self, s: &Array2<F>, u: &[usize]) -> Array2<F> {
        let (n, a, sd) = (self.featurizer.n_agents, self.n_actions, s.ncols());
        let k = s.nrows();
        let mut x = Array2::zeros((k * n, sd + n * a + n));
        for j in 0..k {
            for i in 0..n {
                let mut row = x.row_mut(j * n + i);
                row.slice_mut(ndarray::s![..sd]).assign(&s.row(j));
                for (o, &uo) in u[j * n..(j + 1) * n].iter().enumerate() {
                    if o != i {
                        row[sd + o * a + uo] = 1.0;
                    }
                }
                row[sd + n * a + i] = 1.0;
            }
        }
        x
    }

    /// QTRAN-alt's losses, with their weighted gradients added.
    fn alt_losses(&mut self, b: &Steps) -> Losses {
        let (n, k, a) = (b.n, b.k(), self.n_actions);
        let (w_opt, w_nopt) = (self.cfg.opt_loss as F, self.cfg.alt_nopt_min_loss as F);
        let xb = Batch::new(b.x.clone());
        let cache = self.agent.forward_cached_batch(&xb);
        let tq = self.target_agent.q_batch(&xb);
        let sd = b.s.ncols();
        let s_all = b.s.as_slice().expect("standard layout");
        let rows1: Vec<usize> = b.row.iter().map(|r| r + 1).collect();
        let s0 = gather_rows(s_all, sd, &b.row);
        let s1 = gather_rows(s_all, sd, &rows1);
        let ar0: Vec<usize> = b.row.iter().flat_map(|&r| (0..n).map(move |i| r * n + i)).collect();
        let ar1: Vec<usize> = rows1.iter().flat_map(|&r| (0..n).map(move |i| r * n + i)).collect();
        let u_bar0: Vec<usize> =
            ar0.iter().map(|&r| argmax(cache.q.row(r).as_slice().expect("standard layout"))).collect();
        let u_bar1: Vec<usize> = ar1.iter().map(|&r| argmax(tq.row(r).as_slice().expect("standard layout"))).collect();
        let x_u = self.alt_inputs(&s0, &b.u);
        let x_bar = self.alt_inputs(&s0, &u_bar0);
        let x_next = self.alt_inputs(&s1, &u_bar1);
        let JointNets::Alt(nets) = &mut self.nets else { unreachable!("alt nets") };
        let JointNets::Alt(tnets) = &self.target_nets else { unreachable!("alt nets") };
        let qc = nets.q_alt.forward_cached(&x_u);
        let q_bar = nets.q_alt.forward(&x_bar);
        let y1 = tnets.q_alt.forward(&x_next);
        let vc = nets.v.forward_cached(&s0);
        let gamma = self.cfg.gamma as F;
        let kn = (k * n) as F;
        let mut g_alt = Array2::zeros(qc.out.raw_dim());
        let mut g_v = Array2::zeros((k, 1));
        let mut gq = Array2::zeros(cache.q.raw_dim());
        let (mut td, mut opt, mut nopt) = (0.0f64, 0.0f64, 0.0f64);
        for j in 0..k {
            let chosen: Vec<F> = (0..n).map(|i| cache.q[[ar0[j * n + i], b.u[j * n + i]]]).collect();
            let max_sum: F = (0..n).map(|i| cache.q[[ar0[j * n + i], u_bar0[j * n + i]]]).sum();
            let chosen_sum: F = chosen.iter().sum();
            let v = vc.out[[j, 0]];
            for i in 0..n {
                let r = j * n + i;
                let (ui, ubi) = (b.u[r], u_bar0[r]);
                let y = b.r[j] + gamma * (1.0 - b.terminal[j]) * y1[[r, u_bar1[r]]];
                let d = qc.out[[r, ui]] - y;
                td += (d * d) as f64;
                g_alt[[r, ui]] += 2.0 * d / kn;
                let d_opt = max_sum - q_bar[[r, ubi]] + v;
                opt += (d_opt * d_opt) as f64;
                let go = w_opt * 2.0 * d_opt / kn;
                g_v[[j, 0]] += go;
                for o in 0..n {
                    gq[[ar0[j * n + o], u_bar0[j * n + o]]] += go;
                }
                // min over agent i's own actions, the others' taken actions fixed
                let others = chosen_sum - chosen[i];
                let agent_row = ar0[r];
                let (mut best, mut best_a) = (F::INFINITY, 0);
                for act in 0..a {
                    let val = cache.q[[agent_row, act]] + others - qc.out[[r, act]] + v;
                    if val < best {
                        best = val;
                        best_a = act;
                    }
                }
                nopt += (best * best) as f64;
                let gn = w_nopt * 2.0 * best / kn;
                g_v[[j, 0]] += gn;
                gq[[agent_row, best_a]] += gn;
                for o in (0..n).filter(|&o| o != i) {
                    gq[[ar0[j * n + o], b.u[j * n + o]]] += gn;
                }
            }
        }
        nets.q_alt.backward_params(&qc, &g_alt);
        nets.v.backward_params(&vc, &g_v);
        self.agent.backward(&cache, &gq, None);
        Losses { td: td / kn as f64, opt: opt / kn as f64, nopt: nopt / kn as f64 }
    }
}

impl EpisodeBatch for Qtran {
    fn method(&self) -> &'static str {
        self.name()
    }

    episode_batch_fields!(buffer);

    fn store(&mut self, episode: Episode) -> bool {
        self.buffer.push(episode);
        self.buffer.len() >= self.cfg.batch_episodes
    }

    fn train_batch(&mut self) -> f64 {
        self.train().1
    }

    fn act(&mut self, _obs: &[Observation], actions: &mut [ActionData]) {
        let x = current_inputs(&self.featurizer, &self.collector);
        let q = self.agent.q(&x);
        let eps = if self.greedy { 0.0 } else { self.cfg.epsilon(self.collector.env_steps) };
        act_epsilon_greedy(&q, eps, &mut self.rng, &mut self.collector, &mut actions[..self.featurizer.n_agents]);
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{matrix_config, matrix_inputs, matrix_spec, play, PAYOFF};
    use super::*;

    fn greedy_joint(l: &Qtran) -> (usize, usize) {
        let g = l.greedy(&matrix_inputs(&l.featurizer));
        (g[0], g[1])
    }

    /// The QTRAN paper's matrix game under uniform exploration: QTRAN's agents find the
    /// joint action worth 8 that VDN and QMIX miss (`q_learner`'s test).
    #[test]
    fn qtran_finds_the_optimum_of_the_matrix_game() {
        for algorithm in [Algorithm::QtranBase, Algorithm::QtranAlt] {
            for seed in 0..3 {
                let c = matrix_config(algorithm, seed);
                let mut l = Qtran::new(&matrix_spec(), &c, 1).unwrap();
                play(&mut l, 3000);
                let (a, b) = greedy_joint(&l);
                assert_eq!(PAYOFF[a][b], 8.0, "{} seed {seed} settled on ({a}, {b})", algorithm.name());
            }
        }
    }

    /// The losses by hand on a batch of one transition: with every network's output made
    /// known, each loss is one square.
    #[test]
    fn base_losses_match_hand_computed_values() {
        let c = matrix_config(Algorithm::QtranBase, 0);
        let mut l = Qtran::new(&matrix_spec(), &c, 1).unwrap();
        play(&mut l, 40);
        let b = Steps::gather(&l.featurizer, &l.buffer, &[0]);
        // the ingredients, computed independently of base_losses
        let q = l.agent.q(&b.x);
        let h = l.agent.body.forward(&b.x);
        let JointNets::Base(nets) = l.nets.clone() else { panic!() };
        let a = l.n_actions;
        let jt = |u: [usize; 2]| -> F {
            let mut sum = Array2::zeros((1, l.cfg.hidden + a));
            for i in 0..2 {
                let mut x = Array2::zeros((1, l.cfg.hidden + a));
                x.slice_mut(ndarray::s![0, ..l.cfg.hidden]).assign(&h.row(i));
                x[[0, l.cfg.hidden + u[i]]] = 1.0;
                sum += &nets.embed.forward(&x);
            }
            nets.q_jt.forward(&hcat(&b.s.slice(ndarray::s![0..1, ..]).to_owned(), &sum))[[0, 0]]
        };
        let u = [b.u[0], b.u[1]];
        let greedy = [argmax(q.row(0).as_slice().unwrap()), argmax(q.row(1).as_slice().unwrap())];
        let v = nets.v_jt.forward(&b.s.slice(ndarray::s![0..1, ..]).to_owned())[[0, 0]];
        let r = b.r[0];
        let td = (jt(u) - r).powi(2); // a one-step game: terminal, y = r
        let opt = (q[[0, greedy[0]]] + q[[1, greedy[1]]] - jt(greedy) + v).powi(2);
        let nopt = (q[[0, u[0]]] + q[[1, u[1]]] - jt(u) + v).min(0.0).powi(2);
        let got = l.base_losses(&b);
        for (name, want, got) in [("td", td, got.td), ("opt", opt, got.opt), ("nopt", nopt, got.nopt)] {
            assert!((want as f64 - got).abs() < 1e-4 * (1.0 + got.abs()), "{name}: by hand {want}, code {got}");
        }
    }

    #[test]
    fn alt_losses_match_hand_computed_values() {
        let c = matrix_config(Algorithm::QtranAlt, 0);
        let mut l = Qtran::new(&matrix_spec(), &c, 1).unwrap();
        play(&mut l, 40);
        let b = Steps::gather(&l.featurizer, &l.buffer, &[0]);
        let q = l.agent.q(&b.x);
        let JointNets::Alt(nets) = l.nets.clone() else { panic!() };
        let a = l.n_actions;
        let s = b.s[[0, 0]];
        // Q_alt for agent i with the other's action `other`: output vector over i's actions
        let q_alt = |i: usize, other: usize| -> Vec<F> {
            let mut x = Array2::zeros((1, 1 + 2 * a + 2));
            x[[0, 0]] = s;
            x[[0, 1 + (1 - i) * a + other]] = 1.0;
            x[[0, 1 + 2 * a + i]] = 1.0;
            nets.q_alt.forward(&x).row(0).to_vec()
        };
        let v = nets.v.forward(&b.s.slice(ndarray::s![0..1, ..]).to_owned())[[0, 0]];
        let u = [b.u[0], b.u[1]];
        let g = [argmax(q.row(0).as_slice().unwrap()), argmax(q.row(1).as_slice().unwrap())];
        let (mut td, mut opt, mut nopt) = (0.0, 0.0, 0.0);
        for i in 0..2 {
            let o = 1 - i;
            td += (q_alt(i, u[o])[u[i]] - b.r[0]).powi(2);
            opt += (q[[0, g[0]]] + q[[1, g[1]]] - q_alt(i, g[o])[g[i]] + v).powi(2);
            let alt = q_alt(i, u[o]);
            let m = (0..a).map(|act| q[[i, act]] + q[[o, u[o]]] - alt[act] + v).fold(F::INFINITY, F::min);
            nopt += m * m;
        }
        let got = l.alt_losses(&b);
        for (name, want, got) in [("td", td / 2.0, got.td), ("opt", opt / 2.0, got.opt), ("nopt", nopt / 2.0, got.nopt)]
        {
            assert!((want as f64 - got).abs() < 1e-4 * (1.0 + got.abs()), "{name}: by hand {want}, code {got}");
        }
    }
}
