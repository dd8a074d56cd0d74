//! Error types of the drivers, each classified into one shared [`ErrorKind`] so that generic
//! code (the daemon's capture loop) can decide what to do without knowing the driver.

use crate::sensor::SinkError;
use crate::usb::protocol::ProtocolError;

/// What kind of failure an error is, for retry policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// Nothing arrived in time; the link may still be fine.
    Timeout,
    /// The device is gone (unplugged, reset, or never found); reconnect.
    Disconnected,
    /// The device is in use by someone else.
    Busy,
    /// The process may not open the device (udev rule, group, `DeviceAllow=`).
    Permission,
    /// Bytes arrived but make no sense (bad magic, CRC, length); one frame or request is lost.
    Protocol,
    /// Anything else.
    Other,
}

impl ErrorKind {
    /// Lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            ErrorKind::Timeout => "timeout",
            ErrorKind::Disconnected => "disconnected",
            ErrorKind::Busy => "busy",
            ErrorKind::Permission => "permission",
            ErrorKind::Protocol => "protocol",
            ErrorKind::Other => "other",
        }
    }
}

/// A failed USB operation.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{kind:?}: {message}")]
pub struct UsbError {
    /// Classification.
    pub kind: ErrorKind,
    /// What failed, for people.
    pub message: String,
}

impl UsbError {
    /// An error of `kind`.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        Self { kind, message: message.into() }
    }

    /// Classification.
    pub const fn kind(&self) -> ErrorKind {
        self.kind
    }
}

/// Any failure of a [`Sensor`](crate::Sensor).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SensorError {
    /// The USB link failed.
    #[error("USB: {0}")]
    Usb(#[from] UsbError),
    /// The device sent something malformed.
    #[error("protocol: {0}")]
    Protocol(#[from] ProtocolError),
    /// The frame sink could not take the frame.
    #[error("sink: {0}")]
    Sink(#[from] SinkError),
    /// The requested configuration or plan is invalid for this sensor.
    #[error("invalid request: {0}")]
    Invalid(String),
    /// Streaming was requested before [`Sensor::configure`](crate::Sensor::configure).
    #[error("the sensor is not configured")]
    NotConfigured,
    /// A camera or file source (V4L2, replay) failed.
    #[error("{driver}: {message}")]
    Device {
        /// Driver name.
        driver: &'static str,
        /// Classification.
        kind: ErrorKind,
        /// What failed, with the OS error where there is one.
        message: String,
    },
}

impl SensorError {
    /// A [`SensorError::Device`].
    pub fn device(driver: &'static str, kind: ErrorKind, message: impl Into<String>) -> Self {
        SensorError::Device { driver, kind, message: message.into() }
    }
}

impl SensorError {
    /// Classification.
    pub fn kind(&self) -> ErrorKind {
        match self {
            SensorError::Usb(e) => e.kind,
            SensorError::Protocol(_) => ErrorKind::Protocol,
            SensorError::Sink(e) => e.kind(),
            SensorError::Invalid(_) | SensorError::NotConfigured => ErrorKind::Other,
            SensorError::Device { kind, .. } => *kind,
        }
    }
}
