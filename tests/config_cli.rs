//! `fovead --check-config` on the shipped profiles and on broken files: exit status and a
//! message that names the file, the key and the reason. Also a broken file at start-up.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::Path;
use std::process::Command;

use fovea_system_tests::bin;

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
