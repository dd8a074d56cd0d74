//! The V4L2 selection API (`VIDIOC_G_SELECTION` / `VIDIOC_S_SELECTION`) and the buffer count
//! of a stream (`VIDIOC_QUERYBUF`), which the `v4l` crate does not wrap.
//!
//! **The one module of this crate with `unsafe` code** (the workspace denies it elsewhere).
//! Each `unsafe` block is one `ioctl(2)` on the device's file descriptor with a pointer to a
//! `#[repr(C)]` struct laid out exactly as the kernel's: our `struct v4l2_selection` (64 bytes,
//! checked at compile time below), or the `v4l` crate's bindgen `v4l2_buffer`; the kernel
//! reads and writes only within it, and the pointer does not outlive the call.
#![allow(unsafe_code)]

use std::io;

/// `V4L2_BUF_TYPE_VIDEO_CAPTURE`.
const BUF_TYPE_VIDEO_CAPTURE: u32 = 1;

/// Selection targets (`V4L2_SEL_TGT_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Target {
    /// The current crop rectangle.
    Crop = 0x0000,
    /// The default crop rectangle.
    CropDefault = 0x0001,
    /// The bounds of the crop rectangle (the sensor's active area).
    CropBounds = 0x0002,
    /// Where the cropped (and scaled) picture lands in the buffer.
    Compose = 0x0100,
}

/// A rectangle as V4L2 gives it (`struct v4l2_rect`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C)]
pub struct Rect {
    /// Left.
    pub left: i32,
    /// Top.
    pub top: i32,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

/// `struct v4l2_selection`.
#[repr(C)]
struct RawSelection {
    type_: u32,
    target: u32,
    flags: u32,
    r: Rect,
    reserved: [u32; 9],
}

const _: () = assert!(std::mem::size_of::<RawSelection>() == 64);

/// `_IOWR('V', nr, struct v4l2_selection)` on Linux (dir 3 = read|write).
const fn iowr(nr: u32) -> u32 {
    (3 << 30) | (64 << 16) | ((b'V' as u32) << 8) | nr
}
const VIDIOC_G_SELECTION: u32 = iowr(94);
const VIDIOC_S_SELECTION: u32 = iowr(95);

fn call(fd: i32, request: u32, sel: &mut RawSelection) -> io::Result<()> {
    // SAFETY: `sel` is a live, exclusively borrowed `struct v4l2_selection` (size checked
    // above) for the duration of the call; the kernel accesses only those 64 bytes.
    unsafe {
        v4l::v4l2::ioctl(
            fd,
            request as v4l::v4l2::vidioc::_IOC_TYPE,
            std::ptr::from_mut(sel).cast::<std::os::raw::c_void>(),
        )
    }
}

/// Reads a selection rectangle of the capture stream.
///
/// # Errors
/// The OS error (`ENOTTY`/`EINVAL`/`ENODATA` where the device or input has no such target).
pub fn get(fd: i32, target: Target) -> io::Result<Rect> {
    let mut sel = RawSelection {
        type_: BUF_TYPE_VIDEO_CAPTURE,
        target: target as u32,
        flags: 0,
        r: Rect::default(),
        reserved: [0; 9],
    };
    call(fd, VIDIOC_G_SELECTION, &mut sel)?;
    Ok(sel.r)
}

/// Sets the crop rectangle; returns the one the driver applied (it may round).
///
/// # Errors
/// The OS error (`EBUSY` while streaming if the size changes, `EINVAL`, ...).
pub fn set_crop(fd: i32, rect: Rect) -> io::Result<Rect> {
    set(fd, Target::Crop, rect)
}

/// Sets a selection rectangle (crop or compose); returns the one the driver applied.
///
/// # Errors
/// The OS error (`EBUSY` while streaming if the format would change, `EINVAL`, ...).
pub fn set(fd: i32, target: Target, rect: Rect) -> io::Result<Rect> {
    let mut sel = RawSelection {
        type_: BUF_TYPE_VIDEO_CAPTURE,
        target: target as u32,
        flags: 0,
        r: rect,
        reserved: [0; 9],
    };
    call(fd, VIDIOC_S_SELECTION, &mut sel)?;
    Ok(sel.r)
}

/// How many mmap capture buffers the device allocated (after `VIDIOC_REQBUFS`): the first
/// index `VIDIOC_QUERYBUF` refuses.
///
/// # Errors
/// The OS error when not even buffer 0 exists.
pub fn mmap_buffer_count(fd: i32) -> io::Result<u32> {
    let mut count = 0;
    loop {
        // SAFETY: `v4l2_buffer` is a plain C struct (integers, a timeval, a union of an
        // integer and pointers); all-zero bytes are a valid value of it.
        let mut buf: v4l::v4l_sys::v4l2_buffer = unsafe { std::mem::zeroed() };
        buf.index = count;
        buf.type_ = BUF_TYPE_VIDEO_CAPTURE;
        buf.memory = 1; // V4L2_MEMORY_MMAP
        // SAFETY: `buf` is a live, exclusively borrowed `struct v4l2_buffer` (the `v4l`
        // crate's binding of the kernel header) for the duration of the call; single-planar,
        // so the kernel follows no pointer in it.
        let r = unsafe {
            v4l::v4l2::ioctl(
                fd,
                v4l::v4l2::vidioc::VIDIOC_QUERYBUF,
                std::ptr::from_mut(&mut buf).cast::<std::os::raw::c_void>(),
            )
        };
        match r {
            Ok(()) => count += 1,
            Err(e) if count == 0 => return Err(e),
            Err(_) => return Ok(count),
        }
        if count >= 64 {
            return Ok(count);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn request_codes_match_the_kernel_headers() {
        // linux/videodev2.h: VIDIOC_G_SELECTION = 0xc040565e, VIDIOC_S_SELECTION = 0xc040565f.
        assert_eq!(VIDIOC_G_SELECTION, 0xc040_565e);
        assert_eq!(VIDIOC_S_SELECTION, 0xc040_565f);
    }

    #[test]
    fn a_non_device_is_an_error_not_a_crash() {
        let f = std::fs::File::open("/dev/null").unwrap();
        let fd = std::os::fd::AsRawFd::as_raw_fd(&f);
        assert!(get(fd, Target::CropBounds).is_err());
        assert!(mmap_buffer_count(fd).is_err());
    }
}
