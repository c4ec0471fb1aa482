//! How samples move between minslip's processes, and the clocks and timers the loops wait on:
//! the [`Transport`] trait the service loops are generic over; its iceoryx2 implementation
//! ([`iox::Iox`], zero-copy shared memory, generic over the iceoryx2 service type: the
//! project's own [`iox::LoopIpc`] between processes, `local::Service` for a whole group in one
//! test process); the Unix-domain-socket baseline ([`uds`]); UDP helpers for the hardware link
//! ([`udp`]); the clock the loops are generic over ([`Clock`]); the absolute periodic tick
//! timer ([`timer::TickTimer`]); a small epoll wrapper ([`poll::Poller`]); real-time
//! scheduling ([`rt`]); and stale resource clean-up ([`cleanup`]). How a service process runs
//! (its context, heartbeat, statistics) is `minslip-node`'s.
#![warn(missing_docs)]

pub mod cleanup;
pub mod clock;
pub mod iox;
pub mod poll;
pub mod rt;
pub mod timer;
pub mod udp;
pub mod uds;

pub use clock::{Clock, ManualClock, Monotonic};
pub use minslip_messages::Topic;
use std::time::Duration;

/// Why a transport operation failed.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// Creating the node failed.
    #[error("cannot create node '{node}': {reason}")]
    Node {
        /// Node name.
        node: String,
        /// Cause.
        reason: String,
    },
    /// Opening or creating a service (or a port on it) failed.
    #[error("cannot open {what} for '{service}': {reason}")]
    Open {
        /// Which port or service.
        what: &'static str,
        /// Service name.
        service: &'static str,
        /// Cause.
        reason: String,
    },
    /// No sample could be loaned: the publisher's pool is used up (its subscribers hold every
    /// sample: `ExceedsMaxLoans`, `OutOfMemory`) or the port failed.
    #[error("loan on '{service}' failed: {cause:?}")]
    Loan {
        /// Service name.
        service: &'static str,
        /// iceoryx2's reason.
        cause: iceoryx2::port::LoanError,
    },
    /// A written sample could not be delivered.
    #[error("send on '{service}' failed: {cause:?}")]
    Send {
        /// Service name.
        service: &'static str,
        /// iceoryx2's reason.
        cause: iceoryx2::port::SendError,
    },
    /// A socket, a wake-up, a receive or a wait failed.
    #[error("{what} on '{service}' failed: {cause}")]
    Io {
        /// Which operation.
        what: &'static str,
        /// Service name.
        service: &'static str,
        /// The operation's own error (an `std::io::Error` on sockets, iceoryx2's on its ports).
        cause: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl TransportError {
    /// Whether a publisher ran out of samples to loan (its subscribers hold them all): a
    /// slow reader, not a broken port.
    pub fn is_pool_exhausted(&self) -> bool {
        matches!(
            self,
            TransportError::Loan {
                cause: iceoryx2::port::LoanError::ExceedsMaxLoans
                    | iceoryx2::port::LoanError::OutOfMemory,
                ..
            }
        )
    }
}

/// Publishes samples of one topic (and wakes its subscribers).
pub trait Publish<T: Topic> {
    /// Loans a sample, lets `fill` write it in place (it starts as `T::default()`), sends it
    /// and notifies the listeners.
    fn publish_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<(), TransportError>;

    /// Loans a sample, zeroes it where it lies, lets `fill` write it and sends it: for samples
    /// too large to build on the stack and move in (a terrain map). Copying transports build
    /// it from `T::default()` like [`Publish::publish_with`].
    fn publish_in_place(&mut self, fill: impl FnOnce(&mut T)) -> Result<(), TransportError> {
        self.publish_with(fill)
    }

    /// Publishes a copy of `value`.
    fn publish(&mut self, value: &T) -> Result<(), TransportError> {
        self.publish_with(|s| *s = *value)
    }
}

/// Receives samples of one topic.
pub trait Subscribe<T: Topic> {
    /// A received sample kept for as long as the receiver likes: in place in shared memory
    /// on iceoryx2 (the publisher's slot stays lent until it is dropped), a copy elsewhere.
    type Held: core::ops::Deref<Target = T>;

    /// The newest pending sample, kept (the older pending ones are released); `None` when
    /// nothing is pending. For a side input whose latest value is all that counts.
    fn take_latest(&mut self) -> Result<Option<Self::Held>, TransportError>;

    /// Reads the oldest pending sample in place with `read`; `None` when there is none.
    fn recv_with<R>(&mut self, read: impl FnOnce(&T) -> R) -> Result<Option<R>, TransportError>;

    /// A copy of the oldest pending sample.
    fn try_recv(&mut self) -> Result<Option<T>, TransportError> {
        self.recv_with(|s| *s)
    }

    /// Blocks until notified or `timeout`; true when notified. Consumes the notifications.
    fn wait(&mut self, timeout: Duration) -> Result<bool, TransportError>;

    /// Consumes pending notifications without blocking (after an external poll woke us).
    fn drain_notifications(&mut self) -> Result<(), TransportError>;
}

/// A way of carrying topics between the services.
pub trait Transport {
    /// Publisher of topic `T`.
    type Publisher<T: Topic>: Publish<T>;
    /// Subscriber of topic `T`.
    type Subscriber<T: Topic>: Subscribe<T>;

    /// Opens (or creates) a publisher of `T`.
    fn publisher<T: Topic>(&self) -> Result<Self::Publisher<T>, TransportError>;

    /// Opens (or creates) a subscriber of `T` that can wait for notifications.
    fn subscriber<T: Topic>(&self) -> Result<Self::Subscriber<T>, TransportError>;

    /// Opens a subscriber of `T` for a side input that is only polled (latest command, a
    /// tick's sample): no listener, so publishers do not signal it and it never needs
    /// draining. Its `wait` only sleeps.
    fn side_subscriber<T: Topic>(&self) -> Result<Self::Subscriber<T>, TransportError>;

    /// Connections between this transport's ports and their peers' that could not be made
    /// (or were found corrupted) so far. iceoryx2 leaves such a pair unconnected, with no
    /// error, until one side's port list changes again: every sample between them is lost. A
    /// side reader (the recorder) that sees this count rise reopens its subscribers. Transports
    /// without connections count none.
    fn failed_connections(&self) -> u64 {
        0
    }
}

/// A transport a process can join a group with: by its node name and the group's prefix.
pub trait Connect: Transport + Sized {
    /// Joins group `prefix` as `node`.
    fn connect(node: &str, prefix: &str) -> Result<Self, TransportError>;
}

impl<S: iox::LoopService> Connect for iox::Iox<S> {
    fn connect(node: &str, prefix: &str) -> Result<Self, TransportError> {
        iox::Iox::new(node, prefix)
    }
}

impl Connect for uds::Uds {
    fn connect(_node: &str, prefix: &str) -> Result<Self, TransportError> {
        uds::Uds::new(&uds::Uds::root_for(prefix))
    }
}

#[cfg(test)]
mod tests {
    use super::TransportError;
    use iceoryx2::port::{LoanError, SendError};

    /// A caller can tell a used-up pool (a slow reader) from a failed port, and the message
    /// still names the operation, the service and the cause.
    #[test]
    fn a_used_up_pool_is_told_from_a_broken_port() {
        let loan = |cause| TransportError::Loan {
            service: "minslip/setpoints",
            cause,
        };
        assert!(loan(LoanError::ExceedsMaxLoans).is_pool_exhausted());
        assert!(loan(LoanError::OutOfMemory).is_pool_exhausted());
        assert!(!loan(LoanError::InternalFailure).is_pool_exhausted());
        let send = TransportError::Send {
            service: "minslip/setpoints",
            cause: SendError::UnableToDeliver,
        };
        assert!(!send.is_pool_exhausted());
        assert_eq!(
            loan(LoanError::ExceedsMaxLoans).to_string(),
            "loan on 'minslip/setpoints' failed: ExceedsMaxLoans"
        );
        let io = TransportError::Io {
            what: "wait",
            service: "minslip/raw_frame",
            cause: Box::new(std::io::Error::from_raw_os_error(libc::EBADF)),
        };
        assert!(!io.is_pool_exhausted());
        assert!(
            io.to_string()
                .starts_with("wait on 'minslip/raw_frame' failed: Bad file descriptor")
        );
    }
}
