//! A procedural "font" for the text-like patches.
//!
//! Each of the 36 characters `A–Z0–9` is a fixed set of strokes on a 3×3 lattice (a
//! sixteen-segment-display-like design). The strokes depend only on the character, never on the
//! scene seed, so the same character always looks the same: a patch's content is a string that a
//! reader could in principle recognise, and ground truth can name it.

/// The characters a text patch may contain.
pub const ALPHABET: &[u8; 36] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";

/// Lattice points in glyph-local units (`x` in `[0, 1]` across, `y` in `[0, 1]` down).
const POINTS: [(f32, f32); 9] = [
    (0.0, 0.0),
    (0.5, 0.0),
    (1.0, 0.0),
    (0.0, 0.5),
    (0.5, 0.5),
    (1.0, 0.5),
    (0.0, 1.0),
    (0.5, 1.0),
    (1.0, 1.0),
];

/// Candidate strokes between lattice points: 6 horizontal, 6 vertical, 8 diagonal.
const SEGMENTS: [(u8, u8); 20] = [
    (0, 1),
    (1, 2),
    (3, 4),
    (4, 5),
    (6, 7),
    (7, 8),
    (0, 3),
    (3, 6),
    (1, 4),
    (4, 7),
    (2, 5),
    (5, 8),
    (0, 4),
    (1, 3),
    (1, 5),
    (2, 4),
    (3, 7),
    (4, 6),
    (4, 8),
    (5, 7),
];

/// Stroke bit-mask of a character code (an index into [`ALPHABET`]).
pub(crate) fn strokes(code: u8) -> u32 {
    // Fixed, seed-independent choice: 4 to 7 strokes, at least one vertical one.
    let mut h = crate::hash::mix64(0xf0e1_d2c3_b4a5_9687 ^ u64::from(code));
    let want = 4 + (h % 4) as u32;
    let mut mask = 1u32 << (6 + (h >> 8) % 6); // a vertical stroke
    let mut picked = 1;
    while picked < want {
        h = crate::hash::mix64(h);
        let bit = 1u32 << (h % 20);
        if mask & bit == 0 {
            mask |= bit;
            picked += 1;
        }
    }
    mask
}

/// Distance from `(px, py)` to the nearest stroke of `mask`, for a glyph `sx` wide and `sy`
/// tall whose top-left corner is the origin (all in the same units).
#[inline]
pub(crate) fn distance(mask: u32, px: f32, py: f32, sx: f32, sy: f32) -> f32 {
    let mut best = f32::INFINITY;
    let mut m = mask;
    while m != 0 {
        let i = m.trailing_zeros() as usize;
        m &= m - 1;
        let (a, b) = SEGMENTS[i];
        let (ax, ay) = (POINTS[a as usize].0 * sx, POINTS[a as usize].1 * sy);
        let (bx, by) = (POINTS[b as usize].0 * sx, POINTS[b as usize].1 * sy);
        let (dx, dy) = (bx - ax, by - ay);
        let t = (((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
        let (ex, ey) = (px - ax - t * dx, py - ay - t * dy);
        best = best.min(ex * ex + ey * ey);
    }
    best.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_character_has_a_distinct_shape() {
        let masks: Vec<u32> = (0..36u8).map(strokes).collect();
        for (i, a) in masks.iter().enumerate() {
            assert!((4..=7).contains(&a.count_ones()), "char {i} has {} strokes", a.count_ones());
            for b in &masks[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }

    #[test]
    fn distance_is_zero_on_a_stroke() {
        let mask = 1 << 2; // (3,4): the left half of the middle bar
        assert!(distance(mask, 0.25, 0.5, 1.0, 1.0) < 1e-6);
        assert!((distance(mask, 0.25, 0.75, 1.0, 1.0) - 0.25).abs() < 1e-6);
        assert!((distance(mask, 1.0, 3.0, 2.0, 4.0) - 1.0).abs() < 1e-6);
    }
}
