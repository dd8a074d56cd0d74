//! Publishers and subscribers over real iceoryx2 `ipc` services, isolated by a private prefix
//! and root path.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::time::{Duration, Instant};

use fovea_shm::admin::{Liveness, list_services};
use fovea_shm::{CameraName, FrameHeader, Qos, Shm, ShmError, Stats, Topic, WireRect};

#[path = "support/domain.rs"]
mod domain;
use domain::isolated;

/// Loans are not zeroed: a byte the writer leaves alone arrives as it was in the sample, which
/// in a debug build is always the poison, never an earlier frame's byte.
#[test]
fn an_unwritten_byte_arrives_as_poison_in_debug_builds() {
    let (_dir, cfg) = isolated();
    let cam = CameraName::new("cam0").unwrap();
    let daemon = Shm::new("daemon", &cfg).unwrap();
    let publisher = daemon.frame_publisher(&cam, Topic::Roi, Qos::frames(1), 4096).unwrap();
    let client = Shm::new("client", &cfg).unwrap();
    let sub = client.frame_subscriber(&cam, Topic::Roi).unwrap();
    // More frames than the publisher has samples: the later loans are recycled ones.
    for seq in 0..20u64 {
        let mut loan = publisher.loan(4096).unwrap();
        let px = loan.payload_mut();
        let written = if seq % 2 == 0 { 4096 } else { 1000 };
        px[..written].fill(seq as u8 + 1);
        loan.header_mut().sequence = seq;
        loan.send().unwrap();
        let frame = sub.next(Duration::from_secs(1)).unwrap().expect("a frame");
        let px = frame.pixels();
        assert!(px[..written].iter().all(|&b| b == seq as u8 + 1));
        if fovea_shm::uninit::POISONED {
            let stale = px[written..].iter().filter(|&&b| b != fovea_shm::uninit::POISON).count();
            assert_eq!(stale, 0, "frame {seq}: {stale} unwritten bytes are not the poison");
        }
    }
}

#[test]
fn frames_plans_and_stats_round_trip() {
    let (_dir, cfg) = isolated();
    let cam = CameraName::new("cam0").unwrap();
    let daemon = Shm::new("daemon", &cfg).unwrap();
    let publisher = daemon.frame_publisher(&cam, Topic::Roi, Qos::frames(4), 1000).unwrap();
    let plans = daemon.plan_publisher(&cam, Qos::plans(4)).unwrap();
    let stats = daemon.stats_publisher(&cam, Qos::stats(4)).unwrap();

    let client = Shm::new("client", &cfg).unwrap();
    let sub = client.frame_subscriber(&cam, Topic::Roi).unwrap();
    let plan_sub = client.plan_subscriber(&cam).unwrap();
    let stats_sub = client.stats_subscriber(&cam).unwrap();
    assert_eq!(sub.publishers(), 1);
    let (header, payload) = sub.wire_types();
    assert_eq!(
        (header.name.as_str(), header.size, header.alignment),
        ("fovea.FrameHeader.v1", 192, 8)
    );
    assert_eq!((payload.name.as_str(), payload.size, payload.alignment), ("u8", 1, 1));

    // Nothing sent yet: waiting times out without a frame.
    let t = Instant::now();
    assert!(sub.next(Duration::from_millis(50)).unwrap().is_none());
    assert!(t.elapsed() >= Duration::from_millis(40));

    for seq in 0..3u64 {
        let mut loan = publisher.loan(600).unwrap();
        if fovea_shm::uninit::POISONED {
            assert!(
                loan.payload_mut().iter().all(|&b| b == fovea_shm::uninit::POISON),
                "debug builds poison every loan"
            );
        }
        loan.payload_mut().fill(seq as u8 + 1);
        let h = loan.header_mut();
        h.set_camera("cam0");
        h.sequence = seq;
        h.roi = WireRect { x: 1, y: 2, width: 3, height: 4 };
        assert_eq!(loan.send().unwrap(), 1);
        let frame = sub.next(Duration::from_secs(1)).unwrap().expect("a frame");
        let (hdr, px): (&FrameHeader, &[u8]) = frame.parts();
        assert_eq!((hdr.sequence, hdr.camera(), hdr.roi.height), (seq, "cam0", 4));
        assert_eq!(px.len(), 600);
        assert!(px.iter().all(|&b| b == seq as u8 + 1));
    }
    assert!(matches!(publisher.loan(1001), Err(ShmError::TooLarge { .. })));

    // Polling: nothing sent, so it polls, then sleeps, for the whole timeout; a frame sent
    // while another client polls is returned to it (iceoryx2's ports stay on their thread).
    let t = Instant::now();
    assert!(
        sub.next_polling(Duration::from_millis(20), Duration::from_millis(50)).unwrap().is_none()
    );
    assert!(t.elapsed() >= Duration::from_millis(40));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let poller = {
        let (cfg, cam) = (cfg.clone(), cam.clone());
        std::thread::spawn(move || {
            let shm = Shm::new("poller", &cfg).unwrap();
            let sub = shm.frame_subscriber(&cam, Topic::Roi).unwrap();
            ready_tx.send(()).unwrap();
            // The history a late subscriber gets comes first.
            loop {
                let frame = sub.next_polling(Duration::from_secs(1), Duration::from_secs(2));
                let seq = frame.unwrap().expect("the polled frame").header().sequence;
                if seq == 7 {
                    return seq;
                }
            }
        })
    };
    ready_rx.recv_timeout(Duration::from_secs(5)).unwrap();
    publisher.update_connections().unwrap();
    std::thread::sleep(Duration::from_millis(5));
    let mut loan = publisher.loan(10).unwrap();
    loan.header_mut().sequence = 7;
    loan.send().unwrap();
    assert_eq!(poller.join().unwrap(), 7);
    assert_eq!(sub.next(Duration::from_secs(1)).unwrap().unwrap().header().sequence, 7);

    // Latest-wins: two queued frames, `latest` returns the newer and skips one.
    for seq in 10..12u64 {
        let mut loan = publisher.loan(10).unwrap();
        loan.header_mut().sequence = seq;
        loan.send().unwrap();
    }
    let (frame, skipped) = sub.latest(Duration::from_secs(1)).unwrap().unwrap();
    assert_eq!((frame.header().sequence, skipped), (11, 1));

    plans
        .publish_with(|p| {
            p.plan_id = 5;
            p.count = 2;
            p.entries[1].target_sequence = 9;
        })
        .unwrap();
    let plan = plan_sub.next(Duration::from_secs(1)).unwrap().unwrap();
    assert_eq!((plan.plan_id, plan.entries().len(), plan.entries[1].target_sequence), (5, 2, 9));

    stats.publish(&Stats { dropped: 3, ..Default::default() }).unwrap();
    assert_eq!(stats_sub.next(Duration::from_secs(1)).unwrap().unwrap().dropped, 3);

    let info = client.inspect(&cam, Topic::Roi).unwrap();
    assert_eq!(info.header.name, "fovea.FrameHeader.v1");
    assert_eq!((info.publishers.len(), info.subscribers, info.buffer, info.history), (1, 1, 2, 1));
    assert_eq!(info.publishers[0].max_slice_len, 1000);
    assert!(info.safe_overflow);
    assert_eq!(client.inspect(&cam, Topic::Plan).unwrap().payload.name, "fovea.RoiPlan.v1");
    assert_eq!(client.inspect(&cam, Topic::Stats).unwrap().payload.size, 168);

    let listed = list_services(client.config()).unwrap();
    let names: Vec<(&str, &str)> = listed.iter().map(|s| (s.name.as_str(), s.pattern)).collect();
    for topic in ["roi", "plan", "stats"] {
        let n = format!("fovea/cam0/{topic}");
        assert!(names.contains(&(n.as_str(), "publish-subscribe")), "{names:?}");
        assert!(names.contains(&(n.as_str(), "event")), "{names:?}");
    }
    let roi = listed.iter().find(|s| s.name == "fovea/cam0/roi").unwrap();
    assert!(roi.nodes.iter().any(|n| n.name == "daemon" && n.liveness == Liveness::Alive));
    assert_eq!(roi.nodes[0].pid, Some(std::process::id() as i32));
}

#[test]
fn a_late_subscriber_gets_the_last_frame_and_a_missing_service_is_not_found() {
    let (_dir, cfg) = isolated();
    let cam = CameraName::new("cam1").unwrap();
    let client = Shm::new("client", &cfg).unwrap();
    assert!(matches!(client.frame_subscriber(&cam, Topic::Ffov), Err(ShmError::NotFound { .. })));

    let daemon = Shm::new("daemon", &cfg).unwrap();
    let publisher = daemon.frame_publisher(&cam, Topic::Ffov, Qos::frames(2), 64).unwrap();
    let mut loan = publisher.loan(64).unwrap();
    loan.header_mut().sequence = 42;
    loan.send().unwrap();
    let late = client.frame_subscriber(&cam, Topic::Ffov).unwrap();
    // History is handed over when the publisher next updates its connections.
    assert!(late.try_next().unwrap().is_none());
    publisher.update_connections().unwrap();
    let frame = late.next(Duration::from_secs(1)).unwrap().expect("history replays the last frame");
    assert_eq!(frame.header().sequence, 42);
}

#[test]
fn a_second_publisher_is_refused() {
    let (_dir, cfg) = isolated();
    let cam = CameraName::new("cam2").unwrap();
    let a = Shm::new("a", &cfg).unwrap();
    let b = Shm::new("b", &cfg).unwrap();
    let _first = a.frame_publisher(&cam, Topic::Roi, Qos::frames(2), 64).unwrap();
    let second = b.frame_publisher(&cam, Topic::Roi, Qos::frames(2), 64);
    // Named as what it is: another daemon serves this camera.
    match second {
        Err(e @ ShmError::AlreadyServed { .. }) => {
            assert!(e.to_string().contains("another fovead serves camera \"cam2\""), "{e}");
        }
        other => panic!("expected AlreadyServed, got {other:?}"),
    }
}
