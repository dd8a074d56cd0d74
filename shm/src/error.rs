//! Errors of the shared-memory layer.

/// Any failure of the shared-memory layer. iceoryx2's own error is kept as text in `reason`
/// together with the service it concerns, so every message names what failed and where.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ShmError {
    /// A camera name that cannot be part of a service name.
    #[error("invalid camera name {0:?}: use 1-31 characters of A-Z a-z 0-9 _ -")]
    CameraName(String),
    /// The iceoryx2 configuration file could not be loaded.
    #[error("iceoryx2 config {path}: {reason}")]
    Config {
        /// File.
        path: String,
        /// Why.
        reason: String,
    },
    /// The iceoryx2 node could not be created.
    #[error("creating iceoryx2 node {name:?}: {reason}")]
    Node {
        /// Node name.
        name: String,
        /// Why.
        reason: String,
    },
    /// The service does not exist (the daemon is not running, or runs with another
    /// iceoryx2 config, prefix or user).
    #[error(
        "service {service} does not exist (is fovead running, with the same iceoryx2 config and user?)"
    )]
    NotFound {
        /// Service name.
        service: String,
    },
    /// A service could not be created or opened.
    #[error("{op} service {service}: {reason}")]
    Service {
        /// Service name.
        service: String,
        /// `create` or `open`.
        op: &'static str,
        /// Why.
        reason: String,
    },
    /// A publisher, subscriber, notifier or listener could not be created.
    #[error("creating a {port} on {service}: {reason}")]
    Port {
        /// Service name.
        service: String,
        /// Port kind.
        port: &'static str,
        /// Why.
        reason: String,
    },
    /// Every subscriber (or node) slot of the service is taken: as many clients as the
    /// daemon's `services.max-subscribers` are attached already.
    #[error(
        "{service}: every subscriber slot is taken (the daemon's services.max-subscribers); close a client or raise that setting"
    )]
    Full {
        /// Service name.
        service: String,
    },
    /// The service has its one publisher already: another daemon serves this camera.
    #[error(
        "{service} is already published: another fovead serves camera {camera:?} (stop it, or give this one another camera.name)"
    )]
    AlreadyServed {
        /// Service name.
        service: String,
        /// The camera.
        camera: String,
    },
    /// A frame larger than the publisher was sized for.
    #[error("{service}: a {len}-byte frame exceeds the publisher's {max}-byte samples")]
    TooLarge {
        /// Service name.
        service: String,
        /// Requested length.
        len: usize,
        /// Largest sample.
        max: usize,
    },
    /// Loaning, sending, receiving or notifying failed.
    #[error("{op} on {service}: {reason}")]
    Transfer {
        /// Service name.
        service: String,
        /// What was being done.
        op: &'static str,
        /// Why.
        reason: String,
    },
}
