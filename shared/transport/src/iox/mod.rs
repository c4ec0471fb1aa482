//! The iceoryx2 transport: each topic is a publish-subscribe service (zero-copy: samples are
//! loaned, written and read in place in shared memory) paired with an event service of the
//! same name to wake the subscribers. Generic over the iceoryx2 service type: `ipc::Service`
//! between processes, `local::Service` for a whole group in one test process.

use crate::{Publish, Subscribe, Topic, Transport, TransportError};
use iceoryx2::node::Node;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{DegradationAction, DegradationCause, DegradationInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::Service as IoxService;
use std::fmt::Display;
use std::os::fd::RawFd;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

pub mod futex;
pub mod pool;
pub mod service_type;

pub use service_type::LoopIpc;

/// An iceoryx2 service type the loop runs on: how its listeners wait for a deadline.
pub trait LoopService: IoxService {
    /// The listener's file descriptor, when its event concept has one: waits then `ppoll` it
    /// with a nanosecond timeout and drain it after. Without (futex, process-local events),
    /// `Listener::timed_wait` is already precise. `ipc::Service`'s Unix datagram socket needs
    /// this: its timed receive sets `SO_RCVTIMEO`, which rounds up to the next jiffy, so the
    /// emulator, sleeping in it until its tick, woke a median 660 us late at 1 kHz and missed
    /// 87% of its deadlines (bench, Intel Xeon model 167, Linux 6.18).
    fn listener_fd(_listener: &Listener<Self>) -> Option<RawFd> {
        None
    }
}

impl LoopService for ipc::Service {
    fn listener_fd(listener: &Listener<Self>) -> Option<RawFd> {
        // SAFETY: the descriptor is only polled, never closed or read behind the listener's
        // back, and the listener outlives the wait it is used in.
        Some(unsafe { listener.file_descriptor().native_handle() })
    }
}

impl LoopService for local::Service {}

impl LoopService for LoopIpc {}

/// Sizing of every topic's services (opening asks for at least these).
pub mod sizing {
    /// Samples a subscriber buffers (the default of `Topic::BUFFER`, which a topic may lower): a consumer the platform does not run for up to this many
    /// periods (256 ms at 1 kHz; this VM stalls one vCPU for tens of ms, at times over 100,
    /// while the other runs the tick) loses nothing; beyond, the oldest are overwritten (safe overflow)
    /// and show as sequence gaps (at 64, one full bench run lost 21 and 40 raw frames so in
    /// two cross-core configurations).
    pub const BUFFER: usize = 256;
    /// Publishers per topic.
    pub const PUBLISHERS: usize = 8;
    /// Subscribers per topic (loop consumers, recorder, monitors).
    pub const SUBSCRIBERS: usize = 8;
    /// Nodes per service.
    pub const NODES: usize = 24;
    /// Late joiners get the last sample (commands, restarted services).
    pub const HISTORY: usize = 1;
}

fn open_err(what: &'static str, service: &'static str, e: impl Display) -> TransportError {
    TransportError::Open {
        what,
        service,
        reason: e.to_string(),
    }
}

/// A port operation `what` on topic `T`'s service failed with `e`.
fn io_err<T: Topic>(
    what: &'static str,
    e: impl std::error::Error + Send + Sync + 'static,
) -> TransportError {
    TransportError::Io {
        what,
        service: T::SERVICE,
        cause: Box::new(e),
    }
}

/// A loan on topic `T`'s service failed with `cause`.
fn loan_err<T: Topic>(cause: iceoryx2::port::LoanError) -> TransportError {
    TransportError::Loan {
        service: T::SERVICE,
        cause,
    }
}

/// Why node creation may have failed, when iceoryx2's root directory is not writable here
/// (another user's `/tmp/iceoryx2`, say); empty otherwise.
fn root_hint() -> String {
    let root = "/tmp/iceoryx2";
    let Ok(c) = std::ffi::CString::new(root) else {
        return String::new();
    };
    // SAFETY: access() on a NUL-terminated path.
    let writable = unsafe { libc::access(c.as_ptr(), libc::W_OK | libc::X_OK) } == 0;
    match std::fs::metadata(root) {
        Ok(m) if !writable => {
            use std::os::unix::fs::MetadataExt;
            format!(
                " ({root} is not writable by this user: it belongs to uid {}; run as that user, or remove it as root)",
                m.uid()
            )
        }
        _ => String::new(),
    }
}

/// The iceoryx2 configuration for a run prefix (a file-name-safe string).
pub fn config(prefix: &str) -> Result<Config, TransportError> {
    let mut cfg = Config::default();
    cfg.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| TransportError::Node {
        node: prefix.to_string(),
        reason: format!("bad prefix: {e:?}"),
    })?;
    Ok(cfg)
}

/// One process's (or thread's) iceoryx2 node, isolated by the run's prefix.
#[derive(Debug)]
pub struct Iox<S: IoxService> {
    node: Node<S>,
    /// Connections between this node's ports and a peer's that iceoryx2 could not make or
    /// found corrupted (see [`Transport::failed_connections`]).
    failed: Arc<AtomicU64>,
}

/// A port's degradation handler: counts into `failed`, and lets the port go on (iceoryx2's
/// default action, whose warning the launcher's log level hides).
fn count_degradation(
    failed: &Arc<AtomicU64>,
) -> impl Fn(DegradationCause, &DegradationInfo) -> DegradationAction + Send + 'static {
    let failed = failed.clone();
    move |_, _| {
        failed.fetch_add(1, Ordering::Relaxed);
        DegradationAction::Warn
    }
}

impl<S: IoxService> Iox<S> {
    /// Creates a node called `name` under `prefix`. Signal handling is left to the caller.
    pub fn new(name: &str, prefix: &str) -> Result<Self, TransportError> {
        let cfg = config(prefix)?;
        let node_name = NodeName::new(name).map_err(|e| TransportError::Node {
            node: name.into(),
            reason: format!("{e:?}"),
        })?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<S>()
            .map_err(|e| TransportError::Node {
                node: name.into(),
                reason: format!("{e}{}", root_hint()),
            })?;
        Ok(Self {
            node,
            failed: Arc::new(AtomicU64::new(0)),
        })
    }

    /// The underlying node.
    pub fn node(&self) -> &Node<S> {
        &self.node
    }

    fn service_name<T: Topic>() -> Result<ServiceName, TransportError> {
        ServiceName::new(T::SERVICE)
            .map_err(|e| open_err("service name", T::SERVICE, format!("{e:?}")))
    }
}

/// Publisher + notifier of one topic.
#[derive(Debug)]
pub struct IoxPublisher<S: IoxService, T: Topic> {
    publisher: Publisher<S, T, ()>,
    notifier: Notifier<S>,
}

/// Subscriber (+ listener, unless a side input) of one topic.
#[derive(Debug)]
pub struct IoxSubscriber<S: IoxService, T: Topic> {
    subscriber: Subscriber<S, T, ()>,
    listener: Option<Listener<S>>,
}

impl<S: LoopService> Transport for Iox<S> {
    type Publisher<T: Topic> = IoxPublisher<S, T>;
    type Subscriber<T: Topic> = IoxSubscriber<S, T>;

    fn publisher<T: Topic>(&self) -> Result<IoxPublisher<S, T>, TransportError> {
        let publisher = self
            .pubsub::<T>()?
            .publisher_builder()
            .set_degradation_handler(count_degradation(&self.failed))
            .create()
            .map_err(|e| open_err("publisher", T::SERVICE, e))?;
        let notifier = self
            .event::<T>()?
            .notifier_builder()
            .create()
            .map_err(|e| open_err("notifier", T::SERVICE, e))?;
        Ok(IoxPublisher {
            publisher,
            notifier,
        })
    }

    fn subscriber<T: Topic>(&self) -> Result<IoxSubscriber<S, T>, TransportError> {
        self.open_subscriber(true)
    }

    fn side_subscriber<T: Topic>(&self) -> Result<IoxSubscriber<S, T>, TransportError> {
        self.open_subscriber(false)
    }

    fn failed_connections(&self) -> u64 {
        self.failed.load(Ordering::Relaxed)
    }
}

impl<S: IoxService> Iox<S> {
    /// The topic's publish-subscribe service, with the sizing every port asks for.
    fn pubsub<T: Topic>(
        &self,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>,
        TransportError,
    > {
        self.node
            .service_builder(&Self::service_name::<T>()?)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(T::BUFFER)
            .subscriber_max_borrowed_samples(T::BORROWS)
            .history_size(sizing::HISTORY)
            .max_publishers(sizing::PUBLISHERS)
            .max_subscribers(sizing::SUBSCRIBERS)
            .max_nodes(sizing::NODES)
            .open_or_create()
            .map_err(|e| open_err("publish-subscribe service", T::SERVICE, e))
    }

    /// The topic's event service (same name).
    fn event<T: Topic>(
        &self,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>, TransportError> {
        self.node
            .service_builder(&Self::service_name::<T>()?)
            .event()
            .max_notifiers(sizing::PUBLISHERS)
            .max_listeners(sizing::SUBSCRIBERS)
            .max_nodes(sizing::NODES)
            .open_or_create()
            .map_err(|e| open_err("event service", T::SERVICE, e))
    }

    fn open_subscriber<T: Topic>(
        &self,
        listen: bool,
    ) -> Result<IoxSubscriber<S, T>, TransportError> {
        let subscriber = self
            .pubsub::<T>()?
            .subscriber_builder()
            .set_degradation_handler(count_degradation(&self.failed))
            .create()
            .map_err(|e| open_err("subscriber", T::SERVICE, e))?;
        let listener = if listen {
            Some(
                self.event::<T>()?
                    .listener_builder()
                    .create()
                    .map_err(|e| open_err("listener", T::SERVICE, e))?,
            )
        } else {
            None
        };
        Ok(IoxSubscriber {
            subscriber,
            listener,
        })
    }
}

impl<S: IoxService, T: Topic> Publish<T> for IoxPublisher<S, T> {
    fn publish_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<(), TransportError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(loan_err::<T>)?
            .write_payload(T::default());
        fill(sample.payload_mut());
        self.send(sample)
    }

    fn publish_in_place(&mut self, fill: impl FnOnce(&mut T)) -> Result<(), TransportError> {
        let mut sample = self.publisher.loan_uninit().map_err(loan_err::<T>)?;
        // SAFETY: the loaned payload is valid for writes of one T; all-zero bytes are a valid
        // value of every minslip message (plain data: the messages crate's wire rules), so the
        // payload is initialized before it is read or handed out. No T is built on the stack
        // and moved in: the sample is written where its subscribers read it.
        let mut sample = unsafe {
            core::ptr::write_bytes(sample.payload_mut().as_mut_ptr(), 0, 1);
            sample.assume_init()
        };
        fill(sample.payload_mut());
        self.send(sample)
    }
}

impl<S: IoxService, T: Topic> IoxPublisher<S, T> {
    /// Sends a written sample and wakes the listeners.
    fn send(
        &self,
        sample: iceoryx2::sample_mut::SampleMut<S, T, ()>,
    ) -> Result<(), TransportError> {
        sample.send().map_err(|cause| TransportError::Send {
            service: T::SERVICE,
            cause,
        })?;
        self.notifier
            .notify()
            .map_err(|e| io_err::<T>("notify", e))?;
        Ok(())
    }
}

impl<S: LoopService, T: Topic> Subscribe<T> for IoxSubscriber<S, T> {
    type Held = iceoryx2::sample::Sample<S, T, ()>;

    fn take_latest(&mut self) -> Result<Option<Self::Held>, TransportError> {
        let mut newest = None;
        // An older one goes back to its publisher before the next is taken, so a receiver
        // that holds one sample borrows at most two (iceoryx2's default limit).
        while self
            .subscriber
            .has_samples()
            .map_err(|e| io_err::<T>("receive", e))?
        {
            drop(newest.take());
            match self
                .subscriber
                .receive()
                .map_err(|e| io_err::<T>("receive", e))?
            {
                Some(sample) => newest = Some(sample),
                None => break,
            }
        }
        Ok(newest)
    }

    fn recv_with<R>(&mut self, read: impl FnOnce(&T) -> R) -> Result<Option<R>, TransportError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(read(sample.payload()))),
            Ok(None) => Ok(None),
            Err(e) => Err(io_err::<T>("receive", e)),
        }
    }

    fn wait(&mut self, timeout: Duration) -> Result<bool, TransportError> {
        let Some(listener) = &self.listener else {
            std::thread::sleep(timeout);
            return Ok(false);
        };
        if let Some(fd) = S::listener_fd(listener) {
            let ready =
                crate::poll::wait_readable(fd, timeout).map_err(|e| io_err::<T>("wait", e))?;
            if ready {
                self.drain_notifications()?;
            }
            return Ok(ready);
        }
        match listener.timed_wait(|_| {}, timeout) {
            Ok(n) => Ok(n > 0),
            // A signal (e.g. the SIGTERM that stops us) is a wake-up, not a failure.
            Err(ListenerWaitError::InterruptSignal) => Ok(false),
            Err(e) => Err(io_err::<T>("wait", e)),
        }
    }

    fn drain_notifications(&mut self) -> Result<(), TransportError> {
        let Some(listener) = &self.listener else {
            return Ok(());
        };
        match listener.try_wait(|_| {}) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(io_err::<T>("wait", e)),
        }
    }
}
