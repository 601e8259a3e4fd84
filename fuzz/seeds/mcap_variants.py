#!/usr/bin/env python3
"""Writes the recover target's MCAP seeds from one log of `tpm run`: the log itself, the log
re-chunked small and uncompressed without CRCs (so mutations inside a chunk reach the record
parser instead of failing a checksum), and cut-off copies of both as `tpm run` leaves them after
SIGKILL (no summary, no footer; a chunk half written).

usage: mcap_variants.py LOG.mcap OUT_DIR
"""
import os
import sys

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer


def rechunk(src, dst, chunk_size):
    with open(src, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        with open(dst, "wb") as out:
            w = Writer(out, chunk_size=chunk_size, compression=CompressionType.NONE,
                       enable_crcs=False)
            w.start(profile=header.profile, library=header.library)
            schemas, channels = {}, {}
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if schema is not None and schema.id not in schemas:
                    schemas[schema.id] = w.register_schema(schema.name, schema.encoding,
                                                           schema.data)
                if channel.id not in channels:
                    channels[channel.id] = w.register_channel(
                        channel.topic, channel.message_encoding,
                        schemas.get(channel.schema_id, 0), channel.metadata)
                w.add_message(channels[channel.id], message.log_time, message.data,
                              message.publish_time, message.sequence)
            f.seek(0)
            for m in make_reader(f).iter_metadata():
                w.add_metadata(m.name, m.metadata)
            w.finish()


def data_end(path):
    """Offset of the DataEnd record (opcode 0x0F) that closes the data section."""
    data = open(path, "rb").read()
    footer_start = len(data) - 8 - 29
    summary_start = int.from_bytes(data[footer_start + 9:footer_start + 17], "little")
    end = summary_start or footer_start
    # DataEnd is 1 + 8 + 4 bytes, right before the summary section.
    return end - 13


def cut(src, dst, n):
    with open(src, "rb") as f, open(dst, "wb") as out:
        out.write(f.read(n))


def main():
    log, out = sys.argv[1], sys.argv[2]
    os.makedirs(out, exist_ok=True)
    small = os.path.join(out, "small-chunks.mcap")
    rechunk(log, small, 4096)
    cut(log, os.path.join(out, "log.mcap"), os.path.getsize(log))
    for name, src in [("log", log), ("small-chunks", small)]:
        end = data_end(src)
        cut(src, os.path.join(out, f"{name}-no-summary.mcap.part"), end)
        cut(src, os.path.join(out, f"{name}-half.mcap.part"), end // 2)
    cut(log, os.path.join(out, "header-only.mcap.part"), 8 + 9 + 64)


if __name__ == "__main__":
    main()
