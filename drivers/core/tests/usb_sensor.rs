//! The host side (`UsbSensor`) against the in-process mock device, faults included.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::time::Duration;

use fovea_drivers::usb::protocol::ProtocolError;
use fovea_drivers::usb::{
    DeviceSettings, Fault, FaultRates, MockHandle, MockUsbDevice, Pacing, UsbSensor,
    UsbSensorOptions,
};
use fovea_drivers::{
    ErrorKind, FrameMeta, PixelFormat, PixelRect, RoiSchedule, RoiTarget, Sensor, SensorError,
    StreamConfig, StreamKind, VecSink, flags,
};
use fovea_scene::{ImageMut, Scene, SceneConfig};

fn config() -> StreamConfig {
    StreamConfig {
        ffov_width: 480,
        ffov_height: 270,
        roi_width: 480,
        roi_height: 270,
        roi_output_width: 480,
        roi_output_height: 270,
        format: PixelFormat::Rgb24,
        fps: 30.0,
        roi_period: 0,
    }
}

fn open(pacing: Pacing) -> (UsbSensor<MockUsbDevice>, MockHandle) {
    let mut settings = DeviceSettings::new(SceneConfig::default());
    settings.pacing = pacing;
    let device = MockUsbDevice::new(settings).unwrap();
    let handle = device.handle();
    let options = UsbSensorOptions {
        control_timeout: Duration::from_millis(200),
        frame_timeout: Duration::from_millis(200),
    };
    let mut sensor = UsbSensor::open(device, options).unwrap();
    let applied = sensor.configure(&config()).unwrap();
    assert_eq!(applied, config());
    sensor.start().unwrap();
    (sensor, handle)
}

fn expected_pixels(meta: &FrameMeta) -> Vec<u8> {
    let scene = Scene::new(SceneConfig::default()).unwrap();
    let mut buf = vec![0u8; (meta.stride * meta.height) as usize];
    let mut img = ImageMut {
        data: &mut buf,
        width: meta.width,
        height: meta.height,
        stride: meta.stride as usize,
        layout: meta.format.layout(),
    };
    scene.render(meta.driver_sequence, meta.window, &mut img).unwrap();
    buf
}

fn read(sensor: &mut UsbSensor<MockUsbDevice>, sink: &mut VecSink) -> FrameMeta {
    sensor.read_frame(sink).unwrap()
}

#[test]
fn opens_and_reports_the_device() {
    let (sensor, _) = open(Pacing::FreeRunning);
    let info = sensor.info();
    assert_eq!((info.width, info.height), (1920, 1080));
    assert_eq!(info.model, "fovea mock sensor");
    assert!(info.formats.contains(&PixelFormat::Grey8));
    assert_eq!(info.max_schedule_len, 256);
}

#[test]
fn streams_consecutive_frames_with_the_renderers_pixels() {
    let (mut sensor, _) = open(Pacing::FreeRunning);
    let mut sink = VecSink::default();
    let mut last_ts = 0;
    for seq in 0..5 {
        for stream in StreamKind::ALL {
            let meta = read(&mut sensor, &mut sink);
            assert_eq!((meta.stream, meta.sequence), (stream, seq));
            assert!(meta.timestamp_ns >= last_ts);
            last_ts = meta.timestamp_ns;
            assert_eq!(sink.get(stream), expected_pixels(&meta).as_slice());
        }
    }
    assert_eq!(sensor.counters().frames, 10);
    assert_eq!(sensor.counters().dropped, 0);
}

#[test]
fn applied_roi_follows_the_schedule() {
    let (mut sensor, _) = open(Pacing::FreeRunning);
    let mut sink = VecSink::default();
    read(&mut sensor, &mut sink); // FFoV 0
    let roi0 = read(&mut sensor, &mut sink);
    assert_ne!(roi0.flags & flags::ROI_DEFAULT, 0);
    let targets: Vec<RoiTarget> = (1..=16)
        .map(|s| RoiTarget {
            sequence: s,
            rect: PixelRect::new(40 * s as u32, 20 * s as u32, 480, 270),
        })
        .collect();
    sensor
        .schedule(&RoiSchedule { plan_id: 3, source_sequence: 0, targets: targets.clone() })
        .unwrap();
    for t in &targets {
        let ffov = read(&mut sensor, &mut sink);
        assert_eq!(ffov.window, PixelRect::new(0, 0, 1920, 1080));
        let roi = read(&mut sensor, &mut sink);
        assert_eq!((roi.sequence, roi.window), (t.sequence, t.rect));
        assert_eq!((roi.plan_id, roi.plan_source_sequence), (3, 0));
        assert_eq!(roi.flags & (flags::ROI_HELD | flags::ROI_DEFAULT), 0);
        assert_eq!(sink.roi, expected_pixels(&roi));
    }
    // Past the plan's horizon the last ROI is held.
    read(&mut sensor, &mut sink);
    let held = read(&mut sensor, &mut sink);
    assert_eq!(held.window, targets[15].rect);
    assert_ne!(held.flags & flags::ROI_HELD, 0);
}

#[test]
fn malformed_schedules_are_refused() {
    let (mut sensor, _) = open(Pacing::FreeRunning);
    let rect = PixelRect::new(0, 0, 480, 270);
    let bad_size = RoiSchedule {
        plan_id: 1,
        source_sequence: 0,
        targets: vec![RoiTarget { sequence: 1, rect: PixelRect::new(0, 0, 100, 100) }],
    };
    let outside = RoiSchedule {
        plan_id: 1,
        source_sequence: 0,
        targets: vec![RoiTarget { sequence: 1, rect: PixelRect::new(1800, 0, 480, 270) }],
    };
    let unordered = RoiSchedule {
        plan_id: 1,
        source_sequence: 0,
        targets: vec![RoiTarget { sequence: 2, rect }, RoiTarget { sequence: 2, rect }],
    };
    let too_long = RoiSchedule {
        plan_id: 1,
        source_sequence: 0,
        targets: (0..300).map(|s| RoiTarget { sequence: s, rect }).collect(),
    };
    let zero_id = RoiSchedule { plan_id: 0, source_sequence: 0, targets: vec![] };
    for plan in [bad_size, outside, unordered, too_long, zero_id] {
        assert!(matches!(sensor.schedule(&plan), Err(SensorError::Invalid(_))), "{plan:?}");
    }
}

#[test]
fn timeouts_are_reported_and_streaming_goes_on() {
    let (mut sensor, mock) = open(Pacing::FreeRunning);
    let mut sink = VecSink::default();
    mock.inject(Fault::Timeout);
    let e = sensor.read_frame(&mut sink).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert_eq!(read(&mut sensor, &mut sink).sequence, 0);
    assert_eq!(sensor.counters().timeouts, 1);
}

#[test]
fn damaged_frames_are_discarded_and_the_stream_resynchronises() {
    for fault in [
        Fault::CorruptPayload,
        Fault::TruncatePayload { keep: 1000 },
        Fault::CorruptHeaderMagic,
        Fault::OversizeHeader { len: 100_000_000 },
    ] {
        let (mut sensor, mock) = open(Pacing::FreeRunning);
        let mut sink = VecSink::default();
        read(&mut sensor, &mut sink);
        read(&mut sensor, &mut sink);
        mock.inject(fault);
        let e = sensor.read_frame(&mut sink).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Protocol, "{fault:?}: {e}");
        match (fault, &e) {
            (Fault::CorruptPayload, SensorError::Protocol(ProtocolError::PayloadCrc { .. }))
            | (
                Fault::TruncatePayload { .. },
                SensorError::Protocol(ProtocolError::Truncated { .. }),
            )
            | (Fault::CorruptHeaderMagic, SensorError::Protocol(ProtocolError::BadMagic { .. }))
            | (
                Fault::OversizeHeader { .. },
                SensorError::Protocol(ProtocolError::Oversize { .. }),
            ) => {}
            _ => panic!("{fault:?} gave {e:?}"),
        }
        // Whatever follows is intact and in order.
        let mut last = 0;
        for _ in 0..4 {
            let meta = read(&mut sensor, &mut sink);
            assert!(meta.sequence >= 1 && meta.sequence >= last, "{fault:?}");
            last = meta.sequence;
            assert_eq!(sink.get(meta.stream), expected_pixels(&meta).as_slice(), "{fault:?}");
        }
        assert_eq!(sensor.counters().corrupt, 1, "{fault:?}");
    }
}

#[test]
fn stalled_control_requests_are_protocol_errors() {
    let (mut sensor, mock) = open(Pacing::FreeRunning);
    mock.inject(Fault::StallControl);
    let plan = RoiSchedule {
        plan_id: 9,
        source_sequence: 0,
        targets: vec![RoiTarget { sequence: 5, rect: PixelRect::new(0, 0, 480, 270) }],
    };
    assert_eq!(sensor.schedule(&plan).unwrap_err().kind(), ErrorKind::Protocol);
    sensor.schedule(&plan).unwrap();
}

#[test]
fn unplug_replug_reconnects_with_a_sequence_gap_and_the_plan_restored() {
    let (mut sensor, mock) = open(Pacing::Realtime);
    let mut sink = VecSink::default();
    let mut last = None;
    for _ in 0..6 {
        last = Some(read(&mut sensor, &mut sink));
    }
    let before = last.unwrap().sequence;
    let rect = PixelRect::new(100, 100, 480, 270);
    let plan = RoiSchedule {
        plan_id: 11,
        source_sequence: before,
        targets: (before + 1..before + 200).map(|s| RoiTarget { sequence: s, rect }).collect(),
    };
    sensor.schedule(&plan).unwrap();

    mock.unplug();
    assert_eq!(sensor.read_frame(&mut sink).unwrap_err().kind(), ErrorKind::Disconnected);
    assert_eq!(sensor.reconnect().unwrap_err().kind(), ErrorKind::Disconnected);
    std::thread::sleep(Duration::from_millis(150));
    mock.replug();
    sensor.reconnect().unwrap();

    let first = read(&mut sensor, &mut sink);
    assert_ne!(first.flags & flags::RECONNECTED, 0);
    // About five frame periods passed: the sequence jumps ahead, never back.
    assert!(first.sequence > before + 2, "{} after {before}", first.sequence);
    assert_eq!(first.driver_sequence, 0, "the device restarted counting");
    let roi = read(&mut sensor, &mut sink);
    assert_eq!(roi.stream, StreamKind::Roi);
    assert_eq!((roi.window, roi.plan_id), (rect, 11), "the plan survived the replug");
    assert_eq!(sink.roi, expected_pixels(&roi));
    assert_eq!(sensor.counters().reconnects, 1);
}

/// Faults drawn by the device at configured rates: every frame that gets through is intact,
/// the host counts exactly the faults the device injected, and a device unplugged by a draw
/// comes back on its own after the configured time.
#[test]
fn drawn_faults_are_each_counted_once_by_the_host() {
    let mut settings = DeviceSettings::new(SceneConfig::default());
    settings.pacing = Pacing::FreeRunning;
    let rates = FaultRates {
        seed: 7,
        timeout: 0.05,
        truncated: 0.05,
        corrupt_crc: 0.05,
        wrong_magic: 0.05,
        unplug: 0.01,
        unplug_duration: Duration::from_millis(30),
        stall: 0.3,
        after_frames: 0,
    };
    let device = MockUsbDevice::with_faults(settings, rates).unwrap();
    let handle = device.handle();
    let options = UsbSensorOptions {
        control_timeout: Duration::from_millis(200),
        frame_timeout: Duration::from_millis(200),
    };
    let mut sensor = UsbSensor::open(device, options).unwrap();
    sensor.configure(&config()).unwrap();
    sensor.start().unwrap();
    let mut sink = VecSink::default();
    let (mut frames, mut refused, mut reconnect_failures) = (0u64, 0u64, 0u64);
    let mut last_sequence = None;
    for i in 0..1000u64 {
        if i % 8 == 0 {
            let plan = RoiSchedule {
                plan_id: i + 1,
                source_sequence: last_sequence.unwrap_or(0),
                targets: vec![RoiTarget {
                    sequence: last_sequence.map_or(0, |s| s + 1),
                    rect: PixelRect::new(8, 8, 480, 270),
                }],
            };
            if sensor.schedule(&plan).is_err() {
                refused += 1;
            }
        }
        match sensor.read_frame(&mut sink) {
            Ok(meta) => {
                frames += 1;
                assert!(
                    sink.get(meta.stream) == expected_pixels(&meta).as_slice(),
                    "frame {} ({:?}) is damaged",
                    meta.sequence,
                    meta.stream
                );
                assert!(last_sequence.is_none_or(|s| meta.sequence >= s), "sequence went back");
                last_sequence = Some(meta.sequence);
            }
            Err(e) if e.kind() == ErrorKind::Disconnected => {
                // A stalled control request during the reconnect fails that attempt only.
                while let Err(e) = sensor.reconnect() {
                    if e.kind() != ErrorKind::Disconnected {
                        reconnect_failures += 1;
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
            Err(e) => assert!(matches!(e.kind(), ErrorKind::Timeout | ErrorKind::Protocol), "{e}"),
        }
    }
    let injected = handle.injected();
    let c = sensor.counters();
    assert!(
        injected.timeouts > 15 && injected.damaged() > 40 && injected.unplugs > 2,
        "{injected}"
    );
    assert_eq!(c.timeouts, injected.timeouts, "{injected} vs {c:?}");
    assert_eq!(c.corrupt, injected.damaged(), "{injected} vs {c:?}");
    assert_eq!(c.reconnects, injected.unplugs, "{injected} vs {c:?}");
    assert_eq!(c.frames, frames);
    // Stalls are drawn for plan requests only: each is a refused plan, or a plan lost when it
    // was re-sent after a reconnect.
    assert!(refused > 0 && refused <= injected.stalls, "{refused} {injected}");
    assert_eq!(c.plans_refused, injected.stalls, "{injected} vs {c:?}");
    assert_eq!(reconnect_failures, 0);
}
