//! The renderer's output is pinned: a few frames of every kind of scene, at the scales the
//! evaluation and the daemon read them, hash to the values recorded when this test was
//! written. A change that moves one pixel changes the evaluation's scenes (which may be
//! revised only on the baselines' rows, `docs/evaluation.md`), so a speed-up must keep these.
#![allow(clippy::unwrap_used)] // tests fail loudly by design

use fovea_scene::{CameraMotion, ImageMut, Layout, PixelRect, Scene, SceneConfig, SceneKind};

/// FNV-1a, 64 bits.
fn fnv(bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3))
}

/// The hash of one frame, rendered by the reference (`Scene::render_per_pixel`); `Scene::render`
/// (column tables) must give the same bytes.
fn hash(scene: &Scene, seq: u64, window: PixelRect, w: u32, h: u32, layout: Layout) -> u64 {
    let stride = w as usize * layout.bytes_per_pixel();
    let mut buf = vec![0u8; stride * h as usize];
    let mut img = ImageMut { data: &mut buf, width: w, height: h, stride, layout };
    scene.render_per_pixel(seq, window, &mut img).unwrap();
    let mut fast = vec![0u8; buf.len()];
    let mut img = ImageMut { data: &mut fast, width: w, height: h, stride, layout };
    scene.render(seq, window, &mut img).unwrap();
    assert!(fast == buf, "Scene::render differs from the reference: frame {seq} {window:?}");
    fnv(&buf)
}

fn scenes() -> Vec<(&'static str, Scene)> {
    let soccer = |seed, camera| SceneConfig { seed, camera, ..SceneConfig::default() };
    vec![
        ("static", Scene::new(SceneConfig::default()).unwrap()),
        ("broadcast", Scene::new(soccer(1001, CameraMotion::Broadcast)).unwrap()),
        (
            "road",
            Scene::new(SceneConfig {
                seed: 2001,
                kind: SceneKind::Road,
                players: 6,
                text_patches: 5,
                ..SceneConfig::default()
            })
            .unwrap(),
        ),
    ]
}

/// `(scene, sequence, window, output size, layout)` of a pinned frame.
type Case = (usize, u64, PixelRect, (u32, u32), Layout);

/// Every pinned frame.
fn cases() -> Vec<Case> {
    let all = PixelRect::new(0, 0, 1920, 1080);
    let mut out = Vec::new();
    for s in 0..3 {
        for seq in [0u64, 37, 211] {
            // The FFoV at 1/4, 1/8 and 1/32 of the pixels, and the spatial baseline at 1/4.
            for size in [(679, 382), (480, 270), (240, 135), (960, 540)] {
                out.push((s, seq, all, size, Layout::Rgb24));
            }
            // Full-resolution windows (an ROI, a tracker's search region).
            out.push((s, seq, PixelRect::new(720, 405, 480, 270), (480, 270), Layout::Rgb24));
            out.push((s, seq, PixelRect::new(1500, 20, 233, 151), (233, 151), Layout::Rgb24));
            out.push((s, seq, all, (320, 180), Layout::Grey8));
        }
    }
    out
}

#[test]
fn frames_hash_to_their_recorded_values() {
    let scenes = scenes();
    let got: Vec<u64> = cases()
        .iter()
        .map(|&(s, seq, win, (w, h), layout)| hash(&scenes[s].1, seq, win, w, h, layout))
        .collect();
    if std::env::var_os("FOVEA_PRINT_PINNED").is_some() {
        for g in &got {
            println!("    0x{g:016x},");
        }
    }
    let mismatched: Vec<String> = cases()
        .iter()
        .zip(got.iter().zip(PINNED))
        .filter(|(_, (g, p))| *g != p)
        .map(|((s, seq, win, size, layout), (g, p))| {
            format!(
                "{} frame {seq} {win:?} at {size:?} {layout:?}: {g:#018x}, pinned {p:#018x}",
                scenes[*s].0
            )
        })
        .collect();
    assert_eq!(got.len(), PINNED.len(), "cases and pinned values differ in number");
    assert!(
        mismatched.is_empty(),
        "{} frames changed:\n{}",
        mismatched.len(),
        mismatched.join("\n")
    );
}

/// Recorded with the renderer of 87a9e4d (`FOVEA_PRINT_PINNED=1` prints the current values).
#[rustfmt::skip]
const PINNED: [u64; 63] = [
    0x5ad9c91ec156e0f1,
    0x2db4716edb7de619,
    0x78a8e29c23d97caa,
    0xfbe318eb3e6681ee,
    0x44bff22b549f9afd,
    0xdcf66c734aba1c76,
    0x4b42ba5864cbd0dd,
    0xe54f3521e6f6bc14,
    0xdf4b93e35576bb83,
    0x74be91fd6d7fe977,
    0x3e7e9a6411d7df52,
    0x88db9d995ea4b1c1,
    0xdcf66c734aba1c76,
    0x1891ba200c4e7bb6,
    0x9d3e6652db0fb083,
    0x83fe9bb47eb150c3,
    0x828e8bfcd5c7abce,
    0x285193f622769b0a,
    0x06f5848ff2ce9c80,
    0x87f9c72599cb8ba5,
    0xce324f8587569bab,
    0xe8a358af78aceb0e,
    0xcfa1af9e6477c490,
    0x1849cfc76e7a39c2,
    0xe672ab2a1c428b8c,
    0x4640c33c16d6446b,
    0xe8593793891a9b2e,
    0x948a5e0120458624,
    0x540b243fd212f576,
    0xe5924fc93ed279be,
    0x9d80e2baf0110a2f,
    0x74847992eac0f7ac,
    0xcd841102d25daa4d,
    0x2a35c8a98319aae9,
    0xf95e84e48e231c46,
    0xee599e8bed19cc54,
    0x3c00974b56e0d943,
    0x691c0a9df1f08310,
    0xee2b5985104917c9,
    0xc722a77ec3867116,
    0xe0f164e35a844d89,
    0x7f269583ae80394c,
    0xe5cd3c3f3c1e4623,
    0x3909fc3da49bd779,
    0xc990940844b836b5,
    0xa5ed338829d1cd9c,
    0x8864fe0b2f9b17f1,
    0x07641951f58894b4,
    0x0e8f353240b8a553,
    0x80b2dd0a0aea5958,
    0x90ba456438439bf3,
    0xf14a45cd8c2b0bb2,
    0xc4313f56e72307ec,
    0x1a774585a6cb9c25,
    0x317fed514a4f434f,
    0x6087451588e4d282,
    0x9ebe12c043759783,
    0xefc6383d116ebbfc,
    0x8582239c1e8660c4,
    0x5114c0ddc21ba97e,
    0xe747310ce1dc24af,
    0xe7dbdfa1a6ceca89,
    0x904a71bb6bbb4934,
];
