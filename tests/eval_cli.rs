//! `fovea eval` end to end on a small scene file (a broadcast soccer scene for tracking, a
//! road scene for reading): the committed detector, the downstream tracker and text reader,
//! every kind of method, two budgets; outputs written with intervals, budgets respected, the
//! full-resolution reference the same at every budget and reading the words, the oracle
//! keeping its target in the ROI, and the same numbers on a second run (lock-step,
//! deterministic).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::Path;
use std::process::Command;

use fovea_system_tests::bin;

const SCENES: &str = r#"
sensor = [1920, 1080]
fps = 30.0
frames = 48
budgets = [0.125, 0.0625]
methods = ["full", "oracle", "spatial", "temporal", "largest", "follow"]
tasks = ["player", "text"]
text-min-height-px = 12.0
history = 4
horizon = 16
replan-interval = 8
control-delay = 4
confidence = 0.25
bootstrap = 200

[[scene]]
seed = 101
camera = "broadcast"

[[scene]]
seed = 102
kind = "road"
players = 6
text-patches = 12   # enough signs that several words are scored in 48 frames
"#;

fn eval(dir: &Path, out: &str) -> (serde_json::Value, String) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let scenes = dir.join("scenes.toml");
    std::fs::write(&scenes, SCENES).unwrap();
    let out = dir.join(out);
    let fetch = Command::new(root.join("scripts/fetch-ocr-models.sh")).status().unwrap();
    assert!(fetch.success(), "scripts/fetch-ocr-models.sh failed (it needs PyPI)");
    let o = Command::new(bin("fovea"))
        .current_dir(&root)
        .args(["eval", "--scenes", scenes.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{stderr}");
    for f in ["results.json", "tables.md", "plot.svg"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let json = serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap();
    (json, stderr)
}

fn run<'a>(
    runs: &'a [serde_json::Value],
    method: &str,
    task: &str,
    budget: f64,
) -> &'a serde_json::Value {
    runs.iter()
        .find(|r| {
            r["method"] == method && r["task"] == task && r["budget"].as_f64() == Some(budget)
        })
        .unwrap_or_else(|| panic!("no run {method} {task} {budget}"))
}

#[test]
fn eval_scores_every_method_at_every_budget_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let (json, stderr) = eval(dir.path(), "a");
    assert!(stderr.contains("100%"), "progress reaches 100 %: {stderr}");
    let runs = json["runs"].as_array().unwrap();
    // 6 methods on the player scene and 5 (not follow) on the road scene, at each of 2
    // budgets.
    assert_eq!(runs.len(), 2 * (6 + 5), "{runs:?}");
    for r in runs {
        let budget = r["budget"].as_f64().unwrap();
        let px = r["pixels_read"].as_f64().unwrap();
        match r["method"].as_str().unwrap() {
            "full" => assert!((px - 1.0).abs() < 1e-9),
            // Temporal reads a full frame every k-th frame: over 24 frames that is 3/24 at 1/8.
            "temporal" => assert!((px - budget).abs() <= budget * 0.35, "{r}"),
            _ => assert!((px - budget).abs() <= budget * 0.01, "{r}"),
        }
        assert!(r["target_in_roi"].as_f64().unwrap() <= 1.0);
    }
    for task in ["player", "text"] {
        let a = run(runs, "full", task, 0.125);
        let b = run(runs, "full", task, 0.0625);
        assert_eq!(a["iou"], b["iou"]);
        assert_eq!(a["text_recall"], b["text_recall"]);
    }
    // Full resolution reads most scored words, and more than spatial downsampling; the oracle
    // keeps the player in the ROI; spatial downsampling never has it there.
    let full = run(runs, "full", "text", 0.125);
    assert!(full["text_total"].as_u64().unwrap() >= 3, "{full}");
    let recall = |m: &str| run(runs, m, "text", 0.125)["text_recall"].as_f64().unwrap();
    assert!(recall("full") >= 0.75 && recall("full") > recall("spatial"), "{full}");
    assert!(run(runs, "oracle", "player", 0.125)["target_in_roi"].as_f64().unwrap() > 0.7);
    assert_eq!(run(runs, "spatial", "player", 0.125)["target_in_roi"], 0.0);
    let tables = std::fs::read_to_string(dir.path().join("a/tables.md")).unwrap();
    assert!(tables.contains("| player (tracking IoU) | 1/8 |"), "{tables}");
    assert!(tables.contains("| text (word recall) | 1/16 |"), "{tables}");
    assert!(tables.contains("Paired differences: method minus spatial"), "{tables}");
    let means = json["means"].as_array().unwrap();
    assert!(
        means
            .iter()
            .all(|c| c["score"].is_null()
                || c["score"]["lo"].as_f64() <= c["score"]["mean"].as_f64())
    );

    let (again, _) = eval(dir.path(), "b");
    assert_eq!(json["runs"], again["runs"], "a second run gives other numbers");
}

#[test]
fn the_learned_decoding_is_chosen_per_task_recorded_and_repeats() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let fetch = Command::new(root.join("scripts/fetch-ocr-models.sh")).status().unwrap();
    assert!(fetch.success(), "scripts/fetch-ocr-models.sh failed (it needs PyPI)");
    let scenes = dir.path().join("scenes.toml");
    std::fs::write(
        &scenes,
        "frames = 40\nbudgets = [0.0625]\nmethods = [\"learned\"]\ntasks = [\"text\"]\n\
         bootstrap = 100\n[[scene]]\nseed = 102\nkind = \"road\"\nplayers = 6\ntext-patches = 12\n",
    )
    .unwrap();
    let eval = |out: &str, decode: &str| -> serde_json::Value {
        let out = dir.path().join(out);
        let o = Command::new(bin("fovea"))
            .current_dir(&root)
            .args(["eval", "--scenes", scenes.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .args(["--decode-text", decode])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap()
    };
    let (a, b, c) = (eval("a", "sample"), eval("b", "sample"), eval("c", "argmax"));
    // Without the flag: the text policy samples, the tracking policy takes the argmax.
    let o = Command::new(bin("fovea"))
        .current_dir(&root)
        .args(["eval", "--scenes", scenes.to_str().unwrap()])
        .args(["--out", dir.path().join("d").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("d/results.json")).unwrap()).unwrap();
    assert_eq!(d["runs"], a["runs"]);
    assert_eq!(a["learned_decode"]["text"], "Sample { seed: 1 }");
    assert_eq!(a["learned_decode"]["tracking"], "Argmax");
    assert_eq!(c["learned_decode"]["text"], "Argmax");
    // Sampling is seeded per run: the same numbers twice.
    assert_eq!(a["runs"], b["runs"]);
    let o = Command::new(bin("fovea"))
        .current_dir(&root)
        .args(["eval", "--scenes", scenes.to_str().unwrap(), "--decode-text", "softly"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("argmax"), "the choices are named");
}
