//! Detections and non-maximum suppression.

use crate::geometry::BBox;

/// One detected object in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Axis-aligned box (for oriented detections: the rotated box's enclosing box).
    pub bbox: BBox,
    /// Class index.
    pub class: u32,
    /// Confidence in `[0, 1]`.
    pub score: f32,
    /// Rotation in radians for oriented (OBB) detections, 0 otherwise.
    pub angle: f32,
    /// Width and height of the oriented box before rotation (0 for axis-aligned detections).
    pub obb_size: (f32, f32),
}

impl Detection {
    /// An axis-aligned detection.
    pub fn new(bbox: BBox, class: u32, score: f32) -> Self {
        Self { bbox, class, score, angle: 0.0, obb_size: (0.0, 0.0) }
    }
}

/// How NMS treats classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmsMode {
    /// Boxes suppress only boxes of their own class.
    ClassAware,
    /// Any box suppresses any other (the paper's out-of-the-box setting for unknown scenes).
    ClassAgnostic,
}

/// Greedy NMS in place: sorts by score and keeps a box unless a kept box overlaps it by more
/// than `iou_threshold` (of the same class, in [`NmsMode::ClassAware`]). Keeps at most
/// `max_keep`. Allocates nothing.
pub fn nms(dets: &mut Vec<Detection>, iou_threshold: f32, mode: NmsMode, max_keep: usize) {
    dets.sort_unstable_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept = 0;
    for i in 0..dets.len() {
        if kept >= max_keep {
            break;
        }
        let d = dets[i];
        let suppressed = dets[..kept].iter().any(|k| {
            (mode == NmsMode::ClassAgnostic || k.class == d.class)
                && k.bbox.iou(&d.bbox) > iou_threshold
        });
        if !suppressed {
            dets[kept] = d;
            kept += 1;
        }
    }
    dets.truncate(kept);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn d(x: f32, class: u32, score: f32) -> Detection {
        Detection::new(BBox::from_xywh(x, 0.0, 10.0, 10.0), class, score)
    }

    #[test]
    fn class_aware_keeps_overlapping_boxes_of_other_classes() {
        let mut v = vec![d(0.0, 0, 0.5), d(1.0, 0, 0.9), d(1.0, 1, 0.8), d(50.0, 0, 0.3)];
        nms(&mut v, 0.5, NmsMode::ClassAware, 100);
        let got: Vec<(u32, f32)> = v.iter().map(|d| (d.class, d.score)).collect();
        assert_eq!(got, vec![(0, 0.9), (1, 0.8), (0, 0.3)]);
    }

    #[test]
    fn class_agnostic_and_limits() {
        let mut v = vec![d(0.0, 0, 0.5), d(1.0, 0, 0.9), d(1.0, 1, 0.8), d(50.0, 0, 0.3)];
        nms(&mut v, 0.1, NmsMode::ClassAgnostic, 100);
        assert_eq!(v.len(), 2);
        let mut v = vec![d(0.0, 0, 0.5), d(30.0, 0, 0.9), d(60.0, 1, 0.8)];
        nms(&mut v, 0.5, NmsMode::ClassAware, 2);
        assert_eq!(v.len(), 2);
        assert_eq!(v[0].score, 0.9);
    }
}
