"""
How an error text quotes what it refuses: a short, escaped prefix, never the whole value.

A 425-byte YAML alias bomb expands to megabytes; quoted whole, it made every /diagnostics
message 72 MB and the CLI print a 7 MB line. Every message that shows a user's value (a
parameter, a path, a YAML entry, a topic's bytes) passes it through :func:`quote`.
"""

from typing import Any

# At most this many characters of a value appear in a message.
QUOTE_LIMIT = 80
# At most this many characters of an error's own text (which may itself quote a value).
TEXT_LIMIT = 400


def quote(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """
    Return ``repr(value)`` cut to ``limit`` characters, escaped, with the full length if cut.

    ``repr`` escapes control characters and quotes strings, so the text is one line. Only a
    prefix of a long string or bytes value is converted, so quoting costs the same for a
    huge value as for a short one; containers are shown by type and size.
    """
    if isinstance(value, (str, bytes, bytearray)):
        text = repr(value[:limit + 1])
        if len(value) > limit:
            unit = 'characters' if isinstance(value, str) else 'bytes'
            return f'{text[:limit]}... ({len(value)} {unit})'
        return text
    if isinstance(value, (dict, list, tuple, set)):
        return f'<{type(value).__name__} of {len(value)} items>'
    text = repr(value)
    return text if len(text) <= limit else f'{text[:limit]}... ({len(text)} characters)'


# A path is shown as it is up to this many characters (Linux's PATH_MAX).
PATH_LIMIT = 4096


def quote_path(path: Any) -> str:
    """
    Return a file's path for a message: as it is when printable and short, else ``quote``-d.

    Messages start with the file they are about (``/data/tire.yaml: missing field ...``), so an
    ordinary path stays unquoted and whole; one with a newline or control character, or longer
    than any path the system opens, would break the one-line message and goes through
    :func:`quote`.
    """
    text = path if isinstance(path, str) else str(path)
    if len(text) <= PATH_LIMIT and text.isprintable():
        return text
    return quote(text)


def shorten(text: str, limit: int = TEXT_LIMIT) -> str:
    """Return ``text`` (an error's message) cut to ``limit`` characters, saying how long it was."""
    text = str(text)
    if len(text) <= limit:
        return text
    return f'{text[:limit]}... ({len(text)} characters)'
