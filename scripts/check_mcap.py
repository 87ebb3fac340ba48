#!/usr/bin/env python3
"""Read a skinage run file with the independent Python `mcap` reader, every CRC checked.

Checks, without any skinage code: the file parses from start to end (chunk, data-section,
summary and attachment CRCs validated); every stage's metadata names an output digest, and the
SHA-256 of the bytes on its `/<stage>/canonical` topic equals it; the stage key follows from
its name, version, parameters and inputs (recomputed here from the documented layout); every
input file digest matches its attachment (an attachment whose media type ends in `+zstd` is a
zstd frame of the file: its declared size is checked against the reader's limit before it is
decompressed); every view message decodes with Foxglove's published Protobuf schemas
(check_views.py). Exit 0 when all hold, 1 otherwise.
"""
import hashlib
import json
import struct
import sys

import zstandard
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from check_views import check_views


def canonical_str(text: str) -> bytes:
    raw = text.encode()
    return struct.pack("<Q", len(raw)) + raw


def stage_key(name, version, parameters, inputs):
    out = canonical_str("skinage.stage_key.v1") + canonical_str(name)
    out += struct.pack("<I", version)
    out += struct.pack("<Q", len(parameters)) + parameters
    out += struct.pack("<Q", len(inputs))
    for item in inputs:
        out += canonical_str(item["label"]) + bytes.fromhex(item["sha256"])
    return hashlib.sha256(out).hexdigest()


# The largest attachment skinage's reader accepts (MAX_ATTACHMENT_BYTES), decompressed.
MAX_ATTACHMENT_BYTES = 256 << 20
ZSTD_MEDIA_SUFFIX = "+zstd"


def attachment_bytes(attachment) -> bytes:
    """The input file an attachment carries: its data, or a `+zstd` one's decompressed."""
    if not attachment.media_type.endswith(ZSTD_MEDIA_SUFFIX):
        return attachment.data
    declared = zstandard.frame_content_size(attachment.data)
    if declared < 0:
        raise ValueError(f"attachment `{attachment.name}`: its zstd frame does not declare its size")
    if declared > MAX_ATTACHMENT_BYTES:
        raise ValueError(
            f"attachment `{attachment.name}`: its zstd frame declares {declared} bytes, "
            f"over the limit of {MAX_ATTACHMENT_BYTES}"
        )
    data = zstandard.ZstdDecompressor().decompress(attachment.data, max_output_size=declared)
    if len(data) != declared:
        raise ValueError(f"attachment `{attachment.name}`: {len(data)} bytes, its frame declares {declared}")
    return data


def listed_images(canonical: bytes) -> list:
    """(name, width, height) of each picture a render output (`skinage.render.v1`) lists."""
    def take(n):
        nonlocal at
        piece = canonical[at : at + n]
        if len(piece) != n:
            raise ValueError("the render output is cut short")
        at += n
        return piece

    def text():
        return take(struct.unpack("<Q", take(8))[0]).decode()

    at = 0
    if text() != "skinage.render.v1":
        raise ValueError("the render output is no skinage.render.v1")
    listed = []
    for _ in range(struct.unpack("<Q", take(8))[0]):
        name = text()
        width, height = struct.unpack("<II", take(8))
        text()  # the pixel format
        take(32)  # the pixels' SHA-256
        listed.append((name, width, height))
    if at != len(canonical):
        raise ValueError("bytes after the render output's last picture")
    return listed


def check(path: str) -> list:
    problems = []
    with open(path, "rb") as f:
        # A linear pass over every record, with CRC validation.
        records = sum(1 for _ in StreamReader(f, skip_magic=False, emit_chunks=False, validate_crcs=True).records)
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        attachments = {a.name: attachment_bytes(a) for a in reader.iter_attachments()}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        payloads = {}
        for _schema, channel, message in reader.iter_messages():
            payloads.setdefault(channel.topic, []).append(message.data)
    if "run" not in metadata:
        problems.append("no `run` metadata")
    stages = [name for name in metadata if name.startswith("stage.")]
    if not stages:
        problems.append("no stage records")
    for name in stages:
        fields = metadata[name]
        topic = fields["output_topic"]
        messages = payloads.get(topic, [])
        if len(messages) != 1:
            problems.append(f"{name}: {len(messages)} messages on {topic}")
            continue
        digest = hashlib.sha256(messages[0]).hexdigest()
        if digest != fields["output"]:
            problems.append(f"{name}: output {digest[:12]} != recorded {fields['output'][:12]}")
        inputs = json.loads(fields["inputs"])
        key = stage_key(fields["stage"], int(fields["version"]), bytes.fromhex(fields["parameters"]), inputs)
        if key != fields["key"]:
            problems.append(f"{name}: key {key[:12]} != recorded {fields['key'][:12]}")
        for item in inputs:
            if item["label"].startswith("file:"):
                data = attachments.get(item["label"][5:])
                if data is None or hashlib.sha256(data).hexdigest() != item["sha256"]:
                    problems.append(f"{name}: input {item['label']} does not match its attachment")
    image_sizes = {}
    with open(path, "rb") as f:
        view_problems, views = check_views(make_reader(f, validate_crcs=True), image_sizes)
    problems += view_problems
    # Every picture the run carries (PNG, or a JPEG preview) is of the size the render lists.
    render = metadata.get("stage.render")
    if render is not None and len(payloads.get(render["output_topic"], [])) == 1:
        for name, width, height in listed_images(payloads[render["output_topic"]][0]):
            topic = "/render/" + name.replace(".", "/")
            carried = image_sizes.get(topic)
            if carried is None and topic in payloads and name != "contact_sheet":
                problems.append(f"render: {topic} holds no readable picture")
            elif carried is not None and carried != (width, height):
                problems.append(f"render: {topic} is {carried[0]}x{carried[1]}, listed {width}x{height}")
    print(
        f"{path}: {records} records, {summary.statistics.message_count} messages, "
        f"{len(attachments)} attachments, {len(stages)} stages, {views} views decoded, "
        f"{'ok' if not problems else 'PROBLEMS'} (python mcap reader)"
    )
    return problems


def main(paths):
    failed = False
    for path in paths:
        try:
            problems = check(path)
        except Exception as error:  # any reader error is a failed check, reported by file
            problems = [f"{type(error).__name__}: {error}"]
        for problem in problems:
            print(f"{path}: {problem}", file=sys.stderr)
        failed |= bool(problems)
    return 1 if failed else 0


if __name__ == "__main__":
    if len(sys.argv) < 2:
        print("usage: check_mcap.py RUN.mcap...", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1:]))
