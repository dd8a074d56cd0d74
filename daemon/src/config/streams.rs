//! `[streams]`: what the sensor reads each frame, as fractions of the sensor, and the pixel
//! budget they add up to.

use fovea_drivers::{PixelFormat, StreamConfig};

use super::raw::{Mode, RawStreams};
use super::{ConfigError, in_int_range, in_range};

/// Stream geometry as fractions, resolved against a sensor size by [`StreamsConfig::resolve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamsConfig {
    /// What the sensor reads.
    pub mode: AcquisitionMode,
    /// FFoV output pixels per sensor pixel (per axis).
    pub ffov_scale: f64,
    /// ROI area as a fraction of the field of view (aspect kept).
    pub roi_fraction: f64,
    /// ROI output pixels per sensor pixel (1 = full resolution).
    pub roi_scale: f64,
    /// Frame rate.
    pub fps: f64,
    /// Pixel format.
    pub format: PixelFormat,
}

impl StreamsConfig {
    /// The stream configuration for a `width × height` sensor.
    pub fn resolve(&self, width: u32, height: u32) -> StreamConfig {
        let r = |v: f64| (v.round() as u32).max(1);
        let side = self.roi_fraction.sqrt();
        let (roi_w, roi_h) = (r(f64::from(width) * side), r(f64::from(height) * side));
        let mut s = StreamConfig {
            ffov_width: r(f64::from(width) * self.ffov_scale),
            ffov_height: r(f64::from(height) * self.ffov_scale),
            roi_width: roi_w,
            roi_height: roi_h,
            roi_output_width: r(f64::from(roi_w) * self.roi_scale),
            roi_output_height: r(f64::from(roi_h) * self.roi_scale),
            format: self.format,
            fps: self.fps,
            roi_period: 0,
        };
        match self.mode {
            AcquisitionMode::Foveated => {}
            AcquisitionMode::Spatial => {
                (s.roi_width, s.roi_height, s.roi_output_width, s.roi_output_height) = (0, 0, 0, 0);
            }
            AcquisitionMode::Temporal { period } => {
                (s.ffov_width, s.ffov_height) = (0, 0);
                (s.roi_width, s.roi_height, s.roi_output_width, s.roi_output_height) =
                    (width, height, width, height);
                s.roi_period = period;
            }
        }
        s
    }

    /// Pixels read out per frame (on average) as a fraction of the sensor's pixels, before
    /// the sizes are rounded to whole pixels ([`resolved_budget`] is after).
    pub fn pixel_budget(&self) -> f64 {
        match self.mode {
            AcquisitionMode::Foveated => {
                self.ffov_scale * self.ffov_scale
                    + self.roi_fraction * self.roi_scale * self.roi_scale
            }
            AcquisitionMode::Spatial => self.ffov_scale * self.ffov_scale,
            AcquisitionMode::Temporal { period } => 1.0 / f64::from(period.max(1)),
        }
    }
}

/// What the sensor reads each frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AcquisitionMode {
    /// A downsampled FFoV and a planned full-resolution ROI (the product).
    Foveated,
    /// Baseline: only the FFoV, larger (`ffov-scale` chosen for the budget), no ROI.
    Spatial,
    /// Baseline: no FFoV; the whole sensor at full resolution every `period` frames.
    Temporal {
        /// Frames between full-resolution reads.
        period: u32,
    },
}

impl AcquisitionMode {
    /// Whether there is an ROI to plan.
    pub fn plans(&self) -> bool {
        *self == AcquisitionMode::Foveated
    }

    /// Whether there is an FFoV stream.
    pub fn has_ffov(&self) -> bool {
        !matches!(self, AcquisitionMode::Temporal { .. })
    }
}

/// Budget of resolved sizes: exact pixel counts over the sensor's, per frame on average.
pub fn resolved_budget(s: &StreamConfig, width: u32, height: u32) -> f64 {
    let px = |w: u32, h: u32| f64::from(w) * f64::from(h);
    (px(s.ffov_width, s.ffov_height)
        + px(s.roi_output_width, s.roi_output_height) / f64::from(s.roi_period.max(1)))
        / px(width, height)
}

/// The validated `[streams]` section, at the sensor's frame rate and pixel format; its sizes
/// are checked against the sensor when its size is known in advance.
pub(super) fn streams(
    st: &RawStreams,
    file: &str,
    fps: f64,
    format: PixelFormat,
    sensor_size: Option<(u32, u32)>,
) -> Result<StreamsConfig, ConfigError> {
    in_range(file, "streams.ffov-scale", st.ffov_scale, 0.0, 1.0)?;
    in_range(file, "streams.roi-fraction", st.roi_fraction, 0.0, 1.0)?;
    in_range(file, "streams.roi-scale", st.roi_scale, 0.0, 1.0)?;
    let mode = match st.mode {
        Mode::Foveated => AcquisitionMode::Foveated,
        Mode::Spatial => AcquisitionMode::Spatial,
        Mode::Temporal => {
            in_int_range(file, "streams.temporal-period", st.temporal_period, 1, 255, " frames")?;
            AcquisitionMode::Temporal { period: st.temporal_period }
        }
    };
    let streams = StreamsConfig {
        mode,
        ffov_scale: st.ffov_scale,
        roi_fraction: st.roi_fraction,
        roi_scale: st.roi_scale,
        fps,
        format,
    };
    if let Some(stated) = st.pixel_budget {
        nominal_budget(&streams, st, stated, file)?;
    }
    if let Some((w, h)) = sensor_size {
        fits_the_sensor(&streams, st.pixel_budget, w, h, file)?;
    }
    Ok(streams)
}

/// `streams.pixel-budget`, when stated, must be what the fractions add up to.
fn nominal_budget(
    streams: &StreamsConfig,
    st: &RawStreams,
    stated: f64,
    file: &str,
) -> Result<(), ConfigError> {
    let budget = streams.pixel_budget();
    if (stated - budget).abs() <= 0.005 {
        return Ok(());
    }
    let reason = match streams.mode {
        AcquisitionMode::Foveated => format!(
            "{stated} does not match ffov-scale² + roi-fraction × roi-scale² = {}² + {} × {}² = {budget:.4}",
            st.ffov_scale, st.roi_fraction, st.roi_scale
        ),
        AcquisitionMode::Spatial => format!(
            "{stated} does not match ffov-scale² = {}² = {budget:.4} (spatial mode)",
            st.ffov_scale
        ),
        AcquisitionMode::Temporal { period } => format!(
            "{stated} does not match 1 / temporal-period = 1 / {period} = {budget:.4} (temporal mode)"
        ),
    };
    Err(ConfigError::key(file, "streams.pixel-budget", reason))
}

/// The sizes a `w × h` sensor really reads: the stated budget must hold after rounding to
/// whole pixels (at least one, which on a small sensor is far from the nominal budget), and
/// every side must fit the USB protocol.
fn fits_the_sensor(
    streams: &StreamsConfig,
    stated: Option<f64>,
    w: u32,
    h: u32,
    file: &str,
) -> Result<(), ConfigError> {
    let r = streams.resolve(w, h);
    let resolved = resolved_budget(&r, w, h);
    if let Some(stated) = stated
        && (stated - resolved).abs() > 0.005
    {
        let every = if r.roi_period > 1 {
            format!(" every {} frames", r.roi_period)
        } else {
            String::new()
        };
        return Err(ConfigError::key(
            file,
            "streams.pixel-budget",
            format!(
                "{stated} is not what a {w}x{h} sensor reads: its streams round to FFoV {}x{} and ROI {}x{} -> {}x{}{every}, {resolved:.4} of its pixels per frame",
                r.ffov_width,
                r.ffov_height,
                r.roi_width,
                r.roi_height,
                r.roi_output_width,
                r.roi_output_height,
            ),
        ));
    }
    for (key, v) in [
        ("streams.ffov-scale", r.ffov_width.max(r.ffov_height)),
        ("streams.roi-fraction", r.roi_output_width.max(r.roi_output_height)),
    ] {
        if v > u32::from(u16::MAX) {
            return Err(ConfigError::key(
                file,
                key,
                format!("gives a {v}-pixel side; the USB protocol carries at most 65535"),
            ));
        }
    }
    Ok(())
}
