"""Reads an MCAP file with the `mcap` package and decodes every message with its schema
(Foxglove's well-known schemas by mcap-protobuf-support, minslip's JSON ones by their JSON
Schema's encoding): prints what a Foxglove user would see, as JSON."""
import json
import sys

from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


class JsonDecoderFactory(McapDecoderFactory):
    """Messages of `json` encoding (a `jsonschema` schema), as Foxglove reads them."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding == "json" and schema is not None and schema.encoding == "jsonschema":
            return lambda data: json.loads(data)
        return None


out = {"channels": {}, "schemas": {}, "metadata": {}, "attachments": [], "first": {}, "events": []}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
    summary = reader.get_summary()
    for ch in summary.channels.values():
        sch = summary.schemas[ch.schema_id]
        out["channels"][ch.topic] = summary.statistics.channel_message_counts.get(ch.id, 0)
        out["schemas"][ch.topic] = [sch.name, sch.encoding, ch.message_encoding]
        if sch.encoding == "jsonschema":
            # What the schema says of each field (its units and meaning).
            props = json.loads(sch.data).get("properties", {})
            out.setdefault("descriptions", {})[ch.topic] = {
                k: v.get("description", "") for k, v in props.items()
            }
    last = {}
    decoded = 0
    for schema, ch, msg, dec in reader.iter_decoded_messages():
        decoded += 1
        if msg.log_time < last.get(ch.topic, 0):
            out.setdefault("out_of_order", []).append(ch.topic)
        last[ch.topic] = msg.log_time
        if ch.topic not in out["first"]:
            text = json.dumps(dec) if isinstance(dec, dict) else str(dec)
            out["first"][ch.topic] = {"log_time_ns": msg.log_time, "text": text}
        if ch.topic == "/minslip/events":
            out["events"].append(dec.message)
        if ch.topic == "/minslip/scene":
            # The last scene: what each entity says of itself (the feet's slip, the source).
            out["last_scene"] = {
                e.id: {kv.key: kv.value for kv in e.metadata} for e in dec.entities
            }
        if ch.topic == "/minslip/raw_frame" and (dec["held"] or dec["overran_periods"] > 0):
            out["miss_frames"] = out.get("miss_frames", 0) + 1
        if ch.topic == "/tf":
            t = dec.translation
            out["last_tf"] = [t.x, t.y, t.z]
    out["decoded"] = decoded
    out["message_count"] = summary.statistics.message_count
    for m in reader.iter_metadata():
        out["metadata"][m.name] = dict(m.metadata)
    for a in reader.iter_attachments():
        out["attachments"].append([a.name, a.media_type, len(a.data)])
json.dump(out, sys.stdout)
