"""
Recording glue: the node's inputs and outputs into an MCAP bag (``bag.BagWriter``).

An existing bag folder is never overwritten: ``unique_bag_path`` adds a ``_<UTC time>`` suffix
(and ``_2``, ``_3``... if that exists too). A failed write (disk full: ``BagError``) stops the
recording, not the node: ``error`` says why and the node reports it in its diagnostics.
"""

import datetime
import pathlib

from tire_shell_ros.bag import BagError, BagWriter


def _utc_suffix():
    return datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')


def default_bag_name(namespace):
    """Return ``tire_shell_<namespace>_<UTC time>`` (``tire_shell_<UTC time>`` at the root)."""
    label = namespace.strip('/').replace('/', '_')
    return f'tire_shell_{label}_{_utc_suffix()}' if label else f'tire_shell_{_utc_suffix()}'


def unique_bag_path(requested, namespace=''):
    """
    Return a bag folder path that does not exist yet.

    Parameters
    ----------
    requested : str
        ``record_path``; empty gives ``default_bag_name(namespace)`` in the working directory.
    namespace : str
        The node's namespace, for the default name.

    """
    path = pathlib.Path(requested).expanduser() if requested else pathlib.Path(
        default_bag_name(namespace))
    if not path.exists():
        return path
    base = path.with_name(f'{path.name}_{_utc_suffix()}')
    candidate, index = base, 2
    while candidate.exists():
        candidate = base.with_name(f'{base.name}_{index}')
        index += 1
    return candidate


class Recorder:
    """
    Write serialized messages of any topic to one bag; topics register on first use.

    Parameters
    ----------
    path : pathlib.Path
        A bag folder that does not exist (see ``unique_bag_path``).

    Raises
    ------
    BagError
        If the bag cannot be created.

    """

    def __init__(self, path):
        self.path = pathlib.Path(path)
        self._writer = BagWriter(self.path, compression='zstd',
                                 max_chunk_duration_ns=1_000_000_000, overwrite=False,
                                 custom_data={'writer': 'tire_shell_node'})
        self._topics = set()
        self.error = None
        self.count = 0

    @property
    def active(self):
        """Tell whether messages are still being written."""
        return self._writer is not None and self.error is None

    def write_serialized(self, topic, type_name, data, log_time_ns):
        """
        Append CDR bytes ``data`` of type ``type_name`` on ``topic``; never raises.

        What the node received or published, byte for byte (it works on CDR bytes only).
        """
        if not self.active:
            return
        try:
            if topic not in self._topics:
                self._writer.add_topic(topic, type_name)
                self._topics.add(topic)
            self._writer.write(topic, data, log_time_ns=int(log_time_ns))
            self.count += 1
        except (BagError, OSError) as exc:
            self.error = f'{exc}'
            self._finish_quietly()

    def _finish_quietly(self):
        writer, self._writer = self._writer, None
        if writer is None:
            return
        try:
            writer.finish()
        except (BagError, OSError) as exc:
            if self.error is None:
                self.error = f'{exc}'

    def close(self):
        """Finish the bag (idempotent); returns the error text if closing failed, else None."""
        self._finish_quietly()
        return self.error
