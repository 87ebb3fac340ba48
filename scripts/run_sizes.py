#!/usr/bin/env python3
"""Where the bytes of a skinage run file go: per topic group its messages, their bytes and, as
the run's chunks hold them, compressed (zstd level 9 per 4 MiB, as skinage writes chunks); the
attachments as stored. Prints a Markdown table (docs/record-format.md, "Size").

    .venv/bin/python scripts/run_sizes.py RUN.mcap
"""
import re
import sys

import zstandard
from mcap.reader import make_reader

CHUNK_BYTES = 4 << 20


def group_of(topic: str) -> str:
    """The topic with its age and instance names generalised: `/render/closeup/mouth/age40`
    → `/render/closeup/*/ageN`."""
    topic = re.sub(r"/age[0-9.]+", "/ageN", topic)
    topic = re.sub(r"^/expressions/[^/]+/", "/expressions/*/", topic)
    topic = re.sub(r"^/render/(closeup|strip|frames)/[^/]+", r"/render/\1/*", topic)
    return topic


def compressed_size(messages: list) -> int:
    compressor = zstandard.ZstdCompressor(level=9)
    total, piece = 0, bytearray()
    for message in messages:
        piece += message
        if len(piece) >= CHUNK_BYTES:
            total += len(compressor.compress(bytes(piece)))
            piece = bytearray()
    if piece:
        total += len(compressor.compress(bytes(piece)))
    return total


def main(path: str) -> int:
    groups = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        attachments = [(a.name, a.media_type, len(a.data)) for a in reader.iter_attachments()]
        for _schema, channel, message in reader.iter_messages():
            groups.setdefault(group_of(channel.topic), []).append(message.data)
    rows = [
        (name, len(messages), sum(map(len, messages)), compressed_size(messages))
        for name, messages in groups.items()
    ]
    rows.sort(key=lambda r: -r[3])
    print("| topics | messages | MB | MB compressed |")
    print("|---|---|---|---|")
    for name, count, raw, packed in rows:
        print(f"| `{name}` | {count} | {raw / 1e6:.2f} | {packed / 1e6:.2f} |")
    stored = sum(size for _, _, size in attachments)
    names = ", ".join(f"{name} {size / 1e6:.2f} ({media})" for name, media, size in attachments)
    print(f"| attachments ({names}) | {len(attachments)} | {stored / 1e6:.2f} | {stored / 1e6:.2f} |")
    total = sum(r[3] for r in rows) + stored
    print(f"\nsum of compressed messages and attachments: {total / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: run_sizes.py RUN.mcap", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
