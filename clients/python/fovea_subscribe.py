#!/usr/bin/env python3
"""Receive fovead frames from Python, zero-copy, with the upstream iceoryx2 package.

Written from docs/wire-format.md alone. Needs exactly `iceoryx2==0.10.0` (pip) and must run as
the daemon's user with the daemon's iceoryx2 config (root path and prefix).

    python3 fovea_subscribe.py --camera mock0 --stream roi --frames 10 [--iceoryx2-config FILE]

Prints one JSON object per frame: the header fields and the CRC-32 of the pixels.
"""

import argparse
import ctypes
import json
import sys
import zlib

import iceoryx2 as iox2

c_u32, c_u64, c_f32 = ctypes.c_uint32, ctypes.c_uint64, ctypes.c_float


class WireRect(ctypes.Structure):
    _fields_ = [("x", c_u32), ("y", c_u32), ("width", c_u32), ("height", c_u32)]


class FrameHeader(ctypes.Structure):
    """fovea.FrameHeader.v1: 192 bytes, 8-byte aligned, little-endian (docs/wire-format.md)."""

    _fields_ = [
        ("camera_name", ctypes.c_uint8 * 32),
        ("camera_id", c_u32),
        ("stream", c_u32),
        ("sequence", c_u64),
        ("capture_timestamp_ns", c_u64),
        ("publish_timestamp_ns", c_u64),
        ("sensor_width", c_u32),
        ("sensor_height", c_u32),
        ("roi", WireRect),
        ("width", c_u32),
        ("height", c_u32),
        ("stride", c_u32),
        ("pixel_format", c_u32),
        ("scale", c_f32),
        ("budget_fraction", c_f32),
        ("plan_id", c_u64),
        ("plan_source_sequence", c_u64),
        ("driver_sequence", c_u64),
        ("flags", c_u32),
        ("reserved0", c_u32),
        ("run_id", c_u64),
        ("publish_index", c_u64),
        ("reserved", c_u64 * 4),
    ]

    @staticmethod
    def type_name() -> str:
        return "fovea.FrameHeader.v1"


assert ctypes.sizeof(FrameHeader) == 192 and ctypes.alignment(FrameHeader) == 8


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--camera", default="mock0")
    ap.add_argument("--stream", choices=["ffov", "roi"], default="roi")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--timeout", type=float, default=5.0, help="seconds without a frame before giving up")
    ap.add_argument("--iceoryx2-config", help="the daemon's iceoryx2 TOML (default: iceoryx2's lookup)")
    args = ap.parse_args()

    builder = iox2.NodeBuilder.new().name(iox2.NodeName.new("fovea_py_client"))
    if args.iceoryx2_config:
        builder = builder.config(iox2.config.from_file(iox2.FilePath.new(args.iceoryx2_config)))
    node = builder.create(iox2.ServiceType.Ipc)

    name = iox2.ServiceName.new(f"fovea/{args.camera}/{args.stream}")
    # The payload is a dynamic slice of u8; the user header is the FrameHeader above. Open, never
    # create: the daemon creates every service with its QoS.
    service = node.service_builder(name).publish_subscribe(iox2.Slice[ctypes.c_uint8]).user_header(FrameHeader).open()
    subscriber = service.subscriber_builder().create()
    # The event service of the same name wakes us when a frame was published.
    event = node.service_builder(name).event().open()
    listener = event.listener_builder().create()
    waitset = iox2.WaitSetBuilder.new().create(iox2.ServiceType.Ipc)
    guard = waitset.attach_notification(listener)

    received = 0
    idle = 0.0
    while received < args.frames:
        _ready, result = waitset.wait_and_process_with_timeout(iox2.Duration.from_millis(100))
        if result in (iox2.WaitSetRunResult.TerminationRequest, iox2.WaitSetRunResult.Interrupt):
            return 130
        listener.try_wait()  # drain the events, or the next wait returns at once
        got = False
        while received < args.frames:
            sample = subscriber.receive()
            if sample is None:
                break
            got = True
            h = sample.user_header().contents  # a ctypes view into shared memory
            pixels = sample.payload().as_memory_view()  # zero-copy memoryview of the pixels
            record = {
                "camera": bytes(h.camera_name).split(b"\0", 1)[0].decode(),
                "stream": h.stream,
                "sequence": h.sequence,
                "driver_sequence": h.driver_sequence,
                "roi": [h.roi.x, h.roi.y, h.roi.width, h.roi.height],
                "size": [h.width, h.height, h.stride],
                "pixel_format": h.pixel_format.to_bytes(4, "little").decode(),
                "plan_id": h.plan_id,
                "run_id": h.run_id,
                "publish_index": h.publish_index,
                "bytes": len(pixels),
                "crc32": zlib.crc32(pixels),
            }
            print(json.dumps(record), flush=True)
            del pixels, h, sample  # hand the sample back (a subscriber may hold only a few)
            received += 1
        idle = 0.0 if got else idle + 0.1
        if idle > args.timeout:
            print(f"fovea_subscribe: no frame for {args.timeout} s", file=sys.stderr)
            return 1
    del guard
    return 0


if __name__ == "__main__":
    sys.exit(main())
