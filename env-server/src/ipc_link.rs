//! The env-server's [`AgentLink`] over iceoryx2: observation `t` goes to each agent's own
//! `obs/<k>` service; exactly one action (unless the episode is over) and one report per agent
//! come back on `actions` and `beliefs`. Every message is checked against (episode, step,
//! agent id) and anything that does not match ends the run with an error naming the sender.
//! While it waits, the link checks every 200 ms whether an agent process died.

use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::PortFactory as _;

use maal_shared::rundir::RunDir;
use maal_shared::spec::{EnvSpec, Space};
use maal_shared::transport::{agent_node, Ipc, PubSub, RunTransport, WaitStrategy, Waiter, Waker, ENV_NODE};
use maal_shared::wire::{ActionData, ActionMsg, Observation, StepReport, FLAG_SHUTDOWN, MAX_AGENTS};

use crate::session::{AgentLink, LinkError};

const LIVENESS_EVERY: Duration = Duration::from_millis(200);
const MISSING_LIMIT: Duration = Duration::from_millis(1000);

fn link_err(e: impl std::fmt::Display) -> LinkError {
    LinkError { agent: None, message: e.to_string() }
}

pub struct IpcLink {
    transport: RunTransport,
    spec: EnvSpec,
    _obs_services: Vec<PubSub<Observation>>,
    obs: Vec<Publisher<Ipc, Observation, ()>>,
    actions: Subscriber<Ipc, ActionMsg, ()>,
    reports: Subscriber<Ipc, StepReport, ()>,
    _services: (PubSub<ActionMsg>, PubSub<StepReport>),
    wakers: Vec<Waker>,
    waiter: Waiter,
    last_check: Instant,
    missing_since: [Option<Instant>; MAX_AGENTS],
}

impl IpcLink {
    /// Open the run's services and wait until every agent is connected.
    pub fn connect(run_id: &str, spec: &EnvSpec, wait: WaitStrategy, timeout: Duration) -> Result<Self, LinkError> {
        let n = spec.n_agents();
        let transport = RunTransport::new(run_id, n, ENV_NODE).map_err(link_err)?;
        let actions_svc = transport.actions().map_err(link_err)?;
        let reports_svc = transport.reports().map_err(link_err)?;
        let actions =
            actions_svc.subscriber_builder().create().map_err(|e| link_err(format!("actions subscriber: {e:?}")))?;
        let reports =
            reports_svc.subscriber_builder().create().map_err(|e| link_err(format!("beliefs subscriber: {e:?}")))?;
        let mut obs_services = Vec::new();
        let mut obs = Vec::new();
        let mut wakers = Vec::new();
        for k in 0..n {
            let svc = transport.observations(k).map_err(link_err)?;
            obs.push(svc.publisher_builder().create().map_err(|e| link_err(format!("obs/{k} publisher: {e:?}")))?);
            obs_services.push(svc);
            wakers.push(transport.waker(wait, &agent_node(k)).map_err(link_err)?);
        }
        let waiter = transport.waiter(wait, ENV_NODE).map_err(link_err)?;
        // an agent opens its observation subscriber first and its publishers last, so once every
        // agent publishes on both `actions` and `beliefs`, every agent is ready (eavesdroppers on
        // an observation service publish nothing and cannot fake this)
        let t0 = Instant::now();
        let ready = |svc_a: &PubSub<ActionMsg>, svc_r: &PubSub<StepReport>| {
            svc_a.dynamic_config().number_of_publishers() >= n && svc_r.dynamic_config().number_of_publishers() >= n
        };
        while !ready(&actions_svc, &reports_svc) {
            if transport.termination_requested() {
                return Err(link_err("interrupted while waiting for the agents to connect"));
            }
            if t0.elapsed() > timeout {
                let alive = transport.alive_nodes();
                let names: Vec<String> = (0..n)
                    .filter(|&k| !alive.contains(&agent_node(k)))
                    .map(|k| format!("{k} ({})", spec.agents[k].name))
                    .collect();
                let which = if names.is_empty() {
                    "some agents are up but never finished connecting".to_string()
                } else {
                    names.join(", ")
                };
                return Err(link_err(format!("agents not connected after {} s: {which}", timeout.as_secs())));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(IpcLink {
            transport,
            spec: spec.clone(),
            _obs_services: obs_services,
            obs,
            actions,
            reports,
            _services: (actions_svc, reports_svc),
            wakers,
            waiter,
            last_check: Instant::now(),
            missing_since: [None; MAX_AGENTS],
        })
    }

    /// Tell every agent the run is over.
    pub fn shutdown(&mut self) {
        for (k, p) in self.obs.iter().enumerate() {
            let mut o = Observation::empty(k, self.spec.n_agents());
            o.flags = FLAG_SHUTDOWN;
            let _ = p.send_copy(o);
            self.wakers[k].wake();
        }
    }

    fn name(&self, k: usize) -> String {
        format!("agent {k} ({})", self.spec.agents[k].name)
    }

    fn check_liveness(&mut self) -> Result<(), LinkError> {
        if self.last_check.elapsed() < LIVENESS_EVERY {
            return Ok(());
        }
        self.last_check = Instant::now();
        // A node seen dead is dead. A dead node may also have been reaped already by another
        // process of the run, so a node missing from the live ones for MISSING_LIMIT counts as
        // dead too (not at once: a listing can miss a live node that is busy or under load).
        let dead = self.transport.reap_dead_nodes();
        let alive = self.transport.alive_nodes();
        for k in 0..self.spec.n_agents() {
            let name = agent_node(k);
            if dead.contains(&name) {
                return Err(LinkError::agent(k, format!("{} died (its process is gone)", self.name(k))));
            }
            if alive.contains(&name) {
                self.missing_since[k] = None;
            } else if self.missing_since[k].get_or_insert_with(Instant::now).elapsed() > MISSING_LIMIT {
                return Err(LinkError::agent(k, format!("{} died (its process is gone)", self.name(k))));
            }
        }
        if self.transport.termination_requested() {
            return Err(link_err("interrupted by a signal"));
        }
        Ok(())
    }

    /// Check a message header from `id` against the observation it answers.
    fn check_header(
        &self,
        what: &str,
        id: u32,
        episode: u64,
        step: u32,
        obs: &[Observation],
    ) -> Result<usize, LinkError> {
        let n = self.spec.n_agents();
        let k = id as usize;
        if k >= n {
            return Err(link_err(format!("{what} from unknown agent id {id} (this run has agents 0..{n})")));
        }
        let h = obs[k].header;
        if episode != h.episode || step != h.step {
            return Err(LinkError::agent(
                k,
                format!(
                    "{what} from {} for episode {episode} step {step}, expected episode {} step {}",
                    self.name(k),
                    h.episode,
                    h.step
                ),
            ));
        }
        Ok(k)
    }
}

impl AgentLink for IpcLink {
    fn exchange(
        &mut self,
        obs: &[Observation],
        actions: &mut [ActionData],
        reports: &mut [StepReport],
    ) -> Result<(), LinkError> {
        let n = self.spec.n_agents();
        for (k, (publisher, o)) in self.obs.iter().zip(obs).enumerate() {
            publisher.send_copy(*o).map_err(|e| link_err(format!("sending obs/{k}: {e:?}")))?;
            self.wakers[k].wake();
        }
        let expect_actions = !obs[0].done();
        let mut got_action = [!expect_actions; MAX_AGENTS];
        let mut got_report = [false; MAX_AGENTS];
        let (mut n_act, mut n_rep) = (if expect_actions { 0 } else { n }, 0);
        while n_act < n || n_rep < n {
            let mut progress = false;
            while let Some(s) = self.actions.receive().map_err(|e| link_err(format!("receiving actions: {e:?}")))? {
                progress = true;
                let m = *s;
                let k = self.check_header("action", m.header.agent, m.header.episode, m.header.step, obs)?;
                if got_action[k] {
                    let why = if expect_actions {
                        "a second action for this step"
                    } else {
                        "an action after the episode ended"
                    };
                    return Err(LinkError::agent(k, format!("{} sent {why}", self.name(k))));
                }
                match &self.spec.agents[k].action {
                    Space::Discrete { n: n_actions } => {
                        if !matches!(m.action.discrete_index(), Some(a) if a < *n_actions) || m.action.dim != 0 {
                            return Err(LinkError::agent(
                                k,
                                format!(
                                    "{} sent action {:?}, outside 0..{n_actions}",
                                    self.name(k),
                                    m.action.discrete_index()
                                ),
                            ));
                        }
                    }
                    Space::Box { low, high, shape } => {
                        let v = &m.action.continuous[..(m.action.dim as usize).min(m.action.continuous.len())];
                        if m.action.dim as usize != *shape || !v.iter().all(|x| (*low..=*high).contains(x)) {
                            return Err(LinkError::agent(
                                k,
                                format!("{} sent action {v:?}, outside [{low}, {high}]^{shape}", self.name(k)),
                            ));
                        }
                    }
                }
                actions[k] = m.action;
                got_action[k] = true;
                n_act += 1;
            }
            while let Some(s) = self.reports.receive().map_err(|e| link_err(format!("receiving beliefs: {e:?}")))? {
                progress = true;
                let r = *s;
                let k = self.check_header("belief report", r.header.agent, r.header.episode, r.header.step, obs)?;
                if got_report[k] {
                    return Err(LinkError::agent(
                        k,
                        format!("{} sent a second belief report for this step", self.name(k)),
                    ));
                }
                reports[k] = r;
                got_report[k] = true;
                n_rep += 1;
            }
            if !progress {
                self.check_liveness()?;
                self.waiter.idle();
            }
        }
        Ok(())
    }

    fn checkpoint(&mut self, dir: &RunDir, episodes: u64) -> Result<(), LinkError> {
        // agents write their checkpoint before their last report of the episode
        for k in 0..self.spec.n_agents() {
            let p = dir.agent_checkpoint(episodes, k);
            if !p.exists() {
                return Err(LinkError::agent(
                    k,
                    format!(
                        "{} reported the end of episode {} without its checkpoint {}",
                        self.name(k),
                        episodes - 1,
                        p.display()
                    ),
                ));
            }
        }
        Ok(())
    }
}
