//! `fovea snapshot`: one FFoV frame with the applied ROI drawn on it, and the ROI crop of the
//! same sequence, as PNG (plus both headers as JSON).

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use fovea_shm::{CameraName, DetectionsMsg, FrameHeader, Shm, Topic, TracksMsg, wait_any};

use crate::common::{HeaderRecord, now_ns, open_frames, stopped};
use crate::image::{draw_rect, packed, to_rgb, write_png};

/// Runs `fovea snapshot`.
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
    let mut det_msgs: Vec<DetectionsMsg> = Vec::new();
    let mut track_msgs: Vec<TracksMsg> = Vec::new();
    // Recent FFoV frames, copied out, until an ROI of the same sequence arrives.
    let mut held: Vec<(FrameHeader, Vec<u8>, u64)> = Vec::new();
    let start = Instant::now();
    while start.elapsed() < timeout && !stopped(stop) {
        wait_any(&[&ffov, &roi], Duration::from_millis(100))?;
        if let Some(d) = &dets {
            while let Some(m) = d.try_next()? {
                det_msgs.push(m);
                if det_msgs.len() > 8 {
                    det_msgs.remove(0);
                }
            }
        }
        if let Some(t) = &tracks {
            while let Some(m) = t.try_next()? {
                track_msgs.push(m);
                if track_msgs.len() > 8 {
                    track_msgs.remove(0);
                }
            }
        }
        while let Some(f) = ffov.try_next()? {
            let (h, px) = f.parts();
            held.push((*h, px.to_vec(), now_ns()));
            if held.len() > 4 {
                held.remove(0);
            }
        }
        while let Some(r) = roi.try_next()? {
            let (rh, rpx) = r.parts();
            let Some((fh, fpx, freceived)) =
                held.iter().find(|(h, _, _)| h.sequence == rh.sequence)
            else {
                continue;
            };
            // The newest detections and tracks at or before this frame.
            let d = det_msgs.iter().rev().find(|m| m.sequence <= rh.sequence);
            let t = track_msgs.iter().rev().find(|m| m.sequence <= rh.sequence);
            // With a detector running, wait (up to half the timeout) for a pair that has
            // detections and tracks to draw: the first messages arrive a few frames late.
            let missing = (dets.is_some() && d.is_none()) || (tracks.is_some() && t.is_none());
            if missing && start.elapsed() < timeout / 2 {
                continue;
            }
            return write(out, fh, fpx, *freceived, rh, rpx, now_ns(), d, t);
        }
    }
    bail!("no FFoV and ROI frame of the same sequence within {timeout:?}");
}

#[allow(clippy::too_many_arguments)]
fn write(
    out: &Path,
    fh: &FrameHeader,
    fpx: &[u8],
    freceived: u64,
    rh: &FrameHeader,
    rpx: &[u8],
    rreceived: u64,
    dets: Option<&DetectionsMsg>,
    tracks: Option<&TracksMsg>,
) -> anyhow::Result<()> {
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
    let doc = serde_json::json!({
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
