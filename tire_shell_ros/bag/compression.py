"""
Chunk compression of MCAP files: zstd, lz4 or none, decompressed within a size limit.

A chunk record says how many bytes its records take uncompressed, and nothing in a file is
trusted to size an allocation: :func:`decompress` refuses a declared size over the limit
(``limits.MAX_CHUNK_BYTES`` unless raised) before anything is allocated, and never lets a codec
write past the declared size, so a 1 MB chunk that expands to gigabytes costs at most the
limit. zstandard ignores ``max_output_size`` when the frame header carries a content size, so
that header must agree with the chunk's; lz4 frames are read with ``max_length``.
"""

from tire_shell_ros.bag import limits
from tire_shell_ros.bag.errors import BagError, BagFormatError, BagLimitError
from tire_shell_ros.quoting import quote

# Chunk compressions a writer may choose ('none' is stored as the empty string).
COMPRESSIONS = ('zstd', 'lz4', 'none')


def compressor(compression, level=None):
    """
    Return (the chunk record's compression string, a compress function or None).

    Raises
    ------
    BagError
        For a compression not in :data:`COMPRESSIONS`.

    """
    if compression == 'zstd':
        import zstandard
        ctx = zstandard.ZstdCompressor(level=3 if level is None else level)
        return 'zstd', ctx.compress
    if compression == 'lz4':
        import lz4.frame

        def compress(data):
            return lz4.frame.compress(data, compression_level=0 if level is None else level)
        return 'lz4', compress
    if compression in ('none', '', None):
        return '', None
    raise BagError(f'unknown compression {compression!r}; choose one of {", ".join(COMPRESSIONS)}')


def decompress(compression, data, size, where, limit=limits.MAX_CHUNK_BYTES):
    """
    Decompress a chunk's records (``size`` bytes uncompressed), never past ``size``.

    The declared size is checked against ``limit`` before anything is allocated, and the codec
    is told to stop there: zstd's own frame header must agree with ``size`` (or say nothing,
    and then ``max_output_size`` bounds the output); lz4 is read with ``max_length``. A chunk
    that expands beyond what it declares is corrupt, not a reason to allocate more.

    Raises
    ------
    BagLimitError
        If ``size`` is over ``limit``.
    BagFormatError
        Naming ``where``, if the codec fails, is unknown, or the output is not ``size`` bytes.

    """
    if size > limit:
        raise BagLimitError(
            f'{where}: declares {size} bytes uncompressed, over the limit of {limit} bytes '
            '(a trusted bag with larger chunks is read with --max-chunk-bytes)')
    if compression == '':
        return bytes(data)
    try:
        if compression == 'zstd':
            import zstandard
            declared = zstandard.frame_content_size(data)
            if declared not in (-1, size):
                raise BagFormatError(f'{where}: its zstd frame declares {declared} bytes, the '
                                     f'chunk {size}')
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=max(size, 1))
        if compression == 'lz4':
            import lz4.frame
            decompressor = lz4.frame.LZ4FrameDecompressor()
            records = decompressor.decompress(data, max_length=size + 1)
            if len(records) > size or not decompressor.eof:
                raise BagFormatError(
                    f'{where}: lz4 frame ' + ('expands beyond' if len(records) > size
                                              else 'ends before')
                    + f' the {size} bytes the chunk declares')
            return records
    except BagFormatError:
        raise
    except Exception as exc:  # any codec failure is a corrupt chunk
        raise BagFormatError(f'{where}: cannot decompress {compression} chunk: {exc}') from None
    raise BagFormatError(f'{where}: unsupported chunk compression {quote(compression)}')
