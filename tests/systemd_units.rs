//! The systemd and udev files: `systemd-analyze verify` on the unit (any warning fails), the
//! sysusers.d and tmpfiles.d files applied to a scratch root by systemd's own tools, and the
//! udev rule checked for shape and for the protocol's default ids.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::{Path, PathBuf};
use std::process::Command;

use fovea_system_tests::bin;

fn systemd_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../systemd")
}

fn tool(name: &str) -> PathBuf {
    for dir in ["/usr/bin", "/bin", "/usr/sbin"] {
        let p = Path::new(dir).join(name);
        if p.is_file() {
            return p;
        }
    }
    panic!("{name} not found: install Debian's `systemd` package (the README's test command does)");
}

/// The unit `name` (`fovead.service`) with its `/usr/bin/<binary>` pointed at the freshly built
/// one (systemd-analyze insists that ExecStart= binaries exist), in `dir`; and its text.
fn local_unit(dir: &Path, name: &str, binary: &str) -> (PathBuf, String) {
    let unit = std::fs::read_to_string(systemd_dir().join(name)).unwrap();
    let installed = format!("/usr/bin/{binary}");
    assert!(unit.contains(&format!("ExecStart={installed} ")), "ExecStart must name {installed}");
    let path = dir.join(name);
    std::fs::write(&path, unit.replace(&installed, bin(binary).to_str().unwrap())).unwrap();
    (path, unit)
}

/// `systemd-analyze verify`: fails on an error or any warning.
fn verify(path: &Path) {
    let out = Command::new(tool("systemd-analyze")).arg("verify").arg(path).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "systemd-analyze verify failed:\n{stderr}");
    assert!(stderr.trim().is_empty(), "systemd-analyze verify warned:\n{stderr}");
}

/// `systemd-analyze security` offline (no systemd needed): fails above an exposure of 2.0.
fn assert_exposure_low(path: &Path) {
    let out = Command::new(tool("systemd-analyze"))
        .args(["security", "--offline=yes", "--threshold=20", "--no-pager"])
        .arg(path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let overall =
        text.lines().find(|l| l.contains("Overall exposure level")).unwrap_or_else(|| {
            panic!("no overall exposure in:\n{text}{}", String::from_utf8_lossy(&out.stderr))
        });
    println!("{overall}");
    assert!(out.status.success(), "exposure above 2.0: {overall}");
}

#[test]
fn unit_passes_systemd_analyze_verify() {
    let dir = tempfile::tempdir().unwrap();
    let (path, unit) = local_unit(dir.path(), "fovead.service", "fovead");
    verify(&path);

    for needed in [
        "Type=notify",
        "WatchdogSec=",
        "Restart=on-failure",
        // fovead exits 2 for a bad configuration or model: no restart loop on it.
        "RestartPreventExitStatus=2",
        "User=fovea",
        "RemoveIPC=no",
        "DeviceAllow=char-usb_device rw",
        "DeviceAllow=char-video4linux rw",
        "ReadWritePaths=/run/fovea",
        // The private /dev/shm that other local users cannot reach (tests/other_user.rs).
        "BindPaths=/run/fovea/shm:/dev/shm",
    ] {
        assert!(unit.lines().any(|l| l.starts_with(needed)), "fovead.service lacks {needed}");
    }
    for forbidden in ["DynamicUser=yes", "PrivateDevices=yes", "RemoveIPC=yes", "PrivateIPC=yes"] {
        assert!(!unit.contains(forbidden), "{forbidden} would break shared memory or devices");
    }
}

/// `systemd-analyze security` on the unit file (offline: no systemd needed): the overall
/// exposure stays at most 2.0 ("OK"); 1.6 when measured.
#[test]
fn unit_exposure_is_low() {
    let dir = tempfile::tempdir().unwrap();
    assert_exposure_low(&local_unit(dir.path(), "fovead.service", "fovead").0);
}

#[test]
fn sysusers_and_tmpfiles_apply_to_a_scratch_root() {
    let root = tempfile::tempdir().unwrap();
    let r = root.path();
    std::fs::create_dir_all(r.join("etc")).unwrap();
    std::fs::write(r.join("etc/group"), "video:x:44:\n").unwrap();
    for (src, dest) in
        [("fovea.sysusers", "usr/lib/sysusers.d"), ("fovea.tmpfiles", "usr/lib/tmpfiles.d")]
    {
        std::fs::create_dir_all(r.join(dest)).unwrap();
        std::fs::copy(systemd_dir().join(src), r.join(dest).join("fovea.conf")).unwrap();
    }
    let out = Command::new(tool("systemd-sysusers"))
        .arg(format!("--root={}", r.display()))
        .arg("fovea.conf")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let passwd = std::fs::read_to_string(r.join("etc/passwd")).unwrap();
    let group = std::fs::read_to_string(r.join("etc/group")).unwrap();
    assert!(
        passwd.lines().any(|l| l.starts_with("fovea:x:") && l.contains(":/var/lib/fovea:")),
        "{passwd}"
    );
    assert!(group.lines().any(|l| l.starts_with("video:x:44:") && l.ends_with("fovea")), "{group}");

    let out = Command::new(tool("systemd-tmpfiles"))
        .arg(format!("--root={}", r.display()))
        .arg("--create")
        .arg("fovea.conf")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    use std::os::unix::fs::PermissionsExt as _;
    let mode = |p: &str| std::fs::metadata(r.join(p)).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode("run/fovea"), 0o750);
    assert_eq!(mode("run/fovea/iceoryx2"), 0o700);
    assert_eq!(mode("run/fovea/shm"), 0o700, "the private /dev/shm is the daemon user's alone");

    // The shipped iceoryx2 config uses exactly that folder.
    let iox = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/iceoryx2.toml"),
    )
    .unwrap();
    assert!(iox.contains("root-path = \"/run/fovea/iceoryx2/\""), "{iox}");
}

/// The bridge's unit: verified like the daemon's, the same private /dev/shm and user, and an
/// exposure of at most 2.0 with the network open.
#[test]
fn the_bridge_unit_verifies_and_shares_the_daemons_memory() {
    let dir = tempfile::tempdir().unwrap();
    let (path, unit) = local_unit(dir.path(), "fovea-bridge.service", "fovea-bridge");
    verify(&path);
    let daemon = std::fs::read_to_string(systemd_dir().join("fovead.service")).unwrap();
    let line = |text: &str, key: &str| {
        text.lines().find(|l| l.starts_with(key)).map(str::to_owned).unwrap_or_default()
    };
    for key in ["BindPaths=", "User=", "Group=", "UMask=", "ReadWritePaths="] {
        assert_eq!(line(&unit, key), line(&daemon, key), "bridge and daemon differ in {key}");
    }
    assert_exposure_low(&path);
}

#[test]
fn the_client_drop_in_joins_the_daemons_private_shared_memory() {
    let unit = std::fs::read_to_string(systemd_dir().join("fovead.service")).unwrap();
    let drop_in = std::fs::read_to_string(systemd_dir().join("fovea-client.conf")).unwrap();
    let line = |text: &str, key: &str| {
        text.lines().find(|l| l.starts_with(key)).map(str::to_owned).unwrap_or_default()
    };
    for key in ["BindPaths=", "User=", "Group="] {
        assert!(!line(&unit, key).is_empty(), "fovead.service lacks {key}");
        assert_eq!(line(&unit, key), line(&drop_in, key), "client and daemon differ in {key}");
    }
}

#[test]
fn udev_rule_matches_the_protocol_ids() {
    let rules = std::fs::read_to_string(systemd_dir().join("70-fovea.rules")).unwrap();
    let vid = format!("{:04x}", fovea_drivers::usb::protocol::DEFAULT_VID);
    let pid = format!("{:04x}", fovea_drivers::usb::protocol::DEFAULT_PID);
    let mut matched = false;
    for line in rules.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')) {
        // Every clause is KEY op "value" with a known operator.
        for clause in line.split(", ") {
            let ok = ["==", "!=", "+=", ":=", "="].iter().any(|op| {
                clause
                    .split_once(op)
                    .is_some_and(|(k, v)| !k.is_empty() && v.starts_with('"') && v.ends_with('"'))
            });
            assert!(ok, "malformed udev clause {clause:?} in {line:?}");
        }
        if line.contains(&format!("ATTR{{idVendor}}==\"{vid}\""))
            && line.contains(&format!("ATTR{{idProduct}}==\"{pid}\""))
        {
            assert!(line.contains("GROUP=\"fovea\"") && line.contains("MODE=\"0660\""), "{line}");
            matched = true;
        }
    }
    assert!(matched, "no rule for {vid}:{pid}");
    // The emulated machine's gadget enumerates with these ids, so the rule covers it too.
    let lib = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("emulated/lib-fovea.sh"),
    )
    .unwrap();
    assert!(
        lib.contains(&format!("gadget_create {vid} {pid} ")),
        "lib-fovea.sh must create the gadget as {vid}:{pid}"
    );
}
