//! `fovea scene` writes the same files whatever the number of its workers, and refuses bad
//! arguments with a message.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::Path;
use std::process::{Command, Output};

use fovea_system_tests::bin;

fn scene(out: &Path, extra: &[&str]) -> Output {
    Command::new(bin("fovea"))
        .args(["scene", "--camera", "broadcast", "--seed", "5", "--start", "40"])
        .args(["--frames", "5", "--scale", "0.2", "--out", out.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap()
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap())
        })
        .collect();
    v.sort();
    v
}

#[test]
fn one_worker_or_three_write_the_same_frames_and_truth() {
    let root = tempfile::tempdir().unwrap();
    let (one, three) = (root.path().join("one"), root.path().join("three"));
    for (dir, jobs) in [(&one, "1"), (&three, "3")] {
        let o = scene(dir, &["--jobs", jobs]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{stderr}");
        assert!(stderr.contains("scene: 5/5 frames"), "no final progress line: {stderr}");
    }
    let (a, b) = (files(&one), files(&three));
    let names: Vec<&str> = a.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        ["000000.png", "000001.png", "000002.png", "000003.png", "000004.png", "truth.json"]
    );
    assert!(a == b, "the files differ between one and three workers");
    let o = scene(&root.path().join("none"), &["--jobs", "0"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--jobs must be at least 1"));
}
