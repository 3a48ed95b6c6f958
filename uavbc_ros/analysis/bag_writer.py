"""A rosbag2 MCAP writer that commits a chunk to disk at every :meth:`ChunkedWriter.commit`.

``rosbags``' :class:`~rosbags.rosbag2.Writer` keeps the open MCAP chunk (up to 1 MiB) in
memory and writes the summary and ``metadata.yaml`` only on close, so a process killed
mid-recording leaves a file with no data, and a full disk raises in the middle of a record.
:class:`ChunkedWriter` uses the same record layout (rosbags' ``McapWriter``), but:

* the file is written only by :meth:`ChunkedWriter.commit` (the recorder calls it every
  ``chunk_period_s``): the open chunk is closed, the chunk and its message indexes are
  written with ``pwrite`` (to the page cache: no ``fsync``, which stalled the recorder's
  callbacks on a busy disk), so everything committed survives a SIGKILL as complete MCAP
  records (``uavbc bag repair`` rebuilds the summary from them);
* a failed write (ENOSPC, EIO, ...) cuts the file back to the end of the last committed
  chunk and restores the counts of that point, so the file always ends on a whole record;
* :meth:`ChunkedWriter.close` writes ``metadata.yaml`` and then the summary; when they do
  not fit on the disk, it drops committed chunks from the end until they do ("close with
  what fits"), and reports the messages dropped.
* ``metadata.yaml`` is also written at open and, after a topic was added, at the next
  commit (with the committed counts), so that the custom data and the type hashes survive
  a SIGKILL.  It is dumped with PyYAML's C dumper: ruamel (what rosbags uses) took long
  enough per dump that writing it from the recorder's callbacks as topics appeared held the
  executor for about 2 s at the start of a mission, and messages were dropped.

Only MCAP storage without compression is supported (the recorder's default).
"""

from __future__ import annotations

from collections import defaultdict
from contextlib import suppress
import dataclasses
import errno
from io import BytesIO
import os
from pathlib import Path
from typing import Any

from rosbags.interfaces import ConnectionExtRosbag2
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v8, dump_qos_v9
from rosbags.rosbag2.storage_mcap import McapWriter, PendingChunk
import yaml

_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)

#: errno values of "the disk is full" (the space or the quota).
NO_SPACE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})


class _FileSpool:
    """Bytes written to a file only on :meth:`commit`; ``tell`` is the file offset.

    rosbags' record writers only call ``write`` and ``tell``.  A failed commit truncates the
    file back to the last committed offset, so it never ends in a partial record.
    """

    def __init__(self, fd: int, offset: int):
        self.fd = fd
        self.committed = offset
        self.buffer = bytearray()

    def write(self, data: Any) -> int:
        self.buffer += data
        return len(data)

    def tell(self) -> int:
        return self.committed + len(self.buffer)

    def commit(self) -> None:
        if not self.buffer:
            return
        data = bytes(self.buffer)
        self.buffer.clear()
        pos = self.committed
        try:
            while pos < self.committed + len(data):
                written = os.pwrite(self.fd, data[pos - self.committed:], pos)
                if written <= 0:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                pos += written
        except OSError:
            with suppress(OSError):
                os.ftruncate(self.fd, self.committed)
            raise
        self.committed = pos

    def truncate(self, offset: int) -> None:
        self.buffer.clear()
        os.ftruncate(self.fd, offset)
        self.committed = offset

    def close(self) -> None:
        self.commit()
        os.close(self.fd)

    def abandon(self) -> None:
        self.buffer.clear()
        with suppress(OSError):
            os.close(self.fd)


class ChunkedMcapWriter(McapWriter):
    """rosbags' MCAP storage writer, with the file written only at commits."""

    def __init__(self, path: Path, compression: Any):
        super().__init__(path, compression)
        self.bio.flush()                        # magic and header record
        offset = self.bio.tell()
        fd = os.open(self.path, os.O_WRONLY)
        self.bio.close()
        self.bio = _FileSpool(fd, offset)

    def commit(self) -> None:
        """Close the open chunk (if it holds messages) and write it; raises OSError."""
        if self.chunk.msgs:
            self.close_chunk()
        self.bio.commit()

    def state(self) -> tuple:
        """Return what was committed: file offset, chunk count, statistics."""
        return (self.bio.committed, len(self.chunks), dict(self.channel_stats),
                self.message_start_time, self.message_end_time)

    def restore(self, state: tuple) -> None:
        """Go back to ``state``; the open chunk is dropped (its messages are lost).

        Every connection stays in the summary, also one whose channel record was in a
        dropped chunk.
        """
        offset, chunks, stats, start, end = state
        self.bio.truncate(offset)
        del self.chunks[chunks:]
        self.channel_stats = dict(stats)
        self.message_start_time, self.message_end_time = start, end
        self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))


@dataclasses.dataclass
class _Mark:
    storage: tuple
    counts: dict[int, int]
    min_timestamp: int
    max_timestamp: int


class ChunkedWriter(Writer):
    """rosbags' rosbag2 Writer (MCAP, version 8 or 9) that commits chunks on request.

    Use :meth:`commit` periodically; on an ``OSError`` the writer is back at its last
    committed state and can still be closed.  ``dropped_on_close`` counts the committed
    messages that :meth:`close` had to drop for the summary to fit.
    """

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: ChunkedMcapWriter}

    def __init__(self, path: Path | str, *, version: int = 9):
        super().__init__(path, version=version, storage_plugin=StoragePlugin.MCAP)
        self._marks: list[_Mark] = []
        self._metadata_stale = False
        self.dropped_on_close = 0

    @property
    def committed_count(self) -> int:
        """Messages written to the file so far (committed)."""
        return sum(self._marks[-1].counts.values()) if self._marks else 0

    def open(self) -> None:  # noqa: A003 - rosbags' Writer API
        """Create the bag directory, the MCAP file and a first ``metadata.yaml``."""
        super().open()
        self._marks.append(self._mark())
        try:
            self._write_metadata()
        except OSError:
            self.storage.bio.abandon()
            self.storage = None
            raise

    def add_connection(self, *args: Any, **kwargs: Any):
        """Add a connection (see rosbags); ``metadata.yaml`` follows at the next commit."""
        connection = super().add_connection(*args, **kwargs)
        self._marks[-1].counts.setdefault(connection.id, 0)
        self._metadata_stale = True
        return connection

    def commit(self) -> None:
        """Write the open chunk to the file and sync it; raises OSError (rolled back)."""
        try:
            self.storage.commit()
        except OSError:
            self._restore(self._marks[-1])
            raise
        self._marks.append(self._mark())
        if self._metadata_stale:
            self._write_metadata(self._marks[-1])
            self._metadata_stale = False

    def close(self) -> None:
        """Commit, then write ``metadata.yaml`` and the MCAP summary with what fits."""
        assert self.storage is not None
        storage = self.storage
        with suppress(OSError):          # a failed last chunk is lost, the rest is kept
            self.commit()
        while True:
            mark = self._marks[-1]
            try:
                self._write_metadata(mark)
                storage.close(self.version, self._metadata_text(mark, inner=True))
                break
            except OSError as err:
                if err.errno not in NO_SPACE_ERRNOS or len(self._marks) == 1:
                    storage.bio.abandon()
                    self.storage = None
                    raise
                self._marks.pop()
                self.dropped_on_close += (sum(mark.counts.values())
                                          - sum(self._marks[-1].counts.values()))
                self._restore(self._marks[-1])
        self.storage = None

    # --- internals ------------------------------------------------------------------------
    def _mark(self) -> _Mark:
        return _Mark(self.storage.state(), dict(self.counts), self.min_timestamp,
                     self.max_timestamp)

    def _restore(self, mark: _Mark) -> None:
        self.storage.restore(mark.storage)
        self.counts = {cid: mark.counts.get(cid, 0) for cid in self.counts}
        self.min_timestamp, self.max_timestamp = mark.min_timestamp, mark.max_timestamp

    def _metadata(self, mark: _Mark) -> dict[str, Any]:
        """Return the ``rosbag2_bagfile_information`` mapping (as rosbags writes) of ``mark``."""
        dump_qos = dump_qos_v9 if self.version >= 9 else dump_qos_v8
        count = sum(mark.counts.values())
        start = mark.min_timestamp if count else 2**63 - 1
        duration = max(0, mark.max_timestamp - mark.min_timestamp) if count else 0
        name = self.storage.path.name
        return {
            'version': self.version,
            'storage_identifier': 'mcap',
            'relative_file_paths': [name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': x.topic, 'type': x.msgtype,
                    'serialization_format': x.ext.serialization_format,
                    'offered_qos_profiles': dump_qos(x.ext.offered_qos_profiles),
                    'type_description_hash': x.digest},
                 'message_count': mark.counts.get(x.id, 0)}
                for x in self.connections if isinstance(x.ext, ConnectionExtRosbag2)],
            'compression_format': '',
            'compression_mode': '',
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': count}],
            'custom_data': self.custom_data or None,
            'ros_distro': 'rosbags',
        }

    def _metadata_text(self, mark: _Mark, *, inner: bool = False) -> str:
        info = self._metadata(mark)
        text = yaml.dump(info if inner else {'rosbag2_bagfile_information': info},
                         Dumper=_DUMPER, default_flow_style=False)
        return text.strip() if inner else text

    def _write_metadata(self, mark: _Mark | None = None) -> None:
        text = self._metadata_text(mark or self._marks[-1])
        tmp = self.metapath.with_suffix('.yaml.tmp')
        try:
            tmp.write_text(text, 'utf8')
            tmp.replace(self.metapath)
        except OSError:
            with suppress(OSError):
                tmp.unlink()
            raise
