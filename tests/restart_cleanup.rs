//! Crash and restart: after `kill -9` the daemon's shared-memory resources stay behind; the next
//! start removes them (dead-node cleanup) and serves again, and a client that kept its
//! subscription across the crash receives the new daemon's frames. Also crowded services: idle
//! clients holding every subscriber slot, and a second daemon on the same camera, are named as
//! such, and the operator still gets the daemon's statistics; a client killed while attached
//! is removed by the running daemon.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::time::{Duration, Instant};

use fovea_shm::admin::{Liveness, list_services};
use fovea_shm::{CameraName, Shm, ShmError, Topic};
use fovea_system_tests::{DEFAULT_BODY, Daemon, Domain};

/// Nodes attached to this domain's services whose processes died.
fn dead_nodes(shm: &Shm) -> usize {
    list_services(shm.config())
        .unwrap()
        .iter()
        .flat_map(|s| s.nodes.iter())
        .filter(|n| n.liveness == Liveness::Dead)
        .count()
}

#[test]
fn a_killed_daemon_is_cleaned_up_by_the_next_start() {
    let domain = Domain::new();
    let config = domain.daemon_config(DEFAULT_BODY);
    let mut first = Daemon::spawn(&config, &[]);
    first.wait_for("ready: first frame published", Duration::from_secs(30));

    let shm = Shm::new("survivor", &domain.shm_config()).unwrap();
    let roi = shm.frame_subscriber(&CameraName::new("mock0").unwrap(), Topic::Roi).unwrap();
    let before = *roi.next(Duration::from_secs(5)).unwrap().unwrap().header();

    // An operator watching: fovea stat must say within a second that the daemon is gone, and
    // that it restarted when it comes back.
    let mut stat = std::process::Command::new(fovea_system_tests::bin("fovea"))
        .args(["stat", "--json", "--interval", "0.5", "--duration", "60"])
        .env("FOVEA_IOX2_CONFIG", &domain.iceoryx2_config)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let (tx, reports) = std::sync::mpsc::channel::<(Instant, serde_json::Value)>();
    let out = stat.stdout.take().unwrap();
    std::thread::spawn(move || {
        use std::io::BufRead as _;
        for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
            if let Ok(v) = serde_json::from_str(&line)
                && tx.send((Instant::now(), v)).is_err()
            {
                break;
            }
        }
    });
    let next_report = |what: &str, until: Instant| loop {
        let left = until.saturating_duration_since(Instant::now());
        match reports.recv_timeout(left) {
            Ok((at, v)) if v["presence"] == what => break (at, v),
            Ok(_) => {}
            Err(_) => panic!("fovea stat reported no {what:?}"),
        }
    };
    next_report("running", Instant::now() + Duration::from_secs(10));

    first.signal("KILL");
    let killed = Instant::now();
    first.wait(Duration::from_secs(5));
    let (at, gone) = next_report("gone", killed + Duration::from_secs(5));
    let after = at.duration_since(killed);
    eprintln!("fovea stat reported the daemon gone {after:?} after SIGKILL");
    assert!(after < Duration::from_secs(2), "daemon gone reported after {after:?}");
    assert_eq!(gone["daemon"]["state"], "gone", "{gone}");
    // The dead daemon's nodes are still registered.
    std::thread::sleep(Duration::from_millis(200));
    assert!(dead_nodes(&shm) > 0, "expected dead nodes after SIGKILL");
    while roi.try_next().unwrap().is_some() {}

    let mut second = Daemon::spawn(&config, &[]);
    second.wait_for("ready: first frame published", Duration::from_secs(30));
    let log = second.log();
    assert!(log.contains("cleaned up dead iceoryx2 nodes"), "{log}");
    let (_, back) = next_report("restarted", Instant::now() + Duration::from_secs(10));
    assert_eq!(back["restarts"], 1, "{back}");
    stat.kill().ok();
    stat.wait().ok();

    // The subscription made before the crash now delivers the new daemon's frames.
    let start = Instant::now();
    let mut got = None;
    while start.elapsed() < Duration::from_secs(10) && got.is_none() {
        got = roi.next(Duration::from_millis(200)).unwrap().map(|f| *f.header());
    }
    let after = got.expect("the surviving client received nothing from the restarted daemon");
    // A new run, told apart by its id, whose sequences continue above the old run's.
    assert_ne!(after.run_id, before.run_id);
    assert!(after.run_id > before.run_id && before.run_id > 0);
    assert!(
        after.sequence > before.sequence,
        "sequences repeat across the restart: {} then {}",
        before.sequence,
        after.sequence
    );
    assert_eq!(roi.publishers(), 1);

    let (status, log) = second.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
}

#[test]
fn full_services_and_a_second_daemon_are_named_and_the_operator_still_gets_statistics() {
    let domain = Domain::new();
    let config = domain.dir.path().join("two-subscribers.toml");
    std::fs::write(
        &config,
        format!(
            "{DEFAULT_BODY}\n[services]\nmax-subscribers = 2\niceoryx2-config = \"{}\"\n",
            domain.iceoryx2_config.display()
        ),
    )
    .unwrap();
    let mut daemon = Daemon::spawn(&config, &[]);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));

    // Two idle clients take every subscriber slot of both frame services.
    let cam = CameraName::new("mock0").unwrap();
    let idle: Vec<Shm> =
        (0..2).map(|i| Shm::new(&format!("idle{i}"), &domain.shm_config()).unwrap()).collect();
    let _held: Vec<_> = idle
        .iter()
        .flat_map(|shm| [Topic::Ffov, Topic::Roi].map(|t| shm.frame_subscriber(&cam, t).unwrap()))
        .collect();
    let third = Shm::new("third", &domain.shm_config()).unwrap();
    match third.frame_subscriber(&cam, Topic::Roi) {
        Err(ShmError::Full { service }) => assert_eq!(service, "fovea/mock0/roi"),
        Err(e) => panic!("a third subscriber: {e}"),
        Ok(_) => panic!("a third subscriber got into a 2-subscriber service"),
    }

    // fovea stat says why the streams are missing and shows the daemon's statistics.
    let out = domain.fovea(&["stat", "--duration", "1.5", "--json"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "fovea stat: {stderr}");
    assert!(stderr.contains("every subscriber slot is taken"), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last: serde_json::Value =
        serde_json::from_str(stdout.lines().last().expect("no report")).unwrap();
    assert_eq!(last["daemon"]["state"], "streaming", "{last}");
    assert_eq!(last["streams"].as_array().map(Vec::len), Some(0), "{last}");
    // fovea snapshot needs the frames and says which service is full.
    let snap = domain.dir.path().join("snap");
    let out = domain.fovea(&["snapshot", "--out", snap.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("every subscriber slot is taken"), "{stderr}");

    // A second daemon on the same camera stops, saying that the camera is served already.
    let mut second = Daemon::spawn(&config, &[]);
    let status = second.wait(Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(300)); // the log reader's last lines
    let log = second.log();
    assert!(!status.success(), "{log}");
    assert!(log.contains("another fovead serves camera \"mock0\""), "{log}");

    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
}

#[test]
fn the_running_daemon_removes_a_client_killed_while_attached() {
    let domain = Domain::new();
    let config = domain.daemon_config(DEFAULT_BODY);
    let mut daemon = Daemon::spawn(&config, &[]);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));

    // Made before the client dies: creating a node also removes dead ones (iceoryx2), and this
    // test is about the daemon doing it with nobody else starting.
    let shm = Shm::new("observer", &domain.shm_config()).unwrap();
    // A client process attached to every stream, then killed.
    let mut client = std::process::Command::new(fovea_system_tests::bin("fovea"))
        .args(["record", "--frames", "100000", "--out"])
        .arg(domain.dir.path().join("rec"))
        .env("FOVEA_IOX2_CONFIG", &domain.iceoryx2_config)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Attached once it writes frames: PNGs in rec/ffov (the folders themselves come first, before
    // the client has made its node and ports; killed then, a half-made port leaves files that
    // iceoryx2 cannot clean up).
    let rec = domain.dir.path().join("rec").join("ffov");
    let start = Instant::now();
    let writing = || std::fs::read_dir(&rec).map(|d| d.count() > 0).unwrap_or(false);
    while !writing() && start.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(writing(), "fovea record wrote nothing in 30 s");
    client.kill().unwrap();
    client.wait().unwrap();
    let dead = || dead_nodes(&shm);
    std::thread::sleep(Duration::from_millis(200));
    assert!(dead() > 0, "the killed client left no dead node");

    // The sweep runs every 5 s: gone within 8 s, with nobody else starting a node.
    let start = Instant::now();
    while dead() > 0 && start.elapsed() < Duration::from_secs(8) {
        std::thread::sleep(Duration::from_millis(200));
    }
    assert_eq!(dead(), 0, "dead nodes still there after {:?}", start.elapsed());
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
    assert!(log.contains("cleaned up dead iceoryx2 nodes"), "{log}");
}
