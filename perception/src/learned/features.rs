//! Per-object visual features: RoIAlign on the detector's stride-8 map (global features) and
//! the crop of an object out of an RGB frame, resized for the ROI encoder (MobileNetV3-Small).

use crate::detector::{FeatureMap, FrameView};
use crate::geometry::BBox;

/// RoIAlign bins per side (the output is `channels × BINS × BINS`).
pub const ROI_ALIGN_BINS: usize = 2;
/// Bilinear samples per bin side (Mask R-CNN's sampling ratio).
const SAMPLES: usize = 2;

/// Length of [`roi_align`]'s output for a map of `channels` channels.
pub fn roi_align_len(channels: usize) -> usize {
    channels * ROI_ALIGN_BINS * ROI_ALIGN_BINS
}

fn bilinear(plane: &[f32], h: usize, w: usize, y: f32, x: f32) -> f32 {
    // Mask R-CNN's convention: samples beyond one cell outside the map contribute nothing.
    if y < -1.0 || y > h as f32 || x < -1.0 || x > w as f32 {
        return 0.0;
    }
    let (y, x) = (y.max(0.0), x.max(0.0));
    let (y0, x0) = ((y as usize).min(h - 1), (x as usize).min(w - 1));
    let (y1, x1) = ((y0 + 1).min(h - 1), (x0 + 1).min(w - 1));
    let (ly, lx) = (
        if y0 >= h - 1 { 0.0 } else { y - y0 as f32 },
        if x0 >= w - 1 { 0.0 } else { x - x0 as f32 },
    );
    let (hy, hx) = (1.0 - ly, 1.0 - lx);
    hy * hx * plane[y0 * w + x0]
        + hy * lx * plane[y0 * w + x1]
        + ly * hx * plane[y1 * w + x0]
        + ly * lx * plane[y1 * w + x1]
}

/// RoIAlign (aligned, 2 × 2 bins, 2 × 2 bilinear samples per bin, averaged) of `bbox` (pixels
/// of the frame the detector ran on) on `map`, written to `out` as `channel * 4 + bin`.
/// `out` must hold [`roi_align_len`]`(map.channels)` values.
pub fn roi_align(map: &FeatureMap<'_>, bbox: &BBox, out: &mut [f32]) {
    let (c, h, w) = (map.channels, map.height, map.width);
    let n = roi_align_len(c);
    out[..n].fill(0.0);
    if h == 0 || w == 0 || map.data.len() < c * h * w {
        return;
    }
    let (ix1, iy1) = map.letterbox.to_input(bbox.x1, bbox.y1);
    let (ix2, iy2) = map.letterbox.to_input(bbox.x2, bbox.y2);
    // Feature coordinates, half-pixel aligned.
    let (x1, y1) = (ix1 / map.stride - 0.5, iy1 / map.stride - 0.5);
    let (x2, y2) = (ix2 / map.stride - 0.5, iy2 / map.stride - 0.5);
    let (bw, bh) =
        ((x2 - x1).max(1e-3) / ROI_ALIGN_BINS as f32, (y2 - y1).max(1e-3) / ROI_ALIGN_BINS as f32);
    let norm = 1.0 / (SAMPLES * SAMPLES) as f32;
    for ch in 0..c {
        let plane = &map.data[ch * h * w..(ch + 1) * h * w];
        for by in 0..ROI_ALIGN_BINS {
            for bx in 0..ROI_ALIGN_BINS {
                let mut acc = 0.0;
                for sy in 0..SAMPLES {
                    let y = y1 + bh * (by as f32 + (sy as f32 + 0.5) / SAMPLES as f32);
                    for sx in 0..SAMPLES {
                        let x = x1 + bw * (bx as f32 + (sx as f32 + 0.5) / SAMPLES as f32);
                        acc += bilinear(plane, h, w, y, x);
                    }
                }
                out[ch * ROI_ALIGN_BINS * ROI_ALIGN_BINS + by * ROI_ALIGN_BINS + bx] = acc * norm;
            }
        }
    }
}

/// Sample position `o` of `size` along one axis of a crop starting at `start` with `scale`
/// input pixels per output pixel, in an input `len` pixels long.
#[inline]
fn crop_coord(start: f32, o: usize, scale: f32, len: usize) -> f32 {
    (start + (o as f32 + 0.5) * scale - 0.5).clamp(0.0, (len - 1) as f32)
}

fn crop_scales(rect: &BBox, size: usize) -> (f32, f32) {
    (rect.width().max(1e-3) / size as f32, rect.height().max(1e-3) / size as f32)
}

/// The pixels [`crop_resized`] reads of a `width`×`height` frame: columns `x0..=x1` and rows
/// `y0..=y1`, returned as `(x0, y0, x1, y1)`. Rendering only these and cropping them with
/// [`crop_resized_part`] gives the same values as cropping the whole frame.
pub fn crop_footprint(
    rect: &BBox,
    size: usize,
    width: usize,
    height: usize,
) -> (usize, usize, usize, usize) {
    let (sx, sy) = crop_scales(rect, size);
    // The sample positions grow with the output index, so the first and last bound them.
    let last = size.max(1) - 1;
    let x0 = crop_coord(rect.x1, 0, sx, width) as usize;
    let y0 = crop_coord(rect.y1, 0, sy, height) as usize;
    let x1 = (crop_coord(rect.x1, last, sx, width) as usize + 1).min(width - 1);
    let y1 = (crop_coord(rect.y1, last, sy, height) as usize + 1).min(height - 1);
    (x0, y0, x1, y1)
}

/// Crops `rect` (pixels of `frame`) and resizes it bilinearly to `size × size`, written to
/// `out` as planar RGB (`3 × size × size`, values 0–255) — the ROI encoder's input. Grey
/// frames are replicated to three planes. Parts of `rect` outside the frame repeat the edge.
pub fn crop_resized(frame: &FrameView<'_>, rect: &BBox, size: usize, out: &mut [f32]) {
    let full = (frame.width as usize, frame.height as usize);
    crop_resized_part(frame, (0, 0), full, rect, size, out);
}

/// [`crop_resized`] of a frame `full` pixels in size of which `part` holds only the pixels
/// from `origin` on (at least [`crop_footprint`]'s): the same values, bit for bit. Outputs
/// zeros when `part` does not hold the footprint.
pub fn crop_resized_part(
    part: &FrameView<'_>,
    origin: (usize, usize),
    full: (usize, usize),
    rect: &BBox,
    size: usize,
    out: &mut [f32],
) {
    let (fw, fh) = full;
    let (pw, ph) = (part.width as usize, part.height as usize);
    let bpp = part.format.bytes_per_pixel();
    let plane = size * size;
    out[..3 * plane].fill(0.0);
    if fw == 0 || fh == 0 || pw == 0 || ph == 0 || size == 0 {
        return;
    }
    if part.data.len() < (ph - 1) * part.stride + pw * bpp {
        return;
    }
    let (x0, y0, x1, y1) = crop_footprint(rect, size, fw, fh);
    let (ox, oy) = origin;
    if x0 < ox || y0 < oy || x1 >= ox + pw || y1 >= oy + ph {
        return;
    }
    let (sx, sy) = crop_scales(rect, size);
    let px = |x: usize, y: usize, c: usize| -> f32 {
        let o = (y - oy) * part.stride + (x - ox) * bpp + if bpp == 3 { c } else { 0 };
        f32::from(part.data[o])
    };
    for row in 0..size {
        let y = crop_coord(rect.y1, row, sy, fh);
        let y0 = y as usize;
        let y1 = (y0 + 1).min(fh - 1);
        let ly = y - y0 as f32;
        for col in 0..size {
            let x = crop_coord(rect.x1, col, sx, fw);
            let x0 = x as usize;
            let x1 = (x0 + 1).min(fw - 1);
            let lx = x - x0 as f32;
            for c in 0..3 {
                let top = px(x0, y0, c) * (1.0 - lx) + px(x1, y0, c) * lx;
                let bottom = px(x0, y1, c) * (1.0 - lx) + px(x1, y1, c) * lx;
                out[c * plane + row * size + col] = top * (1.0 - ly) + bottom * ly;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::{FrameFormat, Letterbox};

    #[test]
    fn roi_align_of_a_constant_map_is_that_constant_and_of_a_ramp_its_mean() {
        let (c, h, w) = (2, 6, 8);
        let mut data = vec![0.0f32; c * h * w];
        for y in 0..h {
            for x in 0..w {
                data[y * w + x] = 3.0;
                data[h * w + y * w + x] = x as f32;
            }
        }
        let map = FeatureMap {
            data: &data,
            channels: c,
            height: h,
            width: w,
            stride: 8.0,
            letterbox: Letterbox { scale: 1.0, pad_x: 0.0, pad_y: 0.0 },
        };
        let mut out = vec![0.0; roi_align_len(c)];
        // Cells 2..6 in x (pixels 16..48), 1..3 in y.
        roi_align(&map, &BBox::new(16.0, 8.0, 48.0, 24.0), &mut out);
        assert!(out[..4].iter().all(|v| (v - 3.0).abs() < 1e-6), "{out:?}");
        // Ramp: the left bins average x over 1.5..3.5 → 2.5 and 4.5 on the right.
        assert!((out[4] - 2.5).abs() < 1e-5 && (out[5] - 4.5).abs() < 1e-5, "{out:?}");
        assert_eq!(out[4], out[6]);
    }

    #[test]
    fn crop_resized_reproduces_a_flat_patch_and_a_gradient() {
        let (w, h) = (20usize, 10usize);
        let mut data = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let o = (y * w + x) * 3;
                data[o] = (x * 10) as u8;
                data[o + 1] = 50;
                data[o + 2] = (y * 20) as u8;
            }
        }
        let f = FrameView {
            data: &data,
            width: w as u32,
            height: h as u32,
            stride: w * 3,
            format: FrameFormat::Rgb24,
        };
        let mut out = vec![0.0; 3 * 4 * 4];
        crop_resized(&f, &BBox::new(4.0, 2.0, 12.0, 6.0), 4, &mut out);
        // Green is flat; red grows with x by 20 per output pixel (2 input pixels).
        assert!(out[16..32].iter().all(|v| (v - 50.0).abs() < 1e-4));
        assert!((out[0] - 45.0).abs() < 1e-3 && (out[1] - 65.0).abs() < 1e-3, "{:?}", &out[..4]);
        // Blue grows with y by 20 per output row.
        assert!((out[32] - 40.0).abs() < 1e-3 && (out[36] - 60.0).abs() < 1e-3);
    }

    #[test]
    fn a_crop_of_its_footprint_alone_equals_the_crop_of_the_whole_frame() {
        let (w, h) = (64usize, 40usize);
        let data: Vec<u8> = (0..w * h * 3).map(|i| (i * 37 % 251) as u8).collect();
        let whole = FrameView {
            data: &data,
            width: w as u32,
            height: h as u32,
            stride: w * 3,
            format: FrameFormat::Rgb24,
        };
        for rect in [
            BBox::new(3.3, 2.7, 20.9, 31.2),
            BBox::new(0.0, 0.0, 64.0, 40.0),
            BBox::new(50.5, 30.25, 63.9, 39.9),
            BBox::new(10.0, 10.0, 10.5, 10.5),
        ] {
            let mut expect = vec![0.0; 3 * 8 * 8];
            crop_resized(&whole, &rect, 8, &mut expect);
            let (x0, y0, x1, y1) = crop_footprint(&rect, 8, w, h);
            let (pw, ph) = (x1 - x0 + 1, y1 - y0 + 1);
            let mut part = Vec::new();
            for y in y0..=y1 {
                part.extend_from_slice(&data[(y * w + x0) * 3..(y * w + x1 + 1) * 3]);
            }
            let view = FrameView {
                data: &part,
                width: pw as u32,
                height: ph as u32,
                stride: pw * 3,
                format: FrameFormat::Rgb24,
            };
            let mut got = vec![1.0; 3 * 8 * 8];
            crop_resized_part(&view, (x0, y0), (w, h), &rect, 8, &mut got);
            assert_eq!(got, expect, "{rect:?}");
            // One pixel short of the footprint: refused (zeros), never a wrong read.
            if pw > 1 {
                let short = FrameView { width: pw as u32 - 1, ..view };
                crop_resized_part(&short, (x0, y0), (w, h), &rect, 8, &mut got);
                assert!(got.iter().all(|&v| v == 0.0));
            }
        }
    }
}
