//! Publishers for the daemon and subscribers for clients, over iceoryx2 `ipc` services.
//!
//! Every port pairs a publish-subscribe service with an event service of the same name: a
//! publisher notifies after each send, and a subscriber sleeps on its listener (directly, or in
//! a caller's `WaitSet`) instead of polling. All types here hold `ipc::Service` ports, which are
//! not `Send`: create them on the thread that uses them.

use std::path::{Path, PathBuf};
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::error::ShmError;
use crate::services::{CameraName, Qos, Topic, parse_service_name, service_name};
use crate::uninit;
use crate::wire::{DetectionsMsg, FrameHeader, RoiPlan, Stats, TracksMsg};

/// Where iceoryx2 keeps its resources.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ShmConfig {
    /// An iceoryx2 TOML file (root path, prefix). `None`: iceoryx2's own lookup
    /// (`./config/iceoryx2.toml`, `~/.config/iceoryx2/iceoryx2.toml`, `/etc/iceoryx2/iceoryx2.toml`,
    /// then built-in defaults).
    pub iceoryx2_config: Option<PathBuf>,
}

impl ShmConfig {
    /// A config that reads `path`.
    pub fn from_file(path: impl Into<PathBuf>) -> Self {
        Self { iceoryx2_config: Some(path.into()) }
    }

    /// Loads the iceoryx2 configuration.
    ///
    /// # Errors
    /// [`ShmError::Config`] when the file is missing, unreadable or invalid.
    pub fn load(&self) -> Result<Config, ShmError> {
        let Some(path) = &self.iceoryx2_config else {
            // iceoryx2's own lookup, but without its warning when no file exists: the built-in
            // defaults are a normal set-up for development.
            return Ok(if default_config_exists() {
                Config::global_config().clone()
            } else {
                tracing::debug!("no iceoryx2 config file; using iceoryx2's defaults");
                Config::default()
            });
        };
        load_config(path)
    }
}

/// Whether one of the files iceoryx2 looks for exists (`./config/iceoryx2.toml`,
/// `~/.config/iceoryx2/iceoryx2.toml`, `/etc/iceoryx2/iceoryx2.toml`).
fn default_config_exists() -> bool {
    let mut candidates =
        vec![PathBuf::from("config/iceoryx2.toml"), PathBuf::from("/etc/iceoryx2/iceoryx2.toml")];
    if let Some(home) = std::env::var_os("HOME") {
        candidates.push(Path::new(&home).join(".config/iceoryx2/iceoryx2.toml"));
    }
    candidates.iter().any(|p| p.is_file())
}

fn load_config(path: &Path) -> Result<Config, ShmError> {
    let err = |reason: String| ShmError::Config { path: path.display().to_string(), reason };
    let text = path.to_str().ok_or_else(|| err("path is not UTF-8".into()))?;
    let file = FilePath::new(text.as_bytes()).map_err(|e| err(format!("invalid path: {e:?}")))?;
    Config::from_file(&file).map_err(|e| err(format!("{e:?}")))
}

/// An iceoryx2 node: the per-thread handle from which ports are made.
#[derive(Debug)]
pub struct Shm {
    node: Node<ipc::Service>,
    config: Config,
}

fn svc_name(name: &str) -> Result<ServiceName, ShmError> {
    ServiceName::new(name).map_err(|e| ShmError::Service {
        service: name.to_owned(),
        op: "name",
        reason: format!("{e:?}"),
    })
}

/// iceoryx2's reason, followed by what the domain's files say about it when another user
/// owns some of them (or could have overwritten the node counter).
fn with_ownership_advice(reason: String, cfg: &Config) -> String {
    let Some(uid) = crate::ownership::current_uid() else { return reason };
    let suspects = crate::ownership::suspects(
        std::path::Path::new(crate::ownership::SHM_DIR),
        &cfg.global.prefix.to_string(),
        std::path::Path::new(&cfg.global.root_path().to_string()),
        uid,
        reason.contains("UnableToGenerateUniqueNodeId"),
    );
    match crate::ownership::advice(&suspects, uid) {
        a if a.is_empty() => reason,
        a => format!("{reason}: {a}"),
    }
}

impl Shm {
    /// Creates a node named `name`. Signals are left to the caller (iceoryx2's own SIGINT and
    /// SIGTERM handling is disabled), so one owner decides how the process stops.
    ///
    /// # Errors
    /// [`ShmError::Config`] or [`ShmError::Node`].
    pub fn new(name: &str, config: &ShmConfig) -> Result<Self, ShmError> {
        let cfg = config.load()?;
        let node_err = |reason: String| ShmError::Node { name: name.to_owned(), reason };
        let node_name = NodeName::new(name).map_err(|e| node_err(format!("{e:?}")))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| node_err(with_ownership_advice(format!("{e:?}"), &cfg)))?;
        Ok(Self { node, config: cfg })
    }

    /// The iceoryx2 configuration in use.
    pub fn config(&self) -> &Config {
        &self.config
    }

    fn event(
        &self,
        name: &str,
        create_for: Option<usize>,
    ) -> Result<EventFactory<ipc::Service>, ShmError> {
        let sname = svc_name(name)?;
        let builder = self.node.service_builder(&sname).event();
        let r = match create_for {
            Some(listeners) => builder
                .max_listeners(listeners + 4)
                .max_notifiers(4)
                .max_nodes(listeners + 8)
                .open_or_create()
                .map_err(|e| format!("{e:?}")),
            None => builder.open().map_err(|e| format!("{e:?}")),
        };
        r.map_err(|reason| {
            if reason.contains("DoesNotExist") {
                ShmError::NotFound { service: name.to_owned() }
            } else if is_full(&reason) {
                ShmError::Full { service: name.to_owned() }
            } else {
                ShmError::Service { service: name.to_owned(), op: "event", reason }
            }
        })
    }

    /// The frame publisher of `stream` ([`Topic::Ffov`] or [`Topic::Roi`]) for `camera`,
    /// with samples of exactly `max_len` payload bytes preallocated.
    ///
    /// # Errors
    /// [`ShmError`] when the service cannot be created (for example another daemon publishes
    /// it) or the memory cannot be allocated.
    pub fn frame_publisher(
        &self,
        camera: &CameraName,
        stream: Topic,
        qos: Qos,
        max_len: usize,
    ) -> Result<FramePublisher, ShmError> {
        let name = service_name(camera, stream);
        let err = |op, reason: String| ShmError::Service { service: name.clone(), op, reason };
        let service = self
            .node
            .service_builder(&svc_name(&name)?)
            .publish_subscribe::<[u8]>()
            .user_header::<FrameHeader>()
            .max_publishers(1)
            .max_subscribers(qos.max_subscribers)
            .subscriber_max_buffer_size(qos.buffer)
            .subscriber_max_borrowed_samples(qos.borrowed)
            .history_size(qos.history)
            .enable_safe_overflow(true)
            .max_nodes(qos.max_subscribers + 4)
            .open_or_create()
            .map_err(|e| err("create", format!("{e:?}")))?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(max_len)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| port_err(&name, "publisher", e))?;
        let event = self.event(&name, Some(qos.max_subscribers))?;
        let notifier =
            event.notifier_builder().create().map_err(|e| port_err(&name, "notifier", e))?;
        Ok(FramePublisher { publisher, notifier, _service: service, _event: event, name, max_len })
    }

    /// A subscriber to `camera`'s `stream` frames.
    ///
    /// # Errors
    /// [`ShmError::NotFound`] when no daemon publishes it; other [`ShmError`]s when the service
    /// is incompatible (another wire version or iceoryx2 release) or full.
    pub fn frame_subscriber(
        &self,
        camera: &CameraName,
        stream: Topic,
    ) -> Result<FrameSubscriber, ShmError> {
        let name = service_name(camera, stream);
        let service = self
            .node
            .service_builder(&svc_name(&name)?)
            .publish_subscribe::<[u8]>()
            .user_header::<FrameHeader>()
            .open()
            .map_err(|e| open_err(&name, e))?;
        let subscriber =
            service.subscriber_builder().create().map_err(|e| port_err(&name, "subscriber", e))?;
        let event = self.event(&name, None)?;
        let listener =
            event.listener_builder().create().map_err(|e| port_err(&name, "listener", e))?;
        Ok(FrameSubscriber { subscriber, listener, service, _event: event, name })
    }

    /// The plan publisher for `camera`.
    ///
    /// # Errors
    /// As [`frame_publisher`](Self::frame_publisher).
    pub fn plan_publisher(&self, camera: &CameraName, qos: Qos) -> Result<PlanPublisher, ShmError> {
        self.message_publisher(camera, Topic::Plan, qos)
    }

    /// A subscriber to `camera`'s plans.
    ///
    /// # Errors
    /// As [`frame_subscriber`](Self::frame_subscriber).
    pub fn plan_subscriber(
        &self,
        camera: &CameraName,
    ) -> Result<MessageSubscriber<RoiPlan>, ShmError> {
        self.open_messages(camera, Topic::Plan)
    }

    /// The statistics publisher for `camera`.
    ///
    /// # Errors
    /// As [`frame_publisher`](Self::frame_publisher).
    pub fn stats_publisher(
        &self,
        camera: &CameraName,
        qos: Qos,
    ) -> Result<StatsPublisher, ShmError> {
        self.message_publisher(camera, Topic::Stats, qos)
    }

    /// A subscriber to `camera`'s statistics.
    ///
    /// # Errors
    /// As [`frame_subscriber`](Self::frame_subscriber).
    pub fn stats_subscriber(
        &self,
        camera: &CameraName,
    ) -> Result<MessageSubscriber<Stats>, ShmError> {
        self.open_messages(camera, Topic::Stats)
    }

    /// The detections publisher for `camera`.
    ///
    /// # Errors
    /// As [`frame_publisher`](Self::frame_publisher).
    pub fn detections_publisher(
        &self,
        camera: &CameraName,
        qos: Qos,
    ) -> Result<MessagePublisher<DetectionsMsg>, ShmError> {
        self.message_publisher(camera, Topic::Detections, qos)
    }

    /// A subscriber to `camera`'s detections.
    ///
    /// # Errors
    /// As [`frame_subscriber`](Self::frame_subscriber).
    pub fn detections_subscriber(
        &self,
        camera: &CameraName,
    ) -> Result<MessageSubscriber<DetectionsMsg>, ShmError> {
        self.open_messages(camera, Topic::Detections)
    }

    /// The tracks publisher for `camera`.
    ///
    /// # Errors
    /// As [`frame_publisher`](Self::frame_publisher).
    pub fn tracks_publisher(
        &self,
        camera: &CameraName,
        qos: Qos,
    ) -> Result<MessagePublisher<TracksMsg>, ShmError> {
        self.message_publisher(camera, Topic::Tracks, qos)
    }

    /// A subscriber to `camera`'s tracks.
    ///
    /// # Errors
    /// As [`frame_subscriber`](Self::frame_subscriber).
    pub fn tracks_subscriber(
        &self,
        camera: &CameraName,
    ) -> Result<MessageSubscriber<TracksMsg>, ShmError> {
        self.open_messages(camera, Topic::Tracks)
    }

    /// The publisher of a `fovea-bridge`'s statistics for `camera` on this host.
    ///
    /// # Errors
    /// As [`frame_publisher`](Self::frame_publisher).
    pub fn bridge_stats_publisher(
        &self,
        camera: &CameraName,
        qos: Qos,
    ) -> Result<MessagePublisher<crate::wire::BridgeStats>, ShmError> {
        self.message_publisher(camera, Topic::Bridge, qos)
    }

    /// A subscriber to the statistics of `camera`'s bridge on this host.
    ///
    /// # Errors
    /// As [`frame_subscriber`](Self::frame_subscriber).
    pub fn bridge_stats_subscriber(
        &self,
        camera: &CameraName,
    ) -> Result<MessageSubscriber<crate::wire::BridgeStats>, ShmError> {
        self.open_messages(camera, Topic::Bridge)
    }

    /// Creates (or joins) a fixed-size message service and its publisher and notifier.
    fn message_publisher<T: core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        camera: &CameraName,
        topic: Topic,
        qos: Qos,
    ) -> Result<MessagePublisher<T>, ShmError> {
        let name = service_name(camera, topic);
        let service = self
            .node
            .service_builder(&svc_name(&name)?)
            .publish_subscribe::<T>()
            .max_publishers(1)
            .max_subscribers(qos.max_subscribers)
            .subscriber_max_buffer_size(qos.buffer)
            .subscriber_max_borrowed_samples(qos.borrowed)
            .history_size(qos.history)
            .enable_safe_overflow(true)
            .max_nodes(qos.max_subscribers + 4)
            .open_or_create()
            .map_err(|e| ShmError::Service {
                service: name.clone(),
                op: "create",
                reason: format!("{e:?}"),
            })?;
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| port_err(&name, "publisher", e))?;
        let event = self.event(&name, Some(qos.max_subscribers))?;
        let notifier =
            event.notifier_builder().create().map_err(|e| port_err(&name, "notifier", e))?;
        Ok(MessagePublisher { publisher, notifier, _service: service, _event: event, name })
    }

    /// Opens a fixed-size message service for receiving.
    fn open_messages<T: core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        camera: &CameraName,
        topic: Topic,
    ) -> Result<MessageSubscriber<T>, ShmError> {
        let name = service_name(camera, topic);
        let service = self
            .node
            .service_builder(&svc_name(&name)?)
            .publish_subscribe::<T>()
            .open()
            .map_err(|e| open_err(&name, e))?;
        self.message_subscriber(name, service)
    }

    fn message_subscriber<T: core::fmt::Debug + ZeroCopySend>(
        &self,
        name: String,
        service: PubSubFactory<ipc::Service, T, ()>,
    ) -> Result<MessageSubscriber<T>, ShmError> {
        let subscriber =
            service.subscriber_builder().create().map_err(|e| port_err(&name, "subscriber", e))?;
        let event = self.event(&name, None)?;
        let listener =
            event.listener_builder().create().map_err(|e| port_err(&name, "listener", e))?;
        Ok(MessageSubscriber { subscriber, listener, _service: service, _event: event, name })
    }
}

/// A publisher as the service's dynamic configuration records it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PublisherInfo {
    /// Largest payload (elements) a sample can hold.
    pub max_slice_len: usize,
    /// Samples in its data segment.
    pub samples: usize,
}

/// What [`Shm::inspect`] finds about one topic's service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Service name.
    pub service: String,
    /// User-header type.
    pub header: TypeInfo,
    /// Payload (element) type.
    pub payload: TypeInfo,
    /// Connected publishers.
    pub publishers: Vec<PublisherInfo>,
    /// Connected subscribers (including none of the inspector's: it opens no port).
    pub subscribers: usize,
    /// QoS: most subscribers.
    pub max_subscribers: usize,
    /// QoS: per-subscriber queue.
    pub buffer: usize,
    /// QoS: history.
    pub history: usize,
    /// QoS: safe overflow (latest wins).
    pub safe_overflow: bool,
}

macro_rules! describe {
    ($name:expr, $factory:expr) => {{
        let f = $factory;
        let sc = f.static_config();
        let d = sc.message_type_details();
        let info = |t: &iceoryx2::service::static_config::message_type_details::TypeDetail| {
            TypeInfo { name: t.type_name().to_string(), size: t.size(), alignment: t.alignment() }
        };
        let mut publishers = Vec::new();
        f.dynamic_config().list_publishers(|p| {
            publishers.push(PublisherInfo {
                max_slice_len: p.max_slice_len,
                samples: p.number_of_samples,
            });
            CallbackProgression::Continue
        });
        TopicInfo {
            service: $name,
            header: info(&d.user_header),
            payload: info(&d.payload),
            publishers,
            subscribers: f.dynamic_config().number_of_subscribers(),
            max_subscribers: sc.max_subscribers(),
            buffer: sc.subscriber_max_buffer_size(),
            history: sc.history_size(),
            safe_overflow: sc.has_safe_overflow(),
        }
    }};
}

impl Shm {
    /// Opens `camera`'s `topic` service without creating a port and reports its types, QoS
    /// and connected ports.
    ///
    /// # Errors
    /// [`ShmError::NotFound`] or an incompatible service.
    pub fn inspect(&self, camera: &CameraName, topic: Topic) -> Result<TopicInfo, ShmError> {
        let name = service_name(camera, topic);
        let sname = svc_name(&name)?;
        let b = self.node.service_builder(&sname);
        Ok(match topic {
            Topic::Ffov | Topic::Roi | Topic::Composite => {
                let f = b
                    .publish_subscribe::<[u8]>()
                    .user_header::<FrameHeader>()
                    .open()
                    .map_err(|e| open_err(&name, e))?;
                describe!(name, &f)
            }
            Topic::Plan => {
                let f = b.publish_subscribe::<RoiPlan>().open().map_err(|e| open_err(&name, e))?;
                describe!(name, &f)
            }
            Topic::Stats => {
                let f = b.publish_subscribe::<Stats>().open().map_err(|e| open_err(&name, e))?;
                describe!(name, &f)
            }
            Topic::Detections => {
                let f = b
                    .publish_subscribe::<DetectionsMsg>()
                    .open()
                    .map_err(|e| open_err(&name, e))?;
                describe!(name, &f)
            }
            Topic::Tracks => {
                let f =
                    b.publish_subscribe::<TracksMsg>().open().map_err(|e| open_err(&name, e))?;
                describe!(name, &f)
            }
            Topic::Bridge => {
                let f = b
                    .publish_subscribe::<crate::wire::BridgeStats>()
                    .open()
                    .map_err(|e| open_err(&name, e))?;
                describe!(name, &f)
            }
        })
    }
}

/// Whether an iceoryx2 error says that the service has no slot left for another port or node.
fn is_full(reason: &str) -> bool {
    ["ExceedsMaxSupportedSubscribers", "ExceedsMaxSupportedListeners", "ExceedsMaxNumberOfNodes"]
        .iter()
        .any(|r| reason.contains(r))
}

fn port_err(service: &str, port: &'static str, e: impl core::fmt::Debug) -> ShmError {
    let reason = format!("{e:?}");
    if is_full(&reason) {
        ShmError::Full { service: service.to_owned() }
    } else if reason.contains("ExceedsMaxSupportedPublishers") {
        let camera = parse_service_name(service).map_or_else(|| service.to_owned(), |(c, _)| c);
        ShmError::AlreadyServed { service: service.to_owned(), camera }
    } else {
        ShmError::Port { service: service.to_owned(), port, reason }
    }
}

fn open_err(service: &str, e: impl core::fmt::Debug) -> ShmError {
    let reason = format!("{e:?}");
    if reason.contains("DoesNotExist") {
        ShmError::NotFound { service: service.to_owned() }
    } else if is_full(&reason) {
        ShmError::Full { service: service.to_owned() }
    } else {
        ShmError::Service { service: service.to_owned(), op: "open", reason }
    }
}

fn transfer_err(service: &str, op: &'static str, e: impl core::fmt::Debug) -> ShmError {
    ShmError::Transfer { service: service.to_owned(), op, reason: format!("{e:?}") }
}

/// Sleeps on `listener` until an event or `timeout`, then drains the listener so the next wait
/// sleeps again.
fn wait_event(
    listener: &Listener<ipc::Service>,
    name: &str,
    timeout: Duration,
) -> Result<(), ShmError> {
    listener.timed_wait(|_| {}, timeout).map_err(|e| transfer_err(name, "wait", e))?;
    listener.try_wait(|_| {}).map_err(|e| transfer_err(name, "wait", e))?;
    Ok(())
}

/// A type as iceoryx2 records it in a service's static configuration.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeInfo {
    /// Type name (must match byte for byte across languages).
    pub name: String,
    /// Size in bytes.
    pub size: usize,
    /// Alignment in bytes.
    pub alignment: usize,
}

/// Something with a listener that [`wait_any`] can sleep on.
pub trait Listens {
    /// The listener of the paired event service.
    fn listener(&self) -> &Listener<ipc::Service>;
}

impl Listens for FrameSubscriber {
    fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }
}

impl<T: core::fmt::Debug + ZeroCopySend + 'static> Listens for MessageSubscriber<T> {
    fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }
}

/// Sleeps in an iceoryx2 `WaitSet` until any of `sources` is notified or `timeout` passes.
/// Returns, per source, whether it was notified (its listener is drained).
///
/// # Errors
/// [`ShmError::Transfer`] when the wait set cannot be built or waited on.
pub fn wait_any(sources: &[&dyn Listens], timeout: Duration) -> Result<Vec<bool>, ShmError> {
    let err = |op, e: &dyn core::fmt::Debug| ShmError::Transfer {
        service: "(waitset)".into(),
        op,
        reason: format!("{e:?}"),
    };
    let ws = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| err("create", &e))?;
    let mut guards = Vec::with_capacity(sources.len());
    for s in sources {
        guards.push(ws.attach_notification(s.listener()).map_err(|e| err("attach", &e))?);
    }
    let mut fired = vec![false; sources.len()];
    ws.wait_and_process_once_with_timeout(
        |id| {
            for (i, g) in guards.iter().enumerate() {
                if id.has_event_from(g) {
                    fired[i] = true;
                }
            }
            CallbackProgression::Continue
        },
        timeout,
    )
    .map_err(|e| err("wait", &e))?;
    for (s, f) in sources.iter().zip(&fired) {
        if *f {
            s.listener().try_wait(|_| {}).map_err(|e| err("drain", &e))?;
        }
    }
    Ok(fired)
}

/// Takes with `take` until it yields something or `timeout` passes, sleeping on `listener` in
/// between. A wake-up can be stale (its sample was already taken), so it loops to the deadline.
fn wait_for<T>(
    listener: &Listener<ipc::Service>,
    name: &str,
    timeout: Duration,
    mut take: impl FnMut() -> Result<Option<T>, ShmError>,
) -> Result<Option<T>, ShmError> {
    let deadline = std::time::Instant::now() + timeout;
    loop {
        if let Some(v) = take()? {
            return Ok(Some(v));
        }
        let now = std::time::Instant::now();
        if now >= deadline {
            return Ok(None);
        }
        wait_event(listener, name, deadline - now)?;
    }
}

/// Publishes one stream's frames: loan, fill in place, send (and notify).
#[derive(Debug)]
pub struct FramePublisher {
    publisher: Publisher<ipc::Service, [u8], FrameHeader>,
    notifier: Notifier<ipc::Service>,
    _service: PubSubFactory<ipc::Service, [u8], FrameHeader>,
    _event: EventFactory<ipc::Service>,
    name: String,
    max_len: usize,
}

impl FramePublisher {
    /// Loans a sample of `len` payload bytes from shared memory, the header at its default.
    /// The payload is **not zeroed** (it holds an earlier frame's bytes, or [`POISON`] in debug
    /// builds): write every byte of it and the header, then [`FrameLoan::send`].
    ///
    /// [`POISON`]: crate::uninit::POISON
    ///
    /// # Errors
    /// [`ShmError::TooLarge`] beyond the size the publisher was made for, or
    /// [`ShmError::Transfer`] when no sample is free.
    pub fn loan(&self, len: usize) -> Result<FrameLoan<'_>, ShmError> {
        if len > self.max_len {
            return Err(ShmError::TooLarge { service: self.name.clone(), len, max: self.max_len });
        }
        let mut sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|e| transfer_err(&self.name, "loan", e))?;
        uninit::poison(&mut sample);
        Ok(FrameLoan { sample, publisher: self })
    }

    /// Connects subscribers that joined since the last send and hands them the history
    /// (sends do this implicitly; call it when sends are rare).
    ///
    /// # Errors
    /// [`ShmError::Transfer`].
    pub fn update_connections(&self) -> Result<(), ShmError> {
        self.publisher.update_connections().map_err(|e| transfer_err(&self.name, "connect", e))
    }

    /// Largest payload per sample.
    pub fn max_len(&self) -> usize {
        self.max_len
    }

    /// Service name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

/// A loaned frame sample, written in place. Dropping it unsent returns it to the pool.
pub struct FrameLoan<'a> {
    sample: uninit::UninitSample,
    publisher: &'a FramePublisher,
}

impl std::fmt::Debug for FrameLoan<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameLoan")
            .field("service", &self.publisher.name)
            .field("len", &self.sample.payload().len())
            .finish()
    }
}

impl FrameLoan<'_> {
    /// The header, in shared memory.
    pub fn header_mut(&mut self) -> &mut FrameHeader {
        self.sample.user_header_mut()
    }

    /// The pixels, in shared memory: not zeroed (see [`FramePublisher::loan`]); write them all.
    pub fn payload_mut(&mut self) -> &mut [u8] {
        uninit::payload_mut(&mut self.sample)
    }

    /// Sends the sample to every subscriber and wakes their listeners. Returns how many
    /// subscribers it was delivered to.
    ///
    /// # Errors
    /// [`ShmError::Transfer`].
    pub fn send(self) -> Result<usize, ShmError> {
        let p = self.publisher;
        let n = uninit::assume_written(self.sample)
            .send()
            .map_err(|e| transfer_err(&p.name, "send", e))?;
        p.notifier.notify().map_err(|e| transfer_err(&p.name, "notify", e))?;
        Ok(n)
    }
}

/// A received frame: header and pixels, straight out of shared memory. Dropping it returns
/// the sample to the publisher.
#[derive(Debug)]
pub struct Frame {
    sample: Sample<ipc::Service, [u8], FrameHeader>,
}

impl Frame {
    /// The header.
    pub fn header(&self) -> &FrameHeader {
        self.sample.user_header()
    }

    /// The pixels: `height` rows of `stride` bytes.
    pub fn pixels(&self) -> &[u8] {
        self.sample.payload()
    }

    /// Header and pixels together.
    pub fn parts(&self) -> (&FrameHeader, &[u8]) {
        (self.sample.user_header(), self.sample.payload())
    }
}

/// Receives one stream's frames.
#[derive(Debug)]
pub struct FrameSubscriber {
    subscriber: Subscriber<ipc::Service, [u8], FrameHeader>,
    listener: Listener<ipc::Service>,
    service: PubSubFactory<ipc::Service, [u8], FrameHeader>,
    _event: EventFactory<ipc::Service>,
    name: String,
}

impl FrameSubscriber {
    /// The oldest queued frame, without waiting.
    ///
    /// # Errors
    /// [`ShmError::Transfer`].
    pub fn try_next(&self) -> Result<Option<Frame>, ShmError> {
        let s = self.subscriber.receive().map_err(|e| transfer_err(&self.name, "receive", e))?;
        Ok(s.map(|sample| Frame { sample }))
    }

    /// The next frame: a queued one at once, otherwise sleeps (no polling) until the publisher
    /// notifies or `timeout` passes (`Ok(None)`).
    ///
    /// # Errors
    /// [`ShmError::Transfer`].
    pub fn next(&self, timeout: Duration) -> Result<Option<Frame>, ShmError> {
        wait_for(&self.listener, &self.name, timeout, || self.try_next())
    }

    /// The next frame, polling for up to `poll` before sleeping like [`next`](Self::next)
    /// for the rest of `timeout`. For a client on a core of its own that cannot afford the
    /// kernel's wake-up of a sleeping thread (tens of µs on a VM, and all of the tail: see
    /// `fovea-bench-transport`'s "polled" columns); the core spins meanwhile.
    ///
    /// # Errors
    /// [`ShmError::Transfer`].
    pub fn next_polling(
        &self,
        poll: Duration,
        timeout: Duration,
    ) -> Result<Option<Frame>, ShmError> {
        let start = std::time::Instant::now();
        let poll = poll.min(timeout);
        loop {
            if let Some(frame) = self.try_next()? {
                return Ok(Some(frame));
            }
            let spent = start.elapsed();
            if spent >= poll {
                return self.next(timeout.saturating_sub(spent));
            }
            std::hint::spin_loop();
        }
    }

    /// The newest frame, discarding older queued ones; waits like [`next`](Self::next) when
    /// none is queued. Returns the frame and how many older ones were skipped.
    ///
    /// # Errors
    /// [`ShmError::Transfer`].
    pub fn latest(&self, timeout: Duration) -> Result<Option<(Frame, usize)>, ShmError> {
        let Some(mut frame) = self.next(timeout)? else { return Ok(None) };
        let mut skipped = 0;
        while let Some(newer) = self.try_next()? {
            frame = newer;
            skipped += 1;
        }
        Ok(Some((frame, skipped)))
    }

    /// The listener, to attach to a caller's `WaitSet` (drain it with `try_wait` on wake-up).
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    /// The type names, sizes and alignments the service was created with, as iceoryx2
    /// compares them: `(user header, payload element)`.
    pub fn wire_types(&self) -> (TypeInfo, TypeInfo) {
        let d = self.service.static_config().message_type_details();
        let info = |t: &iceoryx2::service::static_config::message_type_details::TypeDetail| {
            TypeInfo { name: t.type_name().to_string(), size: t.size(), alignment: t.alignment() }
        };
        (info(&d.user_header), info(&d.payload))
    }

    /// Number of publishers connected to the service right now.
    pub fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// Service name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

/// Publishes fixed-size messages (plans, statistics) and notifies after each.
#[derive(Debug)]
pub struct MessagePublisher<T: core::fmt::Debug + ZeroCopySend + 'static> {
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    _service: PubSubFactory<ipc::Service, T, ()>,
    _event: EventFactory<ipc::Service>,
    name: String,
}

/// The plan publisher.
pub type PlanPublisher = MessagePublisher<RoiPlan>;
/// The statistics publisher.
pub type StatsPublisher = MessagePublisher<Stats>;

impl<T: core::fmt::Debug + ZeroCopySend + 'static> MessagePublisher<T> {
    /// Connects subscribers that joined since the last message and hands them the history
    /// (sends do this implicitly; call it when messages are rare).
    ///
    /// # Errors
    /// [`ShmError::Transfer`].
    pub fn update_connections(&self) -> Result<(), ShmError> {
        self.publisher.update_connections().map_err(|e| transfer_err(&self.name, "connect", e))
    }

    fn notify(&self, delivered: usize) -> Result<usize, ShmError> {
        self.notifier.notify().map_err(|e| transfer_err(&self.name, "notify", e))?;
        Ok(delivered)
    }
}

impl<T: core::fmt::Debug + ZeroCopySend + Default + 'static> MessagePublisher<T> {
    /// Fills a message in place in shared memory (starting from `T::default()`) with `fill`,
    /// sends it and notifies. Returns how many subscribers it reached.
    ///
    /// # Errors
    /// [`ShmError::Transfer`].
    pub fn publish_with(&self, fill: impl FnOnce(&mut T)) -> Result<usize, ShmError> {
        let mut sample = self.publisher.loan().map_err(|e| transfer_err(&self.name, "loan", e))?;
        fill(sample.payload_mut());
        let n = sample.send().map_err(|e| transfer_err(&self.name, "send", e))?;
        self.notify(n)
    }
}

impl<T: core::fmt::Debug + ZeroCopySend + Copy + 'static> MessagePublisher<T> {
    /// Sends a copy of `message` and notifies. Returns how many subscribers it reached.
    ///
    /// # Errors
    /// [`ShmError::Transfer`].
    pub fn publish(&self, message: &T) -> Result<usize, ShmError> {
        let n =
            self.publisher.send_copy(*message).map_err(|e| transfer_err(&self.name, "send", e))?;
        self.notify(n)
    }
}

/// Receives fixed-size messages (plans, statistics).
#[derive(Debug)]
pub struct MessageSubscriber<T: core::fmt::Debug + ZeroCopySend + 'static> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    _service: PubSubFactory<ipc::Service, T, ()>,
    _event: EventFactory<ipc::Service>,
    name: String,
}

impl<T: core::fmt::Debug + ZeroCopySend + Copy + 'static> MessageSubscriber<T> {
    /// The oldest queued message, copied out, without waiting.
    ///
    /// # Errors
    /// [`ShmError::Transfer`].
    pub fn try_next(&self) -> Result<Option<T>, ShmError> {
        let s = self.subscriber.receive().map_err(|e| transfer_err(&self.name, "receive", e))?;
        Ok(s.map(|sample| *sample.payload()))
    }

    /// The next message, sleeping up to `timeout` for one.
    ///
    /// # Errors
    /// [`ShmError::Transfer`].
    pub fn next(&self, timeout: Duration) -> Result<Option<T>, ShmError> {
        wait_for(&self.listener, &self.name, timeout, || self.try_next())
    }

    /// The listener, for a caller's `WaitSet`.
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }
}
