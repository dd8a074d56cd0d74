//! `fovea track`: the tracker on a MOTChallenge detection file.

use std::path::Path;

use anyhow::Context as _;
use fovea_perception::mot::{format_track, parse_detections};
use fovea_perception::{Tracker, TrackerConfig};

/// Runs `fovea track`; returns the number of output lines.
pub fn run(det: &Path, out: &Path, cfg: TrackerConfig) -> anyhow::Result<usize> {
    let text =
        std::fs::read_to_string(det).with_context(|| format!("reading {}", det.display()))?;
    let frames = parse_detections(&text).with_context(|| format!("{}", det.display()))?;
    let mut tracker = Tracker::new(cfg);
    let mut lines = Vec::new();
    let start = std::time::Instant::now();
    for (frame, dets) in &frames {
        tracker.update(*frame, dets);
        for t in tracker.reported() {
            lines.push(format_track(*frame, t.id, &t.bbox()));
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let mut body = lines.join("\n");
    body.push('\n');
    std::fs::write(out, body).with_context(|| format!("writing {}", out.display()))?;
    eprintln!(
        "tracked {} frames ({} detections) in {:.1} ms: {} boxes to {}",
        frames.len(),
        frames.iter().map(|f| f.1.len()).sum::<usize>(),
        secs * 1e3,
        lines.len(),
        out.display()
    );
    Ok(lines.len())
}
