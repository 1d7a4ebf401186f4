"""
Read rosbag2 bags (MCAP storage): folders with ``metadata.yaml``, split files, single files.

The reader walks each file's data section from the start, as a non-seeking reader does, so a
file whose writer was killed (no summary, a torn last record) is read as far as its last
complete chunk. Chunk CRCs are checked. Messages come out in log-time order (a k-way merge of
chunks whose time ranges overlap). :meth:`BagReader.read_topic` is the batch path: one topic as
``(log_times_ns int64 array, list of bytes)``, using the message indexes with numpy.
"""

import collections
import heapq
import mmap
import pathlib
import re
import struct
import zlib

import numpy as np

from tire_shell_ros.bag import metadata as md, records as rec
from tire_shell_ros.bag.errors import BagError, BagFormatError

BagMessage = collections.namedtuple(
    'BagMessage', ['topic', 'msg_type', 'data', 'log_time_ns', 'publish_time_ns'])
BagMessage.__doc__ = """One message: topic, ``pkg/msg/Type``, raw CDR bytes, times [ns]."""


class TopicInfo:
    """What a bag knows about one topic."""

    __slots__ = ('name', 'msg_type', 'message_count', 'serialization_format',
                 'offered_qos_profiles', 'type_description_hash', 'schema_text',
                 'schema_encoding')

    def __init__(self, name, msg_type, serialization_format, schema_encoding, schema_text):
        self.name = name
        self.msg_type = msg_type
        self.message_count = 0
        self.serialization_format = serialization_format
        self.offered_qos_profiles = []
        self.type_description_hash = ''
        self.schema_text = schema_text
        self.schema_encoding = schema_encoding

    def as_dict(self):
        """Plain dict (JSON friendly)."""
        return {k: getattr(self, k) for k in self.__slots__}

    def __repr__(self):
        """Short form for debugging."""
        return f'TopicInfo({self.name!r}, {self.msg_type!r}, count={self.message_count})'


class _Source:
    """A chunk, or a run of messages outside chunks, of one file."""

    __slots__ = ('file', 'start_ns', 'end_ns', 'data_offset', 'data_size', 'uncompressed_size',
                 'crc', 'compression', 'index', 'index_trusted', 'plain', 'record_offset',
                 'record_end', 'order')

    def __init__(self, scan):
        self.file = scan
        self.index = {}
        self.index_trusted = False
        self.plain = None
        self.order = 0


def _string(buf, pos):
    (size,) = rec.U32.unpack_from(buf, pos)
    pos += 4
    return bytes(buf[pos:pos + size]).decode('utf-8', 'replace'), pos + size


def _string_map(buf, pos):
    (size,) = rec.U32.unpack_from(buf, pos)
    pos += 4
    end = pos + size
    mapping = {}
    while pos < end:
        key, pos = _string(buf, pos)
        value, pos = _string(buf, pos)
        mapping[key] = value
    return mapping, end


def _decompress(compression, data, size, where):
    if compression == '':
        return bytes(data)
    try:
        if compression == 'zstd':
            import zstandard
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        if compression == 'lz4':
            import lz4.frame
            return lz4.frame.decompress(data)
    except Exception as exc:  # noqa: BLE001 - any codec failure is a corrupt chunk
        raise BagFormatError(f'{where}: cannot decompress {compression} chunk: {exc}') from None
    raise BagFormatError(f'{where}: unsupported chunk compression {compression!r}')


class _FileScan:
    """Structure of one ``.mcap`` file, from one pass over its record headers."""

    def __init__(self, path, index):
        self.path = pathlib.Path(path)
        self.index = index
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
                if self.size < len(rec.MAGIC):
                    raise BagFormatError(f'{self.path}: not an MCAP file (too short)')
                self.buf = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
        except OSError as exc:
            raise BagFormatError(f'{self.path}: cannot open: {exc.strerror}') from None
        if self.buf[:len(rec.MAGIC)] != rec.MAGIC:
            raise BagFormatError(f'{self.path}: not an MCAP file (bad magic)')
        self._scan()

    def _scan(self):
        buf, size = self.buf, self.size
        pos = len(rec.MAGIC)
        last_chunk = None
        plain = None
        in_summary = False
        while True:
            if pos + 9 > size:
                self.problem = (f'no summary or footer (ends at byte {size})' if pos == size
                                else f'torn record at byte {pos} of {size}')
                break
            opcode, length = rec.RECORD_HEAD.unpack_from(buf, pos)
            body = pos + 9
            end = body + length
            if end > size:
                self.problem = f'record at byte {pos} (opcode {opcode:#x}) cut off at {size}'
                if last_chunk is not None and last_chunk.index:
                    last_chunk.index_trusted = False
                break
            if opcode != rec.OP_MESSAGE_INDEX and last_chunk is not None:
                # The chunk's index group ended with a complete record: trust it.
                last_chunk.index_trusted = bool(last_chunk.index)
                last_chunk = None
            if opcode != rec.OP_MESSAGE and plain is not None:
                plain = None
            try:
                if opcode == rec.OP_SCHEMA or opcode == rec.OP_CHANNEL:
                    self._definition(buf, opcode, body)
                elif in_summary:
                    if opcode == rec.OP_FOOTER:
                        self._footer(end)
                        break
                    if opcode == rec.OP_STATISTICS:
                        self._statistics(body)
                elif opcode == rec.OP_HEADER:
                    self.profile, p = _string(buf, body)
                    self.library, _ = _string(buf, p)
                elif opcode == rec.OP_CHUNK:
                    last_chunk = self._chunk(body, end, pos)
                elif opcode == rec.OP_MESSAGE_INDEX and last_chunk is not None:
                    (channel_id,) = rec.U16.unpack_from(buf, body)
                    (pairs_len,) = rec.U32.unpack_from(buf, body + 2)
                    last_chunk.index[channel_id] = (body + 6, pairs_len)
                elif opcode == rec.OP_MESSAGE:
                    plain = self._plain_message(plain, body, end, pos)
                elif opcode == rec.OP_METADATA:
                    name, p = _string(buf, body)
                    mapping, _ = _string_map(buf, p)
                    self.metadata[name] = mapping
                elif opcode == rec.OP_DATA_END:
                    self.data_end_seen = True
                    in_summary = True
                elif opcode == rec.OP_FOOTER:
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
            last_chunk.index_trusted = bool(last_chunk.index)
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
            pos, size = 0, len(records)
            while pos + 9 <= size:
                opcode, length = rec.RECORD_HEAD.unpack_from(records, pos)
                if pos + 9 + length > size:
                    break
                if opcode == rec.OP_SCHEMA or opcode == rec.OP_CHANNEL:
                    self._definition(records, opcode, pos + 9)
                pos += 9 + length

    def _footer(self, end):
        # Finished means the footer and the closing magic are both there.
        if self.buf[end:end + len(rec.MAGIC)] == rec.MAGIC:
            self.finished = True
        else:
            self.problem = f'closing magic missing after the footer (byte {end})'

    def _definition(self, buf, opcode, body):
        if opcode == rec.OP_SCHEMA:
            (schema_id,) = rec.U16.unpack_from(buf, body)
            name, p = _string(buf, body + 2)
            encoding, p = _string(buf, p)
            (data_len,) = rec.U32.unpack_from(buf, p)
            text = bytes(buf[p + 4:p + 4 + data_len]).decode('utf-8', 'replace')
            self.schemas.setdefault(schema_id, (name, encoding, text))
        else:
            channel_id, schema_id = struct.unpack_from('<HH', buf, body)
            topic, p = _string(buf, body + 4)
            encoding, p = _string(buf, p)
            mapping, _ = _string_map(buf, p)
            self.channels.setdefault(channel_id, (topic, encoding, schema_id, mapping))

    def _statistics(self, body):
        (count,) = rec.U64.unpack_from(self.buf, body)
        start, end = struct.unpack_from('<QQ', self.buf, body + 26)
        p = body + 42
        (map_len,) = rec.U32.unpack_from(self.buf, p)
        counts = {}
        for q in range(p + 4, p + 4 + map_len, 10):
            channel_id, n = struct.unpack_from('<HQ', self.buf, q)
            counts[channel_id] = n
        self.statistics = (counts, start, end, count)

    def _chunk(self, body, end, record_offset):
        start, stop, usize, crc = rec.CHUNK_FIXED.unpack_from(self.buf, body)
        compression, p = _string(self.buf, body + rec.CHUNK_FIXED.size)
        (csize,) = rec.U64.unpack_from(self.buf, p)
        if p + 8 + csize > end:
            raise struct.error('chunk data longer than its record')
        source = _Source(self)
        source.start_ns, source.end_ns = start, stop
        source.data_offset, source.data_size = p + 8, csize
        source.uncompressed_size, source.crc, source.compression = usize, crc, compression
        source.record_offset, source.record_end = record_offset, end
        self.sources.append(source)
        return source

    def _plain_message(self, plain, body, end, record_offset):
        (log_time,) = rec.U64.unpack_from(self.buf, body + 6)
        if plain is None:
            plain = _Source(self)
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
        records = _decompress(source.compression, data, source.uncompressed_size, where)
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
        offs = np.concatenate(offs).astype(np.int64)
        chans = np.concatenate(chans)
        order = np.lexsort((offs, times))
        times, offs, chans = times[order], offs[order], chans[order]
        raw = np.frombuffer(records, dtype=np.uint8)
        if len(offs) and int(offs.max()) + rec.MESSAGE_HEAD_SIZE > len(raw):
            raise BagFormatError(f'{self.path}: message index points past its chunk')
        lengths = raw[offs[:, None] + 1 + np.arange(8)].copy().view('<u8').ravel()
        pubs = raw[offs[:, None] + 23 + np.arange(8)].copy().view('<u8').ravel()
        starts = offs + rec.MESSAGE_HEAD_SIZE
        ends = offs + 9 + lengths.astype(np.int64)
        datas = [records[s:e] for s, e in zip(starts.tolist(), ends.tolist())]
        return chans, times, pubs.astype(np.int64), datas

    def _walk(self, buf, offsets, channel_ids):
        chans, times, pubs, datas = [], [], [], []
        head = rec.MESSAGE_HEAD
        if offsets is None:
            pos, size = 0, len(buf)
            positions = []
            while pos + 9 <= size:
                opcode, length = rec.RECORD_HEAD.unpack_from(buf, pos)
                if opcode == rec.OP_MESSAGE:
                    positions.append(pos)
                pos += 9 + length
        else:
            positions = offsets
        for pos in positions:
            _op, length, channel_id, _seq, log_time, pub_time = head.unpack_from(buf, pos)
            if channel_id not in channel_ids:
                continue
            chans.append(channel_id)
            times.append(log_time)
            pubs.append(pub_time)
            datas.append(bytes(buf[pos + rec.MESSAGE_HEAD_SIZE:pos + 9 + length]))
        if not times:
            return None
        times = np.asarray(times, dtype=np.int64)
        order = np.argsort(times, kind='stable')
        return (np.asarray(chans, dtype=np.int64)[order], times[order],
                np.asarray(pubs, dtype=np.int64)[order], [datas[i] for i in order])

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


def _natural_key(path):
    return [int(t) if t.isdigit() else t for t in re.split(r'(\d+)', path.name)]


def resolve_bag_files(path):
    """
    Return (files, metadata.yaml mapping or None) for a bag folder or a ``.mcap`` file.

    Raises
    ------
    BagFormatError
        If the path is not a bag.

    """
    path = pathlib.Path(path)
    if path.is_file():
        if path.name == md.METADATA_FILE:
            return resolve_bag_files(path.parent)
        return [path], None
    if not path.is_dir():
        raise BagFormatError(f'{path}: no such bag (neither a folder nor an .mcap file)')
    meta_path = path / md.METADATA_FILE
    if meta_path.is_file():
        info = md.read_metadata_yaml(meta_path)
        storage = info.get('storage_identifier', 'mcap')
        if storage and storage != 'mcap':
            raise BagFormatError(f'{meta_path}: storage {storage!r} is not supported (mcap only)')
        names = info.get('relative_file_paths') or [f['path'] for f in info.get('files') or []]
        files = []
        for name in names:
            candidate = path / name
            if not candidate.is_file() and (path / pathlib.Path(name).name).is_file():
                candidate = path / pathlib.Path(name).name
            if not candidate.is_file():
                raise BagFormatError(f'{meta_path}: lists {name}, which is missing')
            files.append(candidate)
        if files:
            return files, info
    files = sorted(path.glob('*.mcap'), key=_natural_key)
    if not files:
        raise BagFormatError(f'{path}: no metadata.yaml and no .mcap files')
    return files, None


class BagReader:
    """
    Read a rosbag2 bag (folder or single ``.mcap``), also unfinished ones.

    Parameters
    ----------
    path : str or path-like
        A bag folder (with or without ``metadata.yaml``) or one ``.mcap`` file.

    Attributes
    ----------
    files : list of pathlib.Path
    topics : dict of str to TopicInfo
    metadata : dict or None
        ``rosbag2_bagfile_information`` from ``metadata.yaml`` or the in-file record.
    unfinished : list of pathlib.Path
        Files without summary/footer (e.g. the writer was killed): read up to the last
        complete chunk.

    """

    def __init__(self, path):
        self.path = pathlib.Path(path)
        files, self.metadata = resolve_bag_files(self.path)
        self._scans = []
        try:
            for i, file_path in enumerate(files):
                self._scans.append(_FileScan(file_path, i))
        except BagError:
            self.close()
            raise
        self.files = [s.path for s in self._scans]
        self.unfinished = [s.path for s in self._scans if not s.finished]
        if self.metadata is None:
            self.metadata = self._embedded_metadata()
        self._build_topics()

    def _embedded_metadata(self):
        for scan in reversed(self._scans):
            text = scan.metadata.get('rosbag2', {}).get('serialized_metadata')
            if text:
                try:
                    import yaml
                    data = yaml.safe_load(text)
                except Exception:  # noqa: BLE001 - a bad embedded record is only advisory
                    continue
                if isinstance(data, dict):
                    return data
        return None

    def _build_topics(self):
        self.topics = {}
        self._channel_topic = {}  # (file index, channel id) -> topic
        meta_topics = {}
        for item in (self.metadata or {}).get('topics_with_message_count') or []:
            tm = item.get('topic_metadata') or {}
            if tm.get('name'):
                meta_topics[tm['name']] = tm
        for scan in self._scans:
            for channel_id, (topic, encoding, schema_id, mapping) in scan.channels.items():
                name, schema_encoding, text = scan.schemas.get(schema_id, ('', '', ''))
                info = self.topics.get(topic)
                if info is None:
                    info = TopicInfo(topic, name, encoding, schema_encoding, text)
                    info.offered_qos_profiles = md.parse_qos_profiles(
                        mapping.get('offered_qos_profiles', ''))
                    info.type_description_hash = mapping.get('topic_type_hash', '')
                    tm = meta_topics.get(topic)
                    if tm is not None:
                        if not info.offered_qos_profiles:
                            info.offered_qos_profiles = md.parse_qos_profiles(
                                tm.get('offered_qos_profiles'))
                        if not info.type_description_hash:
                            info.type_description_hash = tm.get('type_description_hash', '') or ''
                        if not info.msg_type:
                            info.msg_type = tm.get('type', '')
                    self.topics[topic] = info
                self._channel_topic[(scan.index, channel_id)] = topic
        # Topics listed in metadata.yaml with no channel (rosbag2 lists subscribed topics
        # that never got a message) are kept, with zero messages.
        for topic, tm in meta_topics.items():
            if topic not in self.topics:
                info = TopicInfo(topic, tm.get('type', ''), tm.get('serialization_format', 'cdr'),
                                 '', '')
                info.offered_qos_profiles = md.parse_qos_profiles(tm.get('offered_qos_profiles'))
                info.type_description_hash = tm.get('type_description_hash', '') or ''
                self.topics[topic] = info
        starts, ends = [], []
        for scan in self._scans:
            if scan.finished and scan.statistics is not None:
                counts, start, end, total = scan.statistics
                if total:
                    starts.append(start)
                    ends.append(end)
            else:
                counts = collections.Counter()
                for source in scan.sources:
                    got = scan.count(source)
                    if got:
                        counts.update(got)
                        starts.append(source.start_ns)
                        ends.append(source.end_ns)
            for channel_id, n in counts.items():
                topic = self._channel_topic.get((scan.index, channel_id))
                if topic is not None:
                    self.topics[topic].message_count += int(n)
        self.start_time_ns = int(min(starts)) if starts else 0
        self.end_time_ns = int(max(ends)) if ends else 0

    # -- summary --------------------------------------------------------------------------------

    @property
    def message_count(self):
        """Messages in the bag."""
        return sum(t.message_count for t in self.topics.values())

    @property
    def duration_ns(self):
        """Last minus first log time [ns]."""
        return self.end_time_ns - self.start_time_ns

    @property
    def size_bytes(self):
        """Total size of the bag's ``.mcap`` files [bytes]."""
        return sum(s.size for s in self._scans)

    @property
    def compression(self):
        """Chunk compressions used ('none' for uncompressed chunks)."""
        found = {s.compression or 'none' for scan in self._scans for s in scan.sources
                 if s.plain is None}
        return sorted(found)

    @property
    def profile(self):
        """MCAP profile of the first file (``ros2`` for rosbag2)."""
        return self._scans[0].profile if self._scans else ''

    @property
    def library(self):
        """Writer library string of the first file."""
        return self._scans[0].library if self._scans else ''

    def problems(self):
        """Per unfinished file, what is wrong with it."""
        return {s.path: s.problem for s in self._scans if not s.finished}

    # -- messages -------------------------------------------------------------------------------

    def _wanted(self, topics):
        if topics is None:
            wanted = set(self.topics)
        else:
            if isinstance(topics, str):
                topics = [topics]
            wanted = set(topics)
        per_file = {}
        for (file_index, channel_id), topic in self._channel_topic.items():
            if topic in wanted:
                per_file.setdefault(file_index, set()).add(channel_id)
        return per_file

    def _sources(self, per_file, start_time_ns=None, end_time_ns=None):
        sources = []
        for scan in self._scans:
            if scan.index not in per_file:
                continue
            for order, source in enumerate(scan.sources):
                if end_time_ns is not None and source.start_ns > end_time_ns:
                    continue
                if start_time_ns is not None and source.end_ns < start_time_ns:
                    continue
                source.order = (scan.index, order)
                sources.append(source)
        sources.sort(key=lambda s: (s.start_ns, s.order))
        return sources

    def messages(self, topics=None, start_time_ns=None, end_time_ns=None):
        """
        Yield :class:`BagMessage` in log-time order (ties: file order).

        Parameters
        ----------
        topics : iterable of str or None
            Only these topics (None: all).
        start_time_ns, end_time_ns : int or None
            Inclusive log-time window [ns].

        """
        per_file = self._wanted(topics)
        sources = self._sources(per_file, start_time_ns, end_time_ns)
        i = 0
        while i < len(sources):
            # A cluster of sources whose time ranges overlap must be merged.
            cluster = [sources[i]]
            cluster_end = sources[i].end_ns
            i += 1
            while i < len(sources) and sources[i].start_ns < cluster_end:
                cluster.append(sources[i])
                cluster_end = max(cluster_end, sources[i].end_ns)
                i += 1
            streams = []
            for rank, source in enumerate(cluster):
                got = source.file.extract(source, per_file[source.file.index])
                if got is None:
                    continue
                chans, times, pubs, datas = got
                file_index = source.file.index
                topic_of = {cid: self._channel_topic[(file_index, cid)] for cid in set(
                    chans.tolist())}
                type_of = {cid: self.topics[t].msg_type for cid, t in topic_of.items()}
                streams.append([
                    (t, rank, k, topic_of[c], type_of[c], d, p)
                    for k, (c, t, p, d) in enumerate(zip(chans.tolist(), times.tolist(),
                                                         pubs.tolist(), datas))])
            merged = streams[0] if len(streams) == 1 else heapq.merge(*streams)
            for log_time, _rank, _k, topic, msg_type, data, pub_time in merged:
                if start_time_ns is not None and log_time < start_time_ns:
                    continue
                if end_time_ns is not None and log_time > end_time_ns:
                    continue
                yield BagMessage(topic, msg_type, data, log_time, pub_time)

    def read_topics(self, topics=None):
        """
        Batch read: topic -> (log_times_ns int64 array, list of bytes), each in time order.

        One pass over the chunks, vectorized with the message indexes; the fast path for
        offline processing.
        """
        per_file = self._wanted(topics)
        names = set(self.topics) if topics is None else (
            {topics} if isinstance(topics, str) else set(topics))
        times = {t: [] for t in names if t in self.topics}
        datas = {t: [] for t in names if t in self.topics}
        for source in self._sources(per_file):
            got = source.file.extract(source, per_file[source.file.index])
            if got is None:
                continue
            chans, ts, _pubs, ds = got
            file_index = source.file.index
            unique = np.unique(chans)
            for cid in unique.tolist():
                topic = self._channel_topic[(file_index, cid)]
                if len(unique) == 1:
                    times[topic].append(ts)
                    datas[topic].extend(ds)
                else:
                    sel = np.flatnonzero(chans == cid)
                    times[topic].append(ts[sel])
                    datas[topic].extend(ds[j] for j in sel.tolist())
        out = {}
        for topic in times:
            t = np.concatenate(times[topic]) if times[topic] else np.zeros(0, dtype=np.int64)
            d = datas[topic]
            if len(t) > 1 and not bool(np.all(t[1:] >= t[:-1])):
                order = np.argsort(t, kind='stable')
                t = t[order]
                d = [d[j] for j in order.tolist()]
            out[topic] = (t, d)
        return out

    def read_topic(self, topic):
        """Batch read of one topic: (log_times_ns int64 array, list of bytes)."""
        if topic not in self.topics:
            known = ', '.join(sorted(self.topics))
            raise BagError(f'{self.path}: no topic {topic} (has: {known})')
        return self.read_topics([topic])[topic]

    def close(self):
        """Release the files."""
        for scan in getattr(self, '_scans', []):
            scan.close()

    def __enter__(self):
        """Return the reader."""
        return self

    def __exit__(self, *exc):
        """Close the reader."""
        self.close()
