//! The replay sensor: recorded or public footage as a [`FrameSource`].
//!
//! Two inputs: a folder of PNG/JPEG images (frames in file-name order) or one Y4M file
//! (`YUV4MPEG2`, 4:2:0 / 4:2:2 / 4:4:4 / mono, 8-bit, progressive — what
//! `ffmpeg -i clip.avi -pix_fmt yuv420p clip.y4m` writes). Frames are paced at the footage's
//! frame rate (a late reader loses frames, counted as drops, as with a real sensor) or in
//! lock-step (every frame, as fast as it is read). Wrapped in a
//! [`SoftSensor`](crate::soft::SoftSensor), each frame becomes an FFoV (downsampled) and an
//! ROI (cropped at full resolution), exactly as a camera's frames do.

use std::fs::File;
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use crate::clock::{monotonic_ns, sleep_until_ns};
use crate::error::{ErrorKind, SensorError};
use crate::soft::{Captured, Chroma, FrameSource, FrameStore, SourceFormat, SourceInfo};

const DRIVER: &str = "replay";

/// How frames are paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplayPacing {
    /// Frame `n` is due at `start + n / fps`; frames not read in time are skipped.
    Realtime,
    /// Every frame, as soon as it is asked for.
    LockStep,
}

/// Replay settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplaySettings {
    /// A folder of `.png`/`.jpg`/`.jpeg` files or a `.y4m` file.
    pub path: PathBuf,
    /// Frame rate for image folders, and to override a Y4M file's (`None`: the file's, or 30).
    pub fps: Option<f64>,
    /// Pacing.
    pub pacing: ReplayPacing,
    /// Start again at the first frame after the last one.
    pub looping: bool,
}

enum Input {
    Images { files: Vec<PathBuf>, decode: Vec<u8> },
    Y4m { reader: BufReader<File>, data_start: u64, chroma: Chroma, frame: Vec<u8> },
}

/// A [`FrameSource`] over a folder of images or a Y4M file.
pub struct ReplaySource {
    settings: ReplaySettings,
    input: Input,
    info: SourceInfo,
    /// Frames in the input (`None`: a Y4M file, not counted ahead).
    frames: Option<u64>,
    /// Next frame index within the input.
    index: u64,
    /// Sequence of the next frame to deliver.
    sequence: u64,
    epoch_ns: u64,
    streaming: bool,
    ended_logged: bool,
}

impl std::fmt::Debug for ReplaySource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReplaySource")
            .field("info", &self.info)
            .field("sequence", &self.sequence)
            .finish_non_exhaustive()
    }
}

fn io_err(what: impl std::fmt::Display, e: &std::io::Error) -> SensorError {
    let kind = match e.kind() {
        std::io::ErrorKind::NotFound => ErrorKind::Disconnected,
        std::io::ErrorKind::PermissionDenied => ErrorKind::Permission,
        _ => ErrorKind::Other,
    };
    SensorError::device(DRIVER, kind, format!("{what}: {e}"))
}

fn invalid(message: impl Into<String>) -> SensorError {
    SensorError::device(DRIVER, ErrorKind::Other, message)
}

/// A Y4M stream header.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Y4mHeader {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Frame rate (`F` tag), if given.
    pub fps: Option<f64>,
    /// Chroma layout (`C` tag; 4:2:0 when absent).
    pub chroma: Chroma,
}

impl Y4mHeader {
    /// Parses the header line (without its newline).
    ///
    /// # Errors
    /// A message naming the bad tag.
    pub fn parse(line: &str) -> Result<Self, String> {
        let mut parts = line.split(' ');
        if parts.next() != Some("YUV4MPEG2") {
            return Err("not a Y4M file (no YUV4MPEG2 signature)".into());
        }
        let (mut width, mut height, mut fps, mut chroma) = (None, None, None, Chroma::C420);
        for tag in parts.filter(|p| !p.is_empty()) {
            // A tag is one ASCII letter and its value; anything else is not a tag this reader
            // knows (a damaged header must not split a character).
            let Some((key, value)) = tag.split_at_checked(1) else { continue };
            match key {
                "W" => width = value.parse::<u32>().ok(),
                "H" => height = value.parse::<u32>().ok(),
                "F" => {
                    let (n, d) = value.split_once(':').ok_or("F tag without ':'")?;
                    let (n, d) = (n.parse::<f64>(), d.parse::<f64>());
                    if let (Ok(n), Ok(d)) = (n, d)
                        && n > 0.0
                        && d > 0.0
                    {
                        fps = Some(n / d);
                    }
                }
                "I" if value != "p" && value != "?" => {
                    return Err(format!("interlaced Y4M (I{value}) is not supported"));
                }
                "C" => {
                    chroma = match value {
                        "420" | "420jpeg" | "420paldv" | "420mpeg2" => Chroma::C420,
                        "422" => Chroma::C422,
                        "444" => Chroma::C444,
                        "mono" => Chroma::Mono,
                        other => return Err(format!("unsupported Y4M colour space C{other}")),
                    };
                }
                _ => {}
            }
        }
        match (width, height) {
            (Some(w), Some(h)) if w > 0 && h > 0 => {
                crate::soft::check_size("Y4M", w, h).map_err(|e| e.to_string())?;
                Ok(Self { width: w, height: h, fps, chroma })
            }
            _ => Err("Y4M header without valid W and H".into()),
        }
    }
}

fn image_files(dir: &Path) -> Result<Vec<PathBuf>, SensorError> {
    let rd =
        std::fs::read_dir(dir).map_err(|e| io_err(format!("reading {}", dir.display()), &e))?;
    let mut files: Vec<PathBuf> = rd
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(invalid(format!("{} holds no .png, .jpg or .jpeg files", dir.display())));
    }
    Ok(files)
}

/// Decodes one image file into `store` (PNG through `png`, JPEG through `zune-jpeg`).
///
/// # Errors
/// Kind `Protocol` for an undecodable file, `Other` for an unreadable one.
pub fn decode_image(
    path: &Path,
    store: &mut FrameStore,
    scratch: &mut Vec<u8>,
) -> Result<(), SensorError> {
    let bytes =
        std::fs::read(path).map_err(|e| io_err(format!("reading {}", path.display()), &e))?;
    let damaged = |m: String| {
        SensorError::device(DRIVER, ErrorKind::Protocol, format!("{}: {m}", path.display()))
    };
    if bytes.starts_with(&[0x89, b'P', b'N', b'G']) {
        let mut decoder = png::Decoder::new(std::io::Cursor::new(&bytes));
        decoder.set_transformations(png::Transformations::normalize_to_color8());
        let mut reader = decoder.read_info().map_err(|e| damaged(e.to_string()))?;
        let (w, h) = (reader.info().width, reader.info().height);
        crate::soft::check_size("PNG", w, h).map_err(|e| damaged(e.to_string()))?;
        let size = reader.output_buffer_size().ok_or_else(|| damaged("image too large".into()))?;
        scratch.resize(size, 0);
        let frame = reader.next_frame(scratch).map_err(|e| damaged(e.to_string()))?;
        let channels = frame.color_type.samples();
        store
            .load_decoded(&scratch[..frame.buffer_size()], frame.width, frame.height, channels)
            .map_err(|e| damaged(e.to_string()))
    } else {
        store.load_jpeg(&bytes, None).map_err(|e| damaged(e.to_string()))
    }
}

impl ReplaySource {
    /// Opens the footage and reads its size from the first frame (or the Y4M header).
    ///
    /// # Errors
    /// [`SensorError::Device`] when the path is missing, empty or not decodable.
    pub fn open(settings: ReplaySettings) -> Result<Self, SensorError> {
        let path = settings.path.clone();
        let meta = std::fs::metadata(&path)
            .map_err(|e| io_err(format!("opening {}", path.display()), &e))?;
        let (input, width, height, file_fps, frames, format) = if meta.is_dir() {
            let files = image_files(&path)?;
            let mut store = FrameStore::new(crate::PixelFormat::Rgb24);
            let mut decode = Vec::new();
            decode_image(&files[0], &mut store, &mut decode)?;
            let format = if files[0].extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) {
                SourceFormat::Rgb24
            } else {
                SourceFormat::Mjpeg
            };
            let n = files.len() as u64;
            (Input::Images { files, decode }, store.width(), store.height(), None, Some(n), format)
        } else {
            let file =
                File::open(&path).map_err(|e| io_err(format!("opening {}", path.display()), &e))?;
            let mut reader = BufReader::new(file);
            let mut line = String::new();
            reader
                .read_line(&mut line)
                .map_err(|e| io_err(format!("reading {}", path.display()), &e))?;
            let header = Y4mHeader::parse(line.trim_end_matches('\n'))
                .map_err(|m| invalid(format!("{}: {m}", path.display())))?;
            let data_start = line.len() as u64;
            let input = Input::Y4m { reader, data_start, chroma: header.chroma, frame: Vec::new() };
            (input, header.width, header.height, header.fps, None, SourceFormat::Y4m)
        };
        let fps = settings.fps.or(file_fps).unwrap_or(30.0);
        if !(fps > 0.0 && fps <= 1000.0) {
            return Err(invalid(format!("frame rate {fps} is outside (0, 1000]")));
        }
        let info = SourceInfo {
            driver: DRIVER,
            model: path.display().to_string(),
            serial: frames.map_or_else(|| "y4m".into(), |n| format!("{n} images")),
            width,
            height,
            fps,
            format,
        };
        Ok(Self {
            settings,
            input,
            info,
            frames,
            index: 0,
            sequence: 0,
            epoch_ns: 0,
            streaming: false,
            ended_logged: false,
        })
    }

    fn period_ns(&self) -> u64 {
        (1e9 / self.info.fps).round() as u64
    }

    /// Moves to frame `index` of the input (images: any; Y4M: only forward, by reading).
    fn rewind(&mut self) -> Result<(), SensorError> {
        self.index = 0;
        if let Input::Y4m { reader, data_start, .. } = &mut self.input {
            reader
                .seek(SeekFrom::Start(*data_start))
                .map_err(|e| io_err("rewinding the Y4M file", &e))?;
        }
        Ok(())
    }

    /// Reads the next Y4M frame's planes; `Ok(false)` at the end of the file.
    fn read_y4m_frame(&mut self, store: &mut FrameStore) -> Result<bool, SensorError> {
        let (w, h) = (self.info.width, self.info.height);
        let Input::Y4m { reader, chroma, frame, .. } = &mut self.input else { return Ok(false) };
        let mut tag = Vec::with_capacity(16);
        let n =
            reader.read_until(b'\n', &mut tag).map_err(|e| io_err("reading the Y4M file", &e))?;
        if n == 0 {
            return Ok(false);
        }
        if !tag.starts_with(b"FRAME") {
            return Err(SensorError::device(
                DRIVER,
                ErrorKind::Protocol,
                format!("Y4M frame {} does not start with FRAME", self.index),
            ));
        }
        frame.resize(chroma.frame_len(w, h), 0);
        if let Err(e) = reader.read_exact(frame) {
            if e.kind() == std::io::ErrorKind::UnexpectedEof {
                tracing::warn!(
                    frame = self.index,
                    "the Y4M file ends inside a frame; treating it as the end"
                );
                return Ok(false);
            }
            return Err(io_err("reading the Y4M file", &e));
        }
        store
            .load_yuv(frame, w, h, *chroma)
            .map_err(|e| SensorError::device(DRIVER, ErrorKind::Protocol, e.to_string()))?;
        Ok(true)
    }

    /// Skips frames of the input without decoding them (realtime pacing, late reader).
    fn skip(&mut self, n: u64) -> Result<(), SensorError> {
        match &mut self.input {
            Input::Images { .. } => self.index += n,
            Input::Y4m { reader, chroma, .. } => {
                let len = chroma.frame_len(self.info.width, self.info.height) as i64;
                for _ in 0..n {
                    let mut tag = Vec::with_capacity(16);
                    if reader
                        .read_until(b'\n', &mut tag)
                        .map_err(|e| io_err("reading the Y4M file", &e))?
                        == 0
                    {
                        break;
                    }
                    reader.seek_relative(len).map_err(|e| io_err("reading the Y4M file", &e))?;
                    self.index += 1;
                }
            }
        }
        Ok(())
    }

    fn end_of_footage(&mut self) -> SensorError {
        if !self.ended_logged {
            tracing::info!(frames = self.sequence, path = %self.settings.path.display(), "replay finished");
            self.ended_logged = true;
        }
        // Nothing more will come: behave like a sensor that stopped sending.
        std::thread::sleep(std::time::Duration::from_millis(100));
        SensorError::device(DRIVER, ErrorKind::Timeout, "end of footage")
    }

    /// Frames the footage holds (image folders; `None` for Y4M).
    pub fn frame_count(&self) -> Option<u64> {
        self.frames
    }
}

impl FrameSource for ReplaySource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn start(&mut self) -> Result<(), SensorError> {
        self.rewind()?;
        self.epoch_ns = monotonic_ns();
        self.streaming = true;
        self.ended_logged = false;
        Ok(())
    }

    fn stop(&mut self) -> Result<(), SensorError> {
        self.streaming = false;
        Ok(())
    }

    fn capture(&mut self, store: &mut FrameStore) -> Result<Captured, SensorError> {
        if !self.streaming {
            return Err(invalid("capture before start"));
        }
        let timestamp_ns = match self.settings.pacing {
            ReplayPacing::LockStep => monotonic_ns(),
            ReplayPacing::Realtime => {
                let period = self.period_ns();
                let due = self.epoch_ns + self.sequence * period;
                let now = monotonic_ns();
                if now < due {
                    sleep_until_ns(due);
                } else {
                    // A late reader: the frames whose time has passed are gone.
                    let newest = (now - self.epoch_ns) / period;
                    if newest > self.sequence {
                        let lost = newest - self.sequence;
                        self.skip(lost)?;
                        self.sequence += lost;
                    }
                }
                self.epoch_ns + self.sequence * period
            }
        };
        loop {
            let at_end = self.frames.is_some_and(|n| self.index >= n);
            let got = if at_end {
                false
            } else {
                match &mut self.input {
                    Input::Images { files, decode } => {
                        let path = files[self.index as usize].clone();
                        let r = decode_image(&path, store, decode);
                        if r.is_err() {
                            // A damaged file loses its frame, not the replay.
                            self.index += 1;
                            self.sequence += 1;
                        }
                        r?;
                        true
                    }
                    Input::Y4m { .. } => self.read_y4m_frame(store)?,
                }
            };
            if got {
                break;
            }
            if !self.settings.looping {
                return Err(self.end_of_footage());
            }
            if self.index == 0 {
                return Err(invalid("the footage holds no frame"));
            }
            self.rewind()?;
        }
        let captured = Captured { sequence: self.sequence, timestamp_ns };
        self.index += 1;
        self.sequence += 1;
        Ok(captured)
    }

    fn reconnect(&mut self) -> Result<(), SensorError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn damaged_y4m_headers_are_refused_without_panicking() {
        // Found by scripts/fuzz.sh (replay_y4m): a tag starting with a two-byte character.
        let found = "YUV4MPEG2 44@2H 2 \u{406}pegp A1:1 C420jpeg";
        assert!(Y4mHeader::parse(found).is_err());
        let h = Y4mHeader::parse("YUV4MPEG2 W4 H2 \u{406}x C420jpeg").unwrap();
        assert_eq!((h.width, h.height), (4, 2));
        // A size no sensor has is refused before a frame buffer is allocated for it.
        let e = Y4mHeader::parse("YUV4MPEG2 W100000 H2").unwrap_err();
        assert!(e.contains("larger than the largest sensor"), "{e}");
    }

    #[test]
    fn a_png_announcing_gigapixels_is_refused_before_allocating() {
        // Found by scripts/fuzz.sh (replay_image): an IHDR of 240 x 4278190088 made the decoder's
        // buffer a 3 TB allocation (an abort, not an error). The fuzzed file's chunk CRCs were
        // wrong (the png crate skips them when fuzzing); this is the same header with right ones.
        const FOUND: &[u8] = &[
            0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48,
            0x44, 0x52, 0x00, 0x00, 0x00, 0xf0, 0xff, 0x00, 0x00, 0x08, 0x08, 0x02, 0x00, 0x00,
            0x00, 0x01, 0xb9, 0xe9, 0xfa, 0x00, 0x00, 0x00, 0x0b, 0x49, 0x44, 0x41, 0x54, 0x78,
            0x9c, 0x63, 0x60, 0x40, 0x05, 0x00, 0x00, 0x10, 0x00, 0x01, 0x39, 0xbd, 0x8f, 0x65,
            0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82,
        ];
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("0000.png");
        std::fs::write(&path, FOUND).unwrap();
        let mut store = FrameStore::new(crate::PixelFormat::Rgb24);
        let e = decode_image(&path, &mut store, &mut Vec::new()).unwrap_err();
        assert!(e.to_string().contains("larger than the largest sensor"), "{e}");
    }

    #[test]
    fn y4m_headers_parse() {
        let h =
            Y4mHeader::parse("YUV4MPEG2 W768 H576 F25:1 Ip A1:1 C420jpeg XYSCSS=420JPEG").unwrap();
        assert_eq!((h.width, h.height, h.fps, h.chroma), (768, 576, Some(25.0), Chroma::C420));
        assert_eq!(Y4mHeader::parse("YUV4MPEG2 W2 H2 Cmono").unwrap().chroma, Chroma::Mono);
        assert!(Y4mHeader::parse("YUV4MPEG2 W2 H2 It").is_err());
        assert!(Y4mHeader::parse("YUV4MPEG2 W2").is_err());
        assert!(Y4mHeader::parse("P6 2 2").is_err());
        assert!(Y4mHeader::parse("YUV4MPEG2 W2 H2 C420p10").is_err());
    }
}
