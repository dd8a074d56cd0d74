//! The replay sensor on a folder holding one arbitrary image file, as PNG or as JPEG (the
//! first byte chooses the name; the decoder is chosen by the file's signature): opened, started
//! and read. Errors are fine; a panic is not.
#![no_main]

use fovea_drivers::replay::{ReplayPacing, ReplaySettings, ReplaySource};
use fovea_drivers::soft::{FrameSource, FrameStore};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&choice, bytes)) = data.split_first() else { return };
    let dir = std::env::temp_dir().join(format!("fovea-fuzz-images-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    if std::fs::create_dir_all(&dir).is_err() {
        return;
    }
    let name = if choice & 1 == 0 { "0000.png" } else { "0000.jpg" };
    if std::fs::write(dir.join(name), bytes).is_err() {
        return;
    }
    let settings = ReplaySettings {
        path: dir,
        fps: Some(30.0),
        pacing: ReplayPacing::LockStep,
        looping: false,
    };
    let Ok(mut source) = ReplaySource::open(settings) else { return };
    let mut store = FrameStore::new(fovea_drivers::PixelFormat::Rgb24);
    if source.start().is_ok() {
        let _ = source.capture(&mut store);
    }
});
