//! The mock USB device: the device side of the protocol, in process, behind [`UsbTransport`].
//!
//! [`MockUsbDevice`] runs a [`DeviceCore`] and serves it with libusb's transfer semantics
//! (short transfers end a read, zero-length packets after exact multiples of the packet size,
//! bytes beyond the buffer stay queued). A cloned [`MockHandle`] lets a test inject faults and
//! unplug/replug the device while a [`UsbSensor`](super::UsbSensor) owns the transport.
//! [`FaultRates`] make the device inject faults on its own, drawn per frame from a seeded
//! generator (the daemon's `[sensor.mock.faults]`); [`InjectedFaults`] counts every fault the
//! device injected, queued or drawn.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use super::device::{DeviceCore, DeviceError, DeviceSettings, Poll, TransferKind};
use super::protocol::{BULK_IN_EP, FrameHeader, Request};
use super::transport::{ControlSetup, UsbTransport};
use crate::clock::{monotonic_ns, sleep_until_ns};
use crate::error::{ErrorKind, UsbError};

/// High-speed bulk max packet size, for the zero-length-packet rule.
const MAX_PACKET: usize = 512;

/// A fault to inject. Each is consumed by the first transfer it applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The next bulk read times out.
    Timeout,
    /// The next frame payload ends after `keep` bytes (a short transfer).
    TruncatePayload {
        /// Bytes delivered.
        keep: usize,
    },
    /// One byte of the next frame payload is flipped after its CRC was computed.
    CorruptPayload,
    /// The next frame header's magic is damaged.
    CorruptHeaderMagic,
    /// The next frame header announces a payload of `len` bytes (with a valid header CRC);
    /// the real payload follows.
    OversizeHeader {
        /// Announced length.
        len: u32,
    },
    /// The next control request is stalled.
    StallControl,
}

/// Faults the device draws on its own, each an independent chance per frame (at most one
/// per frame: the frame rates together must not exceed 1) or, for `stall`, per plan request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultRates {
    /// Seed of the generator: the same seed draws the same faults for the same transfers.
    pub seed: u64,
    /// The frame's header read times out (the frame itself is served by the next read).
    pub timeout: f64,
    /// The frame's payload ends halfway (a short transfer).
    pub truncated: f64,
    /// One payload byte is flipped after the CRC was computed.
    pub corrupt_crc: f64,
    /// The frame header's magic is damaged.
    pub wrong_magic: f64,
    /// The device disappears before the frame, for `unplug_duration`, and comes back
    /// unconfigured (the host must reconnect).
    pub unplug: f64,
    /// How long an unplug lasts.
    pub unplug_duration: Duration,
    /// A plan request is stalled (the plan does not reach the device).
    pub stall: f64,
    /// Faults start after this many frames (a sensor that goes bad while running).
    pub after_frames: u64,
}

impl Default for FaultRates {
    fn default() -> Self {
        Self {
            seed: 1,
            timeout: 0.0,
            truncated: 0.0,
            corrupt_crc: 0.0,
            wrong_magic: 0.0,
            unplug: 0.0,
            unplug_duration: Duration::from_millis(200),
            stall: 0.0,
            after_frames: 0,
        }
    }
}

impl FaultRates {
    /// The chance that a frame gets one of the per-frame faults.
    pub fn per_frame(&self) -> f64 {
        self.timeout + self.truncated + self.corrupt_crc + self.wrong_magic + self.unplug
    }

    /// Whether any fault is drawn at all.
    pub fn any(&self) -> bool {
        self.per_frame() > 0.0 || self.stall > 0.0
    }
}

/// Faults the device has injected since it was made (queued by a test or drawn).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InjectedFaults {
    /// Bulk reads answered with a timeout.
    pub timeouts: u64,
    /// Payloads cut short.
    pub truncated: u64,
    /// Payloads damaged after their CRC.
    pub corrupt_crc: u64,
    /// Headers with a damaged magic.
    pub wrong_magic: u64,
    /// Headers announcing an oversize payload.
    pub oversize: u64,
    /// Unplugs (drawn, or [`MockHandle::unplug`]).
    pub unplugs: u64,
    /// Stalled control requests.
    pub stalls: u64,
}

impl InjectedFaults {
    /// Damaged frames: each is one frame the host must discard.
    pub fn damaged(&self) -> u64 {
        self.truncated + self.corrupt_crc + self.wrong_magic + self.oversize
    }
}

impl std::fmt::Display for InjectedFaults {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "timeouts={} truncated={} corrupt_crc={} wrong_magic={} oversize={} unplugs={} stalls={}",
            self.timeouts,
            self.truncated,
            self.corrupt_crc,
            self.wrong_magic,
            self.oversize,
            self.unplugs,
            self.stalls
        )
    }
}

/// splitmix64: a small, seeded, reproducible generator (no cryptographic claims).
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[derive(Debug)]
struct Shared {
    core: DeviceCore,
    faults: VecDeque<Fault>,
    plugged: bool,
    /// Incremented by every replug; an open handle from an older generation is dead.
    generation: u64,
    zlp_pending: bool,
    rates: FaultRates,
    rng: Rng,
    /// The pending header transfer has had its fault drawn.
    drawn: bool,
    /// A drawn unplug ends at this CLOCK_MONOTONIC time.
    replug_at: Option<u64>,
    /// Frames whose header the device has begun to serve.
    frames_begun: u64,
    injected: InjectedFaults,
    /// Threads for copying a large payload into the host's buffer (every core).
    copy_threads: usize,
}

impl Shared {
    fn replug(&mut self) {
        self.plugged = true;
        self.generation += 1;
        self.core.reset();
        self.zlp_pending = false;
        self.drawn = false;
        self.replug_at = None;
    }

    /// Ends a drawn unplug whose time is up.
    fn replug_if_due(&mut self, now_ns: u64) {
        if !self.plugged && self.replug_at.is_some_and(|t| now_ns >= t) {
            self.replug();
        }
    }

    /// Draws the fault of the frame whose header is about to be served: queues it, or, for a
    /// timeout or an unplug, returns the error the read ends with.
    fn draw_frame_fault(&mut self, now_ns: u64) -> Option<UsbError> {
        if self.drawn {
            return None;
        }
        self.drawn = true;
        self.frames_begun += 1;
        if self.rates.per_frame() <= 0.0 || self.frames_begun <= self.rates.after_frames {
            return None;
        }
        let r = self.rng.next_f64();
        let rates = self.rates;
        let mut edge = rates.timeout;
        if r < edge {
            self.injected.timeouts += 1;
            return Some(UsbError::new(ErrorKind::Timeout, "bulk read timed out (injected)"));
        }
        edge += rates.truncated;
        if r < edge {
            let h = self.core.pending();
            let len = h.get(12..16).map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            self.faults.push_front(Fault::TruncatePayload { keep: len as usize / 2 });
            return None;
        }
        edge += rates.corrupt_crc;
        if r < edge {
            self.faults.push_front(Fault::CorruptPayload);
            return None;
        }
        edge += rates.wrong_magic;
        if r < edge {
            self.faults.push_front(Fault::CorruptHeaderMagic);
            return None;
        }
        edge += rates.unplug;
        if r < edge {
            self.injected.unplugs += 1;
            self.plugged = false;
            self.replug_at = Some(now_ns + rates.unplug_duration.as_nanos() as u64);
            return Some(UsbError::new(
                ErrorKind::Disconnected,
                "mock device unplugged (injected)",
            ));
        }
        None
    }

    /// Whether this control request is stalled (queued, or drawn for a plan request).
    fn stall(&mut self, request: u8) -> bool {
        let queued = self.faults.front() == Some(&Fault::StallControl);
        let drawn = !queued
            && request == Request::SetPlan as u8
            && self.rates.stall > 0.0
            && self.frames_begun > self.rates.after_frames
            && self.rng.next_f64() < self.rates.stall;
        if queued {
            self.faults.pop_front();
        }
        if queued || drawn {
            self.injected.stalls += 1;
        }
        queued || drawn
    }
}

/// Test-side control of a [`MockUsbDevice`].
#[derive(Debug, Clone)]
pub struct MockHandle {
    shared: Arc<Mutex<Shared>>,
}

impl MockHandle {
    fn lock(&self) -> MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Queues a fault.
    pub fn inject(&self, fault: Fault) {
        self.lock().faults.push_back(fault);
    }

    /// Faults not yet consumed.
    pub fn pending_faults(&self) -> usize {
        self.lock().faults.len()
    }

    /// Unplugs the device: every transfer fails as disconnected.
    pub fn unplug(&self) {
        let mut s = self.lock();
        s.plugged = false;
        s.replug_at = None;
        s.injected.unplugs += 1;
    }

    /// Plugs the device back in. It powers up fresh (not configured, sequence 0); the old
    /// handle stays dead until the host re-opens it.
    pub fn replug(&self) {
        self.lock().replug();
    }

    /// Every fault injected so far.
    pub fn injected(&self) -> InjectedFaults {
        self.lock().injected
    }

    /// Device counters.
    pub fn status(&self) -> super::protocol::DeviceStatus {
        self.lock().core.status()
    }
}

/// An in-process USB device speaking the fovea protocol.
#[derive(Debug)]
pub struct MockUsbDevice {
    shared: Arc<Mutex<Shared>>,
    generation: u64,
}

impl MockUsbDevice {
    /// A plugged-in device rendering `settings.scene`.
    ///
    /// # Errors
    /// [`fovea_scene::SceneError`] when the scene settings are invalid.
    pub fn new(settings: DeviceSettings) -> Result<Self, fovea_scene::SceneError> {
        Self::with_faults(settings, FaultRates::default())
    }

    /// A plugged-in device that also injects faults at `rates`.
    ///
    /// # Errors
    /// [`fovea_scene::SceneError`] when the scene settings are invalid.
    pub fn with_faults(
        settings: DeviceSettings,
        rates: FaultRates,
    ) -> Result<Self, fovea_scene::SceneError> {
        let core = DeviceCore::new(settings)?;
        let shared = Arc::new(Mutex::new(Shared {
            core,
            faults: VecDeque::new(),
            plugged: true,
            generation: 0,
            zlp_pending: false,
            rates,
            rng: Rng(rates.seed),
            drawn: false,
            replug_at: None,
            frames_begun: 0,
            injected: InjectedFaults::default(),
            copy_threads: std::thread::available_parallelism().map_or(1, usize::from),
        }));
        Ok(Self { shared, generation: 0 })
    }

    /// A handle for injecting faults and unplugging.
    pub fn handle(&self) -> MockHandle {
        MockHandle { shared: Arc::clone(&self.shared) }
    }

    fn lock(&self) -> Result<MutexGuard<'_, Shared>, UsbError> {
        let mut s = self.shared.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        s.replug_if_due(monotonic_ns());
        if !s.plugged || s.generation != self.generation {
            return Err(UsbError::new(ErrorKind::Disconnected, "mock device is unplugged"));
        }
        Ok(s)
    }

    fn stall_if_injected(s: &mut Shared, request: u8) -> Result<(), UsbError> {
        if s.stall(request) {
            return Err(UsbError::new(ErrorKind::Protocol, "control request stalled (injected)"));
        }
        Ok(())
    }
}

impl Drop for MockUsbDevice {
    /// The device's own account of what it injected, for comparing with the host's counters.
    fn drop(&mut self) {
        let s = self.shared.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if s.rates.any() {
            tracing::info!(injected = %s.injected, "mock device: faults injected");
        }
    }
}

fn stall(e: DeviceError) -> UsbError {
    UsbError::new(ErrorKind::Protocol, format!("device stalled the request: {e}"))
}

impl UsbTransport for MockUsbDevice {
    fn control_in(
        &mut self,
        setup: ControlSetup,
        buf: &mut [u8],
        _timeout: Duration,
    ) -> Result<usize, UsbError> {
        let mut s = self.lock()?;
        Self::stall_if_injected(&mut s, setup.request)?;
        s.core.control_in(setup.request, buf, monotonic_ns()).map_err(stall)
    }

    fn control_out(
        &mut self,
        setup: ControlSetup,
        data: &[u8],
        _timeout: Duration,
    ) -> Result<usize, UsbError> {
        let mut s = self.lock()?;
        Self::stall_if_injected(&mut s, setup.request)?;
        s.core.control_out(setup.request, data, monotonic_ns()).map_err(stall)?;
        Ok(data.len())
    }

    fn bulk_in(
        &mut self,
        endpoint: u8,
        buf: &mut [u8],
        timeout: Duration,
    ) -> Result<usize, UsbError> {
        if endpoint != BULK_IN_EP {
            return Err(UsbError::new(
                ErrorKind::Other,
                format!("no IN endpoint 0x{endpoint:02x}"),
            ));
        }
        let deadline = monotonic_ns() + timeout.as_nanos() as u64;
        loop {
            let wait_until = {
                let mut s = self.lock()?;
                if s.zlp_pending {
                    s.zlp_pending = false;
                    return Ok(0);
                }
                if s.faults.front() == Some(&Fault::Timeout) {
                    s.faults.pop_front();
                    s.injected.timeouts += 1;
                    return Err(UsbError::new(
                        ErrorKind::Timeout,
                        "bulk read timed out (injected)",
                    ));
                }
                let now = monotonic_ns();
                match s.core.poll(now) {
                    Poll::Ready => {
                        if s.core.current() == Some((TransferKind::Header, 0))
                            && let Some(e) = s.draw_frame_fault(now)
                        {
                            return Err(e);
                        }
                        return Ok(Self::serve(&mut s, buf));
                    }
                    Poll::WaitUntil(t) => t,
                    Poll::Idle => deadline,
                }
            };
            if wait_until >= deadline {
                sleep_until_ns(deadline);
                return Err(UsbError::new(ErrorKind::Timeout, "bulk read timed out"));
            }
            sleep_until_ns(wait_until);
        }
    }

    fn reopen(&mut self) -> Result<(), UsbError> {
        let mut s = self.shared.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        s.replug_if_due(monotonic_ns());
        if !s.plugged {
            return Err(UsbError::new(ErrorKind::Disconnected, "mock device is unplugged"));
        }
        self.generation = s.generation;
        Ok(())
    }

    fn describe(&self) -> String {
        "in-process mock USB device".into()
    }
}

impl MockUsbDevice {
    /// Copies the current transfer into `buf`, applying any fault that targets it.
    fn serve(s: &mut Shared, buf: &mut [u8]) -> usize {
        let Some((kind, sent)) = s.core.current() else { return 0 };
        let mut end_after: Option<usize> = None;
        if sent == 0 {
            match (kind, s.faults.front().copied()) {
                (TransferKind::Header, Some(Fault::CorruptHeaderMagic)) => {
                    s.faults.pop_front();
                    s.injected.wrong_magic += 1;
                    s.core.pending_mut()[0] ^= 0xff;
                }
                (TransferKind::Header, Some(Fault::OversizeHeader { len })) => {
                    s.faults.pop_front();
                    s.injected.oversize += 1;
                    let h = s.core.pending_mut();
                    h[12..16].copy_from_slice(&len.to_le_bytes());
                    let crc = crc32fast::hash(&h[..60]);
                    h[60..64].copy_from_slice(&crc.to_le_bytes());
                }
                (TransferKind::Payload, Some(Fault::CorruptPayload)) => {
                    s.faults.pop_front();
                    s.injected.corrupt_crc += 1;
                    let p = s.core.pending_mut();
                    let mid = p.len() / 2;
                    p[mid] ^= 0x5a;
                }
                (TransferKind::Payload, Some(Fault::TruncatePayload { keep })) => {
                    s.faults.pop_front();
                    s.injected.truncated += 1;
                    end_after = Some(keep);
                }
                _ => {}
            }
        }
        let pending = s.core.pending();
        let available =
            end_after.map_or(pending.len(), |k| k.saturating_sub(sent).min(pending.len()));
        let n = available.min(buf.len());
        // A 200 MP frame's payload is copied on every core (a real device's DMA costs the
        // host nothing; this copy is the emulation's).
        fovea_scene::render::copy_bytes(&mut buf[..n], &pending[..n], s.copy_threads);
        let short_end = end_after.is_some() && n == available;
        let complete = s.core.consume(n, short_end);
        if complete && kind == TransferKind::Header {
            // The next header is a new frame, with a fault of its own to draw.
            s.drawn = false;
        }
        // A transfer that ends exactly at the end of a full buffer, on a packet boundary, is
        // terminated by a zero-length packet that the next read sees.
        let total = match kind {
            TransferKind::Header => FrameHeader::LEN,
            TransferKind::Payload => sent + n,
        };
        if complete && !short_end && n == buf.len() && total % MAX_PACKET == 0 {
            s.zlp_pending = true;
        }
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PixelFormat;
    use crate::usb::device::Pacing;
    use crate::usb::protocol::{REQUEST_TYPE_OUT, Request, StreamSetup};

    fn device() -> MockUsbDevice {
        let mut s = DeviceSettings::new(fovea_scene::SceneConfig::default());
        s.pacing = Pacing::FreeRunning;
        MockUsbDevice::new(s).unwrap()
    }

    fn out(req: Request) -> ControlSetup {
        ControlSetup { request_type: REQUEST_TYPE_OUT, request: req as u8, value: 0, index: 0 }
    }

    fn start(d: &mut MockUsbDevice) {
        let setup = StreamSetup {
            ffov_width: 32,
            ffov_height: 16,
            roi_width: 480,
            roi_height: 270,
            roi_output_width: 480,
            roi_output_height: 270,
            fps_milli: 30_000,
            format: PixelFormat::Grey8,
            roi_period: 0,
        };
        let t = Duration::from_millis(100);
        d.control_out(out(Request::SetStreams), &setup.encode(), t).unwrap();
        d.control_out(out(Request::Start), &[], t).unwrap();
    }

    #[test]
    fn reads_follow_libusb_semantics() {
        let mut d = device();
        start(&mut d);
        let t = Duration::from_millis(100);
        let mut hdr = [0u8; 64];
        assert_eq!(d.bulk_in(BULK_IN_EP, &mut hdr, t).unwrap(), 64);
        let h = FrameHeader::decode(&hdr, 1 << 20).unwrap();
        assert_eq!(h.payload_len, 512);
        // Payload 512 bytes = one packet exactly: read in two parts, then a ZLP.
        let mut part = [0u8; 300];
        assert_eq!(d.bulk_in(BULK_IN_EP, &mut part, t).unwrap(), 300);
        let mut rest = [0u8; 212];
        assert_eq!(d.bulk_in(BULK_IN_EP, &mut rest, t).unwrap(), 212);
        assert_eq!(d.bulk_in(BULK_IN_EP, &mut rest, t).unwrap(), 0, "zero-length packet");
        // A buffer larger than the transfer gets just the transfer.
        let mut big = [0u8; 200];
        assert_eq!(d.bulk_in(BULK_IN_EP, &mut big, t).unwrap(), 64);
        assert!(d.bulk_in(0x82, &mut big, t).is_err());
    }

    #[test]
    fn faults_are_injected_once() {
        let mut d = device();
        let h = d.handle();
        start(&mut d);
        let t = Duration::from_millis(100);
        h.inject(Fault::Timeout);
        let mut hdr = [0u8; 64];
        assert_eq!(d.bulk_in(BULK_IN_EP, &mut hdr, t).unwrap_err().kind, ErrorKind::Timeout);
        h.inject(Fault::TruncatePayload { keep: 100 });
        d.bulk_in(BULK_IN_EP, &mut hdr, t).unwrap();
        let mut payload = vec![0u8; 512];
        assert_eq!(d.bulk_in(BULK_IN_EP, &mut payload, t).unwrap(), 100);
        assert_eq!(h.pending_faults(), 0);
        // The next transfer is a fresh header.
        assert_eq!(d.bulk_in(BULK_IN_EP, &mut hdr, t).unwrap(), 64);
        assert!(FrameHeader::decode(&hdr, 1 << 20).is_ok());
    }

    #[test]
    fn unplug_and_replug() {
        let mut d = device();
        let h = d.handle();
        start(&mut d);
        let t = Duration::from_millis(50);
        let mut hdr = [0u8; 64];
        h.unplug();
        assert_eq!(d.bulk_in(BULK_IN_EP, &mut hdr, t).unwrap_err().kind, ErrorKind::Disconnected);
        assert_eq!(d.reopen().unwrap_err().kind, ErrorKind::Disconnected);
        h.replug();
        // The old handle stays dead until re-opened; the device came back unconfigured.
        assert_eq!(d.bulk_in(BULK_IN_EP, &mut hdr, t).unwrap_err().kind, ErrorKind::Disconnected);
        d.reopen().unwrap();
        assert_eq!(d.bulk_in(BULK_IN_EP, &mut hdr, t).unwrap_err().kind, ErrorKind::Timeout);
        start(&mut d);
        assert_eq!(d.bulk_in(BULK_IN_EP, &mut hdr, t).unwrap(), 64);
    }
}
