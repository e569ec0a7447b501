#!/usr/bin/env python3
"""`lander sil --live` watched by a WebSocket client nobody here wrote, speaking Foxglove's protocol.

Usage: live-check.py LANDER FRAMES LAYOUT.json

Starts `LANDER sil --seed 1 --frames FRAMES --live 127.0.0.1:0 --live-wait-s 20 --json`, reads
the port from the recorder's line on stderr, connects with the `websockets` package under the
subprotocol `foxglove.sdk.v1` (the Foxglove SDK's name for `foxglove.websocket.v1`: inline schemas,
the same messages), subscribes to every advertised channel and reads until the
server closes the connection at the end of the run. Checks:

- the server's advertisement has every channel the layout names, each with a schema;
- every raw sensor frame and command of the run arrives (FRAMES of each, sequence 0 .. FRAMES - 1
  in the `frame` field), decoded with protobuf from the advertised schema;
- every JSON message parses; every log time is after 2000-01-01;
- `lander sil` exits 0 and its summary counts FRAMES frames.
"""

import asyncio
import base64
import json
import re
import struct
import subprocess
import sys

import websockets
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

Y2000_NS = 946_684_800 * 10**9


def layout_topics(path):
    with open(path) as f:
        layout = json.load(f)
    topics = set()
    for panel, cfg in layout["configById"].items():
        for p in cfg.get("paths", []):
            topics.add(p["value"].partition(".")[0])
        topics.update(cfg.get("topics", {}).keys())
        for k in ("topicToRender", "topicPath"):
            if k in cfg:
                topics.add(cfg[k].partition(".")[0])
    return topics


def proto_classes(schema_b64):
    fds = descriptor_pb2.FileDescriptorSet()
    fds.ParseFromString(base64.b64decode(schema_b64))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return pool


async def watch(port, frames):
    uri = f"ws://127.0.0.1:{port}"
    got = {}
    failures = []
    async with websockets.connect(uri, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        if ws.subprotocol != "foxglove.sdk.v1":
            failures.append(f"subprotocol {ws.subprotocol}")
        channels = {}
        subscribed = False
        async for raw in ws:
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg.get("op") == "advertise":
                    for c in msg["channels"]:
                        channels[c["id"]] = c
                    # Subscribe once every channel is known (the server advertises them together).
                    if not subscribed:
                        subs = [{"id": i, "channelId": cid} for i, cid in enumerate(sorted(channels))]
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                        sub_topic = {i: channels[cid] for i, cid in enumerate(sorted(channels))}
                        subscribed = True
                continue
            if raw[0] != 0x01:
                continue
            sub, log_time = struct.unpack_from("<IQ", raw, 1)
            payload = raw[13:]
            c = sub_topic[sub]
            got.setdefault(c["topic"], []).append((log_time, payload))
    return channels, got, failures


def main():
    lander, frames, layout = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    proc = subprocess.Popen([lander, "sil", "--seed", "1", "--frames", str(frames), "--live", "127.0.0.1:0",
                             "--live-wait-s", "20", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    port = None
    stderr_lines = []
    for line in proc.stderr:
        stderr_lines.append(line)
        m = re.search(r"live view on ws://127\.0\.0\.1:(\d+)", line)
        if m:
            port = int(m.group(1))
            break
    if port is None:
        proc.kill()
        raise SystemExit(f"no live view address on stderr: {''.join(stderr_lines)}")
    channels, got, failures = asyncio.run(watch(port, frames))
    out, err = proc.communicate(timeout=300)
    if proc.returncode != 0:
        failures.append(f"lander sil exited {proc.returncode}: {err[-2000:]}")
    else:
        summary = json.loads(out)
        if summary.get("frames_checked") != frames:
            failures.append(f"the run's summary checked {summary.get('frames_checked')} frames, not {frames}")
    advertised = {c["topic"]: c for c in channels.values()}
    for t in sorted(layout_topics(layout)):
        if t not in advertised:
            failures.append(f"the layout's channel {t} is not advertised")
    for t, c in advertised.items():
        if not c.get("schemaName") or not c.get("schema"):
            failures.append(f"{t}: advertised without a schema")
    pools = {}
    for t in ("/sil/sensor_frame", "/sil/actuator_cmd"):
        c = advertised[t]
        if c["encoding"] != "protobuf" or c.get("schemaEncoding") != "protobuf":
            failures.append(f"{t}: encoding {c['encoding']}, schema encoding {c.get('schemaEncoding')}")
            continue
        pool = proto_classes(c["schema"])
        cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(c["schemaName"]))
        seen = []
        for log_time, payload in got.get(t, []):
            m = cls()
            m.ParseFromString(payload)
            seen.append(m.frame)
        if seen != list(range(frames)):
            failures.append(f"{t}: {len(seen)} messages received, frames {seen[:3]}..{seen[-3:]}, expected 0..{frames - 1}")
    n = 0
    for t, msgs in got.items():
        for log_time, payload in msgs:
            n += 1
            if log_time < Y2000_NS:
                failures.append(f"{t}: log time {log_time} before 2000-01-01")
                break
            if advertised[t]["encoding"] == "json":
                json.loads(payload)
    for t in ("/tf", "/scene", "/nav/error", "/gnc/dv", "/gnc/thrust", "/nav/sensors", "/log", "/sil/summary"):
        if not got.get(t):
            failures.append(f"{t}: no message received")
    if failures:
        for f in failures:
            print(f"live: {f}", file=sys.stderr)
        sys.exit(1)
    print(f"live: {n} messages on {len(got)} channels received over foxglove.sdk.v1 from port {port}; "
          f"{frames} sensor frames and commands decoded from the advertised protobuf schema; "
          f"the layout's {len(layout_topics(layout))} channels advertised")


if __name__ == "__main__":
    main()
