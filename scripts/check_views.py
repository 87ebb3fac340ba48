#!/usr/bin/env python3
"""Decode every view message of a skinage run file with Foxglove's published Protobuf schemas.

Independent of skinage: the decoder is Google's `protobuf` with the classes Foxglove publishes
on PyPI (`foxglove-schemas-protobuf`, compiled by Foxglove from its own .proto files). For each
message that has a schema (the views; the canonical topics have none) it checks:
- schema and message encoding are `protobuf`, and the schema is a published Foxglove one;
- the schema record's FileDescriptorSet describes that message as Foxglove publishes it (every
  message of every foxglove/ file it holds: field names, numbers, labels, types);
- the message decodes, with no field the published schema lacks (at any depth);
- what it holds is whole: per-vertex colours match the points, indices stay inside them, every
  timestamp equals the message's log time, an image is a whole PNG (its IHDR read) or a whole
  JPEG (baseline or progressive: its markers walked from SOI to EOI, its size read from the
  frame header) of the format it names. (No pixel decoder here: Python has no PIL; skinage's
  `inspect --verify` decodes every picture and check_mcap.py compares the sizes read here with
  those the render output lists.)
"""
import struct
import sys

from google.protobuf import descriptor_pb2
from google.protobuf.message import DecodeError

from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

PUBLISHED = {"foxglove.SceneUpdate": SceneUpdate, "foxglove.CompressedImage": CompressedImage}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# Start-of-frame markers (baseline, extended, progressive, lossless; Huffman or arithmetic).
JPEG_FRAME_MARKERS = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def png_size(data):
    """(width, height) from a PNG's IHDR, or a problem."""
    if not data.startswith(PNG_MAGIC) or data[12:16] != b"IHDR" or len(data) < 24:
        return "no PNG (no signature and IHDR)"
    if not data.endswith(b"IEND\xaeB`\x82"):
        return "a PNG cut short (no IEND)"
    return struct.unpack(">II", data[16:24])


def jpeg_size(data):
    """(width, height) from a JPEG's frame header, every marker segment walked from SOI to the
    EOI that must end it, or a problem."""
    if not data.startswith(b"\xff\xd8"):
        return "no JPEG (no SOI)"
    at, size, scans = 2, None, 0
    while True:
        if at + 4 > len(data) or data[at] != 0xFF:
            return f"a JPEG whose marker at byte {at} is broken"
        marker = data[at + 1]
        length = struct.unpack(">H", data[at + 2 : at + 4])[0]
        if length < 2 or at + 2 + length > len(data):
            return f"a JPEG segment at byte {at} runs past the end"
        if marker in JPEG_FRAME_MARKERS:
            height, width = struct.unpack(">HH", data[at + 5 : at + 9])
            size = (width, height)
        at += 2 + length
        if marker == 0xDA:  # a scan: entropy-coded bytes up to the next marker but RSTn / stuffing
            scans += 1
            while True:
                at = data.find(b"\xff", at)
                if at < 0 or at + 1 >= len(data):
                    return "a JPEG cut short inside a scan (no EOI)"
                following = data[at + 1]
                if following == 0x00 or 0xD0 <= following <= 0xD7:
                    at += 2
                    continue
                break
            if following == 0xD9:
                if at + 2 != len(data):
                    return "a JPEG with bytes after its EOI"
                break
    if size is None or scans == 0:
        return "a JPEG without a frame header or a scan"
    return size


def image_size(image):
    """(width, height) of a CompressedImage's picture in the format it names, or a problem."""
    if image.format == "png":
        return png_size(image.data)
    if image.format == "jpeg":
        return jpeg_size(image.data)
    return f"an image of format {image.format!r}, neither png nor jpeg"


def field_signature(message_proto):
    return sorted((f.name, f.number, f.label, f.type, f.type_name.lstrip(".")) for f in message_proto.field)


def published_files(descriptor, out):
    """The published FileDescriptorProto of `descriptor`'s file and of every file it imports."""
    if descriptor.name in out:
        return out
    proto = descriptor_pb2.FileDescriptorProto()
    descriptor.CopyToProto(proto)
    out[descriptor.name] = proto
    for dependency in descriptor.dependencies:
        published_files(dependency, out)
    return out


def descriptor_problems(schema_name, schema_data):
    recorded = descriptor_pb2.FileDescriptorSet()
    try:
        recorded.ParseFromString(schema_data)
    except DecodeError as error:
        return [f"schema {schema_name}: its data is no FileDescriptorSet ({error})"]
    published = published_files(PUBLISHED[schema_name].DESCRIPTOR.file, {})
    problems = []
    names = [f.name for f in recorded.file]
    if set(names) != set(published):
        problems.append(f"schema {schema_name}: holds files {sorted(names)}, published {sorted(published)}")
    for file in recorded.file:
        if not file.name.startswith("foxglove/") or file.name not in published:
            continue
        theirs = {m.name: field_signature(m) for m in published[file.name].message_type}
        ours = {m.name: field_signature(m) for m in file.message_type}
        if ours != theirs:
            problems.append(f"schema {schema_name}: {file.name} differs from the published one")
    return problems


def holds_unknown_fields(message):
    """Whether `message` holds fields its schema does not know, at any depth: they are kept and
    counted in its size until discarded."""
    size = message.ByteSize()
    message.DiscardUnknownFields()
    return message.ByteSize() != size


def stamp_ns(timestamp):
    return timestamp.seconds * 1_000_000_000 + timestamp.nanos


def content_problems(schema_name, decoded, log_time_ns):
    problems = []
    if schema_name == "foxglove.CompressedImage":
        size = image_size(decoded)
        if isinstance(size, str):
            problems.append(size)
        if stamp_ns(decoded.timestamp) != log_time_ns:
            problems.append("an image stamped at another time than its log time")
        return problems
    if not decoded.entities:
        problems.append("a scene update without entities")
    for entity in decoded.entities:
        if stamp_ns(entity.timestamp) != log_time_ns:
            problems.append(f"entity {entity.id} stamped at another time than its log time")
        for triangles in entity.triangles:
            n = len(triangles.points)
            if triangles.colors and len(triangles.colors) != n:
                problems.append(f"entity {entity.id}: {len(triangles.colors)} colours for {n} points")
            if len(triangles.indices) % 3 or any(i >= n for i in triangles.indices):
                problems.append(f"entity {entity.id}: indices that are no triangles of its {n} points")
        for line in entity.lines:
            if not line.points:
                problems.append(f"entity {entity.id}: a line without points")
    return problems


def check_views(reader, image_sizes=None):
    """Problems of every view message in an open mcap reader, and how many views were decoded;
    each picture's (width, height) by topic goes into `image_sizes` where one is given (the
    first message of a topic)."""
    problems = []
    checked_schemas = set()
    decoded_count = 0
    for schema, channel, message in reader.iter_messages():
        if schema is None:
            continue  # a canonical topic: skinage's own bytes
        where = f"{channel.topic} at {message.log_time} ns"
        if schema.encoding != "protobuf" or channel.message_encoding != "protobuf":
            problems.append(f"{where}: encoded {schema.encoding}/{channel.message_encoding}, not protobuf")
            continue
        if schema.name not in PUBLISHED:
            problems.append(f"{where}: schema {schema.name} is none of the published ones checked")
            continue
        if schema.id not in checked_schemas:
            checked_schemas.add(schema.id)
            problems += descriptor_problems(schema.name, schema.data)
        decoded = PUBLISHED[schema.name]()
        try:
            decoded.ParseFromString(message.data)
        except DecodeError as error:
            problems.append(f"{where}: does not decode as {schema.name} ({error})")
            continue
        if holds_unknown_fields(decoded):
            problems.append(f"{where}: holds fields unknown to {schema.name}")
        problems += [f"{where}: {p}" for p in content_problems(schema.name, decoded, message.log_time)]
        if image_sizes is not None and schema.name == "foxglove.CompressedImage":
            size = image_size(decoded)
            if not isinstance(size, str):
                image_sizes.setdefault(channel.topic, size)
        decoded_count += 1
    return problems, decoded_count


def self_test():
    """The checker flags a truncated message and one with a field the schema lacks, and passes
    a whole one: so the check of the runs can fail."""
    import io

    from mcap.reader import make_reader
    from mcap.writer import Writer

    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate as Update

    good = Update()
    entity = good.entities.add(id="face", frame_id="face")
    triangles = entity.triangles.add()
    for k in range(3):
        triangles.points.add(x=k, y=0, z=0)
    triangles.indices.extend([0, 1, 2])
    whole = good.SerializeToString()
    # Field 127 (varint 1) inside the first entity: unknown at depth.
    nested = Update()
    nested.ParseFromString(whole)
    entity_bytes = nested.entities[0].SerializeToString() + b"\xf8\x07\x01"
    unknown_field = b"\x12" + bytes([len(entity_bytes)]) + entity_bytes
    cases = {"whole": whole, "truncated": whole[: len(whole) // 2], "unknown": unknown_field}
    descriptors = descriptor_pb2.FileDescriptorSet()
    descriptors.file.extend(published_files(Update.DESCRIPTOR.file, {}).values())
    results = {}
    for name, data in cases.items():
        buffer = io.BytesIO()
        writer = Writer(buffer)
        writer.start()
        schema = writer.register_schema("foxglove.SceneUpdate", "protobuf", descriptors.SerializeToString())
        channel = writer.register_channel("/test", "protobuf", schema)
        writer.add_message(channel, log_time=0, data=data, publish_time=0)
        writer.finish()
        buffer.seek(0)
        results[name] = check_views(make_reader(buffer))[0]
    assert results["whole"] == [], results["whole"]
    assert results["truncated"], "a truncated view passed"
    assert results["unknown"], "a view with an unknown field passed"
    # A JPEG's structure: SOI, a frame header (8 bits, 7 rows of 5 columns, one component), a
    # scan with a stuffed 0xFF and a restart marker in its data, EOI.
    frame = b"\xff\xc0" + struct.pack(">HBHHB", 11, 8, 7, 5, 1) + b"\x01\x11\x00"
    scan = b"\xff\xda" + struct.pack(">HB", 8, 1) + b"\x01\x00\x00\x3f\x00"
    jpeg = b"\xff\xd8" + frame + scan + b"\x12\xff\x00\x34\xff\xd0\x56" + b"\xff\xd9"
    image = CompressedImage(format="jpeg", data=jpeg)
    assert image_size(image) == (5, 7), image_size(image)
    for broken in [jpeg[:-2], jpeg[:20], b"\xff\xd8" + scan + b"\x00\xff\xd9", jpeg + b"\x00"]:
        assert isinstance(image_size(CompressedImage(format="jpeg", data=broken)), str), broken
    assert isinstance(image_size(CompressedImage(format="png", data=jpeg)), str)
    print(
        "view check: a whole view passes, a truncated one and one with an unknown field fail; "
        "a whole JPEG's size is read, a cut or malformed one fails"
    )


if __name__ == "__main__":
    self_test()
