"""
Read a YAML file that someone else wrote: size, aliases, nesting and entries bounded.

A YAML file is data, so a hostile one must cost no more than its size. Plain ``safe_load``
trusts it three ways: it reads the whole file (a 2 GB sparse tire file took 3.7 GB), it
expands aliases (a 425-byte "billion laughs" file is a gigabyte once anything walks it) and it
recurses once per nesting level (a deeply nested file ends in ``RecursionError``).
:func:`load_bounded_yaml` reads at most ``limit_bytes + 1`` bytes of a regular file, refuses
anchors and aliases as the parser meets them (before anything is expanded), and refuses
nesting deeper than ``max_depth`` or more than ``max_nodes`` entries. The safe loader's tags
only: a YAML file never names code to run.
"""

import os
import stat

import yaml

from tire_shell_ros.quoting import quote

# Nesting and size limits of the files the package reads; tire files use them as they are.
MAX_DEPTH = 32
MAX_NODES = 10_000
# How much of a parser message (which may carry the file's text) a refusal shows.
PROBLEM_LIMIT = 160


class YamlRefused(ValueError):
    """A YAML file refused: the message says why (the caller names the file)."""


class _BoundedLoader(yaml.SafeLoader):
    """``SafeLoader`` that refuses anchors, aliases, deep nesting and too many nodes."""

    def __init__(self, stream, max_depth, max_nodes):
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0
        self._max_depth = max_depth
        self._max_nodes = max_nodes

    def compose_node(self, parent, index):
        """Check each node before the composer builds it (its recursion is the depth)."""
        event = self.peek_event()
        where = _where(event.start_mark)
        if event.anchor is not None:
            kind = 'alias' if isinstance(event, yaml.AliasEvent) else 'anchor'
            raise YamlRefused(f'YAML anchors and aliases are not allowed ({kind} '
                              f'{quote(event.anchor, limit=40)}{where})')
        self._nodes += 1
        if self._nodes > self._max_nodes:
            raise YamlRefused(f'more than {self._max_nodes} YAML entries (entry{where})')
        self._depth += 1
        try:
            if self._depth > self._max_depth:
                raise YamlRefused(f'YAML nested deeper than {self._max_depth} levels '
                                  f'(entry{where})')
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _where(mark):
    if mark is None:
        return ''
    return f' at line {mark.line + 1}, column {mark.column + 1}'


def _problem(exc):
    """One line for a PyYAML error: its problem, quoted (it may hold the file's text), and mark."""
    problem = getattr(exc, 'problem', None) or getattr(exc, 'reason', None) or str(exc)
    text = quote(' '.join(str(problem).split()), limit=PROBLEM_LIMIT)
    position = getattr(exc, 'position', None)   # a ReaderError: bad bytes or encoding
    if position is not None:
        return f'{text} at byte {position}'
    return text + _where(getattr(exc, 'problem_mark', None))


def read_bounded(path, limit_bytes):
    """
    Return the bytes of the regular file ``path``, refusing one larger than ``limit_bytes``.

    The size is checked on the open file before reading, and at most ``limit_bytes + 1`` bytes
    are read, so a file that grows (or lies about its size, as in /proc) is caught too. The
    open does not block on a FIFO.

    Raises
    ------
    YamlRefused
        Not a regular file, too large, or unreadable (the reason, without the path).

    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, 'O_CLOEXEC', 0))
    except (OSError, ValueError) as exc:
        raise YamlRefused(f'cannot open: {getattr(exc, "strerror", None) or exc}') from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):   # checked on the descriptor: fdopen refuses a folder
            os.close(fd)
            raise YamlRefused('not a regular file')
    except OSError as exc:
        os.close(fd)
        raise YamlRefused(f'cannot read: {exc.strerror or exc}') from None
    with os.fdopen(fd, 'rb') as handle:
        if info.st_size > limit_bytes:
            raise YamlRefused(f'{info.st_size} bytes, more than the {limit_bytes}-byte limit')
        try:
            data = handle.read(limit_bytes + 1)
        except OSError as exc:
            raise YamlRefused(f'cannot read: {exc.strerror or exc}') from None
    if len(data) > limit_bytes:
        raise YamlRefused(f'more than the {limit_bytes}-byte limit')
    return data


def load_bounded_yaml(path, *, limit_bytes, max_depth=MAX_DEPTH, max_nodes=MAX_NODES):
    """
    Read and parse one YAML document from ``path`` within the limits.

    Parameters
    ----------
    path : str or os.PathLike
        A regular file.
    limit_bytes : int
        Largest file accepted [bytes].
    max_depth : int
        Deepest nesting accepted (the top-level value is level 1).
    max_nodes : int
        Most YAML nodes (mapping keys, values and sequence items each count) accepted.

    Returns
    -------
    object
        The document as ``yaml.safe_load`` gives it (None for an empty file).

    Raises
    ------
    YamlRefused
        Any problem, in one line that says what (the caller adds the file's name).

    """
    return parse_bounded_yaml(read_bounded(path, limit_bytes), max_depth=max_depth,
                              max_nodes=max_nodes)


def parse_bounded_yaml(data, *, max_depth=MAX_DEPTH, max_nodes=MAX_NODES):
    """
    Parse one YAML document from ``data`` (bytes or str, already size-checked) within limits.

    The parsing half of :func:`load_bounded_yaml`, for YAML that comes inside another file
    (a bag's in-file metadata record, its channels' QoS profile text).

    Raises
    ------
    YamlRefused
        Any problem, in one line that says what.

    """
    loader = None
    try:
        # The reader decodes (and checks) the first bytes as it is made: inside the try.
        loader = _BoundedLoader(data, max_depth, max_nodes)
        return loader.get_single_data()
    except YamlRefused:
        raise
    except yaml.YAMLError as exc:
        raise YamlRefused(f'not valid YAML: {_problem(exc)}') from None
    except (ValueError, OverflowError) as exc:
        # Scalars the safe constructor cannot make (a 5000-digit int, a 13th month).
        raise YamlRefused(f'not valid YAML: {quote(str(exc), limit=PROBLEM_LIMIT)}') from None
    finally:
        if loader is not None:
            loader.dispose()
