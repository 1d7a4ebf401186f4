"""
The limits a bag is read within: one place, so docs/reliability.md can list them.

A bag is a file anyone can hand the tools, so nothing in it is trusted to size an allocation:
a 1 MB chunk can declare (or expand to) gigabytes, a 400-byte YAML can expand to megabytes
through aliases. Each limit here is checked before the allocation it bounds; exceeding one
raises :class:`~tire_shell_ros.bag.errors.BagLimitError` (a chunk: naming the file, the byte
and the limit) or a :class:`~tire_shell_ros.bag.errors.BagFormatError` (YAML: naming the
file and what is over).
"""

MIB = 1024 * 1024

# A chunk's uncompressed size [bytes]: a chunk declaring more is refused before it is
# decompressed, and decompression stops at the declared size (a chunk that expands beyond
# what it declares is corrupt). What this package writes is 1 MiB (BagWriter's chunk_size);
# rosbag2's MCAP default is 768 KiB. Reading one chunk holds at most about twice this much
# (the records and the messages cut from them). Raise it with ``max_chunk_bytes=`` /
# ``--max-chunk-bytes``.
MAX_CHUNK_BYTES = 256 * MIB

# metadata.yaml, the rosbag2 metadata record inside a file, a channel's QoS text [bytes], and
# their YAML entries (each key, value and list item). Every entry costs PyYAML a node object,
# so the entries bound a parse: about 70 MB and 2 s at the limit, measured. A topic takes about
# 40 entries and 600 bytes, a file 10 entries: 1000 topics in 1000 files is 50 000 entries.
# Anchors, aliases and nesting deeper than bounded_yaml.MAX_DEPTH (32; rosbag2 writes 6) are
# refused (bounded_yaml, the tire files' reader too).
MAX_METADATA_BYTES = 4 * MIB
MAX_METADATA_NODES = 100_000
