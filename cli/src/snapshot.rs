//! `fovea snapshot`: one FFoV frame with the applied ROI drawn on it, and the ROI crop of the
//! same sequence, as PNG (plus both headers as JSON).

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use fovea_shm::{CameraName, FrameHeader, Shm, Topic, wait_any};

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
    // Recent FFoV frames, copied out, until an ROI of the same sequence arrives.
    let mut held: Vec<(FrameHeader, Vec<u8>, u64)> = Vec::new();
    let start = Instant::now();
    while start.elapsed() < timeout && !stopped(stop) {
        wait_any(&[&ffov, &roi], Duration::from_millis(100))?;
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
            return write(out, fh, fpx, *freceived, rh, rpx, now_ns());
        }
    }
    bail!("no FFoV and ROI frame of the same sequence within {timeout:?}");
}

fn write(
    out: &Path,
    fh: &FrameHeader,
    fpx: &[u8],
    freceived: u64,
    rh: &FrameHeader,
    rpx: &[u8],
    rreceived: u64,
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
    std::fs::write(&json_path, serde_json::to_string_pretty(&headers)?)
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
