"""``recorder``: writes every mission topic into a rosbag2 bag (Jazzy default format).

The bag is a rosbag2 directory with ``metadata.yaml`` (version 9, the version ROS 2 Jazzy's
rosbag2 writes) and one MCAP storage file, written with ``rosbags`` and its ROS2_JAZZY
typestore.  Messages are recorded as the serialized CDR bytes received from DDS
(subscriptions with ``raw=True``), stamped with their receive time on the node's clock (ROS
time: ``/clock`` under ``use_sim_time``).  Each topic's connection records the QoS profiles
its publishers offered, read from the ROS graph as ``ros2 bag record`` does, and the type
description hash (RIHS01) of its message type.

Parameters of the node:

* ``bag_dir`` (string, required): bag directory to create; it must not exist (or be empty).
* ``topics`` (string array): topics to record, resolved in the node's namespace; default the
  mission topics of the contract (``plan``, ``schedule``, ``pose``, ..., and the absolute
  ``/diagnostics``).
* ``storage`` (string): ``mcap`` (default, Jazzy's default) or ``sqlite3``.
* ``config_file`` (string): optional uavbc config YAML; its resolved values are stored in
  the bag's ``custom_data`` so that ``uavbc report`` uses the mission's model parameters.
  Without it, config keys given as parameters (``-p radio.source_power_w:=8.0`` or the
  params file the mission runner writes) are declared and stored the same way; with
  neither, no configuration is stored.
* ``discovery_period_s`` (double): how often the ROS graph is polled for publishers.
* ``chunk_period_s`` (double, (0, 1]): how often the open MCAP chunk is written to disk.

Contract topics are subscribed at once with the contract's QoS so that nothing published
early is lost; every ``discovery_period_s`` the offered QoS of the discovered publishers is
checked, and a subscription whose requested QoS would not match an offer is re-created with
the QoS rosbag2 would request (reliable only if every publisher is reliable,
transient_local only if every publisher is).  Other topics are subscribed once a publisher
is discovered, with its type.

SIGINT and SIGTERM close the bag cleanly (metadata.yaml and the MCAP summary are written on
close).  With MCAP storage the messages are written as a complete chunk every
``chunk_period_s`` (:class:`~uavbc_ros.analysis.bag_writer.ChunkedWriter`), so a SIGKILL
loses at most the messages of the last period and a little more (``uavbc bag repair``
rebuilds the summary).  When a write fails (a full disk, an I/O error), recording stops:
the bag is closed with what fits, the error is logged, and a WARN status ``recorder`` is
published on ``/diagnostics`` every second; the node keeps running.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
from pathlib import Path
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

from . import conversions as cv
from .node_main import run_node
from .qos import diagnostic_name, diagnostics_qos, DIAGNOSTICS_TOPIC
from .ros_params import config_from_node, declare_config_parameters, parameter_overrides
from ..analysis.bag import jazzy_typestore, message_class, qos_from_spec
from ..analysis.bag_writer import ChunkedWriter
from ..analysis.mission import CONFIG_CUSTOM_KEY
from ..analysis.topics import MISSION_TOPICS, QosSpec, spec_for, TopicSpec
from ..core.config import ConfigError, load_config, SCHEMA
from ..core.errors import RecorderError  # noqa: F401  (defined there, re-exported)

#: Custom-data key saying where the stored configuration came from.
CONFIG_ORIGIN_KEY = 'uavbc_ros.config_origin'
#: rosbag2 metadata version written (ROS 2 Jazzy's rosbag2 writes version 9).
BAG_VERSION = 9
#: Depth of every best-effort recording subscription (a deep queue so bursts are not
#: dropped).  Reliable ones keep all: the reader then takes every sample off the wire and
#: acknowledges it whatever this process's executor is doing, so a recorder that falls
#: behind a lockstep mission at ``--speed max`` loses nothing (the queue is drained at exit).
RECORD_DEPTH = 100

#: Messages held while the ROS clock is still 0 (use_sim_time before the first /clock).
MAX_PENDING = 10000
#: Longest allowed chunk period: a SIGKILL or a full disk loses at most about this much.
MAX_CHUNK_PERIOD_S = 1.0
#: Period of the WARN diagnostics after a write failure [s] (steady clock).
FAILURE_DIAGNOSTICS_PERIOD_S = 1.0
_STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}


def rosbags_time(duration: Duration) -> QosTime:
    """Rclpy Duration -> rosbags QosTime (sec, nsec); infinite stays rmw's infinite."""
    ns = int(duration.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def rosbags_qos(profile: QoSProfile) -> Qos:
    """Offered rclpy QoS profile (from the graph) -> rosbags Qos for offered_qos_profiles.

    The rclpy and rmw enum values are the ones rosbags uses, so they map one to one; the
    graph reports history UNKNOWN and depth 0 for remote publishers, as Jazzy records it.
    """
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=rosbags_time(profile.deadline),
        lifespan=rosbags_time(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=rosbags_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def _history(reliable: bool) -> dict:
    """History of a recording subscription: keep all when reliable (see RECORD_DEPTH)."""
    return ({'history': HistoryPolicy.KEEP_ALL} if reliable
            else {'history': HistoryPolicy.KEEP_LAST, 'depth': RECORD_DEPTH})


def request_for_spec(spec: QosSpec) -> QoSProfile:
    """Subscription QoS matching the contract's offer ``spec``."""
    return QoSProfile(
        **_history(spec.reliability == 'reliable'),
        reliability=(ReliabilityPolicy.RELIABLE if spec.reliability == 'reliable'
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.durability == 'transient_local'
                    else DurabilityPolicy.VOLATILE))


def request_for_offers(offers: list[QoSProfile]) -> QoSProfile:
    """Return the QoS rosbag2 requests for a set of offers (``adapt_request_to_offers``)."""
    reliable = bool(offers) and all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = bool(offers) and all(
        o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        **_history(reliable),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def request_matches(request: QoSProfile, offers: list[QoSProfile]) -> bool:
    """Tell whether a subscription with ``request`` matches every offered profile."""
    for offer in offers:
        if (request.reliability == ReliabilityPolicy.RELIABLE
                and offer.reliability != ReliabilityPolicy.RELIABLE):
            return False
        if (request.durability == DurabilityPolicy.TRANSIENT_LOCAL
                and offer.durability != DurabilityPolicy.TRANSIENT_LOCAL):
            return False
    return True


@dataclasses.dataclass
class _TopicState:
    name: str
    spec: TopicSpec | None
    msgtype: str | None = None
    subscription: Any = None
    request: QoSProfile | None = None
    offers: list[QoSProfile] = dataclasses.field(default_factory=list)
    connection: Any = None
    count: int = 0
    failed: bool = False


#: Parameters the recorder declares (and the config keys, when given).
PARAMETER_NAMES = ('bag_dir', 'topics', 'storage', 'config_file', 'discovery_period_s',
                   'chunk_period_s')


class Recorder(Node):
    """Records the mission topics of its namespace into one rosbag2 bag."""

    def __init__(self, **kwargs: Any):
        super().__init__('recorder', **kwargs)
        self._declare('bag_dir', '', ParameterDescriptor(
            description='bag directory to create (must not exist, or be empty)',
            read_only=True))
        self._declare('topics', [spec.record_name for spec in MISSION_TOPICS],
                      ParameterDescriptor(
                          description='topics to record, resolved in the node '
                          'namespace', read_only=True))
        self._declare('storage', 'mcap', ParameterDescriptor(
            description='storage plugin: mcap (Jazzy default) or sqlite3', read_only=True))
        self._declare('config_file', '', ParameterDescriptor(
            description='optional uavbc config YAML stored in the bag custom_data',
            read_only=True))
        self._declare('discovery_period_s', 0.5, ParameterDescriptor(
            description='period of the ROS graph poll for publishers and their QoS [s]',
            read_only=True))
        self._declare('chunk_period_s', MAX_CHUNK_PERIOD_S, ParameterDescriptor(
            description='period of writing the open MCAP chunk to disk [s], in (0, 1]',
            read_only=True))
        self._typestore = jazzy_typestore()
        self._pending: list[tuple[_TopicState, bytes]] = []
        self._failure = ''          # set when a write failed: recording has stopped
        self._dropped = 0           # messages received after the failure
        self._recorded = 0          # messages in the closed bag
        self._diag_pub = None
        self._bag_path: Path | None = None
        self._writer = self._open_writer()
        self._topics: dict[str, _TopicState] = {}
        try:
            self._start_recording()
        except BaseException:
            self.close()
            raise

    def _declare(self, name: str, default: Any, descriptor: ParameterDescriptor) -> None:
        """Declare a parameter; a wrong override type is a RecorderError (one line)."""
        value = parameter_overrides(self).get(name, default)
        if isinstance(default, float) and isinstance(value, int) and \
                not isinstance(value, bool):
            value = float(value)
        kind = {str: 'a string', float: 'a number', list: 'a list of strings'}[type(default)]
        if type(value) is not type(default) or (
                isinstance(value, list) and not all(isinstance(v, str) for v in value)):
            raise RecorderError('parameter {} must be {}, got {!r}'.format(name, kind, value))
        try:
            self.declare_parameter(name, value, descriptor, ignore_override=True)
        except (InvalidParameterTypeException, InvalidParameterValueException) as err:
            raise RecorderError('parameter {}: {}'.format(name, err)) from None

    def _start_recording(self) -> None:
        topics = list(self.get_parameter('topics').value or [])
        if not topics:
            self._abort('parameter topics is empty: nothing to record')
        for name in topics:
            resolved = self.resolve_topic_name(str(name))
            if resolved in self._topics:
                continue
            state = _TopicState(name=resolved, spec=spec_for(resolved))
            self._topics[resolved] = state
            if state.spec is not None:
                self._subscribe(state, state.spec.msgtype, request_for_spec(state.spec.qos))
        period = float(self.get_parameter('discovery_period_s').value)
        if not period > 0.0:
            self._abort('discovery_period_s must be > 0, got {!r}'.format(period))
        # Graph polling runs on the steady clock: under use_sim_time it must not wait for
        # /clock.
        self._poll_timer = self.create_timer(period, self._poll_graph,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        if isinstance(self._writer, ChunkedWriter):
            chunk_s = float(self.get_parameter('chunk_period_s').value)
            if not 0.0 < chunk_s <= MAX_CHUNK_PERIOD_S:
                self._abort('chunk_period_s must be > 0 and <= {:g} s, got {!r}'.format(
                    MAX_CHUNK_PERIOD_S, chunk_s))
            self._chunk_timer = self.create_timer(
                chunk_s, self._commit, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._poll_graph()
        self.get_logger().info('recording {} topics into {}'.format(
            len(self._topics), self._writer.path))

    # --- set-up ---------------------------------------------------------------------------
    def _abort(self, text: str) -> None:
        writer = getattr(self, '_writer', None)
        if writer is not None:
            self._writer = None
            try:
                writer.close()
                self._remove_empty_bag(writer.path)
            except OSError:
                pass        # the start-up error is what the user needs to see
        raise RecorderError(text)

    @staticmethod
    def _remove_empty_bag(path: Path) -> None:
        for child in sorted(path.glob('*')):
            child.unlink()
        path.rmdir()

    def _open_writer(self) -> Writer:
        bag_dir = str(self.get_parameter('bag_dir').value or '')
        if not bag_dir:
            raise RecorderError('parameter bag_dir is required (-p bag_dir:=DIR)')
        storage = str(self.get_parameter('storage').value)
        if storage not in _STORAGES:
            raise RecorderError('parameter storage must be mcap or sqlite3, got {!r}'.format(
                storage))
        path = Path(bag_dir)
        if path.exists():
            if not path.is_dir() or any(path.iterdir()):
                raise RecorderError('bag_dir {} exists already and is not an empty directory; '
                                    'not overwriting'.format(path))
            try:
                path.rmdir()
            except OSError as err:
                raise RecorderError('cannot create bag {}: {}'.format(path, err)) from None
        if not path.parent.is_dir():
            raise RecorderError('bag_dir {}: parent directory {} does not exist'.format(
                path, path.parent))
        custom = {'uavbc_ros.namespace': self.get_namespace()}
        config_file = str(self.get_parameter('config_file').value or '')
        given = [key for key in SCHEMA if key in parameter_overrides(self)]
        try:
            if config_file:
                cfg = load_config(config_file)
                custom[CONFIG_ORIGIN_KEY] = 'config_file {}'.format(config_file)
            elif given:
                # The mission runner hands every node the config keys in a params file.
                declare_config_parameters(self)
                cfg = config_from_node(self)
                custom[CONFIG_ORIGIN_KEY] = 'recorder parameters ({} config keys)'.format(
                    len(given))
            else:
                cfg = None
        except ConfigError as err:
            raise RecorderError(str(err)) from None
        if cfg is not None:
            custom[CONFIG_CUSTOM_KEY] = json.dumps(cfg.flat(), sort_keys=True)
        if storage == 'mcap':
            writer = ChunkedWriter(path, version=BAG_VERSION)
        else:
            writer = Writer(path, version=BAG_VERSION, storage_plugin=_STORAGES[storage])
        for key, value in custom.items():
            writer.set_custom_data(key, value)
        try:
            writer.open()
        except (WriterError, OSError) as err:
            if path.is_dir() and not (path / 'metadata.yaml').exists():
                with contextlib.suppress(OSError):
                    self._remove_empty_bag(path)
            raise RecorderError('cannot create bag {}: {}'.format(path, err)) from None
        self._bag_path = path
        return writer

    # --- subscriptions --------------------------------------------------------------------
    def _subscribe(self, state: _TopicState, msgtype: str, request: QoSProfile) -> None:
        msg_class = message_class(msgtype)
        if msg_class is None:
            if not state.failed:
                self.get_logger().error('cannot record {}: message type {} is not installed'
                                        .format(state.name, msgtype))
            state.failed = True
            return
        if state.subscription is not None:
            self.destroy_subscription(state.subscription)
        state.msgtype = msgtype
        state.request = request
        state.subscription = self.create_subscription(
            msg_class, state.name, lambda raw, s=state: self._on_message(s, raw), request,
            raw=True)

    def _poll_graph(self) -> None:
        for state in self._topics.values():
            if state.failed:
                continue
            infos = self.get_publishers_info_by_topic(state.name)
            if not infos:
                continue
            types = [info.topic_type for info in infos]
            msgtype = state.msgtype if state.msgtype in types else types[0]
            if state.connection is not None and msgtype != state.msgtype:
                continue  # already recording one type; a bag topic has a single type
            if state.spec is not None and msgtype != state.spec.msgtype:
                self.get_logger().warning('{} is published as {}, the contract says {}'.format(
                    state.name, msgtype, state.spec.msgtype), once=True)
            offers = [info.qos_profile for info in infos if info.topic_type == msgtype]
            state.offers = offers
            if (state.subscription is None or msgtype != state.msgtype
                    or not request_matches(state.request, offers)):
                self.get_logger().info('subscribing to {} ({}) with the QoS its {} publisher(s) '
                                       'offer'.format(state.name, msgtype, len(offers)))
                self._subscribe(state, msgtype, request_for_offers(offers))

    def _offered_profiles(self, state: _TopicState) -> list[Qos]:
        offers = [info.qos_profile for info in self.get_publishers_info_by_topic(state.name)
                  if info.topic_type == state.msgtype] or state.offers
        if offers:
            return [rosbags_qos(o) for o in offers]
        if state.spec is not None:
            return [qos_from_spec(state.spec.qos)]
        return []

    def _on_message(self, state: _TopicState, raw: bytes) -> None:
        if self._writer is None or state.failed:
            if self._failure:
                self._dropped += 1
            return
        stamp_ns = self.get_clock().now().nanoseconds
        if stamp_ns == 0:
            # use_sim_time before the first /clock message: hold the message and stamp it
            # with the first valid time, so the bag has no jump from 0 to the sim time.
            self._pending.append((state, raw))
            if len(self._pending) >= MAX_PENDING:
                self._flush_pending(0)  # no /clock for too long: write them at time 0
            return
        self._flush_pending(stamp_ns)
        self._write(state, raw, stamp_ns)

    def _flush_pending(self, stamp_ns: int) -> None:
        pending, self._pending = self._pending, []
        for state, raw in pending:
            self._write(state, raw, stamp_ns)

    def _write(self, state: _TopicState, raw: bytes, stamp_ns: int) -> None:
        if state.failed or self._writer is None:
            return
        try:
            if state.connection is None:
                try:
                    state.connection = self._writer.add_connection(
                        state.name, state.msgtype, typestore=self._typestore,
                        offered_qos_profiles=self._offered_profiles(state))
                except (KeyError, WriterError) as err:
                    self.get_logger().error('cannot record {}: type {} unknown to the Jazzy '
                                            'typestore ({})'.format(state.name, state.msgtype,
                                                                    err))
                    state.failed = True
                    return
            self._writer.write(state.connection, stamp_ns, raw)
        except OSError as err:
            self._storage_failed(err)
            return
        state.count += 1

    def _commit(self) -> None:
        writer = self._writer
        if isinstance(writer, ChunkedWriter):
            try:
                writer.commit()
            except OSError as err:
                self._storage_failed(err)

    def _storage_failed(self, err: OSError) -> None:
        """Stop recording after a failed write (full disk, I/O error): close, warn."""
        writer, self._writer = self._writer, None
        self._pending = []
        kept = writer.committed_count if isinstance(writer, ChunkedWriter) else 0
        try:
            writer.close()
            kept = writer.committed_count - getattr(writer, 'dropped_on_close', 0)
            closed = 'the bag was closed with the {} messages that fit'.format(kept)
        except OSError as close_err:
            closed = 'the bag could not be closed ({}): run uavbc bag repair {}'.format(
                close_err.strerror or close_err, writer.path)
            kept = 0
        self._recorded = kept
        self._failure = 'cannot write bag {}: {}; recording stopped, {}'.format(
            writer.path, err.strerror or err, closed)
        self.get_logger().error(self._failure)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               diagnostics_qos())
        self._diag_timer = self.create_timer(
            FAILURE_DIAGNOSTICS_PERIOD_S, self._publish_failure,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish_failure()

    def _publish_failure(self) -> None:
        stamp_s = self.get_clock().now().nanoseconds * 1e-9
        self._diag_pub.publish(cv.diagnostic_array(stamp_s, [cv.diagnostic_status(
            diagnostic_name(self), DiagnosticStatus.WARN,
            self._failure, {'recording': False, 'recorded_messages': self._recorded,
                            'dropped_messages': self._dropped})]))

    # --- shutdown -------------------------------------------------------------------------
    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        return {name: state.count for name, state in self._topics.items()}

    @property
    def failure(self) -> str:
        """Why recording stopped ('' while it runs)."""
        return self._failure

    def drain(self, limit: int = 1_000_000) -> int:
        """Record the messages delivered to the readers but not dispatched yet; their count.

        Called at exit after the executor has stopped: a sample the publisher saw
        acknowledged may still wait in the reader's queue, and would be lost with the node.
        """
        drained = 0
        for state in self._topics.values():
            sub = state.subscription
            while sub is not None and drained < limit and self._writer is not None:
                try:
                    with sub.handle:
                        taken = sub.handle.take_message(sub.msg_type, sub.raw)
                except Exception:   # noqa: BLE001 - a reader torn down under us: stop there
                    break
                if taken is None:
                    break
                self._on_message(state, taken[0])
                drained += 1
        return drained

    def close(self) -> tuple[Path, int] | None:
        """Close the bag (MCAP summary and metadata.yaml); (path, messages) or None.

        Idempotent; returns None when the bag was closed before (after a write failure).
        """
        writer = getattr(self, '_writer', None)
        if writer is None:
            return None
        self._flush_pending(0)  # no /clock ever came: keep the held messages, stamped 0
        if self._writer is None:    # flushing the held messages failed: closed already
            return None
        self._writer = None
        try:
            writer.close()
        except OSError as err:
            self._failure = 'cannot close bag {}: {}'.format(writer.path, err.strerror or err)
            return None
        if isinstance(writer, ChunkedWriter):
            return writer.path, writer.committed_count - writer.dropped_on_close
        return writer.path, sum(writer.counts.values())


def _close_bag(node: Recorder) -> None:
    """Close the bag at exit and log it (rclpy logger: ``[INFO] [...] [recorder]: ...``)."""
    drained = node.drain()
    if drained:
        node.get_logger().info('recorded {} messages still queued at exit'.format(drained))
    closed = node.close()
    if closed is not None:
        node.get_logger().info('closed bag {} ({} messages)'.format(*closed))
    if node.failure:
        node.get_logger().error(node.failure)


def main(args: list[str] | None = None) -> int:
    """Entry point of the ``recorder`` executable; exit status 2 on a bad parameter.

    A SIGINT / SIGTERM at any time, even while the node starts, closes whatever was
    recorded and exits 0 (:func:`uavbc_ros.nodes.node_main.run_node`).
    """
    return run_node('recorder', Recorder, args, startup_errors=(RecorderError,),
                    on_exit=_close_bag)


if __name__ == '__main__':
    sys.exit(main())
