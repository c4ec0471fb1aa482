"""A Foxglove WebSocket client (protocol ARGV[3], default `foxglove.sdk.v1`, the one Foxglove
speaks) for ARGV[2] seconds: subscribes to every advertised channel and counts the binary message
data frames (op 0x01: u8 op, u32 subscription id, u64 log time, payload) per topic. With ARGV[4],
a JSON list of attitude commands, it advertises a JSON client channel on
/minslip/command/attitude and publishes each (op 0x01: u8 op, u32 channel id, payload); the
server's status messages (its replies) are kept."""
import asyncio
import json
import struct
import sys
import time

import websockets


async def main(url: str, seconds: float, subprotocol: str, commands: list) -> dict:
    out = {"server": None, "channels": {}, "messages": {}, "bytes": {}, "status": []}
    deadline = time.monotonic() + seconds
    # The server may start after us: retry the connection until the deadline.
    while True:
        try:
            # A short close: a client that stopped reading need not wait for the server's.
            ws = await websockets.connect(
                url, subprotocols=[subprotocol], max_size=None, close_timeout=0.5)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.1)
    async with ws:
        out["subprotocol"] = ws.subprotocol
        subs = {}
        last = {}
        while time.monotonic() < deadline:
            try:
                m = await asyncio.wait_for(ws.recv(), 0.2)
            except asyncio.TimeoutError:
                continue
            except websockets.exceptions.ConnectionClosed:
                break
            if isinstance(m, str):
                j = json.loads(m)
                if j["op"] == "serverInfo":
                    out["server"] = j["name"]
                    out["capabilities"] = j.get("capabilities", [])
                    if commands:
                        await ws.send(json.dumps({"op": "advertise", "channels": [{
                            "id": 1, "topic": "/minslip/command/attitude", "encoding": "json",
                            "schemaName": "minslip.AttitudeCommandRequest"}]}))
                        for c in commands:
                            await ws.send(struct.pack("<BI", 1, 1) + json.dumps(c).encode())
                elif j["op"] == "status":
                    out["status"].append({"level": j["level"], "message": j["message"]})
                elif j["op"] == "advertise":
                    new = []
                    for c in j["channels"]:
                        out["channels"][c["topic"]] = [c["encoding"], c.get("schemaName", "")]
                        sid = len(subs) + 1
                        subs[sid] = c["topic"]
                        new.append({"id": sid, "channelId": c["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif m[0] == 1:
                sid, t = struct.unpack_from("<IQ", m, 1)
                topic = subs.get(sid, "?")
                # Each channel's log times go forward (one clock a channel).
                if t < last.get(topic, 0):
                    back = out.setdefault("out_of_order", {})
                    back[topic] = back.get(topic, 0) + 1
                last[topic] = t
                out["messages"][topic] = out["messages"].get(topic, 0) + 1
                out["bytes"][topic] = out["bytes"].get(topic, 0) + len(m) - 13
    return out


subprotocol = sys.argv[3] if len(sys.argv) > 3 else "foxglove.sdk.v1"
commands = json.loads(sys.argv[4]) if len(sys.argv) > 4 else []
json.dump(asyncio.run(main(sys.argv[1], float(sys.argv[2]), subprotocol, commands)), sys.stdout)
