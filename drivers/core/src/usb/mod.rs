//! The fovea vendor USB protocol: wire format ([`protocol`]), the transport seam
//! ([`UsbTransport`]), the host side ([`UsbSensor`]), the device side ([`DeviceCore`]) and the
//! in-process mock device ([`MockUsbDevice`]).

mod device;
mod host;
mod mock;
pub mod protocol;
mod transport;

pub use device::{DeviceCore, DeviceError, DeviceSettings, Pacing, Poll, TransferKind};
pub use host::{UsbSensor, UsbSensorOptions};
pub use mock::{Fault, FaultRates, InjectedFaults, MockHandle, MockUsbDevice};
pub use transport::{ControlSetup, UsbTransport};
