"""
Write rosbag2-layout MCAP bags: a folder with ``metadata.yaml`` and ``<name>_<i>.mcap``.

What rosbag2 (Jazzy) writes, we write: profile ``ros2``; one ``ros2msg`` schema per type with the
full dependency text; one ``cdr`` channel per topic with ``offered_qos_profiles`` and
``topic_type_hash`` metadata; chunked, optionally zstd/lz4 compressed; a ``rosbag2`` metadata
record holding the serialized bag metadata; the summary section (schemas, channels, statistics,
chunk and metadata indexes, summary offsets); ``metadata.yaml`` (version 9) at close.

Durability: a chunk is closed, compressed and handed to the operating system (one ``write``
call on an unbuffered file) when it reaches ``chunk_size`` bytes or when it has been open
``max_chunk_duration_ns`` (in log time, or in wall time via :meth:`BagWriter.flush_if_due`).
A process killed with SIGKILL therefore loses at most the open chunk; everything before it is
complete records that :class:`~tire_shell_ros.bag.reader.BagReader` reads and
``tire-shell bag repair`` finishes.
"""

from array import array
from collections.abc import Sequence
import io
import os
import pathlib
import threading
import time
from types import TracebackType
from typing import Any, NoReturn
import zlib

import numpy as np
from numpy.typing import ArrayLike

from tire_shell_ros.bag import folder, mcap_format as fmt, metadata as md
from tire_shell_ros.bag.compression import compressor
from tire_shell_ros.bag.errors import BagError, BagExistsError, BagWriteError
from tire_shell_ros.bag.schemas import (
    normalize_type_name,
    ros_schema_text,
    SCHEMA_ENCODING,
    SchemaNotFoundError,
    type_hash,
)

try:
    from importlib.metadata import version as _dist_version
    LIBRARY = f'tire_shell_ros {_dist_version("tire_shell_ros")}'
except Exception:  # not installed as a distribution (source tree)
    LIBRARY = 'tire_shell_ros'

DEFAULT_CHUNK_SIZE = 1024 * 1024
DEFAULT_MAX_CHUNK_DURATION_NS = 1_000_000_000


class _Channel:
    __slots__ = ('id', 'topic', 'msg_type', 'schema_id', 'qos', 'type_hash', 'serialization',
                 'count', 'file_count', 'sequence', 'times', 'offsets', 'batch_index')

    def __init__(self, channel_id, topic, msg_type, schema_id, qos, hash_string, serialization):
        self.id = channel_id
        self.topic = topic
        self.msg_type = msg_type
        self.schema_id = schema_id
        self.qos = qos
        self.type_hash = hash_string
        self.serialization = serialization
        self.count = 0  # committed to disk, whole bag
        self.file_count = 0  # committed to disk, current file
        self.sequence = 0
        self.times = array('Q')  # open chunk's message index
        self.offsets = array('Q')
        self.batch_index = []  # open chunk's index pieces from write_batch: (times, offsets)

    def metadata(self):
        return {'offered_qos_profiles': md.dump_qos_profiles(self.qos),
                'topic_type_hash': self.type_hash}


class BagWriter:
    """
    Write a rosbag2-layout MCAP bag.

    Parameters
    ----------
    bag_dir : str or path-like
        Output folder; refused if it exists, unless ``overwrite`` (then its ``*.mcap`` and
        ``metadata.yaml`` are removed, other files kept; a link at ``bag_dir`` is replaced by
        a new folder, and links in it are removed as links: what they point to is never
        touched). Every file is created new (``bag.folder``).
    compression : {'zstd', 'lz4', 'none'}
        Chunk compression.
    chunk_size : int
        Close a chunk when its uncompressed records reach this many bytes.
    max_chunk_duration_ns : int
        Close a chunk when it holds messages spanning this long (log time), or has been open
        this long (wall time, checked by :meth:`flush_if_due` and on every write). The most a
        SIGKILL loses. 0 disables the time limit.
    max_bagfile_size : int
        Start a new ``_<i>.mcap`` file once the current one reaches this many bytes (0: never).
    max_bagfile_duration_ns : int
        Start a new file once the current one spans this long in log time (0: never).
    overwrite : bool
        Replace an existing bag in ``bag_dir``.
    compression_level : int or None
        zstd (default 3) or lz4 level.
    custom_data : dict or None
        Strings stored in ``metadata.yaml``'s ``custom_data``.
    fsync : bool
        Also ``fsync`` after every chunk (survives power loss, not only a killed process).

    """

    def __init__(self, bag_dir: str | os.PathLike[str], *, compression: str = 'zstd',
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 max_chunk_duration_ns: int = DEFAULT_MAX_CHUNK_DURATION_NS,
                 max_bagfile_size: int = 0, max_bagfile_duration_ns: int = 0,
                 overwrite: bool = False, compression_level: int | None = None,
                 custom_data: dict[str, str] | None = None, fsync: bool = False) -> None:
        self.path = pathlib.Path(bag_dir)
        self.compression, self._compress = compressor(compression, compression_level)
        self.chunk_size = int(chunk_size)
        self.max_chunk_duration_ns = int(max_chunk_duration_ns or 0)
        self.max_bagfile_size = int(max_bagfile_size or 0)
        self.max_bagfile_duration_ns = int(max_bagfile_duration_ns or 0)
        self.custom_data = dict(custom_data or {})
        self.fsync = bool(fsync)
        self._lock = threading.RLock()
        self._channels: dict[str, _Channel] = {}
        self._schemas: dict[str, tuple[int, bytes]] = {}  # type -> (schema id, text)
        # Finished and current files: dicts path/start_ns/end_ns/message_count.
        self._files: list[dict[str, Any]] = []
        self._fd: io.FileIO | None = None
        self._finished = False
        self._error: str | None = None
        self._prepare_folder(overwrite)
        self._open_file()

    # -- folder and file life cycle ---------------------------------------------------------

    def _prepare_folder(self, overwrite):
        if os.path.lexists(self.path):
            if not overwrite:
                raise BagExistsError(
                    f'{self.path}: output bag exists; choose another name or allow overwrite')
            # The folder's own bag files go, or a link standing at its name: never what a
            # link points to (bag.folder).
            folder.clear_bag_folder(self.path)
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise BagWriteError(f'{self.path}: cannot create bag folder: {exc.strerror}') from None

    @property
    def file_path(self) -> pathlib.Path:
        """Path of the ``.mcap`` file being written."""
        return self.path / self._files[-1]['path']

    def _open_file(self):
        name = f'{self.path.name}_{len(self._files)}.mcap'
        self._files.append({'path': name, 'start_ns': 0, 'end_ns': 0, 'message_count': 0})
        try:
            # A new file, never one a link at this name points to.
            self._fd = folder.open_new(self.path / name)
        except OSError as exc:
            self._files.pop()   # metadata.yaml must not list a file that is not there
            self._error = f'{self.path / name}: cannot create: {exc.strerror}'
            raise BagWriteError(self._error) from None
        self._offset = 0
        self._data_crc = 0
        self._chunk_indexes = []
        self._metadata_indexes = []
        self._file_schemas = {}  # schema id -> record bytes, in order
        self._file_channels = {}  # channel id -> record bytes
        self._chunk_count = 0
        self._file_start_ns = None
        self._file_end_ns = 0
        self._reset_chunk()
        self._emit(fmt.MAGIC + fmt.header('ros2', LIBRARY))
        for channel in self._channels.values():
            self._write_channel_definition(channel)

    def _reset_chunk(self):
        self._chunk = bytearray()
        self._chunk_start_ns = None
        self._chunk_end_ns = 0
        self._chunk_count_msgs = 0
        self._chunk_opened_wall = 0.0
        for channel in self._channels.values():
            channel.times = array('Q')
            channel.offsets = array('Q')
            channel.batch_index = []

    def _check_open(self):
        """Raise if the writer cannot write any more: it failed, or the bag is finished."""
        if self._error is not None:
            raise BagWriteError(self._error)
        if self._fd is None:
            raise BagError(f'{self.path}: the bag is finished; nothing more can be written')

    def _emit(self, data):
        """Hand bytes of the data section to the OS; a failure poisons the writer."""
        self._check_open()
        view = memoryview(data)
        try:
            while view:
                written = self._fd.write(view)
                if written is None:
                    written = 0
                self._offset += written
                self._data_crc = zlib.crc32(view[:written], self._data_crc)
                view = view[written:]
        except OSError as exc:
            self._fail(f'write failed ({exc.strerror or exc})')

    # -- topics ---------------------------------------------------------------------------------

    def add_topic(self, topic: str, msg_type: str, *,
                  qos: list[dict[str, Any]] | dict[str, Any] | None = None,
                  schema_text: str | None = None, serialization_format: str = 'cdr') -> int:
        """
        Register a topic (once; a second call with the same type is a no-op).

        Parameters
        ----------
        topic : str
            Topic name, e.g. ``/fl/tire_wrench``.
        msg_type : str
            ``pkg/msg/Type``.
        qos : list of dict or dict or None
            Offered QoS profiles (see :func:`~tire_shell_ros.bag.metadata.qos_profile`);
            default: one default rclpy publisher profile (reliable, volatile, depth 10).
        schema_text : str or None
            ``ros2msg`` schema; default: assembled from the installed ``.msg`` files.
        serialization_format : str
            Message encoding of the channel; rosbag2 records ``cdr``.

        """
        with self._lock:
            msg_type = normalize_type_name(msg_type)
            existing = self._channels.get(topic)
            if existing is not None:
                if existing.msg_type != msg_type:
                    raise BagError(f'{self.path}: topic {topic} already has type '
                                   f'{existing.msg_type}, not {msg_type}')
                return existing.id
            if msg_type not in self._schemas:
                if schema_text is None:
                    try:
                        schema_text = ros_schema_text(msg_type)
                    except SchemaNotFoundError as exc:
                        raise BagError(f'{self.path}: topic {topic}: {exc}') from None
                self._schemas[msg_type] = (len(self._schemas) + 1, schema_text.encode('utf-8'))
            if qos is None:
                qos = [md.qos_profile()]
            elif isinstance(qos, dict):
                qos = [qos]
            channel = _Channel(len(self._channels) + 1, topic, msg_type,
                               self._schemas[msg_type][0], md.parse_qos_profiles(list(qos)),
                               type_hash(msg_type), serialization_format)
            self._channels[topic] = channel
            self._write_channel_definition(channel)
            return channel.id

    def _write_channel_definition(self, channel):
        # Schema and Channel go straight to the data section (outside chunks), ahead of any
        # chunk holding their messages, so a truncated file still describes every message.
        schema_id, text = self._schemas[channel.msg_type]
        out = b''
        if schema_id not in self._file_schemas:
            schema_record = fmt.schema(schema_id, channel.msg_type, SCHEMA_ENCODING, text)
            self._file_schemas[schema_id] = schema_record
            out += schema_record
        channel_record = fmt.channel(channel.id, schema_id, channel.topic, channel.serialization,
                                     channel.metadata())
        self._file_channels[channel.id] = channel_record
        self._emit(out + channel_record)

    @property
    def topics(self) -> dict[str, str]:
        """Registered topics: name -> type."""
        return {t: c.msg_type for t, c in self._channels.items()}

    # -- messages -------------------------------------------------------------------------------

    def write(self, topic: str, data: bytes | bytearray | memoryview, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """
        Append one serialized (CDR) message.

        Parameters
        ----------
        topic : str
            A topic registered with :meth:`add_topic`.
        data : bytes-like
            The serialized message.
        log_time_ns : int
            Receive/log time [ns since the epoch].
        publish_time_ns : int or None
            Publish time [ns]; default ``log_time_ns``.

        Raises
        ------
        BagWriteError
            If the disk refused the data (the bag stays readable up to the last chunk).

        """
        with self._lock:
            channel = self._channels.get(topic)
            if channel is None or self._error is not None or self._fd is None:
                self._refuse(topic)
            log_time_ns = int(log_time_ns)
            if self._chunk_start_ns is None:
                self._chunk_start_ns = log_time_ns
                self._chunk_opened_wall = time.monotonic()
            elif log_time_ns < self._chunk_start_ns:
                self._chunk_start_ns = log_time_ns
            if log_time_ns > self._chunk_end_ns:
                self._chunk_end_ns = log_time_ns
            chunk = self._chunk
            channel.times.append(log_time_ns)
            channel.offsets.append(len(chunk))
            chunk += fmt.MESSAGE_HEAD.pack(
                fmt.OP_MESSAGE, fmt.MESSAGE_FIXED_BODY + len(data), channel.id,
                channel.sequence & 0xFFFFFFFF, log_time_ns,
                log_time_ns if publish_time_ns is None else int(publish_time_ns))
            chunk += data
            channel.sequence += 1
            self._chunk_count_msgs += 1
            if len(chunk) >= self.chunk_size or self._chunk_due(time.monotonic()):
                self._close_chunk()

    def _refuse(self, topic: str) -> NoReturn:
        """Raise why a write cannot be taken: failed or finished writer, or unknown topic."""
        self._check_open()
        raise BagError(f'{self.path}: topic {topic} was not added (call add_topic first)')

    def _chunk_due(self, now):
        limit = self.max_chunk_duration_ns
        if not limit or not self._chunk_count_msgs:
            return False
        return (self._chunk_end_ns - self._chunk_start_ns >= limit
                or (now - self._chunk_opened_wall) * 1e9 >= limit)

    def write_batch(self, topic: str, log_times_ns: ArrayLike,
                    datas: Sequence[bytes] | np.ndarray,
                    publish_times_ns: ArrayLike | None = None) -> None:
        """
        Append many messages of one topic, vectorized (for offline processing).

        Parameters
        ----------
        topic : str
            A registered topic.
        log_times_ns : array_like of int
            Log times [ns], one per message; chunks are cut by size and, when the times are
            sorted, by ``max_chunk_duration_ns``.
        datas : sequence of bytes, or numpy.ndarray of uint8, shape (n, size)
            Serialized messages; a 2-D array holds n messages of one size (the fixed-size
            outputs of offline processing), written without any per-message Python work.
        publish_times_ns : array_like of int or None
            Publish times [ns]; default the log times.

        """
        with self._lock:
            channel = self._channels.get(topic)
            if channel is None or self._error is not None or self._fd is None:
                self._refuse(topic)
            log = np.asarray(log_times_ns, dtype=np.int64).astype(np.uint64)
            count = len(datas)
            if log.shape != (count,):
                raise BagError(f'{self.path}: {topic}: {log.shape} log times for {count} messages')
            if count == 0:
                return
            pub = log if publish_times_ns is None else np.asarray(
                publish_times_ns, dtype=np.int64).astype(np.uint64)
            if isinstance(datas, np.ndarray):
                datas = np.ascontiguousarray(datas, dtype=np.uint8).reshape(count, -1)
                lengths = np.full(count, datas.shape[1], dtype=np.uint64)
            else:
                lengths = np.fromiter((len(d) for d in datas), dtype=np.uint64, count=count)
                if count > 1 and lengths.min() == lengths.max():
                    # One size: one join, then rows, instead of a loop per message.
                    datas = np.frombuffer(b''.join(datas), dtype=np.uint8).reshape(count, -1)
            head = np.empty(count, dtype=fmt.MESSAGE_HEAD_DTYPE)
            head['op'] = fmt.OP_MESSAGE
            head['length'] = lengths + fmt.MESSAGE_FIXED_BODY
            head['channel'] = channel.id
            head['sequence'] = (np.arange(count, dtype=np.uint64) + channel.sequence) & 0xFFFFFFFF
            head['log'] = log
            head['pub'] = pub
            channel.sequence += count
            sizes = lengths + fmt.MESSAGE_HEAD_SIZE
            sorted_times = bool(np.all(log[1:] >= log[:-1]))
            start = 0
            ends = np.cumsum(sizes)   # once: re-summing the rest per chunk was quadratic
            while start < count:
                room = max(self.chunk_size - len(self._chunk), 1)
                before = int(ends[start - 1]) if start else 0
                stop = start + max(1, int(np.searchsorted(ends[start:], before + room,
                                                          side='left')) + 1)
                stop = min(stop, count)
                if sorted_times and self.max_chunk_duration_ns:
                    first = int(log[start]) if self._chunk_start_ns is None else min(
                        self._chunk_start_ns, int(log[start]))
                    limit = first + self.max_chunk_duration_ns
                    stop = min(stop, max(start + 1, int(np.searchsorted(
                        log[start:stop], limit, side='left')) + start))
                self._append_piece(channel, head[start:stop], datas[start:stop],
                                   log[start:stop], sizes[start:stop])
                full = len(self._chunk) >= self.chunk_size
                if full or (sorted_times and self._chunk_due(time.monotonic())):
                    self._close_chunk()
                start = stop

    def _append_piece(self, channel, head, datas, log, sizes):
        base = len(self._chunk)
        offsets = base + np.concatenate(([0], np.cumsum(sizes[:-1]))).astype(np.uint64)
        size = fmt.MESSAGE_HEAD_SIZE
        if isinstance(datas, np.ndarray):
            rows = np.empty((len(datas), size + datas.shape[1]), dtype=np.uint8)
            rows[:, :size] = head.view(np.uint8).reshape(len(datas), size)
            rows[:, size:] = datas
            self._chunk += rows.tobytes()
        else:
            head_bytes = head.tobytes()
            parts = []
            for i, data in enumerate(datas):
                parts.append(head_bytes[i * size:(i + 1) * size])
                parts.append(data)
            self._chunk += b''.join(parts)
        channel.batch_index.append((log.copy(), offsets))
        lo, hi = int(log.min()), int(log.max())
        if self._chunk_start_ns is None:
            self._chunk_start_ns = lo
            self._chunk_opened_wall = time.monotonic()
        else:
            self._chunk_start_ns = min(self._chunk_start_ns, lo)
        self._chunk_end_ns = max(self._chunk_end_ns, hi)
        self._chunk_count_msgs += len(datas)

    def flush_if_due(self) -> None:
        """Close the open chunk if it has been open ``max_chunk_duration_ns`` (call on a timer)."""
        with self._lock:
            if self._error is None and self._fd is not None and self._chunk_due(time.monotonic()):
                self._close_chunk()

    def flush(self) -> None:
        """Close the open chunk now, so everything written so far is on disk."""
        with self._lock:
            if self._error is None and self._fd is not None and self._chunk_count_msgs:
                self._close_chunk()

    def _close_chunk(self, split=True):
        records = bytes(self._chunk)
        if self._compress is not None:
            compressed = self._compress(records)
        else:
            compressed = records
        message_times = {}
        for channel in self._channels.values():
            if not channel.times and not channel.batch_index:
                continue
            times = [np.frombuffer(channel.times, dtype=np.uint64)]
            offsets = [np.frombuffer(channel.offsets, dtype=np.uint64)]
            for piece_times, piece_offsets in channel.batch_index:
                times.append(piece_times)
                offsets.append(piece_offsets)
            message_times[channel.id] = (np.concatenate(times), np.concatenate(offsets))
        data, chunk_index = fmt.chunk_and_indexes(
            self._chunk_start_ns, self._chunk_end_ns, records, self.compression, compressed,
            self._offset, message_times)
        self._emit(data)
        if self.fsync:
            self._sync()
        self._chunk_indexes.append(chunk_index)
        self._chunk_count += 1
        # Only now do the messages count: they are in the file.
        for channel in self._channels.values():
            if channel.id in message_times:
                count = len(message_times[channel.id][0])
                channel.count += count
                channel.file_count += count
        info = self._files[-1]
        if self._file_start_ns is None or self._chunk_start_ns < self._file_start_ns:
            self._file_start_ns = self._chunk_start_ns
        self._file_end_ns = max(self._file_end_ns, self._chunk_end_ns)
        info['start_ns'] = self._file_start_ns
        info['end_ns'] = self._file_end_ns
        info['message_count'] += self._chunk_count_msgs
        self._reset_chunk()
        if split:
            self._maybe_split()

    def _maybe_split(self):
        too_big = self.max_bagfile_size and self._offset >= self.max_bagfile_size
        too_long = (self.max_bagfile_duration_ns and self._file_start_ns is not None
                    and self._file_end_ns - self._file_start_ns >= self.max_bagfile_duration_ns)
        if too_big or too_long:
            self._finish_file()
            for channel in self._channels.values():
                channel.file_count = 0
            self._open_file()

    # -- closing --------------------------------------------------------------------------------

    def _bag_info(self):
        topics = [{'name': c.topic, 'type': c.msg_type, 'serialization_format': c.serialization,
                   'offered_qos_profiles': c.qos, 'type_description_hash': c.type_hash,
                   'message_count': c.count} for c in self._channels.values()]
        return md.bag_metadata(files=self._files, topics=topics, custom_data=self.custom_data)

    def _finish_file(self):
        """Write the open chunk, the rosbag2 metadata record, DataEnd, summary and footer."""
        if self._chunk_count_msgs:
            self._close_chunk(split=False)
        meta_offset = self._offset
        meta_record = fmt.metadata('rosbag2', {
            'serialized_metadata': md.serialize_metadata(self._bag_info())})
        self._emit(meta_record)
        self._metadata_indexes.append(fmt.metadata_index(meta_offset, len(meta_record), 'rosbag2'))
        self._emit(fmt.data_end(self._data_crc))
        channel_counts = {c.id: c.file_count for c in self._channels.values()}
        info = self._files[-1]
        statistics = fmt.statistics(
            info['message_count'], len(self._file_schemas), len(self._file_channels),
            self._chunk_count, len(self._metadata_indexes),
            info['start_ns'] if info['message_count'] else 0,
            info['end_ns'] if info['message_count'] else 0, channel_counts)
        self._emit(fmt.summary_and_footer(self._offset, [
            (fmt.OP_SCHEMA, list(self._file_schemas.values())),
            (fmt.OP_CHANNEL, list(self._file_channels.values())),
            (fmt.OP_STATISTICS, [statistics]),
            (fmt.OP_CHUNK_INDEX, self._chunk_indexes),
            (fmt.OP_METADATA_INDEX, self._metadata_indexes)]))
        if self.fsync:
            self._sync()
        self._close_file()

    def _sync(self):
        """``fsync`` the file; a failure poisons the writer like a failed write."""
        try:
            os.fsync(self._fd.fileno())
        except OSError as exc:
            self._fail(f'fsync failed ({exc.strerror or exc}); what was written may not be on '
                       'the disk')

    def _close_file(self):
        """Close the file; an error the OS reports only now poisons the writer."""
        fd, self._fd = self._fd, None
        try:
            fd.close()
        except OSError as exc:
            self._fail(f'close failed ({exc.strerror or exc})')

    def _fail(self, reason: str) -> NoReturn:
        """Stop the writer for good: every later write raises this error."""
        self._error = (f'{self.file_path}: {reason}; the file is readable up to the last '
                       f'complete chunk; finish it with `tire-shell bag repair {self.path}`')
        raise BagWriteError(self._error) from None

    def finish(self) -> None:
        """
        Finish the bag: last chunk, summary, footer, ``metadata.yaml``. Idempotent.

        The ``.mcap`` file is closed and ``metadata.yaml`` written (describing what reached the
        disk) whatever happens on the way. After a write or ``fsync`` error the ``.mcap`` file
        is left as it is (readable up to the last complete chunk), and the error is raised once,
        after that clean-up; a second call does nothing. Only when ``metadata.yaml`` itself
        cannot be written does a later call try again.

        Raises
        ------
        BagWriteError
            If the disk refused the final records, ``fsync`` failed, or ``metadata.yaml``
            could not be written.

        """
        with self._lock:
            if self._finished:
                return
            failure = None
            if self._fd is not None:
                if self._error is None:
                    try:
                        self._finish_file()
                    except BagWriteError as exc:
                        failure = exc
                if self._fd is not None:    # the file's finishing stopped half way
                    try:
                        self._fd.close()
                    except OSError:
                        pass                 # the writer already failed; that error is raised
                    self._fd = None
            try:
                md.write_metadata_yaml(self.path, self._bag_info())
            except OSError as exc:
                # Not finished: a later call, once there is room, writes metadata.yaml.
                raise BagWriteError(f'{self.path / md.METADATA_FILE}: cannot write: '
                                    f'{exc.strerror or exc}') from failure
            self._finished = True
            if failure is not None:
                raise failure

    close = finish

    @property
    def error(self) -> str | None:
        """The write error that stopped this writer, or None."""
        return self._error

    @property
    def message_count(self) -> int:
        """Messages written so far (including the open chunk)."""
        return sum(c.count for c in self._channels.values()) + self._chunk_count_msgs

    def counts(self) -> dict[str, int]:
        """Messages on disk per topic (the open chunk not included)."""
        return {t: c.count for t, c in self._channels.items()}

    def __enter__(self) -> 'BagWriter':
        """Return the writer; :meth:`finish` runs on exit."""
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Finish the bag, even when the block raised."""
        try:
            self.finish()
        except BagError:
            if exc_type is None:
                raise

    def __del__(self) -> None:
        """Close the file descriptor of a writer that was never finished."""
        fd = getattr(self, '_fd', None)
        if fd is not None:
            try:
                fd.close()
            except OSError:
                pass
