//! `fovea`: inspect and record fovead's shared-memory streams.

mod common;
mod image;
mod list;
mod record;
mod snapshot;
mod stat;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use fovea_shm::{Shm, ShmConfig};

#[derive(Debug, Parser)]
#[command(
    name = "fovea",
    version,
    about = "Client for fovead's shared-memory streams (iceoryx2 0.10.0)"
)]
struct Args {
    /// iceoryx2 config file (root path, prefix); must match the daemon's. Default: iceoryx2's
    /// own lookup. Also $FOVEA_IOX2_CONFIG.
    #[arg(long, global = true, env = "FOVEA_IOX2_CONFIG", value_name = "FILE")]
    iceoryx2_config: Option<PathBuf>,

    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Streams (services), their types, publishers and subscribers.
    List {
        /// JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Per stream: fps, drops, capture-to-receipt latency p50/p99, control delay.
    Stat {
        /// Camera name (default: the only one running).
        #[arg(long)]
        camera: Option<String>,
        /// Seconds between reports.
        #[arg(long, default_value_t = 1.0)]
        interval: f64,
        /// Stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        duration: Option<f64>,
        /// One JSON object per report.
        #[arg(long)]
        json: bool,
    },
    /// The FFoV with the applied ROI drawn, and the ROI crop, as PNG.
    Snapshot {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Camera name (default: the only one running).
        #[arg(long)]
        camera: Option<String>,
        /// Seconds to wait for frames.
        #[arg(long, default_value_t = 5.0)]
        timeout: f64,
    },
    /// A PNG sequence of both streams plus the headers (CSV or JSON) and plans.
    Record {
        /// Frames per stream.
        #[arg(long)]
        frames: u64,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Camera name (default: the only one running).
        #[arg(long)]
        camera: Option<String>,
        /// Header file format.
        #[arg(long, value_enum, default_value_t = record::HeaderFormat::Csv)]
        format: record::HeaderFormat,
        /// Seconds without frames before giving up.
        #[arg(long, default_value_t = 5.0)]
        timeout: f64,
    },
}

fn seconds(v: f64, what: &str) -> anyhow::Result<Duration> {
    Duration::try_from_secs_f64(v)
        .map_err(|_| anyhow::anyhow!("{what} must be a non-negative number of seconds, got {v}"))
}

fn main() -> ExitCode {
    let args = Args::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("FOVEA_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("error")),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fovea: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    let stop = common::stop_flag()?;
    let shm = Shm::new("fovea_cli", &ShmConfig { iceoryx2_config: args.iceoryx2_config })?;
    match args.command {
        Command::List { json } => list::run(&shm, json),
        Command::Stat { camera, interval, duration, json } => {
            let camera = common::resolve_camera(&shm, camera.as_deref())?;
            let duration = duration.map(|d| seconds(d, "--duration")).transpose()?;
            stat::run(
                &shm,
                &camera,
                seconds(interval, "--interval")?.max(Duration::from_millis(100)),
                duration,
                json,
                &stop,
            )
        }
        Command::Snapshot { out, camera, timeout } => {
            let camera = common::resolve_camera(&shm, camera.as_deref())?;
            snapshot::run(&shm, &camera, &out, seconds(timeout, "--timeout")?, &stop)
        }
        Command::Record { frames, out, camera, format, timeout } => {
            let camera = common::resolve_camera(&shm, camera.as_deref())?;
            record::run(&shm, &camera, frames, &out, format, seconds(timeout, "--timeout")?, &stop)
        }
    }
}
