//! The software-foveated sensor over an in-memory frame source, and the replay source over
//! files written here: FFoV is the box average, ROI the exact crop the schedule names, gaps are
//! drops, sequences continue across reconnects, damaged input loses one frame; with a source
//! that windows in hardware, each frame is two readouts and the ROI is the device's crop.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::collections::VecDeque;

use fovea_drivers::replay::{ReplayPacing, ReplaySettings, ReplaySource};
use fovea_drivers::soft::{
    Captured, CropMode, FrameSource, FrameStore, SoftSensor, SourceFormat, SourceInfo,
};
use fovea_drivers::{
    ErrorKind, PixelFormat, PixelRect, RoiSchedule, RoiTarget, Sensor, SensorError, StreamConfig,
    StreamKind, VecSink, flags,
};

/// Frames from a queue: (device sequence, RGB pixels) or an error.
struct FakeCamera {
    info: SourceInfo,
    frames: VecDeque<Result<(u64, Vec<u8>), ErrorKind>>,
}

impl FrameSource for FakeCamera {
    fn info(&self) -> &SourceInfo {
        &self.info
    }
    fn start(&mut self) -> Result<(), SensorError> {
        Ok(())
    }
    fn stop(&mut self) -> Result<(), SensorError> {
        Ok(())
    }
    fn capture(&mut self, store: &mut FrameStore) -> Result<Captured, SensorError> {
        match self.frames.pop_front() {
            Some(Ok((seq, px))) => {
                store.load(&px, self.info.width, self.info.height, 0, SourceFormat::Rgb24).unwrap();
                Ok(Captured { sequence: seq, timestamp_ns: seq * 1000 })
            }
            Some(Err(kind)) => Err(SensorError::device("fake", kind, "injected")),
            None => Err(SensorError::device("fake", ErrorKind::Timeout, "no frame")),
        }
    }
    fn reconnect(&mut self) -> Result<(), SensorError> {
        Ok(())
    }
}

const W: u32 = 16;
const H: u32 = 8;

/// Pixel (x, y) of frame `n`: distinct per position and frame.
fn pattern(n: u64) -> Vec<u8> {
    let mut v = Vec::new();
    for y in 0..H {
        for x in 0..W {
            v.extend_from_slice(&[(x * 10 + n as u32) as u8, (y * 20) as u8, 7]);
        }
    }
    v
}

fn config() -> StreamConfig {
    StreamConfig {
        ffov_width: 4,
        ffov_height: 2,
        roi_width: 4,
        roi_height: 2,
        roi_output_width: 4,
        roi_output_height: 2,
        format: PixelFormat::Rgb24,
        fps: 30.0,
        roi_period: 0,
    }
}

fn sensor(frames: Vec<Result<(u64, Vec<u8>), ErrorKind>>) -> SoftSensor<FakeCamera> {
    let info = SourceInfo {
        driver: "fake",
        model: "fake camera".into(),
        serial: String::new(),
        width: W,
        height: H,
        fps: 25.0,
        format: SourceFormat::Rgb24,
    };
    let mut s = SoftSensor::new(FakeCamera { info, frames: frames.into() });
    let applied = s.configure(&config()).unwrap();
    assert_eq!(applied.fps, 25.0, "the source sets the rate");
    s.start().unwrap();
    s
}

#[test]
fn ffov_is_the_box_average_and_roi_the_exact_crop() {
    let mut s = sensor(vec![Ok((0, pattern(0))), Ok((1, pattern(1)))]);
    assert_eq!(s.info().device_format, Some(*b"RGB3"));
    let mut sink = VecSink::default();
    let ffov = s.read_frame(&mut sink).unwrap();
    assert_eq!((ffov.stream, ffov.sequence, ffov.width, ffov.height), (StreamKind::Ffov, 0, 4, 2));
    // Output pixel (0, 0) averages x 0..4, y 0..4: R = mean(0,10,20,30) = 15, G = mean(0..60) = 30.
    assert_eq!(&sink.ffov[..3], &[15, 30, 7]);
    let roi = s.read_frame(&mut sink).unwrap();
    assert_eq!(roi.stream, StreamKind::Roi);
    assert_eq!(roi.flags & flags::ROI_DEFAULT, flags::ROI_DEFAULT);
    assert_eq!(roi.flags & flags::CROP_SOFTWARE, flags::CROP_SOFTWARE);
    // Default: centred 4x2 window at (6, 3).
    assert_eq!(roi.window, PixelRect::new(6, 3, 4, 2));
    assert_eq!(&sink.roi[..3], &[60, 60, 7]);

    // A plan for frame 1 moves the ROI there, by sequence.
    let plan = RoiSchedule {
        plan_id: 9,
        source_sequence: 0,
        targets: vec![RoiTarget { sequence: 1, rect: PixelRect::new(12, 6, 4, 2) }],
    };
    s.schedule(&plan).unwrap();
    s.read_frame(&mut sink).unwrap();
    let roi = s.read_frame(&mut sink).unwrap();
    assert_eq!((roi.sequence, roi.plan_id, roi.plan_source_sequence), (1, 9, 0));
    assert_eq!(roi.window, PixelRect::new(12, 6, 4, 2));
    let full = pattern(1);
    for row in 0..2 {
        let start = (((6 + row) * W + 12) * 3) as usize;
        assert_eq!(
            &sink.roi[(row * 12) as usize..(row * 12 + 12) as usize],
            &full[start..start + 12]
        );
    }
    // Plans outside the sensor or of the wrong size are refused.
    let bad = RoiSchedule {
        plan_id: 10,
        source_sequence: 1,
        targets: vec![RoiTarget { sequence: 2, rect: PixelRect::new(14, 0, 4, 2) }],
    };
    assert!(s.schedule(&bad).is_err());
}

/// A device that crops and scales in hardware: each capture reads the window set last (the
/// whole 16x8 frame scaled to 4x2 by 4x4 averages, or a 4x2 crop), with a device sequence that
/// skips where `lost` says.
struct WindowingCamera {
    info: SourceInfo,
    out: Option<(u32, u32)>,
    window: PixelRect,
    next_sequence: u64,
    lost: VecDeque<u64>,
    /// (window set, device sequence) of each capture.
    log: Vec<(PixelRect, u64)>,
}

impl FrameSource for WindowingCamera {
    fn info(&self) -> &SourceInfo {
        &self.info
    }
    fn start(&mut self) -> Result<(), SensorError> {
        Ok(())
    }
    fn stop(&mut self) -> Result<(), SensorError> {
        Ok(())
    }
    fn capture(&mut self, store: &mut FrameStore) -> Result<Captured, SensorError> {
        let seq = self.next_sequence + self.lost.pop_front().unwrap_or(0);
        self.next_sequence = seq + 1;
        let full = pattern(seq);
        let px = |x: u32, y: u32, c: u32| u32::from(full[((y * W + x) * 3 + c) as usize]);
        let w = self.window;
        let mut out = Vec::new();
        match self.out {
            None => out = full.clone(),
            Some((ow, oh)) if (w.width, w.height) == (ow, oh) => {
                for y in 0..oh {
                    for x in 0..ow {
                        out.extend((0..3).map(|c| px(w.x + x, w.y + y, c) as u8));
                    }
                }
            }
            Some((ow, oh)) => {
                let (fx, fy) = (w.width / ow, w.height / oh);
                for y in 0..oh {
                    for x in 0..ow {
                        for c in 0..3 {
                            let sum: u32 = (0..fy)
                                .flat_map(|j| (0..fx).map(move |i| (i, j)))
                                .map(|(i, j)| px(w.x + x * fx + i, w.y + y * fy + j, c))
                                .sum();
                            out.push((sum / (fx * fy)) as u8);
                        }
                    }
                }
            }
        }
        let (ow, oh) = self.out.unwrap_or((W, H));
        store.load(&out, ow, oh, 0, SourceFormat::Rgb24).unwrap();
        self.log.push((w, seq));
        Ok(Captured { sequence: seq, timestamp_ns: seq * 1000 })
    }
    fn reconnect(&mut self) -> Result<(), SensorError> {
        Ok(())
    }
    fn enable_windowing(&mut self, out: (u32, u32)) -> Result<(), String> {
        self.out = Some(out);
        Ok(())
    }
    fn disable_windowing(&mut self) -> Result<(), SensorError> {
        self.out = None;
        Ok(())
    }
    fn set_window(&mut self, window: PixelRect) -> Result<PixelRect, SensorError> {
        assert!(self.out.is_some(), "set_window without windowing");
        self.window = window;
        Ok(window)
    }
}

fn windowing_camera(lost: Vec<u64>) -> WindowingCamera {
    WindowingCamera {
        info: SourceInfo {
            driver: "fake",
            model: "windowing camera".into(),
            serial: String::new(),
            width: W,
            height: H,
            fps: 30.0,
            format: SourceFormat::Rgb24,
        },
        out: None,
        window: PixelRect::new(0, 0, W, H),
        next_sequence: 0,
        lost: lost.into(),
        log: Vec::new(),
    }
}

#[test]
fn hardware_windowing_reads_each_frame_as_an_ffov_then_an_roi_readout() {
    let mut s = SoftSensor::with_crop(windowing_camera(vec![0, 0, 0, 0, 3]), CropMode::Auto);
    let applied = s.configure(&config()).unwrap();
    assert!(s.hardware_crop(), "{}", s.crop_note());
    assert_eq!(applied.fps, 15.0, "two readouts per frame share the device's 30/s");
    s.start().unwrap();
    let mut sink = VecSink::default();
    let ffov = s.read_frame(&mut sink).unwrap();
    assert_eq!((ffov.stream, ffov.sequence, ffov.driver_sequence), (StreamKind::Ffov, 0, 0));
    assert_eq!(ffov.window, PixelRect::new(0, 0, W, H));
    // The device's own scaling: output pixel (0, 0) = the mean of x 0..4, y 0..4.
    assert_eq!(&sink.ffov[..3], &[15, 30, 7]);
    assert_eq!(ffov.flags & (flags::CROP_HARDWARE | flags::CROP_SOFTWARE), 0);
    let plan = RoiSchedule {
        plan_id: 3,
        source_sequence: 0,
        targets: vec![RoiTarget { sequence: 1, rect: PixelRect::new(12, 6, 4, 2) }],
    };
    s.schedule(&plan).unwrap();
    let roi = s.read_frame(&mut sink).unwrap();
    assert_eq!((roi.stream, roi.sequence, roi.driver_sequence), (StreamKind::Roi, 0, 1));
    assert_eq!(roi.flags & flags::CROP_HARDWARE, flags::CROP_HARDWARE);
    assert_eq!(roi.flags & flags::CROP_SOFTWARE, 0);
    assert_eq!(roi.window, PixelRect::new(6, 3, 4, 2), "the default window, centred");
    // Frame 1: the FFoV readout, then the plan's window, read by the device (readout 3).
    assert_eq!(s.read_frame(&mut sink).unwrap().sequence, 1);
    let roi = s.read_frame(&mut sink).unwrap();
    assert_eq!((roi.sequence, roi.plan_id, roi.driver_sequence), (1, 3, 3));
    assert_eq!(roi.window, PixelRect::new(12, 6, 4, 2));
    let full = pattern(3);
    for row in 0..2 {
        let start = (((6 + row) * W + 12) * 3) as usize;
        assert_eq!(&sink.roi[(row * 12) as usize..][..12], &full[start..start + 12]);
    }
    // Three readouts lost before frame 2's FFoV readout: two frames' worth, dropped.
    let m = s.read_frame(&mut sink).unwrap();
    assert_eq!((m.stream, m.sequence, m.driver_sequence), (StreamKind::Ffov, 4, 7));
    assert_eq!(s.counters().dropped, 2);
    // Every readout used the window set just before it.
    let windows: Vec<_> = s.source().log.iter().map(|&(w, _)| w).collect();
    let (whole, centre, planned) =
        (PixelRect::new(0, 0, W, H), PixelRect::new(6, 3, 4, 2), PixelRect::new(12, 6, 4, 2));
    assert_eq!(windows, [whole, centre, whole, planned, whole]);
}

#[test]
fn hardware_windowing_needs_one_readout_size_and_software_is_the_fallback() {
    let mut mismatched = config();
    mismatched.ffov_width = 8;
    mismatched.ffov_height = 4;
    let mut s = SoftSensor::with_crop(windowing_camera(Vec::new()), CropMode::Auto);
    s.configure(&mismatched).unwrap();
    assert!(!s.hardware_crop());
    assert!(s.crop_note().contains("differ in size"), "{}", s.crop_note());
    assert_eq!(s.source().out, None, "windowing switched off again");
    s.start().unwrap();
    let mut sink = VecSink::default();
    s.read_frame(&mut sink).unwrap();
    let roi = s.read_frame(&mut sink).unwrap();
    assert_eq!(roi.flags & flags::CROP_SOFTWARE, flags::CROP_SOFTWARE);

    let mut s = SoftSensor::with_crop(windowing_camera(Vec::new()), CropMode::Hardware);
    let e = s.configure(&mismatched).unwrap_err();
    assert!(e.to_string().contains("crop = \"hardware\" is not possible"), "{e}");
    // A source without windowing: software under auto, an error under hardware.
    let s = sensor(Vec::new());
    assert!(!s.hardware_crop());
    assert!(s.crop_note().contains("no hardware windowing"), "{}", s.crop_note());
    let mut s = SoftSensor::with_crop(windowing_camera(Vec::new()), CropMode::Software);
    s.configure(&config()).unwrap();
    assert!(!s.hardware_crop() && s.source().out.is_none());
}

#[test]
fn gaps_are_drops_damage_loses_one_frame_and_reconnects_never_repeat() {
    let mut s = sensor(vec![
        Ok((0, pattern(0))),
        Ok((3, pattern(3))),
        Err(ErrorKind::Protocol),
        Ok((4, pattern(4))),
        // After a reconnect the device counts from 0 again.
        Ok((0, pattern(5))),
    ]);
    let mut sink = VecSink::default();
    let mut ffov = |s: &mut SoftSensor<FakeCamera>| {
        let m = s.read_frame(&mut sink).unwrap();
        assert_eq!(m.stream, StreamKind::Ffov);
        assert_eq!(s.read_frame(&mut sink).unwrap().stream, StreamKind::Roi);
        m
    };
    assert_eq!(ffov(&mut s).sequence, 0);
    assert_eq!(ffov(&mut s).sequence, 3);
    assert_eq!(s.counters().dropped, 2, "sequences 1 and 2 never came");
    assert_eq!(s.read_frame(&mut VecSink::default()).unwrap_err().kind(), ErrorKind::Protocol);
    assert_eq!(s.counters().corrupt, 1);
    assert_eq!(ffov(&mut s).sequence, 4);
    s.reconnect().unwrap();
    let m = ffov(&mut s);
    assert_eq!((m.sequence, m.driver_sequence), (5, 0), "continues after the last sequence");
    assert_eq!(m.flags & flags::RECONNECTED, flags::RECONNECTED);
    assert_eq!(s.counters().reconnects, 1);
    assert_eq!(s.counters().dropped, 2);
    assert_eq!(s.read_frame(&mut VecSink::default()).unwrap_err().kind(), ErrorKind::Timeout);
    assert_eq!(s.counters().timeouts, 1);
}

fn write_png(path: &std::path::Path, w: u32, h: u32, rgb: &[u8]) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header().unwrap().write_image_data(rgb).unwrap();
}

fn replay(path: &std::path::Path, looping: bool) -> SoftSensor<ReplaySource> {
    let settings = ReplaySettings {
        path: path.to_owned(),
        fps: Some(100.0),
        pacing: ReplayPacing::LockStep,
        looping,
    };
    let mut s = SoftSensor::new(ReplaySource::open(settings).unwrap());
    s.configure(&config()).unwrap();
    s.start().unwrap();
    s
}

#[test]
fn an_image_folder_replays_in_order_and_a_damaged_file_loses_one_frame() {
    let dir = tempfile::tempdir().unwrap();
    for n in 0..3u64 {
        write_png(&dir.path().join(format!("frame-{n:03}.png")), W, H, &pattern(n));
    }
    std::fs::write(dir.path().join("frame-003.png"), b"\x89PNG not really").unwrap();
    write_png(&dir.path().join("frame-004.png"), W, H, &pattern(4));
    std::fs::write(dir.path().join("notes.txt"), b"ignored").unwrap();
    let mut s = replay(dir.path(), false);
    assert_eq!(s.info().width, W);
    let mut sink = VecSink::default();
    let mut got = Vec::new();
    let mut damaged = 0;
    for _ in 0..20 {
        match s.read_frame(&mut sink) {
            Ok(m) if m.stream == StreamKind::Roi => {
                // Centre window (6, 3): R = 60 + n.
                got.push((m.sequence, sink.roi[0]));
            }
            Ok(_) => {}
            Err(e) if e.kind() == ErrorKind::Protocol => damaged += 1,
            Err(e) => {
                assert_eq!(e.kind(), ErrorKind::Timeout, "{e}");
                assert!(e.to_string().contains("end of footage"));
                break;
            }
        }
    }
    assert_eq!(damaged, 1);
    assert_eq!(got, vec![(0, 60), (1, 61), (2, 62), (4, 64)]);
    assert_eq!(s.counters().dropped, 1, "the damaged frame is a gap");
}

#[test]
fn a_y4m_file_replays_and_loops() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clip.y4m");
    let mut bytes = format!("YUV4MPEG2 W{W} H{H} F50:1 Ip A1:1 C444\n").into_bytes();
    for n in 0..2u8 {
        bytes.extend_from_slice(b"FRAME\n");
        // Y = 16 + 100 n, neutral chroma: grey levels 0 and 116.
        bytes.extend(std::iter::repeat_n(16 + 100 * n, (W * H) as usize));
        bytes.extend(std::iter::repeat_n(128u8, 2 * (W * H) as usize));
    }
    std::fs::write(&path, &bytes).unwrap();
    let settings = ReplaySettings {
        path: path.clone(),
        fps: None,
        pacing: ReplayPacing::LockStep,
        looping: true,
    };
    let src = ReplaySource::open(settings).unwrap();
    assert_eq!(src.info().fps, 50.0);
    let mut s = replay(&path, true);
    let mut sink = VecSink::default();
    let mut levels = Vec::new();
    while levels.len() < 5 {
        let m = s.read_frame(&mut sink).unwrap();
        if m.stream == StreamKind::Ffov {
            levels.push((m.sequence, sink.ffov[0]));
        }
    }
    assert_eq!(levels, vec![(0, 0), (1, 116), (2, 0), (3, 116), (4, 0)]);
    // A truncated file is an error at open, not a panic later.
    std::fs::write(dir.path().join("bad.y4m"), b"YUV4MPEG2 W0 H2\n").unwrap();
    let bad = ReplaySettings {
        path: dir.path().join("bad.y4m"),
        fps: None,
        pacing: ReplayPacing::LockStep,
        looping: false,
    };
    assert!(ReplaySource::open(bad).is_err());
}
