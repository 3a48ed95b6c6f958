"""``uavbc replay BAG``: republish a recorded mission over DDS with its original timing.

Messages are published as their recorded serialized bytes, on their recorded topics, with
the QoS their publishers offered (``offered_qos_profiles`` of the bag, chosen as rosbag2's
player does), at bag-time offsets divided by ``--rate``.  ``--clock`` also publishes
``/clock`` (rosgraph_msgs/Clock) with the bag time, at ``--clock-hz`` and just before each
message, for nodes running with ``use_sim_time``.  ``--loop`` starts over at the end.
Progress goes to stderr once a second; Ctrl-C (or SIGTERM) stops cleanly with status 0.
Bad bags (every message is read and decoded first), unknown ``--topics`` and a bag none
of whose message types is installed exit with status 2 and one line on stderr, before
anything is published; a topic whose type is not installed is ignored with one line, as
rosbag2's player does.  The bag is opened, and each publisher has matched the
subscriptions that discovery reports (up to :data:`MATCH_TIMEOUT_S`), before the clock of
a pass starts.
"""

from __future__ import annotations

import argparse
import itertools
import math
import signal
import sys
import time
from typing import Any

from ..analysis.bag import (BagError, check_decodable, effective_offer, iter_raw,
                            message_class, read_info)

EXIT_OK = 0
EXIT_USAGE = 2
#: Default of --wait-for-subscribers [s].  Subscribers that exist before the replay starts
#: can take a Fast DDS discovery repair period (about 3 s) to be discovered on a loaded
#: machine; reliable samples published before are lost to them.
DEFAULT_SUBSCRIBER_WAIT_S = 3.0
#: How long [s] the replay waits, after --delay, for its publishers to match every
#: compatible subscription that discovery has reported (reliable samples published before
#: the match are not delivered to that subscriber).
MATCH_TIMEOUT_S = 5.0
#: Largest --delay, --wait-for-subscribers [s] and --clock-hz [Hz] accepted.
MAX_WAIT_S = 3600.0
#: rmw's infinite duration (sec part); anything this large means "no limit".
_INFINITE_SEC = 2 ** 31 - 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``uavbc replay``."""
    parser.add_argument('bag', help='bag directory (or a single .mcap file)')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor (2 = twice as fast; default 1)')
    parser.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                        help='replay only these recorded topics (default: all)')
    parser.add_argument('--loop', action='store_true', help='start over at the end')
    parser.add_argument('--clock', action='store_true',
                        help='publish /clock from the bag time for use_sim_time nodes')
    parser.add_argument('--clock-hz', type=float, default=40.0,
                        help='/clock publication rate in wall time [Hz] (default 40)')
    parser.add_argument('--delay', type=float, default=1.0,
                        help='wall time to wait after creating the publishers, for DDS '
                        'discovery, before the first message [s] (default 1)')
    parser.add_argument('--wait-for-subscribers', type=float,
                        default=DEFAULT_SUBSCRIBER_WAIT_S, metavar='TIMEOUT_S',
                        help='before playing, wait up to this long [s] until every replayed '
                        'topic has a matched subscriber (default {:g}, about one DDS '
                        'discovery repair period; 0: do not wait)'.format(
                            DEFAULT_SUBSCRIBER_WAIT_S))


def _error(text: str) -> int:
    print('uavbc replay: {}'.format(text), file=sys.stderr)
    return EXIT_USAGE


def _select_topics(info, wanted: list[str] | None) -> list[str]:
    recorded = sorted(t for t, i in info.topics.items() if i.message_count > 0)
    if wanted is None:
        return recorded
    chosen = []
    for name in wanted:
        absolute = name if name.startswith('/') else '/' + name
        if absolute not in info.topics:
            raise BagError('topic {} is not in bag {} (recorded: {})'.format(
                name, info.path, ', '.join(sorted(info.topics))))
        if info.topics[absolute].message_count == 0:
            raise BagError('topic {} has no messages in bag {}'.format(name, info.path))
        chosen.append(absolute)
    return sorted(set(chosen))


def _duration(t: Any):
    from rclpy.duration import Duration
    if t.sec >= _INFINITE_SEC or (t.sec == 0 and t.nsec == 0):
        return None
    return Duration(seconds=int(t.sec), nanoseconds=int(t.nsec))


def publisher_qos(profiles) -> Any:
    """Rclpy QoS to offer on replay from a topic's recorded offered profiles.

    Reliability and durability are the recorded ones; history is keep_last with the
    recorded depth when known, else 10 (the graph reports no history for remote
    publishers; rosbag2 falls back to its default in the same way); finite deadline,
    lifespan and liveliness lease are kept.  Mixed or missing profiles give rclpy's
    default (reliable, volatile, keep_last 10).
    """
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)
    offer = effective_offer(profiles)
    if offer is None:
        return QoSProfile(depth=10)
    depth = int(offer.depth) if offer.history.name == 'KEEP_LAST' and offer.depth > 0 else 10
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth)
    if offer.reliability.name in ('RELIABLE', 'BEST_EFFORT'):
        qos.reliability = ReliabilityPolicy[offer.reliability.name]
    if offer.durability.name in ('TRANSIENT_LOCAL', 'VOLATILE'):
        qos.durability = DurabilityPolicy[offer.durability.name]
    for name in ('deadline', 'lifespan'):
        value = _duration(getattr(offer, name))
        if value is not None:
            setattr(qos, name, value)
    if offer.liveliness.name in ('AUTOMATIC', 'MANUAL_BY_TOPIC'):
        qos.liveliness = LivelinessPolicy[offer.liveliness.name]
        lease = _duration(offer.liveliness_lease_duration)
        if lease is not None:
            qos.liveliness_lease_duration = lease
    return qos


class _Player:
    """Publishes one pass of the bag at the scaled timing; keeps state across loops."""

    def __init__(self, node: Any, args: argparse.Namespace, info, topics: list[str]):
        from rclpy.qos import QoSProfile
        from rosgraph_msgs.msg import Clock
        self.node = node
        self.args = args
        self.info = info
        self.topics = topics
        self.published = 0
        #: largest delay [s, wall] of a publish after its due time, over every pass: how
        #: far the player fell behind the bag's timing (e.g. on a loaded machine)
        self.max_late_s = 0.0
        #: wall time [s] from the first to the last publish of the last pass
        self.pass_span_s = 0.0
        self.pubs = {}
        for topic in topics:
            tinfo = info.topics[topic]
            self.pubs[topic] = node.create_publisher(
                message_class(tinfo.msgtype), topic, publisher_qos(tinfo.offered_qos))
        self.clock_pub = None
        self.clock_msg_class = Clock
        if args.clock:
            self.clock_pub = node.create_publisher(Clock, '/clock', QoSProfile(depth=10))
        self.total = sum(info.topics[t].message_count for t in topics)
        self.next_progress = time.monotonic() + 1.0

    def wait_for_subscribers(self, timeout_s: float) -> None:
        """Wait until every replay publisher has a subscriber, or ``timeout_s`` passes."""
        deadline = time.monotonic() + timeout_s
        while True:
            lonely = [t for t, pub in self.pubs.items() if pub.get_subscription_count() == 0]
            if not lonely:
                return
            if time.monotonic() >= deadline:
                print('replay: no subscriber after {:g} s on {}; playing anyway'.format(
                    timeout_s, ', '.join(lonely)), file=sys.stderr, flush=True)
                return
            self.wait_until(time.monotonic() + 0.05, None, self.info.start_ns)

    def publish_clock(self, bag_ns: int) -> None:
        if self.clock_pub is None:
            return
        from builtin_interfaces.msg import Time
        msg = self.clock_msg_class()
        msg.clock = Time(sec=int(bag_ns // 1_000_000_000), nanosec=int(bag_ns % 1_000_000_000))
        self.clock_pub.publish(msg)

    def wait_until(self, due: float, wall0: float | None, bag0: int) -> None:
        """Sleep until monotonic time ``due``, publishing /clock on the way.

        The clock runs from ``bag0`` at wall time ``wall0`` at the replay rate; with
        ``wall0`` None (before playing) it stays at ``bag0``.
        """
        period = 1.0 / self.args.clock_hz if self.args.clock_hz > 0 else None
        while True:
            now = time.monotonic()
            if now >= due:
                return
            step = min(due - now, 0.05)
            if self.clock_pub is not None and period is not None:
                step = min(step, period)
                elapsed_ns = 0 if wall0 is None else int((now - wall0) * self.args.rate * 1e9)
                self.publish_clock(bag0 + elapsed_ns)
            time.sleep(step)

    def progress(self, bag_ns: int, bag0: int, end: bool = False) -> None:
        now = time.monotonic()
        if not end and now < self.next_progress:
            return
        self.next_progress = now + 1.0
        print('replay: bag time {:.2f}/{:.2f} s, {} messages published'.format(
            (bag_ns - bag0) * 1e-9, (self.info.end_ns - 1 - bag0) * 1e-9, self.published),
            file=sys.stderr, flush=True)

    def wait_for_matching(self, timeout_s: float) -> list[str]:
        """Wait until each publisher has matched every compatible subscription in the graph.

        Discovery reports a subscription (graph) before its reader and the replay's writer
        have matched; reliable samples published in between are lost.  Returns the topics
        still unmatched after ``timeout_s``.
        """
        from rclpy.qos import qos_check_compatible, QoSCompatibility
        deadline = time.monotonic() + timeout_s
        while True:
            waiting = []
            for topic, pub in self.pubs.items():
                wanted = 0
                for info in self.node.get_subscriptions_info_by_topic(topic):
                    compatible, _reason = qos_check_compatible(pub.qos_profile,
                                                               info.qos_profile)
                    wanted += compatible != QoSCompatibility.ERROR
                if pub.get_subscription_count() < wanted:
                    waiting.append(topic)
            if not waiting or time.monotonic() >= deadline:
                return waiting
            self.wait_until(time.monotonic() + 0.02, None, self.info.start_ns)

    def play_once(self) -> None:
        bag0 = self.info.start_ns
        # Open the bag and read its first message before the clock of the pass starts, so
        # that the first message is on time (opening takes 0.1-0.2 s).
        stream = iter_raw(self.info.path, self.topics)
        first = next(stream, None)
        wall0 = time.monotonic()
        for topic, _msgtype, stamp_ns, raw in itertools.chain(
                [first] if first is not None else [], stream):
            due = wall0 + (stamp_ns - bag0) * 1e-9 / self.args.rate
            self.wait_until(due, wall0, bag0)
            self.publish_clock(stamp_ns)
            self.pubs[topic].publish(raw)
            sent = time.monotonic()
            self.max_late_s = max(self.max_late_s, sent - due)
            self.pass_span_s = sent - wall0
            self.published += 1
            self.progress(stamp_ns, bag0)
        self.progress(self.info.end_ns - 1, bag0, end=True)


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    """Replay the bag; returns the exit status.

    SIGINT and SIGTERM raise KeyboardInterrupt from the start (also when the parent shell
    ignores SIGINT), so every stop is clean; the previous handlers are restored at the end.
    """
    if not (math.isfinite(args.rate) and args.rate > 0.0):
        return _error('--rate must be a finite number > 0, got {!r}'.format(args.rate))
    for option, value in (('--delay', args.delay), ('--clock-hz', args.clock_hz),
                          ('--wait-for-subscribers', args.wait_for_subscribers)):
        if not (math.isfinite(value) and 0.0 <= value <= MAX_WAIT_S):
            return _error('{} must be a finite number >= 0 and <= {:g}, got {!r}'.format(
                option, MAX_WAIT_S, value))
    previous = {sig: signal.signal(sig, _raise_interrupt)
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _checked_replay(args)
    except KeyboardInterrupt:
        print('replay: stopped before publishing', file=sys.stderr)
        return EXIT_OK
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _checked_replay(args: argparse.Namespace) -> int:
    try:
        info = read_info(args.bag)
        topics = _select_topics(info, args.topics)
        if not topics:
            raise BagError('bag {} has no messages to replay'.format(info.path))
        # As rosbag2's player: a topic whose type is not installed is ignored with a
        # warning, the others are played; only when none is left is it an error.
        ignored = {t: info.topics[t].msgtype for t in topics
                   if message_class(info.topics[t].msgtype) is None}
        if len(ignored) == len(topics):
            raise BagError('message type(s) {} of bag {} are not installed here'.format(
                ', '.join(sorted(set(ignored.values()))), info.path))
        topics = [t for t in topics if t not in ignored]
        # Read (and decode) the storage once so that a truncated, corrupt or hostile file
        # fails now, not mid-replay.
        check_decodable(info.path, topics)
    except BagError as err:
        return _error(str(err))
    for topic, msgtype in sorted(ignored.items()):
        print('replay: ignoring a topic {}, reason: message type {} is not installed '
              'here'.format(topic, msgtype), file=sys.stderr, flush=True)

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    player = None
    status = EXIT_OK
    try:
        node = rclpy.create_node('uavbc_replay')
        player = _Player(node, args, info, topics)
        print('replay: {} messages on {} topics from {} at rate {:g}{}'.format(
            player.total, len(topics), info.path, args.rate,
            ', publishing /clock' if args.clock else ''), file=sys.stderr, flush=True)
        if args.wait_for_subscribers > 0.0:
            player.wait_for_subscribers(args.wait_for_subscribers)
        player.wait_until(time.monotonic() + args.delay, None, info.start_ns)
        unmatched = player.wait_for_matching(MATCH_TIMEOUT_S)
        if unmatched:
            print('replay: after {:g} s some subscribers of {} are still not matched; '
                  'playing anyway'.format(MATCH_TIMEOUT_S, ', '.join(unmatched)),
                  file=sys.stderr, flush=True)
        while True:
            player.play_once()
            if not args.loop:
                break
        # Let reliable subscribers fetch the last samples before the publishers go away.
        time.sleep(0.5)
        print('replay: done, {} messages published; last pass {:.3f} s, at most {:.3f} s '
              'behind the bag timing'.format(player.published, player.pass_span_s,
                                             player.max_late_s), file=sys.stderr)
    except KeyboardInterrupt:
        print('replay: stopped, {} messages published'.format(
            player.published if player is not None else 0), file=sys.stderr)
    except BagError as err:
        status = _error(str(err))
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status
