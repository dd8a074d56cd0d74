//! Who owns the files of an iceoryx2 domain: when a node cannot be created, the reason is
//! often another local user's file under the domain's names (iceoryx2 0.10 creates its
//! node-counter file `/dev/shm/<prefix>…_node.0_10_0.global_mgmt` world-writable, with a name
//! that depends only on the prefix, so anyone can pre-create or overwrite it). This module
//! finds such files and says what to do; it changes nothing.

use std::os::unix::fs::MetadataExt as _;
use std::path::{Path, PathBuf};

/// Where POSIX shared memory lives on Linux (glibc's `shm_open`).
pub const SHM_DIR: &str = "/dev/shm";

/// Whether every local user may create files in `dir` (the machine's `/dev/shm` is `1777`;
/// the private one systemd binds over it for fovead is `0700`).
pub fn writable_by_everyone(dir: &Path) -> bool {
    std::fs::metadata(dir).is_ok_and(|m| m.mode() & 0o002 != 0)
}

/// A file of the domain that this process's user does not own, or that every user may write.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Suspect {
    /// The file.
    pub path: PathBuf,
    /// Its owner's uid (`None`: this user may not even look at it: a folder above it is
    /// closed to this user).
    pub uid: Option<u32>,
    /// Its mode bits (`0o777` part).
    pub mode: u32,
}

/// The uid this process runs as (the owner of `/proc/self`).
pub fn current_uid() -> Option<u32> {
    std::fs::metadata("/proc/self").ok().map(|m| m.uid())
}

/// The login name of `uid` from `/etc/passwd`, if it has one.
pub fn user_name(uid: u32) -> Option<String> {
    let passwd = std::fs::read_to_string("/etc/passwd").ok()?;
    passwd.lines().find_map(|l| {
        let mut f = l.split(':');
        let name = f.next()?;
        let id: u32 = f.nth(1)?.parse().ok()?;
        (id == uid).then(|| name.to_owned())
    })
}

fn describe_user(uid: u32) -> String {
    match user_name(uid) {
        Some(n) => format!("user `{n}` (uid {uid})"),
        None => format!("uid {uid}"),
    }
}

/// Files in `shm_dir` whose names start with `prefix`, and the root path itself, that belong
/// to another user than `uid` (or that this user may not look at); with `counter_too`, also
/// the domain's node-counter file when every user can write it.
pub fn suspects(
    shm_dir: &Path,
    prefix: &str,
    root_path: &Path,
    uid: u32,
    counter_too: bool,
) -> Vec<Suspect> {
    let mut out = Vec::new();
    let mut check = |path: PathBuf, counter: bool| match std::fs::symlink_metadata(&path) {
        Ok(m) => {
            let mode = m.mode() & 0o777;
            if m.uid() != uid || (counter && counter_too && mode & 0o002 != 0) {
                out.push(Suspect { path, uid: Some(m.uid()), mode });
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => {
            out.push(Suspect { path, uid: None, mode: 0 });
        }
        Err(_) => {}
    };
    if let Ok(entries) = std::fs::read_dir(shm_dir) {
        let mut names: Vec<_> = entries
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| !prefix.is_empty() && n.starts_with(prefix))
            .collect();
        names.sort();
        for n in names {
            let counter = n.ends_with(".global_mgmt");
            check(shm_dir.join(&n), counter);
        }
    }
    check(root_path.to_path_buf(), false);
    out
}

/// What to tell the operator about `suspects` (empty when there is nothing to say).
pub fn advice(suspects: &[Suspect], uid: u32) -> String {
    let mut lines = Vec::new();
    for s in suspects {
        let Some(owner_uid) = s.uid else {
            lines.push(format!(
                "{} is closed to this process's {} (a folder above it belongs to another user): iceoryx2 0.10 lets only the domain's owner in, so run this as the user that owns that folder",
                s.path.display(),
                describe_user(uid)
            ));
            continue;
        };
        let owner = describe_user(owner_uid);
        if owner_uid != uid {
            lines.push(format!(
                "{} belongs to {owner}, not to this process's {}: either this process runs as the wrong user (iceoryx2 0.10 lets only the domain's owner in: run it as {owner}), or {owner} made a file under this domain's names, which stops every fovea process that uses them",
                s.path.display(),
                describe_user(uid)
            ));
        } else {
            lines.push(format!(
                "{} (iceoryx2's node counter) is writable by every user (mode {:04o}): if another user overwrote it, it stops every node creation",
                s.path.display(),
                s.mode
            ));
        }
    }
    if lines.is_empty() {
        return String::new();
    }
    if suspects.iter().all(|s| s.uid.is_none()) {
        return lines.join("; ");
    }
    format!(
        "{}. What to do about a file another user made: stop fovead and its clients, remove it as root (`rm` the path above), and run fovead under systemd (systemd/fovead.service gives the daemon a private /dev/shm that other users cannot reach; its clients join it: systemd/README.md), or give this domain a prefix and root path of its own in the iceoryx2 config",
        lines.join("; ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt as _;

    #[test]
    fn foreign_files_and_a_world_writable_counter_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let shm = dir.path().join("shm");
        let root = dir.path().join("root");
        std::fs::create_dir_all(&shm).unwrap();
        std::fs::create_dir_all(&root).unwrap();
        let counter = shm.join("dom_abc_node.0_10_0.global_mgmt");
        std::fs::write(&counter, b"x").unwrap();
        std::fs::set_permissions(&counter, std::fs::Permissions::from_mode(0o666)).unwrap();
        std::fs::write(shm.join("dom_other"), b"x").unwrap();
        std::fs::write(shm.join("unrelated"), b"x").unwrap();
        let me = current_uid().unwrap();
        // As its owner: nothing, unless node ids ran out; then the world-writable counter.
        assert!(suspects(&shm, "dom_", &root, me, false).is_empty());
        let s = suspects(&shm, "dom_", &root, me, true);
        assert_eq!(s.len(), 1, "{s:?}");
        assert_eq!((s[0].path.as_path(), s[0].mode), (counter.as_path(), 0o666));
        assert!(advice(&s, me).contains("writable by every user"));
        // Seen from another uid: every file of the domain and the root path belong to
        // someone else.
        let other = me + 4242;
        let s = suspects(&shm, "dom_", &root, other, false);
        assert_eq!(s.len(), 3, "{s:?}");
        let text = advice(&s, other);
        assert!(text.contains("wrong user") && text.contains("What to do"), "{text}");
        assert!(text.contains(&counter.display().to_string()));
        assert!(advice(&[], me).is_empty());
        let closed = Suspect { path: root.clone(), uid: None, mode: 0 };
        let text = advice(&[closed], me);
        assert!(text.contains("closed to this process") && !text.contains("rm"), "{text}");
    }
}
