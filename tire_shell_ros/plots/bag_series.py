"""
Time series of a tire bag, as plain arrays (no matplotlib here).

Per wheel namespace: wheel speed and deflection inputs, and the node's outputs (tire_state
fields, or tire_wrench where a bag has no tire_state). Times are seconds from the bag's start.
"""

import dataclasses

import numpy as np

from tire_shell_ros.bag import limits
from tire_shell_ros.bag.cdr import decode_float64
from tire_shell_ros.bag.errors import BagFormatError
from tire_shell_ros.bag.reader import BagReader
from tire_shell_ros.bag.tire_messages import decode_multiarray, decode_wrench_stamped

FLOAT64 = 'std_msgs/msg/Float64'


@dataclasses.dataclass
class WheelSeries:
    """One wheel's series; each entry maps a name to (time_s array, values array)."""

    namespace: str
    inputs: dict
    state: dict


def _wheel_of(topic):
    ns, _, leaf = topic.rpartition('/')
    return ns, leaf


def read_bag_series(path, max_chunk_bytes=limits.MAX_CHUNK_BYTES):
    """
    Read every wheel's inputs and outputs from a bag.

    Parameters
    ----------
    path : path-like
        Bag folder or .mcap file.
    max_chunk_bytes : int
        Refuse a chunk declaring more uncompressed bytes (``bag.limits``).

    Returns
    -------
    list of WheelSeries
        Sorted by namespace; wheels with neither inputs nor outputs are left out.

    """
    with BagReader(path, max_chunk_bytes=max_chunk_bytes) as reader:
        wanted = {t: i for t, i in reader.topics.items()
                  if _wheel_of(t)[1] in ('wheel_speed', 'deflection', 'tire_state',
                                         'tire_wrench', 'patch_edges')}
        for topic, info in wanted.items():
            if info.serialization_format != 'cdr':
                raise BagFormatError(f'{path}: {topic}: serialization '
                                     f'{info.serialization_format} is not cdr')
        raw = reader.read_topics(list(wanted))
        start_ns = reader.start_time_ns
    wheels = {}
    for topic, (times, datas) in raw.items():
        if not datas:
            continue
        ns, leaf = _wheel_of(topic)
        wheel = wheels.setdefault(ns, WheelSeries(ns, {}, {}))
        t_s = (np.asarray(times, dtype=np.int64) - start_ns) * 1e-9
        msg_type = wanted[topic].msg_type
        if leaf in ('wheel_speed', 'deflection') and msg_type == FLOAT64:
            # A malformed input message is left out of the plot, as the node skips it.
            values, valid = decode_float64(datas, where=topic, strict=False)
            wheel.inputs[leaf] = (t_s[valid], values[valid])
        elif leaf in ('tire_state', 'patch_edges'):
            labels, values = decode_multiarray(datas, where=topic)
            for i, label in enumerate(labels):
                wheel.state.setdefault(label, (t_s, values[:, i]))
        elif leaf == 'tire_wrench':
            _stamps, force, _torque = decode_wrench_stamped(datas, where=topic)
            wheel.state.setdefault('load_N', (t_s, force[:, 2]))
            wheel.state.setdefault('drag_N', (t_s, -force[:, 0]))
    return [wheels[ns] for ns in sorted(wheels)]
