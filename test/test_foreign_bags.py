"""Bags not written by this project, read as rosbag2 reads them (docs/reliability.md).

* rosbag2's own version 4 ``talker`` test bag (``test/fixtures/rosbag2_talker_v4``, copied
  from rosbag2 with ORIGIN.md): its storage holds Foxy's infinite QoS durations where
  metadata.yaml has 0, and rosbags pairs storage and metadata by identical QoS, so every
  message was lost ("damaged: its storage yields 0 of the 20 messages").  Pairing is now by
  topic name and type, as rosbag2 does, and Foxy's infinite durations are mapped.
* a topic whose message type is not installed is ignored with one line, and the others
  are replayed (rosbag2's player: "Ignoring a topic"); before, the whole replay refused.
* the replay opens the bag and waits until its publishers have matched the subscriptions
  discovery reports before the clock starts: every reliable message from the first one on
  reaches a subscriber that exists before the replay starts.

Replays run as processes of the installed ``uavbc``; a subscriber node in the test process
spins until it has every message (generous deadline), it never sleeps and then asserts.
"""

import os
from pathlib import Path
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.qos import QoSProfile
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from std_msgs.msg import Float64, String

from uavbc_ros.analysis.bag import (check_decodable, INFINITE_TIME, iter_messages, iter_raw,
                                    normalized_qos, open_bag, read_info)

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
TALKER = Path(__file__).resolve().parent / 'fixtures' / 'rosbag2_talker_v4'
HELLO = ['Hello, world! {}'.format(k) for k in range(10)]


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_rosbag2_v4_talker_bag_is_read_completely(storage):
    """All 20 messages, the 10 strings of /topic in order; all decodable."""
    bag = TALKER / storage
    info = read_info(bag)
    assert info.message_count == 20
    assert {t: i.message_count for t, i in info.topics.items()} == {
        '/topic': 10, '/rosout': 10, '/parameter_events': 0}
    assert len(list(iter_raw(bag))) == 20
    assert [m.data for _t, _ty, _s, m in iter_messages(bag, ['/topic'])] == HELLO
    assert check_decodable(bag) == 20


def test_foxy_infinite_durations_are_mapped():
    """The storage's Foxy durations (2147483647 s, 4294967295 ns) become INFINITE_TIME."""
    with open_bag(TALKER / 'mcap') as reader:
        stored = [q for part in reader.storage.storages for c in part.connections
                  for q in c.ext.offered_qos_profiles if c.topic == '/topic']
    assert stored and stored[0].deadline.sec == 0x7FFFFFFF
    mapped = normalized_qos(stored[0])
    assert mapped.deadline == mapped.lifespan == mapped.liveliness_lease_duration \
        == INFINITE_TIME
    assert mapped.reliability == stored[0].reliability


def _spin_until(node, context, done, timeout_s=60.0):
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    deadline = time.monotonic() + timeout_s
    try:
        while not done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.remove_node(node)
        executor.shutdown()


@pytest.fixture
def ros_node():
    """Yield a node in its own context of the test domain."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('foreign_bag_probe', context=context)
    yield node, context
    node.destroy_node()
    rclpy.shutdown(context=context)


def _replay(*args):
    return subprocess.Popen([str(BIN / 'uavbc'), 'replay', *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ))


def test_replay_of_the_v4_talker_bag_delivers_every_message(ros_node):
    """Before: exit 2, 'damaged: its storage yields 0 of the 20 messages'."""
    node, context = ros_node
    got = []
    node.create_subscription(String, '/topic', lambda m: got.append(m.data), QoSProfile(depth=100))
    proc = _replay(str(TALKER / 'mcap'), '--topics', '/topic', '--rate', '4')
    try:
        _spin_until(node, context, lambda: len(got) >= 10 or proc.poll() not in (None, 0))
        _out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert 'Traceback' not in err
    assert got == HELLO, err


def _bag_with_an_uninstalled_type(path: Path, count: int) -> list:
    """/ub1/energy_j at 50 Hz from the bag start, and a topic of an uninstalled type."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    values = [float(k) for k in range(count)]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        gizmo = writer.add_connection('/gizmo', 'gizmo_msgs/msg/Widget', msgdef='int32 x\n',
                                      rihs01='RIHS01_' + '0' * 64)
        energy = writer.add_connection('/ub1/energy_j', 'std_msgs/msg/Float64', typestore=ts)
        for k, value in enumerate(values):
            stamp = 1_000_000_000 + k * 20_000_000
            writer.write(energy, stamp, ts.serialize_cdr(
                ts.types['std_msgs/msg/Float64'](data=value), 'std_msgs/msg/Float64'))
            if k % 10 == 0:
                writer.write(gizmo, stamp + 1, b'\x00\x01\x00\x00\x07\x00\x00\x00')
    return values


def test_replay_ignores_an_uninstalled_type_and_loses_no_first_message(ros_node, tmp_path):
    """One line for /gizmo, every /ub1/energy_j from the first one, at --rate 2.

    Before: exit 2 ("message type(s) gizmo_msgs/msg/Widget ... are not installed here");
    and with installed types only, the default start (1 s for discovery, then the clock)
    lost the first reliable /energy_j messages in 2 of 3 runs, because discovery reports
    a subscription before the replay's writer has matched it.
    """
    node, context = ros_node
    bag = tmp_path / 'mixed'
    values = _bag_with_an_uninstalled_type(bag, 40)
    got = []
    node.create_subscription(Float64, '/ub1/energy_j', lambda m: got.append(m.data),
                             QoSProfile(depth=100))
    proc = _replay(str(bag), '--rate', '2')
    try:
        _spin_until(node, context, lambda: len(got) >= len(values)
                    or proc.poll() not in (None, 0))
        _out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert 'Traceback' not in err
    ignored = [line for line in err.splitlines() if 'ignoring' in line]
    assert ignored == ['replay: ignoring a topic /gizmo, reason: message type '
                       'gizmo_msgs/msg/Widget is not installed here']
    assert got == values


def test_replay_of_a_legacy_layout_mission_bag(ros_node, tmp_path):
    """A bag of the legacy layout (Float64MultiArray schedule) replays as it was recorded.

    Its schedules arrive in their recorded type and still parse (``schedule_from_msg``
    reads both layouts); ``uavbc report`` reads the same bag (test_report.py).
    """
    from nav_msgs.msg import Path as PathMsg
    from std_msgs.msg import Float64MultiArray
    from synthetic_bag import write_mission_bag

    from uavbc_ros.nodes import conversions as cv
    node, context = ros_node
    bag = tmp_path / 'legacy'
    write_mission_bag(bag, layout='legacy')
    schedules, plans = [], []
    node.create_subscription(Float64MultiArray, '/ub1/schedule', schedules.append,
                             QoSProfile(depth=100))
    node.create_subscription(PathMsg, '/ub1/plan', plans.append, QoSProfile(depth=100))
    proc = _replay(str(bag), '--rate', '4', '--topics', '/ub1/schedule', '/ub1/plan')
    try:
        _spin_until(node, context, lambda: (len(schedules) >= 3 and len(plans) >= 2)
                    or proc.poll() not in (None, 0))
        _out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert 'Traceback' not in err
    parsed = [cv.schedule_from_msg(m) for m in schedules]
    assert [s.plan_id for s in parsed] == [0, 1, 1]
    assert all(s.stamp_ns is None and s.start_time_s == 100.0 for s in parsed)
    assert [len(cv.path_to_plan(m).q_xy_m) for m in plans] == [5, 5]
