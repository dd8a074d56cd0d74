//! Housekeeping: dead-node cleanup and service listing.

use iceoryx2::node::NodeView as _;
use iceoryx2::prelude::*;

use crate::error::ShmError;

use crate::services::{CameraName, Topic, parse_service_name, service_name};

/// Name of the daemon's node that publishes `fovea/<camera>/stats`: clients find the daemon
/// (its process and whether it lives) by it.
pub const DAEMON_STATS_NODE: &str = "fovead_stats";
/// The loaded iceoryx2 configuration ([`crate::ShmConfig::load`]) that housekeeping works on.
pub use iceoryx2::config::Config;

/// Removes the shared-memory resources of every node whose process died without cleaning up
/// (SIGKILL, power loss). Returns how many nodes were removed.
///
/// # Errors
/// [`ShmError::Transfer`] when the node list cannot be read.
pub fn cleanup_dead_nodes(config: &Config) -> Result<usize, ShmError> {
    let mut removed = 0;
    Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            let name = view.details().as_ref().map(|d| d.name().as_str().to_owned());
            match view.try_remove_stale_resources() {
                Ok(()) => {
                    removed += 1;
                    tracing::info!(node = ?name, "removed stale resources of a dead node");
                }
                Err(e) => tracing::warn!(node = ?name, error = ?e, "could not remove a dead node"),
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| ShmError::Transfer {
        service: "(nodes)".into(),
        op: "list",
        reason: format!("{e:?}"),
    })?;
    Ok(removed)
}

/// Liveness of a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Liveness {
    /// Its process runs.
    Alive,
    /// Its process died; its resources await cleanup.
    Dead,
    /// Not accessible to this user, or inconsistent.
    Unknown,
}

/// A node attached to a service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// Node name.
    pub name: String,
    /// Process id.
    pub pid: Option<i32>,
    /// Executable name.
    pub executable: String,
    /// Liveness.
    pub liveness: Liveness,
}

/// A fovea service found in shared memory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceEntry {
    /// Full name, `fovea/<camera>/<topic>`.
    pub name: String,
    /// Camera.
    pub camera: String,
    /// Topic.
    pub topic: Topic,
    /// `publish-subscribe` or `event`.
    pub pattern: &'static str,
    /// Nodes attached.
    pub nodes: Vec<NodeInfo>,
}

/// Lists the fovea services (publish-subscribe and event) under `config`, sorted by name.
///
/// # Errors
/// [`ShmError::Transfer`] when the service directory cannot be read.
pub fn list_services(config: &Config) -> Result<Vec<ServiceEntry>, ShmError> {
    let mut out = Vec::new();
    ipc::Service::list(config, |details| {
        let name = details.static_details.name().as_str().to_owned();
        use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Pattern;
        let pattern = match details.static_details.messaging_pattern() {
            Pattern::PublishSubscribe(_) => "publish-subscribe",
            Pattern::Event(_) => "event",
            _ => return CallbackProgression::Continue,
        };
        let Some((camera, topic)) = parse_service_name(&name) else {
            return CallbackProgression::Continue;
        };
        let nodes = details
            .dynamic_details
            .map(|d| d.nodes.iter().map(node_info).collect())
            .unwrap_or_default();
        out.push(ServiceEntry { name, camera, topic, pattern, nodes });
        CallbackProgression::Continue
    })
    .map_err(|e| ShmError::Transfer {
        service: "(services)".into(),
        op: "list",
        reason: format!("{e:?}"),
    })?;
    out.sort_by(|a, b| (&a.name, a.pattern).cmp(&(&b.name, b.pattern)));
    Ok(out)
}

fn node_info(state: &NodeState<ipc::Service>) -> NodeInfo {
    let (details, liveness) = match state {
        NodeState::Alive(v) => (v.details().clone(), Liveness::Alive),
        NodeState::Dead(v) => (v.details().clone(), Liveness::Dead),
        NodeState::Inaccessible(_) | NodeState::Undefined(_) => (None, Liveness::Unknown),
    };
    match details {
        Some(d) => NodeInfo {
            name: d.name().as_str().to_owned(),
            pid: Some(d.process_id().value()),
            executable: d.executable().to_string(),
            liveness,
        },
        None => NodeInfo { name: String::new(), pid: None, executable: String::new(), liveness },
    }
}

/// The daemon serving `camera` as its statistics service shows it: the node named
/// [`DAEMON_STATS_NODE`] attached to `fovea/<camera>/stats`, a live one first. `None` when there
/// is none (never started, or its node removed after it died). A daemon killed with SIGKILL
/// shows as [`Liveness::Dead`] at once (iceoryx2's node monitoring).
///
/// # Errors
/// [`ShmError::Transfer`] when the service directory cannot be read.
pub fn daemon_node(config: &Config, camera: &CameraName) -> Result<Option<NodeInfo>, ShmError> {
    let stats = service_name(camera, Topic::Stats);
    let mut nodes: Vec<NodeInfo> = list_services(config)?
        .into_iter()
        .filter(|s| s.name == stats && s.pattern == "publish-subscribe")
        .flat_map(|s| s.nodes)
        .filter(|n| n.name == DAEMON_STATS_NODE)
        .collect();
    nodes.sort_by_key(|n| n.liveness != Liveness::Alive);
    Ok(nodes.into_iter().next())
}
