//! `fovead --check-config` on the shipped profiles and on broken files: exit status and a
//! message that names the file, the key and the reason. Also a broken file at start-up, and
//! corrupt or mismatched model files, which both the check and the start refuse (exit 2).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::Path;
use std::process::Command;

use fovea_system_tests::{Domain, bin};

fn check(path: &Path) -> (i32, String, String) {
    let out = Command::new(bin("fovead")).arg("--check-config").arg(path).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn shipped_profiles_are_valid() {
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    for (file, expect) in [
        (
            "default.toml",
            "1920x1080 @ 30 fps): FFoV 480x270, ROI 480x270 -> 480x270, rgb24, pixel budget 0.1250",
        ),
        ("sensor-200mp.toml", "16384x12288 @ 15 fps): FFoV 4096x3072, ROI 4096x3072 -> 4096x3072"),
        (
            "low-latency.toml",
            "1920x1080 @ 30 fps): FFoV 480x270, ROI 480x270 -> 480x270, rgb24, pixel budget 0.1250",
        ),
        ("learned.toml", "1920x1080 @ 30 fps): FFoV 480x270, ROI 480x270 -> 480x270"),
        ("small-objects.toml", "fovea-policy-tracking-p2.onnx with ROI encoder"),
    ] {
        let (code, stdout, stderr) = check(&configs.join(file));
        assert_eq!(code, 0, "{file}: {stderr}");
        assert!(stdout.contains("OK") && stdout.contains(expect), "{file}: {stdout}");
    }
}

#[test]
fn broken_files_name_file_key_and_reason() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("typo.toml", "[sensor]\nfsp = 30\n", "key `sensor.fsp`: unknown field `fsp`"),
        (
            "range.toml",
            "[streams]\nffov-scale = 2.0\n",
            "key `streams.ffov-scale`: must be in (0, 1], got 2",
        ),
        (
            "budget.toml",
            "[streams]\npixel-budget = 0.5\n",
            "key `streams.pixel-budget`: 0.5 does not match",
        ),
        (
            "type.toml",
            "[sensor]\nfps = \"thirty\"\n",
            "key `sensor.fps`: invalid type: string \"thirty\"",
        ),
        ("syntax.toml", "[sensor\nfps = 30\n", "line 1"),
        ("horizon.toml", "[policy]\nreplan-interval = 17\n", "key `policy.replan-interval`"),
    ];
    for (name, text, expect) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let (code, _, stderr) = check(&path);
        assert_eq!(code, 2, "{name}: {stderr}");
        assert!(
            stderr.contains(&path.display().to_string()),
            "{name}: the message must name the file: {stderr}"
        );
        assert!(stderr.contains(expect), "{name}: {stderr}");
    }
    let (code, _, stderr) = check(&dir.path().join("missing.toml"));
    assert_eq!(code, 2);
    assert!(stderr.contains("missing.toml: cannot read"), "{stderr}");

    // The daemon refuses to start on the same file, with the same message.
    let path = dir.path().join("typo.toml");
    let out = Command::new(bin("fovead")).arg("--config").arg(&path).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("key `sensor.fsp`"));
}

fn models() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
}

#[test]
fn corrupt_models_fail_the_check_and_the_start_naming_file_and_key() {
    let domain = Domain::new();
    let good = std::fs::read(models().join("detector/fovea-yolo11n-det-480x288.onnx")).unwrap();
    // Random bytes (a fixed xorshift stream), half a real export, an empty file.
    let mut x = 0x9e37_79b9_7f4a_7c15_u64;
    let random: Vec<u8> = (0..65_536)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 56) as u8
        })
        .collect();
    let cases = [
        ("random.onnx", random),
        ("truncated.onnx", good[..good.len() / 2].to_vec()),
        ("empty.onnx", Vec::new()),
    ];
    for (name, bytes) in cases {
        let model = domain.dir.path().join(name);
        std::fs::write(&model, bytes).unwrap();
        let config = domain.daemon_config(&format!(
            "[detector]\nmodel = \"{name}\"\n[policy]\nkind = \"largest\"\n"
        ));
        let (code, stdout, stderr) = check(&config);
        assert_eq!(code, 2, "{name}: --check-config passed it: {stdout}{stderr}");
        for needed in [config.display().to_string(), "key `detector.model`".into(), name.into()] {
            assert!(stderr.contains(&needed), "{name}: the check must name {needed}: {stderr}");
        }

        // The daemon itself refuses it the same way, with one message and no doubled prefix.
        let out = Command::new(bin("fovead")).arg("--config").arg(&config).output().unwrap();
        let log = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {log}");
        assert!(log.contains("key `detector.model`") && log.contains(name), "{name}: {log}");
        assert_eq!(log.matches("invalid configuration").count(), 1, "{name}: printed once: {log}");
        assert!(!log.contains("fovead: fovead"), "{name}: doubled prefix: {log}");
    }
}

#[test]
fn the_check_loads_the_learned_policy_and_checks_its_inputs() {
    let domain = Domain::new();
    let m = models();
    let detector = m.join("detector/fovea-yolo11n-det-480x288.onnx");
    let policy = m.join("policy/fovea-policy-tracking.onnx");
    let encoder = m.join("policy/fovea-mobilenetv3-small-roi96.onnx");
    let config = |model: &Path, encoder: &Path| {
        domain.daemon_config(&format!(
            "[detector]\nmodel = \"{}\"\n[policy]\nkind = \"learned\"\nlearned-model = \"{}\"\nroi-encoder = \"{}\"\n",
            detector.display(),
            model.display(),
            encoder.display()
        ))
    };
    let (code, stdout, stderr) = check(&config(&policy, &encoder));
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("detector ") && stdout.contains("learned policy "), "{stdout}");

    // A detector where the encoder belongs, and the encoder where the policy belongs.
    for (model, enc, key) in [
        (&policy, &detector, "key `policy.roi-encoder`"),
        (&encoder, &encoder, "key `policy.learned-model`"),
    ] {
        let (code, stdout, stderr) = check(&config(model, enc));
        assert_eq!(code, 2, "{key}: passed: {stdout}");
        assert!(stderr.contains(key), "{key}: {stderr}");
    }
}
