"""
Vectorized CDR for the tire outputs.

geometry_msgs/WrenchStamped and std_msgs/Float64MultiArray with a fixed labeled layout.

Every message of one output topic has the same size (the frame id and the layout are fixed per
topic), so a batch is one template repeated and numbers written into fixed byte offsets: no
per-message Python work. The byte layout follows the CDR rules (alignment relative to the end
of the 4-byte encapsulation header) and is checked byte for byte against rclpy's serializer in
the tests.
"""

import struct

import numpy as np

from tire_shell_ros.bag.errors import BagFormatError

CDR_LE = b'\x00\x01\x00\x00'


def _pad(buffer, alignment):
    """Pad the CDR body (after the 4-byte header) to ``alignment``."""
    body = len(buffer) - 4
    buffer.extend(b'\x00' * ((-body) % alignment))


def _cdr_string(buffer, text):
    _pad(buffer, 4)
    raw = text.encode('utf-8') + b'\x00'
    buffer.extend(struct.pack('<I', len(raw)))
    buffer.extend(raw)


def _split(raw, size):
    return [raw[i:i + size] for i in range(0, len(raw), size)]


def wrench_stamped_layout(frame_id):
    """Template bytes and offsets (stamp, six float64) of a WrenchStamped with ``frame_id``."""
    buffer = bytearray(CDR_LE)
    stamp_offset = len(buffer)
    buffer.extend(b'\x00' * 8)                 # builtin_interfaces/Time: int32 sec, uint32 ns
    _cdr_string(buffer, frame_id)
    _pad(buffer, 8)
    values_offset = len(buffer)
    buffer.extend(b'\x00' * 48)                # force xyz, torque xyz
    return bytes(buffer), stamp_offset, values_offset


def encode_wrench_stamped(stamps_ns, frame_id, force_xyz, torque_xyz, as_rows=False):
    """
    Serialize WrenchStamped messages.

    Parameters
    ----------
    stamps_ns : array_like of int
        Header stamps [ns since the epoch].
    frame_id : str
        Header frame id (the same for the batch).
    force_xyz, torque_xyz : array_like, shape (n, 3)
        Force [N] and torque [N·m].
    as_rows : bool
        Return the messages as one (n, size) uint8 array (``BagWriter.write_batch`` takes it).

    Returns
    -------
    list of bytes, or numpy.ndarray

    """
    template, stamp_at, values_at = wrench_stamped_layout(frame_id)
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    values = np.concatenate([np.asarray(force_xyz, float).reshape(-1, 3),
                             np.asarray(torque_xyz, float).reshape(-1, 3)], axis=1)
    # Shapes spelled out: reshape(0, -1) cannot tell the row size of no rows.
    rows = np.frombuffer(template * len(stamps), dtype=np.uint8).reshape(
        len(stamps), len(template)).copy()
    _write_stamps(rows, stamp_at, stamps)
    rows[:, values_at:values_at + 48] = values.astype('<f8').view(np.uint8).reshape(-1, 48)
    return rows if as_rows else _split(rows.tobytes(), len(template))


def _write_stamps(rows, offset, stamps_ns):
    sec = np.floor_divide(stamps_ns, 1_000_000_000)
    nsec = stamps_ns - sec * 1_000_000_000
    rows[:, offset:offset + 4] = sec.astype('<i4').view(np.uint8).reshape(-1, 4)
    rows[:, offset + 4:offset + 8] = nsec.astype('<u4').view(np.uint8).reshape(-1, 4)


def multiarray_layout(labels, sizes=None, strides=None, data_offset=0):
    """Template bytes and the offset of the float64 data of a labeled Float64MultiArray."""
    count = len(labels)
    sizes = [1] * count if sizes is None else list(sizes)
    strides = [1] * count if strides is None else list(strides)
    buffer = bytearray(CDR_LE)
    buffer.extend(struct.pack('<I', count))    # layout.dim sequence length
    for label, size, stride in zip(labels, sizes, strides):
        _cdr_string(buffer, label)
        _pad(buffer, 4)
        buffer.extend(struct.pack('<II', size, stride))
    _pad(buffer, 4)
    buffer.extend(struct.pack('<I', data_offset))
    buffer.extend(struct.pack('<I', count))    # data sequence length
    _pad(buffer, 8)
    data_at = len(buffer)
    buffer.extend(b'\x00' * (8 * count))
    return bytes(buffer), data_at


def encode_multiarray(labels, data, sizes=None, strides=None, data_offset=0, as_rows=False):
    """
    Serialize Float64MultiArray messages, one row of ``data`` (n, len(labels)) each.

    With ``as_rows`` the messages come back as one (n, size) uint8 array.
    """
    template, data_at = multiarray_layout(labels, sizes, strides, data_offset)
    values = np.asarray(data, dtype='<f8').reshape(-1, len(labels))
    rows = np.frombuffer(template * len(values), dtype=np.uint8).reshape(
        len(values), len(template)).copy()
    rows[:, data_at:] = values.view(np.uint8).reshape(len(values), 8 * len(labels))
    return rows if as_rows else _split(rows.tobytes(), len(template))


def decode_multiarray(datas, where='messages'):
    """Decode Float64MultiArray messages of one layout: (labels, data array (n, k))."""
    if not datas:
        return [], np.zeros((0, 0))
    first = datas[0]
    try:
        if first[1] != 1:
            raise BagFormatError(f'{where}: big-endian CDR is not supported here')
        pos = 4
        (count,) = struct.unpack_from('<I', first, pos)
        pos += 4
        labels = []
        for _ in range(count):
            pos += (-(pos - 4)) % 4
            (length,) = struct.unpack_from('<I', first, pos)
            labels.append(first[pos + 4:pos + 4 + length - 1].decode('utf-8'))
            pos += 4 + length
            pos += (-(pos - 4)) % 4
            pos += 8
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise BagFormatError(f'{where}: not a Float64MultiArray: {exc}') from None
    template, data_at = multiarray_layout(labels)
    size = len(template)
    joined = b''.join(datas)
    if len(joined) != size * len(datas):
        raise BagFormatError(f'{where}: messages differ in layout; cannot decode as one batch')
    rows = np.frombuffer(joined, dtype=np.uint8).reshape(len(datas), size)
    data = rows[:, data_at:].copy().view('<f8').reshape(len(datas), -1)
    return labels, data


def decode_wrench_stamped(datas, where='messages'):
    """Decode WrenchStamped messages of one frame id: (stamps_ns, force (n,3), torque (n,3))."""
    if not datas:
        return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3))
    first = datas[0]
    try:
        (length,) = struct.unpack_from('<I', first, 12)
        frame_id = first[16:16 + length - 1].decode('utf-8')
    except (struct.error, UnicodeDecodeError) as exc:
        raise BagFormatError(f'{where}: not a WrenchStamped: {exc}') from None
    template, stamp_at, values_at = wrench_stamped_layout(frame_id)
    joined = b''.join(datas)
    if len(joined) != len(template) * len(datas):
        raise BagFormatError(f'{where}: messages differ in frame id; cannot decode as one batch')
    rows = np.frombuffer(joined, dtype=np.uint8).reshape(len(datas), -1)
    sec = rows[:, stamp_at:stamp_at + 4].copy().view('<i4').ravel().astype(np.int64)
    nsec = rows[:, stamp_at + 4:stamp_at + 8].copy().view('<u4').ravel().astype(np.int64)
    values = rows[:, values_at:values_at + 48].copy().view('<f8').reshape(-1, 6)
    return sec * 1_000_000_000 + nsec, values[:, :3], values[:, 3:]


def encode_diagnostic_array(stamp_ns, statuses, frame_id=''):
    """
    Serialize one diagnostic_msgs/DiagnosticArray.

    Parameters
    ----------
    stamp_ns : int
        Header stamp [ns].
    statuses : sequence of tuple
        ``(level, name, message, hardware_id, [(key, value), ...])``; level 0 OK, 1 WARN,
        2 ERROR, 3 STALE.
    frame_id : str
        Header frame id.

    Returns
    -------
    bytes

    """
    buffer = bytearray(CDR_LE)
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    # int32 seconds, wrapped past 2038 as _write_stamps wraps them (a damaged bag's times).
    buffer.extend(struct.pack('<iI', (sec + 2 ** 31) % 2 ** 32 - 2 ** 31, nsec))
    _cdr_string(buffer, frame_id)
    _pad(buffer, 4)
    buffer.extend(struct.pack('<I', len(statuses)))
    for level, name, message, hardware_id, values in statuses:
        buffer.extend(struct.pack('<B', int(level)))
        for text in (name, message, hardware_id):
            _cdr_string(buffer, text)
        _pad(buffer, 4)
        buffer.extend(struct.pack('<I', len(values)))
        for key, value in values:
            _cdr_string(buffer, str(key))
            _cdr_string(buffer, str(value))
    return bytes(buffer)
