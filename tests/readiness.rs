//! sd_notify with a fake `NOTIFY_SOCKET`: READY=1 once frames flow, STATUS= with fps and drops,
//! WATCHDOG=1 at half the watchdog period, STOPPING=1 on SIGTERM, exit 0.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

use fovea_system_tests::{DEFAULT_BODY, Daemon, Domain};

#[test]
fn notifies_ready_status_watchdog_and_stopping() {
    let domain = Domain::new();
    let socket_path = domain.dir.path().join("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).unwrap();
    socket.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
    let config = domain.daemon_config(DEFAULT_BODY);
    let start = Instant::now();
    let daemon = Daemon::spawn(
        &config,
        &[("NOTIFY_SOCKET", socket_path.to_str().unwrap()), ("WATCHDOG_USEC", "1000000")],
    );

    let mut messages: Vec<(Duration, String)> = Vec::new();
    let mut buf = [0u8; 4096];
    while start.elapsed() < Duration::from_secs(30) {
        if let Ok(n) = socket.recv(&mut buf) {
            messages
                .push((start.elapsed(), String::from_utf8_lossy(&buf[..n]).trim_end().to_owned()));
        }
        let watchdogs = messages.iter().filter(|(_, m)| m == "WATCHDOG=1").count();
        if watchdogs >= 4 && messages.iter().any(|(_, m)| m.contains("fps")) {
            break;
        }
    }
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    let deadline = Instant::now() + Duration::from_secs(2);
    while Instant::now() < deadline {
        if let Ok(n) = socket.recv(&mut buf) {
            messages
                .push((start.elapsed(), String::from_utf8_lossy(&buf[..n]).trim_end().to_owned()));
        }
    }
    let texts: Vec<&str> = messages.iter().map(|(_, m)| m.as_str()).collect();
    assert!(status.success(), "exit {status}:\n{log}");

    let ready = texts
        .iter()
        .position(|m| *m == "READY=1")
        .unwrap_or_else(|| panic!("no READY=1 in {texts:?}"));
    let first_watchdog = texts.iter().position(|m| *m == "WATCHDOG=1").expect("WATCHDOG=1");
    assert!(first_watchdog > ready, "the watchdog is petted only after READY: {texts:?}");
    assert!(
        log.contains("ready: first frame published"),
        "READY must follow the first frame:\n{log}"
    );
    let status_line = texts
        .iter()
        .find(|m| m.starts_with("STATUS=") && m.contains("fps"))
        .unwrap_or_else(|| panic!("no STATUS= with fps in {texts:?}"));
    assert!(status_line.contains("dropped"), "{status_line}");
    assert_eq!(texts.last(), Some(&"STOPPING=1"), "{texts:?}");

    // WATCHDOG_USEC = 1 s: petted about every 0.5 s, never 1 s apart.
    let times: Vec<Duration> =
        messages.iter().filter(|(_, m)| m == "WATCHDOG=1").map(|(t, _)| *t).collect();
    assert!(times.len() >= 4, "{texts:?}");
    for w in times.windows(2) {
        let gap = w[1] - w[0];
        assert!(
            gap >= Duration::from_millis(400) && gap < Duration::from_millis(950),
            "watchdog gap {gap:?}"
        );
    }
}
