//! The raw iceoryx2 lockstep that `maal bench ipc` times before the real runtime: the same
//! processes (this one as the env, one `maal bench-raw-agent` process per agent), the same
//! services, limits and wait strategy ([`RunTransport`]), the same payload lengths
//! ([`WireLayout`]), and no MAAL work. At every step the env loans and sends one observation
//! per agent and waits for one step message per agent; each agent answers at once. In the
//! centralized shape the leader first asks every observer one question and waits for the
//! answers, as its real process does. The env times each step the way the env-server times a
//! real one (observations out, every step message back), so the two medians compare directly.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use iceoryx2::prelude::PortFactory as _;

use maal_env_server::session::LatencySummary;
use maal_shared::transport::{agent_node, remove_run_files, RunTransport, WaitStrategy, ENV_NODE};
use maal_shared::wire::{BeliefAnswer, BeliefQuery, MessageHeader, WireBelief, WireLayout, FLAG_SHUTDOWN};

/// Steps before timing starts (the first ones page the shared memory in).
const WARMUP: u64 = 200;

/// One raw lockstep: `layout`'s agents and payloads, `wait`, and whether agent 0 queries the
/// others at every step (the centralized shape).
#[derive(Debug, Clone)]
pub struct RawCase {
    pub layout: WireLayout,
    pub wait: WaitStrategy,
    pub query: bool,
    pub steps: u64,
    /// Nanoseconds each agent spins on every observation before it answers (0: answer at once).
    pub work_ns: u64,
}

fn ipc<E: std::fmt::Debug>(what: &'static str) -> impl Fn(E) -> anyhow::Error {
    move |e| anyhow!("raw lockstep: {what}: {e:?}")
}

/// Run `case` under the run id `run_id`: spawn the agents (`exe bench-raw-agent ...`, `exe`
/// the maal binary), time the steps, stop them.
pub fn run_env(case: &RawCase, run_id: &str, exe: &std::path::Path) -> Result<LatencySummary> {
    let n = case.layout.n_agents;
    let mut children: Vec<Child> = Vec::new();
    let result = (|| {
        let transport = RunTransport::new(run_id, n, ENV_NODE)?;
        let obs_svc: Vec<_> = (0..n).map(|k| transport.observations(k)).collect::<Result<_, _>>()?;
        let obs: Vec<_> = obs_svc
            .iter()
            .zip(&case.layout.obs_len)
            .map(|(s, &len)| s.publisher_builder().initial_max_slice_len(len).create().map_err(ipc("obs publisher")))
            .collect::<Result<_>>()?;
        let steps_svc = transport.steps()?;
        let steps = steps_svc.subscriber_builder().create().map_err(ipc("steps subscriber"))?;
        let wakers: Vec<_> = (0..n).map(|k| transport.waker(case.wait, &agent_node(k))).collect::<Result<_, _>>()?;
        let waiter = transport.waiter(case.wait, ENV_NODE)?;
        for k in 0..n {
            let child = Command::new(exe)
                .args(["bench-raw-agent", "--run-id", run_id, "--id", &k.to_string(), "--agents", &n.to_string()])
                .args(["--wait", case.wait.name(), "--step-len", &case.layout.step_len[k].to_string()])
                .args(if case.query { &["--query"][..] } else { &[][..] })
                .args(["--work-ns", &case.work_ns.to_string()])
                .stdin(Stdio::null())
                .spawn()
                .context("spawning a raw lockstep agent")?;
            children.push(child);
        }
        // as in the real runtime: an agent creates its steps publisher last
        let t0 = Instant::now();
        while steps_svc.dynamic_config().number_of_publishers() < n {
            if t0.elapsed() > Duration::from_secs(20) {
                bail!("raw lockstep: the agents did not connect in 20 s");
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let mut latency = Vec::with_capacity(case.steps as usize);
        for t in 0..WARMUP + case.steps + 1 {
            let last = t == WARMUP + case.steps;
            let started = Instant::now();
            for (k, p) in obs.iter().enumerate() {
                let mut s = p.loan_slice(case.layout.obs_len[k]).map_err(ipc("loan obs"))?;
                let h = s.user_header_mut();
                h.header = MessageHeader { episode: 0, step: t as u32, agent: k as u32 };
                h.flags = if last { FLAG_SHUTDOWN } else { 0 };
                s.payload_mut().fill(1.0);
                s.send().map_err(ipc("send obs"))?;
                wakers[k].wake();
            }
            if last {
                break;
            }
            let mut got = 0;
            let waiting = Instant::now();
            while got < n {
                match steps.receive().map_err(ipc("receive step"))? {
                    Some(s) => {
                        if s.user_header().header.step != t as u32 {
                            bail!("raw lockstep: a step message for step {}", s.user_header().header.step);
                        }
                        got += 1;
                    }
                    None => {
                        if waiting.elapsed() > Duration::from_secs(10) {
                            bail!("raw lockstep: no answer to step {t} in 10 s");
                        }
                        waiter.idle();
                    }
                }
            }
            if t >= WARMUP {
                latency.push(started.elapsed().as_nanos() as f64 / 1000.0);
            }
        }
        latency.sort_by(f64::total_cmp);
        let q = |p: f64| latency[((p * latency.len() as f64).ceil() as usize).clamp(1, latency.len()) - 1];
        Ok(LatencySummary { median: q(0.5), p99: q(0.99), samples: latency.len() as u64 })
    })();
    for mut c in children {
        let done = Instant::now();
        while c.try_wait().ok().flatten().is_none() && done.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = c.kill();
        let _ = c.wait();
    }
    remove_run_files(run_id);
    result
}

/// One agent of the raw lockstep (`maal bench-raw-agent`): answer every observation at once
/// with a step message of `step_len` values; with `query`, agent 0 first asks every other
/// agent one question, and the others answer questions while they wait.
pub fn run_agent(
    run_id: &str,
    id: usize,
    n: usize,
    wait: WaitStrategy,
    step_len: usize,
    query: bool,
    work_ns: u64,
) -> Result<()> {
    let transport = RunTransport::new(run_id, n, &agent_node(id))?;
    let obs_svc = transport.observations(id)?;
    let obs = obs_svc.subscriber_builder().create().map_err(ipc("obs subscriber"))?;
    let own = transport.queries(id)?;
    let server = own.server_builder().create().map_err(ipc("query server"))?;
    let peers: Vec<_> =
        if query && id == 0 { (1..n).map(|j| transport.queries(j)).collect::<Result<_, _>>()? } else { Vec::new() };
    let clients: Vec<_> =
        peers.iter().map(|s| s.client_builder().create().map_err(ipc("query client"))).collect::<Result<_>>()?;
    let env_waker = transport.waker(wait, ENV_NODE)?;
    let peer_wakers: Vec<_> = (0..n).map(|k| transport.waker(wait, &agent_node(k))).collect::<Result<_, _>>()?;
    let waiter = transport.waiter(wait, &agent_node(id))?;
    let steps_svc = transport.steps()?;
    let steps =
        steps_svc.publisher_builder().initial_max_slice_len(step_len).create().map_err(ipc("steps publisher"))?;
    if query && id == 0 {
        let t0 = Instant::now();
        while peers.iter().any(|s| s.dynamic_config().number_of_servers() < 1) {
            if t0.elapsed() > Duration::from_secs(20) {
                bail!("raw lockstep agent 0: the observers' query servers did not appear");
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let answer = |h: MessageHeader| -> Result<bool> {
        let mut served = false;
        while let Some(req) = server.receive().map_err(ipc("receive query"))? {
            let q = *req.payload();
            let a = BeliefAnswer { header: h, about: q.about, eval: q.eval, belief: WireBelief::from(None) };
            req.loan_uninit().map_err(ipc("loan answer"))?.write_payload(a).send().map_err(ipc("send answer"))?;
            peer_wakers[q.header.agent as usize].wake();
            served = true;
        }
        Ok(served)
    };
    loop {
        let Some(o) = obs.receive().map_err(ipc("receive obs"))? else {
            if !answer(MessageHeader::default())? {
                waiter.idle();
            }
            continue;
        };
        let h = o.user_header();
        if h.flags & FLAG_SHUTDOWN != 0 {
            return Ok(());
        }
        let header = MessageHeader { agent: id as u32, ..h.header };
        if work_ns > 0 {
            // stand-in work (`maal bench ipc --raw-work-ns`): spin, holding the core
            let t1 = Instant::now();
            while (t1.elapsed().as_nanos() as u64) < work_ns {
                std::hint::spin_loop();
            }
        }
        let mut pending = Vec::with_capacity(clients.len());
        for (k, c) in clients.iter().enumerate() {
            let q = BeliefQuery { header, about: 0, eval: 0 };
            pending
                .push(c.loan_uninit().map_err(ipc("loan query"))?.write_payload(q).send().map_err(ipc("send query"))?);
            peer_wakers[k + 1].wake();
        }
        let mut left = pending.len();
        let mut got = vec![false; pending.len()];
        while left > 0 {
            let mut progress = false;
            for (k, p) in pending.iter().enumerate() {
                if !got[k] && p.receive().map_err(ipc("receive answer"))?.is_some() {
                    got[k] = true;
                    left -= 1;
                    progress = true;
                }
            }
            if !progress {
                waiter.idle();
            }
        }
        let mut s = steps.loan_slice(step_len).map_err(ipc("loan step"))?;
        s.user_header_mut().header = header;
        s.payload_mut().fill(0.5);
        s.send().map_err(ipc("send step"))?;
        env_waker.wake();
    }
}
