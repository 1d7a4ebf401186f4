"""
rosbag2's ``metadata.yaml`` (version 9, as Jazzy writes it) and QoS profile text.

Jazzy writes QoS policies as lower-case names (``keep_last``, ``reliable``...) both in
``metadata.yaml`` (a YAML list) and in each MCAP channel's ``offered_qos_profiles`` metadata (the
same list dumped to a YAML string). Older bags (version <= 8) use the rmw enum integers; both are
read here and normalized to the names.

A bag's YAML is read with ``bounded_yaml`` (no anchors or aliases, bounded size, depth and
entries: ``limits``), and the fields the tools use are checked for their shape
(:func:`check_bag_info`) before anything reads them, so a malformed ``metadata.yaml`` is
refused with the field it gets wrong.
"""

import pathlib

import yaml

from tire_shell_ros.bag import folder, limits
from tire_shell_ros.bag.errors import BagFormatError
from tire_shell_ros.bounded_yaml import load_bounded_yaml, parse_bounded_yaml, YamlRefused
from tire_shell_ros.quoting import quote

METADATA_VERSION = 9
METADATA_FILE = folder.METADATA_FILE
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
    if isinstance(value, str):
        return value.lower()
    raise ValueError(f'{quote(value)} is neither a policy name nor an rmw enum integer')


def _integer(value, name):
    """Return an integer field of a QoS profile (an int, or a string or float holding one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ValueError(f'{name} {quote(value)} is not an integer')
    try:
        number = int(value)
    except (ValueError, OverflowError):
        raise ValueError(f'{name} {quote(value)} is not an integer') from None
    if number < 0 or number >= 2 ** 64 or number != value and not isinstance(value, str):
        raise ValueError(f'{name} {quote(value)} is not an integer from 0 to 2^64 - 1')
    return number


def _duration(value, name):
    if isinstance(value, dict):
        return {'sec': _integer(value.get('sec', 0), f'{name}.sec'),
                'nsec': _integer(value.get('nsec', 0), f'{name}.nsec')}
    return dict(INFINITE_DURATION)


def parse_qos_profiles(value, where='offered_qos_profiles'):
    """
    Normalize offered QoS profiles (YAML text or list, any rosbag2 version) to v9 dicts.

    Parameters
    ----------
    value : str or list or None
        The profiles as ``metadata.yaml`` or a channel's metadata give them.
    where : str
        Named in the error text (the file and topic).

    Raises
    ------
    BagFormatError
        If the text is not YAML (or holds an alias), or a profile's field has the wrong type.

    """
    if value is None or (isinstance(value, (str, list)) and not value):
        return []
    if isinstance(value, str):
        try:
            value = _parse(value)
        except YamlRefused as exc:
            raise BagFormatError(f'{where}: offered_qos_profiles: {exc}') from None
    if not isinstance(value, list):
        return []
    profiles = []
    for item in value:
        if not isinstance(item, dict):
            continue
        try:
            profiles.append({
                'history': _policy_name(item.get('history', 1), _HISTORY),
                'depth': _integer(item.get('depth', 0), 'depth'),
                'reliability': _policy_name(item.get('reliability', 1), _RELIABILITY),
                'durability': _policy_name(item.get('durability', 2), _DURABILITY),
                'deadline': _duration(item.get('deadline'), 'deadline'),
                'lifespan': _duration(item.get('lifespan'), 'lifespan'),
                'liveliness': _policy_name(item.get('liveliness', 1), _LIVELINESS),
                'liveliness_lease_duration': _duration(item.get('liveliness_lease_duration'),
                                                       'liveliness_lease_duration'),
                'avoid_ros_namespace_conventions': bool(
                    item.get('avoid_ros_namespace_conventions', False)),
            })
        except ValueError as exc:
            raise BagFormatError(f'{where}: offered_qos_profiles: {exc}') from None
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
    """
    Write ``metadata.yaml`` into ``bag_dir`` as a new file (``folder.replace_file``).

    A temporary name opened exclusively, without following links, synced, then renamed: a
    link planted at either name is replaced, never written through.
    """
    path = pathlib.Path(bag_dir) / METADATA_FILE
    text = _dump({'rosbag2_bagfile_information': info}).encode('utf-8')
    return folder.replace_file(path, lambda stream: stream.write(text))


def _check(condition, where, field, value, wanted):
    if not condition:
        raise BagFormatError(f'{where}: {field} must be {wanted}, not {quote(value)}')


def _optional_string(mapping, key, where, field):
    value = mapping.get(key)
    _check(value is None or isinstance(value, str), where, field, value, 'a string')


def check_bag_info(info, where):
    """
    Check the shape of the fields the tools read from ``rosbag2_bagfile_information``.

    ``storage_identifier`` and ``ros_distro`` strings; ``relative_file_paths`` a list;
    ``files`` a list of mappings with a ``path``; ``topics_with_message_count`` a list of
    mappings whose ``topic_metadata`` is a mapping with string ``name``, ``type``,
    ``serialization_format`` and ``type_description_hash`` and a list or YAML text of
    ``offered_qos_profiles`` (each parsed), and an integer ``message_count``. Every field may
    be absent; the file names themselves are checked by ``folder.member``.

    Returns
    -------
    dict
        ``info``, unchanged.

    Raises
    ------
    BagFormatError
        Naming ``where`` and the first field of the wrong shape (its value quoted).

    """
    _check(isinstance(info, dict), where, 'rosbag2_bagfile_information', info, 'a mapping')
    for key in ('storage_identifier', 'ros_distro'):
        _optional_string(info, key, where, key)
    paths = info.get('relative_file_paths')
    _check(paths is None or isinstance(paths, list), where, 'relative_file_paths', paths,
           'a list of file names')
    files = info.get('files')
    _check(files is None or isinstance(files, list), where, 'files', files, 'a list')
    for i, entry in enumerate(files or []):
        _check(isinstance(entry, dict) and 'path' in entry, where, f'files[{i}]', entry,
               'a mapping with a path')
    topics = info.get('topics_with_message_count')
    _check(topics is None or isinstance(topics, list), where, 'topics_with_message_count',
           topics, 'a list')
    for i, item in enumerate(topics or []):
        field = f'topics_with_message_count[{i}]'
        _check(isinstance(item, dict), where, field, item, 'a mapping')
        count = item.get('message_count')
        _check(count is None or isinstance(count, int) and not isinstance(count, bool), where,
               f'{field}.message_count', count, 'an integer')
        tm = item.get('topic_metadata')
        _check(tm is None or isinstance(tm, dict), where, f'{field}.topic_metadata', tm,
               'a mapping')
        for key in ('name', 'type', 'serialization_format', 'type_description_hash'):
            _optional_string(tm or {}, key, where, f'{field}.topic_metadata.{key}')
        qos = (tm or {}).get('offered_qos_profiles')
        _check(qos is None or isinstance(qos, (list, str)), where,
               f'{field}.topic_metadata.offered_qos_profiles', qos, 'a list or YAML text')
        parse_qos_profiles(qos, where=f'{where}: {field}.topic_metadata')
    return info


def _parse(text):
    """Parse YAML found inside a bag (``YamlRefused`` over the limits)."""
    if len(text) > limits.MAX_METADATA_BYTES:
        raise YamlRefused(f'{len(text)} bytes, more than the {limits.MAX_METADATA_BYTES}-byte '
                          'limit')
    return parse_bounded_yaml(text, max_nodes=limits.MAX_METADATA_NODES)


def parse_bag_info(text, where):
    """
    Parse rosbag2 metadata YAML (the in-file record's) and check its shape.

    Returns
    -------
    dict
        The inner ``rosbag2_bagfile_information`` mapping (the in-file record's text is that
        mapping itself).

    Raises
    ------
    BagFormatError
        If the text is not YAML, holds anchors or aliases, is too deep, too long or has too
        many entries (``limits``), or is not rosbag2's.

    """
    try:
        data = _parse(text)
    except YamlRefused as exc:
        raise BagFormatError(f'{where}: {exc}') from None
    return _bag_info(data, where)


def _bag_info(data, where):
    if isinstance(data, dict) and 'rosbag2_bagfile_information' in data:
        data = data['rosbag2_bagfile_information']
        if not isinstance(data, dict):
            raise BagFormatError(f'{where}: no rosbag2_bagfile_information mapping')
    elif not isinstance(data, dict):
        raise BagFormatError(f'{where}: no rosbag2_bagfile_information mapping')
    return check_bag_info(data, where)


def read_metadata_yaml(path):
    """
    Read a ``metadata.yaml`` (any version) and return its inner mapping, shape checked.

    At most ``limits.MAX_METADATA_BYTES`` are read (``bounded_yaml``); the file must not be a
    link that leaves its folder (checked by the caller, ``folder.check_inside``).

    Raises
    ------
    BagFormatError
        If the file is not a rosbag2 metadata file (see :func:`parse_bag_info`).

    """
    path = pathlib.Path(path)
    try:
        data = load_bounded_yaml(path, limit_bytes=limits.MAX_METADATA_BYTES,
                                 max_nodes=limits.MAX_METADATA_NODES)
    except YamlRefused as exc:
        raise BagFormatError(f'{path}: {exc}') from None
    return _bag_info(data, path)


def file_names(info):
    """Return the file names a checked bag info lists (its paths, else its files')."""
    return list(info.get('relative_file_paths') or [
        entry['path'] for entry in info.get('files') or []])
