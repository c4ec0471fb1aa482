//! The Unix-domain-socket transport (SOCK_SEQPACKET): the same topics as [`crate::iox`], for
//! comparison and as a fall-back where shared memory is not available.
//!
//! Broker-less: every subscriber listens on its own socket in the topic's directory
//! (`<root>/<topic>/<pid>-<n>.sock`); publishers find subscribers by scanning that directory
//! (at most every [`RESCAN_NS`], and whenever a send finds no one), connect, send the last
//! sample to a newcomer (history 1) and then every sample as one packet to each subscriber.
//! A subscriber's descriptor is an epoll set over its listening socket and its connections.
//! Samples are copied (serialized as their bytes): topics must be plain data, which every
//! minslip message is (integers, floats, fixed arrays of them).

use crate::clock::monotonic_ns;
use crate::{Publish, Subscribe, Topic, Transport, TransportError};
use std::io;
use std::mem::{MaybeUninit, size_of};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// How often a publisher looks for new subscribers, ns.
pub const RESCAN_NS: u64 = 20_000_000;

static NEXT: AtomicU64 = AtomicU64::new(0);

fn io_err(what: &'static str, service: &'static str, e: io::Error) -> TransportError {
    TransportError::Io {
        what,
        service,
        cause: Box::new(e),
    }
}

fn topic_dir(root: &Path, t: &str) -> PathBuf {
    root.join(t.replace('/', "_"))
}

fn seqpacket() -> io::Result<OwnedFd> {
    // SAFETY: plain syscall; the result is checked.
    let fd = unsafe {
        libc::socket(
            libc::AF_UNIX,
            libc::SOCK_SEQPACKET | libc::SOCK_CLOEXEC | libc::SOCK_NONBLOCK,
            0,
        )
    };
    if fd < 0 {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: fresh descriptor we own.
    Ok(unsafe { OwnedFd::from_raw_fd(fd) })
}

fn sockaddr(path: &Path) -> io::Result<(libc::sockaddr_un, libc::socklen_t)> {
    let bytes = path.as_os_str().as_encoded_bytes();
    // SAFETY: sockaddr_un is plain data.
    let mut addr: libc::sockaddr_un = unsafe { std::mem::zeroed() };
    if bytes.len() >= addr.sun_path.len() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("socket path too long: {}", path.display()),
        ));
    }
    addr.sun_family = libc::AF_UNIX as libc::sa_family_t;
    for (d, s) in addr.sun_path.iter_mut().zip(bytes) {
        *d = *s as libc::c_char;
    }
    Ok((addr, size_of::<libc::sockaddr_un>() as libc::socklen_t))
}

/// The UDS transport of one process, rooted at a run directory.
#[derive(Debug, Clone)]
pub struct Uds {
    root: PathBuf,
}

impl Uds {
    /// A transport whose sockets live under `root` (created if missing). Keep `root` short:
    /// socket paths are limited to 107 bytes.
    pub fn new(root: &Path) -> Result<Self, TransportError> {
        std::fs::create_dir_all(root).map_err(|e| TransportError::Node {
            node: root.display().to_string(),
            reason: e.to_string(),
        })?;
        Ok(Self {
            root: root.to_path_buf(),
        })
    }

    /// The conventional root for a run prefix.
    pub fn root_for(prefix: &str) -> PathBuf {
        PathBuf::from("/tmp/minslip-uds").join(prefix)
    }
}

/// Publisher of one topic over UDS.
#[derive(Debug)]
pub struct UdsPublisher<T: Topic> {
    dir: PathBuf,
    peers: Vec<(PathBuf, OwnedFd)>,
    last: Option<T>,
    next_scan_ns: u64,
    /// Packets that could not be delivered (a subscriber's buffer full, or gone).
    pub dropped: u64,
}

/// Subscriber of one topic over UDS.
#[derive(Debug)]
pub struct UdsSubscriber<T: Topic> {
    path: PathBuf,
    listen: OwnedFd,
    epoll: OwnedFd,
    conns: Vec<OwnedFd>,
    next: usize,
    _t: std::marker::PhantomData<T>,
}

impl Transport for Uds {
    type Publisher<T: Topic> = UdsPublisher<T>;
    type Subscriber<T: Topic> = UdsSubscriber<T>;

    fn publisher<T: Topic>(&self) -> Result<UdsPublisher<T>, TransportError> {
        let dir = topic_dir(&self.root, T::SERVICE);
        std::fs::create_dir_all(&dir)
            .map_err(|e| io_err("create topic directory", T::SERVICE, e))?;
        Ok(UdsPublisher {
            dir,
            peers: Vec::new(),
            last: None,
            next_scan_ns: 0,
            dropped: 0,
        })
    }

    fn subscriber<T: Topic>(&self) -> Result<UdsSubscriber<T>, TransportError> {
        let dir = topic_dir(&self.root, T::SERVICE);
        std::fs::create_dir_all(&dir)
            .map_err(|e| io_err("create topic directory", T::SERVICE, e))?;
        let path = dir.join(format!(
            "{}-{}.sock",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ));
        remove_stale_socket(&path);
        let listen = seqpacket().map_err(|e| io_err("socket", T::SERVICE, e))?;
        let (addr, len) = sockaddr(&path).map_err(|e| io_err("bind", T::SERVICE, e))?;
        // SAFETY: valid socket and address.
        if unsafe { libc::bind(listen.as_raw_fd(), (&addr as *const libc::sockaddr_un).cast(), len) } != 0
            // SAFETY: valid socket.
            || unsafe { libc::listen(listen.as_raw_fd(), 64) } != 0
        {
            return Err(io_err(
                "bind/listen",
                T::SERVICE,
                io::Error::last_os_error(),
            ));
        }
        // SAFETY: plain syscall; the result is checked.
        let ep = unsafe { libc::epoll_create1(libc::EPOLL_CLOEXEC) };
        if ep < 0 {
            return Err(io_err("epoll", T::SERVICE, io::Error::last_os_error()));
        }
        // SAFETY: fresh descriptor we own.
        let epoll = unsafe { OwnedFd::from_raw_fd(ep) };
        let sub = UdsSubscriber {
            path,
            listen,
            epoll,
            conns: Vec::new(),
            next: 0,
            _t: std::marker::PhantomData,
        };
        sub.watch(sub.listen.as_raw_fd())
            .map_err(|e| io_err("epoll add", T::SERVICE, e))?;
        Ok(sub)
    }

    fn side_subscriber<T: Topic>(&self) -> Result<UdsSubscriber<T>, TransportError> {
        self.subscriber()
    }
}

impl<T: Topic> UdsPublisher<T> {
    fn scan(&mut self) {
        let Ok(rd) = std::fs::read_dir(&self.dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.extension().is_none_or(|x| x != "sock") || self.peers.iter().any(|(q, _)| *q == p)
            {
                continue;
            }
            let Ok(fd) = seqpacket() else { continue };
            let Ok((addr, len)) = sockaddr(&p) else {
                continue;
            };
            // SAFETY: valid socket and address.
            if unsafe {
                libc::connect(
                    fd.as_raw_fd(),
                    (&addr as *const libc::sockaddr_un).cast(),
                    len,
                )
            } != 0
            {
                continue;
            }
            if let Some(last) = &self.last {
                let _ = send(&fd, last);
            }
            self.peers.push((p, fd));
        }
    }
}

fn send<T: Copy>(fd: &OwnedFd, v: &T) -> io::Result<()> {
    // SAFETY: the bytes of a plain-data value, read-only for the duration of the call.
    let n = unsafe {
        libc::send(
            fd.as_raw_fd(),
            (v as *const T).cast(),
            size_of::<T>(),
            libc::MSG_DONTWAIT | libc::MSG_NOSIGNAL,
        )
    };
    if n == size_of::<T>() as isize {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

impl<T: Topic> Publish<T> for UdsPublisher<T> {
    fn publish_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<(), TransportError> {
        let now = monotonic_ns();
        if now >= self.next_scan_ns || self.peers.is_empty() {
            self.scan();
            self.next_scan_ns = now + RESCAN_NS;
        }
        let mut v = T::default();
        fill(&mut v);
        let mut gone = Vec::new();
        for (i, (_, fd)) in self.peers.iter().enumerate() {
            if let Err(e) = send(fd, &v) {
                self.dropped += 1;
                if e.kind() != io::ErrorKind::WouldBlock {
                    gone.push(i);
                }
            }
        }
        for i in gone.into_iter().rev() {
            self.peers.swap_remove(i);
        }
        self.last = Some(v);
        Ok(())
    }
}

impl<T: Topic> UdsSubscriber<T> {
    fn watch(&self, fd: RawFd) -> io::Result<()> {
        let mut ev = libc::epoll_event {
            events: libc::EPOLLIN as u32,
            u64: fd as u64,
        };
        // SAFETY: valid descriptors and event.
        if unsafe { libc::epoll_ctl(self.epoll.as_raw_fd(), libc::EPOLL_CTL_ADD, fd, &mut ev) } != 0
        {
            return Err(io::Error::last_os_error());
        }
        Ok(())
    }

    fn accept_all(&mut self) {
        loop {
            // SAFETY: accepting on our listening socket.
            let fd = unsafe {
                libc::accept4(
                    self.listen.as_raw_fd(),
                    std::ptr::null_mut(),
                    std::ptr::null_mut(),
                    libc::SOCK_NONBLOCK | libc::SOCK_CLOEXEC,
                )
            };
            if fd < 0 {
                return;
            }
            // SAFETY: fresh descriptor we own.
            let fd = unsafe { OwnedFd::from_raw_fd(fd) };
            if self.watch(fd.as_raw_fd()).is_ok() {
                self.conns.push(fd);
            }
        }
    }
}

/// Removes what is at `path` if it is a socket (one a dead process of minslip bound there,
/// whose name a new one reuses); anything else is left where it is.
pub fn remove_stale_socket(path: &Path) {
    use std::os::unix::fs::FileTypeExt;
    if std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_socket()) {
        let _ = std::fs::remove_file(path);
    }
}

impl<T: Topic> Drop for UdsSubscriber<T> {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

impl<T: Topic> Subscribe<T> for UdsSubscriber<T> {
    /// A copy: this transport has no shared memory to keep a sample in.
    type Held = Box<T>;

    fn take_latest(&mut self) -> Result<Option<Box<T>>, TransportError> {
        // One box, overwritten by each newer sample: one allocation a call, not one a sample.
        let mut newest: Option<Box<T>> = None;
        while self
            .recv_with(|v| match &mut newest {
                Some(b) => **b = *v,
                None => newest = Some(Box::new(*v)),
            })?
            .is_some()
        {}
        Ok(newest)
    }

    fn recv_with<R>(&mut self, read: impl FnOnce(&T) -> R) -> Result<Option<R>, TransportError> {
        self.accept_all();
        let n = self.conns.len();
        for k in 0..n {
            let i = (self.next + k) % n;
            let mut buf = MaybeUninit::<T>::uninit();
            // SAFETY: receiving at most size_of::<T>() bytes into the buffer.
            let got = unsafe {
                libc::recv(
                    self.conns[i].as_raw_fd(),
                    buf.as_mut_ptr().cast(),
                    size_of::<T>(),
                    libc::MSG_DONTWAIT,
                )
            };
            if got == size_of::<T>() as isize {
                self.next = (i + 1) % n;
                // SAFETY: a whole packet of T's size from a publisher of T (plain data).
                let v = unsafe { buf.assume_init() };
                return Ok(Some(read(&v)));
            }
            if got == 0 {
                // The publisher went away; its descriptor leaves the epoll set on close.
                self.conns.remove(i);
                return self.recv_with(read);
            }
        }
        Ok(None)
    }

    fn wait(&mut self, timeout: Duration) -> Result<bool, TransportError> {
        // On the epoll descriptor, with a nanosecond timeout.
        let ready = crate::poll::wait_readable(self.epoll.as_raw_fd(), timeout)
            .map_err(|e| io_err("wait", T::SERVICE, e))?;
        self.accept_all();
        Ok(ready)
    }

    fn drain_notifications(&mut self) -> Result<(), TransportError> {
        self.accept_all();
        Ok(())
    }
}
