//! A private iceoryx2 domain for one test or bench run (root path in a temporary folder, a
//! prefix unique to it), shared by `tests/roundtrip.rs` and `benches/loan.rs` through `#[path]`.

use fovea_shm::ShmConfig;

/// A private iceoryx2 domain; its files in /dev/shm are removed on drop.
pub struct Domain {
    _dir: tempfile::TempDir,
    prefix: String,
}

impl Drop for Domain {
    fn drop(&mut self) {
        if let Ok(entries) = std::fs::read_dir("/dev/shm") {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&self.prefix) {
                    std::fs::remove_file(e.path()).ok();
                }
            }
        }
    }
}

/// A new private domain and the configuration that selects it (panics when the temporary
/// folder cannot be made: a test or bench cannot run without it).
#[allow(clippy::unwrap_used)]
pub fn isolated() -> (Domain, ShmConfig) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("iceoryx2.toml");
    let tag = dir.path().file_name().unwrap().to_string_lossy().replace('.', "");
    let prefix = format!("t{tag}_");
    std::fs::write(
        &path,
        format!("[global]\nroot-path = \"{}/\"\nprefix = \"{prefix}\"\n", dir.path().display()),
    )
    .unwrap();
    (Domain { _dir: dir, prefix }, ShmConfig::from_file(path))
}
