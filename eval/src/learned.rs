//! The learned policy inside the lock-step simulation: what the [`Planner`](fovea_perception::Planner) is fed that the
//! daemon gets from shared memory (RoIAlign features of the detections, crops of the acquired
//! ROI), and the supervision targets of the policy's training data.
//!
//! The daemon's policy thread and this simulation drive the same
//! [`Planner`](fovea_perception::Planner), which feeds the policy's token builder through
//! the same functions ([`roi_align`], `objects_in_window`, and
//! [`crop_resized`](fovea_perception::learned::crop_resized), here as [`crop_resized_part`],
//! which gives the same values from only the pixels a crop reads), so tokens built here and
//! there mean the same thing.

use std::collections::HashSet;

use fovea_perception::detector::{FeatureMap, FrameFormat, FrameView, Letterbox};
use fovea_perception::learned::{
    LearnedPolicy, crop_footprint, crop_resized_part, roi_align, roi_align_len,
};
use fovea_perception::policy::{PlanGeometry, Window};
use fovea_perception::{BBox, Detection};
use fovea_scene::{ObjectClass, PixelRect};

use crate::sim::{Truth, bbox_of, render};
use crate::source::Source;

/// The learned policy's networks for an evaluation: one policy per task family (tracking is
/// conditioned on the target; text is not), each with its ROI encoder.
#[derive(Debug)]
pub struct LearnedModels {
    /// Policy for the tracking tasks.
    pub tracking: LearnedPolicy,
    /// Policy for reading text.
    pub text: LearnedPolicy,
    /// Errors met while evaluating (tract failures); the caller reports them.
    pub errors: Vec<String>,
}

/// An owned copy of a stride-8 feature map (the frame the conditioning token is taken from).
#[derive(Debug, Clone, Default)]
pub struct OwnedFeatureMap {
    /// Values, `channels × height × width`.
    pub data: Vec<f32>,
    /// Channels.
    pub channels: usize,
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// Input pixels per cell.
    pub stride: f32,
    /// Frame placement in the model input.
    pub letterbox: Option<Letterbox>,
}

impl OwnedFeatureMap {
    /// Copies `map`.
    pub fn of(map: &FeatureMap<'_>) -> Self {
        Self {
            data: map.data.to_vec(),
            channels: map.channels,
            height: map.height,
            width: map.width,
            stride: map.stride,
            letterbox: Some(map.letterbox),
        }
    }

    /// A borrowed view.
    pub fn view(&self) -> Option<FeatureMap<'_>> {
        Some(FeatureMap {
            data: &self.data,
            channels: self.channels,
            height: self.height,
            width: self.width,
            stride: self.stride,
            letterbox: self.letterbox?,
        })
    }
}

/// The saliency detector's output for one FFoV frame, with what the learned policy needs.
#[derive(Debug, Clone, Default)]
pub struct SaliencyFrame {
    /// Detections, FFoV pixels.
    pub detections: Vec<Detection>,
    /// RoIAlign features of each detection, `global_dim` each, in detection order (empty when
    /// the learned policy is not evaluated).
    pub global: Vec<f32>,
}

/// RoIAlign features of every detection on `map`, appended to `out`.
pub fn detection_features(map: &FeatureMap<'_>, detections: &[Detection], out: &mut Vec<f32>) {
    let n = roi_align_len(map.channels);
    out.clear();
    out.resize(n * detections.len(), 0.0);
    for (i, d) in detections.iter().enumerate() {
        roi_align(map, &d.bbox, &mut out[i * n..(i + 1) * n]);
    }
}

/// RoIAlign at the conditioning box `initial` (sensor pixels) on the first frame's map, as the
/// daemon's inference thread computes it for the planner's first frame; `None` without a box.
pub fn condition_features(
    first_map: &OwnedFeatureMap,
    initial: Option<BBox>,
    g: &PlanGeometry,
) -> Option<Vec<f32>> {
    let (b, map) = (initial?, first_map.view()?);
    let s = 1.0 / g.track_to_sensor;
    let mut v = vec![0.0; roi_align_len(map.channels)];
    roi_align(&map, &b.scaled(s, s), &mut v);
    Some(v)
}

/// Fills a crop input of the ROI encoder (`size`², `rect` in the pixels of the full-resolution
/// ROI `window` of frame `seq`) from the scene. Only the pixels the crop reads are rendered
/// into `buf`: the renderer gives a full-resolution window's pixels whatever window they are
/// rendered in, so the input is the same bit for bit as a crop of the whole ROI
/// ([`crop_resized`](fovea_perception::learned::crop_resized), what the daemon runs on its
/// sample), at a fraction of the cost.
pub fn render_crop(
    scene: &Source<'_>,
    seq: u64,
    window: &Window,
    rect: &BBox,
    size: usize,
    input: &mut [f32],
    buf: &mut Vec<u8>,
) {
    let full = (window.width as usize, window.height as usize);
    let (x0, y0, x1, y1) = crop_footprint(rect, size, full.0, full.1);
    let (w, h) = ((x1 - x0 + 1) as u32, (y1 - y0 + 1) as u32);
    let part = PixelRect::new(window.x + x0 as u32, window.y + y0 as u32, w, h);
    render(scene, seq, part, w, h, buf);
    let view = FrameView {
        data: buf,
        width: w,
        height: h,
        stride: w as usize * 3,
        format: FrameFormat::Rgb24,
    };
    crop_resized_part(&view, (x0, y0), full, rect, size, input);
}

/// Share of `target` (sensor pixels) covered by `window`.
pub fn covered(target: &BBox, window: &Window) -> f32 {
    let w = window.bbox();
    let c = BBox::new(
        target.x1.max(w.x1),
        target.y1.max(w.y1),
        target.x2.min(w.x2),
        target.y2.min(w.y2),
    );
    if target.area() <= 0.0 || c.x2 <= c.x1 || c.y2 <= c.y1 {
        0.0
    } else {
        c.area() / target.area()
    }
}

/// Text patches of frame `n` that `window` reads (wholly inside, characters at least
/// `min_height` pixels tall at full resolution).
pub(crate) fn patches_read(truth: &Truth, n: usize, window: &Window, min_height: f32) -> Vec<u32> {
    let w = window.bbox();
    truth.frames[n]
        .iter()
        .filter(|g| g.class == ObjectClass::Text)
        .filter(|g| g.text.map_or(0, |t| t.char_height_px) as f32 >= min_height)
        .filter(|g| bbox_of(g).is_inside(&w, 0.0))
        .map(|g| g.id)
        .collect()
}

/// The slot whose track is the target at frame `n` by ground truth: the track box (sensor
/// pixels, `boxes` in slot order) that overlaps the target's true box most, with an IoU of at
/// least 0.3 (a track that has drifted to a neighbour is not the target).
pub(crate) fn own_slot(
    truth: &Truth,
    n: usize,
    boxes: &[BBox],
    target: Option<u32>,
) -> Option<usize> {
    let b = truth.find(n, target?)?;
    boxes
        .iter()
        .map(|s| s.iou(&b))
        .enumerate()
        .filter(|(_, iou)| *iou >= 0.3)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// The supervision of one planning step (`docs/policy.md`, "Supervision"): for each of the
/// next `horizon` frames, a distribution over the slots (`ids`, tracks in slot order) and
/// whether that frame is supervised. `windows[i][k]` is the ROI window following slot `i` in
/// frame `source + 1 + k` (frame index `n + 1 + k` of `truth`).
///
/// - Tracking (`target = Some(id)`): the target's own track (`own`, the slot whose track is
///   the target by ground truth, [`own_slot`]) while its window holds at least half of the
///   target's true box; otherwise the slots whose window covers the largest share of the
///   target's true box, if that share is at least a half; of several such slots, those whose
///   window centre is nearest (within a pixel) the target's centre.
/// - Text (`target = None`): greedily frame by frame, the slots whose window would read the
///   most text patches not yet read (`read`: read by the frames acquired so far, plus those
///   the earlier frames of this horizon were assigned to by the first best slot); a frame
///   where no slot reads anything new is not supervised.
#[allow(clippy::too_many_arguments)]
pub(crate) fn targets(
    truth: &Truth,
    n: usize,
    windows: &[Vec<Window>],
    target: Option<u32>,
    own: Option<usize>,
    read: &HashSet<u32>,
    min_height: f32,
    max_objects: usize,
    out: &mut Vec<f32>,
    mask: &mut Vec<f32>,
) {
    let horizon = windows.first().map_or(0, Vec::len);
    out.clear();
    out.resize(horizon * max_objects, 0.0);
    mask.clear();
    mask.resize(horizon, 0.0);
    let mut planned: HashSet<u32> = read.clone();
    for k in 0..horizon {
        let f = n + 1 + k;
        if f >= truth.frames.len() || windows.is_empty() {
            break;
        }
        let scores: Vec<f32> = match target {
            Some(id) => match truth.find(f, id) {
                Some(b) => windows.iter().map(|w| covered(&b, &w[k])).collect(),
                None => continue,
            },
            None => windows
                .iter()
                .map(|w| {
                    patches_read(truth, f, &w[k], min_height)
                        .iter()
                        .filter(|p| !planned.contains(p))
                        .count() as f32
                })
                .collect(),
        };
        let best = scores.iter().copied().fold(0.0f32, f32::max);
        let enough = match target {
            Some(_) => best >= 0.5,
            None => best >= 1.0,
        };
        if !enough {
            continue;
        }
        // The target's own track, while its window holds the target: the choice that names
        // the target (the condition box is that track's box) and keeps following it.
        if let Some(i) =
            own.filter(|&i| target.is_some() && scores.get(i).is_some_and(|s| *s >= 0.5))
        {
            out[k * max_objects + i] = 1.0;
            mask[k] = 1.0;
            continue;
        }
        let mut winners: Vec<usize> = (0..scores.len()).filter(|&i| scores[i] >= best).collect();
        // Tracking ties (several windows hold all of the target, as neighbours' windows often
        // do): the window centred nearest the target keeps it longest, so only it is right.
        if let Some(b) = target.and_then(|id| truth.find(f, id))
            && winners.len() > 1
        {
            let (bx, by) = b.centre();
            let off = |i: usize| {
                let (wx, wy) = windows[i][k].bbox().centre();
                (wx - bx).hypot(wy - by)
            };
            let nearest = winners.iter().map(|&i| off(i)).fold(f32::INFINITY, f32::min);
            winners.retain(|&i| off(i) <= nearest + 1.0);
        }
        for &i in &winners {
            out[k * max_objects + i] = 1.0 / winners.len() as f32;
        }
        mask[k] = 1.0;
        if target.is_none() {
            planned.extend(patches_read(truth, f, &windows[winners[0]][k], min_height));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fovea_scene::{Scene, SceneConfig};

    fn window_on(b: &BBox, w: u32, h: u32) -> Window {
        let (cx, cy) = b.centre();
        Window {
            x: (cx - w as f32 / 2.0).max(0.0) as u32,
            y: (cy - h as f32 / 2.0).max(0.0) as u32,
            width: w,
            height: h,
        }
    }

    #[test]
    fn tracking_targets_the_slot_whose_window_holds_the_target() {
        let scene = Source::Scene(Scene::new(SceneConfig::default()).unwrap().into());
        let truth = Truth::of(&scene, 0, 10);
        let g = truth.frames[0].iter().find(|g| g.class == ObjectClass::Player).unwrap();
        let far = Window { x: 0, y: 0, width: 10, height: 10 };
        // Slot 0: a window on the target in every planned frame; slot 1: far away.
        let on: Vec<Window> =
            (1..=4).map(|k| window_on(&truth.find(k, g.id).unwrap(), 600, 400)).collect();
        let windows = vec![on, vec![far; 4]];
        let (mut t, mut m) = (Vec::new(), Vec::new());
        targets(&truth, 0, &windows, Some(g.id), None, &HashSet::new(), 12.0, 3, &mut t, &mut m);
        assert_eq!(m, vec![1.0; 4]);
        for k in 0..4 {
            assert_eq!(&t[k * 3..k * 3 + 3], &[1.0, 0.0, 0.0]);
        }
        // Two slots equally good share the target.
        let windows = vec![windows[0].clone(), windows[0].clone()];
        targets(&truth, 0, &windows, Some(g.id), None, &HashSet::new(), 12.0, 3, &mut t, &mut m);
        assert_eq!(&t[..3], &[0.5, 0.5, 0.0]);
        // Both hold the whole target, but slot 1's window is off its centre: slot 0 wins.
        let shifted: Vec<Window> =
            windows[0].iter().map(|w| Window { x: w.x + 100, ..*w }).collect();
        let windows = vec![windows[0].clone(), shifted];
        targets(&truth, 0, &windows, Some(g.id), None, &HashSet::new(), 12.0, 3, &mut t, &mut m);
        assert_eq!(&t[..3], &[1.0, 0.0, 0.0]);
        // The target's own track (slot 1) wins while its window holds the target, even off
        // centre; not once its window has lost it.
        targets(&truth, 0, &windows, Some(g.id), Some(1), &HashSet::new(), 12.0, 3, &mut t, &mut m);
        assert_eq!(&t[..3], &[0.0, 1.0, 0.0]);
        let lost = vec![windows[0].clone(), vec![far; 4]];
        targets(&truth, 0, &lost, Some(g.id), Some(1), &HashSet::new(), 12.0, 3, &mut t, &mut m);
        assert_eq!((m[0], &t[..3]), (1.0, &[1.0, 0.0, 0.0][..]));
        let b0 = truth.find(0, g.id).unwrap();
        let boxes =
            [BBox::new(0.0, 0.0, 5.0, 5.0), b0, BBox::new(b0.x1 + 2.0, b0.y1, b0.x2 + 2.0, b0.y2)];
        assert_eq!(own_slot(&truth, 0, &boxes, Some(g.id)), Some(1));
        assert_eq!(own_slot(&truth, 0, &boxes[..1], Some(g.id)), None);
        assert_eq!(own_slot(&truth, 0, &boxes, None), None);
        // Nobody good: not supervised.
        targets(
            &truth,
            0,
            &[vec![far; 4]],
            Some(g.id),
            None,
            &HashSet::new(),
            12.0,
            3,
            &mut t,
            &mut m,
        );
        assert_eq!(m, vec![0.0; 4]);
    }

    #[test]
    fn text_targets_go_to_unread_patches_once() {
        let scene = Source::Scene(
            Scene::new(SceneConfig { text_patches: 6, ..SceneConfig::default() }).unwrap().into(),
        );
        let truth = Truth::of(&scene, 0, 4);
        let (sw, sh) = (1920.0, 1080.0);
        let patch = truth.frames[1]
            .iter()
            .find(|g| {
                let b = bbox_of(g);
                g.class == ObjectClass::Text && b.x1 > 0.0 && b.y1 > 0.0 && b.x2 < sw && b.y2 < sh
            })
            .unwrap();
        let big = |b: &BBox| {
            window_on(
                b,
                1920.min((b.width() as u32 + 40).max(300)),
                1080.min((b.height() as u32 + 40).max(200)),
            )
        };
        let on = big(&bbox_of(patch));
        let far = Window { x: 0, y: 0, width: 4, height: 4 };
        // Slot 0 stays on the patch for two frames: only the first frame is supervised for it
        // (reading it again gains nothing).
        let windows = vec![vec![on, on], vec![far, far]];
        let (mut t, mut m) = (Vec::new(), Vec::new());
        targets(&truth, 0, &windows, None, None, &HashSet::new(), 0.0, 2, &mut t, &mut m);
        assert_eq!((m[0], &t[..2]), (1.0, &[1.0, 0.0][..]));
        let gain_again = patches_read(&truth, 2, &on, 0.0).iter().any(|p| *p != patch.id);
        assert!(m[1] == 0.0 || gain_again, "a read patch counted twice");
        // Already read before the plan: nothing to gain from it.
        let read: HashSet<u32> = patches_read(&truth, 1, &on, 0.0).into_iter().collect();
        targets(&truth, 0, &windows[..1], None, None, &read, 0.0, 2, &mut t, &mut m);
        assert_eq!(m[0], 0.0);
    }
}
