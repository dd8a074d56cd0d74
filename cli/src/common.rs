//! Helpers shared by the subcommands.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use fovea_shm::admin::list_services;
use fovea_shm::{CameraName, FrameHeader, FrameSubscriber, Shm, ShmError, Topic};
use serde::Serialize;

/// Set by SIGINT/SIGTERM; long-running commands check it.
pub fn stop_flag() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for s in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(s, 130, Arc::clone(&flag))
            .context("installing signal handlers")?;
        signal_hook::flag::register(s, Arc::clone(&flag)).context("installing signal handlers")?;
    }
    Ok(flag)
}

/// Whether a stop was requested.
pub fn stopped(flag: &AtomicBool) -> bool {
    flag.load(Ordering::Relaxed)
}

/// CLOCK_MONOTONIC now, ns (the clock of every capture timestamp).
pub fn now_ns() -> u64 {
    fovea_drivers::clock::monotonic_ns()
}

/// The camera to use: the one given, or the only one publishing.
pub fn resolve_camera(shm: &Shm, given: Option<&str>) -> anyhow::Result<CameraName> {
    if let Some(name) = given {
        return Ok(CameraName::new(name)?);
    }
    let mut cameras: Vec<String> =
        list_services(shm.config())?.into_iter().map(|s| s.camera).collect();
    cameras.sort();
    cameras.dedup();
    match cameras.as_slice() {
        [one] => Ok(CameraName::new(one)?),
        [] => bail!(
            "no fovea services found: is fovead running (as this user, with the same iceoryx2 config)?"
        ),
        many => bail!("several cameras publish ({}); choose one with --camera", many.join(", ")),
    }
}

/// Opens a frame stream, waiting up to `timeout` for the daemon to create it.
pub fn open_frames(
    shm: &Shm,
    camera: &CameraName,
    topic: Topic,
    timeout: Duration,
) -> anyhow::Result<FrameSubscriber> {
    let start = Instant::now();
    loop {
        match shm.frame_subscriber(camera, topic) {
            Ok(s) => return Ok(s),
            Err(ShmError::NotFound { .. }) if start.elapsed() < timeout => {
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => return Err(e.into()),
        }
    }
}

/// Name of a FourCC code (`RGB3`), or its hex value.
pub fn fourcc_name(code: u32) -> String {
    let b = code.to_le_bytes();
    if b.iter().all(|c| c.is_ascii_graphic()) {
        b.iter().map(|&c| c as char).collect()
    } else {
        format!("0x{code:08x}")
    }
}

/// A frame header as written to CSV/JSON by `record` and `snapshot`.
#[derive(Debug, Clone, Serialize)]
pub struct HeaderRecord {
    /// `ffov` or `roi`.
    pub stream: &'static str,
    /// Camera.
    pub camera: String,
    /// Camera id.
    pub camera_id: u32,
    /// Sequence.
    pub sequence: u64,
    /// Capture time, ns.
    pub capture_timestamp_ns: u64,
    /// Publish time, ns.
    pub publish_timestamp_ns: u64,
    /// Receipt by this client, ns.
    pub receive_timestamp_ns: u64,
    /// Sensor size.
    pub sensor_width: u32,
    /// Sensor size.
    pub sensor_height: u32,
    /// Applied window.
    pub roi_x: u32,
    /// Applied window.
    pub roi_y: u32,
    /// Applied window.
    pub roi_width: u32,
    /// Applied window.
    pub roi_height: u32,
    /// Output size.
    pub width: u32,
    /// Output size.
    pub height: u32,
    /// Bytes per row.
    pub stride: u32,
    /// FourCC name.
    pub pixel_format: String,
    /// Output per sensor pixel.
    pub scale: f32,
    /// Fraction of the sensor's pixels.
    pub budget_fraction: f32,
    /// Plan.
    pub plan_id: u64,
    /// Plan's source frame.
    pub plan_source_sequence: u64,
    /// Driver sequence.
    pub driver_sequence: u64,
    /// Flags.
    pub flags: u32,
    /// File the pixels were written to (empty when not written).
    pub file: String,
}

impl HeaderRecord {
    /// From a header received at `receive_ns`.
    pub fn new(h: &FrameHeader, receive_ns: u64, file: String) -> Self {
        Self {
            stream: if h.stream == fovea_shm::wire::STREAM_ROI { "roi" } else { "ffov" },
            camera: h.camera().to_owned(),
            camera_id: h.camera_id,
            sequence: h.sequence,
            capture_timestamp_ns: h.capture_timestamp_ns,
            publish_timestamp_ns: h.publish_timestamp_ns,
            receive_timestamp_ns: receive_ns,
            sensor_width: h.sensor_width,
            sensor_height: h.sensor_height,
            roi_x: h.roi.x,
            roi_y: h.roi.y,
            roi_width: h.roi.width,
            roi_height: h.roi.height,
            width: h.width,
            height: h.height,
            stride: h.stride,
            pixel_format: fourcc_name(h.pixel_format),
            scale: h.scale,
            budget_fraction: h.budget_fraction,
            plan_id: h.plan_id,
            plan_source_sequence: h.plan_source_sequence,
            driver_sequence: h.driver_sequence,
            flags: h.flags,
            file,
        }
    }

    /// CSV column names.
    pub const CSV_HEADER: &'static str = "stream,camera,camera_id,sequence,capture_timestamp_ns,publish_timestamp_ns,receive_timestamp_ns,sensor_width,sensor_height,roi_x,roi_y,roi_width,roi_height,width,height,stride,pixel_format,scale,budget_fraction,plan_id,plan_source_sequence,driver_sequence,flags,file";

    /// One CSV row (no field contains a comma: camera names and file names are restricted).
    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.stream,
            self.camera,
            self.camera_id,
            self.sequence,
            self.capture_timestamp_ns,
            self.publish_timestamp_ns,
            self.receive_timestamp_ns,
            self.sensor_width,
            self.sensor_height,
            self.roi_x,
            self.roi_y,
            self.roi_width,
            self.roi_height,
            self.width,
            self.height,
            self.stride,
            self.pixel_format,
            self.scale,
            self.budget_fraction,
            self.plan_id,
            self.plan_source_sequence,
            self.driver_sequence,
            self.flags,
            self.file
        )
    }
}

/// `(p50, p99)` of `v`, nearest rank, sorting `v`; `None` when empty.
pub fn percentiles(v: &mut [u64]) -> Option<(u64, u64)> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    let rank = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    Some((rank(0.5), rank(0.99)))
}

/// Locks `m` for the worker threads of `fovea eval` and `fovea dataset policy`: a worker
/// that panicked leaves its results behind, not a poisoned lock.
pub fn lock<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fourcc_names() {
        assert_eq!(fourcc_name(u32::from_le_bytes(*b"RGB3")), "RGB3");
        assert_eq!(fourcc_name(1), "0x00000001");
    }

    #[test]
    fn csv_has_as_many_fields_as_columns() {
        let r = HeaderRecord::new(&FrameHeader::default(), 1, "x.png".into());
        assert_eq!(r.csv_row().split(',').count(), HeaderRecord::CSV_HEADER.split(',').count());
    }
}
