"""
MCAP record layout (https://mcap.dev/spec): opcodes and the encoders the writer needs.

Every record is ``opcode (u8) | length (u64) | body``; integers are little endian, strings are
``u32 length | UTF-8``, byte arrays ``u32`` (or ``u64`` for chunk records) ``length | bytes``.
"""

import struct
import zlib

MAGIC = b'\x89MCAP0\r\n'

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

RECORD_HEAD = struct.Struct('<BQ')
# Message record head: opcode, length, channel id, sequence, log time, publish time.
MESSAGE_HEAD = struct.Struct('<BQHIQQ')
MESSAGE_HEAD_SIZE = MESSAGE_HEAD.size  # 31
MESSAGE_FIXED_BODY = MESSAGE_HEAD_SIZE - RECORD_HEAD.size  # 22
CHUNK_FIXED = struct.Struct('<QQQI')  # start time, end time, uncompressed size, crc
U16 = struct.Struct('<H')
U32 = struct.Struct('<I')
U64 = struct.Struct('<Q')


def string(value):
    """Encode an MCAP string."""
    raw = value.encode('utf-8')
    return U32.pack(len(raw)) + raw


def string_map(mapping):
    """Encode a ``Map<string, string>``."""
    body = b''.join(string(k) + string(v) for k, v in mapping.items())
    return U32.pack(len(body)) + body


def record(opcode, body):
    """Frame a record body."""
    return RECORD_HEAD.pack(opcode, len(body)) + body


def header(profile, library):
    """Encode a Header record."""
    return record(OP_HEADER, string(profile) + string(library))


def schema(schema_id, name, encoding, data):
    """Encode a Schema record."""
    return record(OP_SCHEMA, U16.pack(schema_id) + string(name) + string(encoding)
                  + U32.pack(len(data)) + data)


def channel(channel_id, schema_id, topic, message_encoding, metadata):
    """Encode a Channel record."""
    return record(OP_CHANNEL, U16.pack(channel_id) + U16.pack(schema_id) + string(topic)
                  + string(message_encoding) + string_map(metadata))


def chunk(start_ns, end_ns, records, compression, compressed):
    """Encode a Chunk record around already compressed ``records``."""
    return record(OP_CHUNK, CHUNK_FIXED.pack(start_ns, end_ns, len(records), zlib.crc32(records))
                  + string(compression) + U64.pack(len(compressed)) + compressed)


def message_index(channel_id, pairs):
    """Encode a MessageIndex record; ``pairs`` is the raw ``(log_time, offset)`` u64 bytes."""
    return record(OP_MESSAGE_INDEX, U16.pack(channel_id) + U32.pack(len(pairs)) + pairs)


def chunk_index(start_ns, end_ns, offset, length, index_offsets, index_length, compression,
                compressed_size, uncompressed_size):
    """Encode a ChunkIndex record; ``index_offsets`` maps channel id to MessageIndex offset."""
    offsets = b''.join(U16.pack(k) + U64.pack(v) for k, v in sorted(index_offsets.items()))
    return record(OP_CHUNK_INDEX, struct.pack('<QQQQ', start_ns, end_ns, offset, length)
                  + U32.pack(len(offsets)) + offsets + U64.pack(index_length)
                  + string(compression) + U64.pack(compressed_size)
                  + U64.pack(uncompressed_size))


def statistics(message_count, schema_count, channel_count, chunk_count, metadata_count,
               start_ns, end_ns, channel_counts):
    """Encode a Statistics record."""
    counts = b''.join(U16.pack(k) + U64.pack(v) for k, v in sorted(channel_counts.items()))
    return record(OP_STATISTICS, struct.pack(
        '<QHIIIIQQ', message_count, schema_count, channel_count, 0, metadata_count,
        chunk_count, start_ns, end_ns) + U32.pack(len(counts)) + counts)


def metadata(name, mapping):
    """Encode a Metadata record."""
    return record(OP_METADATA, string(name) + string_map(mapping))


def metadata_index(offset, length, name):
    """Encode a MetadataIndex record."""
    return record(OP_METADATA_INDEX, struct.pack('<QQ', offset, length) + string(name))


def summary_offset(opcode, start, length):
    """Encode a SummaryOffset record."""
    return record(OP_SUMMARY_OFFSET, struct.pack('<BQQ', opcode, start, length))


def data_end(crc):
    """Encode a DataEnd record."""
    return record(OP_DATA_END, U32.pack(crc))


def footer_head(summary_start, summary_offset_start):
    """Encode the Footer up to (not including) its CRC field, which covers these bytes too."""
    return RECORD_HEAD.pack(OP_FOOTER, 20) + struct.pack('<QQ', summary_start,
                                                         summary_offset_start)
