"""Outside clients that cost a Foxglove server: ARGV = MODE URL N SECONDS.

MODE:
  slow    N WebSocket clients subscribe to the largest channels (the terrain map, the scene)
          and then read nothing for SECONDS (the server's queue for them grows);
  silent  N raw connections finish the WebSocket handshake, then neither read nor answer the
          server's pings;
  half    N raw TCP connections that never send a handshake;
  origin  N handshakes sent with `Origin: ARGV[5]`, each closed at once.

Prints JSON: connected (handshakes done), refused (HTTP 503 answers), closed (connections the
server closed before the end); for origin, status (the HTTP status answered)."""
import asyncio
import base64
import json
import os
import socket
import struct
import sys
import time

import websockets

LARGE = ("/minslip/terrain_map", "/minslip/scene")


async def slow(url, n, seconds):
    out = {"connected": 0, "refused": 0, "closed": 0}
    socks = []
    for _ in range(n):
        try:
            # A queue of one message and a small reader: once it holds one, the client stops
            # reading its socket and the server's queue for it grows.
            ws = await websockets.connect(
                url, subprotocols=["foxglove.sdk.v1"], max_queue=1, max_size=None,
                ping_interval=None, compression=None, close_timeout=0.5)
        except websockets.exceptions.InvalidStatus as e:
            out["refused"] += int(e.response.status_code == 503)
            continue
        out["connected"] += 1
        socks.append(ws)
        subs = []
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and not subs:
            m = await ws.recv()
            if isinstance(m, str):
                j = json.loads(m)
                if j["op"] == "advertise":
                    for c in j["channels"]:
                        if c["topic"] in LARGE:
                            subs.append({"id": len(subs) + 1, "channelId": c["id"]})
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
    await asyncio.sleep(seconds)
    for ws in socks:
        out["closed"] += int(ws.close_code is not None)
    return out


def raw_handshake(host, port, origin=None):
    key = base64.b64encode(os.urandom(16)).decode()
    extra = f"Origin: {origin}\r\n" if origin else ""
    return (f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            f"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n{extra}\r\n").encode()


def origin(url, origin_header):
    host, port = url.removeprefix("ws://").split(":")
    s = socket.create_connection((host, int(port.rstrip("/"))), timeout=5)
    s.sendall(raw_handshake(host, port, origin_header))
    head = b""
    while b"\r\n" not in head:
        chunk = s.recv(1)
        if not chunk:
            break
        head += chunk
    s.close()
    parts = head.split(b" ")
    return {"status": int(parts[1]) if len(parts) > 1 else 0}


def raw(url, n, seconds, handshake):
    host, port = url.removeprefix("ws://").split(":")
    port = int(port.rstrip("/"))
    out = {"connected": 0, "refused": 0, "closed": 0, "failed": 0}
    conns = []
    for _ in range(n):
        try:
            s = socket.create_connection((host, port), timeout=1)
        except OSError:
            out["failed"] += 1
            continue
        conns.append(s)
        if handshake:
            s.sendall(raw_handshake(host, port))
            head = b""
            try:
                while b"\r\n\r\n" not in head:
                    chunk = s.recv(1)
                    if not chunk:
                        break
                    head += chunk
            except OSError:
                pass
            if head.startswith(b"HTTP/1.1 101"):
                out["connected"] += 1
            elif b" 503 " in head.split(b"\r\n", 1)[0]:
                out["refused"] += 1
    time.sleep(seconds)
    # Closed by the server: a read returns at once (end of stream or an error), never blocks.
    for s in conns:
        s.setblocking(False)
        try:
            while True:
                chunk = s.recv(1 << 16)
                if not chunk:
                    out["closed"] += 1
                    break
        except BlockingIOError:
            pass
        except OSError:
            out["closed"] += 1
        s.close()
    return out


def main():
    mode, url, n, seconds = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
    if mode == "slow":
        out = asyncio.run(slow(url, n, seconds))
    elif mode in ("silent", "half"):
        out = raw(url, n, seconds, handshake=(mode == "silent"))
    elif mode == "origin":
        out = origin(url, sys.argv[5])
    else:
        sys.exit(f"unknown mode {mode}")
    json.dump(out, sys.stdout)


main()
