//! Crash and restart: after `kill -9` the daemon's shared-memory resources stay behind; the next
//! start removes them (dead-node cleanup) and serves again, and a client that kept its
//! subscription across the crash receives the new daemon's frames.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::time::{Duration, Instant};

use fovea_shm::admin::{Liveness, list_services};
use fovea_shm::{CameraName, Shm, Topic};
use fovea_system_tests::{DEFAULT_BODY, Daemon, Domain};

#[test]
fn a_killed_daemon_is_cleaned_up_by_the_next_start() {
    let domain = Domain::new();
    let config = domain.daemon_config(DEFAULT_BODY);
    let mut first = Daemon::spawn(&config, &[]);
    first.wait_for("ready: first frame published", Duration::from_secs(30));

    let shm = Shm::new("survivor", &domain.shm_config()).unwrap();
    let roi = shm.frame_subscriber(&CameraName::new("mock0").unwrap(), Topic::Roi).unwrap();
    assert!(roi.next(Duration::from_secs(5)).unwrap().is_some());

    first.signal("KILL");
    first.wait(Duration::from_secs(5));
    // The dead daemon's nodes are still registered.
    std::thread::sleep(Duration::from_millis(200));
    let dead = list_services(shm.config())
        .unwrap()
        .iter()
        .flat_map(|s| s.nodes.clone())
        .filter(|n| n.liveness == Liveness::Dead)
        .count();
    assert!(dead > 0, "expected dead nodes after SIGKILL");
    while roi.try_next().unwrap().is_some() {}

    let mut second = Daemon::spawn(&config, &[]);
    second.wait_for("ready: first frame published", Duration::from_secs(30));
    let log = second.log();
    assert!(log.contains("cleaned up dead iceoryx2 nodes"), "{log}");

    // The subscription made before the crash now delivers the new daemon's frames.
    let start = Instant::now();
    let mut got = None;
    while start.elapsed() < Duration::from_secs(10) && got.is_none() {
        got = roi.next(Duration::from_millis(200)).unwrap().map(|f| f.header().sequence);
    }
    assert!(got.is_some(), "the surviving client received nothing from the restarted daemon");
    assert_eq!(roi.publishers(), 1);

    let (status, log) = second.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
}
