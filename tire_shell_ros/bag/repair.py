"""
Finish bags whose writer died (SIGKILL, power loss, disk full).

Such a file has complete chunks followed by, at most, a torn record, and no summary; the bag
folder has no ``metadata.yaml``. Repair reads each unfinished file as far as it goes, writes a
complete MCAP next to it (same topics, QoS, schemas, compression), then swaps it in with an
atomic rename, keeping the original as ``<file>.orig`` unless told not to, and finally writes
``metadata.yaml`` for the folder.

Repair writes, so it is strict about where (``bag.folder``): every file it repairs is one of
the folder's own (a ``metadata.yaml`` naming a file outside, or a link leaving the folder,
refuses the bag before anything is written); the new file is written in a fresh temporary
folder inside the bag folder and renamed over the old name; ``.orig`` and ``metadata.yaml``
are created new, never through a link planted at their names. A chunk over the size limit is
refused, not dropped (raise the limit to repair a trusted bag with larger chunks).
"""

import os
import pathlib
import shutil
import tempfile

from tire_shell_ros.bag import folder, limits, metadata as md
from tire_shell_ros.bag.errors import BagError, BagFormatError, BagLimitError, BagPathError
from tire_shell_ros.bag.mcap_format import FileScan
from tire_shell_ros.bag.reader import channel_topics, folder_files, resolve_bag_files
from tire_shell_ros.bag.writer import BagWriter


def _rewrite(scan, target, compression):
    """Copy every readable message of an unfinished file into a new finished file."""
    # A new folder of our own, so nothing planted at a fixed name (a link) is ever followed
    # or removed.
    try:
        tmp_dir = pathlib.Path(tempfile.mkdtemp(prefix=f'.{target.stem}.', suffix='.repair',
                                                dir=target.parent))
    except OSError as exc:
        raise BagError(f'{target.parent}: cannot create a folder to repair in: '
                       f'{exc.strerror or exc}') from None
    report = {'file': str(scan.path), 'problem': scan.problem, 'messages': 0,
              'lost_chunks': 0, 'topics': {}}
    try:
        writer = BagWriter(tmp_dir / 'bag', compression=compression, max_chunk_duration_ns=0)
    except BaseException:
        shutil.rmtree(tmp_dir, ignore_errors=True)
        raise
    try:
        channel_topic = {}
        for channel_id, info in sorted(channel_topics(scan).items()):
            if not info.msg_type:
                continue
            writer.add_topic(info.name, info.msg_type, qos=info.offered_qos_profiles or None,
                             schema_text=info.schema_text,
                             serialization_format=info.serialization_format or 'cdr')
            channel_topic[channel_id] = info.name
        wanted = set(channel_topic)
        for source in sorted(scan.sources, key=lambda s: s.start_ns):
            try:
                got = scan.extract(source, wanted)
            except BagLimitError:
                raise
            except BagFormatError:
                report['lost_chunks'] += 1
                continue
            if got is None:
                continue
            chans, times, pubs, datas = got
            for cid, log_time, pub_time, data in zip(chans.tolist(), times.tolist(),
                                                     pubs.tolist(), datas):
                topic = channel_topic[cid]
                writer.write(topic, data, log_time, pub_time)
                report['topics'][topic] = report['topics'].get(topic, 0) + 1
                report['messages'] += 1
        writer.finish()
        folder.fsync_file(writer.file_path)
    except BaseException:
        try:
            writer.finish()
        except BagError:
            pass              # the first error is the one to tell
        shutil.rmtree(tmp_dir, ignore_errors=True)
        raise
    return writer.file_path, tmp_dir, report


def _damaged_chunks(scan):
    """Count the chunks of a file that fail their CRC or do not decompress."""
    damaged = 0
    for source in scan.sources:
        try:
            scan.extract(source, set(scan.channels))
        except BagLimitError:
            raise
        except BagFormatError:
            damaged += 1
    return damaged


def _bag_files(path):
    """
    Return the ``.mcap`` files of a bag folder to repair, each checked to be its own.

    A ``metadata.yaml`` that lists the folder's files gives their order; one that cannot be
    read is repair's to rewrite, but one naming a file outside the folder refuses the bag.
    """
    files = folder_files(path)
    if not files:
        raise BagFormatError(f'{path}: no .mcap files to repair')
    try:
        listed, _info = resolve_bag_files(path)
    except BagPathError:
        raise
    except BagError:
        return files
    if set(listed) >= set(files):
        return listed
    return files


def repair_bag(path, *, keep_original=True, compression='zstd',
               max_chunk_bytes=limits.MAX_CHUNK_BYTES):
    """
    Finish every unfinished or damaged ``.mcap`` of a bag and (re)write its ``metadata.yaml``.

    Parameters
    ----------
    path : str or path-like
        Bag folder or single ``.mcap`` file.
    keep_original : bool
        Keep each replaced file as ``<name>.mcap.orig`` (default). Refuses to run if such a
        file already exists.
    compression : {'zstd', 'lz4', 'none'}
        Chunk compression of the rewritten files.
    max_chunk_bytes : int
        Refuse (not drop) a chunk declaring more uncompressed bytes (``limits``).

    Returns
    -------
    dict
        ``files`` (one report per rewritten file: problem, messages, topics, lost_chunks,
        original kept as), ``untouched`` (already finished files), ``metadata`` (path of the
        written ``metadata.yaml`` or None).

    Raises
    ------
    BagPathError
        If the bag names a file outside its folder (nothing is written then).
    BagLimitError
        If a chunk is over ``max_chunk_bytes``.
    BagError
        If the path is not a bag, or a ``.orig`` would be overwritten.

    """
    path = pathlib.Path(path)
    if path.is_dir():
        files = _bag_files(path)
    elif path.is_file():
        files = [path]
    else:
        raise BagFormatError(f'{path}: no such bag (neither a folder nor an .mcap file)')
    result = {'files': [], 'untouched': [], 'metadata': None}
    entries = []
    topics = {}
    for file_path in files:
        scan = FileScan(file_path, 0, max_chunk_bytes=max_chunk_bytes)
        try:
            # A finished file can still hold a chunk that fails its CRC: rewrite it too.
            damaged = _damaged_chunks(scan) if scan.finished else 0
            whole = scan.finished and not damaged
            if not whole:
                orig = file_path.with_name(file_path.name + '.orig')
                if keep_original and os.path.lexists(orig):
                    raise BagError(f'{orig} exists: move it away before repairing {file_path} '
                                   'again (it may be the only copy of the original data)')
                new_file, tmp_dir, report = _rewrite(scan, file_path, compression)
                if damaged:
                    report['problem'] = f'{damaged} chunk(s) fail their CRC or do not decode'
        finally:
            scan.close()
        if not whole:
            try:
                if keep_original:
                    _keep_original(file_path, orig)
                    report['original'] = str(orig)
                os.replace(new_file, file_path)  # atomic: the bag is whole at every instant
                folder.sync_folder(file_path.parent)
            except OSError as exc:
                raise BagError(f'{file_path}: cannot put the repaired file in place: '
                               f'{exc.strerror or exc}') from None
            finally:
                shutil.rmtree(tmp_dir, ignore_errors=True)
            result['files'].append(report)
        else:
            result['untouched'].append(str(file_path))
        scan = FileScan(file_path, 0, max_chunk_bytes=max_chunk_bytes)
        try:
            counts, start, end, total = scan.statistics or ({}, 0, 0, 0)
            entries.append({'path': file_path.name, 'start_ns': start, 'end_ns': end,
                            'message_count': total})
            for channel_id, info in channel_topics(scan).items():
                entry = topics.setdefault(info.name, {
                    'name': info.name, 'type': info.msg_type,
                    'serialization_format': info.serialization_format,
                    'offered_qos_profiles': info.offered_qos_profiles,
                    'type_description_hash': info.type_description_hash, 'message_count': 0})
                entry['message_count'] += int(counts.get(channel_id, 0))
        finally:
            scan.close()
    if path.is_dir():
        info = md.bag_metadata(files=entries, topics=list(topics.values()))
        try:
            result['metadata'] = str(md.write_metadata_yaml(path, info))
        except OSError as exc:
            raise BagError(f'{path / md.METADATA_FILE}: cannot write: '
                           f'{exc.strerror or exc}') from None
    return result


def _keep_original(file_path, orig):
    """Keep the original as ``orig``: a hard link to its inode, else a copy; both new files."""
    try:
        os.link(file_path, orig, follow_symlinks=False)
    except FileExistsError:
        raise BagError(f'{orig} exists: move it away before repairing {file_path}') from None
    except OSError:
        try:
            folder.copy_new(file_path, orig)
        except FileExistsError:
            raise BagError(f'{orig} exists: move it away before repairing {file_path}') \
                from None
