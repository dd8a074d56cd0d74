//! The capture path's own CPU time per frame against frame size, without a renderer
//! (issue 17, item 1):
//!
//! ```sh
//! cargo bench -p fovea_shm --bench loan                       # 64K,1M,6M,24M,36M, 200 frames
//! cargo bench -p fovea_shm --bench loan -- --sizes 1M,36M --frames 100
//! ```
//!
//! What the daemon's capture thread does per frame, through the same calls: loan a sample of
//! the frame service (`FramePublisher::loan`), let the "driver" write every byte (here one
//! `copy_from_slice` of a frame prepared beforehand, the cheapest write a driver can do),
//! fill the header, send and notify. A subscriber in another thread receives every frame, as
//! a client would. Each step is timed on the publishing thread's CPU clock
//! (CLOCK_THREAD_CPUTIME_ID: user and kernel time, page faults included).
//!
//! Two loans side by side in one run, frame by frame alternating: `uninit`, fovea's loan
//! (no zero-fill), and `zeroed`, the same loan followed by a full `fill(0)`, which is what
//! iceoryx2's `loan_slice` does before it hands a sample out (the daemon's loan until
//! issue 17). The daemon's own cost is loan + send: it should not grow with the frame, while
//! the write does (that is the pixels the driver writes).
//!
//! Two controls say where a size-dependent part of loan + send comes from: `warm`, an
//! unwritten loan sent right after another (the calls alone, their data in the caches), and
//! `after private write`, an unwritten loan sent after as many bytes were written to private
//! memory that neither iceoryx2 nor the kernel's shared-memory code touches. When the second
//! matches the written frame's own cost and the first stays flat, the growth is the write's
//! eviction of caches and TLB entries, paid by whatever runs next, not the transport.

use std::error::Error;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use fovea_shm::{CameraName, Qos, Shm, ShmConfig, Topic};

#[path = "../tests/support/domain.rs"]
mod domain;

type Res<T> = Result<T, Box<dyn Error + Send + Sync>>;

/// CPU time of the calling thread (user and kernel, page faults included), ns.
fn thread_cpu_ns() -> u64 {
    let ts = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn monotonic_ns() -> u64 {
    let ts = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

struct Args {
    /// Frame sizes in bytes (36 MiB is the 200 MP profile's 4096x3072 RGB frame, 37.7 MB).
    sizes: Vec<usize>,
    /// Measured frames per size and loan kind.
    frames: usize,
    /// Unmeasured frames first (every sample of the pool touched once).
    warmup: usize,
}

const USAGE: &str = "usage: loan [--sizes 64K,1M,6M,24M,36M] [--frames 200] [--warmup 20]";

fn parse_size(s: &str) -> Res<usize> {
    let s = s.trim();
    let (num, mult) = match s.chars().last() {
        Some('K' | 'k') => (&s[..s.len() - 1], 1024),
        Some('M' | 'm') => (&s[..s.len() - 1], 1024 * 1024),
        _ => (s, 1),
    };
    let n: usize = num.parse().map_err(|e| format!("bad size {s:?}: {e}"))?;
    if n == 0 {
        return Err(format!("size must be positive: {s:?}").into());
    }
    Ok(n * mult)
}

fn parse_args() -> Res<Args> {
    let mut a = Args { sizes: Vec::new(), frames: 200, warmup: 20 };
    let mut sizes = "64K,1M,6M,24M,36M".to_owned();
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{arg} needs a value\n{USAGE}"));
        match arg.as_str() {
            "--sizes" => sizes = value()?,
            "--frames" => a.frames = value()?.parse()?,
            "--warmup" => a.warmup = value()?.parse()?,
            // What cargo bench passes to every bench binary.
            "--bench" => {}
            "-h" | "--help" => return Err(USAGE.into()),
            other => return Err(format!("unknown argument {other:?}\n{USAGE}").into()),
        }
    }
    a.sizes = sizes.split(',').map(parse_size).collect::<Res<_>>()?;
    if a.frames == 0 {
        return Err("--frames must be at least 1".into());
    }
    Ok(a)
}

#[derive(Default)]
struct Times {
    loan: Vec<u64>,
    write: Vec<u64>,
    send: Vec<u64>,
}

fn median(v: &mut [u64]) -> f64 {
    v.sort_unstable();
    if v.is_empty() { 0.0 } else { v[v.len() / 2] as f64 / 1000.0 }
}

/// The kinds of frame measured, in turn.
const UNINIT: usize = 0;
const ZEROED: usize = 1;
const UNWRITTEN: usize = 2;
const WARM: usize = 3;
const AFTER_PRIVATE: usize = 4;
const KINDS: usize = 5;

fn run_size(shm_config: &ShmConfig, size: usize, args: &Args) -> Res<[Times; KINDS]> {
    let shm = Shm::new("bench_loan_tx", shm_config)?;
    let camera = CameraName::new(&format!("loan{size}"))?;
    let publisher = shm.frame_publisher(&camera, Topic::Roi, Qos::frames(1), size)?;
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let receiver = {
        let (stop, camera, shm_config) = (stop.clone(), camera.clone(), shm_config.clone());
        std::thread::spawn(move || -> Res<u64> {
            let shm = Shm::new("bench_loan_rx", &shm_config)?;
            let sub = shm.frame_subscriber(&camera, Topic::Roi)?;
            ready_tx.send(()).ok();
            let mut n = 0;
            while !stop.load(Ordering::Relaxed) {
                if let Some(f) = sub.next(Duration::from_millis(20))? {
                    std::hint::black_box(f.header().sequence);
                    n += 1;
                }
            }
            Ok(n)
        })
    };
    ready_rx.recv_timeout(Duration::from_secs(10)).map_err(|_| "the receiver did not start")?;
    publisher.update_connections()?;
    let source: Vec<u8> = (0..size).map(|i| (i * 7 + i / 4096) as u8).collect();
    let mut private = vec![0u8; size];
    let mut times: [Times; KINDS] = Default::default();
    let mut frame = 0u64;
    let mut send_one = |write: bool, zero: bool, times: Option<&mut Times>| -> Res<()> {
        let t0 = thread_cpu_ns();
        let mut loan = publisher.loan(size)?;
        if zero {
            loan.payload_mut().fill(0);
        }
        let t1 = thread_cpu_ns();
        if write {
            loan.payload_mut().copy_from_slice(&source);
        }
        let t2 = thread_cpu_ns();
        let h = loan.header_mut();
        h.sequence = frame;
        frame += 1;
        h.publish_timestamp_ns = monotonic_ns();
        loan.send()?;
        let t3 = thread_cpu_ns();
        if let Some(t) = times {
            t.loan.push(t1 - t0);
            t.write.push(t2 - t1);
            t.send.push(t3 - t2);
        }
        Ok(())
    };
    for i in 0..KINDS * (args.warmup + args.frames) {
        let kind = i % KINDS;
        let t = (i >= KINDS * args.warmup).then(|| &mut times[kind]);
        match kind {
            UNINIT => send_one(true, false, t)?,
            ZEROED => send_one(true, true, t)?,
            UNWRITTEN => send_one(false, false, t)?,
            WARM => {
                // The same loan and send twice in a row, nothing written: the second finds
                // iceoryx2's and the kernel's data in the caches.
                send_one(false, false, None)?;
                send_one(false, false, t)?;
            }
            AFTER_PRIVATE => {
                // As many bytes written, but to private memory, then an unwritten loan sent:
                // what the write's eviction of caches and TLB costs the calls after it.
                private.copy_from_slice(&source);
                std::hint::black_box(&mut private);
                send_one(false, false, t)?;
            }
            _ => unreachable!("kind {kind} of {KINDS}"),
        }
        // Paced like a camera (the receiver keeps up), not a tight loop.
        std::thread::sleep(Duration::from_millis(2));
    }
    stop.store(true, Ordering::Relaxed);
    let received = receiver.join().map_err(|_| "the receiver panicked")??;
    if received == 0 {
        return Err("the receiver got no frame".into());
    }
    Ok(times)
}

fn human(bytes: usize) -> String {
    if bytes >= 1 << 20 {
        format!("{:.1} MB", bytes as f64 / 1e6)
    } else {
        format!("{} KiB", bytes / 1024)
    }
}

fn main() -> Res<()> {
    let args = parse_args()?;
    let (_domain, config) = domain::isolated();
    println!(
        "loan: {} frames per size and loan (+{} warm-up), CPU time of the publishing thread, medians in µs",
        args.frames, args.warmup
    );
    println!(
        "{:>9} | {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} | {:>9} | {:>10} | {:>10} | {:>10}",
        "frame",
        "loan",
        "send",
        "own",
        "loan+0",
        "send",
        "own",
        "write",
        "send alone",
        "warm own",
        "own after"
    );
    println!(
        "{:>9} | {:^26} | {:^26} | {:>9} | {:>10} | {:>10} | {:>10}",
        "",
        "uninit (fovea)",
        "zeroed (loan_slice)",
        "(driver)",
        "(unwritten)",
        "(unwritten)",
        "private wr."
    );
    println!("{}", "-".repeat(118));
    for &size in &args.sizes {
        eprintln!("measuring {} ...", human(size));
        let [mut u, mut z, mut n, mut warm, mut after] = run_size(&config, size, &args)?;
        let (ul, us) = (median(&mut u.loan), median(&mut u.send));
        let (zl, zs) = (median(&mut z.loan), median(&mut z.send));
        let (w, ns) = (median(&mut u.write), median(&mut n.send));
        let warm_own = median(&mut warm.loan) + median(&mut warm.send);
        let after_own = median(&mut after.loan) + median(&mut after.send);
        println!(
            "{:>9} | {ul:>8.1} {us:>8.1} {:>8.1} | {zl:>8.1} {zs:>8.1} {:>8.1} | {w:>9.1} | \
             {ns:>10.1} | {warm_own:>10.1} | {after_own:>10.1}",
            human(size),
            ul + us,
            zl + zs,
        );
    }
    println!(
        "own = loan + send: the daemon's per-frame cost besides the driver's write of the pixels;"
    );
    println!(
        "send alone: the send of a loan nobody wrote, the frame after a zero-filled and written one;"
    );
    println!(
        "warm own: loan + send of an unwritten loan right after another (caches and TLB warm);"
    );
    println!(
        "own after private wr.: loan + send of an unwritten loan after as many bytes were written"
    );
    println!("  to private memory (not shared, not iceoryx2's): the write's eviction alone");
    Ok(())
}
