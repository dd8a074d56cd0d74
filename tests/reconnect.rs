//! The daemon with the mock USB device unplugged and replugged while streaming (in process, so
//! the test holds the device's fault handle): services stay up, the daemon reconnects, the
//! client sees a sequence gap and never a damaged frame. Injected transfer faults are
//! discarded the same way.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::time::{Duration, Instant};

use fovea_daemon::{DaemonConfig, RecordingNotifier, Shutdown};
use fovea_drivers::usb::{DeviceSettings, Fault, MockUsbDevice, UsbSensor, UsbSensorOptions};
use fovea_scene::PixelRect;
use fovea_shm::wire::frame_flags;
use fovea_shm::{CameraName, Shm, Topic};
use fovea_system_tests::{Domain, default_scene, render_rgb, subscribe};

#[test]
fn unplug_replug_and_damaged_transfers_never_reach_clients() {
    let domain = Domain::new();
    let text = format!("[services]\niceoryx2-config = \"{}\"\n", domain.iceoryx2_config.display());
    let config = DaemonConfig::parse(&text, "reconnect.toml", domain.dir.path()).unwrap();
    let device =
        MockUsbDevice::new(DeviceSettings::new(fovea_scene::SceneConfig::default())).unwrap();
    let mock = device.handle();
    let options = UsbSensorOptions {
        control_timeout: Duration::from_millis(200),
        frame_timeout: Duration::from_millis(200),
    };
    let sensor = UsbSensor::open(device, options).unwrap();
    let shutdown = Shutdown::new();
    let (cfg, stop) = (config.clone(), shutdown.clone());
    let daemon = std::thread::spawn(move || {
        fovea_daemon::run_with(&cfg, Box::new(sensor), Box::new(RecordingNotifier::default()), stop)
    });

    let shm = Shm::new("reconnect_client", &domain.shm_config()).unwrap();
    let camera = CameraName::new("mock0").unwrap();
    let start = Instant::now();
    let ffov = subscribe("ffov", start, || shm.frame_subscriber(&camera, Topic::Ffov));
    let roi = subscribe("roi", start, || shm.frame_subscriber(&camera, Topic::Roi));
    let stats = subscribe("stats", start, || shm.stats_subscriber(&camera));
    let scene = default_scene();
    let mut seen = Vec::new();
    // Every frame that arrives must be intact: the pixels are exactly the renderer's.
    let pump = |until: Duration, seen: &mut Vec<(u64, u32)>| {
        let end = Instant::now() + until;
        while Instant::now() < end {
            if let Some(f) = ffov.next(Duration::from_millis(50)).unwrap() {
                let (h, px) = f.parts();
                let expect = render_rgb(
                    &scene,
                    h.driver_sequence,
                    PixelRect::new(0, 0, 1920, 1080),
                    h.width,
                    h.height,
                );
                assert!(px == expect.as_slice(), "FFoV frame {} is damaged", h.sequence);
                seen.push((h.sequence, h.flags));
            }
            while let Some(r) = roi.try_next().unwrap() {
                let (h, px) = r.parts();
                let w = PixelRect::new(h.roi.x, h.roi.y, h.roi.width, h.roi.height);
                assert!(
                    px == render_rgb(&scene, h.driver_sequence, w, h.width, h.height).as_slice(),
                    "ROI frame {} is damaged",
                    h.sequence
                );
            }
        }
    };

    pump(Duration::from_secs(1), &mut seen);
    for fault in [
        Fault::CorruptPayload,
        Fault::TruncatePayload { keep: 5000 },
        Fault::CorruptHeaderMagic,
        Fault::OversizeHeader { len: 50_000_000 },
        Fault::Timeout,
    ] {
        mock.inject(fault);
        pump(Duration::from_millis(300), &mut seen);
    }
    assert_eq!(mock.pending_faults(), 0);

    let at_unplug = seen.len();
    mock.unplug();
    pump(Duration::from_millis(700), &mut seen);
    // At most a frame already on its way arrives after the unplug.
    assert!(seen.len() - at_unplug <= 1, "frames kept coming from an unplugged device");
    let before = seen.last().unwrap().0;
    let during = seen.len();

    // Services are still there while the sensor is gone.
    assert_eq!(ffov.publishers(), 1);
    let replugged = Instant::now();
    mock.replug();
    pump(Duration::from_secs(2), &mut seen);
    let after: Vec<&(u64, u32)> = seen[during..].iter().collect();
    assert!(!after.is_empty(), "no frames after the replug");
    let first_after = after[0];
    assert!(
        first_after.0 > before + 15,
        "sequence must jump over the outage: {before} -> {}",
        first_after.0
    );
    assert_ne!(
        first_after.1 & frame_flags::RECONNECTED,
        0,
        "first frame after reconnect is flagged"
    );
    assert!(replugged.elapsed() < Duration::from_secs(3));
    // Sequences only ever increase.
    assert!(seen.windows(2).all(|w| w[1].0 > w[0].0), "{seen:?}");

    let mut last = None;
    while let Some(s) = stats.try_next().unwrap() {
        last = Some(s);
    }
    let s = stats.next(Duration::from_secs(2)).unwrap().or(last).unwrap();
    assert!(s.corrupt >= 4, "{s:?}");
    assert!(s.reconnects >= 1, "{s:?}");
    assert!(s.timeouts >= 1, "{s:?}");

    shutdown.request();
    daemon.join().unwrap().unwrap();
}
