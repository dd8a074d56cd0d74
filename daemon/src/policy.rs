//! The policy stage: receding-horizon ROI planning.
//!
//! Every `T_a` frames the policy thread takes the newest FFoV frame (from shared memory, like
//! any client), asks its [`Policy`] for the next `T_p` windows and hands the plan to the
//! capture thread (which sends it to the sensor) and to clients (`fovea/<camera>/plan`).
//! This release ships the scripted policies; detection-driven ones replace them behind the
//! same trait.

use std::time::Duration;

use crossbeam_channel::{Sender, TrySendError};
use fovea_drivers::clock::monotonic_ns;
use fovea_drivers::{PixelRect, RoiSchedule, RoiTarget};
use fovea_shm::{CameraName, Qos, Shm, ShmConfig, ShmError, Topic, WireRect};

use crate::config::{PolicyConfig, PolicyKind};
use crate::shared::{Shared, Stage};
use crate::shutdown::Shutdown;

/// Policy codes in `RoiPlan::policy`.
pub mod code {
    /// Fixed point.
    pub const FIXED: u32 = 1;
    /// Scripted path.
    pub const SCRIPTED: u32 = 2;
}

/// Geometry a policy plans for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanGeometry {
    /// Sensor width.
    pub sensor_width: u32,
    /// Sensor height.
    pub sensor_height: u32,
    /// ROI window width.
    pub roi_width: u32,
    /// ROI window height.
    pub roi_height: u32,
    /// Frame rate (frame `n` is at `n / fps` seconds).
    pub fps: f64,
}

/// Chooses where the ROI goes. Pure: everything it needs is passed in.
pub trait Policy {
    /// Code written into published plans.
    fn code(&self) -> u32;

    /// Fills `out` with one window for each of the `horizon` frames after `source_sequence`.
    fn plan(
        &mut self,
        source_sequence: u64,
        horizon: u32,
        geometry: &PlanGeometry,
        out: &mut Vec<RoiTarget>,
    );
}

/// The ROI stays on one point.
#[derive(Debug, Clone)]
pub struct FixedPolicy {
    centre: (f64, f64),
}

impl Policy for FixedPolicy {
    fn code(&self) -> u32 {
        code::FIXED
    }

    fn plan(&mut self, source: u64, horizon: u32, g: &PlanGeometry, out: &mut Vec<RoiTarget>) {
        out.clear();
        let rect = window_at(self.centre, g);
        out.extend((1..=u64::from(horizon)).map(|k| RoiTarget { sequence: source + k, rect }));
    }
}

/// The ROI follows a closed polyline at constant speed, one loop per period.
#[derive(Debug, Clone)]
pub struct ScriptedPolicy {
    path: Vec<(f64, f64)>,
    period_s: f64,
}

impl ScriptedPolicy {
    /// Position (normalised) at time `t` seconds.
    pub fn position(&self, t: f64) -> (f64, f64) {
        let n = self.path.len();
        if n == 1 {
            return self.path[0];
        }
        let phase = (t / self.period_s).rem_euclid(1.0) * n as f64;
        let i = (phase.floor() as usize).min(n - 1);
        let f = phase - i as f64;
        let (a, b) = (self.path[i], self.path[(i + 1) % n]);
        (a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f)
    }
}

impl Policy for ScriptedPolicy {
    fn code(&self) -> u32 {
        code::SCRIPTED
    }

    fn plan(&mut self, source: u64, horizon: u32, g: &PlanGeometry, out: &mut Vec<RoiTarget>) {
        out.clear();
        for k in 1..=u64::from(horizon) {
            let seq = source + k;
            let rect = window_at(self.position(seq as f64 / g.fps), g);
            out.push(RoiTarget { sequence: seq, rect });
        }
    }
}

fn window_at(centre: (f64, f64), g: &PlanGeometry) -> PixelRect {
    PixelRect::centred_at(
        centre.0 * f64::from(g.sensor_width),
        centre.1 * f64::from(g.sensor_height),
        g.roi_width,
        g.roi_height,
        g.sensor_width,
        g.sensor_height,
    )
}

/// The configured policy.
pub fn make_policy(cfg: &PolicyConfig) -> Box<dyn Policy + Send> {
    match &cfg.kind {
        PolicyKind::Fixed { centre } => Box::new(FixedPolicy { centre: *centre }),
        PolicyKind::Scripted { path, period_s } => {
            Box::new(ScriptedPolicy { path: path.clone(), period_s: *period_s })
        }
    }
}

/// Everything the policy thread needs.
pub struct PolicyStage {
    /// Camera.
    pub camera: CameraName,
    /// Camera id.
    pub camera_id: u32,
    /// iceoryx2 configuration.
    pub shm: ShmConfig,
    /// Subscribers per service.
    pub max_subscribers: usize,
    /// Horizon settings.
    pub config: PolicyConfig,
    /// Geometry.
    pub geometry: PlanGeometry,
    /// Most targets the sensor takes per plan.
    pub max_targets: usize,
    /// The policy.
    pub policy: Box<dyn Policy + Send>,
    /// Plans to the capture thread.
    pub plans: Sender<RoiSchedule>,
    /// Shared state.
    pub shared: std::sync::Arc<Shared>,
    /// Stop.
    pub shutdown: Shutdown,
}

impl PolicyStage {
    /// Runs until shutdown.
    ///
    /// # Errors
    /// [`ShmError`] when the services cannot be opened or used.
    pub fn run(mut self) -> Result<(), ShmError> {
        let shm = Shm::new("fovead_policy", &self.shm)?;
        let plan_pub = shm.plan_publisher(&self.camera, Qos::plans(self.max_subscribers))?;
        // The capture thread creates the frame services; wait for them.
        let ffov = loop {
            match shm.frame_subscriber(&self.camera, Topic::Ffov) {
                Ok(s) => break s,
                Err(ShmError::NotFound { .. }) if !self.shutdown.is_requested() => {
                    self.shared.beat(Stage::Policy, monotonic_ns());
                    std::thread::sleep(Duration::from_millis(20));
                }
                Err(e) => return Err(e),
            }
        };
        let horizon = self.config.horizon.min(self.max_targets as u32).max(1);
        if horizon < self.config.horizon {
            tracing::warn!(
                configured = self.config.horizon,
                used = horizon,
                "the sensor takes shorter plans than policy.horizon"
            );
        }
        let mut targets = Vec::with_capacity(horizon as usize);
        let mut next_plan_at: Option<u64> = None;
        let mut plan_id = 0u64;
        while !self.shutdown.is_requested() {
            self.shared.beat(Stage::Policy, monotonic_ns());
            // New subscribers get the recent plans even between replans.
            plan_pub.update_connections()?;
            let Some((frame, _skipped)) = ffov.latest(Duration::from_millis(100))? else {
                continue;
            };
            let seq = frame.header().sequence;
            drop(frame);
            if next_plan_at.is_some_and(|n| seq < n) {
                continue;
            }
            next_plan_at = Some(seq + u64::from(self.config.replan_interval));
            self.policy.plan(seq, horizon, &self.geometry, &mut targets);
            plan_id += 1;
            let schedule = RoiSchedule { plan_id, source_sequence: seq, targets: targets.clone() };
            match self.plans.try_send(schedule) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    tracing::warn!(plan_id, "capture thread is behind; plan dropped");
                    continue;
                }
                Err(TrySendError::Disconnected(_)) => break,
            }
            let code = self.policy.code();
            let camera_id = self.camera_id;
            plan_pub.publish_with(|p| {
                p.plan_id = plan_id;
                p.source_sequence = seq;
                p.created_timestamp_ns = monotonic_ns();
                p.camera_id = camera_id;
                p.policy = code;
                p.count = targets.len() as u32;
                for (e, t) in p.entries.iter_mut().zip(&targets) {
                    e.target_sequence = t.sequence;
                    e.rect = WireRect {
                        x: t.rect.x,
                        y: t.rect.y,
                        width: t.rect.width,
                        height: t.rect.height,
                    };
                    e.object_id = 0;
                    e.score = 0.0;
                }
            })?;
            self.shared.plans.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            tracing::trace!(plan_id, source = seq, "plan published");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: PlanGeometry = PlanGeometry {
        sensor_width: 1920,
        sensor_height: 1080,
        roi_width: 480,
        roi_height: 270,
        fps: 30.0,
    };

    #[test]
    fn fixed_plans_cover_the_horizon() {
        let mut p = FixedPolicy { centre: (0.5, 0.5) };
        let mut out = Vec::new();
        p.plan(100, 16, &G, &mut out);
        assert_eq!(out.len(), 16);
        assert_eq!((out[0].sequence, out[15].sequence), (101, 116));
        assert!(out.iter().all(|t| t.rect == PixelRect::new(720, 405, 480, 270)));
    }

    #[test]
    fn scripted_path_loops_and_stays_on_the_sensor() {
        let mut p = ScriptedPolicy {
            path: vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)],
            period_s: 4.0,
        };
        assert_eq!(p.position(0.0), (0.0, 0.0));
        assert_eq!(p.position(1.5), (1.0, 0.5));
        assert_eq!(p.position(4.0), (0.0, 0.0));
        let mut out = Vec::new();
        p.plan(0, 200, &G, &mut out);
        assert_eq!(out.len(), 200);
        assert!(out.iter().all(|t| t.rect.fits_in(1920, 1080) && t.rect.width == 480));
        assert!(out.windows(2).all(|w| w[1].sequence == w[0].sequence + 1));
        // It moves.
        assert_ne!(out[0].rect, out[60].rect);
    }
}
