"""
Read rosbag2 bags (MCAP storage): folders with ``metadata.yaml``, split files, single files.

The reader walks each file's data section from the start, as a non-seeking reader does, so a
file whose writer was killed (no summary, a torn last record) is read as far as its last
complete chunk. Chunk CRCs are checked. Messages come out in log-time order (a k-way merge of
chunks whose time ranges overlap). :meth:`BagReader.read_topic` is the batch path: one topic as
``(log_times_ns int64 array, list of bytes)``, using the message indexes with numpy.
"""

import collections
from collections.abc import Iterable, Iterator
import heapq
import os
import pathlib
import re
from types import TracebackType
from typing import Any, NamedTuple

import numpy as np

from tire_shell_ros.bag import folder, limits, metadata as md
from tire_shell_ros.bag.errors import BagError, BagFormatError
from tire_shell_ros.bag.mcap_format import FileScan
from tire_shell_ros.quoting import quote

# Topics to read: one name, several, or None for all.
Topics = str | Iterable[str] | None


class BagMessage(NamedTuple):
    """One message: topic, ``pkg/msg/Type``, raw CDR bytes, times [ns]."""

    topic: str
    msg_type: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


class TopicInfo:
    """What a bag knows about one topic."""

    __slots__ = ('name', 'msg_type', 'message_count', 'serialization_format',
                 'offered_qos_profiles', 'type_description_hash', 'schema_text',
                 'schema_encoding')

    def __init__(self, name: str, msg_type: str, serialization_format: str,
                 schema_encoding: str, schema_text: str) -> None:
        self.name = name
        self.msg_type = msg_type
        self.message_count = 0
        self.serialization_format = serialization_format
        self.offered_qos_profiles: list[dict[str, Any]] = []
        self.type_description_hash = ''
        self.schema_text = schema_text
        self.schema_encoding = schema_encoding

    def complete_from(self, topic_metadata: dict[str, Any], where: str = 'metadata') -> None:
        """Fill type, QoS and type hash the channel left empty from ``metadata.yaml``'s entry."""
        if not self.offered_qos_profiles:
            self.offered_qos_profiles = md.parse_qos_profiles(
                topic_metadata.get('offered_qos_profiles'), where=where)
        if not self.type_description_hash:
            self.type_description_hash = topic_metadata.get('type_description_hash', '') or ''
        if not self.msg_type:
            self.msg_type = topic_metadata.get('type') or ''

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (JSON friendly)."""
        return {k: getattr(self, k) for k in self.__slots__}

    def __repr__(self) -> str:
        """Short form for debugging."""
        return f'TopicInfo({self.name!r}, {self.msg_type!r}, count={self.message_count})'


def mcap_files(folder: str | os.PathLike[str]) -> list[pathlib.Path]:
    """Return the ``*.mcap`` files of a folder in natural order (``bag_2`` before ``bag_10``)."""
    return sorted(pathlib.Path(folder).glob('*.mcap'), key=lambda path: [
        int(t) if t.isdigit() else t for t in re.split(r'(\d+)', path.name)])


def folder_files(path: str | os.PathLike[str]) -> list[pathlib.Path]:
    """
    Return the ``*.mcap`` files of a bag folder, each checked to stay inside it.

    Raises
    ------
    BagPathError
        If one is a link that leaves the folder, or not a regular file.
    BagFormatError
        If two are links to one file.

    """
    files = []
    for candidate in mcap_files(path):
        try:
            files.append(folder.check_inside(path, candidate, path))
        except FileNotFoundError:
            continue                      # a dangling link: not a file of this bag
    return _each_once(files, path)


def _each_once(files: list[pathlib.Path], where: str | os.PathLike[str]) -> list[pathlib.Path]:
    """
    Return ``files`` after checking that no two are one file.

    A file listed twice (or linked twice) would be read twice: 10 000 mentions of one file in
    a small metadata.yaml would hold its messages 10 000 times.
    """
    seen: dict[str, pathlib.Path] = {}
    for file in files:
        real = os.path.realpath(file)
        if real in seen:
            raise BagFormatError(f'{where}: {seen[real].name} and {file.name} are the same file '
                                 '(a bag names each of its files once)')
        seen[real] = file
    return files


def channel_topics(scan: FileScan) -> dict[int, TopicInfo]:
    """
    Return a :class:`TopicInfo` per channel id of one file (no message count yet).

    rosbag2 keeps a topic's offered QoS profiles and type hash in its channel's metadata.

    Raises
    ------
    BagFormatError
        If a channel's QoS profile text is not YAML or has a field of the wrong type.

    """
    topics = {}
    for channel_id, (topic, encoding, schema_id, mapping) in scan.channels.items():
        name, schema_encoding, text = scan.schemas.get(schema_id, ('', '', ''))
        info = TopicInfo(topic, name, encoding, schema_encoding, text)
        info.offered_qos_profiles = md.parse_qos_profiles(
            mapping.get('offered_qos_profiles', ''), where=f'{scan.path}: topic {quote(topic)}')
        info.type_description_hash = mapping.get('topic_type_hash', '')
        topics[channel_id] = info
    return topics


def listed_files(path: pathlib.Path, meta_path: pathlib.Path,
                 info: dict[str, Any]) -> list[pathlib.Path]:
    """
    Return the files ``metadata.yaml`` lists, each checked to be a file inside ``path``.

    Older rosbag2 versions listed ``<bag>/<file>``; a listed path that is not there is looked
    for by its last part.

    Raises
    ------
    BagPathError
        If a listed name is not a string, is absolute, has ``..`` or leaves through a link.
    BagFormatError
        If a listed file is missing, or listed twice.

    """
    files = []
    for name in md.file_names(info):
        try:
            files.append(folder.member(path, name, meta_path))
            continue
        except FileNotFoundError:
            pass
        try:
            files.append(folder.member(path, pathlib.PurePosixPath(name).name, meta_path))
        except FileNotFoundError:
            raise BagFormatError(f'{meta_path}: lists {quote(name)}, which is missing') from None
    return _each_once(files, meta_path)


def resolve_bag_files(
        path: str | os.PathLike[str]) -> tuple[list[pathlib.Path], dict[str, Any] | None]:
    """
    Return (files, metadata.yaml mapping or None) for a bag folder or a ``.mcap`` file.

    Every file of a folder is checked to stay inside it (``bag.folder``) before any is read.

    Raises
    ------
    BagPathError
        If ``metadata.yaml`` or a file the bag names leaves the folder.
    BagFormatError
        If the path is not a bag, or its ``metadata.yaml`` is malformed.

    """
    path = pathlib.Path(path)
    if path.is_file():
        if path.name == md.METADATA_FILE:
            return resolve_bag_files(path.parent)
        return [path], None
    if not path.is_dir():
        raise BagFormatError(f'{path}: no such bag (neither a folder nor an .mcap file)')
    meta_path = path / md.METADATA_FILE
    if os.path.lexists(meta_path):
        try:
            folder.check_inside(path, meta_path, path)
        except FileNotFoundError:
            raise BagFormatError(f'{meta_path}: a link to nothing') from None
        info = md.read_metadata_yaml(meta_path)
        storage = info.get('storage_identifier', 'mcap')
        if storage and storage != 'mcap':
            raise BagFormatError(f'{meta_path}: storage {quote(storage)} is not supported '
                                 '(mcap only)')
        files = listed_files(path, meta_path, info)
        found = folder_files(path)
        if files:
            return files, info
    else:
        found = folder_files(path)
    if not found:
        raise BagFormatError(f'{path}: no metadata.yaml and no .mcap files')
    return found, None


class BagReader:
    """
    Read a rosbag2 bag (folder or single ``.mcap``), also unfinished ones.

    Parameters
    ----------
    path : str or path-like
        A bag folder (with or without ``metadata.yaml``) or one ``.mcap`` file. Every file a
        folder names must stay inside it (``bag.folder``), or the bag is refused before any
        file is opened.
    max_chunk_bytes : int
        Refuse a chunk whose uncompressed size is over this [bytes] (``limits``).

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

    def __init__(self, path: str | os.PathLike[str], *,
                 max_chunk_bytes: int = limits.MAX_CHUNK_BYTES) -> None:
        self.path = pathlib.Path(path)
        self._scans: list[FileScan] = []
        files, self.metadata = resolve_bag_files(self.path)
        self._meta_where = str(self.path / md.METADATA_FILE)
        try:
            for i, file_path in enumerate(files):
                self._scans.append(FileScan(file_path, i, max_chunk_bytes=max_chunk_bytes))
            self.files = [s.path for s in self._scans]
            self.unfinished = [s.path for s in self._scans if not s.finished]
            if self.metadata is None:
                self.metadata = self._embedded_metadata()
            self._build_topics()
        except BagError:
            self.close()
            raise

    def _embedded_metadata(self):
        """Return the last file's rosbag2 metadata record (it describes the bag), or None."""
        for scan in reversed(self._scans):
            text = scan.metadata.get('rosbag2', {}).get('serialized_metadata')
            if text:
                where = f'{scan.path} (rosbag2 metadata record)'
                try:
                    data = md.parse_bag_info(text, where)
                except BagFormatError:  # a bad embedded record is only advisory
                    return None
                self._meta_where = where
                return data
        return None

    def _build_topics(self) -> None:
        self.topics: dict[str, TopicInfo] = {}
        self._channel_topic: dict[tuple[int, int], str] = {}  # (file index, channel id) -> topic
        meta_topics = {}
        # metadata.check_bag_info has checked the shape of every field read here.
        for item in (self.metadata or {}).get('topics_with_message_count') or []:
            tm = item.get('topic_metadata') or {}
            if tm.get('name'):
                meta_topics[tm['name']] = tm
        for scan in self._scans:
            for channel_id, info in channel_topics(scan).items():
                topic = info.name
                if topic not in self.topics:
                    if topic in meta_topics:
                        info.complete_from(meta_topics[topic], self._meta_where)
                    self.topics[topic] = info
                self._channel_topic[(scan.index, channel_id)] = topic
        # Topics listed in metadata.yaml with no channel (rosbag2 lists subscribed topics
        # that never got a message) are kept, with zero messages.
        for topic, tm in meta_topics.items():
            if topic not in self.topics:
                info = TopicInfo(topic, '', tm.get('serialization_format') or 'cdr', '', '')
                info.complete_from(tm, self._meta_where)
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
                counted = self._channel_topic.get((scan.index, channel_id))
                if counted is not None:
                    self.topics[counted].message_count += int(n)
        self.start_time_ns = int(min(starts)) if starts else 0
        self.end_time_ns = int(max(ends)) if ends else 0

    # -- summary --------------------------------------------------------------------------------

    @property
    def message_count(self) -> int:
        """Messages in the bag."""
        return sum(t.message_count for t in self.topics.values())

    @property
    def duration_ns(self) -> int:
        """Last minus first log time [ns]."""
        return self.end_time_ns - self.start_time_ns

    @property
    def size_bytes(self) -> int:
        """Total size of the bag's ``.mcap`` files [bytes]."""
        return sum(s.size for s in self._scans)

    @property
    def compression(self) -> list[str]:
        """Chunk compressions used ('none' for uncompressed chunks)."""
        found = {s.compression or 'none' for scan in self._scans for s in scan.sources
                 if s.plain is None}
        return sorted(found)

    @property
    def profile(self) -> str:
        """MCAP profile of the first file (``ros2`` for rosbag2)."""
        return self._scans[0].profile if self._scans else ''

    @property
    def library(self) -> str:
        """Writer library string of the first file."""
        return self._scans[0].library if self._scans else ''

    def problems(self) -> dict[pathlib.Path, str]:
        """Per unfinished file, what is wrong with it."""
        return {s.path: s.problem for s in self._scans if not s.finished}

    # -- messages -------------------------------------------------------------------------------

    def _names(self, topics):
        """Return the topic names ``topics`` asks for (None: every topic of the bag)."""
        if topics is None:
            return set(self.topics)
        return {topics} if isinstance(topics, str) else set(topics)

    def _wanted(self, names):
        """Return file index -> the channel ids of the topics in ``names``."""
        per_file = {}
        for (file_index, channel_id), topic in self._channel_topic.items():
            if topic in names:
                per_file.setdefault(file_index, set()).add(channel_id)
        return per_file

    def _extracted(self, sources, per_file):
        """Yield (file index, channel ids, log times, publish times, datas) of each source."""
        for source in sources:
            got = source.file.extract(source, per_file[source.file.index])
            if got is not None:
                yield (source.file.index, *got)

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

    def messages(self, topics: Topics = None, start_time_ns: int | None = None,
                 end_time_ns: int | None = None) -> Iterator[BagMessage]:
        """
        Yield :class:`BagMessage` in log-time order (ties: file order).

        Parameters
        ----------
        topics : iterable of str or None
            Only these topics (None: all).
        start_time_ns, end_time_ns : int or None
            Inclusive log-time window [ns].

        """
        per_file = self._wanted(self._names(topics))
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
            extracted = self._extracted(cluster, per_file)
            for rank, (file_index, chans, times, pubs, datas) in enumerate(extracted):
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

    def read_topics(self, topics: Topics = None) -> dict[str, tuple[np.ndarray, list[bytes]]]:
        """
        Batch read: topic -> (log_times_ns int64 array, list of bytes), each in time order.

        One pass over the chunks, vectorized with the message indexes; the fast path for
        offline processing.
        """
        names = self._names(topics)
        per_file = self._wanted(names)
        times: dict[str, list[np.ndarray]] = {t: [] for t in names if t in self.topics}
        datas: dict[str, list[bytes]] = {t: [] for t in names if t in self.topics}
        for file_index, chans, ts, _pubs, ds in self._extracted(self._sources(per_file), per_file):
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

    def read_topic(self, topic: str) -> tuple[np.ndarray, list[bytes]]:
        """Batch read of one topic: (log_times_ns int64 array, list of bytes)."""
        if topic not in self.topics:
            known = ', '.join(sorted(self.topics))
            raise BagError(f'{self.path}: no topic {topic} (has: {known})')
        return self.read_topics([topic])[topic]

    def close(self) -> None:
        """Release the files."""
        for scan in getattr(self, '_scans', []):
            scan.close()

    def __enter__(self) -> 'BagReader':
        """Return the reader."""
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close the reader."""
        self.close()
