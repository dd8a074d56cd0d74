//! The GStreamer source element `fovea-src` (issue 16, item 6) against a running daemon:
//!
//! - `gst-launch-1.0 fovea-src … num-buffers=30 ! videoconvert ! pngenc ! multifilesink`, the
//!   plugin loaded from the build folder (`libgstfovea.so`) by GStreamer's own loader: every
//!   PNG is a frame the daemon published, pixel for pixel, in sequence order;
//! - in process (the plugin linked and registered statically): each buffer's offset is its
//!   frame's sequence, its `FoveaFrameMeta` holds the frame header's fields, its PTS follows the
//!   capture times.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::collections::HashMap;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fovea_shm::wire::FrameHeader;
use fovea_shm::{CameraName, Shm, Topic};
use fovea_system_tests::{DEFAULT_BODY, Daemon, Domain, bin, read_png, subscribe};
use gstreamer as gst;
use gstreamer::prelude::*;

/// The frames of `topic` published while `during` runs, by the CRC of their packed rows.
fn record_while<T>(
    shm: &Shm,
    topic: Topic,
    during: impl FnOnce() -> T + Send,
) -> (T, HashMap<u32, FrameHeader>)
where
    T: Send,
{
    let cam = CameraName::new("mock0").unwrap();
    let sub = subscribe("frames", Instant::now(), || shm.frame_subscriber(&cam, topic));
    let done = std::sync::atomic::AtomicBool::new(false);
    let mut seen = HashMap::new();
    let out = std::thread::scope(|s| {
        let t = s.spawn(|| {
            let r = during();
            done.store(true, std::sync::atomic::Ordering::Relaxed);
            r
        });
        let mut keep = |f: fovea_shm::Frame| {
            let (h, px) = f.parts();
            let row = h.width as usize * 3;
            let mut crc = crc32fast::Hasher::new();
            for r in px.chunks(h.stride as usize).take(h.height as usize) {
                crc.update(&r[..row]);
            }
            seen.insert(crc.finalize(), *h);
        };
        while !done.load(std::sync::atomic::Ordering::Relaxed) {
            if let Some(f) = sub.next(Duration::from_millis(50)).unwrap() {
                keep(f);
            }
        }
        while let Some(f) = sub.try_next().unwrap() {
            keep(f);
        }
        t.join().unwrap()
    });
    (out, seen)
}

#[test]
fn gst_launch_writes_the_daemons_frames_as_pngs() {
    let domain = Domain::new();
    let config = domain.daemon_config(DEFAULT_BODY);
    let mut daemon = Daemon::spawn(&config, &[]);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));
    let shm = Shm::new("gst_check", &domain.shm_config()).unwrap();
    let plugins = bin("fovead").parent().unwrap().to_path_buf();
    assert!(plugins.join("libgstfovea.so").exists(), "the plugin is built with the workspace");
    let pngs = domain.dir.path().join("png");
    std::fs::create_dir_all(&pngs).unwrap();

    for stream in ["roi", "ffov"] {
        let topic = if stream == "roi" { Topic::Roi } else { Topic::Ffov };
        let dir = pngs.join(stream);
        std::fs::create_dir_all(&dir).unwrap();
        let (out, seen) = record_while(&shm, topic, || {
            Command::new("gst-launch-1.0")
                .arg("-q")
                .arg("fovea-src")
                .arg("camera=mock0")
                .arg(format!("stream={stream}"))
                .arg(format!("iceoryx2-config={}", domain.iceoryx2_config.display()))
                .arg("num-buffers=30")
                .args(["!", "videoconvert", "!", "pngenc", "!", "multifilesink"])
                .arg(format!("location={}/%05d.png", dir.display()))
                .env("GST_PLUGIN_PATH", &plugins)
                .env("GST_REGISTRY", domain.dir.path().join("gst-registry.bin"))
                .output()
                .expect("gst-launch-1.0 (Debian's gstreamer1.0-tools)")
        });
        assert!(
            out.status.success(),
            "gst-launch-1.0: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let mut files: Vec<_> =
            std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
        files.sort();
        assert_eq!(files.len(), 30, "{stream}: {files:?}");
        // Every PNG is one of the daemon's frames, in sequence order. The recording subscriber
        // holds two frames, like every frame subscriber, so on a busy machine it may miss one
        // that fovea-src got: two of the 30 may go unfound, not more.
        let mut last = 0;
        let mut found = 0;
        for f in &files {
            let (w, h, ch, px) = read_png(f);
            assert_eq!(ch, 3, "{}", f.display());
            let Some(header) = seen.get(&crc32fast::hash(&px)) else { continue };
            found += 1;
            assert_eq!((w, h), (header.width, header.height), "{}", f.display());
            assert!(
                header.sequence > last,
                "{}: sequence {} after {last}",
                f.display(),
                header.sequence
            );
            last = header.sequence;
        }
        println!("{stream}: {found} of {} PNGs are frames the test saw", files.len());
        assert!(
            found + 2 >= files.len(),
            "{stream}: only {found} of {} PNGs are the daemon's frames",
            files.len()
        );
    }
    // A camera nobody serves: the pipeline fails at once and names the service.
    let out = Command::new("gst-launch-1.0")
        .args(["fovea-src", "camera=absent"])
        .arg(format!("iceoryx2-config={}", domain.iceoryx2_config.display()))
        .args(["num-buffers=1", "!", "fakesink"])
        .env("GST_PLUGIN_PATH", &plugins)
        .env("GST_REGISTRY", domain.dir.path().join("gst-registry.bin"))
        .output()
        .unwrap();
    let text =
        format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(!out.status.success(), "{text}");
    assert!(text.contains("fovea/absent/roi"), "{text}");
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
}

/// What the probe saw of one buffer.
struct Seen {
    offset: u64,
    pts: Option<u64>,
    meta: Option<gst::Structure>,
    size: usize,
}

#[test]
fn each_buffer_carries_its_frame_header_and_capture_time() {
    let domain = Domain::new();
    let config = domain.daemon_config(DEFAULT_BODY);
    let mut daemon = Daemon::spawn(&config, &[]);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));
    let shm = Shm::new("gst_meta_check", &domain.shm_config()).unwrap();

    gst::init().unwrap();
    gstfovea::plugin::plugin_register_static().unwrap();
    let desc = format!(
        "fovea-src name=src camera=mock0 stream=roi iceoryx2-config={} num-buffers=20 \
         ! fakesink name=sink sync=false",
        domain.iceoryx2_config.display()
    );
    let pipeline = gst::parse::launch(&desc).unwrap().downcast::<gst::Pipeline>().unwrap();
    let seen: Arc<Mutex<Vec<Seen>>> = Arc::default();
    let sink = pipeline.by_name("sink").unwrap();
    let pad = sink.static_pad("sink").unwrap();
    let seen2 = Arc::clone(&seen);
    pad.add_probe(gst::PadProbeType::BUFFER, move |_, info| {
        if let Some(b) = info.buffer() {
            let meta = gst::meta::CustomMeta::from_buffer(b, gstfovea::META_NAME)
                .ok()
                .map(|m| m.structure().to_owned());
            seen2.lock().unwrap().push(Seen {
                offset: b.offset(),
                pts: b.pts().map(gst::ClockTime::nseconds),
                meta,
                size: b.size(),
            });
        }
        gst::PadProbeReturn::Ok
    });
    let ((), frames) = record_while(&shm, Topic::Roi, || {
        pipeline.set_state(gst::State::Playing).unwrap();
        // A live source whose buffers carry their (past) capture time: it reports a latency
        // that sinks syncing to the clock wait for, instead of dropping the frames as late.
        let mut q = gst::query::Latency::new();
        let src = pipeline.by_name("src").unwrap().static_pad("src").unwrap();
        assert!(src.query(&mut q), "no answer to the latency query");
        let (live, min, _) = q.result();
        assert!(live && min >= gst::ClockTime::from_mseconds(100), "latency {live} {min}");
        let bus = pipeline.bus().unwrap();
        let msg = bus
            .timed_pop_filtered(
                gst::ClockTime::from_seconds(30),
                &[gst::MessageType::Eos, gst::MessageType::Error],
            )
            .expect("neither EOS nor an error within 30 s");
        if let gst::MessageView::Error(e) = msg.view() {
            panic!("pipeline error: {} ({:?})", e.error(), e.debug());
        }
        pipeline.set_state(gst::State::Null).unwrap();
    });
    let by_seq: HashMap<u64, FrameHeader> = frames.values().map(|h| (h.sequence, *h)).collect();
    let seen = seen.lock().unwrap();
    assert_eq!(seen.len(), 20);
    // As above: the recording subscriber may miss a frame or two on a busy machine.
    let mut prev: Option<(&Seen, &FrameHeader)> = None;
    let mut found = 0;
    for s in seen.iter() {
        let Some(h) = by_seq.get(&s.offset) else {
            prev = None;
            continue;
        };
        found += 1;
        assert_eq!(s.size, (h.width * 3 * h.height) as usize);
        let m = s.meta.as_ref().expect("a buffer without FoveaFrameMeta");
        assert_eq!(m.name(), gstfovea::META_STRUCTURE);
        assert_eq!(m.get::<u64>("sequence").unwrap(), h.sequence);
        assert_eq!(m.get::<u32>("stream").unwrap(), h.stream);
        assert_eq!(m.get::<u64>("capture-timestamp-ns").unwrap(), h.capture_timestamp_ns);
        assert_eq!(m.get::<u64>("publish-timestamp-ns").unwrap(), h.publish_timestamp_ns);
        assert_eq!(m.get::<u32>("sensor-width").unwrap(), h.sensor_width);
        assert_eq!(m.get::<u32>("roi-x").unwrap(), h.roi.x);
        assert_eq!(m.get::<u32>("roi-y").unwrap(), h.roi.y);
        assert_eq!(m.get::<u32>("roi-width").unwrap(), h.roi.width);
        assert_eq!(m.get::<u32>("roi-height").unwrap(), h.roi.height);
        assert_eq!(m.get::<f32>("scale").unwrap(), h.scale);
        assert_eq!(m.get::<u64>("plan-id").unwrap(), h.plan_id);
        assert_eq!(m.get::<u64>("plan-source-sequence").unwrap(), h.plan_source_sequence);
        assert_eq!(m.get::<u64>("driver-sequence").unwrap(), h.driver_sequence);
        assert_eq!(m.get::<u32>("flags").unwrap(), h.flags);
        assert_eq!(m.get::<u64>("run-id").unwrap(), h.run_id);
        assert_eq!(m.get::<u64>("publish-index").unwrap(), h.publish_index);
        // PTS differences are capture-time differences (one clock, the system's monotonic).
        let pts = s.pts.expect("a buffer without PTS");
        if let Some((p, ph)) = prev {
            assert!(s.offset > p.offset);
            let d_pts = pts as i128 - p.pts.unwrap() as i128;
            let d_cap = h.capture_timestamp_ns as i128 - ph.capture_timestamp_ns as i128;
            assert!((d_pts - d_cap).abs() < 10_000_000, "PTS step {d_pts} vs capture step {d_cap}");
        }
        prev = Some((s, h));
    }
    assert!(
        found + 2 >= seen.len(),
        "only {found} of {} offsets are frames the test saw",
        seen.len()
    );
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
}
