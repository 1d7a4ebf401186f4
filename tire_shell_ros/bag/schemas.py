"""
ROS 2 message schema text and type hashes, read from the installed interface packages.

rosbag2 stores, for every topic type, the ``.msg`` file followed by each dependency's ``.msg``
after a line of 80 ``=`` and ``MSG: pkg/Type`` (depth first, each dependency once, in sorted
order within a file). The Jazzy wheels install the ``.msg`` files and the type description
``.json`` files (with the REP 2011 ``RIHS01_`` hashes) under ``<prefix>/share/<pkg>/msg/``, so
both are read here, never pasted.
"""

import functools
import json
import os
import pathlib
import re
import sys

from tire_shell_ros.bag.errors import BagError

SCHEMA_ENCODING = 'ros2msg'
_DELIMITER = '=' * 80 + '\n'
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
# A field's type at the start of a line, optionally followed by an array suffix: "pkg/Type[] x".
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_TYPE_NAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv|action)/)?([a-zA-Z][a-zA-Z0-9_]*)$')


class SchemaNotFoundError(BagError):
    """The ``.msg`` file of a type (or of one of its dependencies) is not installed."""


def split_type_name(type_name):
    """
    Split ``pkg/msg/Type`` or ``pkg/Type`` into ``(pkg, 'msg', Type)``.

    Raises
    ------
    SchemaNotFoundError
        If the name is not a ROS interface type name.

    """
    match = _TYPE_NAME.match(type_name or '')
    if not match:
        raise SchemaNotFoundError(f'{type_name!r} is not a ROS message type name (pkg/msg/Type)')
    return match.group(1), match.group(2) or 'msg', match.group(3)


def normalize_type_name(type_name):
    """Return the ``pkg/msg/Type`` form of a type name."""
    pkg, namespace, name = split_type_name(type_name)
    return f'{pkg}/{namespace}/{name}'


def _share_roots():
    roots = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            roots.append(pathlib.Path(prefix) / 'share')
    roots.append(pathlib.Path(sys.prefix) / 'share')
    return roots


@functools.lru_cache(maxsize=None)
def _interface_file(pkg, namespace, name, suffix):
    for root in _share_roots():
        candidate = root / pkg / namespace / (name + suffix)
        if candidate.is_file():
            return candidate
    return None


def _msg_dependencies(text, package):
    deps = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(deps)


@functools.lru_cache(maxsize=None)
def _msg_text(type_name):
    pkg, namespace, name = split_type_name(type_name)
    path = _interface_file(pkg, namespace, name, '.msg')
    if path is None:
        searched = ', '.join(str(r / pkg / namespace) for r in _share_roots())
        raise SchemaNotFoundError(
            f'no {name}.msg for {type_name} (searched {searched}); is the interface package '
            'installed?')
    return path.read_text(encoding='utf-8'), pkg


@functools.lru_cache(maxsize=None)
def ros_schema_text(type_name):
    """
    Return the full ``ros2msg`` schema text of a type, with its dependencies, as rosbag2.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (or ``pkg/Type``), e.g. ``geometry_msgs/msg/WrenchStamped``.

    Returns
    -------
    str
        The type's ``.msg`` text, then for each (transitive) dependency, once, a line of 80
        ``=``, ``MSG: pkg/Type`` and that type's ``.msg`` text.

    Raises
    ------
    SchemaNotFoundError
        If a ``.msg`` file is missing.

    """
    seen = set()

    def expand(name, depth):
        if depth > 50:
            raise SchemaNotFoundError(f'dependency cycle while expanding {type_name}')
        text, package = _msg_text(name)
        parts = [text]
        for dep in _msg_dependencies(text, package):
            if dep in seen:
                continue
            seen.add(dep)
            parts.append('\n' + _DELIMITER + 'MSG: ' + dep + '\n' + expand(dep, depth + 1))
        return ''.join(parts)

    return expand(type_name, 0)


@functools.lru_cache(maxsize=None)
def type_hash(type_name):
    """
    Return the REP 2011 type hash (``RIHS01_...``) of a type, or '' if not installed.

    The hash is read from the type description file ``<share>/<pkg>/msg/<Type>.json`` that the
    interface packages install (rosidl computes it at build time).
    """
    try:
        pkg, namespace, name = split_type_name(type_name)
    except SchemaNotFoundError:
        return ''
    path = _interface_file(pkg, namespace, name, '.json')
    if path is None:
        return ''
    try:
        description = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return ''
    full_name = f'{pkg}/{namespace}/{name}'
    for entry in description.get('type_hashes', ()):
        if entry.get('type_name') == full_name:
            return str(entry.get('hash_string', ''))
    return ''
