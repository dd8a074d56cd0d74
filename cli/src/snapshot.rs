//! `fovea snapshot`: one FFoV frame with the applied ROI drawn on it, and the ROI crop of the
//! same sequence, as PNG (plus both headers as JSON).

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use fovea_shm::{CameraName, DetectionsMsg, FrameHeader, Shm, Topic, TracksMsg, wait_any};

use crate::common::{HeaderRecord, now_ns, open_frames, stopped};
use crate::image::{draw_rect, packed, to_rgb, write_png};

/// FFoV and ROI frames held while waiting for the detections of one of them: the detector
/// takes a few frame periods (up to about 10 on a busy machine), so its newest message belongs
/// to a frame that many sequences old.
const HOLD_FRAMES: usize = 32;
/// Memory the held frames may take together (a 200 MP profile's 4096x3072 RGB frames are
/// 37.7 MB each).
const HOLD_BYTES: usize = 512 << 20;

/// A frame copied out of shared memory: header, pixels, receipt time (ns).
type HeldFrame = (FrameHeader, Vec<u8>, u64);

/// Frames copied out of shared memory, newest last, at most `cap` of them.
struct Held {
    frames: std::collections::VecDeque<HeldFrame>,
    cap: usize,
}

impl Held {
    fn new() -> Self {
        Self { frames: std::collections::VecDeque::new(), cap: HOLD_FRAMES }
    }

    fn push(&mut self, h: FrameHeader, px: &[u8]) {
        self.cap = (HOLD_BYTES / px.len().max(1)).clamp(2, HOLD_FRAMES);
        while self.frames.len() >= self.cap {
            self.frames.pop_front();
        }
        self.frames.push_back((h, px.to_vec(), now_ns()));
    }

    fn get(&self, sequence: u64) -> Option<&HeldFrame> {
        self.frames.iter().rev().find(|(h, _, _)| h.sequence == sequence)
    }
}

/// Keeps the newest `n` messages.
fn keep<T>(v: &mut std::collections::VecDeque<T>, m: T, n: usize) {
    if v.len() >= n {
        v.pop_front();
    }
    v.push_back(m);
}

/// Runs `fovea snapshot`.
///
/// Everything drawn belongs to one frame: the FFoV and ROI of one sequence and, when the
/// daemon runs a detector, the detections and tracks computed from that same FFoV (the newest
/// sequence for which all four are at hand).
pub fn run(
    shm: &Shm,
    camera: &CameraName,
    out: &Path,
    timeout: Duration,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let ffov = open_frames(shm, camera, Topic::Ffov, timeout)?;
    let roi = open_frames(shm, camera, Topic::Roi, timeout)?;
    // Detections and tracks exist only when the daemon runs a detector.
    let dets = shm.detections_subscriber(camera).ok();
    let tracks = shm.tracks_subscriber(camera).ok();
    let mut det_msgs: std::collections::VecDeque<DetectionsMsg> = Default::default();
    let mut track_msgs: std::collections::VecDeque<TracksMsg> = Default::default();
    let (mut ffovs, mut rois) = (Held::new(), Held::new());
    let start = Instant::now();
    while start.elapsed() < timeout && !stopped(stop) {
        wait_any(&[&ffov, &roi], Duration::from_millis(100))?;
        while let Some(f) = ffov.try_next()? {
            let (h, px) = f.parts();
            ffovs.push(*h, px);
        }
        while let Some(r) = roi.try_next()? {
            let (h, px) = r.parts();
            rois.push(*h, px);
        }
        if let Some(d) = &dets {
            while let Some(m) = d.try_next()? {
                keep(&mut det_msgs, m, HOLD_FRAMES);
            }
        }
        if let Some(t) = &tracks {
            while let Some(m) = t.try_next()? {
                keep(&mut track_msgs, m, HOLD_FRAMES);
            }
        }
        let pair = |s: u64| ffovs.get(s).zip(rois.get(s));
        let newest_pair = || rois.frames.iter().rev().find_map(|(h, _, _)| pair(h.sequence));
        if dets.is_none() && tracks.is_none() {
            // No detector: the newest sequence of which both frames are here.
            if let Some((f, r)) = newest_pair() {
                return write(out, f, r, None, None);
            }
            continue;
        }
        // The newest detections whose frame (and, with a tracker, tracks) are at hand.
        for d in det_msgs.iter().rev() {
            let t = track_msgs.iter().rev().find(|t| t.sequence == d.sequence);
            if tracks.is_some() && t.is_none() {
                continue;
            }
            if let Some((f, r)) = pair(d.sequence) {
                return write(out, f, r, Some(d), t);
            }
        }
        // After half the wait, the frames without boxes rather than nothing: the detector has
        // published nothing yet, or only for frames older than those held.
        if start.elapsed() > timeout / 2
            && let Some((f, r)) = newest_pair()
        {
            tracing::warn!(
                detections = det_msgs.len(),
                held = ffovs.frames.len(),
                "no detections for any held frame; the snapshot has no boxes"
            );
            return write(out, f, r, None, None);
        }
    }
    bail!("no FFoV and ROI frame of the same sequence within {timeout:?}");
}

fn write(
    out: &Path,
    (fh, fpx, freceived): &HeldFrame,
    (rh, rpx, rreceived): &HeldFrame,
    dets: Option<&DetectionsMsg>,
    tracks: Option<&TracksMsg>,
) -> anyhow::Result<()> {
    let (freceived, rreceived) = (*freceived, *rreceived);
    let (ffov, ch) = packed(fh.width, fh.height, fh.stride, fh.pixel_format, fpx)?;
    let mut annotated = to_rgb(&ffov, ch);
    // The ROI's sensor window in FFoV pixels.
    let sx = f64::from(fh.width) / f64::from(fh.sensor_width.max(1));
    let sy = f64::from(fh.height) / f64::from(fh.sensor_height.max(1));
    let rect = (
        (f64::from(rh.roi.x) * sx).round() as i64,
        (f64::from(rh.roi.y) * sy).round() as i64,
        (f64::from(rh.roi.width) * sx).round().max(1.0) as i64,
        (f64::from(rh.roi.height) * sy).round().max(1.0) as i64,
    );
    let to_ffov = |x1: f32, y1: f32, x2: f32, y2: f32| {
        (
            (f64::from(x1) * sx).round() as i64,
            (f64::from(y1) * sy).round() as i64,
            (f64::from(x2 - x1) * sx).round().max(1.0) as i64,
            (f64::from(y2 - y1) * sy).round().max(1.0) as i64,
        )
    };
    // Detections in cyan, confirmed tracks in magenta, the applied ROI in yellow.
    if let Some(d) = dets {
        for w in d.detections() {
            draw_rect(
                &mut annotated,
                fh.width,
                fh.height,
                to_ffov(w.x1, w.y1, w.x2, w.y2),
                1,
                [0, 230, 255],
            );
        }
    }
    if let Some(t) = tracks {
        for w in t.tracks() {
            draw_rect(
                &mut annotated,
                fh.width,
                fh.height,
                to_ffov(w.x1 - 2.0, w.y1 - 2.0, w.x2 + 2.0, w.y2 + 2.0),
                1,
                [255, 0, 200],
            );
        }
    }
    draw_rect(&mut annotated, fh.width, fh.height, rect, 2, [255, 220, 0]);
    let ffov_path = out.join("ffov.png");
    write_png(&ffov_path, fh.width, fh.height, 3, &annotated)?;
    let (roi, rch) = packed(rh.width, rh.height, rh.stride, rh.pixel_format, rpx)?;
    let roi_path = out.join("roi.png");
    write_png(&roi_path, rh.width, rh.height, rch, &roi)?;
    let headers = [
        HeaderRecord::new(fh, freceived, "ffov.png".into()),
        HeaderRecord::new(rh, rreceived, "roi.png".into()),
    ];
    let json_path = out.join("snapshot.json");
    let detections: Vec<serde_json::Value> = dets
        .map(|d| {
            d.detections()
                .iter()
                .map(|w| serde_json::json!({"class": w.class, "score": w.score, "box": [w.x1, w.y1, w.x2, w.y2]}))
                .collect()
        })
        .unwrap_or_default();
    let track_list: Vec<serde_json::Value> = tracks
        .map(|t| {
            t.tracks()
                .iter()
                .map(|w| serde_json::json!({"id": w.id, "class": w.class, "score": w.score, "box": [w.x1, w.y1, w.x2, w.y2], "velocity": [w.vx, w.vy]}))
                .collect()
        })
        .unwrap_or_default();
    // Which frame everything drawn was computed from: the FFoV and ROI share `sequence`;
    // the detections and tracks say theirs (the same one whenever they are drawn).
    let doc = serde_json::json!({
        "sequence": fh.sequence,
        "frames": headers,
        "detections_sequence": dets.map(|d| d.sequence),
        "detections": detections,
        "tracks_sequence": tracks.map(|t| t.sequence),
        "tracks": track_list,
    });
    std::fs::write(&json_path, serde_json::to_string_pretty(&doc)?)
        .with_context(|| format!("writing {}", json_path.display()))?;
    println!(
        "sequence {}: {} (FFoV {}x{}, ROI drawn at {},{} {}x{}), {} (ROI {}x{}), {}",
        fh.sequence,
        ffov_path.display(),
        fh.width,
        fh.height,
        rh.roi.x,
        rh.roi.y,
        rh.roi.width,
        rh.roi.height,
        roi_path.display(),
        rh.width,
        rh.height,
        json_path.display()
    );
    Ok(())
}
