//! Frame loans without a zero-fill: **one of the workspace's two library modules with
//! `unsafe` code** (the workspace denies it elsewhere; the other is
//! `drivers/v4l2/src/selection.rs`, and `tests/zero_copy.rs` has a test-only allocator).
//!
//! iceoryx2's `loan_slice` writes every byte of a sample before handing it out (a default
//! value per element), and the driver then overwrites all of them: one extra full-frame write
//! per frame, 37.7 MB at the 200 MP profile's size. A frame loan here takes the sample with
//! `loan_slice_uninit` instead and lends its bytes to the writer as `&mut [u8]`.
//!
//! Why that is sound: a sample's payload lies in a POSIX shared-memory segment that iceoryx2
//! maps from a tmpfs file. Every byte of it has a value: the kernel fills fresh pages with
//! zeros, and a recycled sample holds what an earlier frame left there. `u8` has no invalid bit
//! pattern, so reading such memory as `u8` (which the writer may do) is defined, and it is
//! only "uninitialised" to Rust's type system, which cannot see what the mapping holds. The
//! invariant the daemon keeps instead of the zero-fill: **the driver writes every byte of the
//! payload it asks for** (`FrameSink::frame_buffer`), so no byte of a published frame comes
//! from an earlier one. Debug builds check that by filling every loan with [`POISON`] first:
//! the tests compare published frames byte for byte with the scene, and any byte a driver left
//! unwritten would show as poison.

#![allow(unsafe_code)]

use std::mem::MaybeUninit;

use iceoryx2::prelude::ipc;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::sample_mut_uninit::SampleMutUninit;

use crate::wire::FrameHeader;

/// The byte every frame loan is filled with in debug builds before the writer gets it.
pub const POISON: u8 = 0xA5;

/// Whether loans are poisoned (debug builds).
pub const POISONED: bool = cfg!(debug_assertions);

/// A loaned frame sample whose payload has not been written by iceoryx2.
pub(crate) type UninitSample = SampleMutUninit<ipc::Service, [MaybeUninit<u8>], FrameHeader>;

/// The loan's payload as bytes, as they are (see [`poison`]).
pub(crate) fn payload_mut(sample: &mut UninitSample) -> &mut [u8] {
    let bytes = sample.payload_mut();
    // SAFETY: `MaybeUninit<u8>` has the size and alignment of `u8`, so the pointer and length
    // describe the same bytes. Those bytes are mapped shared memory, each holding a value (zero
    // from the kernel, or an earlier frame's): see the module documentation.
    unsafe { std::slice::from_raw_parts_mut(bytes.as_mut_ptr().cast::<u8>(), bytes.len()) }
}

/// Poisons a fresh loan in debug builds (nothing in release builds).
pub(crate) fn poison(sample: &mut UninitSample) {
    if POISONED {
        payload_mut(sample).fill(POISON);
    }
}

/// The loan, ready to send: its payload is what the writer left in it.
pub(crate) fn assume_written(sample: UninitSample) -> SampleMut<ipc::Service, [u8], FrameHeader> {
    // SAFETY: every byte of the payload holds a value (module documentation); `u8` accepts
    // any of them.
    unsafe { sample.assume_init() }
}
