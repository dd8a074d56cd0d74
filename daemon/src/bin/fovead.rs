//! `fovead`: the fovea edge daemon. See `fovead --help` and `configs/README.md`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Parser;
use fovea_daemon::config::LogFormat;
use fovea_daemon::{DaemonConfig, Shutdown};

/// The system-wide configuration, used when `--config` is not given and the file exists.
const SYSTEM_CONFIG: &str = "/etc/fovea/fovead.toml";

#[derive(Debug, Parser)]
#[command(
    name = "fovead",
    version,
    about = "fovea edge daemon: foveated dual-stream capture over iceoryx2 shared memory"
)]
struct Args {
    /// Configuration file. Default: /etc/fovea/fovead.toml if it exists, else the built-in
    /// defaults (the mock sensor, 1920x1080 at 30 fps, pixel budget 1/8).
    #[arg(short, long, value_name = "FILE")]
    config: Option<PathBuf>,

    /// Validate FILE, print a summary and exit (0: valid, 2: invalid).
    #[arg(long, value_name = "FILE", conflicts_with = "config")]
    check_config: Option<PathBuf>,

    /// Follow the object at X,Y,W,H (sensor pixels) instead of the configured policy: the
    /// track that best overlaps this box becomes the ROI's target (needs a detector).
    #[arg(long, value_name = "X,Y,W,H", value_parser = parse_box)]
    follow: Option<[f64; 4]>,
}

fn parse_box(s: &str) -> Result<[f64; 4], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>().map_err(|e| format!("{p:?}: {e}")))
        .collect::<Result<_, _>>()?;
    <[f64; 4]>::try_from(v).map_err(|v| format!("expected X,Y,W,H, got {} numbers", v.len()))
}

fn main() -> ExitCode {
    let args = Args::parse();
    if let Some(path) = args.check_config {
        // The file, then every model it names, loaded as start-up loads them.
        let checked = DaemonConfig::load(&path)
            .and_then(|cfg| fovea_daemon::check_models(&cfg).map(|models| (cfg, models)));
        return match checked {
            Ok((cfg, models)) => {
                println!("{}: OK: {}", path.display(), cfg.summary());
                for m in models {
                    println!("  {m}");
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("fovead: invalid configuration: {e}");
                ExitCode::from(2)
            }
        };
    }
    let mut config = match args.config.clone().or_else(|| {
        let p = PathBuf::from(SYSTEM_CONFIG);
        p.is_file().then_some(p)
    }) {
        Some(path) => match DaemonConfig::load(&path) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("fovead: invalid configuration: {e}");
                return ExitCode::from(2);
            }
        },
        None => DaemonConfig::defaults(),
    };
    if let Some(initial) = args.follow
        && let Err(e) = config.follow(initial)
    {
        eprintln!("fovead: {e}");
        return ExitCode::from(2);
    }
    init_logging(&config);
    match serve(&config) {
        Ok(()) => {
            tracing::info!("stopped");
            ExitCode::SUCCESS
        }
        // A model the configuration names is missing or wrong: a configuration error, exit 2
        // (the unit's RestartPreventExitStatus=2 then stops systemd restarting it).
        Err(e) => match e
            .downcast_ref::<fovea_daemon::DaemonError>()
            .and_then(|d| d.as_config_error(&config.source))
        {
            Some(bad) => {
                report(&format!("invalid configuration: {bad}"));
                ExitCode::from(2)
            }
            None => {
                report(&format!("{e:#}"));
                ExitCode::FAILURE
            }
        },
    }
}

/// Prints why the daemon stopped, once: through the log when it shows errors (the journal
/// then has it at error priority), on stderr otherwise.
fn report(message: &str) {
    if tracing::enabled!(tracing::Level::ERROR) {
        tracing::error!("{message}");
    } else {
        eprintln!("fovead: {message}");
    }
}

fn serve(config: &DaemonConfig) -> anyhow::Result<()> {
    let shutdown = Shutdown::new();
    for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        // A second signal while stopping exits at once.
        signal_hook::flag::register_conditional_shutdown(signal, 130, shutdown.flag())
            .context("installing signal handlers")?;
        signal_hook::flag::register(signal, shutdown.flag())
            .context("installing signal handlers")?;
    }
    tracing::info!(config = %config.source, "{}", config.summary());
    fovea_daemon::run(config, shutdown)?;
    Ok(())
}

fn init_logging(config: &DaemonConfig) {
    let filter = tracing_subscriber::EnvFilter::try_from_env("FOVEA_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&config.log_level));
    let plain = match config.log_format {
        LogFormat::Plain => true,
        LogFormat::Text => false,
        LogFormat::Auto => std::env::var_os("JOURNAL_STREAM").is_some(),
    };
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    if plain {
        builder.without_time().with_ansi(false).init();
    } else {
        builder.init();
    }
}
