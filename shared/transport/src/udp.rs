//! UDP helpers for the hardware link (the bridge and the emulated controllers).

use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};

/// Reads every datagram waiting on the non-blocking `sock` into `buf` and hands each to `f`
/// with its sender, until none is left. An ICMP "port unreachable" left by an earlier send to
/// a peer that is not listening yet is skipped. A datagram longer than `buf` is truncated by
/// the kernel; `f` sees only what fits (the protocol's decoder then refuses it by length).
pub fn drain<E>(
    sock: &UdpSocket,
    buf: &mut [u8],
    mut f: impl FnMut(&[u8], SocketAddr) -> Result<(), E>,
    io: impl Fn(std::io::Error) -> E,
) -> Result<(), E> {
    loop {
        match sock.recv_from(buf) {
            Ok((len, from)) => f(&buf[..len], from)?,
            Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
            Err(e) if e.kind() == ErrorKind::ConnectionRefused => {}
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(io(e)),
        }
    }
}

/// Waits until `sock` is readable or `timeout` passes (nanosecond precision: `ppoll`);
/// true when readable. A signal is a wake-up, not an error.
pub fn wait_readable(sock: &UdpSocket, timeout: std::time::Duration) -> std::io::Result<bool> {
    use std::os::fd::AsRawFd;
    crate::poll::wait_readable(sock.as_raw_fd(), timeout)
}
