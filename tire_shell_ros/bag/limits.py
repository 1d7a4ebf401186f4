"""
The limits a bag is read within: one place, so docs/reliability.md can list them.

A bag is a file anyone can hand the tools, so nothing in it is trusted to size an allocation:
a 1 MB chunk can declare (or expand to) gigabytes, a 400-byte YAML can expand to megabytes
through aliases. Each limit here is checked before the allocation it bounds; exceeding one
raises :class:`~tire_shell_ros.bag.errors.BagLimitError` (or, for YAML, a
:class:`~tire_shell_ros.bag.errors.BagFormatError`) naming the file, the byte and the limit.
"""

MIB = 1024 * 1024

# A chunk's uncompressed size [bytes]: a chunk declaring more is refused before it is
# decompressed, and decompression stops at the declared size (a chunk that expands beyond
# what it declares is corrupt). What this package writes is 1 MiB (BagWriter's chunk_size);
# rosbag2's MCAP default is 768 KiB. Reading one chunk holds at most about twice this much
# (the records and the messages cut from them). Raise it with ``max_chunk_bytes=`` /
# ``--max-chunk-bytes``.
MAX_CHUNK_BYTES = 256 * MIB

# metadata.yaml, and the rosbag2 metadata record inside a file [bytes]. A bag of 1000 topics
# split into 1000 files writes about 0.8 MB.
MAX_METADATA_BYTES = 16 * MIB

# Nesting depth of any YAML a bag holds (metadata.yaml, the in-file record, QoS profile text);
# rosbag2 writes 6 levels.
MAX_YAML_DEPTH = 32
