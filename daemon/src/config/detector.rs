//! `[detector]` and `[tracker]`: the saliency detector and the tracker fed by it.

use std::path::{Path, PathBuf};

use super::raw::{RawDetector, RawTracker};
use super::{ConfigError, in_int_range, resolve_path};

/// Saliency detector settings.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorSettings {
    /// ONNX file (absolute, or resolved against the configuration's folder).
    pub model: PathBuf,
    /// Detector settings.
    pub config: fovea_perception::detector::DetectorConfig,
}

/// The validated `[detector]` section: `None` without `model`. The file must exist; whether
/// it is a usable model is checked by loading it (`fovea_daemon::check_models`).
pub(super) fn detector(
    d: &RawDetector,
    file: &str,
    base: &Path,
) -> Result<Option<DetectorSettings>, ConfigError> {
    let Some(model) = d.model.as_ref().map(|m| resolve_path(base, m)) else {
        return Ok(None);
    };
    if !model.is_file() {
        return Err(ConfigError::key(
            file,
            "detector.model",
            format!("{} does not exist", model.display()),
        ));
    }
    for (key, v) in [("detector.confidence", d.confidence), ("detector.nms-iou", d.nms_iou)] {
        if !(v > 0.0 && v <= 1.0) {
            return Err(ConfigError::key(file, key, format!("must be in (0, 1], got {v}")));
        }
    }
    in_int_range(file, "detector.threads", d.threads, 1, 64, "")?;
    let max = fovea_shm::MAX_DETECTIONS as u64;
    in_int_range(file, "detector.max-detections", d.max_detections, 1, max, "")?;
    Ok(Some(DetectorSettings {
        model,
        config: fovea_perception::detector::DetectorConfig {
            variant: d.variant.into(),
            confidence: d.confidence,
            nms_iou: d.nms_iou,
            nms: d.nms.into(),
            max_detections: d.max_detections as usize,
            threads: d.threads as usize,
        },
    }))
}

/// The validated `[tracker]` section, keeping `history` frames of each track.
pub(super) fn tracker(
    t: &RawTracker,
    history: u32,
    file: &str,
) -> Result<fovea_perception::TrackerConfig, ConfigError> {
    if !(0.0..=1.0).contains(&t.min_iou) {
        return Err(ConfigError::key(
            file,
            "tracker.min-iou",
            format!("must be in [0, 1], got {}", t.min_iou),
        ));
    }
    for (key, v) in [
        ("tracker.process-noise", t.process_noise),
        ("tracker.measurement-noise", t.measurement_noise),
    ] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(ConfigError::key(file, key, format!("must be positive, got {v}")));
        }
    }
    if t.min_hits == 0 {
        return Err(ConfigError::key(file, "tracker.min-hits", "must be at least 1"));
    }
    Ok(fovea_perception::TrackerConfig {
        min_iou: t.min_iou,
        same_class_first: t.same_class_first,
        max_age: t.max_age,
        min_hits: t.min_hits,
        history: history as usize,
        kalman: fovea_perception::kalman::KalmanConfig {
            process_noise: t.process_noise,
            measurement_noise: t.measurement_noise,
            ..fovea_perception::kalman::KalmanConfig::default()
        },
    })
}
