//! Frame loans are not zero-filled (`fovea_shm::uninit`), so the driver must write every byte
//! of every frame. In a debug build the daemon fills each loan with `POISON` before the driver
//! gets it; this test receives FFoV and ROI frames straight from shared memory and compares
//! every byte with the scene's render of that frame and window. A byte the driver left
//! unwritten would be poison (or, in a release build, a byte of an earlier frame) and fail it.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::time::{Duration, Instant};

use fovea_scene::PixelRect;
use fovea_shm::{CameraName, Shm, Topic};
use fovea_system_tests::{DEFAULT_BODY, Daemon, Domain, default_scene, render_rgb, subscribe};

#[test]
fn every_byte_of_every_frame_is_written_by_the_driver() {
    let domain = Domain::new();
    let config = domain.daemon_config(DEFAULT_BODY);
    let mut daemon = Daemon::spawn(&config, &[]);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));
    assert!(
        daemon.log().contains("every frame loan is poisoned"),
        "the daemon under test does not poison its loans:\n{}",
        daemon.log()
    );

    let shm = Shm::new("uninit_client", &domain.shm_config()).unwrap();
    let cam = CameraName::new("mock0").unwrap();
    let start = Instant::now();
    let subs = [
        subscribe("ffov", start, || shm.frame_subscriber(&cam, Topic::Ffov)),
        subscribe("roi", start, || shm.frame_subscriber(&cam, Topic::Roi)),
    ];
    let scene = default_scene();
    let mut checked = [0usize; 2];
    let mut windows = std::collections::BTreeSet::new();
    // More frames than each publisher has samples, so recycled samples are among them.
    while checked.iter().any(|&n| n < 40) && start.elapsed() < Duration::from_secs(60) {
        for (i, sub) in subs.iter().enumerate() {
            let Some(frame) = sub.next(Duration::from_millis(50)).unwrap() else { continue };
            let (h, px) = frame.parts();
            assert_eq!(px.len(), (h.stride * h.height) as usize);
            assert_eq!(h.stride, h.width * 3, "RGB rows without padding");
            let window = PixelRect::new(h.roi.x, h.roi.y, h.roi.width, h.roi.height);
            let expect = render_rgb(&scene, h.driver_sequence, window, h.width, h.height);
            if px != expect.as_slice() {
                let first = px.iter().zip(&expect).position(|(a, b)| a != b).unwrap();
                let poisoned = px.iter().filter(|&&b| b == fovea_shm::uninit::POISON).count();
                panic!(
                    "{} frame {}: byte {first} of {} differs from the scene ({} vs {}; {poisoned} \
                     bytes equal the poison)",
                    ["FFoV", "ROI"][i],
                    h.sequence,
                    px.len(),
                    px[first],
                    expect[first]
                );
            }
            if i == 1 {
                windows.insert((h.roi.x, h.roi.y));
            }
            checked[i] += 1;
        }
    }
    assert!(checked.iter().all(|&n| n >= 40), "frames checked (FFoV, ROI): {checked:?}");
    assert!(windows.len() > 1, "the ROI moved (windows {windows:?})");
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
}
