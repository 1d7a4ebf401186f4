"""
A bag's ``tire_state`` outputs as one table (Parquet or CSV), for pandas, polars and DuckDB.

Bag layer: it reads bags (``bag.reader``) and writes files, no DDS. One row per ``tire_state``
message of every ``<ns>/tire_state`` topic (std_msgs/Float64MultiArray), in a bag that
``tire-shell process`` wrote or that a node recorded live (``record: true``) or that
``tire_shell_record`` took from the graph. Columns, in this order (``COLUMNS``):

- ``wheel`` (string): the namespace without its leading ``/`` (``fl``, ``car/fl``; ``/`` for
  the root namespace);
- ``stamp_ns`` (int64): the output's time [ns]. ``tire_state`` has no header, so this is the
  header stamp of the sibling ``<ns>/tire_wrench`` written with it: the node and ``process``
  write the three outputs of one input with one log time, so the k-th state and the k-th
  wrench of a log time are one output. The stamp is the input's time (a JointState's own
  stamp, else the node clock at the input, which in ``process`` is the input's log time).
  Where no wrench has the state's log time (no ``tire_wrench`` topic, or a recording taken
  over DDS, where each topic gets its own receive time) it is the log time;
- ``log_time_ns`` (int64): the message's log time [ns];
- every field of ``outputs.STATE_FIELDS`` in its order, float64, except ``flags``: int64 (the
  ``model.flags.Flag`` bit mask, carried as a float in the message);
- ``flags_text`` (string): the flag names of ``flags``, ``|``-joined (``flag_names``); empty
  where no flag is set.

Rows are sorted by wheel, then stamp, then log time (then the bag's own order), so two runs
give the same rows; both writers are deterministic too (no time or path in the file), so two
runs give byte-identical files. A table is written under a temporary name in its folder and
renamed when complete; an existing file is refused unless ``overwrite``.
"""

import csv
import io
import os
import pathlib

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from tire_shell_ros.bag import folder
from tire_shell_ros.bag.errors import BagError, BagExistsError, BagFormatError, BagWriteError
from tire_shell_ros.bag.folder import temporary_pattern  # a table is written as any file
from tire_shell_ros.bag.reader import BagReader
from tire_shell_ros.bag.tire_messages import decode_multiarray
from tire_shell_ros.model.flags import flag_names
from tire_shell_ros.outputs import STATE_FIELDS
from tire_shell_ros.quoting import quote, quote_path

TABLE_FORMATS = ('parquet', 'csv')
STATE_TOPIC = 'tire_state'
WRENCH_TOPIC = 'tire_wrench'
MULTIARRAY = 'std_msgs/msg/Float64MultiArray'
WRENCH = 'geometry_msgs/msg/WrenchStamped'
COLUMNS = ('wheel', 'stamp_ns', 'log_time_ns') + STATE_FIELDS + ('flags_text',)
INT_COLUMNS = ('stamp_ns', 'log_time_ns', 'flags')
TEXT_COLUMNS = ('wheel', 'flags_text')
# Parquet settings: fixed, so the bytes depend on the rows alone. zstd is read by pandas
# (pyarrow), polars and DuckDB alike; level 3 is zstd's own default.
PARQUET_COMPRESSION = 'zstd'
PARQUET_COMPRESSION_LEVEL = 3
# Rows per row group, fixed (not the library's default, which may change between versions).
PARQUET_ROW_GROUP_ROWS = 1 << 20
SECOND_NS = 1_000_000_000
_STAMP = np.dtype([('sec', '<i4'), ('nanosec', '<u4')])
# A flag mask fits in an int64 exactly while it is below 2**53 (a float64's integers).
_FLAGS_LIMIT = 2.0 ** 53


class TableExistsError(BagExistsError):
    """The table file exists and overwrite was not requested."""


def wheel_name(namespace):
    """Return the ``wheel`` column's value for a namespace (``/fl`` -> ``fl``, root -> ``/``)."""
    return namespace.strip('/') or '/'


def state_topics(topics):
    """
    Return {namespace: tire_state topic} of a bag's topics (``{name: TopicInfo}``), sorted.

    Only std_msgs/Float64MultiArray topics named ``<ns>/tire_state`` count.

    Raises
    ------
    BagFormatError
        If one is not CDR (the only serialization this reader decodes).

    """
    found = {}
    for name in sorted(topics):
        ns, _, leaf = name.rpartition('/')
        info = topics[name]
        if leaf != STATE_TOPIC or info.msg_type != MULTIARRAY:
            continue
        if info.serialization_format != 'cdr':
            raise BagFormatError(f'{quote(name)}: serialization '
                                 f'{quote(info.serialization_format)} is not cdr')
        found[ns] = name
    return found


def _stamps(datas, where):
    """Header stamps [ns] of WrenchStamped messages (the stamp opens the CDR body)."""
    if not datas:
        return np.zeros(0, np.int64)
    heads = [data[:12] for data in datas]
    if any(len(head) < 12 or head[:2] != b'\x00\x01' for head in heads):
        raise BagFormatError(f'{where}: a message is not a little-endian CDR WrenchStamped')
    raw = np.frombuffer(b''.join(head[4:] for head in heads), dtype=_STAMP)
    return raw['sec'].astype(np.int64) * SECOND_NS + raw['nanosec'].astype(np.int64)


def _group_rank(times_ns):
    """Rank of each entry among the entries of the same time before it (times sorted)."""
    return np.arange(len(times_ns)) - np.searchsorted(times_ns, times_ns, side='left')


def pair_stamps(state_times_ns, wrench_times_ns, wrench_stamps_ns):
    """
    ``stamp_ns`` of each state (module docstring): its wrench's header stamp, else log time.

    Both series are in log-time order (``BagReader.read_topics``); the k-th state of a log
    time pairs with the k-th wrench of that log time.
    """
    states = np.asarray(state_times_ns, dtype=np.int64)
    wrench_times = np.asarray(wrench_times_ns, dtype=np.int64)
    at = np.searchsorted(wrench_times, states, side='left') + _group_rank(states)
    inside = at < len(wrench_times)
    paired = np.zeros(states.shape, dtype=bool)
    paired[inside] = wrench_times[at[inside]] == states[inside]
    stamps = states.copy()
    stamps[paired] = np.asarray(wrench_stamps_ns, dtype=np.int64)[at[paired]]
    return stamps


def _flags(values, where):
    """Return the ``flags`` field (float64 in the message) as int64; refuse a non-mask."""
    ok = np.isfinite(values) & (values >= 0) & (values < _FLAGS_LIMIT)
    ok[ok] = values[ok] == np.floor(values[ok])
    if not ok.all():
        bad = float(values[~ok][0])
        raise BagFormatError(f'{where}: flags {bad!r} is not a flag mask (a whole number '
                             '>= 0)')
    return values.astype(np.int64)


def _flags_text(flags):
    """``flags_text`` of each mask: its flag names ``|``-joined (one join per distinct mask)."""
    masks, inverse = np.unique(flags, return_inverse=True)
    names = np.array(['|'.join(flag_names(m)) for m in masks.tolist()], dtype=object)
    return names[inverse.reshape(-1)] if len(flags) else np.zeros(0, dtype=object)


def read_columns(bag_path):
    """
    Read a bag's ``tire_state`` outputs as the table's columns, rows in their fixed order.

    Parameters
    ----------
    bag_path : path-like
        A bag folder or ``.mcap`` file.

    Returns
    -------
    dict
        {column: numpy array} in ``COLUMNS`` order: object arrays of str for ``wheel`` and
        ``flags_text``, int64 for ``stamp_ns``, ``log_time_ns`` and ``flags``, float64 else.

    Raises
    ------
    BagError
        If the bag cannot be read, has no ``<ns>/tire_state`` topic, or a message is not the
        ``tire_state`` layout; the message names the bag (and topic).

    """
    with BagReader(bag_path) as reader:
        topics = state_topics(reader.topics)
        if not topics:
            have = ', '.join(sorted(reader.topics)) or 'none'
            raise BagError(f'{quote_path(bag_path)}: no <ns>/{STATE_TOPIC} topic '
                           f'(std_msgs/Float64MultiArray); topics: {have}')
        wrenches = {ns: f'{ns}/{WRENCH_TOPIC}' for ns in topics
                    if reader.topics.get(f'{ns}/{WRENCH_TOPIC}') is not None
                    and reader.topics[f'{ns}/{WRENCH_TOPIC}'].msg_type == WRENCH}
        raw = reader.read_topics(list(topics.values()) + list(wrenches.values()))
    parts = []
    for ns, topic in topics.items():
        where = f'{quote_path(bag_path)}: {topic}'
        times, datas = raw[topic]
        labels, data = decode_multiarray(datas, where=where)
        if datas and tuple(labels) != STATE_FIELDS:
            raise BagFormatError(f'{where}: fields {quote(",".join(labels))} are not the '
                                 f'tire_state layout ({",".join(STATE_FIELDS)})')
        data = data.reshape(len(datas), len(STATE_FIELDS))
        stamps = times
        if ns in wrenches:
            wrench_times, wrench_datas = raw[wrenches[ns]]
            stamps = pair_stamps(times, wrench_times,
                                 _stamps(wrench_datas, f'{quote_path(bag_path)}: '
                                                       f'{wrenches[ns]}'))
        order = np.lexsort((times, stamps))     # stable: ties keep the bag's order
        parts.append((wheel_name(ns), stamps[order], times[order], data[order],
                      _flags(data[order, -1], where)))
    parts.sort(key=lambda part: part[0])        # by wheel, as the string sorts
    columns = {'wheel': np.array([p[0] for p in parts for _ in range(len(p[1]))], dtype=object),
               'stamp_ns': _joined([p[1] for p in parts], np.int64),
               'log_time_ns': _joined([p[2] for p in parts], np.int64)}
    values = np.concatenate([p[3] for p in parts]) if parts else np.zeros((0, len(STATE_FIELDS)))
    for k, name in enumerate(STATE_FIELDS[:-1]):
        columns[name] = np.ascontiguousarray(values[:, k], dtype=np.float64)
    columns['flags'] = _joined([p[4] for p in parts], np.int64)
    columns['flags_text'] = _flags_text(columns['flags'])
    return columns


def _joined(arrays, dtype):
    return np.concatenate(arrays).astype(dtype) if arrays else np.zeros(0, dtype)


def arrow_table(columns):
    """Return the columns as a ``pyarrow.Table`` with the table's fixed schema."""
    types = {name: pa.int64() if name in INT_COLUMNS else pa.string() if name in TEXT_COLUMNS
             else pa.float64() for name in COLUMNS}
    schema = pa.schema([pa.field(name, types[name], nullable=False) for name in COLUMNS])
    return pa.Table.from_arrays(
        [pa.array(columns[name].tolist() if name in TEXT_COLUMNS else columns[name],
                  type=types[name]) for name in COLUMNS], schema=schema)


def write_parquet(columns, stream):
    """Write the columns as Parquet into a binary stream (fixed compression and settings)."""
    pq.write_table(arrow_table(columns), stream, row_group_size=PARQUET_ROW_GROUP_ROWS,
                   compression=PARQUET_COMPRESSION,
                   compression_level=PARQUET_COMPRESSION_LEVEL, write_statistics=True,
                   store_schema=True)


def write_csv(columns, stream):
    """
    Write the columns as CSV (a header line, LF line ends) into a binary stream.

    Integers in decimal; floats as Python's ``repr`` (the shortest text that reads back as the
    same float64: ``nan``, ``inf`` and ``-inf`` included).
    """
    text = io.TextIOWrapper(stream, encoding='utf-8', newline='')
    writer = csv.writer(text, lineterminator='\n')
    writer.writerow(COLUMNS)
    # csv writes a float with repr, an int in decimal; tolist gives Python floats and ints.
    writer.writerows(zip(*(columns[name].tolist() for name in COLUMNS)))
    text.flush()
    text.detach()


WRITERS = {'parquet': write_parquet, 'csv': write_csv}


def check_target(table_path, fmt, overwrite=False, bag_path=None):
    """
    Refuse a bad format, a table inside the bag, or an existing table, before any work.

    Raises
    ------
    ValueError
        If ``fmt`` is not one of ``TABLE_FORMATS``.
    BagError
        If ``table_path`` is the bag's file or lies in the bag's folder (``bag_path``), even
        with ``overwrite``: a table never replaces or joins the bag it is read from.
    TableExistsError
        If something is at ``table_path`` and ``overwrite`` is false.

    """
    if fmt not in TABLE_FORMATS:
        raise ValueError(f'table format {quote(fmt)} is not one of {", ".join(TABLE_FORMATS)}')
    path = pathlib.Path(table_path)
    if bag_path is not None:
        bag = os.path.realpath(bag_path)
        target = os.path.realpath(path)
        if target == bag or (os.path.isdir(bag)
                             and target.startswith(bag.rstrip(os.sep) + os.sep)):
            raise BagError(f'{quote_path(path)}: is the bag {quote_path(bag_path)} or inside '
                           'it; write the table elsewhere')
    if not overwrite and os.path.lexists(path):
        raise TableExistsError(f'{quote_path(path)} exists; use overwrite to replace it')


def write_columns(columns, table_path, fmt, *, overwrite=False):
    """
    Write table columns (``read_columns``) to ``table_path``: temporary file, then rename.

    Raises
    ------
    TableExistsError
        If the file exists and ``overwrite`` is false.
    BagWriteError
        If the file cannot be written (the message names it).

    """
    check_target(table_path, fmt, overwrite)
    path = pathlib.Path(table_path)
    try:
        folder.replace_file(path, lambda stream: WRITERS[fmt](columns, stream),
                            overwrite=overwrite)
    except FileExistsError:
        raise TableExistsError(f'{quote_path(path)} exists; use overwrite to replace '
                               'it') from None
    except OSError as exc:
        raise BagWriteError(f'{quote_path(path)}: cannot write the table: '
                            f'{exc.strerror or exc}') from None


def write_table(bag_path, table_path, fmt, *, overwrite=False):
    """
    Write a bag's ``tire_state`` outputs as a table file (module docstring: columns, order).

    Parameters
    ----------
    bag_path : path-like
        A bag folder or ``.mcap`` file holding ``<ns>/tire_state`` topics.
    table_path : path-like
        The file to write; its folder must exist. Written under a temporary name in that
        folder and renamed when complete.
    fmt : {'parquet', 'csv'}
        File format (``TABLE_FORMATS``).
    overwrite : bool
        Replace an existing ``table_path``; without it an existing file is refused before the
        bag is read.

    Returns
    -------
    int
        Rows written.

    Raises
    ------
    ValueError
        If ``fmt`` is not a table format.
    TableExistsError
        If ``table_path`` exists and ``overwrite`` is false (a ``BagExistsError``).
    BagError
        If the bag cannot be read or has no ``tire_state`` (``BagFormatError``, ``BagError``),
        or the table cannot be written (``BagWriteError``); the message names the file.

    """
    check_target(table_path, fmt, overwrite, bag_path)
    columns = read_columns(bag_path)
    write_columns(columns, table_path, fmt, overwrite=overwrite)
    return len(columns['stamp_ns'])


def bag_stem(bag_path):
    """Return a bag's name: its folder's name, or the ``.mcap`` file's stem."""
    path = pathlib.Path(os.path.abspath(bag_path))
    if path.name == folder.METADATA_FILE:
        path = path.parent
    return path.stem if path.suffix == '.mcap' and not path.is_dir() else path.name


def default_table_path(bag_path, fmt, directory='.'):
    """Return ``<directory>/<bag name>.<fmt>`` (``bag_stem``)."""
    return pathlib.Path(directory) / f'{bag_stem(bag_path)}.{fmt}'


__all__ = ['COLUMNS', 'TABLE_FORMATS', 'TableExistsError', 'default_table_path', 'read_columns',
           'temporary_pattern', 'write_columns', 'write_table']
