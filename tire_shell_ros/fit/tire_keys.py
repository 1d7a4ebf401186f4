"""
Dotted keys of a tire file (``shell.thickness_m``): read one, set some, rebuild the ``Tire``.

A fit changes constants of a tire *file*, not of a ``Tire``: the free values are named as the
file names them, and any numeric leaf of the document can be fitted (a loss law's parameters
too, whatever law the file names). The document is read once, as ``tire_file.load_tire`` reads
it (bounded YAML, ``TIRE_FILE_LIMIT_BYTES``); a changed copy goes through
``tire_file.tire_from_dict``, so a fitted tire is validated exactly as its file will be when
it is loaded again.
"""

import copy
import math

from tire_shell_ros.bounded_yaml import parse_bounded_yaml, read_bounded, YamlRefused
from tire_shell_ros.quoting import quote, quote_path
from tire_shell_ros.tire_file import (
    resolve_tire_path,
    TIRE_FILE_LIMIT_BYTES,
    tire_from_dict,
    TireFileError,
)


class TireKeyError(ValueError):
    """A dotted key that is not a numeric leaf of the tire file (the message says why)."""


def split_key(key):
    """Return the parts of a dotted key, or raise ``TireKeyError`` for a malformed one."""
    if not isinstance(key, str) or not key or any(not part for part in key.split('.')):
        raise TireKeyError(f'a key is a dotted name such as shell.thickness_m, got {quote(key)}')
    return tuple(key.split('.'))


def is_number(node):
    """Tell whether a YAML value is a number (a bool is not, though Python says so)."""
    return isinstance(node, (int, float)) and not isinstance(node, bool)


def numeric_leaves(document, prefix=()):
    """Yield the dotted key of every numeric leaf of a document, in the file's order."""
    if isinstance(document, dict):
        for name, node in document.items():
            if isinstance(name, str):
                yield from numeric_leaves(node, prefix + (name,))
    elif is_number(document) and prefix:
        yield '.'.join(prefix)


class TireDocument:
    """
    One tire file as read: its path, YAML text and document, and the ``Tire`` it makes.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A shipped tire name (``bias_ply_7.50x14``) or a tire YAML path, as ``load_tire`` takes.

    Raises
    ------
    TireFileError
        The file cannot be found, read or used as a tire (as ``load_tire`` says).

    """

    def __init__(self, name_or_path):
        self.path = resolve_tire_path(name_or_path)
        try:
            data = read_bounded(self.path, TIRE_FILE_LIMIT_BYTES)
            self.document = parse_bounded_yaml(data)
        except YamlRefused as exc:
            raise TireFileError(f'{quote_path(self.path)}: cannot read tire YAML: {exc}') from None
        self.text = data.decode('utf-8', errors='replace')
        self.tire = tire_from_dict(self.document, source=str(self.path))

    @property
    def name(self):
        """The tire's name (its ``name`` field, else the file's stem)."""
        return self.tire.name

    def value(self, key):
        """
        Return the number at a dotted key.

        Raises
        ------
        TireKeyError
            The key is not in the file, or its value is not a number.

        """
        node = self.document
        parts = split_key(key)
        for depth, part in enumerate(parts):
            if not isinstance(node, dict) or part not in node:
                where = '.'.join(parts[:depth]) or 'the top level'
                raise TireKeyError(f'{quote(key)} is not a key of tire file '
                                   f'{quote_path(self.path)} (no {quote(part)} in {where}); '
                                   f'its numbers: {", ".join(numeric_leaves(self.document))}')
            node = node[part]
        if not is_number(node):
            raise TireKeyError(f'{quote(key)} in tire file {quote_path(self.path)} is '
                               f'{quote(node)}, not a number')
        value = float(node)
        if not math.isfinite(value):
            raise TireKeyError(f'{quote(key)} in tire file {quote_path(self.path)} is not finite')
        return value

    def document_with(self, values):
        """Return a copy of the document with ``{dotted key: number}`` set (keys must exist)."""
        document = copy.deepcopy(self.document)
        for key, number in values.items():
            self.value(key)                      # refuses keys that are not numeric leaves
            *parents, leaf = split_key(key)
            node = document
            for part in parents:
                node = node[part]
            node[leaf] = float(number)
        return document

    def tire_with(self, values, name=None):
        """
        Return the ``Tire`` of the document with ``{dotted key: number}`` set.

        Raises
        ------
        TireFileError
            A value out of the field's range (the message names the file and field).

        """
        document = self.document_with(values)
        if name is not None:
            document['name'] = name
        return tire_from_dict(document, source=str(self.path))
