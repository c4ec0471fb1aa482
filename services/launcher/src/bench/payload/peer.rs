//! One side of a payload-benchmark pair (`minslip payload-peer`, started by
//! [`super::run`]): the publisher fills and sends `WARMUP + samples` samples at the rate, the
//! subscriber times and checks each, and both print a [`PeerResult`] as JSON.

use super::{PeerResult, WARMUP};
use crate::cli::PayloadPeerArgs;
use anyhow::{Context, Result, anyhow, bail};
use hdrhistogram::Histogram;
use minslip_node::new_histogram;
use minslip_transport::clock::monotonic_ns;
use minslip_transport::iox::LoopIpc;
use minslip_transport::rt;
use std::io::{Read, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The header every sample starts with: publish time (ns), sequence number.
const HEADER: usize = 16;
/// The sequence number that ends a run.
const END: u64 = u64::MAX;

pub(super) fn cpu_s() -> f64 {
    // SAFETY: getrusage fills the struct we own.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 / 1e6;
    tv(u.ru_utime) + tv(u.ru_stime)
}

/// The fill byte of sample `seq`.
fn pattern(seq: u64) -> u8 {
    (seq % 251) as u8 + 1
}

/// Fills `len` bytes at `dst` as sample `seq`: the pattern, then the header, its publish time
/// last: the clock is read once the sample is written (in place for iceoryx2, in the
/// publisher's buffer for the others), so the latency is the transport's part alone: the send
/// and the wake-up, and whatever copies the transport makes.
///
/// # Safety
/// `dst` must be valid for writes of `len >= HEADER` bytes.
unsafe fn fill_raw(dst: *mut u8, len: usize, seq: u64) {
    // SAFETY: the caller's promise; the two header words lie inside the first HEADER bytes.
    unsafe {
        std::ptr::write_bytes(dst, pattern(seq), len);
        std::ptr::copy_nonoverlapping(seq.to_le_bytes().as_ptr(), dst.add(8), 8);
        std::ptr::copy_nonoverlapping(monotonic_ns().to_le_bytes().as_ptr(), dst, 8);
    }
}

/// [`fill_raw`] on a buffer (one shorter than the header is left alone).
fn fill(buf: &mut [u8], seq: u64) {
    if buf.len() >= HEADER {
        // SAFETY: `buf` is valid for its whole length, which holds the header.
        unsafe { fill_raw(buf.as_mut_ptr(), buf.len(), seq) }
    }
}

/// What the subscriber keeps.
struct Tally {
    hist: Histogram<u64>,
    next: u64,
    lost: u64,
    corrupt: u64,
    cpu0: Option<f64>,
}

impl Tally {
    fn new() -> Result<Self> {
        Ok(Self {
            hist: new_histogram().map_err(|e| anyhow!("histogram: {e:?}"))?,
            next: 0,
            lost: 0,
            corrupt: 0,
            cpu0: None,
        })
    }

    /// Takes in a sample whose bytes are `buf`, received at `now`; false at the end.
    fn take(&mut self, buf: &[u8], now: u64, bytes: usize) -> bool {
        let word = |i: usize| {
            let mut w = [0u8; 8];
            w.copy_from_slice(&buf[i..i + 8]);
            u64::from_le_bytes(w)
        };
        let (sent, seq) = (word(0), word(8));
        if seq == END {
            return false;
        }
        if seq == WARMUP {
            self.cpu0 = Some(cpu_s());
        }
        if seq > self.next {
            self.lost += seq - self.next;
        }
        self.next = seq + 1;
        let p = pattern(seq);
        let whole = buf.len() == bytes && buf[HEADER..].iter().all(|b| *b == p);
        if !whole {
            self.corrupt += 1;
        }
        if seq >= WARMUP {
            let _ = self.hist.record(now.saturating_sub(sent).max(1));
        }
        true
    }

    fn result(&self) -> PeerResult {
        let h = &self.hist;
        PeerResult {
            cpu_s: self.cpu0.map_or(0.0, |c| cpu_s() - c),
            samples: h.len(),
            lost: self.lost,
            corrupt: self.corrupt,
            one_way_ns: [50.0, 90.0, 99.0, 99.9, 99.99, 100.0]
                .iter()
                .map(|q| h.value_at_quantile(q / 100.0))
                .collect(),
        }
    }
}

/// When a subscriber gives up: 60 s without a first sample, or 3 s of silence after one (a
/// publisher gone without its end marker: what it sent is still counted).
struct Idle {
    last: Instant,
    any: bool,
}

impl Idle {
    fn new() -> Self {
        Self {
            last: Instant::now(),
            any: false,
        }
    }
    fn heard(&mut self) {
        self.last = Instant::now();
        self.any = true;
    }
    fn over(&self) -> bool {
        self.last.elapsed() > Duration::from_secs(if self.any { 3 } else { 60 })
    }
}

/// Publishes `WARMUP + samples` samples then the end, at `rate_hz`.
fn publish_all(
    rate_hz: f64,
    samples: u64,
    mut send: impl FnMut(u64) -> Result<()>,
) -> Result<PeerResult> {
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let t0 = Instant::now();
    let mut cpu0 = cpu_s();
    for seq in 0..WARMUP + samples {
        let due = t0 + period * seq as u32;
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        if seq == WARMUP {
            cpu0 = cpu_s();
        }
        send(seq)?;
    }
    let cpu = cpu_s() - cpu0;
    std::thread::sleep(period);
    send(END)?;
    Ok(PeerResult {
        cpu_s: cpu,
        samples,
        ..PeerResult::default()
    })
}

fn uds_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("minslip-payload-{name}.sock"))
}

fn zenoh_endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

const ZENOH_KEY: &str = "minslip/bench/payload";

/// `minslip payload-peer` (internal): one side of one row.
pub fn peer_main(a: &PayloadPeerArgs) -> Result<u8> {
    // Affinity first, so every thread a transport starts inherits it; SCHED_FIFO only for
    // this thread, once set up (as the services do).
    rt::set_affinity(&[a.cpu]).map_err(|e| anyhow!("cpu {}: {e}", a.cpu))?;
    let fifo = || {
        if a.priority > 0 {
            let _ = rt::set_fifo(a.priority);
        }
    };
    let bytes = a.bytes;
    if bytes < HEADER {
        bail!("--bytes {bytes}: at least {HEADER}");
    }
    use crate::cli::{PeerRole as R, PeerTransport as T};
    let out = match (a.transport, a.role) {
        (T::Iceoryx2, R::Sub) => iox_sub(&a.name, bytes, fifo)?,
        (T::Iceoryx2, R::Pub) => iox_pub(a, fifo)?,
        (T::Uds, R::Sub) => uds_sub(&a.name, bytes, fifo)?,
        (T::Uds, R::Pub) => uds_pub(a, fifo)?,
        (T::Zenoh | T::ZenohShm, R::Sub) => zenoh_sub(a.port, bytes, fifo)?,
        (T::Zenoh, R::Pub) => zenoh_pub(a.port, bytes, a.rate_hz, a.samples, false, fifo)?,
        (T::ZenohShm, R::Pub) => zenoh_pub(a.port, bytes, a.rate_hz, a.samples, true, fifo)?,
    };
    crate::output::write_json(&mut std::io::stdout().lock(), &out)?;
    Ok(0)
}

fn ready() -> Result<()> {
    let mut o = std::io::stdout().lock();
    writeln!(o, "ready")?;
    o.flush()?;
    Ok(())
}

type IoxPorts = (
    minslip_transport::iox::Iox<LoopIpc>,
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<LoopIpc, [u8], ()>,
    iceoryx2::service::port_factory::event::PortFactory<LoopIpc>,
);

/// `r`, or its error as "`what`: error".
fn made<T, E: std::fmt::Display>(r: Result<T, E>, what: &str) -> Result<T> {
    r.map_err(|e| anyhow!("{what}: {e}"))
}

/// The pair's node and its `[u8]` publish-subscribe and event services.
fn iox_services(name: &str) -> Result<IoxPorts> {
    let iox = minslip_transport::iox::Iox::<LoopIpc>::new("minslip-payload", name)?;
    let sn = iceoryx2::prelude::ServiceName::new("minslip/payload")
        .map_err(|e| anyhow!("service name: {e:?}"))?;
    let ps = iox
        .node()
        .service_builder(&sn)
        .publish_subscribe::<[u8]>()
        .subscriber_max_buffer_size(4)
        .open_or_create()
        .map_err(|e| anyhow!("payload service: {e}"))?;
    let ev = iox
        .node()
        .service_builder(&sn)
        .event()
        .open_or_create()
        .map_err(|e| anyhow!("event service: {e}"))?;
    Ok((iox, ps, ev))
}

fn iox_sub(name: &str, bytes: usize, fifo: impl Fn()) -> Result<PeerResult> {
    let (_iox, ps, ev) = iox_services(name)?;
    let sub = made(ps.subscriber_builder().create(), "subscriber")?;
    let listener = made(ev.listener_builder().create(), "listener")?;
    let mut t = Tally::new()?;
    fifo();
    ready()?;
    let mut idle = Idle::new();
    'run: while !idle.over() {
        let _ = listener.timed_wait(|_| {}, Duration::from_millis(100));
        while let Some(s) = sub.receive().map_err(|e| anyhow!("receive: {e}"))? {
            let now = monotonic_ns();
            idle.heard();
            if !t.take(s.payload(), now, bytes) {
                break 'run;
            }
        }
    }
    Ok(t.result())
}

/// The publishing side: `a.samples` samples of `a.bytes` at `a.rate_hz`.
fn iox_pub(a: &PayloadPeerArgs, fifo: impl Fn()) -> Result<PeerResult> {
    let (name, bytes, rate_hz, samples) = (a.name.as_str(), a.bytes, a.rate_hz, a.samples);
    let (_iox, ps, ev) = iox_services(name)?;
    let publisher = ps
        .publisher_builder()
        .initial_max_slice_len(bytes)
        .create()
        .map_err(|e| anyhow!("publisher: {e}"))?;
    let notifier = made(ev.notifier_builder().create(), "notifier")?;
    fifo();
    publish_all(rate_hz, samples, |seq| {
        let mut s = made(publisher.loan_slice_uninit(bytes), "loan")?;
        let p = s.payload_mut();
        // SAFETY: `p` is the loan's `bytes >= HEADER` bytes; `fill_raw` writes every one, so
        // the sample is initialised when `assume_init` is called.
        let s = unsafe {
            fill_raw(p.as_mut_ptr().cast::<u8>(), p.len(), seq);
            s.assume_init()
        };
        s.send().map_err(|e| anyhow!("send: {e}"))?;
        notifier.notify().map_err(|e| anyhow!("notify: {e}"))?;
        Ok(())
    })
}

fn uds_sub(name: &str, bytes: usize, fifo: impl Fn()) -> Result<PeerResult> {
    let path = uds_path(name);
    minslip_transport::uds::remove_stale_socket(&path);
    let l = std::os::unix::net::UnixListener::bind(&path)
        .with_context(|| format!("binding {}", path.display()))?;
    let mut buf = vec![0u8; bytes];
    let mut t = Tally::new()?;
    fifo();
    ready()?;
    let (mut s, _) = l.accept().context("accepting the publisher")?;
    let _ = std::fs::remove_file(&path);
    loop {
        match s.read_exact(&mut buf) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => break,
            Err(e) => return Err(e).context("reading a sample"),
        }
        let now = monotonic_ns();
        if !t.take(&buf, now, bytes) {
            break;
        }
    }
    Ok(t.result())
}

/// The publishing side: `a.samples` samples of `a.bytes` at `a.rate_hz`.
fn uds_pub(a: &PayloadPeerArgs, fifo: impl Fn()) -> Result<PeerResult> {
    let (name, bytes, rate_hz, samples) = (a.name.as_str(), a.bytes, a.rate_hz, a.samples);
    let path = uds_path(name);
    let mut s = std::os::unix::net::UnixStream::connect(&path)
        .with_context(|| format!("connecting to {}", path.display()))?;
    let mut buf = vec![0u8; bytes];
    fifo();
    publish_all(rate_hz, samples, |seq| {
        fill(&mut buf, seq);
        s.write_all(&buf).context("writing a sample")
    })
}

fn zenoh_session(listen: Vec<String>, connect: Vec<String>) -> Result<zenoh::Session> {
    minslip_zenoh_bridge::open(&minslip_zenoh_bridge::ZenohConfig {
        listen,
        connect,
        multicast: false,
        file: None,
    })
    .context("opening the zenoh session")
}

fn zenoh_sub(port: u16, bytes: usize, fifo: impl Fn()) -> Result<PeerResult> {
    use zenoh::Wait;
    let session = zenoh_session(vec![zenoh_endpoint(port)], vec![])?;
    let sub = made(
        session.declare_subscriber(ZENOH_KEY).wait(),
        "zenoh subscriber",
    )?;
    let mut t = Tally::new()?;
    fifo();
    ready()?;
    let mut idle = Idle::new();
    while !idle.over() {
        let Some(sample) = sub
            .recv_timeout(Duration::from_millis(100))
            .map_err(|e| anyhow!("zenoh receive: {e}"))?
        else {
            continue;
        };
        let data = sample.payload().to_bytes();
        let now = monotonic_ns();
        idle.heard();
        if !t.take(&data, now, bytes) {
            break;
        }
    }
    let r = t.result();
    let _ = session.close().wait();
    Ok(r)
}

fn zenoh_pub(
    port: u16,
    bytes: usize,
    rate_hz: f64,
    samples: u64,
    shm: bool,
    fifo: impl Fn(),
) -> Result<PeerResult> {
    use zenoh::Wait;
    use zenoh::qos::CongestionControl;
    use zenoh::shm::{BlockOn, GarbageCollect, ShmProviderBuilder};
    let session = zenoh_session(vec![], vec![zenoh_endpoint(port)])?;
    let publisher = session
        .declare_publisher(ZENOH_KEY)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| anyhow!("zenoh publisher: {e}"))?;
    // zenoh's shared-memory transport: samples allocated in its POSIX shared-memory pool (room
    // for a few in flight) are passed to a peer on the same host by reference.
    let provider = if shm {
        Some(
            ShmProviderBuilder::default_backend(bytes * 8 + 4096)
                .wait()
                .map_err(|e| anyhow!("zenoh shared-memory provider: {e}"))?,
        )
    } else {
        None
    };
    let t0 = Instant::now();
    while !publisher
        .matching_status()
        .wait()
        .map_err(|e| anyhow!("zenoh matching: {e}"))?
        .matching()
    {
        if t0.elapsed() > Duration::from_secs(10) {
            bail!("the zenoh subscriber was not matched within 10 s");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    fifo();
    let r = publish_all(rate_hz, samples, |seq| {
        let put = match &provider {
            Some(p) => {
                let mut buf = p
                    .alloc(bytes)
                    .with_policy::<BlockOn<GarbageCollect>>()
                    .wait()
                    .map_err(|e| anyhow!("zenoh shared-memory alloc: {e:?}"))?;
                fill(&mut buf, seq);
                publisher.put(buf).wait()
            }
            None => {
                let mut buf = vec![0u8; bytes];
                fill(&mut buf, seq);
                publisher.put(buf).wait()
            }
        };
        put.map_err(|e| anyhow!("zenoh put: {e}"))
    });
    // The last samples (the end marker among them) may still be on their way, or in this
    // process's shared memory: close the session in order before the process goes.
    std::thread::sleep(Duration::from_millis(200));
    let _ = session.close().wait();
    r
}
