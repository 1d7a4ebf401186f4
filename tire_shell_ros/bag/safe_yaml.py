"""
YAML from files anyone can hand the tools: no aliases, bounded nesting and size.

``yaml.safe_load`` constructs no objects, but still expands aliases (a 400-byte "billion
laughs" document becomes megabytes of nested lists), recurses once per nesting level (a
deeply nested document ends in ``RecursionError``) and raises ``ValueError`` on some scalars
(``2001-13-45``, an integer of 5000 digits). :func:`load` refuses an alias at the event that
names it, stops at ``max_depth`` before any recursion limit, refuses text over ``max_bytes``
before parsing it, and turns every failure into one :class:`UnsafeYamlError` whose text
quotes at most a short prefix (``quoting.quote``). Anchors alone are harmless and allowed;
nothing a rosbag2 metadata file or a QoS profile holds needs an alias.
"""

from typing import Any

import yaml

from tire_shell_ros.bag import limits
from tire_shell_ros.quoting import quote


class UnsafeYamlError(ValueError):
    """The text is not YAML, or exceeds what :func:`load` accepts; the text says which."""


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that refuses aliases and nesting deeper than ``max_depth``."""

    max_depth = limits.MAX_YAML_DEPTH

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None, None, f'alias *{quote(event.anchor)} refused (aliases are not allowed)',
                event.start_mark)
        self._depth += 1
        if self._depth > self.max_depth:
            raise yaml.composer.ComposerError(
                None, None, f'nested deeper than {self.max_depth} levels',
                self.peek_event().start_mark)
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def load(text: str | bytes, *, max_bytes: int = limits.MAX_METADATA_BYTES,
         max_depth: int = limits.MAX_YAML_DEPTH) -> Any:
    """
    Parse one YAML document, refusing aliases, deep nesting and oversized text.

    Parameters
    ----------
    text : str or bytes
        The document (bytes are decoded as UTF-8).
    max_bytes : int
        Longest text accepted [bytes of UTF-8, or characters of a str].
    max_depth : int
        Deepest nesting of collections accepted.

    Raises
    ------
    UnsafeYamlError
        If the text is over ``max_bytes``, not YAML, holds an alias, is nested deeper than
        ``max_depth``, or a scalar cannot be constructed.

    """
    if len(text) > max_bytes:
        raise UnsafeYamlError(f'{len(text)} bytes, more than the limit of {max_bytes}')
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode('utf-8')
        except UnicodeDecodeError as exc:
            raise UnsafeYamlError(f'not UTF-8 text ({exc.reason} at byte {exc.start})') from None
    loader = type('_Loader', (_BoundedLoader,), {'max_depth': max_depth})(text)
    try:
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        raise UnsafeYamlError(_one_line(exc)) from None
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:
        # Raised by scalar constructors (dates, huge integers), not wrapped by PyYAML.
        raise UnsafeYamlError(f'a value cannot be read: {quote(str(exc))}') from None
    finally:
        loader.dispose()


def _one_line(exc: yaml.YAMLError) -> str:
    """Describe a YAML error in one line: what and where, without the quoted source."""
    problem = getattr(exc, 'problem', None) or getattr(exc, 'context', None)
    mark = getattr(exc, 'problem_mark', None) or getattr(exc, 'context_mark', None)
    text = str(problem) if problem else quote(str(exc))
    if mark is not None:
        text += f' (line {mark.line + 1}, column {mark.column + 1})'
    return text
