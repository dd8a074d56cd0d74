//! The configuration's unit tests: every key's checks, the defaults and the shipped files.

use super::*;

fn parse(text: &str) -> Result<DaemonConfig, ConfigError> {
    DaemonConfig::parse(text, "test.toml", Path::new("."))
}

#[test]
fn defaults_are_the_papers_simulation_setting() {
    let c = parse("").unwrap();
    assert_eq!(c, DaemonConfig { source: "test.toml".into(), ..DaemonConfig::defaults() });
    assert_eq!(c.sensor_size, Some((1920, 1080)));
    let s = c.streams.resolve(1920, 1080);
    assert_eq!((s.ffov_width, s.ffov_height, s.roi_width, s.roi_height), (480, 270, 480, 270));
    assert_eq!((s.roi_output_width, s.roi_output_height), (480, 270));
    assert!((c.streams.pixel_budget() - 0.125).abs() < 1e-12);
    assert!((resolved_budget(&s, 1920, 1080) - 0.125).abs() < 1e-12);
    assert_eq!((c.policy.history, c.policy.horizon, c.policy.replan_interval), (4, 16, 8));
}

#[test]
fn the_learned_policy_resolves_its_models_and_refuses_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    for f in ["p.onnx", "e.onnx", "d.onnx"] {
        std::fs::write(dir.path().join(f), b"x").unwrap();
    }
    let text = |extra: &str| {
        format!(
            "[policy]\nkind = \"learned\"\nroi-encoder = \"e.onnx\"\n{extra}\n[detector]\nmodel = \"d.onnx\"\n"
        )
    };
    let c = DaemonConfig::parse(&text("learned-model = \"p.onnx\""), "t.toml", dir.path()).unwrap();
    let PolicyKind::Learned(l) = &c.policy.kind else { panic!("{:?}", c.policy.kind) };
    assert_eq!(l.model, dir.path().join("p.onnx"));
    assert_eq!(l.encoder, dir.path().join("e.onnx"));
    assert_eq!((l.decode, l.condition), (LearnedDecode::Argmax, None));
    // --follow conditions the learned policy instead of replacing it.
    let mut c = c;
    c.follow([10.0, 20.0, 30.0, 40.0]).unwrap();
    let PolicyKind::Learned(l) = &c.policy.kind else { panic!("{:?}", c.policy.kind) };
    assert_eq!(l.condition, Some([10.0, 20.0, 30.0, 40.0]));
    let c = DaemonConfig::parse(
        &text("learned-model = \"p.onnx\"\nlearned-decode = \"sample\"\nlearned-seed = 7"),
        "t.toml",
        dir.path(),
    )
    .unwrap();
    let PolicyKind::Learned(l) = &c.policy.kind else { panic!() };
    assert_eq!(l.decode, LearnedDecode::Sample { seed: 7 });
    for (extra, key) in [
        ("", "policy.learned-model"),
        ("learned-model = \"missing.onnx\"", "policy.learned-model"),
        ("learned-model = \"p.onnx\"\nlearned-decode = \"best\"", "policy.learned-decode"),
        ("learned-model = \"p.onnx\"\nfollow-box = [0, 0, 0, 5]", "policy.follow-box"),
    ] {
        let e = DaemonConfig::parse(&text(extra), "t.toml", dir.path()).unwrap_err();
        assert!(e.to_string().contains(key), "{extra}: {e}");
    }
    // The detector is required.
    let e = DaemonConfig::parse(
        "[policy]\nkind = \"learned\"\nlearned-model = \"p.onnx\"\nroi-encoder = \"e.onnx\"\n",
        "t.toml",
        dir.path(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("detector"), "{e}");
}

#[test]
fn the_200mp_profile_resolves() {
    let c = parse("[sensor]\nwidth = 16384\nheight = 12288\nfps = 10\n").unwrap();
    let s = c.streams.resolve(16384, 12288);
    assert_eq!((s.ffov_width, s.ffov_height, s.roi_width, s.roi_height), (4096, 3072, 4096, 3072));
}

#[test]
fn errors_name_the_key_and_the_reason() {
    let cases: &[(&str, &str, &str)] = &[
        ("[sensor]\nfsp = 30\n", "sensor.fsp", "unknown field `fsp`"),
        ("[sensor]\nfps = \"fast\"\n", "sensor.fps", "invalid type"),
        ("[sensor]\nfps = 0\n", "sensor.fps", "must be in (0, 1000]"),
        ("[sensor]\nwidth = 20000\nheight = 10\n", "sensor.width", "1..=16384"),
        ("[sensor]\nwidth = 200\n", "sensor.height", "missing"),
        (
            "[sensor]\ndriver = \"v4l\"\n",
            "sensor.driver",
            "unknown variant `v4l`, expected one of `mock`, `usb`, `v4l2`, `replay`",
        ),
        ("[sensor]\ndriver = \"replay\"\n", "sensor.replay.path", "missing"),
        (
            "[sensor]\ndriver = \"v4l2\"\n[sensor.v4l2]\nformat = \"nv12\"\n",
            "sensor.v4l2.format",
            "unknown variant `nv12`, expected one of `auto`, `yuyv`",
        ),
        (
            "[sensor]\ndriver = \"v4l2\"\n[sensor.v4l2]\ncrop = \"gpu\"\n",
            "sensor.v4l2.crop",
            "unknown variant `gpu`, expected one of `auto`, `software`, `hardware`",
        ),
        (
            "[sensor.replay]\npacing = \"fast\"\npath = \"x\"\n[sensor]\ndriver = \"replay\"\n",
            "sensor.replay.pacing",
            "unknown variant `fast`, expected `realtime` or `lock-step`",
        ),
        (
            "[sensor]\npixel-format = \"nv12\"\n",
            "sensor.pixel-format",
            "unknown variant `nv12`, expected `rgb24` or `grey8`",
        ),
        (
            "[sensor.mock]\npacing = \"slow\"\n",
            "sensor.mock.pacing",
            "unknown variant `slow`, expected one of `realtime`, `free-running`, `lock-step`",
        ),
        ("[sensor.mock]\nplayers = 99\n", "sensor.mock", "objects requested"),
        ("[sensor.usb]\nvid = 0x12345\n", "sensor.usb.vid", "0..=0xffff"),
        ("[streams]\nffov-scale = 1.5\n", "streams.ffov-scale", "(0, 1]"),
        ("[streams]\npixel-budget = 0.25\n", "streams.pixel-budget", "does not match"),
        ("[sensor]\nfps = 30\nwidth = 640\nfps = 25\n", "sensor.fps", "duplicate"),
        ("[policy]\nkind = \"fixed\"\n[policy]\nhistory = 4\n", "policy", "duplicate"),
        (
            "[sensor]\nwidth = 1\nheight = 1\n[streams]\npixel-budget = 0.125\n",
            "streams.pixel-budget",
            "not what a 1x1 sensor reads: its streams round to FFoV 1x1 and ROI 1x1 -> 1x1, 2.0000",
        ),
        ("[policy]\nhorizon = 300\n", "policy.horizon", "1..=256"),
        ("[policy]\nreplan-interval = 20\n", "policy.replan-interval", "so plans overlap"),
        (
            "[policy]\nkind = \"magic\"\n",
            "policy.kind",
            "unknown variant `magic`, expected one of `fixed`, `scripted`",
        ),
        ("[policy]\npath = [[0.5, 2.0]]\n", "policy.path", "[0, 1]"),
        ("[camera]\nname = \"bad name\"\n", "camera.name", "invalid camera name"),
        ("[services]\nmax-subscribers = 0\n", "services.max-subscribers", "1..=64"),
        (
            "[services]\niceoryx2-config = \"nope.toml\"\n",
            "services.iceoryx2-config",
            "does not exist",
        ),
        ("[stats]\ninterval-ms = 1\n", "stats.interval-ms", "100..=60000"),
        ("[watchdog]\nstage-timeout-ms = 200\n", "watchdog.stage-timeout-ms", "must exceed"),
        (
            "[logging]\nformat = \"xml\"\n",
            "logging.format",
            "unknown variant `xml`, expected one of `auto`, `text`, `plain`",
        ),
        ("[unknown]\n", "unknown", "unknown field `unknown`"),
    ];
    for (text, key, reason) in cases {
        let e = parse(text).err().unwrap_or_else(|| panic!("{text:?} was accepted"));
        assert_eq!(e.file, "test.toml");
        assert_eq!(e.key.as_deref().unwrap_or(""), *key, "{text:?} gave {e}");
        assert!(e.reason.contains(reason), "{text:?} gave {e}");
        assert!(e.to_string().starts_with("test.toml: "), "{e}");
    }
}

#[test]
fn syntax_errors_give_a_line() {
    let e = parse("[sensor\n").unwrap_err();
    assert!(e.reason.contains("line 1"), "{e}");
    let e = parse("[sensor]\nfps = 30\nfsp = 1\n").unwrap_err();
    assert!(e.reason.contains("line 3"), "{e}");
}

#[test]
fn baseline_acquisition_modes_resolve_at_the_same_budget() {
    let c = parse("[streams]\nmode = \"spatial\"\nffov-scale = 0.35355\npixel-budget = 0.125\n")
        .unwrap();
    let s = c.streams.resolve(1920, 1080);
    assert_eq!((s.ffov_width, s.ffov_height, s.roi_width), (679, 382, 0));
    assert!((resolved_budget(&s, 1920, 1080) - 0.125).abs() < 0.001);
    let c = parse("[streams]\nmode = \"temporal\"\ntemporal-period = 8\npixel-budget = 0.125\n")
        .unwrap();
    let s = c.streams.resolve(1920, 1080);
    assert_eq!((s.ffov_width, s.roi_width, s.roi_output_height, s.roi_period), (0, 1920, 1080, 8));
    assert!((resolved_budget(&s, 1920, 1080) - 0.125).abs() < 1e-12);
    let e = parse("[streams]\nmode = \"temporal\"\npixel-budget = 0.5\n").unwrap_err();
    assert!(e.reason.contains("temporal mode"), "{e}");
    assert!(parse("[streams]\nmode = \"sideways\"\n").is_err());
}

#[test]
fn the_hardware_receding_horizon_setting_is_accepted() {
    let c = parse("[policy]\nhistory = 10\nhorizon = 200\nreplan-interval = 180\n").unwrap();
    assert_eq!((c.policy.history, c.policy.horizon, c.policy.replan_interval), (10, 200, 180));
}

#[test]
fn follow_on_the_command_line_needs_a_detector_and_a_real_box() {
    let dir = std::env::temp_dir().join(format!("fovea-follow-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("m.onnx"), b"not checked until the daemon loads it").unwrap();
    let mut c = DaemonConfig::parse("[detector]\nmodel = \"m.onnx\"\n", "t.toml", &dir).unwrap();
    c.follow([100.0, 200.0, 40.0, 80.0]).unwrap();
    assert_eq!(c.policy.kind, PolicyKind::Follow { initial: [100.0, 200.0, 40.0, 80.0] });
    let e = c.follow([0.0, 0.0, 0.0, 10.0]).unwrap_err();
    assert!(e.to_string().contains("--follow"), "{e}");
    let mut plain = parse("").unwrap();
    let e = plain.follow([0.0, 0.0, 10.0, 10.0]).unwrap_err();
    assert!(e.to_string().contains("detector.model"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_papers_out_of_the_box_detector_setting_is_expressible() {
    let dir = std::env::temp_dir().join(format!("fovea-paperdet-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("m.onnx"), b"not checked until the daemon loads it").unwrap();
    let c = DaemonConfig::parse(
        "[detector]\nmodel = \"m.onnx\"\nvariant = \"obb\"\nconfidence = 0.02\nnms-iou = 0.1\nnms = \"class-agnostic\"\n",
        "t.toml",
        &dir,
    )
    .unwrap();
    let d = c.detector.unwrap().config;
    assert_eq!((d.confidence, d.nms_iou), (0.02, 0.1));
    assert_eq!(d.nms, fovea_perception::NmsMode::ClassAgnostic);
    assert_eq!(d.variant, fovea_perception::detector::YoloVariant::Obb);
    let e =
        DaemonConfig::parse("[detector]\nmodel = \"m.onnx\"\nnms = \"greedy\"\n", "t.toml", &dir)
            .unwrap_err();
    assert!(e.to_string().contains("detector.nms"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_shipped_configs_are_valid() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if path.extension().is_some_and(|e| e == "toml") && name != "iceoryx2.toml" {
            DaemonConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 2, "expected default.toml and the 200 MP profile");
}

#[test]
fn the_summary_gives_the_budget_the_sensor_really_reads() {
    let c =
        DaemonConfig::parse("[sensor]\nwidth = 1\nheight = 1\n", "t.toml", Path::new(".")).unwrap();
    // FFoV and ROI round to one pixel each: twice the sensor, as the daemon logs it.
    assert!(c.summary().ends_with("pixel budget 2.0000"), "{}", c.summary());
    let c = DaemonConfig::parse("", "t.toml", Path::new(".")).unwrap();
    assert!(c.summary().ends_with("pixel budget 0.1250"), "{}", c.summary());
}

#[test]
fn mock_faults_are_chances_and_a_frame_gets_one_at_most() {
    let c = parse(
        "[sensor.mock.faults]\nseed = 9\ntimeout = 0.1\ntruncated = 0.2\ncorrupt-crc = 0.3\nwrong-magic = 0.2\nunplug = 0.2\nunplug-ms = 50\nstall = 1.0\nafter-frames = 30\n",
    )
    .unwrap();
    let DriverConfig::Mock { faults, .. } = c.driver else { panic!("{:?}", c.driver) };
    assert_eq!((faults.seed, faults.after_frames), (9, 30));
    assert_eq!(faults.unplug_duration, std::time::Duration::from_millis(50));
    assert!((faults.per_frame() - 1.0).abs() < 1e-9 && faults.stall == 1.0);
    let DriverConfig::Mock { faults, .. } = parse("").unwrap().driver else { panic!() };
    assert!(!faults.any(), "no faults unless asked for");
    for (text, key) in [
        ("timeout = 1.5", "sensor.mock.faults.timeout"),
        ("corrupt-crc = -0.1", "sensor.mock.faults.corrupt-crc"),
        ("stall = nan", "sensor.mock.faults.stall"),
        ("unplug-ms = 5", "sensor.mock.faults.unplug-ms"),
        ("timeout = 0.6\nwrong-magic = 0.6", "sensor.mock.faults"),
        ("oversize = 0.1", "oversize"),
    ] {
        let e = parse(&format!("[sensor.mock.faults]\n{text}\n")).unwrap_err();
        assert!(e.to_string().contains(key), "{text}: {e}");
    }
}

#[test]
fn health_keys_are_checked() {
    let c = parse("[watchdog]\ndegraded-ratio = 0.5\nfailure-limit = 0\n").unwrap();
    assert_eq!(c.health, Health { degraded_ratio: 0.5, failure_limit: 0 });
    assert_eq!(parse("").unwrap().health, Health { degraded_ratio: 0.25, failure_limit: 90 });
    for (text, key) in [
        ("degraded-ratio = 0", "watchdog.degraded-ratio"),
        ("degraded-ratio = 1.2", "watchdog.degraded-ratio"),
        ("failure-limit = -1", "failure-limit"),
    ] {
        let e = parse(&format!("[watchdog]\n{text}\n")).unwrap_err();
        assert!(e.to_string().contains(key), "{text}: {e}");
    }
}
