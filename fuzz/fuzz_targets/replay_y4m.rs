//! The replay sensor on an arbitrary `.y4m` file: opened, started and read to its end (or its
//! first error) in lock-step. Errors are fine; a panic is not.
#![no_main]

use fovea_drivers::replay::{ReplayPacing, ReplaySettings, ReplaySource};
use fovea_drivers::soft::{FrameSource, FrameStore};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("fovea-fuzz-{}.y4m", std::process::id()));
    if std::fs::write(&path, data).is_err() {
        return;
    }
    let settings =
        ReplaySettings { path, fps: None, pacing: ReplayPacing::LockStep, looping: false };
    let Ok(mut source) = ReplaySource::open(settings) else { return };
    let mut store = FrameStore::new(fovea_drivers::PixelFormat::Rgb24);
    if source.start().is_ok() {
        for _ in 0..8 {
            if source.capture(&mut store).is_err() {
                break;
            }
        }
    }
});
