//! The street background's arithmetic four pixels at a time ([`wide::f32x4`]: SSE2 on
//! x86-64, NEON on aarch64), giving the value of the scalar functions the per-pixel reference
//! uses in every lane, bit for bit (the tests below compare them, NaN, infinities and signed
//! zeros included).
//!
//! The compiler does not vectorise the scalar loops by itself: `floor` without SSE4.1 is a
//! truncation and a fix-up whose saturating `as` cast stays a branch, and the periodic
//! patterns' three cases are branches too. Here each is written as selects.

use wide::{CmpGe, CmpGt, CmpLe, CmpLt, f32x4};

/// Four lanes.
pub(crate) type F4 = f32x4;

/// Every bit set: a lane mask's `true`.
#[inline(always)]
fn ones() -> F4 {
    F4::splat(f32::from_bits(u32::MAX))
}

/// `!mask`, lane by lane.
#[inline(always)]
pub(crate) fn not(mask: F4) -> F4 {
    mask ^ ones()
}

/// [`f32::floor`] of every lane (without SSE4.1, a truncation and a fix-up).
#[inline(always)]
pub(crate) fn floor(v: F4) -> F4 {
    // Truncation (exact below 2^23; other lanes are replaced below), stepped down below a
    // negative fraction, with the sign of `v` (floor(-0.0) is -0.0, floor(-0.5) is -1).
    let t = F4::from_i32x4(v.fast_trunc_int());
    let t = t.cmp_gt(v).blend(t - F4::ONE, t).copysign(v);
    v.abs().cmp_lt(F4::splat(8_388_608.0)).blend(t, v)
}

/// [`f32::clamp`] to `[0, 1]` (a NaN stays NaN).
#[inline(always)]
pub(crate) fn clamp01(x: F4) -> F4 {
    let x = x.cmp_lt(F4::ZERO).blend(F4::ZERO, x);
    x.cmp_gt(F4::ONE).blend(F4::ONE, x)
}

/// `render::strip_coverage` of every lane.
#[inline(always)]
pub(crate) fn strip_coverage(d: F4, half: f32, f: F4) -> F4 {
    let lo = (d - F4::splat(0.5) * f).max(F4::splat(-half));
    let hi = (d + F4::splat(0.5) * f).min(F4::splat(half));
    clamp01((hi - lo) / f)
}

/// `render::periodic_box` of every lane, its three cases computed and one selected.
#[inline(always)]
pub(crate) fn periodic(z: F4, period: F4, on: F4, f: F4) -> F4 {
    let cumulative = |z: F4| {
        let k = floor(z / period);
        k * on + (z - k * period).min(on)
    };
    let step = (z - floor(z / period) * period).cmp_lt(on).blend(F4::ONE, F4::ZERO);
    let mean = on / period;
    let half = F4::splat(0.5) * f;
    let boxed = clamp01((cumulative(z + half) - cumulative(z - half)) / f);
    f.cmp_le(F4::splat(1e-6)).blend(step, f.cmp_ge(F4::splat(4.0) * period).blend(mean, boxed))
}

/// `a + (b - a) × t` per colour plane (`render::mix`).
#[inline(always)]
pub(crate) fn mix(a: [F4; 3], b: [f32; 3], t: F4) -> [F4; 3] {
    let one = |k: usize| a[k] + (F4::splat(b[k]) - a[k]) * t;
    [one(0), one(1), one(2)]
}

/// Lanes `k..k + 4` of `s`, zeros past its end.
#[inline(always)]
pub(crate) fn load(s: &[f32], k: usize) -> F4 {
    if k + 4 <= s.len() {
        F4::new([s[k], s[k + 1], s[k + 2], s[k + 3]])
    } else {
        let mut lanes = [0.0f32; 4];
        for (l, v) in lanes.iter_mut().zip(s.iter().skip(k)) {
            *l = *v;
        }
        F4::new(lanes)
    }
}

/// The lanes of `v` into `out[k..k + 4]`, as many as fit.
#[inline(always)]
pub(crate) fn store(out: &mut [f32], k: usize, v: F4) {
    let v = v.to_array();
    if k + 4 <= out.len() {
        out[k..k + 4].copy_from_slice(&v);
    } else {
        for (o, x) in out.iter_mut().skip(k).zip(v) {
            *o = x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{mix as mix1, periodic_box, strip_coverage as strip1};

    /// Awkward values: zeros of both signs, NaN, infinities, huge and tiny, integers and
    /// halves, and hashed bit patterns and fractions.
    fn values() -> Vec<f32> {
        let mut v = vec![
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.4,
            3.2,
            -3.8,
            8_388_607.5,
            -8_388_608.0,
            8_388_609.0,
            1e20,
            -1e20,
            1e-7,
            f32::MIN_POSITIVE,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        let mut h = 3u32;
        for _ in 0..4000 {
            h = crate::hash::lattice_finish(h.wrapping_add(0x9e37_79b9));
            v.push(f32::from_bits(h));
            v.push((h as f32 / u32::MAX as f32 - 0.5) * 60.0);
            v.push(h as f32 / u32::MAX as f32 * 0.2);
        }
        v
    }

    fn same(a: f32, b: f32) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    /// Lane `i` of four values taken from `v` at offset `o`, cycling.
    fn quad(v: &[f32], o: usize) -> [f32; 4] {
        [0, 1, 2, 3].map(|i| v[(o + i * 7919) % v.len()])
    }

    #[test]
    fn every_lane_is_the_scalar_value() {
        let v = values();
        for o in 0..v.len() {
            let (a, b, c, d) = (quad(&v, o), quad(&v, o + 1), quad(&v, o + 2), quad(&v, o + 3));
            let (fa, fb, fc, fd) = (F4::new(a), F4::new(b), F4::new(c), F4::new(d));
            let lanes = (
                floor(fa).to_array(),
                clamp01(fa).to_array(),
                strip_coverage(fa, 0.07, fb).to_array(),
                periodic(fa, fb, fc, fd).to_array(),
                // Footprints and periods as the street has them: positive, small and large.
                periodic(fa, F4::splat(0.8), F4::splat(0.05), fb.abs()).to_array(),
                mix([fa, fb, fc], [0.2, 0.26, 0.33], fd),
            );
            for i in 0..4 {
                let m = mix1([a[i], b[i], c[i]], [0.2, 0.26, 0.33], d[i]);
                let checks = [
                    ("floor", lanes.0[i], a[i].floor()),
                    ("clamp01", lanes.1[i], a[i].clamp(0.0, 1.0)),
                    ("strip", lanes.2[i], strip1(a[i], 0.07, b[i])),
                    ("periodic", lanes.3[i], periodic_box(a[i], b[i], c[i], d[i])),
                    ("periodic street", lanes.4[i], periodic_box(a[i], 0.8, 0.05, b[i].abs())),
                    ("mix r", lanes.5[0].to_array()[i], m[0]),
                    ("mix g", lanes.5[1].to_array()[i], m[1]),
                    ("mix b", lanes.5[2].to_array()[i], m[2]),
                ];
                for (what, got, want) in checks {
                    assert!(
                        same(got, want),
                        "{what} of {:?}: {got} vs {want}",
                        (a[i], b[i], c[i], d[i])
                    );
                }
            }
        }
    }

    #[test]
    fn loads_and_stores_pad_and_clip() {
        let s = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0];
        assert_eq!(load(&s, 0).to_array(), [1.0, 2.0, 3.0, 4.0]);
        assert_eq!(load(&s, 4).to_array(), [5.0, 6.0, 0.0, 0.0]);
        assert_eq!(load(&s, 8).to_array(), [0.0; 4]);
        let mut out = [0.0f32; 6];
        store(&mut out, 0, F4::splat(7.0));
        store(&mut out, 4, F4::splat(9.0));
        assert_eq!(out, [7.0, 7.0, 7.0, 7.0, 9.0, 9.0]);
    }
}
