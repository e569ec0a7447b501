#!/usr/bin/env python3
"""Every message of a SIL recording decoded by readers nobody here wrote, and the layout checked.

Usage: mcap-decode.py RECORDING.mcap LAYOUT.json PROTO

- Decodes every message with the Python `mcap` reader and the matching decoder: protobuf
  channels by `mcap-protobuf-support` from the schema embedded in the file, JSON channels by
  `json`. A channel whose encoding no decoder reads fails the check.
- Every log and publish time is a real instant, after 2000-01-01T00:00:00Z.
- Every `/scene` message is below SCENE_BOUND bytes.
- The raw channels carry what their schema says: `frame` equal to the MCAP sequence, flight time
  plus one epoch equal to the log time, every vector of its documented length.
- PROTO (the schema's documentation, `lander.proto`) compiled by protoc (grpcio-tools) is the
  schema the file embeds: the same messages, fields, numbers, labels, types and packing.
- The layout names only channels the recording has, and every plot path resolves to a number
  in at least one message of its channel.
"""

import json
import os
import subprocess
import sys
import tempfile
from collections import Counter

from google.protobuf import descriptor_pb2
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

# 2000-01-01T00:00:00Z in ns since 1970.
Y2000_NS = 946_684_800 * 10**9
# The incremental /scene sends the site, the vehicle, a 128-point overview of each track and the
# last 10 s of it: 23,249 bytes at most on the baseline. A resend of the whole track, what the
# bound is there to catch, was 574,595 bytes. 64 KiB leaves room for longer flights' overviews.
SCENE_BOUND = 64 * 1024
VECTORS = {
    "/sil/sensor_frame": {
        ("imu", "delta_theta_body_rad"): 3, ("imu", "delta_v_body_m_s"): 3, ("star_tracker", "value"): 4,
        ("altimeter_m", "value"): 1, ("trn_body_m", "value"): 3, ("velocimeter_body_m_s", "value"): 3,
        ("hda_body_m", "value"): 3,
    },
    "/sil/actuator_cmd": {("thrust_accel_body_m_s2",): 3, ("torque_body_n_m",): 3},
}


class JsonDecoderFactory(McapDecoderFactory):
    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None


def field(obj, path):
    for p in path:
        obj = getattr(obj, p)
    return obj


def resolve(msg, path):
    """A Foxglove message path's field (`a.b.c`) in a decoded JSON message, or None."""
    for p in path.split("."):
        if not isinstance(msg, dict) or p not in msg:
            return None
        msg = msg[p]
    return msg


def layout_refs(layout):
    """(topic, field path or None) for every channel the layout's panels name."""
    refs = []
    for panel, cfg in layout["configById"].items():
        kind = panel.split("!")[0]
        if kind == "Plot":
            for p in cfg["paths"]:
                topic, _, path = p["value"].partition(".")
                refs.append((panel, topic, path))
        elif kind == "3D":
            refs += [(panel, t, None) for t in cfg.get("topics", {})]
        elif kind == "Log":
            refs.append((panel, cfg["topicToRender"], None))
        elif kind == "RawMessages":
            refs.append((panel, cfg["topicPath"].partition(".")[0], None))
        else:
            raise SystemExit(f"layout: panel {panel} of a kind this check does not know")
    return refs


def descriptor_fields(fds):
    out = {}
    for f in fds.file:
        for m in f.message_type:
            for fl in m.field:
                out[(f.package, m.name, fl.name)] = (fl.number, fl.label, fl.type, fl.type_name, fl.options.packed)
    return out


def protoc(proto):
    from grpc_tools import protoc as pc

    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "set.pb")
        code = pc.main(["protoc", f"-I{os.path.dirname(os.path.abspath(proto))}", f"--descriptor_set_out={out}",
                        os.path.basename(proto)])
        if code != 0:
            raise SystemExit(f"protoc failed on {proto} (exit {code})")
        fds = descriptor_pb2.FileDescriptorSet()
        with open(out, "rb") as f:
            fds.ParseFromString(f.read())
        return fds


def main():
    path, layout_path, proto = sys.argv[1], sys.argv[2], sys.argv[3]
    failures = []
    counts, encodings, scene_max = Counter(), {}, 0
    epochs = set()
    samples = {}
    embedded = None
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[ProtobufDecoderFactory(), JsonDecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            t = channel.topic
            counts[t] += 1
            encodings[t] = (channel.message_encoding, schema.encoding if schema else "", schema.name if schema else "")
            if message.log_time < Y2000_NS or message.publish_time < Y2000_NS:
                failures.append(f"{t} seq {message.sequence}: log time {message.log_time} before 2000-01-01")
            if t == "/scene":
                scene_max = max(scene_max, len(message.data))
            if t in VECTORS:
                if embedded is None and schema.encoding == "protobuf":
                    embedded = descriptor_pb2.FileDescriptorSet()
                    embedded.ParseFromString(schema.data)
                if decoded.frame != message.sequence:
                    failures.append(f"{t}: frame {decoded.frame} in the message with sequence {message.sequence}")
                epochs.add(message.log_time - decoded.time_ns)
                for p, n in VECTORS[t].items():
                    if len(field(decoded, p)) != n:
                        failures.append(f"{t} seq {message.sequence}: {'.'.join(p)} has {len(field(decoded, p))} "
                                        f"components, not {n}")
            elif isinstance(decoded, dict):
                samples.setdefault(t, []).append(decoded)
            if len(failures) > 20:
                break
    if len(epochs) != 1 or min(epochs) < Y2000_NS:
        failures.append(f"the raw channels' log time less flight time is not one epoch after 2000: {sorted(epochs)[:5]}")
    for t, (enc, schema_enc, name) in sorted(encodings.items()):
        if enc not in ("protobuf", "json") or not name:
            failures.append(f"{t}: encoding {enc!r}, schema {name!r} ({schema_enc!r})")
    if scene_max >= SCENE_BOUND:
        failures.append(f"/scene: a message of {scene_max} bytes, the bound is {SCENE_BOUND}")
    if embedded is None:
        failures.append("no protobuf schema read from the raw channels")
    else:
        compiled, have = descriptor_fields(protoc(proto)), descriptor_fields(embedded)
        if compiled != have:
            diff = sorted(set(compiled.items()) ^ set(have.items()))
            failures.append(f"{proto} compiled by protoc differs from the embedded schema: {diff[:6]}")
    with open(layout_path) as f:
        layout = json.load(f)
    refs = layout_refs(layout)
    for panel, topic, p in refs:
        if topic not in counts:
            failures.append(f"layout {panel}: channel {topic} is not in the recording")
        elif p and topic in samples and not any(isinstance(resolve(m, p), (int, float)) for m in samples[topic]):
            failures.append(f"layout {panel}: {topic}.{p} is a number in no message of {topic}")
    if failures:
        for m in failures:
            print(f"{path}: {m}", file=sys.stderr)
        sys.exit(1)
    print(f"{path}: {sum(counts.values())} messages on {len(counts)} channels decoded "
          f"({', '.join(sorted({e[0] for e in encodings.values()}))}); log times after 2000-01-01; "
          f"largest /scene {scene_max} bytes (bound {SCENE_BOUND}); {proto} compiled by protoc equals the "
          f"embedded schema; layout: {len(refs)} references to {len({r[1] for r in refs})} channels, all present")


if __name__ == "__main__":
    main()
