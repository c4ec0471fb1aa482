// @foxglove/ws-protocol's own client, at its defaults (its subprotocol,
// foxglove.websocket.v1), against a live minslip view: connect (retrying while the run
// starts), advertise a JSON client channel on /minslip/command/attitude, publish each
// command of ARGV[4..] (JSON) after ARGV[3] s, and print as JSON what the server said: its
// name and capabilities, the subprotocol, the status messages (the replies), the topics seen.
// ARGV[2]: the URL; the client leaves after ARGV[5] s (default 4).
"use strict";
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

const [url, delayS, commandsJson, stayS] = process.argv.slice(2);
const commands = JSON.parse(commandsJson || "[]");
const out = { server: null, capabilities: [], subprotocol: null, status: [], topics: [] };
const deadline = Date.now() + 20000;

function connect() {
  const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  ws.on("error", () => {});
  const client = new FoxgloveClient({ ws });
  let opened = false;
  client.on("open", () => {
    opened = true;
    out.subprotocol = ws.protocol;
  });
  client.on("serverInfo", (info) => {
    out.server = info.name;
    out.capabilities = info.capabilities;
    setTimeout(() => {
      const id = client.advertise({
        topic: "/minslip/command/attitude",
        encoding: "json",
        schemaName: "minslip.AttitudeCommandRequest",
      });
      for (const c of commands) {
        client.sendMessage(id, new TextEncoder().encode(JSON.stringify(c)));
      }
    }, Number(delayS) * 1000);
    setTimeout(() => {
      client.close();
      process.stdout.write(JSON.stringify(out));
      process.exit(0);
    }, Number(stayS || 4) * 1000);
  });
  client.on("status", (s) => out.status.push({ level: s.level, message: s.message }));
  client.on("advertise", (chs) => {
    for (const c of chs) out.topics.push(c.topic);
  });
  client.on("close", () => {
    if (!opened && Date.now() < deadline) setTimeout(connect, 100);
  });
}
connect();
