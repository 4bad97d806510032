//! The iceoryx2 transport: every service name, every limit, and the waiting strategy, in one
//! place that every process calls, so whichever process creates a service creates it with the
//! same settings (the creator's settings win in iceoryx2; an opener only checks them).
//!
//! Services of run `R` (all under `maal/R/`):
//! - `spec`: the env-server's announcement of the domain's spec (bincode bytes, kept as history
//!   so an agent that connects later still receives it); every agent builds itself from it;
//! - `obs/<k>`: observations for agent `k`, an [`ObsHeader`] and an `[f32]` payload
//!   (publisher: env-server; subscriber: agent `k` only);
//! - `steps`: one message per agent and step, its action and its report (beliefs, `P^i`
//!   estimate, shaped reward) together, a [`StepHeader`] and an `[f64]` payload (publishers:
//!   the agents; subscriber: env-server);
//! - `query/<k>`: request-response, "agent k, what is your belief about agent i at step t"
//!   (centralized `P^i` only);
//! - `wake/<process>`: event services for the `event` waiting strategy.
//!
//! Each run also gets its own iceoryx2 file prefix, so its shared-memory files can be found and
//! removed when the run ends, and parallel runs never share a file.

use std::path::PathBuf;
use std::time::Duration;

use iceoryx2::node::{NodeView, NodeWaitFailure};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe, request_response};

use crate::wire::{BeliefAnswer, BeliefQuery, ObsHeader, StepHeader, MAX_AGENTS};

/// The iceoryx2 service flavour (inter-process, single-threaded ports).
pub type Ipc = ipc::Service;
pub type PubSub<T, H = ()> = publish_subscribe::PortFactory<Ipc, T, H>;
/// `obs/<k>`: an observation header and its values.
pub type ObsService = PubSub<[f32], ObsHeader>;
/// `steps`: an agent's step header and its payload.
pub type StepService = PubSub<[f64], StepHeader>;
/// `spec`: the announced spec.
pub type SpecService = PubSub<[u8]>;
pub type QueryService = request_response::PortFactory<Ipc, BeliefQuery, (), BeliefAnswer, ()>;

/// Node name of the env-server process.
pub const ENV_NODE: &str = "env-server";

/// Node name of agent `k`'s process.
pub fn agent_node(k: usize) -> String {
    format!("agent-{k}")
}

#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("run id {0:?}: use 1 to 40 characters from A-Z, a-z, 0-9, '-' and '_'")]
    BadRunId(String),
    #[error("iceoryx2: {what}: {detail}")]
    Ipc { what: String, detail: String },
}

fn ipc_err<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> TransportError {
    let what = what.into();
    move |e| TransportError::Ipc { what, detail: format!("{e:?}") }
}

/// Check a run id before it becomes part of service and file names.
pub fn validate_run_id(run_id: &str) -> Result<(), TransportError> {
    let ok = !run_id.is_empty()
        && run_id.len() <= 40
        && run_id.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(TransportError::BadRunId(run_id.into()))
    }
}

/// `maal/<run-id>/<service>`: the only place a service name is spelled.
pub fn service_name(run_id: &str, service: &str) -> String {
    format!("maal/{run_id}/{service}")
}

/// The run's iceoryx2 file prefix (`mx<hash>_`): short, valid as a file name, unique per run id.
pub fn run_prefix(run_id: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in run_id.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
    }
    format!("mx{h:016x}_")
}

/// The iceoryx2 configuration of a run (its own file prefix).
pub fn run_config(run_id: &str) -> Result<Config, TransportError> {
    set_log_level_from_env_or(LogLevel::Fatal);
    let mut cfg = Config::global_config().clone();
    cfg.global.prefix = FileName::new(run_prefix(run_id).as_bytes()).map_err(ipc_err("file prefix"))?;
    Ok(cfg)
}

/// How a process waits when there is nothing to receive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitStrategy {
    /// Poll, and `sched_yield` when empty (about 3 us a lockstep step on 2 cores).
    Yield,
    /// Block on the process's iceoryx2 event service; senders notify it (about 20 us a step).
    Event,
}

impl std::str::FromStr for WaitStrategy {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "yield" => Ok(WaitStrategy::Yield),
            "event" => Ok(WaitStrategy::Event),
            _ => Err(format!("unknown wait strategy {s:?}: use yield or event")),
        }
    }
}

impl WaitStrategy {
    pub fn name(self) -> &'static str {
        match self {
            WaitStrategy::Yield => "yield",
            WaitStrategy::Event => "event",
        }
    }
}

/// One process's connection to a run.
pub struct RunTransport {
    pub run_id: String,
    pub cfg: Config,
    pub node: Node<Ipc>,
    n_agents: usize,
}

impl RunTransport {
    /// The number of agents, once an agent has learnt it from the announced spec.
    pub fn set_n_agents(&mut self, n_agents: usize) {
        self.n_agents = n_agents;
    }

    /// Join run `run_id` (with `n_agents` agents) as the process named `node_name`.
    pub fn new(run_id: &str, n_agents: usize, node_name: &str) -> Result<Self, TransportError> {
        validate_run_id(run_id)?;
        set_log_level_from_env_or(LogLevel::Fatal);
        let cfg = run_config(run_id)?;
        let name: NodeName = node_name.try_into().map_err(ipc_err("node name"))?;
        let node = NodeBuilder::new().name(&name).config(&cfg).create::<Ipc>().map_err(ipc_err("create node"))?;
        Ok(RunTransport { run_id: run_id.into(), cfg, node, n_agents })
    }

    fn name(&self, service: &str) -> Result<ServiceName, TransportError> {
        ServiceName::new(&service_name(&self.run_id, service)).map_err(ipc_err(format!("service name {service}")))
    }

    // Room for every agent, the env-server and a few extra ports (tests attach rogue or
    // eavesdropping ports to prove what is and is not accepted).
    fn max_nodes(&self) -> usize {
        self.n_agents + 6
    }

    /// `obs/<k>`.
    pub fn observations(&self, k: usize) -> Result<ObsService, TransportError> {
        self.node
            .service_builder(&self.name(&format!("obs/{k}"))?)
            .publish_subscribe::<[f32]>()
            .user_header::<ObsHeader>()
            .max_publishers(4)
            .max_subscribers(4)
            .max_nodes(self.max_nodes())
            .subscriber_max_buffer_size(8)
            .open_or_create()
            .map_err(ipc_err(format!("open obs/{k}")))
    }

    /// `steps`: every agent's action and report, one message per agent per step.
    pub fn steps(&self) -> Result<StepService, TransportError> {
        self.node
            .service_builder(&self.name("steps")?)
            .publish_subscribe::<[f64]>()
            .user_header::<StepHeader>()
            .max_publishers(self.n_agents + 4)
            .max_subscribers(4)
            .max_nodes(self.max_nodes())
            .subscriber_max_buffer_size(4 * self.n_agents + 8)
            .open_or_create()
            .map_err(ipc_err("open steps"))
    }

    /// `spec`: the env-server's announcement. Its limits do not depend on the number of agents
    /// (an agent opens it before it knows that number).
    pub fn spec(&self) -> Result<SpecService, TransportError> {
        self.node
            .service_builder(&self.name("spec")?)
            .publish_subscribe::<[u8]>()
            .history_size(1)
            .subscriber_max_buffer_size(1)
            .max_publishers(2)
            .max_subscribers(MAX_AGENTS + 6)
            .max_nodes(MAX_AGENTS + 8)
            .open_or_create()
            .map_err(ipc_err("open spec"))
    }

    /// `query/<k>`: questions to agent `k` about its beliefs.
    pub fn queries(&self, k: usize) -> Result<QueryService, TransportError> {
        self.node
            .service_builder(&self.name(&format!("query/{k}"))?)
            .request_response::<BeliefQuery, BeliefAnswer>()
            .max_clients(self.n_agents + 2)
            .max_servers(1)
            .max_active_requests_per_client(4)
            .max_response_buffer_size(4)
            .max_nodes(self.max_nodes())
            .open_or_create()
            .map_err(ipc_err(format!("open query/{k}")))
    }

    fn wake(&self, process: &str) -> Result<event::PortFactory<Ipc>, TransportError> {
        self.node
            .service_builder(&self.name(&format!("wake/{process}"))?)
            .event()
            .max_notifiers(self.n_agents + 4)
            .max_listeners(4)
            .max_nodes(self.max_nodes())
            .open_or_create()
            .map_err(ipc_err(format!("open wake/{process}")))
    }

    /// A waiter for this process (`process` is its node name).
    pub fn waiter(&self, strategy: WaitStrategy, process: &str) -> Result<Waiter, TransportError> {
        let listener = match strategy {
            WaitStrategy::Yield => None,
            WaitStrategy::Event => {
                Some(self.wake(process)?.listener_builder().create().map_err(ipc_err("create listener"))?)
            }
        };
        Ok(Waiter { listener })
    }

    /// Something that wakes the process `process` in `event` mode (a no-op in `yield` mode).
    pub fn waker(&self, strategy: WaitStrategy, process: &str) -> Result<Waker, TransportError> {
        let notifier = match strategy {
            WaitStrategy::Yield => None,
            WaitStrategy::Event => {
                Some(self.wake(process)?.notifier_builder().create().map_err(ipc_err("create notifier"))?)
            }
        };
        Ok(Waker { notifier })
    }

    /// Names of the run's processes that died (killed, crashed) since the last call; their
    /// stale resources are removed.
    pub fn reap_dead_nodes(&self) -> Vec<String> {
        let mut dead = Vec::new();
        let _ = Node::<Ipc>::list(&self.cfg, |state| {
            if let NodeState::Dead(view) = state {
                let name = view
                    .details()
                    .as_ref()
                    .map(|d| d.name().as_str().to_string())
                    .unwrap_or_else(|| "<unnamed>".into());
                let _ = view.try_remove_stale_resources();
                dead.push(name);
            }
            CallbackProgression::Continue
        });
        dead
    }

    /// Names of the run's live processes.
    pub fn alive_nodes(&self) -> Vec<String> {
        let mut alive = Vec::new();
        let _ = Node::<Ipc>::list(&self.cfg, |state| {
            if let NodeState::Alive(view) = state {
                if let Some(d) = view.details().as_ref() {
                    alive.push(d.name().as_str().to_string());
                }
            }
            CallbackProgression::Continue
        });
        alive
    }

    /// Whether SIGINT or SIGTERM arrived (iceoryx2 captures them once a process has waited on its
    /// node; the first call installs that handler).
    pub fn termination_requested(&self) -> bool {
        matches!(
            self.node.wait(Duration::ZERO),
            Err(NodeWaitFailure::TerminationRequest) | Err(NodeWaitFailure::Interrupt)
        )
    }
}

/// Waits for the next message.
pub struct Waiter {
    listener: Option<Listener<Ipc>>,
}

impl Waiter {
    /// Nothing to receive: give the core away (yield) or sleep until notified (event; at most
    /// 10 ms, so liveness checks still run).
    pub fn idle(&self) {
        match &self.listener {
            None => std::thread::yield_now(),
            Some(l) => {
                let _ = l.timed_wait(|_| {}, Duration::from_millis(10));
            }
        }
    }
}

/// Wakes one process after a message was sent to it (`event` mode).
pub struct Waker {
    notifier: Option<Notifier<Ipc>>,
}

impl Waker {
    pub fn wake(&self) {
        if let Some(n) = &self.notifier {
            let _ = n.notify();
        }
    }
}

/// Every file of the run's iceoryx2 prefix still on disk (shared memory and bookkeeping).
pub fn run_files(run_id: &str) -> Vec<PathBuf> {
    let prefix = run_prefix(run_id);
    let mut out = Vec::new();
    let mut stack = vec![PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().to_string();
            if p.is_dir() {
                stack.push(p.clone());
            }
            if name.starts_with(&prefix) {
                out.push(p);
            }
        }
    }
    out
}

/// After every process of the run has ended: remove what dead processes left behind, the
/// per-prefix management segment iceoryx2 never removes, and any file of the run's prefix.
pub fn remove_run_files(run_id: &str) {
    if let Ok(cfg) = run_config(run_id) {
        let _ = Node::<Ipc>::list(&cfg, |state| {
            if let NodeState::Dead(view) = state {
                let _ = view.try_remove_stale_resources();
            }
            CallbackProgression::Continue
        });
        // SAFETY: called only once no process of this run (this prefix) is alive.
        unsafe {
            let _ = iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(&cfg);
        }
    }
    for p in run_files(run_id) {
        if p.is_dir() {
            let _ = std::fs::remove_dir_all(&p);
        } else {
            let _ = std::fs::remove_file(&p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_prefixes() {
        assert_eq!(service_name("r1", "obs/0"), "maal/r1/obs/0");
        assert!(validate_run_id("run-1_a").is_ok());
        assert!(validate_run_id("a/b").is_err());
        assert!(validate_run_id("").is_err());
        assert_ne!(run_prefix("a"), run_prefix("b"));
        assert_eq!(run_prefix("a").len(), 19);
    }

    #[test]
    fn publish_subscribe_round_trip_and_cleanup() {
        let run = format!("unit-{}", std::process::id());
        {
            let t = RunTransport::new(&run, 2, "test").unwrap();
            let svc = t.observations(1).unwrap();
            let sub = svc.subscriber_builder().create().unwrap();
            let publ = svc.publisher_builder().initial_max_slice_len(3).create().unwrap();
            let mut sample = publ.loan_slice(3).unwrap();
            sample.user_header_mut().header.step = 7;
            sample.payload_mut().copy_from_slice(&[1.0, 2.0, 3.0]);
            sample.send().unwrap();
            let got = sub.receive().unwrap().expect("a sample");
            assert_eq!(got.user_header().header.step, 7);
            assert_eq!(got.payload(), &[1.0, 2.0, 3.0]);
            assert!(!run_files(&run).is_empty());
        }
        remove_run_files(&run);
        assert!(run_files(&run).is_empty(), "{:?}", run_files(&run));
    }
}
