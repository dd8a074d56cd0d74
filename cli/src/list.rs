//! `fovea list`: fovea services in shared memory, their types and their ports.

use std::collections::BTreeMap;

use fovea_shm::admin::{Liveness, list_services};
use fovea_shm::{CameraName, Shm};
use serde::Serialize;

#[derive(Debug, Serialize)]
struct Row {
    service: String,
    camera: String,
    topic: &'static str,
    header_type: String,
    payload_type: String,
    publishers: usize,
    max_payload_bytes: Option<usize>,
    subscribers: usize,
    max_subscribers: usize,
    history: usize,
    buffer: usize,
    nodes: Vec<String>,
}

/// Runs `fovea list`.
pub fn run(shm: &Shm, json: bool) -> anyhow::Result<()> {
    let services = list_services(shm.config())?;
    // One row per publish-subscribe service; the paired event service's nodes are the same.
    let mut rows = BTreeMap::new();
    for s in services.iter().filter(|s| s.pattern == "publish-subscribe") {
        let nodes = s
            .nodes
            .iter()
            .filter(|n| n.name != "fovea_cli")
            .map(|n| {
                let state = match n.liveness {
                    Liveness::Alive => "alive",
                    Liveness::Dead => "dead",
                    Liveness::Unknown => "unknown",
                };
                match n.pid {
                    Some(pid) => format!("{} (pid {pid}, {state})", n.name),
                    None => format!("? ({state})"),
                }
            })
            .collect();
        let camera = CameraName::new(&s.camera)?;
        let row = match shm.inspect(&camera, s.topic) {
            Ok(info) => Row {
                service: s.name.clone(),
                camera: s.camera.clone(),
                topic: s.topic.suffix(),
                header_type: info.header.name,
                payload_type: info.payload.name,
                publishers: info.publishers.len(),
                max_payload_bytes: info
                    .publishers
                    .iter()
                    .map(|p| p.max_slice_len * info.payload.size)
                    .max(),
                subscribers: info.subscribers,
                max_subscribers: info.max_subscribers,
                history: info.history,
                buffer: info.buffer,
                nodes,
            },
            Err(e) => {
                eprintln!("fovea list: {}: {e}", s.name);
                continue;
            }
        };
        rows.insert(s.name.clone(), row);
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&rows.values().collect::<Vec<_>>())?);
        return Ok(());
    }
    if rows.is_empty() {
        println!(
            "no fovea services (is fovead running, as this user, with the same iceoryx2 config?)"
        );
        return Ok(());
    }
    println!(
        "{:<24} {:<28} {:>4} {:>12} {:>7} {:>4} {:>4}  nodes",
        "service", "types (header + payload)", "pubs", "max payload", "subs", "hist", "buf"
    );
    for r in rows.values() {
        let types = if r.header_type == "()" {
            r.payload_type.clone()
        } else {
            format!("{} + [{}]", r.header_type, r.payload_type)
        };
        println!(
            "{:<24} {:<28} {:>4} {:>12} {:>3}/{:<3} {:>4} {:>4}  {}",
            r.service,
            types,
            r.publishers,
            r.max_payload_bytes.map_or("-".into(), |b| format!("{b} B")),
            r.subscribers,
            r.max_subscribers,
            r.history,
            r.buffer,
            r.nodes.join(", ")
        );
    }
    Ok(())
}
