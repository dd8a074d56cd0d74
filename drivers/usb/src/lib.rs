//! [`RusbTransport`]: the fovea [`UsbTransport`] over a real `rusb::DeviceHandle`.
//!
//! The device is found by vendor and product id (and, when given, serial number), its fovea
//! interface claimed (detaching a kernel driver if one is bound), and every transfer mapped to
//! the shared [`ErrorKind`] so the daemon can tell a timeout from an unplug from a permission
//! problem. libusb is built from source by `rusb`'s `vendored` feature and linked statically:
//! the binary needs no libusb on the machine it runs on.

use std::time::Duration;

use fovea_drivers::usb::protocol::INTERFACE;
use fovea_drivers::usb::{ControlSetup, UsbTransport};
use fovea_drivers::{ErrorKind, UsbError};
use rusb::UsbContext as _;

/// Which device to open.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UsbSelector {
    /// Vendor id.
    pub vid: u16,
    /// Product id.
    pub pid: u16,
    /// Serial number; `None` takes the first matching device.
    pub serial: Option<String>,
}

impl std::fmt::Display for UsbSelector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:04x}:{:04x}", self.vid, self.pid)?;
        if let Some(s) = &self.serial {
            write!(f, " serial {s:?}")?;
        }
        Ok(())
    }
}

/// Classifies a libusb error.
pub fn kind_of(e: rusb::Error) -> ErrorKind {
    match e {
        rusb::Error::Timeout => ErrorKind::Timeout,
        rusb::Error::NoDevice | rusb::Error::NotFound => ErrorKind::Disconnected,
        rusb::Error::Busy => ErrorKind::Busy,
        rusb::Error::Access => ErrorKind::Permission,
        rusb::Error::Pipe | rusb::Error::Overflow | rusb::Error::BadDescriptor => {
            ErrorKind::Protocol
        }
        // An unplug during a transfer usually surfaces as EIO on Linux.
        rusb::Error::Io => ErrorKind::Disconnected,
        rusb::Error::Interrupted => ErrorKind::Timeout,
        _ => ErrorKind::Other,
    }
}

fn usb_error(what: &str, e: rusb::Error) -> UsbError {
    UsbError::new(kind_of(e), format!("{what}: {e}"))
}

/// An opened fovea USB device.
pub struct RusbTransport {
    context: rusb::Context,
    selector: UsbSelector,
    handle: Option<rusb::DeviceHandle<rusb::Context>>,
    location: String,
}

impl std::fmt::Debug for RusbTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RusbTransport")
            .field("selector", &self.selector)
            .field("location", &self.location)
            .field("open", &self.handle.is_some())
            .finish()
    }
}

impl RusbTransport {
    /// Finds and opens the device.
    ///
    /// # Errors
    /// [`UsbError`]: `Disconnected` when no such device is attached, `Permission` when it
    /// cannot be opened (see the udev rule in `systemd/`), `Busy` when another process holds
    /// its interface.
    pub fn open(selector: UsbSelector) -> Result<Self, UsbError> {
        let context = rusb::Context::new().map_err(|e| usb_error("initialising libusb", e))?;
        let mut t = Self { context, selector, handle: None, location: String::new() };
        t.reopen()?;
        Ok(t)
    }

    fn find_and_open(&mut self) -> Result<(), UsbError> {
        let devices = self.context.devices().map_err(|e| usb_error("listing USB devices", e))?;
        let mut seen_other_serial = false;
        for device in devices.iter() {
            let Ok(desc) = device.device_descriptor() else { continue };
            if desc.vendor_id() != self.selector.vid || desc.product_id() != self.selector.pid {
                continue;
            }
            let handle =
                device.open().map_err(|e| usb_error(&format!("opening {} ", self.selector), e))?;
            if let Some(want) = &self.selector.serial {
                let serial = handle
                    .read_serial_number_string_ascii(&desc)
                    .map_err(|e| usb_error("reading the serial number", e))?;
                if &serial != want {
                    seen_other_serial = true;
                    continue;
                }
            }
            // Linux only; on other systems libusb reports NotSupported, which is fine.
            match handle.set_auto_detach_kernel_driver(true) {
                Ok(()) | Err(rusb::Error::NotSupported) => {}
                Err(e) => return Err(usb_error("enabling kernel-driver auto-detach", e)),
            }
            handle.claim_interface(INTERFACE).map_err(|e| usb_error("claiming interface 0", e))?;
            self.location = format!(
                "usb bus {:03} device {:03} ({})",
                device.bus_number(),
                device.address(),
                self.selector
            );
            self.handle = Some(handle);
            return Ok(());
        }
        let extra = if seen_other_serial { " (only other serial numbers)" } else { "" };
        Err(UsbError::new(
            ErrorKind::Disconnected,
            format!("no USB device {}{extra}", self.selector),
        ))
    }

    fn handle(&self) -> Result<&rusb::DeviceHandle<rusb::Context>, UsbError> {
        self.handle
            .as_ref()
            .ok_or_else(|| UsbError::new(ErrorKind::Disconnected, "device not open"))
    }

    /// Drops the handle when a transfer says the device is gone.
    fn note(&mut self, e: UsbError) -> UsbError {
        if e.kind == ErrorKind::Disconnected {
            self.handle = None;
        }
        e
    }
}

impl UsbTransport for RusbTransport {
    fn control_in(
        &mut self,
        setup: ControlSetup,
        buf: &mut [u8],
        timeout: Duration,
    ) -> Result<usize, UsbError> {
        let r = self
            .handle()?
            .read_control(setup.request_type, setup.request, setup.value, setup.index, buf, timeout)
            .map_err(|e| usb_error("control IN", e));
        r.map_err(|e| self.note(e))
    }

    fn control_out(
        &mut self,
        setup: ControlSetup,
        data: &[u8],
        timeout: Duration,
    ) -> Result<usize, UsbError> {
        let r = self
            .handle()?
            .write_control(
                setup.request_type,
                setup.request,
                setup.value,
                setup.index,
                data,
                timeout,
            )
            .map_err(|e| usb_error("control OUT", e));
        r.map_err(|e| self.note(e))
    }

    fn bulk_in(
        &mut self,
        endpoint: u8,
        buf: &mut [u8],
        timeout: Duration,
    ) -> Result<usize, UsbError> {
        let r =
            self.handle()?.read_bulk(endpoint, buf, timeout).map_err(|e| usb_error("bulk IN", e));
        r.map_err(|e| self.note(e))
    }

    fn reopen(&mut self) -> Result<(), UsbError> {
        self.handle = None;
        self.find_and_open()
    }

    fn describe(&self) -> String {
        if self.location.is_empty() {
            format!("usb {}", self.selector)
        } else {
            self.location.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_are_classified() {
        assert_eq!(kind_of(rusb::Error::Timeout), ErrorKind::Timeout);
        assert_eq!(kind_of(rusb::Error::NoDevice), ErrorKind::Disconnected);
        assert_eq!(kind_of(rusb::Error::Access), ErrorKind::Permission);
        assert_eq!(kind_of(rusb::Error::Busy), ErrorKind::Busy);
        assert_eq!(kind_of(rusb::Error::Pipe), ErrorKind::Protocol);
        assert_eq!(kind_of(rusb::Error::NoMem), ErrorKind::Other);
    }

    #[test]
    fn a_missing_device_is_a_clear_disconnected_error() {
        // This machine has no USB bus (or at least no such device): libusb either fails to
        // initialise or finds nothing; both must be clean errors, never a panic.
        let sel = UsbSelector { vid: 0x1209, pid: 0xfffe, serial: Some("nope".into()) };
        match RusbTransport::open(sel) {
            Ok(_) => panic!("a device 1209:fffe should not exist"),
            Err(e) => assert!(
                matches!(e.kind, ErrorKind::Disconnected | ErrorKind::Other),
                "unexpected {e}"
            ),
        }
    }
}
