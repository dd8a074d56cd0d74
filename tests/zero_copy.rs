//! Zero-copy regression guard: after warm-up, the daemon (capture, policy, stats threads) and a
//! client receiving both streams make no payload-sized heap allocation per frame.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use fovea_daemon::{DaemonConfig, RecordingNotifier, Shutdown};
use fovea_shm::{CameraName, Shm, Topic};
use fovea_system_tests::Domain;

/// The one place in the tests with `unsafe`: a global allocator that counts.
#[allow(unsafe_code)]
mod counting_allocator {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::sync::atomic::{AtomicU64, Ordering};

    /// Allocations of at least this many bytes are "payload-sized" (the smallest frame here is
    /// 388,800 bytes; a copy of a third of a frame is still caught).
    pub const LARGE: usize = 64 * 1024;

    pub static COUNT: AtomicU64 = AtomicU64::new(0);
    pub static BYTES: AtomicU64 = AtomicU64::new(0);
    pub static LARGE_COUNT: AtomicU64 = AtomicU64::new(0);
    pub static LARGEST: AtomicU64 = AtomicU64::new(0);

    pub struct Counting;

    fn record(size: usize) {
        COUNT.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(size as u64, Ordering::Relaxed);
        LARGEST.fetch_max(size as u64, Ordering::Relaxed);
        if size >= LARGE {
            LARGE_COUNT.fetch_add(1, Ordering::Relaxed);
        }
    }

    // SAFETY: every method forwards to the system allocator with the caller's arguments
    // unchanged; the counters are atomics and never allocate.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            record(layout.size());
            // SAFETY: same contract as ours, forwarded.
            unsafe { System.alloc(layout) }
        }
        unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
            record(layout.size());
            // SAFETY: same contract as ours, forwarded.
            unsafe { System.alloc_zeroed(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: same contract as ours, forwarded.
            unsafe { System.dealloc(ptr, layout) }
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            record(new_size);
            // SAFETY: same contract as ours, forwarded.
            unsafe { System.realloc(ptr, layout, new_size) }
        }
    }
}

#[global_allocator]
static ALLOCATOR: counting_allocator::Counting = counting_allocator::Counting;

fn snapshot() -> (u64, u64, u64) {
    use counting_allocator::*;
    (
        COUNT.load(Ordering::Relaxed),
        BYTES.load(Ordering::Relaxed),
        LARGE_COUNT.load(Ordering::Relaxed),
    )
}

#[test]
fn no_payload_sized_allocation_per_frame_after_warm_up() {
    let domain = Domain::new();
    let text = format!("[services]\niceoryx2-config = \"{}\"\n", domain.iceoryx2_config.display());
    let config = DaemonConfig::parse(&text, "zero_copy.toml", domain.dir.path()).unwrap();
    let sensor = fovea_daemon::open_sensor(&config).unwrap();
    let shutdown = Shutdown::new();
    let stop = shutdown.clone();
    let cfg = config.clone();
    let daemon = std::thread::spawn(move || {
        fovea_daemon::run_with(&cfg, sensor, Box::new(RecordingNotifier::default()), stop)
    });

    let shm = Shm::new("zero_copy_client", &domain.shm_config()).unwrap();
    let camera = CameraName::new("mock0").unwrap();
    let open = |topic| {
        let start = Instant::now();
        loop {
            match shm.frame_subscriber(&camera, topic) {
                Ok(s) => return s,
                Err(_) if start.elapsed() < Duration::from_secs(20) => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                Err(e) => panic!("{e}"),
            }
        }
    };
    let ffov = open(Topic::Ffov);
    let roi = open(Topic::Roi);
    let mut received = 0u64;
    let mut checksum = 0u64;
    let mut receive = |until: u64| {
        let deadline = Instant::now() + Duration::from_secs(30);
        while received < until {
            assert!(Instant::now() < deadline, "frames stopped arriving");
            if let Some(frame) = roi.next(Duration::from_millis(200)).unwrap() {
                // Touch the pixels where they are, in shared memory.
                checksum = checksum
                    .wrapping_add(frame.pixels().iter().step_by(4096).map(|&b| u64::from(b)).sum());
                received += 1;
            }
            while let Some(f) = ffov.try_next().unwrap() {
                checksum = checksum.wrapping_add(u64::from(f.pixels()[0]));
            }
        }
    };

    receive(30); // warm-up: services, segments, connections, first plans
    let (count0, bytes0, large0) = snapshot();
    let frames = 90;
    receive(30 + frames);
    let (count1, bytes1, large1) = snapshot();

    shutdown.request();
    daemon.join().unwrap().unwrap();

    let per_frame_allocs = (count1 - count0) as f64 / frames as f64;
    let per_frame_bytes = (bytes1 - bytes0) as f64 / frames as f64;
    eprintln!(
        "over {frames} frames: {per_frame_allocs:.2} allocations and {per_frame_bytes:.0} bytes per frame, {} of at least {} bytes (checksum {checksum})",
        large1 - large0,
        counting_allocator::LARGE
    );
    assert_eq!(large1 - large0, 0, "payload-sized allocations in the frame path");
    // Far below one frame (388,800 bytes): what remains is per-plan bookkeeping and logging.
    assert!(per_frame_bytes < 4096.0, "{per_frame_bytes} bytes allocated per frame");
}
