//! The narrow seam between the USB host protocol and an actual USB stack.
//!
//! `rusb`'s `DeviceHandle` cannot be faked (its context wraps a raw libusb pointer), so the seam
//! sits above it: [`UsbSensor`](super::UsbSensor) speaks only to this trait, `RusbTransport`
//! (crate `fovea_driver_usb`) implements it over libusb, and [`MockUsbDevice`](super::MockUsbDevice)
//! implements it in process.

use std::time::Duration;

use crate::error::UsbError;

/// The setup stage of a control transfer (`bmRequestType`, `bRequest`, `wValue`, `wIndex`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControlSetup {
    /// `bmRequestType`.
    pub request_type: u8,
    /// `bRequest`.
    pub request: u8,
    /// `wValue`.
    pub value: u16,
    /// `wIndex`.
    pub index: u16,
}

/// A USB device link: control transfers on endpoint 0 and bulk IN transfers.
///
/// Semantics follow libusb: a bulk read returns when `buf` is full or the device ends the
/// transfer with a short (possibly zero-length) packet, whichever comes first; bytes of a
/// transfer that did not fit stay queued for the next read.
pub trait UsbTransport {
    /// Control transfer, device to host. Returns the bytes received.
    ///
    /// # Errors
    /// [`UsbError`] classified by kind: timeout, disconnected, busy, permission, protocol
    /// (the device stalled the request), other.
    fn control_in(
        &mut self,
        setup: ControlSetup,
        buf: &mut [u8],
        timeout: Duration,
    ) -> Result<usize, UsbError>;

    /// Control transfer, host to device. Returns the bytes sent.
    ///
    /// # Errors
    /// As [`control_in`](UsbTransport::control_in).
    fn control_out(
        &mut self,
        setup: ControlSetup,
        data: &[u8],
        timeout: Duration,
    ) -> Result<usize, UsbError>;

    /// Bulk transfer from `endpoint` (an IN address such as `0x81`). Returns the bytes received.
    ///
    /// # Errors
    /// As [`control_in`](UsbTransport::control_in).
    fn bulk_in(
        &mut self,
        endpoint: u8,
        buf: &mut [u8],
        timeout: Duration,
    ) -> Result<usize, UsbError>;

    /// Re-opens the device after it was disconnected (same vendor, product and serial).
    ///
    /// # Errors
    /// [`UsbError`] of kind `Disconnected` while the device is absent.
    fn reopen(&mut self) -> Result<(), UsbError>;

    /// A short description of the link for logs (bus and address, or "mock").
    fn describe(&self) -> String;
}

impl<T: UsbTransport + ?Sized> UsbTransport for Box<T> {
    fn control_in(
        &mut self,
        setup: ControlSetup,
        buf: &mut [u8],
        timeout: Duration,
    ) -> Result<usize, UsbError> {
        (**self).control_in(setup, buf, timeout)
    }
    fn control_out(
        &mut self,
        setup: ControlSetup,
        data: &[u8],
        timeout: Duration,
    ) -> Result<usize, UsbError> {
        (**self).control_out(setup, data, timeout)
    }
    fn bulk_in(
        &mut self,
        endpoint: u8,
        buf: &mut [u8],
        timeout: Duration,
    ) -> Result<usize, UsbError> {
        (**self).bulk_in(endpoint, buf, timeout)
    }
    fn reopen(&mut self) -> Result<(), UsbError> {
        (**self).reopen()
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
}
