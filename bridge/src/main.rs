//! `fovea-bridge`: a camera's shared-memory streams over zenoh, and back into shared memory on
//! another host.
//!
//! On the camera host (default mode) it subscribes to `fovea/<camera>/{ffov, roi, composite,
//! plan, stats, detections, tracks}` through `fovea_shm` and publishes each sample on the zenoh
//! key expression of the same name, in the wire format (`fovea_bridge` docs). With `--to-shm`
//! (the remote host) it subscribes to those key expressions and republishes every sample into
//! that host's iceoryx2 under the same service names and types, so `fovea stat`, `fovea
//! snapshot`, the Python client and any shared-memory client work there unchanged.
//!
//! Frames go with zenoh's congestion control `Drop` (latest wins on a congested link, like
//! the shared-memory services), plans, stats, detections and tracks with `Block` (none lost).
//!
//! With `--ros2` the camera end also publishes each frame as a ROS 2 `sensor_msgs/msg/Image`
//! and each ROI frame's window as `sensor_msgs/msg/RegionOfInterest`, on the key expressions
//! and with the attachments of `rmw_zenoh`, so ROS 2 nodes on zenoh subscribe to them
//! (`fovea_bridge::ros2`).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::Parser;
use fovea_bridge::ros2::{self, RosName};
use fovea_bridge::{
    JPEG_FRAME_TYPE, Message, Pixels, TOPICS, camera_keys, check_type, decode, decode_frame,
    decode_frame_jpeg, encode_frame, encode_frame_jpeg, encode_message, is_frame, key, type_name,
};
use fovea_shm::wire::{BRIDGE_STREAMS, BridgeStats, BridgeStream, FrameHeader, bridge_direction};
use fovea_shm::wire::{DetectionsMsg, RoiPlan, Stats, TracksMsg};
use fovea_shm::{
    CameraName, FramePublisher, FrameSubscriber, Listens, MessagePublisher, MessageSubscriber, Qos,
    Shm, ShmConfig, ShmError, Topic,
};
use zenoh::Wait as _;
use zenoh::qos::CongestionControl;

#[derive(Debug, Parser)]
#[command(name = "fovea-bridge", version, about = "fovea's shared-memory streams over zenoh")]
struct Args {
    /// Camera whose streams are bridged.
    #[arg(long, default_value = "mock0")]
    camera: String,
    /// Receive from zenoh and republish into this host's shared memory (the remote end).
    #[arg(long)]
    to_shm: bool,
    /// zenoh endpoints to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long)]
    listen: Vec<String>,
    /// zenoh endpoints to connect to, e.g. tcp/192.168.1.10:7447 (repeatable).
    #[arg(long)]
    connect: Vec<String>,
    /// Find peers by zenoh's multicast scouting too (off: only --listen/--connect).
    #[arg(long)]
    scout: bool,
    /// iceoryx2 config file (root path, prefix) of this host's domain. Also $FOVEA_IOX2_CONFIG.
    #[arg(long, env = "FOVEA_IOX2_CONFIG")]
    iceoryx2_config: Option<PathBuf>,
    /// With --to-shm: subscribers each republished service takes.
    #[arg(long, default_value_t = 8)]
    max_subscribers: usize,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
    /// Seconds between the bridge's log lines of what it carried.
    #[arg(long, default_value_t = 5.0)]
    report: f64,
    /// Send frames as JPEG of this quality (1-100): `80` for every frame stream, `roi=90` for
    /// one (repeatable). Default: raw, bit for bit (a LAN).
    #[arg(long, value_name = "[STREAM=]QUALITY")]
    jpeg: Vec<String>,
    /// Send at most this many frames a second: `10` for every frame stream, `ffov=5` for one
    /// (repeatable). Frames in between are skipped (latest wins).
    #[arg(long, value_name = "[STREAM=]FPS")]
    max_fps: Vec<String>,
    /// Also publish the frames for ROS 2 nodes on zenoh (rmw_zenoh): `sensor_msgs/msg/Image` on
    /// <namespace>/<camera>/{ffov,roi,composite}/image_raw and each ROI frame's sensor window
    /// as `sensor_msgs/msg/RegionOfInterest` on <namespace>/<camera>/roi/window. Raw pixels,
    /// whatever --jpeg says; --max-fps applies.
    #[arg(long)]
    ros2: bool,
    /// ROS 2 domain id of --ros2.
    #[arg(long, env = "ROS_DOMAIN_ID", default_value_t = 0)]
    ros_domain: u32,
    /// ROS 2 namespace of --ros2's topics.
    #[arg(long, default_value = "/fovea")]
    ros_namespace: String,
}

/// Per frame stream (ffov, roi, composite): what `--jpeg` or `--max-fps` set.
fn per_stream<T: std::str::FromStr + Copy>(
    values: &[String],
    what: &str,
    ok: impl Fn(T) -> bool,
) -> anyhow::Result<[Option<T>; 3]> {
    let mut out = [None; 3];
    for v in values {
        let (streams, value) = match v.split_once('=') {
            Some((s, v)) => (vec![s], v),
            None => (vec!["ffov", "roi", "composite"], v.as_str()),
        };
        let parsed: T = value
            .parse()
            .ok()
            .filter(|&x| ok(x))
            .ok_or_else(|| anyhow::anyhow!("--{what} {v}: not a valid value"))?;
        for s in streams {
            let i = ["ffov", "roi", "composite"]
                .iter()
                .position(|&n| n == s)
                .ok_or_else(|| anyhow::anyhow!("--{what} {v}: streams are ffov, roi, composite"))?;
            out[i] = Some(parsed);
        }
    }
    Ok(out)
}

fn stream_slot(topic: Topic) -> Option<usize> {
    match topic {
        Topic::Ffov => Some(0),
        Topic::Roi => Some(1),
        Topic::Composite => Some(2),
        _ => None,
    }
}

/// What went through, per topic.
#[derive(Debug, Default, Clone, Copy)]
struct Carried {
    samples: u64,
    /// On the link: fovea's samples and, with --ros2, the ROS 2 messages made of them.
    bytes: u64,
    /// ROS 2 messages sent (--ros2): images, and windows for the ROI.
    ros_messages: u64,
    refused: u64,
    /// Frames left out by --max-fps.
    skipped: u64,
    /// Time spent compressing (--jpeg).
    encode_ns: u64,
}

/// The bridge's statistics message: what `report` logs, for `fovea stat` on this host.
fn bridge_stats(carried: &[(Topic, Carried)], direction: u32, started: Instant) -> BridgeStats {
    let mut s = BridgeStats {
        timestamp_ns: monotonic_ns(),
        uptime_ns: started.elapsed().as_nanos() as u64,
        direction,
        ..BridgeStats::default()
    };
    for (topic, c) in carried {
        if let Some(i) = BRIDGE_STREAMS.iter().position(|&n| n == topic.suffix()) {
            s.streams[i] = BridgeStream {
                samples: c.samples,
                bytes: c.bytes,
                skipped: c.skipped,
                refused: c.refused,
                encode_ns: c.encode_ns,
            };
        }
    }
    s
}

/// CLOCK_MONOTONIC nanoseconds, as every timestamp on the wire.
fn monotonic_ns() -> u64 {
    let ts = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// CLOCK_REALTIME nanoseconds.
fn realtime_ns() -> u64 {
    let ts = rustix::time::clock_gettime(rustix::time::ClockId::Realtime);
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// CLOCK_REALTIME minus CLOCK_MONOTONIC now (read again for every frame, so a clock step by
/// NTP shows in the next stamp).
fn realtime_minus_monotonic_ns() -> i64 {
    let mono = monotonic_ns();
    realtime_ns() as i64 - mono as i64
}

fn report(carried: &[(Topic, Carried)], direction: &str) {
    let parts: Vec<String> = carried
        .iter()
        .filter(|(_, c)| c.samples + c.refused > 0)
        .map(|(t, c)| {
            let mut extra = String::new();
            if c.refused > 0 {
                extra.push_str(&format!(", {} refused", c.refused));
            }
            if c.skipped > 0 {
                extra.push_str(&format!(", {} skipped by --max-fps", c.skipped));
            }
            if c.ros_messages > 0 {
                extra.push_str(&format!(", {} as ROS 2 messages", c.ros_messages));
            }
            if c.encode_ns > 0 && c.samples > 0 {
                let ms = c.encode_ns as f64 / 1e6 / c.samples as f64;
                extra.push_str(&format!(", JPEG {ms:.2} ms a frame"));
            }
            format!("{} {} ({:.1} MB{extra})", t.suffix(), c.samples, c.bytes as f64 / 1e6)
        })
        .collect();
    tracing::info!(
        "{direction}: {}",
        if parts.is_empty() { "nothing yet".into() } else { parts.join(", ") }
    );
}

fn zenoh_session(a: &Args) -> anyhow::Result<zenoh::Session> {
    let list = |v: &[String]| {
        format!("[{}]", v.iter().map(|e| format!("{e:?}")).collect::<Vec<_>>().join(","))
    };
    let mut c = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| {
        c.insert_json5(k, v).map_err(|e| anyhow::anyhow!("zenoh config {k} = {v}: {e}"))
    };
    set(&mut c, "mode", "\"peer\"")?;
    set(&mut c, "listen/endpoints", &list(&a.listen))?;
    set(&mut c, "connect/endpoints", &list(&a.connect))?;
    set(&mut c, "scouting/multicast/enabled", if a.scout { "true" } else { "false" })?;
    zenoh::open(c).wait().map_err(|e| anyhow::anyhow!("opening the zenoh session: {e}"))
}

/// A shared-memory subscriber of one topic, opened once the daemon serves it.
enum Source {
    Frames(FrameSubscriber),
    Plan(MessageSubscriber<RoiPlan>),
    Stats(MessageSubscriber<Stats>),
    Detections(MessageSubscriber<DetectionsMsg>),
    Tracks(MessageSubscriber<TracksMsg>),
}

impl Source {
    fn open(shm: &Shm, camera: &CameraName, topic: Topic) -> Result<Self, ShmError> {
        Ok(match topic {
            Topic::Ffov | Topic::Roi | Topic::Composite => {
                Self::Frames(shm.frame_subscriber(camera, topic)?)
            }
            Topic::Plan => Self::Plan(shm.plan_subscriber(camera)?),
            Topic::Stats => Self::Stats(shm.stats_subscriber(camera)?),
            Topic::Detections => Self::Detections(shm.detections_subscriber(camera)?),
            Topic::Tracks => Self::Tracks(shm.tracks_subscriber(camera)?),
            // Not carried: each bridge's statistics stay on its own host.
            Topic::Bridge => return Err(ShmError::NotFound { service: key(camera, topic) }),
        })
    }

    fn listens(&self) -> &dyn Listens {
        match self {
            Self::Frames(s) => s,
            Self::Plan(s) => s,
            Self::Stats(s) => s,
            Self::Detections(s) => s,
            Self::Tracks(s) => s,
        }
    }

    /// Hands every waiting sample to `each`: frames in place, messages as wire bytes.
    fn drain(&self, each: &mut dyn FnMut(Item<'_>)) -> Result<(), ShmError> {
        match self {
            Self::Frames(s) => {
                while let Some(f) = s.try_next()? {
                    let (h, px) = f.parts();
                    each(Item::Frame(h, px));
                }
            }
            Self::Plan(s) => drain_messages(s, each)?,
            Self::Stats(s) => drain_messages(s, each)?,
            Self::Detections(s) => drain_messages(s, each)?,
            Self::Tracks(s) => drain_messages(s, each)?,
        }
        Ok(())
    }
}

/// One sample taken from shared memory.
enum Item<'a> {
    Frame(&'a FrameHeader, &'a [u8]),
    Message(Vec<u8>),
}

fn drain_messages<T>(
    s: &MessageSubscriber<T>,
    each: &mut dyn FnMut(Item<'_>),
) -> Result<(), ShmError>
where
    T: core::fmt::Debug
        + Copy
        + iceoryx2::prelude::ZeroCopySend
        + zerocopy::IntoBytes
        + zerocopy::Immutable
        + 'static,
{
    while let Some(m) = s.try_next()? {
        each(Item::Message(encode_message(&m).to_vec()));
    }
    Ok(())
}

/// One rmw_zenoh-style publisher: its zenoh publisher, GID and sequence number.
struct RosPublisher {
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: [u8; 16],
    sequence: i64,
}

impl RosPublisher {
    /// Publishes one CDR message (zenoh takes the buffer as it is) with its attachment;
    /// returns the bytes sent.
    fn put(&mut self, cdr: Vec<u8>) -> Result<u64, String> {
        self.sequence += 1;
        let sent = realtime_ns() as i64;
        let attachment = ros2::attachment(self.sequence, sent, self.gid).to_vec();
        let len = (cdr.len() + ros2::ATTACHMENT_LEN) as u64;
        self.publisher.put(cdr).attachment(attachment).wait().map_err(|e| e.to_string())?;
        Ok(len)
    }
}

/// --ros2: the ROS 2 publishers of the frame streams and their graph tokens.
struct RosOut {
    /// Per frame stream (ffov, roi, composite): the image publisher.
    images: Vec<RosPublisher>,
    /// The ROI's window publisher.
    window: RosPublisher,
    /// Kept so the ROS 2 graph sees the node and its publishers while the bridge runs.
    _tokens: Vec<zenoh::liveliness::LivelinessToken>,
    frame_id: String,
    /// Streams whose pixel format has no ROS encoding (warned once).
    refused_format: [bool; 3],
}

impl RosOut {
    fn new(session: &zenoh::Session, a: &Args, camera: &CameraName) -> anyhow::Result<Self> {
        let ns = RosName::new(&a.ros_namespace).context("--ros-namespace")?;
        let domain = a.ros_domain;
        let zid = session.zid();
        let zid_text = zid.to_string();
        // A camera name may hold '-' or start with a digit, which ROS names may not.
        let cam = ros2::name_part(camera.as_str());
        let cam = cam.as_str();
        let node = format!("fovea_bridge_{cam}");
        let node_id = 0;
        let mut tokens = vec![ros2::node_token(domain, &zid_text, node_id, &ns, &node)];
        let mut entity = 0;
        let mut declare = |parts: &[&str], ty: &ros2::RosType| -> anyhow::Result<RosPublisher> {
            entity += 1;
            let topic =
                ns.join(parts).with_context(|| format!("the ROS 2 topic of camera {camera}"))?;
            let key = ros2::data_key(domain, &topic, ty);
            tokens.push(ros2::publisher_token(
                domain, &zid_text, node_id, entity, &ns, &node, &topic, ty,
            ));
            let publisher = session
                .declare_publisher(key.clone())
                .congestion_control(CongestionControl::Drop)
                .express(true)
                .wait()
                .map_err(|e| anyhow::anyhow!("declaring {key}: {e}"))?;
            tracing::info!(topic = topic.as_str(), ty = ty.name, key = %key, "ROS 2 publisher");
            Ok(RosPublisher { publisher, gid: ros2::gid(zid.to_le_bytes(), entity), sequence: 0 })
        };
        let images = ["ffov", "roi", "composite"]
            .iter()
            .map(|s| declare(&[cam, s, "image_raw"], &ros2::IMAGE))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let window = declare(&[cam, "roi", "window"], &ros2::REGION_OF_INTEREST)?;
        let tokens = tokens
            .into_iter()
            .map(|t| {
                session
                    .liveliness()
                    .declare_token(t.clone())
                    .wait()
                    .map_err(|e| anyhow::anyhow!("declaring the liveliness token {t}: {e}"))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        Ok(Self {
            images,
            window,
            _tokens: tokens,
            frame_id: cam.to_owned(),
            refused_format: [false; 3],
        })
    }

    /// Publishes frame `h`/`px` of stream `slot` (and the window of a ROI frame); returns the
    /// messages and bytes sent.
    fn publish(&mut self, slot: usize, h: &FrameHeader, px: &[u8]) -> Result<(u64, u64), String> {
        // CLOCK_MONOTONIC capture time as CLOCK_REALTIME, the clock of ROS 2 stamps.
        let stamp = h.capture_timestamp_ns.saturating_add_signed(realtime_minus_monotonic_ns());
        // One copy of the pixels, into the message zenoh then sends.
        let mut image = Vec::with_capacity(px.len() + 64);
        match ros2::image_cdr(h, px, stamp, &self.frame_id, &mut image) {
            Ok(()) => {}
            Err(e @ fovea_bridge::CodecError::Format { .. }) => {
                if !std::mem::replace(&mut self.refused_format[slot], true) {
                    tracing::warn!(error = %e, "ROS 2: no image of this stream");
                }
                return Ok((0, 0));
            }
            Err(e) => return Err(e.to_string()),
        }
        let mut bytes = 0;
        let mut messages = 0;
        if slot == 1 {
            let mut window = Vec::new();
            ros2::region_cdr(&h.roi, &mut window);
            bytes += self.window.put(window)?;
            messages += 1;
        }
        bytes += self.images[slot].put(image)?;
        Ok((messages + 1, bytes))
    }
}

/// The camera host: shared memory → zenoh.
fn to_zenoh(
    a: &Args,
    shm: &Shm,
    camera: &CameraName,
    stop: &AtomicBool,
    end: Option<Instant>,
) -> anyhow::Result<()> {
    let session = zenoh_session(a)?;
    let mut outs = Vec::new();
    for topic in TOPICS {
        let congestion =
            if is_frame(topic) { CongestionControl::Drop } else { CongestionControl::Block };
        let p = session
            .declare_publisher(key(camera, topic))
            .congestion_control(congestion)
            .express(is_frame(topic))
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring {}: {e}", key(camera, topic)))?;
        outs.push((topic, p, None::<Source>, Carried::default()));
    }
    tracing::info!(
        camera = %camera,
        listen = ?a.listen,
        connect = ?a.connect,
        "bridging shared memory to zenoh ({})",
        camera_keys(camera)
    );
    let started = Instant::now();
    let own_stats = shm.bridge_stats_publisher(camera, Qos::stats(8))?;
    let jpeg = per_stream::<u8>(&a.jpeg, "jpeg", |q| (1..=100).contains(&q))?;
    let max_fps = per_stream::<f64>(&a.max_fps, "max-fps", |f| f.is_finite() && f > 0.0)?;
    let mut last_sent: [Option<Instant>; 3] = [None; 3];
    let mut ros = if a.ros2 { Some(RosOut::new(&session, a, camera)?) } else { None };
    let mut next_open = Instant::now();
    let mut next_report = Instant::now() + Duration::from_secs_f64(a.report);
    let mut scratch = Vec::new();
    while !stop.load(Ordering::Relaxed) && end.is_none_or(|e| Instant::now() < e) {
        if Instant::now() >= next_open {
            // Services appear when the daemon (or `fovea composite`) starts.
            next_open = Instant::now() + Duration::from_secs(1);
            for (topic, _, source, _) in outs.iter_mut().filter(|o| o.2.is_none()) {
                match Source::open(shm, camera, *topic) {
                    Ok(s) => {
                        tracing::info!("subscribed to {}", key(camera, *topic));
                        *source = Some(s);
                    }
                    Err(ShmError::NotFound { .. }) => {}
                    Err(e) => {
                        tracing::warn!(error = %e, "cannot subscribe to {}", key(camera, *topic))
                    }
                }
            }
        }
        let sources: Vec<&dyn Listens> =
            outs.iter().filter_map(|o| o.2.as_ref().map(Source::listens)).collect();
        if sources.is_empty() {
            std::thread::sleep(Duration::from_millis(100));
            continue;
        }
        fovea_shm::wait_any(&sources, Duration::from_millis(100))?;
        for (topic, publisher, source, carried) in &mut outs {
            let Some(source) = source else { continue };
            let mut failed = None;
            let slot = stream_slot(*topic);
            let (quality, fps) = slot.map_or((None, None), |i| (jpeg[i], max_fps[i]));
            let topic = *topic;
            let mut each = |item: Item<'_>| {
                let now = Instant::now();
                let (bytes, attachment) = match item {
                    Item::Message(bytes) => (bytes, type_name(topic)),
                    Item::Frame(h, px) => {
                        if let (Some(i), Some(fps)) = (slot, fps) {
                            if last_sent[i]
                                .is_some_and(|t| now.duration_since(t).as_secs_f64() < 1.0 / fps)
                            {
                                carried.skipped += 1;
                                return;
                            }
                            last_sent[i] = Some(now);
                        }
                        if let (Some(ros), Some(i)) = (ros.as_mut(), slot) {
                            match ros.publish(i, h, px) {
                                Ok((messages, bytes)) => {
                                    carried.ros_messages += messages;
                                    carried.bytes += bytes;
                                }
                                Err(e) => failed = Some(format!("ROS 2: {e}")),
                            }
                        }
                        let mut bytes = Vec::new();
                        match quality {
                            Some(q) => {
                                if let Err(e) =
                                    encode_frame_jpeg(h, px, q, &mut bytes, &mut scratch)
                                {
                                    carried.refused += 1;
                                    failed = Some(e.to_string());
                                    return;
                                }
                                carried.encode_ns += now.elapsed().as_nanos() as u64;
                                (bytes, JPEG_FRAME_TYPE)
                            }
                            None => {
                                encode_frame(h, px, &mut bytes);
                                (bytes, type_name(topic))
                            }
                        }
                    }
                };
                carried.samples += 1;
                carried.bytes += bytes.len() as u64;
                if let Err(e) = publisher.put(bytes).attachment(attachment).wait() {
                    failed = Some(e.to_string());
                }
            };
            source.drain(&mut each)?;
            if let Some(e) = failed {
                tracing::warn!(error = %e, "zenoh put on {}", key(camera, topic));
            }
        }
        if Instant::now() >= next_report {
            next_report = Instant::now() + Duration::from_secs_f64(a.report);
            let carried: Vec<(Topic, Carried)> = outs.iter().map(|o| (o.0, o.3)).collect();
            report(&carried, "to zenoh");
            own_stats.publish(&bridge_stats(&carried, bridge_direction::TO_ZENOH, started))?;
        }
    }
    report(&outs.iter().map(|o| (o.0, o.3)).collect::<Vec<_>>(), "to zenoh (final)");
    session.close().wait().map_err(|e| anyhow::anyhow!("closing the zenoh session: {e}"))?;
    Ok(())
}

/// The local publishers of the remote end, made when the first sample of each arrives.
struct Sinks<'s> {
    shm: &'s Shm,
    stats_shm: &'s Shm,
    camera: CameraName,
    max_subscribers: usize,
    frames: Vec<(Topic, FramePublisher)>,
    plan: Option<MessagePublisher<RoiPlan>>,
    stats: Option<MessagePublisher<Stats>>,
    detections: Option<MessagePublisher<DetectionsMsg>>,
    tracks: Option<MessagePublisher<TracksMsg>>,
}

impl Sinks<'_> {
    fn frame(&mut self, topic: Topic, kind: Pixels, bytes: &[u8]) -> anyhow::Result<()> {
        let decoded;
        let (header, pixels) = match kind {
            Pixels::Raw => decode_frame(bytes)?,
            Pixels::Jpeg => {
                decoded = decode_frame_jpeg(bytes)?;
                (decoded.0, decoded.1.as_slice())
            }
        };
        let i = match self
            .frames
            .iter()
            .position(|(t, p)| *t == topic && p.max_len() >= pixels.len())
        {
            Some(i) => i,
            None => {
                // First frame of the stream, or a larger one (the daemon was reconfigured).
                self.frames.retain(|(t, _)| *t != topic);
                let p = self.shm.frame_publisher(
                    &self.camera,
                    topic,
                    Qos::frames(self.max_subscribers),
                    pixels.len(),
                )?;
                tracing::info!(service = p.name(), bytes = pixels.len(), "republishing frames");
                self.frames.push((topic, p));
                self.frames.len() - 1
            }
        };
        let mut loan = self.frames[i].1.loan(pixels.len())?;
        loan.payload_mut().copy_from_slice(pixels);
        *loan.header_mut() = header;
        loan.send()?;
        Ok(())
    }

    fn message(&mut self, m: Message) -> anyhow::Result<()> {
        let (shm, cam, n) = (self.shm, &self.camera, self.max_subscribers);
        match m {
            Message::Plan(p) => {
                publisher(&mut self.plan, || shm.plan_publisher(cam, Qos::plans(n)))?
                    .publish(&p)?;
            }
            Message::Stats(s) => {
                let stats_shm = self.stats_shm;
                publisher(&mut self.stats, || stats_shm.stats_publisher(cam, Qos::stats(n)))?
                    .publish(&s)?;
            }
            Message::Detections(d) => {
                publisher(&mut self.detections, || {
                    shm.detections_publisher(cam, Qos::perception(n))
                })?
                .publish(&d)?;
            }
            Message::Tracks(t) => {
                publisher(&mut self.tracks, || shm.tracks_publisher(cam, Qos::perception(n)))?
                    .publish(&t)?;
            }
        }
        Ok(())
    }
}

fn publisher<T>(
    slot: &mut Option<T>,
    make: impl FnOnce() -> Result<T, ShmError>,
) -> Result<&mut T, ShmError> {
    if slot.is_none() {
        *slot = Some(make()?);
    }
    Ok(slot.as_mut().unwrap_or_else(|| unreachable!("set above")))
}

/// The remote host: zenoh → shared memory.
fn to_shm(
    a: &Args,
    shm_config: &ShmConfig,
    camera: &CameraName,
    stop: &AtomicBool,
    end: Option<Instant>,
) -> anyhow::Result<()> {
    let shm = Shm::new("fovea_bridge", shm_config)?;
    // `fovea stat` knows the daemon by the node that publishes the stats: here the bridge
    // stands in for it.
    let stats_shm = Shm::new(fovea_shm::admin::DAEMON_STATS_NODE, shm_config)?;
    let session = zenoh_session(a)?;
    // Frames: a short queue, newest kept (latest wins, as in shared memory); messages: all.
    let (frame_tx, frame_rx) = crossbeam_channel::bounded::<(Topic, Pixels, Vec<u8>)>(4);
    let (msg_tx, msg_rx) = crossbeam_channel::bounded::<(Topic, Pixels, Vec<u8>)>(256);
    let refused: Arc<[std::sync::atomic::AtomicU64; 7]> = Arc::new(Default::default());
    let mut subscribers = Vec::new();
    for (i, topic) in TOPICS.into_iter().enumerate() {
        let (frames, msgs, refused) = (frame_tx.clone(), msg_tx.clone(), Arc::clone(&refused));
        let s = session
            .declare_subscriber(key(camera, topic))
            .callback(move |sample| {
                let attachment = sample.attachment().map(|a| a.to_bytes().into_owned());
                let pixels = match check_type(topic, attachment.as_deref()) {
                    Ok(p) => p,
                    Err(e) => {
                        refused[i].fetch_add(1, Ordering::Relaxed);
                        tracing::warn!(error = %e, "refused a sample of {}", sample.key_expr());
                        return;
                    }
                };
                let bytes = sample.payload().to_bytes().into_owned();
                if is_frame(topic) {
                    // Full: the oldest is on its way to shared memory already; drop this one.
                    let _ = frames.try_send((topic, pixels, bytes));
                } else {
                    let _ = msgs.send((topic, pixels, bytes));
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", key(camera, topic)))?;
        subscribers.push(s);
    }
    drop((frame_tx, msg_tx));
    tracing::info!(camera = %camera, listen = ?a.listen, connect = ?a.connect, "bridging zenoh to shared memory");
    let mut sinks = Sinks {
        shm: &shm,
        stats_shm: &stats_shm,
        camera: camera.clone(),
        max_subscribers: a.max_subscribers,
        frames: Vec::new(),
        plan: None,
        stats: None,
        detections: None,
        tracks: None,
    };
    let started = Instant::now();
    let own_stats = shm.bridge_stats_publisher(camera, Qos::stats(a.max_subscribers))?;
    let mut carried: Vec<(Topic, Carried)> =
        TOPICS.iter().map(|&t| (t, Carried::default())).collect();
    let mut next_report = Instant::now() + Duration::from_secs_f64(a.report);
    while !stop.load(Ordering::Relaxed) && end.is_none_or(|e| Instant::now() < e) {
        let got = crossbeam_channel::select! {
            recv(msg_rx) -> m => m.ok(),
            recv(frame_rx) -> f => f.ok(),
            default(Duration::from_millis(100)) => None,
        };
        if let Some((topic, pixels, bytes)) = got {
            let c = &mut carried[TOPICS.iter().position(|&t| t == topic).unwrap_or(0)].1;
            let result = if is_frame(topic) {
                sinks.frame(topic, pixels, &bytes)
            } else {
                decode(topic, &bytes).map_err(anyhow::Error::from).and_then(|m| match m {
                    Some(m) => sinks.message(m),
                    None => Ok(()),
                })
            };
            match result {
                Ok(()) => {
                    c.samples += 1;
                    c.bytes += bytes.len() as u64;
                }
                Err(e) => {
                    c.refused += 1;
                    tracing::warn!(error = %e, "could not republish a sample of {}", key(camera, topic));
                }
            }
        }
        if Instant::now() >= next_report {
            next_report = Instant::now() + Duration::from_secs_f64(a.report);
            for (i, (_, c)) in carried.iter_mut().enumerate() {
                c.refused += refused[i].swap(0, Ordering::Relaxed);
            }
            report(&carried, "to shared memory");
            own_stats.publish(&bridge_stats(&carried, bridge_direction::TO_SHM, started))?;
        }
    }
    report(&carried, "to shared memory (final)");
    drop(subscribers);
    session.close().wait().map_err(|e| anyhow::anyhow!("closing the zenoh session: {e}"))?;
    Ok(())
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_env("FOVEA_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn"));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    match run(&args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fovea-bridge: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(a: &Args) -> anyhow::Result<()> {
    let camera = CameraName::new(&a.camera)?;
    anyhow::ensure!((1..=64).contains(&a.max_subscribers), "--max-subscribers: 1..=64");
    anyhow::ensure!(a.report.is_finite() && a.report > 0.0, "--report must be positive");
    let end = match a.duration {
        Some(d) if d.is_finite() && d > 0.0 => Some(Instant::now() + Duration::from_secs_f64(d)),
        Some(d) => anyhow::bail!("--duration must be positive, got {d}"),
        None => None,
    };
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("installing signal handlers")?;
    }
    let shm_config = ShmConfig { iceoryx2_config: a.iceoryx2_config.clone() };
    anyhow::ensure!(!(a.to_shm && a.ros2), "--ros2 is for the camera end, not --to-shm");
    if a.to_shm {
        to_shm(a, &shm_config, &camera, &stop, end)
    } else {
        let shm = Shm::new("fovea_bridge", &shm_config)?;
        to_zenoh(a, &shm, &camera, &stop, end)
    }
}
