//! The gadget's two loops around one shared [`DeviceCore`]: control requests from `ep0`'s
//! events, frames out of the bulk IN endpoint file.

use std::io::{self, Read, Write};
use std::sync::{Condvar, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use fovea_drivers::clock::monotonic_ns;
use fovea_drivers::usb::protocol::DeviceInfo;
use fovea_drivers::usb::{DeviceCore, Poll};

use crate::ffs::{EVENT_LEN, Event, SetupPacket};

/// Why the gadget stopped.
#[derive(Debug, thiserror::Error)]
pub enum GadgetError {
    /// Writing the descriptors or strings to `ep0` failed (not a FunctionFS `ep0`, already
    /// set up by another process, or refused by the kernel).
    #[error("writing the FunctionFS {what} to ep0 failed: {source}")]
    Setup {
        /// `descriptors` or `strings`.
        what: &'static str,
        /// The I/O error.
        source: io::Error,
    },
    /// Reading events from `ep0` failed for good.
    #[error("reading FunctionFS events from ep0 failed: {0}")]
    Events(io::Error),
}

/// State shared by the control and bulk loops.
#[derive(Debug)]
struct State {
    core: DeviceCore,
    /// The host configured the device (ENABLE seen, no DISABLE since).
    enabled: bool,
    /// Incremented by every power-off (DISABLE/UNBIND); a transfer copied in an older
    /// generation is never written.
    generation: u64,
}

/// The software sensor behind FunctionFS.
#[derive(Debug)]
pub struct Gadget {
    state: Mutex<State>,
    changed: Condvar,
}

impl Gadget {
    /// A gadget serving `core` (powered off until the host enables it).
    pub fn new(core: DeviceCore) -> Self {
        Self {
            state: Mutex::new(State { core, enabled: false, generation: 0 }),
            changed: Condvar::new(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Whether the host has the device configured.
    pub fn enabled(&self) -> bool {
        self.lock().enabled
    }

    /// Applies a FunctionFS event other than SETUP.
    pub fn on_event(&self, event: Event) {
        let mut s = self.lock();
        match event {
            Event::Enable => {
                tracing::info!("host enabled the function; serving");
                s.enabled = true;
            }
            Event::Disable | Event::Unbind => {
                tracing::info!(?event, "device powered off (unplugged or unconfigured)");
                s.enabled = false;
                s.generation += 1;
                s.core.reset();
            }
            Event::Bind => tracing::info!("bound to the UDC"),
            Event::Suspend | Event::Resume => tracing::debug!(?event, "bus power state"),
            Event::Unknown(t) => tracing::debug!(kind = t, "unknown FunctionFS event"),
            Event::Setup(_) => {}
        }
        drop(s);
        self.changed.notify_all();
    }

    /// Answers one SETUP on `ep0` (which must be the FunctionFS `ep0` right after the event
    /// was read): IN requests get their reply written (at most `wLength` bytes), OUT requests
    /// have their data read and applied and are acknowledged by a zero-length read; a refused
    /// request is stalled by I/O in the opposite direction.
    ///
    /// # Errors
    /// An I/O error other than the kernel's answer to a stall (`EL2HLT`), which is expected.
    pub fn on_setup<E: Read + Write>(&self, ep0: &mut E, setup: SetupPacket) -> io::Result<()> {
        if !setup.is_vendor_interface() {
            tracing::debug!(?setup, "not a vendor interface request; stalling");
            return stall(ep0, setup);
        }
        let len = usize::from(setup.length);
        if setup.is_in() {
            let mut reply = [0u8; DeviceInfo::LEN];
            let n = reply.len().min(len);
            let answer =
                self.lock().core.control_in(setup.request, &mut reply[..n], monotonic_ns());
            match answer {
                Ok(n) => {
                    let sent = ep0.write(&reply[..n])?;
                    if sent != n {
                        tracing::debug!(sent, len = n, "short control IN reply");
                    }
                    Ok(())
                }
                Err(e) => {
                    tracing::debug!(request = setup.request, error = %e, "stalling IN request");
                    stall(ep0, setup)
                }
            }
        } else if len > 0 {
            // FunctionFS acknowledges the status stage itself once the data is read, so a
            // refusal after this point cannot be a STALL any more (see the crate docs).
            let mut data = vec![0u8; len];
            let mut got = 0;
            while got < len {
                let n = ep0.read(&mut data[got..])?;
                if n == 0 {
                    break;
                }
                got += n;
            }
            let r = self.lock().core.control_out(setup.request, &data[..got], monotonic_ns());
            self.changed.notify_all();
            if let Err(e) = r {
                tracing::warn!(request = setup.request, error = %e, "refused an OUT request (after its data stage: the host sees success)");
            }
            Ok(())
        } else {
            let r = self.lock().core.control_out(setup.request, &[], monotonic_ns());
            self.changed.notify_all();
            match r {
                Ok(()) => {
                    // The status stage: a zero-length read acknowledges the request.
                    let n = ep0.read(&mut [])?;
                    debug_assert_eq!(n, 0);
                    Ok(())
                }
                Err(e) => {
                    tracing::debug!(request = setup.request, error = %e, "stalling OUT request");
                    stall(ep0, setup)
                }
            }
        }
    }

    /// The control loop: reads events from `ep0` until it fails.
    ///
    /// # Errors
    /// [`GadgetError::Events`] when `ep0` cannot be read any more.
    pub fn serve_control<E: Read + Write>(&self, ep0: &mut E) -> Result<(), GadgetError> {
        let mut buf = [0u8; 4 * EVENT_LEN];
        let mut failures = 0u32;
        loop {
            let n = match ep0.read(&mut buf) {
                Ok(n) => {
                    failures = 0;
                    n
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    failures += 1;
                    tracing::debug!(error = %e, "reading ep0 events failed");
                    if failures > 50 {
                        return Err(GadgetError::Events(e));
                    }
                    std::thread::sleep(Duration::from_millis(20));
                    continue;
                }
            };
            for event in Event::parse_all(&buf[..n]) {
                tracing::trace!(?event, "ep0 event");
                match event {
                    Event::Setup(setup) => {
                        if let Err(e) = self.on_setup(ep0, setup) {
                            tracing::debug!(?setup, error = %e, "answering a control request failed");
                        }
                    }
                    other => self.on_event(other),
                }
            }
        }
    }

    /// Waits for the next transfer and copies it into `buf` (the lock is released before
    /// returning); returns the generation it belongs to.
    fn next_transfer(&self, buf: &mut Vec<u8>) -> u64 {
        let mut s = self.lock();
        loop {
            if !s.enabled {
                s = self.changed.wait(s).unwrap_or_else(PoisonError::into_inner);
                continue;
            }
            let now = monotonic_ns();
            match s.core.poll(now) {
                Poll::Ready => {
                    buf.clear();
                    buf.extend_from_slice(s.core.pending());
                    s.core.consume(buf.len(), false);
                    return s.generation;
                }
                Poll::WaitUntil(t) => {
                    let d = Duration::from_nanos(t.saturating_sub(now));
                    s = self.changed.wait_timeout(s, d).unwrap_or_else(PoisonError::into_inner).0;
                }
                Poll::Idle => {
                    s = self.changed.wait(s).unwrap_or_else(PoisonError::into_inner);
                }
            }
        }
    }

    /// The bulk loop: every transfer (the 64-byte header, then the payload) as one write to
    /// the bulk IN endpoint file. Never returns.
    pub fn serve_bulk<W: Write>(&self, ep_in: &mut W) {
        let mut buf = Vec::new();
        loop {
            let generation = self.next_transfer(&mut buf);
            if self.lock().generation != generation {
                continue; // powered off since: the transfer belongs to the old connection
            }
            match ep_in.write(&buf) {
                Ok(n) if n == buf.len() => {}
                Ok(n) => tracing::warn!(wrote = n, len = buf.len(), "short bulk IN write"),
                // EAGAIN (ep1 is opened O_NONBLOCK): the endpoint is disabled, i.e. the
                // device was unplugged; ESHUTDOWN/EIO: it was disabled during the write.
                Err(e) => {
                    tracing::debug!(error = %e, len = buf.len(), "bulk IN write failed; transfer dropped");
                    self.wait_for_power_cycle(generation);
                }
            }
        }
    }

    /// After a failed write: waits (up to 1 s) until the device was powered off and enabled
    /// again.
    fn wait_for_power_cycle(&self, generation: u64) {
        let deadline = monotonic_ns() + 1_000_000_000;
        let mut s = self.lock();
        while !(s.generation != generation && s.enabled) {
            let now = monotonic_ns();
            if now >= deadline {
                return;
            }
            s = self
                .changed
                .wait_timeout(s, Duration::from_nanos(deadline - now))
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }
}

/// Stalls the pending control request: FunctionFS halts ep0 on I/O in the direction opposite
/// to the request's data stage and answers that I/O with `EL2HLT`.
fn stall<E: Read + Write>(ep0: &mut E, setup: SetupPacket) -> io::Result<()> {
    let r = if setup.is_in() { ep0.read(&mut []) } else { ep0.write(&[]) };
    match r {
        Ok(_) => Ok(()),
        // EL2HLT (51): the stall was delivered.
        Err(e) if e.raw_os_error() == Some(51) => Ok(()),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fovea_drivers::PixelFormat;
    use fovea_drivers::usb::protocol::{FrameHeader, Request, StreamSetup};
    use fovea_drivers::usb::{DeviceSettings, Pacing};

    /// A fake ep0: reads return `input` (a zero-length read returns 0), writes are recorded.
    #[derive(Default)]
    struct FakeEp0 {
        input: Vec<u8>,
        reads: Vec<usize>,
        writes: Vec<Vec<u8>>,
    }

    impl Read for FakeEp0 {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            self.reads.push(buf.len());
            let n = buf.len().min(self.input.len());
            buf[..n].copy_from_slice(&self.input[..n]);
            self.input.drain(..n);
            Ok(n)
        }
    }

    impl Write for FakeEp0 {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.writes.push(buf.to_vec());
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    fn gadget() -> Gadget {
        let scene = fovea_scene::SceneConfig {
            sensor_width: 320,
            sensor_height: 240,
            ..Default::default()
        };
        let mut s = DeviceSettings::new(scene);
        s.pacing = Pacing::FreeRunning;
        Gadget::new(DeviceCore::new(s).unwrap())
    }

    fn setup(request_type: u8, request: Request, length: u16) -> SetupPacket {
        SetupPacket { request_type, request: request as u8, value: 0, index: 0, length }
    }

    fn stream_setup() -> StreamSetup {
        StreamSetup {
            ffov_width: 32,
            ffov_height: 24,
            roi_width: 64,
            roi_height: 48,
            roi_output_width: 64,
            roi_output_height: 48,
            fps_milli: 30_000,
            format: PixelFormat::Grey8,
            roi_period: 0,
        }
    }

    #[test]
    fn in_requests_reply_at_most_wlength_and_stall_on_refusal() {
        let g = gadget();
        let mut ep0 = FakeEp0::default();
        g.on_setup(&mut ep0, setup(0xc1, Request::GetInfo, 255)).unwrap();
        assert_eq!(ep0.writes.len(), 1);
        assert_eq!(ep0.writes[0].len(), DeviceInfo::LEN);
        assert!(DeviceInfo::decode(&ep0.writes[0]).is_ok());
        g.on_setup(&mut ep0, setup(0xc1, Request::GetInfo, 8)).unwrap();
        assert_eq!(ep0.writes[1].len(), 8);
        // GET_STREAMS before SET_STREAMS is refused: a zero-length read stalls an IN request.
        g.on_setup(&mut ep0, setup(0xc1, Request::GetStreams, 40)).unwrap();
        assert_eq!(ep0.writes.len(), 2);
        assert_eq!(ep0.reads, vec![0]);
    }

    #[test]
    fn out_requests_read_data_ack_or_stall() {
        let g = gadget();
        let mut ep0 = FakeEp0::default();
        // START before SET_STREAMS: refused, stalled by a zero-length write.
        g.on_setup(&mut ep0, setup(0x41, Request::Start, 0)).unwrap();
        assert_eq!(ep0.writes, vec![Vec::<u8>::new()]);
        let data = stream_setup().encode();
        ep0.input = data.to_vec();
        g.on_setup(&mut ep0, setup(0x41, Request::SetStreams, data.len() as u16)).unwrap();
        assert_eq!(ep0.reads, vec![data.len()]);
        // START with no data stage: applied, acknowledged by a zero-length read.
        g.on_setup(&mut ep0, setup(0x41, Request::Start, 0)).unwrap();
        assert_eq!(ep0.reads, vec![data.len(), 0]);
        assert!(g.lock().core.streaming());
        // A standard request is not ours.
        let std_req = SetupPacket { request_type: 0x80, request: 6, value: 0, index: 0, length: 9 };
        g.on_setup(&mut ep0, std_req).unwrap();
        assert_eq!(ep0.reads, vec![data.len(), 0, 0]);
    }

    #[test]
    fn bulk_transfers_and_power_off() {
        let g = gadget();
        let mut ep0 = FakeEp0::default();
        g.on_event(Event::Enable);
        let data = stream_setup().encode();
        ep0.input = data.to_vec();
        g.on_setup(&mut ep0, setup(0x41, Request::SetStreams, data.len() as u16)).unwrap();
        g.on_setup(&mut ep0, setup(0x41, Request::Start, 0)).unwrap();
        let mut buf = Vec::new();
        g.next_transfer(&mut buf);
        let h = FrameHeader::decode(&buf, 1 << 20).unwrap();
        assert_eq!((h.sequence, h.payload_len), (0, 32 * 24));
        g.next_transfer(&mut buf);
        assert_eq!(buf.len(), 32 * 24);
        assert!(h.check_payload(&buf).is_ok());
        // Unplug: fresh power-on state, not streaming, not enabled.
        g.on_event(Event::Disable);
        assert!(!g.enabled());
        assert!(!g.lock().core.streaming());
        assert_eq!(g.lock().generation, 1);
    }
}
