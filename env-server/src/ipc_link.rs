//! The env-server's [`AgentLink`] over iceoryx2. At connect it announces the spec on `spec`;
//! then observation `t` goes to each agent's own `obs/<k>` service, written into a loaned
//! sample of the length the spec gives, and exactly one message per agent comes back on
//! `steps` (its action, unless the episode is over, and its report). Every message is checked
//! against (episode, step, agent id) and its layout; anything that does not match ends the run
//! with an error naming the sender. While it waits, the link checks every 200 ms whether an
//! agent process died, and names an agent that is alive but has not answered a step within the
//! run's `step_timeout` (stopped, hung, swapped out).

use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::PortFactory as _;

use maal_shared::rundir::RunDir;
use maal_shared::spec::{EnvSpec, Space};
use maal_shared::transport::{
    agent_node, Ipc, ObsService, RunTransport, SpecService, StepService, WaitStrategy, Waiter, Waker, ENV_NODE,
};
use maal_shared::wire::{
    decode_step, encode_spec, ActionData, ObsHeader, Observation, StepHeader, StepReport, WireLayout, FLAG_SHUTDOWN,
    MAX_AGENTS,
};

use crate::session::{AgentLink, LinkError};

const LIVENESS_EVERY: Duration = Duration::from_millis(200);
const MISSING_LIMIT: Duration = Duration::from_millis(1000);

/// `30`, `0.5`: seconds as a person writes them.
pub fn fmt_secs(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s.fract() == 0.0 {
        format!("{s:.0}")
    } else {
        format!("{s}")
    }
}

fn link_err(e: impl std::fmt::Display) -> LinkError {
    LinkError { agent: None, message: e.to_string() }
}

pub struct IpcLink {
    transport: RunTransport,
    spec: EnvSpec,
    layout: WireLayout,
    _spec_service: SpecService,
    spec_publisher: Publisher<Ipc, [u8], ()>,
    _obs_services: Vec<ObsService>,
    obs: Vec<Publisher<Ipc, [f32], ObsHeader>>,
    steps: Subscriber<Ipc, [f64], StepHeader>,
    _steps_service: StepService,
    wakers: Vec<Waker>,
    waiter: Waiter,
    last_check: Instant,
    missing_since: [Option<Instant>; MAX_AGENTS],
    step_timeout: Duration,
    run_dir: Option<std::path::PathBuf>,
}

impl IpcLink {
    /// Open the run's services, announce the spec, and wait until every agent is connected.
    pub fn connect(run_id: &str, spec: &EnvSpec, wait: WaitStrategy, timeout: Duration) -> Result<Self, LinkError> {
        let n = spec.n_agents();
        WireLayout::check_bounds(spec).map_err(|e| link_err(format!("domain {}: {e}", spec.domain)))?;
        let layout = WireLayout::of(spec);
        let transport = RunTransport::new(run_id, n, ENV_NODE).map_err(link_err)?;
        let spec_svc = transport.spec().map_err(link_err)?;
        let announced = encode_spec(spec);
        let spec_publisher = spec_svc
            .publisher_builder()
            .initial_max_slice_len(announced.len())
            .create()
            .map_err(|e| link_err(format!("spec publisher: {e:?}")))?;
        let mut sample =
            spec_publisher.loan_slice(announced.len()).map_err(|e| link_err(format!("loaning the spec: {e:?}")))?;
        sample.payload_mut().copy_from_slice(&announced);
        sample.send().map_err(|e| link_err(format!("announcing the spec: {e:?}")))?;
        let steps_svc = transport.steps().map_err(link_err)?;
        let steps =
            steps_svc.subscriber_builder().create().map_err(|e| link_err(format!("steps subscriber: {e:?}")))?;
        let mut obs_services = Vec::new();
        let mut obs = Vec::new();
        let mut wakers = Vec::new();
        for k in 0..n {
            let svc = transport.observations(k).map_err(link_err)?;
            let p = svc
                .publisher_builder()
                .initial_max_slice_len(layout.obs_len[k])
                .create()
                .map_err(|e| link_err(format!("obs/{k} publisher: {e:?}")))?;
            obs.push(p);
            obs_services.push(svc);
            wakers.push(transport.waker(wait, &agent_node(k)).map_err(link_err)?);
        }
        let waiter = transport.waiter(wait, ENV_NODE).map_err(link_err)?;
        // an agent opens its observation subscriber first and its `steps` publisher last, so once
        // every agent publishes on `steps`, every agent is ready (eavesdroppers on an observation
        // service publish nothing and cannot fake this)
        let t0 = Instant::now();
        let ready = |svc: &StepService| svc.dynamic_config().number_of_publishers() >= n;
        while !ready(&steps_svc) {
            // hands the announcement (kept as history) to agents that subscribed since
            let _ = spec_publisher.update_connections();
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
            layout,
            _spec_service: spec_svc,
            spec_publisher,
            _obs_services: obs_services,
            obs,
            steps,
            _steps_service: steps_svc,
            wakers,
            waiter,
            last_check: Instant::now(),
            missing_since: [None; MAX_AGENTS],
            step_timeout: Duration::from_secs(30),
            run_dir: None,
        })
    }

    /// The run directory, where the agent processes leave their learners' last losses
    /// (`learner-<k>.txt`) for the progress line.
    pub fn with_run_dir(mut self, dir: &std::path::Path) -> Self {
        self.run_dir = Some(dir.to_path_buf());
        self
    }

    /// How long an agent may take to answer one step before it is named stopped or hung.
    pub fn with_step_timeout(mut self, timeout: Duration) -> Self {
        self.step_timeout = timeout;
        self
    }

    /// Tell every agent the run is over.
    pub fn shutdown(&mut self) {
        for (k, p) in self.obs.iter().enumerate() {
            let mut o = Observation::empty(k, self.spec.n_agents());
            o.flags = FLAG_SHUTDOWN;
            if let Ok(mut sample) = p.loan_slice(o.encoded_len(&self.layout)) {
                *sample.user_header_mut() = o.encode(&self.layout, sample.payload_mut());
                let _ = sample.send();
            }
            self.wakers[k].wake();
        }
        let _ = self.spec_publisher.update_connections();
    }

    /// Agent `k`'s action must lie in its declared action space.
    fn check_action(&self, k: usize, a: &ActionData) -> Result<(), LinkError> {
        match &self.spec.agents[k].action {
            Space::Discrete { n: n_actions } => {
                if !matches!(a.discrete_index(), Some(i) if i < *n_actions) || a.dim != 0 {
                    return Err(LinkError::agent(
                        k,
                        format!("{} sent action {:?}, outside 0..{n_actions}", self.name(k), a.discrete_index()),
                    ));
                }
            }
            Space::Box { low, high, shape } => {
                let v = &a.continuous[..(a.dim as usize).min(a.continuous.len())];
                if a.dim as usize != *shape || !v.iter().all(|x| (*low..=*high).contains(x)) {
                    return Err(LinkError::agent(
                        k,
                        format!("{} sent action {v:?}, outside [{low}, {high}]^{shape}", self.name(k)),
                    ));
                }
            }
        }
        Ok(())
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
            // loaned from the shared memory, of the length the spec gives, and written there
            let mut sample = publisher
                .loan_slice(o.encoded_len(&self.layout))
                .map_err(|e| link_err(format!("loaning an obs/{k} sample: {e:?}")))?;
            *sample.user_header_mut() = o.encode(&self.layout, sample.payload_mut());
            sample.send().map_err(|e| link_err(format!("sending obs/{k}: {e:?}")))?;
            self.wakers[k].wake();
        }
        // the step's deadline runs from the first time the link finds nothing to receive (no
        // clock read on a step that is answered at once)
        let mut waiting_since: Option<Instant> = None;
        let mut idle = 0u32;
        let expect_actions = !obs[0].done();
        let mut got = [false; MAX_AGENTS];
        let mut n_got = 0;
        let mut action = ActionData::NONE;
        while n_got < n {
            let mut progress = false;
            while let Some(s) = self.steps.receive().map_err(|e| link_err(format!("receiving steps: {e:?}")))? {
                progress = true;
                let h = *s.user_header();
                let k = self.check_header("message", h.header.agent, h.header.episode, h.header.step, obs)?;
                if got[k] {
                    return Err(LinkError::agent(k, format!("{} sent a second message for this step", self.name(k))));
                }
                if h.n_goals as usize != self.layout.n_goals || s.payload().len() > self.layout.step_len[k] {
                    return Err(LinkError::agent(
                        k,
                        format!(
                            "{} sent a message for {} goals with {} values (this run: {} goals, at most {} values)",
                            self.name(k),
                            h.n_goals,
                            s.payload().len(),
                            self.layout.n_goals,
                            self.layout.step_len[k]
                        ),
                    ));
                }
                decode_step(&h, s.payload(), &mut action, &mut reports[k])
                    .map_err(|e| LinkError::agent(k, format!("{} sent a malformed message: {e}", self.name(k))))?;
                if expect_actions {
                    self.check_action(k, &action)?;
                } else if action != ActionData::NONE {
                    return Err(LinkError::agent(
                        k,
                        format!("{} sent an action after the episode ended", self.name(k)),
                    ));
                }
                actions[k] = action;
                got[k] = true;
                n_got += 1;
            }
            if !progress {
                // the clocks are read every 16th idle turn (each turn yields or blocks)
                idle = idle.wrapping_add(1);
                let check = idle.is_multiple_of(16);
                if check {
                    self.check_liveness()?;
                }
                if check && waiting_since.get_or_insert_with(Instant::now).elapsed() > self.step_timeout {
                    // alive (the check above) but silent: stopped, hung, or swapped out
                    let silent: Vec<usize> = (0..n).filter(|&k| !got[k]).collect();
                    let h = obs[silent[0]].header;
                    let names: Vec<String> = silent.iter().map(|&k| self.name(k)).collect();
                    return Err(LinkError::agent(
                        silent[0],
                        format!(
                            "{} {} not answered episode {} step {} for {} s: stopped or hung",
                            names.join(", "),
                            if silent.len() == 1 { "has" } else { "have" },
                            h.episode,
                            h.step,
                            fmt_secs(self.step_timeout)
                        ),
                    ));
                }
                self.waiter.idle();
            }
        }
        Ok(())
    }

    fn learner_note(&self) -> Option<String> {
        let dir = self.run_dir.as_ref()?;
        let losses: Vec<String> = (0..self.spec.n_agents())
            .filter_map(|k| std::fs::read_to_string(dir.join(format!("learner-{k}.txt"))).ok())
            .map(|t| t.trim().to_string())
            .collect();
        (!losses.is_empty()).then(|| format!("loss {}", losses.join(" ")))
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
