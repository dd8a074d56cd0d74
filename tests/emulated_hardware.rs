//! The drivers against real kernel devices in an emulated machine: `tests/emulated/run.sh`
//! boots Debian's stock kernel under qemu (TCG) with `vivid` and `dummy_hcd` + FunctionFS and
//! runs, inside it, fovead on vivid's `/dev/video0` (`v4l2`: webcam input, ROI cropped in
//! software; `v4l2-hwcrop`: S-Video input, ROI cropped by vivid through the selection API and
//! checked against the FFoV's pixels), fovead's rusb driver against
//! `fovea-gadget` (`usb`), and a hot-unplug and replug of the gadget during streaming
//! (`hotplug`); each guest scenario is checked by `fovea-emu-check`. The scripts install qemu
//! and download the kernel package themselves; a missing tool or a failed boot fails the test.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::Path;
use std::process::Command;
use std::sync::Mutex;

use fovea_system_tests::bin;

/// One qemu at a time: the machine has two cores and each guest uses both.
static QEMU: Mutex<()> = Mutex::new(());

fn scenario(name: &str) {
    let _one_at_a_time = QEMU.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("emulated/run.sh");
    let bin_dir = bin("fovead").parent().unwrap().to_path_buf();
    let run = || {
        Command::new(&script)
            .arg(name)
            .env("FOVEA_BIN_DIR", &bin_dir)
            .output()
            .unwrap_or_else(|e| panic!("{}: {e}", script.display()))
    };
    let mut out = run();
    // Exit 2: no result line at all, the guest stopped. The hot-unplug used to hang right
    // after the UDC unbind (a FunctionFS mutex held by a blocking ep0 read; fixed in
    // fovea-gadget, tests/emulated/README.md). A boot without a result is still repeated, up
    // to 4 boots in all, each said out loud; a scenario that fails (exit 1) fails at once.
    let mut boots = 1;
    while out.status.code() == Some(2) && boots < 4 {
        let log = String::from_utf8_lossy(&out.stdout);
        let tail: Vec<&str> = log
            .lines()
            .filter(|l| l.starts_with("scenario:") || l.contains("NO RESULT"))
            .rev()
            .take(4)
            .collect();
        eprintln!(
            "{name}: boot {boots}: the guest gave no result line (hung); booting again. Its last lines:\n{}",
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        );
        out = run();
        boots += 1;
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "emulated scenario {name} failed ({}):\n--- stdout\n{stdout}\n--- stderr\n{stderr}",
        out.status
    );
    assert!(stdout.contains("FOVEA-EMU-RESULT: PASS"), "{stdout}");
    assert!(stdout.contains("fovea-emu-check: PASS"), "{stdout}");
    // The summary line, for the log of the run.
    for line in
        stdout.lines().filter(|l| l.contains("fovea-emu-check: PASS") || l.contains("run.sh:"))
    {
        eprintln!("{name}: {line}");
    }
}

#[test]
fn v4l2_driver_on_vivid_streams_consecutive_frames_with_planned_rois() {
    scenario("v4l2");
}

#[test]
fn v4l2_driver_crops_the_roi_in_hardware_where_vivid_can() {
    scenario("v4l2-hwcrop");
}

#[test]
fn usb_driver_over_dummy_hcd_streams_the_gadgets_rendered_frames() {
    scenario("usb");
}

#[test]
fn hot_unplug_and_replug_of_the_gadget_keeps_services_up_and_reconnects() {
    scenario("hotplug");
}
