//! A client in another language: `clients/python/fovea_subscribe.py`, written from
//! docs/wire-format.md with the upstream `iceoryx2==0.10.0` wheel, receives frames from fovead;
//! the header fields and the CRC-32 of its zero-copy pixel view match the renderer.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use fovea_scene::PixelRect;
use fovea_system_tests::{DEFAULT_BODY, Daemon, Domain, default_scene, render_rgb};
use serde_json::Value;

#[test]
fn python_subscriber_receives_frames_that_match_the_renderer() {
    let py = fovea_system_tests::python_tools();
    let domain = Domain::new();
    let config = domain.daemon_config(DEFAULT_BODY);
    let mut daemon = Daemon::spawn(&config, &[]);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../clients/python/fovea_subscribe.py");
    let scene = default_scene();
    for (stream, code) in [("roi", 2), ("ffov", 1)] {
        let out = Command::new(&py)
            .arg(&script)
            .args(["--camera", "mock0", "--stream", stream, "--frames", "8", "--iceoryx2-config"])
            .arg(&domain.iceoryx2_config)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "python client failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let frames: Vec<Value> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(frames.len(), 8);
        // The run id and the publish index read at their documented offsets: one run, and
        // the frames numbered one after another unless the client fell behind.
        let run = frames[0]["run_id"].as_u64().unwrap();
        assert!(run > 1_700_000_000_000_000_000, "run_id is a CLOCK_REALTIME start: {run}");
        let index: Vec<u64> = frames.iter().map(|f| f["publish_index"].as_u64().unwrap()).collect();
        assert!(index[0] > 0 && index.windows(2).all(|w| w[1] > w[0]), "{index:?}");
        for f in &frames {
            assert_eq!(f["run_id"].as_u64(), Some(run));
            assert_eq!((f["camera"].as_str(), f["stream"].as_u64()), (Some("mock0"), Some(code)));
            assert_eq!(f["pixel_format"], "RGB3");
            let r: Vec<u32> =
                f["roi"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as u32).collect();
            let size: Vec<u32> =
                f["size"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as u32).collect();
            assert_eq!(f["bytes"].as_u64(), Some(u64::from(size[2] * size[1])));
            let expect = render_rgb(
                &scene,
                f["driver_sequence"].as_u64().unwrap(),
                PixelRect::new(r[0], r[1], r[2], r[3]),
                size[0],
                size[1],
            );
            assert_eq!(
                f["crc32"].as_u64(),
                Some(u64::from(crc32fast::hash(&expect))),
                "frame {}",
                f["sequence"]
            );
        }
    }
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
}
