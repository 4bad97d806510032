//! The agent process's event loop: one [`Agent`] on the far side of iceoryx2.
//!
//! At connect the process reads the spec the env-server announces ([`announced_spec`]) and
//! builds its agent from it; the agents crate knows no domain's code.
//!
//! One loop, no blocking call: it answers belief queries from other agents, takes its own
//! observations (only from its own `obs/<id>` service), and in centralized mode asks every
//! observer for its belief about this agent at the current step while it keeps answering the
//! others' questions (so a ring of questions cannot deadlock). A question about a step the agent
//! has not observed yet waits until it has; the answer is always the belief at exactly that step.

use std::time::{Duration, Instant};

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use serde::{Deserialize, Serialize};

use maal_shared::belief::Belief;
use maal_shared::rundir::{atomic_write, RunDir};
use maal_shared::spec::EnvSpec;
use maal_shared::transport::{
    agent_node, Ipc, ObsService, QueryService, RunTransport, StepService, WaitStrategy, Waiter, Waker, ENV_NODE,
};
use maal_shared::wire::{
    decode_spec, encode_step, step_len, step_order, ActionData, BeliefAnswer, BeliefQuery, MessageHeader, ObsHeader,
    Observation, StepHeader, WireBelief, WireLayout, FLAG_SHUTDOWN, MAX_AGENTS, NO_GOAL,
};

use crate::maal::agent::Agent;

const LIVENESS_EVERY: Duration = Duration::from_millis(200);

#[derive(Debug, thiserror::Error)]
#[error("agent {agent}: {message}")]
pub struct ProcessError {
    pub agent: usize,
    pub message: String,
}

/// What the process did, written to `ipc-agent-<id>.json` in the run directory at exit.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ProcessStats {
    pub observations: u64,
    pub queries_sent: u64,
    pub queries_answered: u64,
    /// Observations that carried a goal other than this agent's own (must stay 0).
    pub foreign_goals_seen: u64,
    /// This process's own peak resident memory at exit, KiB (`VmHWM`).
    #[serde(default)]
    pub peak_rss_kib: Option<u64>,
}

type Query = ActiveRequest<Ipc, BeliefQuery, (), BeliefAnswer, ()>;
type QueryClient = Client<Ipc, BeliefQuery, (), BeliefAnswer, ()>;
type Pending = PendingResponse<Ipc, BeliefQuery, (), BeliefAnswer, ()>;

/// Wait for the spec the env-server announces on `spec` (at most `timeout`), and size the
/// transport for its agents.
pub fn announced_spec(transport: &mut RunTransport, id: usize, timeout: Duration) -> Result<EnvSpec, ProcessError> {
    let e = perr(id);
    let svc = transport.spec().map_err(|x| e(x.to_string()))?;
    let sub = svc.subscriber_builder().create().map_err(|x| e(format!("spec subscriber: {x:?}")))?;
    let t0 = Instant::now();
    let spec = loop {
        if let Some(s) = sub.receive().map_err(|x| e(format!("receiving the spec: {x:?}")))? {
            break decode_spec(s.payload()).map_err(|x| e(x.to_string()))?;
        }
        if transport.termination_requested() {
            return Err(e("interrupted while waiting for the env-server's spec".into()));
        }
        if t0.elapsed() > timeout {
            return Err(e(format!("no spec from the env-server within {} s", timeout.as_secs())));
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    transport.set_n_agents(spec.n_agents());
    Ok(spec)
}

pub struct AgentProcess {
    id: usize,
    agent: Box<dyn Agent>,
    dir: RunDir,
    transport: RunTransport,
    n_goals: usize,
    _services: (ObsService, StepService, QueryService),
    _peer_services: Vec<QueryService>,
    obs: Subscriber<Ipc, [f32], ObsHeader>,
    steps: Publisher<Ipc, [f64], StepHeader>,
    server: Server<Ipc, BeliefQuery, (), BeliefAnswer, ()>,
    clients: Vec<(usize, QueryClient)>,
    deferred: Vec<Query>,
    env_waker: Waker,
    peer_wakers: Vec<Waker>,
    waiter: Waiter,
    stats: ProcessStats,
    connect_timeout: Duration,
    env_missing_since: Option<Instant>,
    step_timeout: Duration,
    /// 0 in a training episode, `1 + k` in evaluation episode `k` of a block (counted from
    /// the observations, alike in every process).
    eval: u32,
}

/// Episodes between two learner notes (the progress line's period).
pub const LEARNER_NOTE_EVERY: u64 = 1000;

/// `learner-<k>.txt` in the run directory: agent `k`'s last loss, or `-` before its first update.
pub fn learner_note_path(dir: &RunDir, k: usize) -> std::path::PathBuf {
    dir.root.join(format!("learner-{k}.txt"))
}

fn perr(agent: usize) -> impl Fn(String) -> ProcessError {
    move |message| ProcessError { agent, message }
}

impl AgentProcess {
    /// Open this agent's ports: the observation subscriber first (so nothing sent to this agent
    /// is missed), the publishers last (the env-server counts them to know the agent is ready).
    pub fn connect(
        transport: RunTransport,
        spec: &EnvSpec,
        agent: Box<dyn Agent>,
        dir: RunDir,
        wait: WaitStrategy,
        connect_timeout: Duration,
    ) -> Result<Self, ProcessError> {
        let id = agent.id();
        let e = perr(id);
        let n_agents = spec.n_agents();
        let layout = WireLayout::of(spec);
        let obs_svc = transport.observations(id).map_err(|x| e(x.to_string()))?;
        let obs = obs_svc.subscriber_builder().create().map_err(|x| e(format!("obs/{id} subscriber: {x:?}")))?;
        let own_query = transport.queries(id).map_err(|x| e(x.to_string()))?;
        let server = own_query.server_builder().create().map_err(|x| e(format!("query server: {x:?}")))?;
        let mut peer_services = Vec::new();
        let mut clients = Vec::new();
        if agent.wants_observer_beliefs() {
            for &j in agent.observers() {
                let svc = transport.queries(j).map_err(|x| e(x.to_string()))?;
                clients.push((j, svc.client_builder().create().map_err(|x| e(format!("query client: {x:?}")))?));
                peer_services.push(svc);
            }
        }
        let env_waker = transport.waker(wait, ENV_NODE).map_err(|x| e(x.to_string()))?;
        let peer_wakers = (0..n_agents)
            .map(|k| transport.waker(wait, &agent_node(k)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|x| e(x.to_string()))?;
        let waiter = transport.waiter(wait, &agent_node(id)).map_err(|x| e(x.to_string()))?;
        // the publisher last: the env-server counts them to know this agent is ready
        let steps_svc = transport.steps().map_err(|x| e(x.to_string()))?;
        let steps = steps_svc
            .publisher_builder()
            .initial_max_slice_len(layout.step_len[id])
            .create()
            .map_err(|x| e(format!("steps publisher: {x:?}")))?;
        Ok(AgentProcess {
            id,
            agent,
            dir,
            transport,
            n_goals: spec.n_goals(),
            _services: (obs_svc, steps_svc, own_query),
            _peer_services: peer_services,
            obs,
            steps,
            server,
            clients,
            deferred: Vec::new(),
            env_waker,
            peer_wakers,
            waiter,
            stats: ProcessStats::default(),
            connect_timeout,
            env_missing_since: None,
            step_timeout: Duration::from_secs(30),
            eval: 0,
        })
    }

    fn err(&self, message: impl Into<String>) -> ProcessError {
        ProcessError { agent: self.id, message: message.into() }
    }

    /// How long to wait for an observer's answer to one step before naming it stopped or hung.
    pub fn with_step_timeout(mut self, timeout: Duration) -> Self {
        self.step_timeout = timeout;
        self
    }

    /// Take new questions and answer every one whose step this agent has observed.
    fn serve_queries(&mut self) -> Result<bool, ProcessError> {
        let mut progress = false;
        while let Some(req) = self.server.receive().map_err(|x| self.err(format!("receiving a query: {x:?}")))? {
            self.deferred.push(req);
            progress = true;
        }
        if self.deferred.is_empty() {
            return Ok(progress);
        }
        let now = self.agent.position().map(|(e, t)| step_order(e, self.eval, t));
        let mut i = 0;
        while i < self.deferred.len() {
            let q = *self.deferred[i].payload();
            let asked = step_order(q.header.episode, q.eval, q.header.step);
            let answerable = now.is_some_and(|p| p >= asked);
            if !answerable {
                i += 1;
                continue;
            }
            // the belief at exactly the asked step; a question about an earlier step is stale
            let belief = if now == Some(asked) { self.agent.belief_about(q.about as usize) } else { None };
            let answer = BeliefAnswer {
                header: MessageHeader { episode: q.header.episode, step: q.header.step, agent: self.id as u32 },
                about: q.about,
                eval: q.eval,
                belief: WireBelief::from(belief),
            };
            let req = self.deferred.swap_remove(i);
            let fail = |x: String| self.err(format!("answering agent {}: {x}", q.header.agent));
            let sample = req.loan_uninit().map_err(|x| fail(format!("{x:?}")))?;
            sample.write_payload(answer).send().map_err(|x| fail(format!("{x:?}")))?;
            if let Some(w) = self.peer_wakers.get(q.header.agent as usize) {
                w.wake();
            }
            self.stats.queries_answered += 1;
            progress = true;
        }
        Ok(progress)
    }

    /// Finish the step: learn and act, checkpoint at an episode boundary, publish.
    fn finish_step(&mut self, obs: &Observation) -> Result<(), ProcessError> {
        let action = self.agent.act().map_err(|x| self.err(x.to_string()))?;
        let h = obs.header;
        if obs.done() && !obs.is_eval() {
            let done = h.episode + 1;
            // the learner's last loss, for the env-server's progress line (every 1000 episodes
            // and at the end; written before this step's message, so it is there when read)
            if done.is_multiple_of(LEARNER_NOTE_EVERY) || done == self.agent.config().episodes {
                if let Some((_, loss)) = self.agent.learner_progress() {
                    let text = loss.map_or("-".to_string(), |l| format!("{l:.4}"));
                    atomic_write(&learner_note_path(&self.dir, self.id), text.as_bytes())
                        .map_err(|x| self.err(x.to_string()))?;
                }
            }
            if self.agent.config().is_checkpoint(done) {
                self.dir.prepare_checkpoint(done).map_err(|x| self.err(x.to_string()))?;
                self.agent
                    .save_checkpoint(&self.dir.agent_checkpoint(done, self.id))
                    .map_err(|x| self.err(x.to_string()))?;
            }
        }
        // one message: loaned from the shared memory and written in place
        let action = action.unwrap_or(ActionData::NONE);
        let report = self.agent.report();
        let len = step_len(&action, report, self.n_goals);
        let mut sample = self.steps.loan_slice(len).map_err(|x| self.err(format!("loaning a steps sample: {x:?}")))?;
        let header = MessageHeader { episode: h.episode, step: h.step, agent: self.id as u32 };
        *sample.user_header_mut() = encode_step(header, &action, report, self.n_goals, sample.payload_mut());
        sample.send().map_err(|x| self.err(format!("sending the step message: {x:?}")))?;
        self.env_waker.wake();
        // the Q update, now that the env-server has this agent's answer
        self.agent.settle();
        Ok(())
    }

    /// Ask every observer for its belief about this agent at `obs`'s step, answering the
    /// others' questions while waiting.
    fn gather_observer_beliefs(&mut self, obs: &Observation) -> Result<bool, ProcessError> {
        let h = obs.header;
        let mut pending: Vec<(usize, Pending)> = Vec::with_capacity(self.clients.len());
        for (j, c) in &self.clients {
            let q = BeliefQuery {
                header: MessageHeader { episode: h.episode, step: h.step, agent: self.id as u32 },
                about: self.id as u32,
                eval: self.eval,
            };
            let fail = |x: String| ProcessError { agent: self.id, message: format!("asking agent {j}: {x}") };
            let sample = c.loan_uninit().map_err(|x| fail(format!("{x:?}")))?;
            let p = sample.write_payload(q).send().map_err(|x| fail(format!("{x:?}")))?;
            self.peer_wakers[*j].wake();
            self.stats.queries_sent += 1;
            pending.push((*j, p));
        }
        let mut got: [Option<Belief>; MAX_AGENTS] = [None; MAX_AGENTS];
        let mut left = pending.len();
        let mut last_check = Instant::now();
        let asked_at = Instant::now();
        while left > 0 {
            let mut progress = self.serve_queries()?;
            for (k, (j, p)) in pending.iter().enumerate() {
                if got[k].is_some() {
                    continue;
                }
                if let Some(r) = p.receive().map_err(|x| self.err(format!("answer of agent {j}: {x:?}")))? {
                    let a = *r.payload();
                    if a.header.agent as usize != *j
                        || a.header.episode != h.episode
                        || a.header.step != h.step
                        || a.eval != self.eval
                        || a.about as usize != self.id
                    {
                        return Err(self.err(format!("agent {j} answered (episode {}, step {}, about {}) to a question about (episode {}, step {}, about {})", a.header.episode, a.header.step, a.about, h.episode, h.step, self.id)));
                    }
                    let b = a.belief.decode().map_err(|x| self.err(format!("agent {j}'s belief: {x}")))?;
                    got[k] = Some(b.ok_or_else(|| {
                        self.err(format!("agent {j} has no belief about agent {} at step {}", self.id, h.step))
                    })?);
                    left -= 1;
                    progress = true;
                }
            }
            if !progress {
                if last_check.elapsed() > LIVENESS_EVERY {
                    last_check = Instant::now();
                    if !self.alive()? {
                        return Ok(false);
                    }
                }
                // half the step deadline, so that the agent that waits names the silent
                // observer before the env-server's deadline blames the waiting agent
                if asked_at.elapsed() > self.step_timeout / 2 {
                    let k = (0..pending.len()).find(|&k| got[k].is_none()).expect("one is missing");
                    let s = (self.step_timeout / 2).as_secs_f64();
                    return Err(self.err(format!(
                        "waited {s} s for agent {}'s belief at episode {} step {}: agent {} stopped or hung",
                        pending[k].0, h.episode, h.step, pending[k].0
                    )));
                }
                self.waiter.idle();
            }
        }
        let beliefs: Vec<Belief> = got[..pending.len()].iter().map(|b| b.expect("all answered")).collect();
        self.agent.receive_observer_beliefs(&beliefs).map_err(|x| self.err(x.to_string()))?;
        Ok(true)
    }

    /// False once a termination signal arrived; an error once the env-server is gone.
    fn alive(&mut self) -> Result<bool, ProcessError> {
        if self.transport.termination_requested() {
            return Ok(false);
        }
        // as in the env-server: dead when seen dead, or missing from the live nodes for a second
        let dead = self.transport.reap_dead_nodes();
        if dead.iter().any(|d| d == ENV_NODE) {
            return Err(self.err("the env-server died"));
        }
        if self.stats.observations > 0 && !self.transport.alive_nodes().iter().any(|d| d == ENV_NODE) {
            if self.env_missing_since.get_or_insert_with(Instant::now).elapsed() > Duration::from_secs(1) {
                return Err(self.err("the env-server is gone"));
            }
        } else {
            self.env_missing_since = None;
        }
        Ok(true)
    }

    /// Run until the env-server says the run is over (or a signal or a fault ends it).
    pub fn run(mut self) -> Result<ProcessStats, ProcessError> {
        let started = Instant::now();
        let mut last_check = Instant::now();
        // the env-server names a silent agent after one step_timeout; a silent env-server is
        // named after two (so that an agent does not blame it for another agent's stall). The
        // liveness check notes when the observation count last moved: no clock read per step.
        let (mut last_obs, mut seen) = (Instant::now(), 0);
        // only a centralized run asks questions: otherwise the query server is never polled
        let serves = self.agent.config().pi == maal_shared::config::PiMode::Centralized;
        let mut idle = 0u32;
        loop {
            let mut progress = serves && self.serve_queries()?;
            let next = match self.obs.receive().map_err(|x| self.err(format!("receiving obs/{}: {x:?}", self.id)))? {
                None => None,
                Some(s) => {
                    let mut o = Observation::default();
                    o.decode(s.user_header(), s.payload())
                        .map_err(|x| self.err(format!("malformed observation from the env-server: {x}")))?;
                    Some(o)
                }
            };
            if let Some(o) = next {
                progress = true;
                if o.flags & FLAG_SHUTDOWN != 0 {
                    break;
                }
                self.stats.observations += 1;
                let leaked = o.goal != NO_GOAL || (!o.done() && o.revealed_goals.iter().any(|&g| g != NO_GOAL));
                if leaked && !self.agent.has_private_goal() {
                    self.stats.foreign_goals_seen += 1;
                }
                if o.header.step == 0 {
                    self.eval = if o.is_eval() { self.eval + 1 } else { 0 };
                }
                self.agent.observe(&o).map_err(|x| self.err(x.to_string()))?;
                // this step's belief is ready: answer the questions already asked before
                // learning and acting, so the agent that asked need not wait for those
                if serves {
                    self.serve_queries()?;
                }
                // centralized P^i: the observers' beliefs at this step, the last one included
                if self.agent.wants_observer_beliefs() && !self.gather_observer_beliefs(&o)? {
                    break;
                }
                self.finish_step(&o)?;
            }
            if !progress {
                // the clock is read every 16th idle turn (each turn yields or blocks)
                idle = idle.wrapping_add(1);
                if idle.is_multiple_of(16) && last_check.elapsed() > LIVENESS_EVERY {
                    last_check = Instant::now();
                    if !self.alive()? {
                        break;
                    }
                    if self.stats.observations != seen {
                        (last_obs, seen) = (last_check, self.stats.observations);
                    }
                    if self.stats.observations > 0 && last_obs.elapsed() > 2 * self.step_timeout {
                        return Err(self.err(format!(
                            "the env-server has sent nothing for {} s: stopped or hung",
                            (2 * self.step_timeout).as_secs_f64()
                        )));
                    }
                    if self.stats.observations == 0 && started.elapsed() > self.connect_timeout {
                        return Err(self.err(format!(
                            "no observation from the env-server within {} s",
                            self.connect_timeout.as_secs()
                        )));
                    }
                }
                self.waiter.idle();
            }
        }
        self.stats.peak_rss_kib = maal_shared::heap::peak_rss_kib();
        let json = serde_json::to_vec_pretty(&self.stats).expect("stats serialise");
        atomic_write(&self.dir.root.join(format!("ipc-agent-{}.json", self.id)), &json)
            .map_err(|x| self.err(x.to_string()))?;
        Ok(self.stats)
    }
}
