//! `fovea-bench-transport`: publish→receive latency between two processes, through iceoryx2
//! shared memory (fovea's frame services) and through a Unix-domain stream socket (a copying
//! transport), for the same payload sizes, side by side in one run.
//!
//! Method. The parent publishes; a child process (this binary again) receives. For each
//! payload size both transports run the same number of frames. The sender writes the payload
//! first, then stamps CLOCK_MONOTONIC and hands the frame over (iceoryx2: send + event notify;
//! socket: `write_all` of an 16-byte header and the payload). The receiver stamps CLOCK_MONOTONIC
//! when the whole frame is available to it (iceoryx2: the sample is received after the event
//! woke it; socket: `read_exact` of the payload into a preallocated buffer returned) and
//! reports the difference on a pipe, which is also the pacing: one frame in flight at a time.
//! The receiver sleeps (event / blocking read), except in one iceoryx2 run per size where it
//! polls on its own core (`next_polling`): the hand-off without the kernel waking a sleeping thread,
//! which is most of the sleeping receiver's latency and all of its tail on a busy VM.
//!
//! iceoryx2 runs twice per size: the payload left unwritten (the loan is not zero-filled
//! either), which is the hand-off alone, and the payload written just before the send, as a
//! driver does: a frame written just before its send evicts the caches that the send and the
//! receiver's wake-up then miss, and that part grows with the frame.
//!
//! The frames are measured in rounds (`--rounds`, default 6) that take every size in turn, so
//! that a drift of the machine's wake-up floor during the run falls on all sizes alike.

use std::io::{BufRead as _, BufReader, Read as _, Write as _};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::Duration;

use anyhow::{Context as _, bail};
use clap::Parser;
use fovea_drivers::clock::monotonic_ns;
use fovea_shm::{CameraName, Qos, Shm, ShmConfig, Topic};

mod domain;

/// What the sender does to each iceoryx2 payload before the send is stamped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Write {
    /// Writes every byte, as a driver does.
    Fill,
    /// Leaves the payload as it is: the hand-off alone.
    None,
}

#[derive(Debug, Parser)]
#[command(
    name = "fovea-bench-transport",
    about = "iceoryx2 vs Unix-socket frame latency between two processes"
)]
struct Args {
    /// Payload sizes (KiB or MiB suffix), comma separated; 36M is a 200 MP profile frame
    /// (4096x3072 RGB, 37.7 MB).
    #[arg(long, default_value = "64K,256K,1M,4M,6M,16M,24M,36M", value_delimiter = ',')]
    sizes: Vec<String>,
    /// Measured frames per size and transport.
    #[arg(long, default_value_t = 300)]
    iterations: usize,
    /// Unmeasured frames at the start of every round.
    #[arg(long, default_value_t = 10)]
    warmup: usize,
    /// Rounds that take the sizes in turn, each measuring iterations / rounds frames of each.
    #[arg(long, default_value_t = 6)]
    rounds: usize,
    /// Internal: run as the receiving child.
    #[arg(long, hide = true)]
    child: Option<String>,
    /// Internal: child endpoint (iceoryx2 config file or socket path).
    #[arg(long, hide = true)]
    endpoint: Option<PathBuf>,
    /// Internal: child payload size.
    #[arg(long, hide = true)]
    size: Option<usize>,
    /// Internal: child frame count.
    #[arg(long, hide = true)]
    count: Option<usize>,
}

fn parse_size(s: &str) -> anyhow::Result<usize> {
    let s = s.trim();
    let (num, mult) = match s.chars().last() {
        Some('K' | 'k') => (&s[..s.len() - 1], 1024),
        Some('M' | 'm') => (&s[..s.len() - 1], 1024 * 1024),
        _ => (s, 1),
    };
    let n: usize = num.parse().with_context(|| format!("bad size {s:?}"))?;
    if n == 0 {
        bail!("size must be positive: {s:?}");
    }
    Ok(n * mult)
}

fn human(bytes: usize) -> String {
    if bytes >= 1024 * 1024 && bytes.is_multiple_of(1024 * 1024) {
        format!("{} MiB", bytes / (1024 * 1024))
    } else if bytes.is_multiple_of(1024) {
        format!("{} KiB", bytes / 1024)
    } else {
        format!("{bytes} B")
    }
}

fn camera_for(size: usize) -> anyhow::Result<CameraName> {
    Ok(CameraName::new(&format!("bench{size}"))?)
}

// ------------------------------------------------------------------------------------------
// Children.

/// How the iceoryx2 receiver waits for a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Receive {
    /// Sleeps on the frame event (`FrameSubscriber::next`), as fovea's clients do.
    Sleep,
    /// Polls on its own core (`FrameSubscriber::next_polling`): the hand-off without the
    /// kernel's wake-up of a sleeping thread.
    Poll,
}

/// The next frame of `sub`, waiting as `how` says; an error after 5 s without one.
fn receive(sub: &fovea_shm::FrameSubscriber, how: Receive) -> anyhow::Result<fovea_shm::Frame> {
    let limit = Duration::from_secs(5);
    let frame = match how {
        Receive::Sleep => sub.next(limit)?,
        Receive::Poll => sub.next_polling(limit, limit)?,
    };
    frame.context("iceoryx2 child: no frame within 5 s")
}

fn child_iceoryx2(config: &Path, size: usize, count: usize, how: Receive) -> anyhow::Result<()> {
    let shm = Shm::new("bench_rx", &ShmConfig::from_file(config))?;
    let sub = shm.frame_subscriber(&camera_for(size)?, Topic::Roi)?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready")?;
    out.flush()?;
    for _ in 0..count {
        let frame = receive(&sub, how)?;

        let t1 = monotonic_ns();
        let (h, px) = frame.parts();
        if px.len() != size {
            bail!("iceoryx2 child: got {} bytes, expected {size}", px.len());
        }
        writeln!(out, "{}", t1.saturating_sub(h.publish_timestamp_ns))?;
        out.flush()?;
    }
    Ok(())
}

fn child_socket(path: &Path, size: usize, count: usize) -> anyhow::Result<()> {
    let mut stream =
        UnixStream::connect(path).with_context(|| format!("connecting {}", path.display()))?;
    let mut buf = vec![0u8; size];
    let mut header = [0u8; 16];
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready")?;
    out.flush()?;
    for _ in 0..count {
        stream.read_exact(&mut header)?;
        let t0 = u64::from_le_bytes(header[..8].try_into()?);
        let len = u64::from_le_bytes(header[8..].try_into()?) as usize;
        if len != size {
            bail!("socket child: frame of {len} bytes, expected {size}");
        }
        stream.read_exact(&mut buf)?;
        let t1 = monotonic_ns();
        writeln!(out, "{}", t1.saturating_sub(t0))?;
        out.flush()?;
    }
    Ok(())
}

// ------------------------------------------------------------------------------------------
// Parent.

struct ChildProc {
    child: Child,
    lines: std::io::Lines<BufReader<ChildStdout>>,
}

impl ChildProc {
    fn spawn(kind: &str, endpoint: &Path, size: usize, count: usize) -> anyhow::Result<Self> {
        let mut child = Command::new(std::env::current_exe()?)
            .args(["--child", kind, "--size", &size.to_string(), "--count", &count.to_string()])
            .arg("--endpoint")
            .arg(endpoint)
            .stdout(Stdio::piped())
            .spawn()
            .context("spawning the receiver")?;
        let stdout = child.stdout.take().context("receiver stdout")?;
        Ok(Self { child, lines: BufReader::new(stdout).lines() })
    }

    fn line(&mut self) -> anyhow::Result<String> {
        match self.lines.next() {
            Some(l) => Ok(l?),
            None => bail!("the receiver exited early ({:?})", self.child.try_wait()?),
        }
    }

    fn latency(&mut self) -> anyhow::Result<u64> {
        let l = self.line()?;
        l.trim().parse().with_context(|| format!("receiver said {l:?}"))
    }

    fn finish(mut self) -> anyhow::Result<()> {
        let status = self.child.wait()?;
        if !status.success() {
            bail!("receiver failed: {status}");
        }
        Ok(())
    }
}

fn run_iceoryx2(
    config: &Path,
    size: usize,
    warmup: usize,
    iterations: usize,
    (write, how): (Write, Receive),
) -> anyhow::Result<Vec<u64>> {
    let shm = Shm::new("bench_tx", &ShmConfig::from_file(config))?;
    let publisher = shm.frame_publisher(&camera_for(size)?, Topic::Roi, Qos::frames(1), size)?;
    let kind = if how == Receive::Poll { "iceoryx2-poll" } else { "iceoryx2" };
    let mut child = ChildProc::spawn(kind, config, size, warmup + iterations)?;
    if child.line()? != "ready" {
        bail!("iceoryx2 receiver did not start");
    }
    publisher.update_connections()?;
    let mut out = Vec::with_capacity(iterations);
    for i in 0..warmup + iterations {
        let mut loan = publisher.loan(size)?;
        if write == Write::Fill {
            loan.payload_mut().fill(i as u8);
        }
        loan.header_mut().sequence = i as u64;
        loan.header_mut().publish_timestamp_ns = monotonic_ns();
        loan.send()?;
        let lat = child.latency()?;
        if i >= warmup {
            out.push(lat);
        }
    }
    child.finish()?;
    Ok(out)
}

fn run_socket(
    dir: &Path,
    size: usize,
    warmup: usize,
    iterations: usize,
) -> anyhow::Result<Vec<u64>> {
    let path = dir.join(format!("bench{size}.sock"));
    let listener =
        UnixListener::bind(&path).with_context(|| format!("binding {}", path.display()))?;
    let mut child = ChildProc::spawn("socket", &path, size, warmup + iterations)?;
    let (mut stream, _) = listener.accept()?;
    if child.line()? != "ready" {
        bail!("socket receiver did not start");
    }
    let mut payload = vec![0u8; size];
    let mut out = Vec::with_capacity(iterations);
    for i in 0..warmup + iterations {
        payload.fill(i as u8);
        let t0 = monotonic_ns();
        let mut header = [0u8; 16];
        header[..8].copy_from_slice(&t0.to_le_bytes());
        header[8..].copy_from_slice(&(size as u64).to_le_bytes());
        stream.write_all(&header)?;
        stream.write_all(&payload)?;
        let lat = child.latency()?;
        if i >= warmup {
            out.push(lat);
        }
    }
    child.finish()?;
    std::fs::remove_file(&path).ok();
    Ok(out)
}

/// Latencies (ns) of one size: hand-off, hand-off to a polling receiver, after write, socket.
type Latencies = (Vec<u64>, Vec<u64>, Vec<u64>, Vec<u64>);

fn pct(v: &mut [u64], p: f64) -> f64 {
    v.sort_unstable();
    let i = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[i] as f64 / 1000.0
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if let Some(kind) = &args.child {
        let endpoint = args.endpoint.as_deref().context("--endpoint")?;
        let size = args.size.context("--size")?;
        let count = args.count.context("--count")?;
        return match kind.as_str() {
            "iceoryx2" => child_iceoryx2(endpoint, size, count, Receive::Sleep),
            "iceoryx2-poll" => child_iceoryx2(endpoint, size, count, Receive::Poll),
            "socket" => child_socket(endpoint, size, count),
            other => bail!("unknown child kind {other}"),
        };
    }
    if args.iterations == 0 {
        bail!("--iterations must be at least 1");
    }
    let sizes = args.sizes.iter().map(|s| parse_size(s)).collect::<anyhow::Result<Vec<_>>>()?;
    let domain = domain::private_domain("fb")?;
    let (dir, config) = (&domain.dir, &domain.config);
    println!(
        "fovea-bench-transport: {} frames per size and transport in {} rounds taking the sizes in turn (+{} warm-up each), one in flight; latencies in µs",
        args.iterations,
        args.rounds.clamp(1, args.iterations),
        args.warmup
    );
    println!(
        "{:>8} | {:>10} {:>10} | {:>10} {:>10} | {:>10} {:>10} | {:>10} {:>10} | {:>9} {:>9}",
        "payload", "hand-off", "", "polled", "", "after write", "", "socket", "", "ratio", ""
    );
    println!(
        "{:>8} | {:>10} {:>10} | {:>10} {:>10} | {:>10} {:>10} | {:>10} {:>10} | {:>9} {:>9}",
        "", "p50", "p99", "p50", "p99", "p50", "p99", "p50", "p99", "p50", "p99"
    );
    println!("{}", "-".repeat(130));
    // The frames of each size are measured in rounds that take the sizes in turn, so that the
    // machine's drifting wake-up floor is spread over all sizes instead of looking like a
    // size effect (each round: its own processes, its own warm-up).
    let rounds = args.rounds.clamp(1, args.iterations);
    let mut results: Vec<anyhow::Result<Latencies>> =
        sizes.iter().map(|_| Ok((Vec::new(), Vec::new(), Vec::new(), Vec::new()))).collect();
    for round in 0..rounds {
        let n = args.iterations / rounds + usize::from(round < args.iterations % rounds);
        for (&size, result) in sizes.iter().zip(results.iter_mut()) {
            let Ok((a, p, w, b)) = result else { continue };
            eprintln!("round {}/{rounds}: measuring {} ...", round + 1, human(size));
            let iceoryx2 = |mode| run_iceoryx2(config, size, args.warmup, n, mode);
            let step = iceoryx2((Write::None, Receive::Sleep)).and_then(|x| {
                let polled = iceoryx2((Write::None, Receive::Poll))?;
                let y = iceoryx2((Write::Fill, Receive::Sleep))?;
                Ok((x, polled, y, run_socket(dir.path(), size, args.warmup, n)?))
            });
            match step {
                Ok((x, q, y, z)) => {
                    a.extend(x);
                    p.extend(q);
                    w.extend(y);
                    b.extend(z);
                }
                Err(e) => *result = Err(e),
            }
        }
    }
    let mut failures = Vec::new();
    for (size, result) in sizes.into_iter().zip(results) {
        match result {
            Ok((mut a, mut p, mut w, mut b)) => {
                let (a50, a99, b50, b99) =
                    (pct(&mut a, 0.5), pct(&mut a, 0.99), pct(&mut b, 0.5), pct(&mut b, 0.99));
                let (p50, p99) = (pct(&mut p, 0.5), pct(&mut p, 0.99));
                let (w50, w99) = (pct(&mut w, 0.5), pct(&mut w, 0.99));
                println!(
                    "{:>8} | {a50:>10.1} {a99:>10.1} | {p50:>10.1} {p99:>10.1} | {w50:>10.1} {w99:>10.1} | {b50:>10.1} {b99:>10.1} | {:>8.1}x {:>8.1}x",
                    human(size),
                    b50 / a50,
                    b99 / a99
                );
            }
            Err(e) => {
                println!("{:>8} | failed: {e:#}", human(size));
                failures.push(size);
            }
        }
    }
    println!(
        "hand-off: iceoryx2 with the payload unwritten, the receiver sleeping on the frame event; polled: the same, the receiver polling (next_polling: no kernel wake-up); after write: every byte written just before the send, the receiver sleeping"
    );
    println!(
        "ratio = socket latency / iceoryx2 hand-off latency (higher: shared memory is faster)"
    );
    drop(domain); // removes the domain's files in /dev/shm
    if !failures.is_empty() {
        bail!("{} sizes failed", failures.len());
    }
    Ok(())
}
