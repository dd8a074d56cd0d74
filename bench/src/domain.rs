//! A private iceoryx2 domain for one bench run: a temporary folder holding the root path and
//! an `iceoryx2.toml` with a prefix unique to the run, so a bench never meets another
//! process's services, and whose files in /dev/shm are removed when it is dropped.

use std::path::PathBuf;

/// The temporary folder (removed on drop) and the config file in it.
pub struct IoxDomain {
    /// Holds the root path; keep it alive for the run.
    pub dir: tempfile::TempDir,
    /// `iceoryx2.toml` for the daemon and the clients.
    pub config: PathBuf,
    /// The service-file prefix (`<stem><tag>_`).
    prefix: String,
}

/// Makes a domain whose prefix starts with `stem`.
pub fn private_domain(stem: &str) -> std::io::Result<IoxDomain> {
    let dir = tempfile::tempdir()?;
    let tag: String = dir
        .path()
        .file_name()
        .unwrap_or_default()
        .to_string_lossy()
        .chars()
        .filter(char::is_ascii_alphanumeric)
        .collect();
    let prefix = format!("{stem}{tag}_");
    let config = dir.path().join("iceoryx2.toml");
    std::fs::create_dir_all(dir.path().join("iox2"))?;
    std::fs::write(
        &config,
        format!(
            "[global]\nroot-path = \"{}/iox2/\"\nprefix = \"{prefix}\"\n",
            dir.path().display()
        ),
    )?;
    Ok(IoxDomain { dir, config, prefix })
}

impl Drop for IoxDomain {
    fn drop(&mut self) {
        // The domain's shared-memory files live in /dev/shm, outside the temporary folder.
        if let Ok(entries) = std::fs::read_dir("/dev/shm") {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&self.prefix) {
                    std::fs::remove_file(e.path()).ok();
                }
            }
        }
    }
}
