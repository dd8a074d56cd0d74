//! A second local user against the daemon (issue 15, item 1). Two Unix users are created:
//! `fovea-svc` runs fovead and its client the way `systemd/fovead.service` does (the unit's
//! `BindPaths=` private `/dev/shm`, a root path in a `0750` folder of its own), and
//! `fovea-probe` attacks: it squats every shared-memory name the daemon uses (the node counter
//! first) in the machine's `/dev/shm`, overwrites what it can, tries to list, read and write
//! the daemon's folders, opens the services with the domain's own iceoryx2 config, and tries
//! to enter the daemon's namespace. fovead must start, restart and serve throughout, and every
//! attempt must fail. Started by hand without the private `/dev/shm`, the squatted counter
//! stops fovead, and its error names the file, its owner and what to do.
//!
//! Needs root (it creates the users, mounts and switches user), as the README's test command
//! runs.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::os::unix::fs::{MetadataExt as _, PermissionsExt as _};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use fovea_system_tests::{Daemon, bin, dir_tag};

const SERVICE_USER: &str = "fovea-svc";
const PROBE_USER: &str = "fovea-probe";

/// A system user that exists for the test (created if missing; removed when the test created
/// it).
struct User {
    name: &'static str,
    uid: u32,
    created: bool,
}

impl User {
    fn ensure(name: &'static str) -> Self {
        let uid = |name| {
            let out = Command::new("id").args(["-u", name]).output().unwrap();
            out.status
                .success()
                .then(|| String::from_utf8_lossy(&out.stdout).trim().parse::<u32>().unwrap())
        };
        if let Some(uid) = uid(name) {
            return Self { name, uid, created: false };
        }
        let out = Command::new("useradd")
            .args(["--system", "--user-group", "--no-create-home", "--home-dir", "/nonexistent"])
            .args(["--shell", "/usr/sbin/nologin", name])
            .output()
            .expect("useradd (Debian's passwd package)");
        assert!(out.status.success(), "useradd {name}: {}", String::from_utf8_lossy(&out.stderr));
        Self { name, uid: uid(name).unwrap(), created: true }
    }

    /// `argv` run as this user (real and effective ids, its own groups only).
    fn command(&self, argv: &[&str]) -> Command {
        let mut c = Command::new("setpriv");
        c.args([&format!("--reuid={}", self.name), &format!("--regid={}", self.name)]);
        c.args(["--init-groups", "--"]).args(argv);
        c
    }
}

impl Drop for User {
    fn drop(&mut self) {
        if self.created {
            Command::new("userdel").arg(self.name).output().ok();
        }
    }
}

fn chown(path: &Path, user: &User, mode: u32) {
    let out = Command::new("chown").arg(format!("{0}:{0}", user.name)).arg(path).output().unwrap();
    assert!(out.status.success());
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

/// The files a systemd install lays out, in a scratch folder: configs readable by all (as
/// under /etc), the runtime folder as tmpfiles.d makes it.
struct Layout {
    dir: tempfile::TempDir,
    prefix: String,
}

impl Layout {
    fn new(service: &User) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let l = Self { prefix: format!("fou{}_", dir_tag(&dir)), dir };
        std::fs::set_permissions(l.dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
        for d in ["etc", "run/fovea/iceoryx2", "run/fovea/shm"] {
            std::fs::create_dir_all(l.path(d)).unwrap();
        }
        std::fs::set_permissions(l.path("run"), std::fs::Permissions::from_mode(0o755)).unwrap();
        // As systemd/fovea.tmpfiles makes them.
        chown(&l.path("run/fovea"), service, 0o750);
        chown(&l.path("run/fovea/iceoryx2"), service, 0o700);
        chown(&l.path("run/fovea/shm"), service, 0o700);
        std::fs::write(
            l.iceoryx2_config(),
            format!(
                "[global]\nroot-path = \"{}/\"\nprefix = \"{}\"\n",
                l.path("run/fovea/iceoryx2").display(),
                l.prefix
            ),
        )
        .unwrap();
        std::fs::write(
            l.daemon_config(),
            format!(
                "[camera]\nname = \"mock0\"\n[stats]\ninterval-ms = 500\n[logging]\nformat = \"plain\"\n[services]\niceoryx2-config = \"{}\"\n",
                l.iceoryx2_config().display()
            ),
        )
        .unwrap();
        for f in [l.iceoryx2_config(), l.daemon_config()] {
            std::fs::set_permissions(f, std::fs::Permissions::from_mode(0o644)).unwrap();
        }
        l
    }

    fn path(&self, p: &str) -> PathBuf {
        self.dir.path().join(p)
    }

    fn iceoryx2_config(&self) -> PathBuf {
        self.path("etc/iceoryx2.toml")
    }

    fn daemon_config(&self) -> PathBuf {
        self.path("etc/fovead.toml")
    }

    /// The private /dev/shm (`/run/fovea/shm` of the unit).
    fn private_shm(&self) -> PathBuf {
        self.path("run/fovea/shm")
    }

    /// fovead as `fovead.service` runs it: in a mount namespace of its own where the unit's
    /// `BindPaths=` source is bound over `/dev/shm`, as the service user.
    fn daemon_as_unit_runs_it(&self, service: &User) -> Daemon {
        let unit = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../systemd/fovead.service"),
        )
        .unwrap();
        let bind = unit.lines().find_map(|l| l.strip_prefix("BindPaths=")).expect("BindPaths=");
        assert_eq!(bind, "/run/fovea/shm:/dev/shm", "the layout below mirrors this line");
        let mut c = Command::new("unshare");
        c.args(["--mount", "--propagation", "private", "--", "sh", "-c"]);
        c.arg(r#"mount --bind "$1" /dev/shm && shift && exec "$@""#).arg("sh");
        c.arg(self.private_shm());
        c.args(["setpriv", &format!("--reuid={}", service.name)]);
        c.args([&format!("--regid={}", service.name), "--init-groups", "--"]);
        c.arg(bin("fovead")).arg("--config").arg(self.daemon_config());
        Daemon::from_command(c)
    }

    /// `fovea stat` for a second, as the service user in the daemon's namespace (as
    /// `nsenter` in systemd/README.md does it): the JSON report.
    fn client_in_namespace(&self, daemon: &Daemon, service: &User) -> Output {
        let fovea = bin("fovea");
        let config = self.iceoryx2_config();
        let mut c = Command::new("nsenter");
        c.args(["--mount", "--target", &daemon.pid().to_string(), "--"]);
        c.args([
            "setpriv",
            &format!("--reuid={}", service.name),
            &format!("--regid={}", service.name),
            "--init-groups",
            "--",
        ]);
        c.arg(fovea).args(["stat", "--camera", "mock0", "--duration", "1.5", "--json"]);
        c.arg("--iceoryx2-config").arg(config);
        c.output().unwrap()
    }
}

impl Drop for Layout {
    fn drop(&mut self) {
        for dir in [Path::new("/dev/shm"), self.private_shm().as_path()] {
            if let Ok(entries) = std::fs::read_dir(dir) {
                for e in entries.flatten() {
                    if e.file_name().to_string_lossy().starts_with(&self.prefix) {
                        std::fs::remove_file(e.path()).ok();
                    }
                }
            }
        }
    }
}

/// The client got frames of both streams.
fn assert_served(out: &Output, what: &str) {
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{what}: fovea stat failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    for s in last["streams"].as_array().unwrap() {
        assert!(s["frames"].as_u64().unwrap() > 5, "{what}: no frames: {stdout}");
    }
    assert_eq!(last["daemon"]["state"], "streaming", "{what}: {stdout}");
}

/// Runs `script` with `sh -c` as `user`; returns `(label, exit code)` for every line
/// `label:<code>` it prints.
fn attempts(user: &User, script: &str) -> Vec<(String, i32)> {
    let out = user.command(&["sh", "-c", script]).output().unwrap();
    println!("{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let (label, code) = l.rsplit_once(':')?;
            Some((label.to_owned(), code.trim().parse().ok()?))
        })
        .collect()
}

#[test]
fn another_local_user_can_neither_stop_the_daemon_nor_reach_its_frames() {
    assert_eq!(
        fovea_shm::ownership::current_uid(),
        Some(0),
        "this test creates users and mounts: run the test command as root (the README's does)"
    );
    let service = User::ensure(SERVICE_USER);
    let probe = User::ensure(PROBE_USER);
    assert_ne!(service.uid, probe.uid);
    let layout = Layout::new(&service);

    // 1. The daemon as its unit runs it, and a client of the same user in its namespace.
    let mut daemon = layout.daemon_as_unit_runs_it(&service);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));
    assert_served(&layout.client_in_namespace(&daemon, &service), "first start");
    // Every file is in the private /dev/shm, none in the machine's.
    let names: Vec<String> = std::fs::read_dir(layout.private_shm())
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    let counter = names.iter().find(|n| n.ends_with(".global_mgmt")).expect("node counter");
    assert!(names.len() > 10, "{names:?}");
    let public: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&layout.prefix))
        .collect();
    assert!(public.is_empty(), "files in the machine's /dev/shm: {public:?}");
    for n in &names {
        let m = std::fs::metadata(layout.private_shm().join(n)).unwrap();
        assert_eq!(m.uid(), service.uid, "{n}");
    }

    // 2. The other user: squat every name (the counter as the issue's probe did it: garbage,
    // world-writable), then try everything on the daemon's own files and services.
    let private = layout.private_shm();
    let run = layout.path("run/fovea");
    let fovea = bin("fovea");
    let iox = layout.iceoryx2_config();
    // First its own clients, with the domain's own config (it can read it, as anyone can read
    // /etc): no node, no service, no frame.
    let mut script = format!(
        r#"{fovea} list --iceoryx2-config {iox} > /dev/null 2>&1; echo open-list:$?
{fovea} stat --camera mock0 --duration 1.5 --json --iceoryx2-config {iox} 1>&2; echo open-stat:$?
{fovea} snapshot --camera mock0 --out /tmp/{prefix}snap --iceoryx2-config {iox} 1>&2; echo open-snapshot:$?
"#,
        prefix = layout.prefix,
        fovea = fovea.display(),
        iox = iox.display(),
    );
    for n in &names {
        script.push_str(&format!(
            "printf 'squatted by another user' > /dev/shm/{n} && chmod 666 /dev/shm/{n}; echo 'squat {n}:'$?\n"
        ));
    }
    script.push_str(&format!(
        r#"ls {run} > /dev/null 2>&1; echo list-runtime:$?
ls {private} > /dev/null 2>&1; echo list-shm:$?
cat {private}/{counter} > /dev/null 2>&1; echo read-counter:$?
printf x > {private}/{counter} 2>/dev/null; echo overwrite-counter:$?
touch {private}/{prefix}extra 2>/dev/null; echo write-shm:$?
touch {run}/iceoryx2/extra 2>/dev/null; echo write-root-path:$?
nsenter --mount --target {pid} true 2>/dev/null; echo enter-namespace:$?
"#,
        run = run.display(),
        private = private.display(),
        prefix = layout.prefix,
        pid = daemon.pid(),
    ));
    let results = attempts(&probe, &script);
    println!("{results:?}");
    assert_eq!(results.len(), names.len() + 10, "every attempt reported: {results:?}");
    for (label, code) in &results {
        if label.starts_with("squat ") {
            assert_eq!(*code, 0, "the machine's /dev/shm is open to all: {label}");
        } else {
            assert_ne!(*code, 0, "the other user succeeded in {label}");
        }
    }
    // The daemon kept serving, and its files are untouched.
    assert_served(&layout.client_in_namespace(&daemon, &service), "under attack");
    assert_eq!(std::fs::metadata(private.join(counter)).unwrap().uid(), service.uid);

    // 3. It restarts with every name squatted in the machine's /dev/shm.
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");
    let mut daemon = layout.daemon_as_unit_runs_it(&service);
    daemon.wait_for("ready: first frame published", Duration::from_secs(30));
    assert_served(&layout.client_in_namespace(&daemon, &service), "restart");
    assert!(!daemon.log().contains("shared with every local user"), "{}", daemon.log());
    let (status, log) = daemon.terminate(Duration::from_secs(10));
    assert!(status.success(), "{log}");

    // 4. Started by hand without the private /dev/shm, the squatted counter stops it: the
    // error says which file, whose, and what to do.
    let mut c = service.command(&[bin("fovead").to_str().unwrap(), "--config"]);
    c.arg(layout.daemon_config());
    let mut exposed = Daemon::from_command(c);
    let status = exposed.wait(Duration::from_secs(30));
    let log = exposed.log();
    assert!(!status.success(), "fovead started on a squatted counter:\n{log}");
    assert!(log.contains("shared with every local user"), "no warning at start:\n{log}");
    let path = format!("/dev/shm/{counter}");
    assert!(log.contains(&path), "the error does not name {path}:\n{log}");
    assert!(log.contains(&format!("user `{PROBE_USER}`")), "nor its owner:\n{log}");
    assert!(log.contains("What to do") && log.contains("systemd"), "nor what to do:\n{log}");
}
