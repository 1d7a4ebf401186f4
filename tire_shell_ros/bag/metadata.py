"""
rosbag2's ``metadata.yaml`` (version 9, as Jazzy writes it) and QoS profile text.

Jazzy writes QoS policies as lower-case names (``keep_last``, ``reliable``...) both in
``metadata.yaml`` (a YAML list) and in each MCAP channel's ``offered_qos_profiles`` metadata (the
same list dumped to a YAML string). Older bags (version <= 8) use the rmw enum integers; both are
read here and normalized to the names.
"""

import pathlib

import yaml

from tire_shell_ros.bag.errors import BagFormatError

METADATA_VERSION = 9
METADATA_FILE = 'metadata.yaml'
ROS_DISTRO = 'jazzy'
# RMW_DURATION_INFINITE as rosbag2 writes it: {sec: INT64_MAX // 1e9, nsec: INT64_MAX % 1e9}.
INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}

# rmw enum integers (rmw/types.h) -> the names rmw_qos_*_policy_to_str gives.
_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
               4: 'best_available'}
_LIVELINESS = {0: 'system_default', 1: 'automatic', 2: 'manual_by_node', 3: 'manual_by_topic',
               4: 'unknown', 5: 'best_available'}


def qos_profile(history='keep_last', depth=10, reliability='reliable', durability='volatile',
                deadline=None, lifespan=None, liveliness='automatic',
                liveliness_lease_duration=None, avoid_ros_namespace_conventions=False):
    """
    Return one offered QoS profile as the dict rosbag2 version 9 writes.

    Durations are ``{'sec': int, 'nsec': int}``; ``None`` means infinite, which is what a
    default rclpy publisher offers.
    """
    return {
        'history': history,
        'depth': int(depth),
        'reliability': reliability,
        'durability': durability,
        'deadline': dict(deadline or INFINITE_DURATION),
        'lifespan': dict(lifespan or INFINITE_DURATION),
        'liveliness': liveliness,
        'liveliness_lease_duration': dict(liveliness_lease_duration or INFINITE_DURATION),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def _policy_name(value, names):
    if isinstance(value, bool):
        return 'unknown'
    if isinstance(value, int):
        return names.get(value, 'unknown')
    return str(value).lower()


def _duration(value):
    if isinstance(value, dict):
        return {'sec': int(value.get('sec', 0)), 'nsec': int(value.get('nsec', 0))}
    return dict(INFINITE_DURATION)


def parse_qos_profiles(value):
    """
    Normalize offered QoS profiles (YAML text or list, any rosbag2 version) to v9 dicts.

    Raises
    ------
    BagFormatError
        If the text is not YAML.

    """
    if value in (None, '', []):
        return []
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise BagFormatError(f'offered_qos_profiles is not YAML: {exc}') from None
    if not isinstance(value, list):
        return []
    profiles = []
    for item in value:
        if not isinstance(item, dict):
            continue
        profiles.append({
            'history': _policy_name(item.get('history', 1), _HISTORY),
            'depth': int(item.get('depth', 0)),
            'reliability': _policy_name(item.get('reliability', 1), _RELIABILITY),
            'durability': _policy_name(item.get('durability', 2), _DURABILITY),
            'deadline': _duration(item.get('deadline')),
            'lifespan': _duration(item.get('lifespan')),
            'liveliness': _policy_name(item.get('liveliness', 1), _LIVELINESS),
            'liveliness_lease_duration': _duration(item.get('liveliness_lease_duration')),
            'avoid_ros_namespace_conventions': bool(
                item.get('avoid_ros_namespace_conventions', False)),
        })
    return profiles


# libyaml's emitter when PyYAML has it: the same text, ~10x faster (metadata is written for
# every topic and at every file close).
_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


def _dump(data):
    return yaml.dump(data, Dumper=_DUMPER, sort_keys=False, default_flow_style=False)


def dump_qos_profiles(profiles):
    """Dump QoS profiles to the YAML string rosbag2 stores in MCAP channel metadata."""
    if not profiles:
        return ''
    return _dump(list(profiles)).rstrip('\n')


def bag_metadata(*, files, topics, compression_format='', compression_mode='',
                 custom_data=None):
    """
    Build the ``rosbag2_bagfile_information`` mapping (version 9).

    Parameters
    ----------
    files : list of dict
        One per storage file, in order: ``path`` (relative), ``start_ns``, ``end_ns``,
        ``message_count``.
    topics : list of dict
        ``name``, ``type``, ``serialization_format``, ``offered_qos_profiles`` (list of dicts),
        ``type_description_hash``, ``message_count``.
    compression_format, compression_mode : str
        rosbag2's file/message compression fields; MCAP chunk compression is internal to the
        storage, so rosbag2 leaves both empty for it and so do we.
    custom_data : dict or None
        Free string key/values.

    """
    counted = [f for f in files if f['message_count']]
    start_ns = min((f['start_ns'] for f in counted), default=0)
    end_ns = max((f['end_ns'] for f in counted), default=0)
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': int(max(0, end_ns - start_ns))},
        'starting_time': {'nanoseconds_since_epoch': int(start_ns)},
        'message_count': int(sum(f['message_count'] for f in files)),
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t['name'],
                    'type': t['type'],
                    'serialization_format': t.get('serialization_format', 'cdr'),
                    'offered_qos_profiles': list(t.get('offered_qos_profiles') or []),
                    'type_description_hash': t.get('type_description_hash', ''),
                },
                'message_count': int(t['message_count']),
            }
            for t in topics
        ],
        'compression_format': compression_format,
        'compression_mode': compression_mode,
        'relative_file_paths': [f['path'] for f in files],
        'files': [
            {
                'path': f['path'],
                'starting_time': {
                    'nanoseconds_since_epoch': int(f['start_ns'] if f['message_count'] else 0)},
                'duration': {'nanoseconds': int(
                    max(0, f['end_ns'] - f['start_ns']) if f['message_count'] else 0)},
                'message_count': int(f['message_count']),
            }
            for f in files
        ],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }


def serialize_metadata(info):
    """Dump the inner mapping as rosbag2's in-file ``rosbag2`` metadata record text."""
    return _dump(info).rstrip('\n')


def write_metadata_yaml(bag_dir, info):
    """Write ``metadata.yaml`` atomically (temporary file, then rename) into ``bag_dir``."""
    path = pathlib.Path(bag_dir) / METADATA_FILE
    tmp = path.with_name(METADATA_FILE + '.tmp')
    text = _dump({'rosbag2_bagfile_information': info})
    with open(tmp, 'w', encoding='utf-8') as stream:
        stream.write(text)
    tmp.replace(path)
    return path


def read_metadata_yaml(path):
    """
    Read a ``metadata.yaml`` (any version) and return its inner mapping.

    Raises
    ------
    BagFormatError
        If the file is not a rosbag2 metadata file.

    """
    path = pathlib.Path(path)
    try:
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
    except OSError as exc:
        raise BagFormatError(f'{path}: cannot read: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise BagFormatError(f'{path}: not YAML: {exc}') from None
    if not isinstance(data, dict) or not isinstance(
            data.get('rosbag2_bagfile_information'), dict):
        raise BagFormatError(f'{path}: no rosbag2_bagfile_information mapping')
    return data['rosbag2_bagfile_information']
