"""Receives fovea-bridge's ROS 2 publications over zenoh and decodes them without fovea's code.

The CDR payloads are decoded by `rosbags` (its ROS 2 Jazzy type store), the attachments by the
`eclipse-zenoh` deserialiser, and the type hashes in the key expressions are recomputed by
`rosbags`. Writes one JSON document (the decoded fields of every sample) for the Rust test
that compares them with the frames the daemon published.

    python ros2_check.py --connect tcp/127.0.0.1:7447 --domain 0 --topics T1,T2 --samples 30 OUT
"""

import argparse
import json
import sys
import threading
import zlib

import zenoh
import zenoh.ext as ze
from rosbags.typesys import Stores, get_typestore

TYPES = {
    "sensor_msgs::msg::dds_::Image_": "sensor_msgs/msg/Image",
    "sensor_msgs::msg::dds_::RegionOfInterest_": "sensor_msgs/msg/RegionOfInterest",
}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--topics", required=True, help="ROS topic names, comma-separated")
    ap.add_argument("--samples", type=int, default=30)
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("out")
    a = ap.parse_args()

    store = get_typestore(Stores.ROS2_JAZZY)
    wanted = [t.strip("/") for t in a.topics.split(",")]
    got: dict[str, list] = {t: [] for t in wanted}
    unexpected: list[str] = []
    lock = threading.Lock()
    done = threading.Event()

    def on_sample(s: zenoh.Sample) -> None:
        key = str(s.key_expr)
        parts = key.split("/")
        # <domain>/<topic...>/<dds type>/<hash>
        topic = "/".join(parts[1:-2])
        with lock:
            if topic not in got:
                unexpected.append(key)
                return
            if len(got[topic]) >= a.samples:
                return
            got[topic].append((key, s.payload.to_bytes(), s.attachment))
            if all(len(v) >= a.samples for v in got.values()):
                done.set()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([a.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    sub = session.declare_subscriber(f"{a.domain}/**", on_sample)
    finished = done.wait(a.timeout)
    tokens = [str(r.ok.key_expr) for r in session.liveliness().get(f"@ros2_lv/{a.domain}/**") if r.ok]
    sub.undeclare()
    session.close()
    if not finished:
        counts = {t: len(v) for t, v in got.items()}
        print(f"ros2_check: timed out after {a.timeout} s with {counts}", file=sys.stderr)
        return 1

    report = {"tokens": tokens, "unexpected": unexpected, "topics": {}}
    for topic, samples in got.items():
        rows = []
        for key, payload, attachment in samples:
            dds_type, type_hash = key.split("/")[-2:]
            ros_type = TYPES[dds_type]
            msg = store.deserialize_cdr(payload, ros_type)
            row = {
                "key": key,
                "type": ros_type,
                "hash_matches": type_hash == store.hash_rihs01(ros_type),
                "encapsulation": payload[:4].hex(),
                "reserialized_equal": bytes(store.serialize_cdr(msg, ros_type)) == payload,
            }
            if attachment is None:
                row["attachment"] = None
            else:
                raw = attachment.to_bytes()
                seq, ts, gid = ze.z_deserialize(tuple[ze.Int64, ze.Int64, bytes], attachment)
                row["attachment"] = {"len": len(raw), "sequence": seq, "timestamp_ns": ts, "gid": gid.hex()}
            if ros_type == "sensor_msgs/msg/Image":
                row.update(
                    sec=msg.header.stamp.sec,
                    nanosec=msg.header.stamp.nanosec,
                    frame_id=msg.header.frame_id,
                    height=msg.height,
                    width=msg.width,
                    encoding=msg.encoding,
                    is_bigendian=msg.is_bigendian,
                    step=msg.step,
                    data_len=len(msg.data),
                    data_crc32=zlib.crc32(bytes(msg.data)),
                )
            else:
                row.update(
                    x_offset=msg.x_offset,
                    y_offset=msg.y_offset,
                    height=msg.height,
                    width=msg.width,
                    do_rectify=bool(msg.do_rectify),
                )
            rows.append(row)
        report["topics"]["/" + topic] = rows
    with open(a.out, "w") as f:
        json.dump(report, f, indent=1)
    print(f"ros2_check: {sum(len(v) for v in got.values())} samples on {len(got)} topics, {len(tokens)} tokens")
    return 0


if __name__ == "__main__":
    sys.exit(main())
