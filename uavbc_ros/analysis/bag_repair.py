"""Rebuild a rosbag2 MCAP bag from what its storage file holds (``uavbc bag repair``).

A recording cut short (the recorder SIGKILLed, the machine losing power) leaves an MCAP
file that ends inside a record and has no summary or footer, and a ``metadata.yaml`` that
is missing or out of date; neither rosbags nor rosbag2 can open it.  Like ``ros2 bag
reindex``, :func:`repair_bag` reads the data section record by record from the start,
keeps every complete schema, channel and message record (chunks are decompressed and
their records read; a chunk that does not decode is skipped and counted), stops at the
first incomplete record, and writes the bag again with rosbags' writer: a complete MCAP
file (summary, chunk and message indexes, statistics, the embedded ``rosbag2`` metadata
record, footer) and a new ``metadata.yaml`` with the true counts.  Message bytes and
timestamps are copied unchanged.

Kept from the old bag when they can be read: ``custom_data`` (from ``metadata.yaml``, else
from the file's ``rosbag2`` metadata record) and each topic's ``type_description_hash``
(else the hash of the Jazzy type, else the hash of the schema's own definition); the
offered QoS profiles come from the channel records.  The repaired file replaces the old
one only once it is complete (the old one stays when the repair fails).
"""

from __future__ import annotations

from contextlib import suppress
import dataclasses
from pathlib import Path
import shutil
import struct
from typing import Any, BinaryIO, Iterator

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import decompress
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

from ..core.errors import RepairError  # noqa: F401  (defined there, re-exported)

MAGIC = b'\x89MCAP0\r\n'
#: Largest metadata.yaml read for its custom data and type hashes.
MAX_METADATA_BYTES = 4 * 2**20
#: Directory (inside the bag) in which the repaired bag is written before it replaces it.
WORK_DIR = '.uavbc_repair'

_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x02, 0x03, 0x04, 0x05, 0x06
_OP_METADATA, _OP_DATA_END = 0x0C, 0x0F


@dataclasses.dataclass
class RepairReport:
    """What :func:`repair_bag` recovered."""

    bag: Path
    storage_file: Path
    message_count: int = 0
    topic_counts: dict[str, int] = dataclasses.field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    dropped_tail_bytes: int = 0
    skipped_chunks: int = 0
    orphan_messages: int = 0
    had_summary: bool = False
    custom_data_source: str = 'none'


class _Record:
    __slots__ = ('op', 'body')

    def __init__(self, op: int, body: bytes):
        self.op, self.body = op, body


class _Cursor:
    """Little-endian reader over one record body; raises RepairError past the end."""

    def __init__(self, data: bytes):
        self.data, self.pos = data, 0

    def take(self, size: int) -> bytes:
        if size < 0 or self.pos + size > len(self.data):
            raise RepairError('record field runs past the end of its record')
        out = self.data[self.pos:self.pos + size]
        self.pos += size
        return out

    def u16(self) -> int:
        return struct.unpack('<H', self.take(2))[0]

    def u32(self) -> int:
        return struct.unpack('<I', self.take(4))[0]

    def u64(self) -> int:
        return struct.unpack('<Q', self.take(8))[0]

    def string(self) -> str:
        return self.take(self.u32()).decode('utf8')

    def string_map(self) -> dict[str, str]:
        inner = _Cursor(self.take(self.u32()))
        out = {}
        while inner.pos < len(inner.data):
            key = inner.string()
            out[key] = inner.string()
        return out

    def rest(self) -> bytes:
        return self.take(len(self.data) - self.pos)


def _records(data: bytes) -> Iterator[_Record]:
    """Yield the records of a decoded chunk; RepairError on a record cut inside it."""
    pos = 0
    while pos < len(data):
        if pos + 9 > len(data):
            raise RepairError('chunk ends inside a record header')
        size = struct.unpack_from('<Q', data, pos + 1)[0]
        if pos + 9 + size > len(data):
            raise RepairError('chunk ends inside a record')
        yield _Record(data[pos], data[pos + 9:pos + 9 + size])
        pos += 9 + size


class _Scanner:
    """The complete records of an MCAP file's data section, in file order."""

    def __init__(self, stream: BinaryIO, size: int, report: RepairReport):
        self.stream, self.size, self.report = stream, size, report
        self.embedded_metadata: dict[str, str] | None = None

    def __iter__(self) -> Iterator[_Record]:
        stream = self.stream
        if stream.read(8) != MAGIC:
            raise RepairError('{} is not an MCAP file (no MCAP magic at its start)'.format(
                self.report.storage_file))
        pos = 8
        while True:
            head = stream.read(9)
            if len(head) < 9:
                self.report.dropped_tail_bytes = self.size - pos
                return
            op = head[0]
            size = struct.unpack('<Q', head[1:])[0]
            if pos + 9 + size > self.size:
                self.report.dropped_tail_bytes = self.size - pos
                return
            body = stream.read(size)
            pos += 9 + size
            if op in (_OP_DATA_END, _OP_FOOTER):
                self.report.had_summary = True
                return
            if op == _OP_CHUNK:
                records = self._chunk(body)
                if records is None:
                    self.report.skipped_chunks += 1
                    continue
                yield from records
            elif op == _OP_METADATA:
                self._metadata(body)
            elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                yield _Record(op, body)

    @staticmethod
    def _chunk(body: bytes) -> list[_Record] | None:
        try:
            cur = _Cursor(body)
            cur.u64()
            cur.u64()
            uncompressed_size = cur.u64()
            crc = cur.u32()
            compression = cur.string()
            data = cur.take(cur.u64())
            raw = decompress(data, compression, uncompressed_size, crc)
            return [r for r in _records(raw) if r.op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE)]
        except Exception:   # noqa: BLE001 - any undecodable chunk is skipped and counted
            return None

    def _metadata(self, body: bytes) -> None:
        with suppress(Exception):
            cur = _Cursor(body)
            if cur.string() == 'rosbag2':
                self.embedded_metadata = cur.string_map()


def _old_metadata(bag: Path) -> dict[str, Any] | None:
    """Return the bag's old ``rosbag2_bagfile_information`` (None when unreadable)."""
    path = bag / 'metadata.yaml'
    try:
        if not path.is_file() or path.stat().st_size > MAX_METADATA_BYTES:
            return None
        data = yaml.safe_load(path.read_text('utf8'))
        info = data['rosbag2_bagfile_information']
        return info if isinstance(info, dict) else None
    except Exception:   # noqa: BLE001 - a broken metadata.yaml is what repair replaces
        return None


def _storage_file(bag: Path, old: dict[str, Any] | None) -> Path:
    if old is not None:
        names = old.get('relative_file_paths')
        if isinstance(names, list) and len(names) == 1 and isinstance(names[0], str):
            candidate = bag / Path(names[0]).name
            if candidate.suffix == '.mcap' and candidate.is_file():
                return candidate
    files = sorted(p for p in bag.glob('*.mcap') if p.is_file())
    if len(files) == 1:
        return files[0]
    if not files:
        if any(bag.glob('*.db3')):
            raise RepairError('bag {} has sqlite3 storage; only MCAP bags can be repaired'
                              .format(bag))
        raise RepairError('bag {} holds no .mcap storage file'.format(bag))
    raise RepairError('bag {} holds {} .mcap files ({}); repair expects one'.format(
        bag, len(files), ', '.join(p.name for p in files[:5])))


def _custom_data(old: dict[str, Any] | None, embedded: dict[str, str] | None,
                 report: RepairReport) -> dict[str, str]:
    sources = [('metadata.yaml', old)]
    if embedded is not None:
        with suppress(Exception):
            sources.append(('the MCAP rosbag2 metadata record',
                            yaml.safe_load(embedded.get('serialized_metadata', ''))))
    for name, info in sources:
        custom = info.get('custom_data') if isinstance(info, dict) else None
        if isinstance(custom, dict) and all(isinstance(k, str) and isinstance(v, str)
                                            for k, v in custom.items()):
            report.custom_data_source = name
            return custom
    return {}


def _old_hashes(old: dict[str, Any] | None) -> dict[tuple[str, str], str]:
    out = {}
    with suppress(Exception):
        for item in (old or {}).get('topics_with_message_count') or []:
            meta = item['topic_metadata']
            digest = meta.get('type_description_hash')
            if isinstance(digest, str) and digest.startswith('RIHS01_'):
                out[(str(meta['name']), str(meta['type']))] = digest
    return out


class _Connections:
    """Channels of the old file -> connections of the new writer."""

    def __init__(self, writer: Writer, hashes: dict[tuple[str, str], str]):
        self.writer = writer
        self.hashes = hashes
        self.schemas: dict[int, tuple[str, str, str]] = {}
        self.by_channel: dict[int, Any] = {}
        self._jazzy = get_typestore(Stores.ROS2_JAZZY)

    def schema(self, body: bytes) -> None:
        cur = _Cursor(body)
        sid = cur.u16()
        name, encoding = cur.string(), cur.string()
        self.schemas[sid] = (name, encoding, cur.take(cur.u32()).decode('utf8'))

    def channel(self, body: bytes) -> None:
        cur = _Cursor(body)
        cid, sid = cur.u16(), cur.u16()
        topic, encoding = cur.string(), cur.string()
        metadata = cur.string_map()
        if cid in self.by_channel:
            return
        msgtype, _enc, msgdef = self.schemas.get(sid, ('', '', ''))
        if not msgtype:
            raise RepairError('channel {} ({}) refers to schema {}, which the file does not '
                              'define'.format(cid, topic, sid))
        qos = parse_qos(metadata.get('offered_qos_profiles', ''))
        digest = self._digest(topic, msgtype, msgdef)
        for conn in self.writer.connections:
            if (conn.topic, conn.msgtype) == (topic, msgtype) and conn.digest == digest:
                self.by_channel[cid] = conn
                return
        self.by_channel[cid] = self.writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=digest, serialization_format=encoding,
            offered_qos_profiles=qos)

    def _digest(self, topic: str, msgtype: str, msgdef: str) -> str:
        known = self.hashes.get((topic, msgtype))
        if known:
            return known
        with suppress(Exception):
            return self._jazzy.hash_rihs01(msgtype)
        try:
            store = get_typestore(Stores.EMPTY)
            store.register(get_types_from_msg(msgdef, msgtype))
            return store.hash_rihs01(msgtype)
        except Exception as err:   # noqa: BLE001 - one line for any parse failure
            raise RepairError('cannot compute the type hash of {} ({}) from its schema: {}'
                              .format(msgtype, topic, err)) from None


def repair_bag(path: str | Path) -> RepairReport:
    """Rebuild the MCAP summary and ``metadata.yaml`` of bag ``path``; see the module doc."""
    bag = Path(path)
    if not bag.exists():
        raise RepairError('bag {} does not exist'.format(bag))
    if not bag.is_dir():
        raise RepairError('bag {} is not a directory (give the rosbag2 bag directory)'.format(
            bag))
    old = _old_metadata(bag)
    storage = _storage_file(bag, old)
    size = storage.stat().st_size
    if size == 0:
        raise RepairError('{} is empty: nothing was written to it, nothing to recover'.format(
            storage))
    report = RepairReport(bag=bag, storage_file=storage)
    version = old.get('version') if old is not None else None
    version = version if version in (8, 9) else 9
    work = bag / WORK_DIR
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    out_dir = work / storage.stem          # rosbags names the file after its directory
    writer = Writer(out_dir, version=version, storage_plugin=StoragePlugin.MCAP)
    try:
        writer.open()
        conns = _Connections(writer, _old_hashes(old))
        with storage.open('rb') as stream:
            scanner = _Scanner(stream, size, report)
            for record in scanner:
                _copy(record, conns, writer, report)
        for key, value in _custom_data(old, scanner.embedded_metadata, report).items():
            writer.set_custom_data(key, value)
        writer.close()
        (out_dir / storage.name).replace(storage)
        (out_dir / 'metadata.yaml').replace(bag / 'metadata.yaml')
    except RepairError:
        writer.abort()
        raise
    except OSError as err:
        writer.abort()
        raise RepairError('cannot write the repaired bag {}: {}'.format(
            bag, err.strerror or err)) from None
    finally:
        shutil.rmtree(work, ignore_errors=True)
        with suppress(OSError):
            (bag / 'metadata.yaml.tmp').unlink()
    return report


def _copy(record: _Record, conns: _Connections, writer: Writer, report: RepairReport) -> None:
    if record.op == _OP_SCHEMA:
        conns.schema(record.body)
    elif record.op == _OP_CHANNEL:
        conns.channel(record.body)
    else:
        cur = _Cursor(record.body)
        cid = cur.u16()
        cur.u32()
        log_time = cur.u64()
        cur.u64()
        conn = conns.by_channel.get(cid)
        if conn is None:
            report.orphan_messages += 1
            return
        writer.write(conn, log_time, cur.rest())
        report.message_count += 1
        report.topic_counts[conn.topic] = report.topic_counts.get(conn.topic, 0) + 1
        if report.start_ns is None:
            report.start_ns = report.end_ns = log_time
        report.start_ns = min(report.start_ns, log_time)
        report.end_ns = max(report.end_ns, log_time)


__all__ = ['repair_bag', 'RepairError', 'RepairReport']
