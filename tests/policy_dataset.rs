//! `fovea dataset policy` end to end on two short training scenes: every file written with
//! the shapes `docs/policy.md` gives, supervision targets that are distributions over live
//! slots on exactly the supervised frames, the conditioning token set for tracking and clear
//! for text, and the same bytes on a second run (lock-step, deterministic).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::Path;
use std::process::Command;

use fovea_perception::learned::npy::parse_f32;
use fovea_system_tests::bin;

const FILES: [&str; 9] =
    ["roi", "global", "det", "motion", "mask", "cond", "target", "target_mask", "scene"];

fn dataset(task: &str, out: &Path) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let o = Command::new(bin("fovea"))
        .current_dir(&root)
        .args(["dataset", "policy", "--task", task, "--out", out.to_str().unwrap()])
        .args(["--scenes", "2", "--frames", "48", "--sample-every", "4"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("scene 2/2"), "no progress per scene: {stderr}");
    stderr
}

fn f32s(dir: &Path, name: &str) -> (Vec<usize>, Vec<f32>) {
    parse_f32(&std::fs::read(dir.join(format!("{name}.npy"))).unwrap()).unwrap()
}

/// Shape of a float16 file, from its header.
fn f16_shape(dir: &Path, name: &str) -> Vec<usize> {
    let bytes = std::fs::read(dir.join(format!("{name}.npy"))).unwrap();
    let header = String::from_utf8_lossy(&bytes[10..128]).into_owned();
    assert!(header.contains("'descr': '<f2'"), "{name}: {header}");
    let dims = header.split("'shape': (").nth(1).unwrap().split(')').next().unwrap();
    dims.split(',').filter(|d| !d.trim().is_empty()).map(|d| d.trim().parse().unwrap()).collect()
}

fn check(dir: &Path, conditioned: bool) -> usize {
    let (n, to, tp) = (25, 4, 16);
    let (shape, mask) = f32s(dir, "mask");
    let m = shape[0];
    assert!(m > 0, "no samples");
    assert_eq!(shape, [m, n]);
    assert_eq!(f16_shape(dir, "roi"), [m, n, to, 577]);
    assert_eq!(f16_shape(dir, "global"), [m, n, to, 257]);
    let (dshape, det) = f32s(dir, "det");
    assert_eq!(dshape, [m, n, to, 6]);
    assert_eq!(f32s(dir, "motion").0, [m, n, tp, 4]);
    let (cshape, cond) = f32s(dir, "cond");
    assert_eq!(cshape, [m, 261]);
    let (tshape, target) = f32s(dir, "target");
    assert_eq!(tshape, [m, tp, n]);
    let (mshape, tmask) = f32s(dir, "target_mask");
    assert_eq!(mshape, [m, tp]);
    let (sshape, scene) = f32s(dir, "scene");
    assert_eq!(sshape, [m]);
    assert!(scene.iter().all(|s| *s == 0.0 || *s == 1.0), "{scene:?}");
    let mut supervised = 0;
    let mut named_samples = 0;
    for s in 0..m {
        let live = &mask[s * n..(s + 1) * n];
        assert!(live.contains(&1.0), "sample {s} has no track");
        // Slots are filled from the front.
        let count = live.iter().filter(|v| **v == 1.0).count();
        assert!(live[..count].iter().all(|v| *v == 1.0), "sample {s}: {live:?}");
        let flag = cond[s * 261 + 260];
        assert_eq!(flag, if conditioned { 1.0 } else { 0.0 }, "sample {s}: condition flag");
        if !conditioned {
            assert!(cond[s * 261..(s + 1) * 261].iter().all(|v| *v == 0.0));
        }
        // The named flag (det's sixth value): on one live slot at most, in every frame it has a
        // box, and only with a condition.
        let named: Vec<usize> = (0..n)
            .filter(|i| (0..to).any(|t| det[((s * n + i) * to + t) * 6 + 5] != 0.0))
            .collect();
        assert!(named.len() <= 1, "sample {s}: named slots {named:?}");
        for &i in &named {
            assert_eq!(live[i], 1.0, "sample {s}: a padding slot named");
            for t in 0..to {
                let o = ((s * n + i) * to + t) * 6;
                let has_box = det[o + 2] > 0.0;
                assert_eq!(det[o + 5], f32::from(u8::from(has_box)), "sample {s} slot {i} t {t}");
            }
            assert!(conditioned, "sample {s}: a slot named without a condition");
        }
        named_samples += named.len();
        let mut any = false;
        for k in 0..tp {
            let row = &target[(s * tp + k) * n..(s * tp + k + 1) * n];
            let sum: f32 = row.iter().sum();
            if tmask[s * tp + k] == 1.0 {
                any = true;
                supervised += 1;
                assert!((sum - 1.0).abs() < 1e-5, "sample {s} frame {k}: sums to {sum}");
                for (i, v) in row.iter().enumerate() {
                    assert!(
                        *v == 0.0 || live[i] == 1.0,
                        "sample {s} frame {k}: mass on empty slot {i}"
                    );
                }
            } else {
                assert_eq!(sum, 0.0, "sample {s} frame {k}: a target on an unsupervised frame");
            }
        }
        assert!(any, "sample {s} has no supervised frame");
    }
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["samples"], m);
    assert_eq!(meta["supervised_frames"].as_f64(), Some(supervised as f64));
    // Steps left out for a misnamed condition box are counted; text has no condition box.
    let misnamed = meta["misnamed_left_out"].as_u64().expect("meta.json: misnamed_left_out");
    if !conditioned {
        assert_eq!(misnamed, 0);
    } else {
        assert!(
            named_samples * 2 > m,
            "the target's track named in {named_samples} of {m} samples"
        );
    }
    supervised
}

#[test]
fn tracking_data_have_the_documented_shapes_and_replay_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    dataset("tracking", &a);
    assert!(check(&a, true) > 0);
    dataset("tracking", &b);
    for f in FILES {
        let name = format!("{f}.npy");
        assert!(
            std::fs::read(a.join(&name)).unwrap() == std::fs::read(b.join(&name)).unwrap(),
            "{name} differs between two runs"
        );
    }
}

#[test]
fn text_data_are_unconditioned() {
    let dir = tempfile::tempdir().unwrap();
    dataset("text", dir.path());
    check(dir.path(), false);
}

#[test]
fn bad_arguments_are_refused_with_a_message() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(bin("fovea"))
        .current_dir(&root)
        .args(["dataset", "policy", "--task", "tracking", "--scenes", "0"])
        .args(["--out", dir.path().join("x").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--scenes must be at least 1"));
    assert!(!dir.path().join("x").exists(), "output written for a refused run");
}
