//! Camera drivers for fovea: the dual-stream [`Sensor`] seam, the fovea USB protocol and the
//! in-process mock USB device.
//!
//! This crate links no system library: the libusb-backed transport lives in `fovea_driver_usb`,
//! so everything here builds and is tested anywhere.
//!
//! # Layout
//! - [`sensor`]: [`Sensor`], [`FrameSink`], stream configuration, frame metadata, ROI schedules.
//! - [`error`]: [`ErrorKind`] and the error types classified by it.
//! - [`usb`]: protocol codec, [`UsbTransport`](usb::UsbTransport),
//!   [`UsbSensor`](usb::UsbSensor), [`DeviceCore`](usb::DeviceCore),
//!   [`MockUsbDevice`](usb::MockUsbDevice).
//! - [`soft`]: [`SoftSensor`](soft::SoftSensor), software foveation (FFoV by downsampling, ROI
//!   by cropping) over any [`FrameSource`](soft::FrameSource), with format conversion.
//! - [`replay`]: [`ReplaySource`](replay::ReplaySource), image folders and Y4M files.
//! - [`schedule`]: plan validation and the ROI schedule by sequence, the one implementation
//!   the mock device, the software sensor and the evaluation use.
//! - [`clock`]: CLOCK_MONOTONIC helpers.

pub mod clock;
pub mod error;
pub mod replay;
pub mod schedule;
pub mod sensor;
pub mod soft;
pub mod usb;

pub use error::{ErrorKind, SensorError, UsbError};
pub use fovea_scene::PixelRect;
pub use schedule::{Applied, PlanError, PlanLimits, RoiScheduler, validate_plan};
pub use sensor::{
    FrameMeta, FrameSink, PixelFormat, RoiSchedule, RoiTarget, Sensor, SensorCounters, SensorInfo,
    SinkError, StreamConfig, StreamKind, VecSink, flags, validate_schedule,
};
