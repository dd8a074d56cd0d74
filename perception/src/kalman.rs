//! A constant-velocity Kalman filter over boxes, in nalgebra (fixed-size, stack only).
//!
//! State `[cx, cy, w, h, vcx, vcy, vw, vh]` (box centre and size, and their velocities per
//! frame), measurement `[cx, cy, w, h]`. The noise is scale-aware, as in DeepSORT and ByteTrack:
//! the paper's process noise 0.001 and measurement noise 0.01 are standard deviations as
//! fractions of the box height, so `Q = (q·h)²·I` and `R = (r·h)²·I` with `h` the current box
//! height. A box ten times larger is allowed ten times larger errors; the filter behaves the
//! same at every scale and in any unit.

use nalgebra::{SMatrix, SVector};

use crate::geometry::BBox;

type S8 = SMatrix<f32, 8, 8>;
type M4x8 = SMatrix<f32, 4, 8>;
type V8 = SVector<f32, 8>;
type V4 = SVector<f32, 4>;

/// Filter noise settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanConfig {
    /// Process noise `q`: standard deviation per frame, as a fraction of the box height.
    pub process_noise: f32,
    /// Measurement noise `r`: standard deviation, as a fraction of the box height.
    pub measurement_noise: f32,
    /// Initial velocity standard deviation, as a multiple of `r`: unknown at birth, so the
    /// default 100 allows one box height per frame.
    pub initial_velocity_factor: f32,
}

impl Default for KalmanConfig {
    fn default() -> Self {
        Self { process_noise: 0.001, measurement_noise: 0.01, initial_velocity_factor: 100.0 }
    }
}

/// One box's filter.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxKalman {
    x: V8,
    p: S8,
    q: f32,
    r: f32,
}

fn measure(b: &BBox) -> V4 {
    let (cx, cy) = b.centre();
    V4::new(cx, cy, b.width(), b.height())
}

impl BoxKalman {
    /// A filter starting at `b` with zero velocity.
    pub fn new(b: &BBox, cfg: &KalmanConfig) -> Self {
        let z = measure(b);
        let mut x = V8::zeros();
        x.fixed_rows_mut::<4>(0).copy_from(&z);
        let h = z[3].max(1.0);
        let pos = (cfg.measurement_noise * h).powi(2);
        let vel = (cfg.measurement_noise * cfg.initial_velocity_factor * h).powi(2);
        let mut p = S8::identity() * pos;
        for i in 4..8 {
            p[(i, i)] = vel;
        }
        Self { x, p, q: cfg.process_noise, r: cfg.measurement_noise }
    }

    fn height(&self) -> f32 {
        self.x[3].max(1.0)
    }

    /// Advances one frame.
    pub fn predict(&mut self) {
        for i in 0..4 {
            self.x[i] += self.x[i + 4];
        }
        // Sizes never go negative.
        self.x[2] = self.x[2].max(1e-3);
        self.x[3] = self.x[3].max(1e-3);
        let q = (self.q * self.height()).powi(2);
        // F·P·Fᵀ by blocks (F = [[I, I], [0, I]], P = [[A, B], [Bᵀ, C]]):
        // [[A + B + Bᵀ + C, B + C], [Bᵀ + C, C]]; a fraction of the dense product's work.
        let a = self.p.fixed_view::<4, 4>(0, 0).into_owned();
        let b = self.p.fixed_view::<4, 4>(0, 4).into_owned();
        let bt = self.p.fixed_view::<4, 4>(4, 0).into_owned();
        let c = self.p.fixed_view::<4, 4>(4, 4).into_owned();
        self.p.fixed_view_mut::<4, 4>(0, 0).copy_from(&(a + b + bt + c));
        self.p.fixed_view_mut::<4, 4>(0, 4).copy_from(&(b + c));
        self.p.fixed_view_mut::<4, 4>(4, 0).copy_from(&(bt + c));
        for i in 0..8 {
            self.p[(i, i)] += q;
        }
    }

    /// Corrects with a measured box.
    pub fn update(&mut self, b: &BBox) {
        // H selects the first four state components, so H·x, H·P·Hᵀ, P·Hᵀ and H·P are slices.
        let y = measure(b) - self.x.fixed_rows::<4>(0);
        let r = (self.r * self.height()).powi(2);
        let s = self.p.fixed_view::<4, 4>(0, 0) + SMatrix::<f32, 4, 4>::identity() * r;
        let Some(s_inv) = s.try_inverse() else { return };
        let pht: SMatrix<f32, 8, 4> = self.p.fixed_columns::<4>(0).into_owned();
        let hp: M4x8 = self.p.fixed_rows::<4>(0).into_owned();
        let k = pht * s_inv;
        self.x += k * y;
        self.p -= k * hp;
    }

    /// The current box.
    pub fn bbox(&self) -> BBox {
        BBox::from_cxcywh(self.x[0], self.x[1], self.x[2].max(0.0), self.x[3].max(0.0))
    }

    /// The box `steps` frames ahead, without changing the filter.
    pub fn predicted(&self, steps: u32) -> BBox {
        let s = steps as f32;
        let w = (self.x[2] + s * self.x[6]).max(1e-3);
        let h = (self.x[3] + s * self.x[7]).max(1e-3);
        BBox::from_cxcywh(self.x[0] + s * self.x[4], self.x[1] + s * self.x[5], w, h)
    }

    /// Velocity of the centre, pixels per frame.
    pub fn velocity(&self) -> (f32, f32) {
        (self.x[4], self.x[5])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type D8 = SMatrix<f64, 8, 8>;

    /// The textbook dense filter in f64, to check the block form against.
    struct Dense {
        x: SVector<f64, 8>,
        p: D8,
    }

    impl Dense {
        fn of(kf: &BoxKalman) -> Self {
            Self { x: kf.x.cast(), p: kf.p.cast() }
        }

        /// One frame; returns the largest entry of the predicted covariance (the magnitude
        /// that f32 rounding is relative to: the update cancels most of it).
        fn step(&mut self, q: f64, r: f64, z: Option<&BBox>) -> f64 {
            let mut f = D8::identity();
            let mut h = SMatrix::<f64, 4, 8>::zeros();
            for i in 0..4 {
                f[(i, i + 4)] = 1.0;
                h[(i, i)] = 1.0;
            }
            self.x = f * self.x;
            let q = (q * self.x[3].max(1.0)).powi(2);
            self.p = f * self.p * f.transpose() + D8::identity() * q;
            let prior = self.p.abs().max();
            if let Some(b) = z {
                let y = measure(b).cast::<f64>() - h * self.x;
                let r = (r * self.x[3].max(1.0)).powi(2);
                let s = h * self.p * h.transpose() + SMatrix::<f64, 4, 4>::identity() * r;
                let k = self.p * h.transpose() * s.try_inverse().unwrap();
                self.x += k * y;
                self.p = (D8::identity() - k * h) * self.p;
            }
            prior
        }
    }

    #[test]
    fn block_form_matches_the_dense_textbook_filter() {
        let cfg = KalmanConfig::default();
        let start = BBox::from_cxcywh(300.0, 200.0, 30.0, 60.0);
        let mut fast = BoxKalman::new(&start, &cfg);
        let mut dense = Dense::of(&fast);
        for t in 1..60 {
            let tf = t as f32;
            let z = BBox::from_cxcywh(
                300.0 + 4.0 * tf,
                200.0 + (tf * 0.3).sin() * 9.0,
                30.0 + tf * 0.1,
                60.0,
            );
            let z = (t % 7 != 0).then_some(z);
            fast.predict();
            if let Some(b) = &z {
                fast.update(b);
            }
            let scale = dense.step(0.001, 0.01, z.as_ref());
            let dx = (fast.x.cast::<f64>() - dense.x).abs().max();
            let dp = (fast.p.cast::<f64>() - dense.p).abs().max();
            assert!(dx < 1e-3, "step {t}: state differs by {dx}");
            assert!(
                dp <= 1e-4 * scale,
                "step {t}: covariance differs by {dp} (prior scale {scale})"
            );
        }
    }

    #[test]
    fn learns_a_constant_velocity_and_predicts_it() {
        let cfg = KalmanConfig::default();
        let b = |t: f32| BBox::from_cxcywh(100.0 + 3.0 * t, 50.0 - 1.0 * t, 20.0, 40.0);
        let mut kf = BoxKalman::new(&b(0.0), &cfg);
        for t in 1..40 {
            kf.predict();
            kf.update(&b(t as f32));
        }
        let (vx, vy) = kf.velocity();
        assert!((vx - 3.0).abs() < 0.05 && (vy + 1.0).abs() < 0.05, "{vx} {vy}");
        let ahead = kf.predicted(16);
        let truth = b(39.0 + 16.0);
        assert!(ahead.iou(&truth) > 0.9, "{ahead:?} vs {truth:?}");
    }

    #[test]
    fn coasts_without_measurements() {
        let cfg = KalmanConfig::default();
        let mut kf = BoxKalman::new(&BBox::from_cxcywh(0.0, 0.0, 10.0, 10.0), &cfg);
        for t in 1..20 {
            kf.predict();
            kf.update(&BBox::from_cxcywh(2.0 * t as f32, 0.0, 10.0, 10.0));
        }
        let before = kf.bbox().centre().0;
        kf.predict();
        kf.predict();
        assert!((kf.bbox().centre().0 - before - 4.0).abs() < 0.3);
    }
}
