//! `fovea-gadget`: the device side of the fovea USB protocol over Linux FunctionFS, so that a
//! real kernel USB stack (a UDC such as `dummy_hcd`, or real device-controller hardware)
//! carries it to the host's `fovea_driver_usb`.
//!
//! The sensor itself is [`fovea_drivers::usb::DeviceCore`], the same implementation the
//! in-process [`MockUsbDevice`](fovea_drivers::usb::MockUsbDevice) drives: it answers the
//! vendor control requests, keeps the ROI schedule, paces and renders frames. This crate only
//! moves its bytes through the FunctionFS files.
//!
//! # Layout
//! - [`ffs`]: the FunctionFS ABI as bytes (descriptors, strings, events; pure functions).
//! - [`gadget`]: [`Gadget`], the control loop (events and SETUP requests on `ep0`) and the bulk
//!   loop (every transfer, header then payload, as one write to `ep1`) around one shared core.
//!
//! # FunctionFS behaviour worth knowing
//! - The descriptors and strings must be written to `ep0` before the UDC is bound; `ep1`
//!   exists only after that.
//! - An OUT request with a data stage is acknowledged by the kernel as soon as the data is
//!   read, so a refusal found while applying it cannot be a STALL; requests without data
//!   (`START`, `STOP`) are acknowledged or stalled after they were applied.
//! - `DISABLE`/`UNBIND` is a power-off: the core returns to its power-on state (as
//!   [`MockHandle::replug`](fovea_drivers::usb::MockHandle::replug) does), and a bulk write
//!   in flight fails (`ESHUTDOWN`) and is dropped.

pub mod ffs;
pub mod gadget;

pub use gadget::{Gadget, GadgetError};
