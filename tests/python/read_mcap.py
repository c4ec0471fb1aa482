"""Reads an MCAP file with the `mcap` package and decodes every message with its schema
(mcap-protobuf-support): prints what a Foxglove user would see, as JSON."""
import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

out = {"channels": {}, "schemas": {}, "metadata": {}, "attachments": [], "first": {}, "events": []}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    summary = reader.get_summary()
    for ch in summary.channels.values():
        sch = summary.schemas[ch.schema_id]
        out["channels"][ch.topic] = summary.statistics.channel_message_counts.get(ch.id, 0)
        out["schemas"][ch.topic] = [sch.name, sch.encoding, ch.message_encoding]
    last = {}
    decoded = 0
    for schema, ch, msg, dec in reader.iter_decoded_messages():
        decoded += 1
        if msg.log_time < last.get(ch.topic, 0):
            out.setdefault("out_of_order", []).append(ch.topic)
        last[ch.topic] = msg.log_time
        if ch.topic not in out["first"]:
            out["first"][ch.topic] = {"log_time_ns": msg.log_time, "text": str(dec)}
        if ch.topic == "/minslip/events":
            out["events"].append(dec.message)
    out["decoded"] = decoded
    out["message_count"] = summary.statistics.message_count
    for m in reader.iter_metadata():
        out["metadata"][m.name] = dict(m.metadata)
    for a in reader.iter_attachments():
        out["attachments"].append([a.name, a.media_type, len(a.data)])
json.dump(out, sys.stdout)
