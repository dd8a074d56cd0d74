//! The daemon's configuration parser and validator on arbitrary text: an error or a
//! configuration, never a panic; a valid one must also give its summary.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    // Relative paths resolve into a folder that does not exist: model files are never found.
    if let Ok(c) = fovea_daemon::DaemonConfig::parse(text, "fuzz.toml", Path::new("/nonexistent")) {
        let _ = c.summary();
    }
});
