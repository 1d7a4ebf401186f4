"""
MCAP, the file format (https://mcap.dev/spec): record layouts, encoders, and the scanner.

Every record is ``opcode (u8) | length (u64) | body``; integers are little endian, strings are
``u32 length | UTF-8``, byte arrays ``u32`` (or ``u64`` for chunk records) ``length | bytes``.
The writer (bag/writer.py) frames its records with the encoders here, chunk and summary
included; the reader and repair (bag/reader.py, bag/repair.py) see a file through
:class:`FileScan`; the chunk codecs are bag/compression.py's. This module knows MCAP only:
rosbag2's layout on top of it (metadata.yaml, QoS and type-hash channel metadata, file
splitting) is theirs.

Why hand-written and not the ``mcap`` library (which the tests use as an independent reader
and writer): the writer closes a chunk by time as well as by size and hands it to the operating
system in one ``write``, so a killed process loses at most the last second; the reader scans an
unfinished file as far as it goes and reads a topic with numpy over the message indexes, which
is what makes offline processing fast. Measured on 2 cores, each against the ``mcap`` library
(1.6.0) in the same run:

- kill durability (``bench/bench_recorder.py``): killed at any whole second of a 1 kHz
  std_msgs/Float64 recording, a :class:`~tire_shell_ros.bag.writer.BagWriter` file lost at
  most 1.0 s of messages, an ``mcap.writer.Writer`` file (chunks closed by size only, 1 MiB)
  24 s;
- reading (``bench/bench_process.py``): every message of a 4-wheel, 1 kHz, 60 s drive (480 000
  messages) at 3.2 M msg/s with ``BagReader.read_topics`` and 1.1 M msg/s one by one with
  ``BagReader.messages``, against 77 k msg/s with the library's ``make_reader().iter_messages()``
  (42 and 14 times; the first ratio was 35 to 42 over three runs); ``tire-shell process`` as a
  whole then reads, computes and writes 1.19 M msg/s, 60 times real time;
- writing (``bench/bench_recorder.py``): ``BagWriter.write`` 886 k msg/s against
  ``Writer.add_message`` 204 k msg/s (4.3 times), ``BagWriter.write_batch`` 3.0 M msg/s.
"""

import mmap
import pathlib
import struct
import zlib

import numpy as np

from tire_shell_ros.bag import limits
from tire_shell_ros.bag.compression import decompress
from tire_shell_ros.bag.errors import BagFormatError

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
# The first 9 bytes of a message record (opcode, length), read for each index entry.
_HEAD_START_DTYPE = np.dtype([('op', 'u1'), ('length', '<u8')])
_HEAD_START = np.arange(_HEAD_START_DTYPE.itemsize)
U16 = struct.Struct('<H')
U32 = struct.Struct('<I')
U64 = struct.Struct('<Q')
# The same message head as a numpy record, for writing many messages at once.
MESSAGE_HEAD_DTYPE = np.dtype([('op', 'u1'), ('length', '<u8'), ('channel', '<u2'),
                               ('sequence', '<u4'), ('log', '<u8'), ('pub', '<u8')])

# -- encoding -----------------------------------------------------------------------------------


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


def chunk_and_indexes(start_ns, end_ns, records, compression, compressed, offset,
                      message_times):
    """
    Encode a Chunk, the MessageIndex records that follow it, and its ChunkIndex.

    Parameters
    ----------
    start_ns, end_ns : int
        Log-time range of the chunk's messages [ns].
    records : bytes
        The chunk's records, uncompressed.
    compression : str
        ``''``, ``'zstd'`` or ``'lz4'``.
    compressed : bytes
        ``records`` compressed (``records`` itself for ``''``).
    offset : int
        Where the chunk record starts in the file [bytes].
    message_times : dict of int to (ndarray of uint64, ndarray of uint64)
        Per channel id: log times [ns] and offsets in ``records`` of its messages, any order.

    Returns
    -------
    data : bytes
        The chunk record, then one message index per channel, to write at ``offset``.
    chunk_index : bytes
        The ChunkIndex record for the summary.

    """
    chunk_record = chunk(start_ns, end_ns, records, compression, compressed)
    index_offsets = {}
    index_records = []
    position = offset + len(chunk_record)
    for channel_id, (times, offsets) in message_times.items():
        # The spec wants each index in log-time order; ties keep write order.
        order = np.argsort(times, kind='stable')
        pairs = np.empty((len(times), 2), dtype='<u8')
        pairs[:, 0] = times[order]
        pairs[:, 1] = offsets[order]
        index_record = message_index(channel_id, pairs.tobytes())
        index_offsets[channel_id] = position
        position += len(index_record)
        index_records.append(index_record)
    index_bytes = b''.join(index_records)
    return chunk_record + index_bytes, chunk_index(
        start_ns, end_ns, offset, len(chunk_record), index_offsets, len(index_bytes),
        compression, len(compressed), len(records))


def summary_and_footer(summary_start, groups):
    """
    Encode the summary section, its SummaryOffset records, the Footer and the closing magic.

    Parameters
    ----------
    summary_start : int
        File offset where the summary begins (right after DataEnd) [bytes].
    groups : list of (int, list of bytes)
        Opcode and the records of that opcode, in the order they go; empty groups are left out.

    """
    offsets = []
    parts = []
    position = summary_start
    for opcode, items in groups:
        if not items:
            continue
        blob = b''.join(items)
        offsets.append(summary_offset(opcode, position, len(blob)))
        parts.append(blob)
        position += len(blob)
    summary = b''.join(parts) + b''.join(offsets)
    footer = footer_head(summary_start, position)
    crc = zlib.crc32(footer, zlib.crc32(summary))
    return summary + footer + U32.pack(crc) + MAGIC


# -- scanning -----------------------------------------------------------------------------------

def _read_string(buf, pos):
    (size,) = U32.unpack_from(buf, pos)
    pos += 4
    return bytes(buf[pos:pos + size]).decode('utf-8', 'replace'), pos + size


def _read_string_map(buf, pos):
    (size,) = U32.unpack_from(buf, pos)
    pos += 4
    end = pos + size
    mapping = {}
    while pos < end:
        key, pos = _read_string(buf, pos)
        value, pos = _read_string(buf, pos)
        mapping[key] = value
    return mapping, end


def _record_offsets(records, opcode_a, opcode_b=-1, min_length_a=0):
    """Offsets of a chunk's records of one or two kinds (``record_walk``, compiled)."""
    # Imported when a chunk is walked, not with the reader: numba's import alone costs
    # `tire-shell info` 0.2 s, and a finished file's chunks are read through their index.
    from tire_shell_ros.bag.record_walk import record_offsets
    return record_offsets(records, opcode_a, opcode_b, min_length_a)


class Source:
    """A chunk, or a run of messages outside chunks, of one file."""

    __slots__ = ('file', 'start_ns', 'end_ns', 'data_offset', 'data_size', 'uncompressed_size',
                 'crc', 'compression', 'index', 'index_trusted', 'index_broken', 'plain',
                 'record_offset', 'record_end', 'order')

    def __init__(self, scan):
        self.file = scan
        self.index = {}
        self.index_trusted = False
        self.index_broken = False  # a MessageIndex of this chunk did not fit its record
        self.plain = None
        self.order = 0


class FileScan:
    """
    Structure of one ``.mcap`` file, from one pass over its record headers.

    The data section is walked from the start, as a non-seeking reader does, so a file whose
    writer was killed (no summary, a torn last record) is known as far as its last complete
    record; chunks are decompressed and CRC-checked only when their messages are asked for.

    Parameters
    ----------
    path : str or path-like
        The ``.mcap`` file; memory-mapped until :meth:`close`.
    index : int
        The file's place in its bag (kept as ``index`` for the caller's bookkeeping).
    max_chunk_bytes : int
        A chunk declaring more uncompressed bytes is refused when read (``limits``).

    Nothing the file declares sizes an allocation unchecked: record, string and index lengths
    are checked against the record that holds them, chunk sizes against ``max_chunk_bytes``,
    and a message index is used only if every entry points at a message record inside its
    chunk (else the chunk's records are walked).

    Raises
    ------
    BagFormatError
        If the file cannot be opened or is not MCAP.

    """

    def __init__(self, path, index=0, *, max_chunk_bytes=limits.MAX_CHUNK_BYTES):
        self.path = pathlib.Path(path)
        self.index = index
        self.max_chunk_bytes = int(max_chunk_bytes)
        self.schemas = {}  # id -> (name, encoding, text)
        self.channels = {}  # id -> (topic, message_encoding, schema_id, metadata)
        self.sources = []
        self.metadata = {}  # name -> mapping (last wins)
        self.statistics = None  # (channel counts dict, start, end, message count)
        self.profile = ''
        self.library = ''
        self.finished = False  # DataEnd, summary and footer present
        self.data_end_seen = False
        self.truncated = False  # stopped at an incomplete or bad record
        self.problem = ''
        self.good_end = 0  # offset after the last complete record of the data section
        try:
            with open(self.path, 'rb') as stream:
                self.size = stream.seek(0, 2)
                if self.size < len(MAGIC):
                    raise BagFormatError(f'{self.path}: not an MCAP file (too short)')
                self.buf = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
        except OSError as exc:
            raise BagFormatError(f'{self.path}: cannot open: {exc.strerror}') from None
        if self.buf[:len(MAGIC)] != MAGIC:
            raise BagFormatError(f'{self.path}: not an MCAP file (bad magic)')
        self._scan()

    def _scan(self):
        buf, size = self.buf, self.size
        pos = len(MAGIC)
        last_chunk = None
        plain = None
        in_summary = False
        while True:
            if pos + 9 > size:
                self.problem = (f'no summary or footer (ends at byte {size})' if pos == size
                                else f'torn record at byte {pos} of {size}')
                break
            opcode, length = RECORD_HEAD.unpack_from(buf, pos)
            body = pos + 9
            end = body + length
            if end > size:
                self.problem = f'record at byte {pos} (opcode {opcode:#x}) cut off at {size}'
                if last_chunk is not None and last_chunk.index:
                    last_chunk.index_trusted = False
                break
            if opcode != OP_MESSAGE_INDEX and last_chunk is not None:
                # The chunk's index group ended with a complete record: trust it.
                last_chunk.index_trusted = bool(last_chunk.index) and not last_chunk.index_broken
                last_chunk = None
            if opcode != OP_MESSAGE and plain is not None:
                plain = None
            try:
                if opcode == OP_SCHEMA or opcode == OP_CHANNEL:
                    self._definition(buf, opcode, body)
                elif in_summary:
                    if opcode == OP_FOOTER:
                        self._footer(end)
                        break
                    if opcode == OP_STATISTICS:
                        self._statistics(body, end)
                elif opcode == OP_HEADER:
                    self.profile, p = _read_string(buf, body)
                    self.library, _ = _read_string(buf, p)
                elif opcode == OP_CHUNK:
                    last_chunk = self._chunk(body, end, pos)
                elif opcode == OP_MESSAGE_INDEX and last_chunk is not None:
                    (channel_id,) = U16.unpack_from(buf, body)
                    (pairs_len,) = U32.unpack_from(buf, body + 2)
                    if body + 6 + pairs_len > end or pairs_len % 16:
                        last_chunk.index_broken = True   # walk the chunk's records instead
                    else:
                        last_chunk.index[channel_id] = (body + 6, pairs_len)
                elif opcode == OP_MESSAGE:
                    plain = self._plain_message(plain, body, end, pos)
                elif opcode == OP_METADATA:
                    name, p = _read_string(buf, body)
                    mapping, _ = _read_string_map(buf, p)
                    self.metadata[name] = mapping
                elif opcode == OP_DATA_END:
                    self.data_end_seen = True
                    in_summary = True
                elif opcode == OP_FOOTER:
                    self._footer(end)
                    break
            except (struct.error, UnicodeDecodeError) as exc:
                self.problem = f'malformed record at byte {pos} (opcode {opcode:#x}): {exc}'
                break
            pos = end
            if not in_summary:
                self.good_end = pos
        self.truncated = not self.finished
        if last_chunk is not None and not self.problem:
            last_chunk.index_trusted = bool(last_chunk.index) and not last_chunk.index_broken
        # Writers such as libmcap put Schema and Channel records inside chunks; a finished file
        # repeats them in the summary, an unfinished one must be looked into.
        for source in self.sources:
            if source.plain is not None:
                continue
            if source.index_trusted and all(c in self.channels for c in source.index):
                continue
            try:
                records = self.chunk_records(source)
            except BagFormatError:
                continue
            for pos in _record_offsets(records, OP_SCHEMA, OP_CHANNEL)[0].tolist():
                try:
                    self._definition(records, records[pos], pos + RECORD_HEAD.size)
                except struct.error:
                    continue      # a malformed definition defines nothing

    def _footer(self, end):
        # Finished means the footer and the closing magic are both there.
        if self.buf[end:end + len(MAGIC)] == MAGIC:
            self.finished = True
        else:
            self.problem = f'closing magic missing after the footer (byte {end})'

    def _definition(self, buf, opcode, body):
        if opcode == OP_SCHEMA:
            (schema_id,) = U16.unpack_from(buf, body)
            name, p = _read_string(buf, body + 2)
            encoding, p = _read_string(buf, p)
            (data_len,) = U32.unpack_from(buf, p)
            text = bytes(buf[p + 4:p + 4 + data_len]).decode('utf-8', 'replace')
            self.schemas.setdefault(schema_id, (name, encoding, text))
        else:
            channel_id, schema_id = struct.unpack_from('<HH', buf, body)
            topic, p = _read_string(buf, body + 4)
            encoding, p = _read_string(buf, p)
            mapping, _ = _read_string_map(buf, p)
            self.channels.setdefault(channel_id, (topic, encoding, schema_id, mapping))

    def _statistics(self, body, end_of_record):
        (count,) = U64.unpack_from(self.buf, body)
        start, end = struct.unpack_from('<QQ', self.buf, body + 26)
        p = body + 42
        (map_len,) = U32.unpack_from(self.buf, p)
        if p + 4 + map_len > end_of_record:
            raise struct.error('statistics channel counts longer than their record')
        counts = {}
        for q in range(p + 4, p + 4 + map_len, 10):
            channel_id, n = struct.unpack_from('<HQ', self.buf, q)
            counts[channel_id] = n
        self.statistics = (counts, start, end, count)

    def _chunk(self, body, end, record_offset):
        start, stop, usize, crc = CHUNK_FIXED.unpack_from(self.buf, body)
        compression, p = _read_string(self.buf, body + CHUNK_FIXED.size)
        (csize,) = U64.unpack_from(self.buf, p)
        if p + 8 + csize > end:
            raise struct.error('chunk data longer than its record')
        source = Source(self)
        source.start_ns, source.end_ns = start, stop
        source.data_offset, source.data_size = p + 8, csize
        source.uncompressed_size, source.crc, source.compression = usize, crc, compression
        source.record_offset, source.record_end = record_offset, end
        self.sources.append(source)
        return source

    def _plain_message(self, plain, body, end, record_offset):
        if end - body < MESSAGE_FIXED_BODY:
            raise struct.error('message record shorter than its fixed fields')
        (log_time,) = U64.unpack_from(self.buf, body + 6)
        if plain is None:
            plain = Source(self)
            plain.plain = []
            plain.start_ns = plain.end_ns = log_time
            plain.record_offset = record_offset
            self.sources.append(plain)
        plain.plain.append(record_offset)
        plain.start_ns = min(plain.start_ns, log_time)
        plain.end_ns = max(plain.end_ns, log_time)
        plain.record_end = end
        return plain

    def chunk_records(self, source):
        """Decompressed records of a chunk, CRC checked."""
        where = f'{self.path} (chunk at byte {source.record_offset})'
        data = self.buf[source.data_offset:source.data_offset + source.data_size]
        records = decompress(source.compression, data, source.uncompressed_size, where,
                             self.max_chunk_bytes)
        if len(records) != source.uncompressed_size:
            raise BagFormatError(f'{where}: {len(records)} bytes, header says '
                                 f'{source.uncompressed_size}')
        if source.crc and zlib.crc32(records) != source.crc:
            raise BagFormatError(f'{where}: CRC mismatch')
        return records

    def extract(self, source, channel_ids):
        """
        Messages of ``channel_ids`` in a source as arrays, in log-time order.

        Returns (channel ids, log times, publish times, list of bytes) or None when empty.
        """
        if source.plain is not None:
            return self._walk(self.buf, source.plain, channel_ids)
        records = self.chunk_records(source)
        if source.index_trusted:
            return self._indexed(records, source, channel_ids)
        return self._walk(records, None, channel_ids)

    def _indexed(self, records, source, channel_ids):
        chans, times, offs = [], [], []
        for channel_id, (pos, length) in source.index.items():
            if channel_id not in channel_ids or length == 0:
                continue
            pairs = np.frombuffer(self.buf, dtype='<u8', count=length // 8,
                                  offset=pos).reshape(-1, 2)
            times.append(pairs[:, 0])
            offs.append(pairs[:, 1])
            chans.append(np.full(len(pairs), channel_id, dtype=np.int64))
        if not times:
            return None
        times = np.concatenate(times).astype(np.int64)
        offs = np.concatenate(offs)
        raw = np.frombuffer(records, dtype=np.uint8)
        size = len(raw)
        if int(offs.max()) + MESSAGE_HEAD_SIZE > size:          # u64: also "negative" ones
            return self._walk(records, None, channel_ids)     # the index is not this chunk's
        offs = offs.astype(np.int64)
        chans = np.concatenate(chans)
        order = np.lexsort((offs, times))
        times, offs, chans = times[order], offs[order], chans[order]
        heads = raw[offs[:, None] + _HEAD_START].view(_HEAD_START_DTYPE).ravel()
        lengths = heads['length']
        # Each entry must be a message record inside the chunk, and all of them together no
        # longer than the chunk: then cutting them out copies at most the chunk (a crafted
        # index repeating one large message would otherwise copy it per entry). The length
        # test is one unsigned compare: below the fixed fields wraps to huge.
        if bool(np.any((heads['op'] != OP_MESSAGE)
                       | (lengths - np.uint64(MESSAGE_FIXED_BODY)
                          > np.uint64(size - MESSAGE_FIXED_BODY)))):
            return self._walk(records, None, channel_ids)
        ends = offs + 9 + lengths.astype(np.int64)
        if int(ends.max()) > size or int(lengths.sum()) - MESSAGE_FIXED_BODY * len(offs) > size:
            return self._walk(records, None, channel_ids)
        pubs = raw[offs[:, None] + 23 + np.arange(8)].copy().view('<u8').ravel()
        starts = offs + MESSAGE_HEAD_SIZE
        datas = [records[s:e] for s, e in zip(starts.tolist(), ends.tolist())]
        return chans, times, pubs.astype(np.int64), datas

    def _walk(self, buf, offsets, channel_ids):
        chans, times, pubs, datas = [], [], [], []
        head = MESSAGE_HEAD
        if offsets is None:
            found, short_at = _record_offsets(buf, OP_MESSAGE, -1, MESSAGE_FIXED_BODY)
            if short_at >= 0:
                raise BagFormatError(f'{self.path}: the message record at byte {short_at} of a '
                                     'chunk is shorter than its fixed fields')
            positions = found.tolist()
        else:
            positions = offsets   # checked by _plain_message
        for pos in positions:
            _op, length, channel_id, _seq, log_time, pub_time = head.unpack_from(buf, pos)
            if channel_id not in channel_ids:
                continue
            chans.append(channel_id)
            times.append(log_time)
            pubs.append(pub_time)
            datas.append(bytes(buf[pos + MESSAGE_HEAD_SIZE:pos + 9 + length]))
        if not times:
            return None
        # u64 in the file; as int64 like the indexed path (a time past 2^63 is nonsense anyway).
        times = np.asarray(times, dtype=np.uint64).astype(np.int64)
        order = np.argsort(times, kind='stable')
        return (np.asarray(chans, dtype=np.int64)[order], times[order],
                np.asarray(pubs, dtype=np.uint64).astype(np.int64)[order],
                [datas[i] for i in order])

    def count(self, source):
        """Messages per channel id in a source."""
        if source.plain is None and source.index_trusted:
            return {cid: length // 16 for cid, (_pos, length) in source.index.items()}
        got = self.extract(source, set(self.channels))
        if got is None:
            return {}
        ids, counts = np.unique(got[0], return_counts=True)
        return dict(zip(ids.tolist(), counts.tolist()))

    def close(self):
        """Release the memory map."""
        buf, self.buf = getattr(self, 'buf', None), None
        if buf is not None:
            try:
                buf.close()
            except BufferError:  # a caller still holds a view; the GC closes it later
                pass
