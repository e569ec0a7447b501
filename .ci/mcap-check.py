#!/usr/bin/env python3
"""A recording read by a reader nobody here wrote: the official Python `mcap` package.

Usage: mcap-check.py RECORDING.mcap REPORT.json [END]

Reads the file twice, with the seeking reader and the streaming (non-seeking) reader, both with
CRC validation on, and checks that they agree with each other and with `lander report --json`
(REPORT.json): the message count per topic, the scenario attachment, the run metadata, and the
`lander.digest` record that closes the data (its message count equal to the messages read, its
`end` equal to END: `finished` by default, `recovered` for a file `lander recover` wrote). Both
readers also read every message in log-time order (the seeking reader through the summary's
indexes). Exits non-zero, naming what differs, on any disagreement.
"""

import json
import sys
from collections import Counter

from mcap.reader import NonSeekingReader, SeekingReader


def read(path, reader_type):
    """Messages per topic, metadata and attachments; one reader per query (a non-seeking reader
    answers one)."""
    with open(path, "rb") as f:
        reader = reader_type(f, validate_crcs=True)
        topics = Counter(channel.topic for _, channel, _ in reader.iter_messages(log_time_order=False))
    with open(path, "rb") as f:
        times = [m.log_time for _, _, m in reader_type(f, validate_crcs=True).iter_messages(log_time_order=True)]
    if len(times) != sum(topics.values()) or times != sorted(times):
        raise SystemExit(f"{path}: {reader_type.__name__} in log-time order: {len(times)} messages, "
                         f"{sum(topics.values())} in file order, sorted: {times == sorted(times)}")
    with open(path, "rb") as f:
        metadata = {m.name: dict(m.metadata) for m in reader_type(f, validate_crcs=True).iter_metadata()}
    with open(path, "rb") as f:
        attachments = [a.name for a in reader_type(f, validate_crcs=True).iter_attachments()]
    return topics, metadata, attachments


def main():
    path, report_path = sys.argv[1], sys.argv[2]
    end = sys.argv[3] if len(sys.argv) > 3 else "finished"
    with open(report_path) as f:
        report = json.load(f)
    seeking = read(path, SeekingReader)
    streaming = read(path, NonSeekingReader)
    failures = []
    if seeking != streaming:
        failures.append("the seeking and streaming readers disagree")
    topics, metadata, attachments = seeking
    reported = {topic: n for topic, n in report["messages"].items() if n > 0}
    if dict(topics) != reported:
        failures.append(f"messages per topic: mcap {dict(topics)} vs lander report {report['messages']}")
    if attachments != ["scenario.toml"]:
        failures.append(f"attachments {attachments}, expected ['scenario.toml']")
    if metadata.get("lander.run") != report["metadata"]:
        failures.append(f"run metadata {metadata.get('lander.run')} vs lander report {report['metadata']}")
    digest = metadata.get("lander.digest")
    if digest is None or digest.get("end") != end:
        failures.append(f"lander.digest record {digest}: expected one with end={end}")
    elif int(digest["messages"]) != sum(topics.values()):
        failures.append(f"lander.digest covers {digest['messages']} messages, the file holds {sum(topics.values())}")
    if failures:
        for f in failures:
            print(f"{path}: {f}", file=sys.stderr)
        sys.exit(1)
    print(f"{path}: {sum(topics.values())} messages on {len(topics)} topics, CRCs valid (python mcap), "
          f"digest record {digest['digest']}, agrees with lander report")


if __name__ == "__main__":
    main()
