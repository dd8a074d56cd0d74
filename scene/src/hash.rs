//! Counter-based pseudo-random numbers.
//!
//! Everything in the scene is a pure function of `(seed, what, index…)`, so any frame can be
//! rendered or scored without replaying the ones before it, in any order, on any thread.

/// SplitMix64 finaliser: a bijective 64-bit mixer with good avalanche.
#[inline]
pub(crate) const fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Hash of a seed and up to three indices.
#[inline]
pub(crate) const fn hash3(seed: u64, a: u64, b: u64, c: u64) -> u64 {
    let h = mix64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let h = mix64(h ^ a.wrapping_mul(0xd6e8_feb8_6659_fd93));
    let h = mix64(h ^ b.wrapping_mul(0xa076_1d64_78bd_642f));
    mix64(h ^ c.wrapping_mul(0xe703_7ed1_a0b4_28db))
}

/// Uniform float in `[0, 1)` from a hash.
#[inline]
pub(crate) fn unit(h: u64) -> f32 {
    ((h >> 40) as f32) * (1.0 / (1u64 << 24) as f32)
}

/// Uniform `f64` in `[0, 1)` from a hash.
#[inline]
pub(crate) fn unit_f64(h: u64) -> f64 {
    ((h >> 11) as f64) * (1.0 / (1u64 << 53) as f64)
}

/// A small deterministic stream of numbers for setting a scene up.
pub(crate) struct Stream {
    seed: u64,
    salt: u64,
    counter: u64,
}

impl Stream {
    pub(crate) fn new(seed: u64, salt: u64) -> Self {
        Self { seed, salt, counter: 0 }
    }

    pub(crate) fn next_u64(&mut self) -> u64 {
        self.counter += 1;
        hash3(self.seed, self.salt, self.counter, 0x5eed)
    }

    /// Uniform in `[lo, hi)` as `f64`.
    pub(crate) fn range_f64(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * unit_f64(self.next_u64())
    }
}

/// Multipliers of a lattice point's coordinates in [`lattice`].
pub(crate) const LATTICE_X: u32 = 0x27d4_eb2d;
pub(crate) const LATTICE_Y: u32 = 0x1656_67b1;

/// Fast 32-bit integer hash of a 2-D lattice point, for per-pixel texture.
#[inline]
pub(crate) fn lattice(seed: u32, x: i32, y: i32) -> u32 {
    lattice_finish(seed ^ (x as u32).wrapping_mul(LATTICE_X) ^ (y as u32).wrapping_mul(LATTICE_Y))
}

/// The mixing half of [`lattice`], for callers that combine the seed and the multiplied
/// coordinates themselves (a row's part once, a column's once).
#[inline]
pub(crate) fn lattice_finish(mut h: u32) -> u32 {
    h = (h ^ (h >> 15)).wrapping_mul(0x2c1b_3c6d);
    h = (h ^ (h >> 12)).wrapping_mul(0x297a_2d39);
    h ^ (h >> 15)
}

/// Lattice value in `[-1, 1)`.
#[inline]
pub(crate) fn lattice_signed(seed: u32, x: i32, y: i32) -> f32 {
    (lattice(seed, x, y) >> 8) as f32 * (2.0 / (1u32 << 24) as f32) - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_is_in_range_and_spread() {
        let mut lo = 1.0f32;
        let mut hi = 0.0f32;
        for i in 0..10_000 {
            let u = unit(hash3(7, i, 0, 0));
            assert!((0.0..1.0).contains(&u));
            lo = lo.min(u);
            hi = hi.max(u);
        }
        assert!(lo < 0.01 && hi > 0.99, "{lo} {hi}");
    }

    #[test]
    fn hashes_depend_on_every_input() {
        let base = hash3(1, 2, 3, 4);
        assert_ne!(base, hash3(0, 2, 3, 4));
        assert_ne!(base, hash3(1, 0, 3, 4));
        assert_ne!(base, hash3(1, 2, 0, 4));
        assert_ne!(base, hash3(1, 2, 3, 0));
        assert_ne!(lattice(1, 2, 3), lattice(1, 3, 2));
    }
}
