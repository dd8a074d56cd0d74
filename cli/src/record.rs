//! `fovea record`: a PNG sequence of both streams plus every header (CSV or JSON) and the
//! plans seen while recording.
//!
//! The receiving loop only copies each frame out of shared memory and hands it to a writer
//! thread, so PNG encoding never makes the subscriber fall behind the daemon.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use fovea_shm::{CameraName, FrameHeader, RoiPlan, Shm, Topic, wait_any};
use serde::Serialize;

use crate::common::{HeaderRecord, now_ns, open_frames, stopped};
use crate::image::{packed, write_png};

/// Header file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum HeaderFormat {
    /// `headers.csv`.
    Csv,
    /// `headers.json`.
    Json,
}

/// Frames kept in memory awaiting the writer; more are dropped (and counted).
const MAX_QUEUED: usize = 512;

struct Job {
    header: FrameHeader,
    pixels: Vec<u8>,
    received_ns: u64,
}

#[derive(Debug, Serialize)]
struct PlanRecord {
    plan_id: u64,
    source_sequence: u64,
    created_timestamp_ns: u64,
    policy: u32,
    entries: Vec<PlanEntryRecord>,
}

#[derive(Debug, Serialize)]
struct PlanEntryRecord {
    target_sequence: u64,
    x: u32,
    y: u32,
    width: u32,
    height: u32,
    object_id: u32,
    score: f32,
}

impl From<&RoiPlan> for PlanRecord {
    fn from(p: &RoiPlan) -> Self {
        Self {
            plan_id: p.plan_id,
            source_sequence: p.source_sequence,
            created_timestamp_ns: p.created_timestamp_ns,
            policy: p.policy,
            entries: p
                .entries()
                .iter()
                .map(|e| PlanEntryRecord {
                    target_sequence: e.target_sequence,
                    x: e.rect.x,
                    y: e.rect.y,
                    width: e.rect.width,
                    height: e.rect.height,
                    object_id: e.object_id,
                    score: e.score,
                })
                .collect(),
        }
    }
}

/// Runs `fovea record`.
pub fn run(
    shm: &Shm,
    camera: &CameraName,
    frames: u64,
    out: &Path,
    format: HeaderFormat,
    timeout: Duration,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    if frames == 0 {
        bail!("--frames must be at least 1");
    }
    for sub in ["ffov", "roi"] {
        let d = out.join(sub);
        std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    }
    let ffov = open_frames(shm, camera, Topic::Ffov, timeout)?;
    let roi = open_frames(shm, camera, Topic::Roi, timeout)?;
    let plans_sub = shm.plan_subscriber(camera)?;

    let (tx, rx) = crossbeam_channel::bounded::<Job>(MAX_QUEUED);
    let out_dir = out.to_path_buf();
    let writer = std::thread::Builder::new()
        .name("png-writer".into())
        .spawn(move || write_frames(&out_dir, &rx))
        .context("starting the writer thread")?;

    let mut counts = [0u64; 2];
    let mut first_seq: Option<u64> = None;
    let mut plans: Vec<RoiPlan> = Vec::new();
    let mut dropped_by_us = 0u64;
    let start = Instant::now();
    let mut last_progress = Instant::now();
    let mut last_frame = Instant::now();
    while counts.iter().any(|&c| c < frames) && !stopped(stop) {
        if last_frame.elapsed() > timeout {
            bail!(
                "no frame for {timeout:?}; recorded {} FFoV and {} ROI frames",
                counts[0],
                counts[1]
            );
        }
        wait_any(&[&ffov, &roi, &plans_sub], Duration::from_millis(100))?;
        while let Some(p) = plans_sub.try_next()? {
            if !plans.iter().any(|q| q.plan_id == p.plan_id) {
                plans.push(p);
            }
        }
        for (i, sub) in [&ffov, &roi].into_iter().enumerate() {
            while let Some(frame) = sub.try_next()? {
                let (h, px) = frame.parts();
                let received_ns = now_ns();
                last_frame = Instant::now();
                // Both streams start at the same sequence: the first FFoV frame seen.
                let first = match first_seq {
                    Some(f) => f,
                    None if i == 0 => *first_seq.insert(h.sequence),
                    None => continue,
                };
                if h.sequence < first || counts[i] >= frames {
                    continue;
                }
                counts[i] += 1;
                let job = Job { header: *h, pixels: px.to_vec(), received_ns };
                if tx.try_send(job).is_err() {
                    dropped_by_us += 1;
                }
            }
        }
        if last_progress.elapsed() >= Duration::from_secs(1) {
            last_progress = Instant::now();
            eprintln!("recording: {}/{frames} FFoV, {}/{frames} ROI frames", counts[0], counts[1]);
        }
    }
    drop(tx);
    let headers = match writer.join() {
        Ok(r) => r?,
        Err(_) => bail!("the PNG writer thread panicked"),
    };
    write_headers(out, format, &headers)?;
    let plan_path = out.join("plans.json");
    let records: Vec<PlanRecord> = plans.iter().map(PlanRecord::from).collect();
    std::fs::write(&plan_path, serde_json::to_string_pretty(&records)?)
        .with_context(|| format!("writing {}", plan_path.display()))?;
    if dropped_by_us > 0 {
        eprintln!("warning: {dropped_by_us} frames were dropped because PNG writing fell behind");
    }
    println!(
        "recorded {} FFoV and {} ROI frames (from sequence {}) and {} plans in {:.1} s to {}",
        counts[0],
        counts[1],
        first_seq.unwrap_or(0),
        plans.len(),
        start.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}

fn write_frames(
    out: &Path,
    rx: &crossbeam_channel::Receiver<Job>,
) -> anyhow::Result<Vec<HeaderRecord>> {
    let mut headers = Vec::new();
    for job in rx {
        let h = &job.header;
        let stream = if h.stream == fovea_shm::wire::STREAM_ROI { "roi" } else { "ffov" };
        let rel: PathBuf = [stream, &format!("{:08}.png", h.sequence)].iter().collect();
        let (data, ch) = packed(h.width, h.height, h.stride, h.pixel_format, &job.pixels)?;
        write_png(&out.join(&rel), h.width, h.height, ch, &data)?;
        headers.push(HeaderRecord::new(h, job.received_ns, rel.to_string_lossy().into_owned()));
    }
    headers.sort_by_key(|r| (r.sequence, r.stream));
    Ok(headers)
}

fn write_headers(out: &Path, format: HeaderFormat, headers: &[HeaderRecord]) -> anyhow::Result<()> {
    let path = out.join(match format {
        HeaderFormat::Csv => "headers.csv",
        HeaderFormat::Json => "headers.json",
    });
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?,
    );
    match format {
        HeaderFormat::Csv => {
            writeln!(f, "{}", HeaderRecord::CSV_HEADER)?;
            for h in headers {
                writeln!(f, "{}", h.csv_row())?;
            }
        }
        HeaderFormat::Json => serde_json::to_writer_pretty(&mut f, headers)?,
    }
    f.flush().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
