"""Reading rosbag2 bags with ``rosbags`` (no ROS runtime), with one-line errors.

Every failure to read a bag (missing path, not a bag, truncated or corrupt storage file,
unreadable metadata, undecodable message) is raised as :class:`BagError` with a message that
names the bag and says what is wrong, so the command-line tools can print one line and exit
with status 2.

QoS helpers convert between the contract's :class:`~uavbc_ros.analysis.topics.QosSpec`,
``rosbags.interfaces.Qos`` (what rosbag2 stores in ``offered_qos_profiles``) and plain
dicts in the rosbag2 metadata version 9 form (``{'history': 'keep_last', 'depth': 1,
'reliability': 'reliable', 'durability': 'transient_local', 'deadline': {'sec': ...,
'nsec': ...}, ...}``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
from pathlib import Path
from typing import Any, Iterable, Iterator

from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

from .interface_types import register_uavbc_types
from .topics import QosSpec
from ..core.errors import BagError  # noqa: F401  (defined there, re-exported)

#: Errors raised while rosbags reads a bag.  A hostile file can fail in any library below
#: rosbags, each with its own exception class: ReaderError (metadata, MCAP records),
#: SerdeError (CDR: string or sequence lengths beyond the message, encapsulation 7),
#: ZstdError (a plain file whose metadata claims zstd), struct.error, KeyError,
#: TypeError, MemoryError, ...  So every Exception raised inside the reader is a damaged
#: bag, reported as one line naming it.
_READ_ERRORS = (Exception,)

#: rmw's "infinite" duration, as Jazzy writes it into metadata.yaml.
INFINITE_TIME = QosTime(9223372036, 854775807)
#: The infinite durations of the Foxy rmw implementations (Fast DDS, Connext; Cyclone's is
#: INFINITE_TIME), which rosbag2's reader maps to INFINITE_TIME (rosbag2_storage qos.cpp).
FOXY_INFINITE_TIMES = (QosTime(0x7FFFFFFF, 0xFFFFFFFF), QosTime(0x7FFFFFFF, 0x7FFFFFFF))
#: Largest metadata.yaml read [bytes] (a mission of a few hours writes a few KB).
MAX_METADATA_BYTES = 16 * 1024 * 1024


def jazzy_typestore():
    """Return the rosbags typestore: ROS 2 Jazzy's standard types and ``uavbc_interfaces``."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    register_uavbc_types(typestore)
    return typestore


@dataclasses.dataclass(frozen=True)
class TopicInfo:
    """One recorded topic: type, message count and offered QoS profiles."""

    name: str
    msgtype: str
    message_count: int
    offered_qos: tuple[Qos, ...]
    type_hash: str


@dataclasses.dataclass(frozen=True)
class BagInfo:
    """Summary of a bag's metadata; timestamps in ns of the recording clock."""

    path: Path
    topics: dict[str, TopicInfo]
    message_count: int
    start_ns: int
    end_ns: int
    custom_data: dict[str, str]


def _reason(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    first = text[0] if text else type(err).__name__
    if len(first) > 200:
        first = first[:197] + '...'
    return first.rstrip('.')


def _count(value: Any, what: str, path: Path) -> int:
    """Check a message count or timestamp of the metadata: an integer >= 0, else BagError."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise BagError('bag {}: metadata gives {} = {!r}, expected an integer >= 0'.format(
            path, what, value if not isinstance(value, str) else value[:40]))
    return value


def _check_path(path: Path) -> None:
    if not path.exists():
        raise BagError('bag {} does not exist'.format(path))
    if path.is_dir() and not (path / 'metadata.yaml').exists():
        raise BagError('{} is not a rosbag2 bag (no metadata.yaml)'.format(path))
    if path.is_dir():
        meta = path / 'metadata.yaml'
        if not meta.is_file():
            raise BagError('bag {}: metadata.yaml is not a regular file'.format(path))
        if meta.stat().st_size > MAX_METADATA_BYTES:
            raise BagError('bag {}: metadata.yaml has {} bytes, at most {} are read'.format(
                path, meta.stat().st_size, MAX_METADATA_BYTES))
    if path.is_file() and path.suffix not in ('.mcap', '.db3'):
        raise BagError('{} is not a rosbag2 bag (expected a bag directory, .mcap or .db3 '
                       'file)'.format(path))


@contextlib.contextmanager
def open_bag(path: str | Path) -> Iterator[Reader]:
    """Open ``path`` (bag directory, or a single .mcap/.db3 file) for reading."""
    path = Path(path)
    _check_path(path)
    try:
        reader = Reader(path)
        reader.open()
    except _READ_ERRORS as err:
        raise BagError('cannot read bag {}: {}'.format(path, _reason(err))) from None
    try:
        yield reader
    finally:
        with contextlib.suppress(*_READ_ERRORS):
            reader.close()


def normalized_qos(qos: Qos) -> Qos:
    """Return ``qos`` with the Foxy encodings of an infinite duration as INFINITE_TIME."""
    changes = {name: INFINITE_TIME for name in ('deadline', 'lifespan',
                                                'liveliness_lease_duration')
               if getattr(qos, name) in FOXY_INFINITE_TIMES}
    return qos._replace(**changes) if changes else qos    # Qos is a NamedTuple


def _info_from_reader(path: Path, reader: Reader) -> BagInfo:
    topics: dict[str, TopicInfo] = {}
    for conn in reader.connections:
        _count(conn.msgcount, 'message_count of topic {}'.format(conn.topic), path)
        previous = topics.get(conn.topic)
        qos = tuple(normalized_qos(q) for q in getattr(conn.ext, 'offered_qos_profiles', ())
                    or ())
        if previous is not None:
            if previous.msgtype != conn.msgtype:
                raise BagError('bag {}: topic {} is recorded with two types, {} and {}'.format(
                    path, conn.topic, previous.msgtype, conn.msgtype))
            topics[conn.topic] = dataclasses.replace(
                previous, message_count=previous.message_count + conn.msgcount,
                offered_qos=previous.offered_qos + qos)
        else:
            topics[conn.topic] = TopicInfo(conn.topic, conn.msgtype, conn.msgcount, qos,
                                           conn.digest or '')
    custom = getattr(getattr(reader.storage, 'metadata', None), 'custom', None) or {}
    if not isinstance(custom, dict):
        raise BagError('bag {}: metadata custom_data must be a mapping, got {}'.format(
            path, type(custom).__name__))
    count = _count(reader.message_count, 'message_count', path)
    return BagInfo(path=path, topics=topics, message_count=count,
                   start_ns=_count(reader.start_time, 'starting_time', path) if count else 0,
                   end_ns=_count(reader.end_time, 'the end time', path) if count else 0,
                   custom_data={str(k): str(v) for k, v in dict(custom).items()})


def read_info(path: str | Path, require_messages: bool = True) -> BagInfo:
    """Metadata of the bag at ``path``; an empty bag is an error unless allowed."""
    path = Path(path)
    with open_bag(path) as reader:
        try:
            info = _info_from_reader(path, reader)
        except BagError:
            raise
        except _READ_ERRORS as err:
            raise BagError('cannot read bag {}: {}'.format(path, _reason(err))) from None
    if require_messages and info.message_count == 0:
        raise BagError('bag {} contains no messages'.format(path))
    return info


def iter_raw(path: str | Path, topics: Iterable[str] | None = None
             ) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, msgtype, timestamp_ns, serialized CDR bytes) in timestamp order.

    ``topics`` restricts the topics read (None: all).  A truncated or corrupt storage file is
    reported as :class:`BagError` when the reader reaches the damage.
    """
    path = Path(path)
    wanted = None if topics is None else set(topics)
    with open_bag(path) as reader:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return
        expected = sum(_count(c.msgcount, 'message_count of topic ' + c.topic, path)
                       for c in conns)
        count = 0
        try:
            for conn, timestamp, raw in _paired_messages(reader, conns):
                count += 1
                yield conn.topic, conn.msgtype, int(timestamp), bytes(raw)
        except _READ_ERRORS as err:
            raise BagError('cannot read bag {}: {}'.format(path, _reason(err))) from None
        if count != expected:
            raise BagError('bag {} is damaged: its storage yields {} of the {} messages its '
                           'metadata lists'.format(path, count, expected))


def _paired_messages(reader: Reader, conns: list) -> Iterator[tuple[Any, int, bytes]]:
    """Messages of the metadata connections ``conns``, paired with storage by topic name.

    rosbags pairs a metadata.yaml topic with a storage channel only when type, format and
    the parsed offered QoS profiles are identical; bags of older rosbag2 versions (the
    version 4 metadata of rosbag2's own ``talker`` test bag) store Foxy's infinite
    durations in the file and 0 in metadata.yaml, so no message would be read.  rosbag2
    pairs by topic name (and type), which is what is done here for bag directories.
    """
    storage = reader.storage
    storages = getattr(storage, 'storages', None)
    metadata = getattr(storage, 'metadata', None)
    if storages is None or metadata is None:     # a single .mcap/.db3 file: one source
        yield from reader.messages(connections=conns)
        return
    wanted = {(c.topic, c.msgtype): c for c in conns}
    per_message = getattr(metadata, 'compression_mode', None) == 'message'
    for part in storages:
        pairs = {c.id: wanted[(c.topic, c.msgtype)] for c in part.connections
                 if (c.topic, c.msgtype) in wanted}
        chosen = [c for c in part.connections if c.id in pairs]
        if not chosen:
            continue
        for conn, timestamp, raw in part.messages(chosen):
            if per_message:
                raw = _zstd_decompress(raw)
            yield pairs[conn.id], timestamp, raw


def _zstd_decompress(raw: bytes) -> bytes:
    try:
        from compression import zstd           # Python >= 3.14
    except ImportError:
        from backports import zstd             # what rosbags uses before 3.14
    return zstd.decompress(raw)


def iter_messages(path: str | Path, topics: Iterable[str] | None = None, typestore=None
                  ) -> Iterator[tuple[str, str, int, Any]]:
    """Like :func:`iter_raw` but deserialized with the Jazzy typestore (rosbags classes)."""
    typestore = typestore if typestore is not None else jazzy_typestore()
    for topic, msgtype, timestamp, raw in iter_raw(path, topics):
        if msgtype not in typestore.types:
            raise BagError('bag {}: topic {} has message type {}, unknown to the ROS 2 Jazzy '
                           'typestore'.format(path, topic, msgtype))
        yield topic, msgtype, timestamp, _decode(typestore, path, topic, msgtype, timestamp,
                                                 raw)


def check_decodable(path: str | Path, topics: Iterable[str] | None = None, typestore=None
                    ) -> int:
    """Read every message of ``topics`` and decode those of the Jazzy types; return the count.

    Raises :class:`BagError` naming the bag, topic and time of the first message that
    cannot be read or decoded (a string or sequence length beyond the message, an unknown
    CDR encapsulation), so that a replay refuses a hostile bag before publishing anything.
    Messages of types the typestore does not know are read but not decoded.
    """
    typestore = typestore if typestore is not None else jazzy_typestore()
    count = 0
    for topic, msgtype, timestamp, raw in iter_raw(path, topics):
        if msgtype in typestore.types:
            _decode(typestore, path, topic, msgtype, timestamp, raw)
        count += 1
    return count


def _decode(typestore, path, topic: str, msgtype: str, timestamp: int, raw: bytes) -> Any:
    try:
        return typestore.deserialize_cdr(raw, msgtype)
    except _READ_ERRORS as err:
        raise BagError('bag {}: a message on {} at t = {} ns cannot be decoded as {} '
                       '({})'.format(path, topic, timestamp, msgtype, _reason(err))
                       ) from None


# --- QoS ----------------------------------------------------------------------------------
def qos_from_spec(spec: QosSpec) -> Qos:
    """Contract QoS -> rosbags Qos with rmw defaults for the other policies."""
    return Qos(
        history=QosHistory[spec.history.upper()],
        depth=int(spec.depth),
        reliability=QosReliability[spec.reliability.upper()],
        durability=QosDurability[spec.durability.upper()],
        deadline=INFINITE_TIME,
        lifespan=INFINITE_TIME,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=INFINITE_TIME,
        avoid_ros_namespace_conventions=False,
    )


def qos_to_dict(qos: Qos) -> dict[str, Any]:
    """Rosbags Qos -> the metadata version 9 dict (lower-case rmw policy names)."""
    def _time(t: QosTime) -> dict[str, int]:
        return {'sec': int(t.sec), 'nsec': int(t.nsec)}
    return {
        'history': qos.history.name.lower(),
        'depth': int(qos.depth),
        'reliability': qos.reliability.name.lower(),
        'durability': qos.durability.name.lower(),
        'deadline': _time(qos.deadline),
        'lifespan': _time(qos.lifespan),
        'liveliness': qos.liveliness.name.lower(),
        'liveliness_lease_duration': _time(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def effective_offer(profiles: Iterable[Qos]) -> Qos | None:
    """Return the one profile to offer on replay, as rosbag2's player chooses it.

    When all recorded profiles agree on the policies that affect compatibility
    (reliability, durability, deadline, liveliness and its lease) the first is used;
    otherwise (or with no profiles) None, meaning "use the default profile".
    """
    items = list(profiles)
    if not items:
        return None
    ref = items[0]
    for other in items[1:]:
        if (other.reliability, other.durability, other.deadline, other.liveliness,
                other.liveliness_lease_duration) != (
                ref.reliability, ref.durability, ref.deadline, ref.liveliness,
                ref.liveliness_lease_duration):
            return None
    return ref


def message_class(msgtype: str) -> Any:
    """'nav_msgs/msg/Path' -> the installed ROS 2 message class, or None if not importable.

    Imports the message package only when called, so this module stays usable without a
    ROS 2 installation (reading and reporting bags).
    """
    parts = msgtype.split('/')
    if len(parts) != 3:
        return None
    try:
        module = importlib.import_module('{}.{}'.format(parts[0], parts[1]))
    except ImportError:
        return None
    return getattr(module, parts[2], None)
