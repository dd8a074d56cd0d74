//! The inference stage: the saliency detector on the newest FFoV frame, read where it lies in
//! shared memory (the detector letterboxes it straight into its reused input tensor).
//!
//! The detector takes longer than a frame period on small CPUs, so the stage always takes the
//! newest frame and skips the ones that arrived meanwhile; the tracker predicts through them.
//! Results go to the policy thread (crossbeam) and to clients (`fovea/<camera>/detections`).

use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::{Sender, TrySendError};
use fovea_drivers::clock::monotonic_ns;
use fovea_perception::detector::YoloDetector;
use fovea_perception::learned::{roi_align, roi_align_len};
use fovea_shm::wire::WireDetection;
use fovea_shm::{CameraName, Qos, Shm, ShmConfig, ShmError, Topic};

use crate::policy::DetectedFrame;
use crate::shared::{Shared, Stage, frame_subscriber_when_ready, frame_view};
use crate::shutdown::Shutdown;

/// Everything the inference thread needs.
pub struct InferenceStage {
    /// Camera.
    pub camera: CameraName,
    /// Camera id.
    pub camera_id: u32,
    /// iceoryx2 configuration.
    pub shm: ShmConfig,
    /// Subscribers per service.
    pub max_subscribers: usize,
    /// The loaded detector.
    pub detector: YoloDetector,
    /// Results to the policy thread.
    pub results: Sender<DetectedFrame>,
    /// Also send each detection's RoIAlign features on the stride-8 map (the learned policy's
    /// global features).
    pub features: bool,
    /// With `features`: also the RoIAlign features at this box (sensor pixels), the learned
    /// policy's conditioning target, in the first frame sent (the one the planner starts
    /// with).
    pub condition: Option<fovea_perception::BBox>,
    /// Shared state.
    pub shared: Arc<Shared>,
    /// Stop.
    pub shutdown: Shutdown,
}

impl InferenceStage {
    /// Runs until shutdown.
    ///
    /// # Errors
    /// [`ShmError`] when the services cannot be opened or used.
    pub fn run(mut self) -> Result<(), ShmError> {
        let shm = Shm::new("fovead_inference", &self.shm)?;
        let publisher =
            shm.detections_publisher(&self.camera, Qos::perception(self.max_subscribers))?;
        let Some(ffov) = frame_subscriber_when_ready(
            &shm,
            &self.camera,
            Topic::Ffov,
            &self.shared,
            Stage::Inference,
            &self.shutdown,
        )?
        else {
            return Ok(());
        };
        let mut dets = Vec::with_capacity(300);
        let mut warned = false;
        // The condition features go with the first frame that reaches the policy thread.
        let mut condition_sent = false;
        while !self.shutdown.is_requested() {
            self.shared.beat(Stage::Inference, monotonic_ns());
            let Some((frame, _skipped)) = ffov.latest(Duration::from_millis(100))? else {
                continue;
            };
            let (h, pixels) = frame.parts();
            let Some(view) = frame_view(h, pixels) else {
                if !std::mem::replace(&mut warned, true) {
                    tracing::warn!(
                        fourcc = h.pixel_format,
                        "the detector cannot read this pixel format"
                    );
                }
                continue;
            };
            let t0 = monotonic_ns();
            if let Err(e) = self.detector.detect(&view, &mut dets) {
                tracing::warn!(error = %e, seq = h.sequence, "detection failed");
                continue;
            }
            let took = monotonic_ns() - t0;
            self.shared.record_inference(took);
            let (sequence, driver_sequence, capture) =
                (h.sequence, h.driver_sequence, h.capture_timestamp_ns);
            let (sx, sy) =
                (h.sensor_width as f32 / h.width as f32, h.sensor_height as f32 / h.height as f32);
            // The sample goes back to the daemon before publishing.
            drop(frame);
            let camera_id = self.camera_id;
            publisher.publish_with(|m| {
                m.sequence = sequence;
                m.capture_timestamp_ns = capture;
                m.inference_ns = took;
                m.camera_id = camera_id;
                let n = dets.len().min(fovea_shm::MAX_DETECTIONS);
                for (w, d) in m.detections.iter_mut().zip(&dets[..n]) {
                    *w = WireDetection {
                        x1: d.bbox.x1 * sx,
                        y1: d.bbox.y1 * sy,
                        x2: d.bbox.x2 * sx,
                        y2: d.bbox.y2 * sy,
                        score: d.score,
                        class: d.class,
                        angle: d.angle,
                        reserved: 0,
                    };
                }
                m.count = n as u32;
            })?;
            let mut global = Vec::new();
            let mut condition = Vec::new();
            if self.features
                && let Some(map) = self.detector.feature_map()
            {
                let n = roi_align_len(map.channels);
                global.resize(n * dets.len(), 0.0);
                for (i, d) in dets.iter().enumerate() {
                    roi_align(&map, &d.bbox, &mut global[i * n..(i + 1) * n]);
                }
                if let Some(b) = self.condition.filter(|_| !condition_sent) {
                    condition.resize(n, 0.0);
                    roi_align(&map, &b.scaled(1.0 / sx, 1.0 / sy), &mut condition);
                }
            }
            let with_condition = !condition.is_empty();
            match self.results.try_send(DetectedFrame {
                sequence,
                driver_sequence,
                detections: dets.clone(),
                global,
                condition,
            }) {
                Ok(()) => condition_sent |= with_condition,
                Err(TrySendError::Full(_)) => {}
                Err(TrySendError::Disconnected(_)) => break,
            }
            tracing::trace!(seq = sequence, n = dets.len(), ms = took as f64 / 1e6, "detected");
        }
        Ok(())
    }
}
