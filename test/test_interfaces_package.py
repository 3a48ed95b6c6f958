"""The ``uavbc_interfaces`` message package: definitions, generated classes, CDR, DDS.

``make venv`` builds ``interfaces/uavbc_interfaces`` with rosidl into the environment
(``scripts/build_interfaces.py``).  These tests check that the generated message classes
are the ``.msg`` files' types, that the bag tools' copy of the definitions
(``uavbc_ros.analysis.interface_types``) is the same text, that CDR written by rclpy and
by rosbags is the same bytes both ways, and that a message crosses DDS between two
processes.
"""

import os
from pathlib import Path
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET

import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from uavbc_interfaces.msg import BackscatterCommand, Float64Stamped, Schedule

from uavbc_ros.analysis.bag import jazzy_typestore
from uavbc_ros.analysis.interface_types import MSG_DEFINITIONS

pytestmark = pytest.mark.ros

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIR = REPO_ROOT / 'interfaces' / 'uavbc_interfaces'
MSG_DIR = PACKAGE_DIR / 'msg'


def test_bag_definitions_are_the_msg_files():
    """The definitions rosbags registers are the package's .msg files, byte for byte."""
    files = {'uavbc_interfaces/msg/' + p.stem: p.read_text() for p in MSG_DIR.glob('*.msg')}
    assert sorted(files) == sorted(MSG_DEFINITIONS)
    for name, text in files.items():
        assert MSG_DEFINITIONS[name] == text, name


def test_package_manifest_is_an_interface_package():
    """package.xml (format 3) names the package and joins rosidl_interface_packages."""
    root = ET.parse(PACKAGE_DIR / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'uavbc_interfaces'
    assert root.findtext('member_of_group') == 'rosidl_interface_packages'
    assert root.find('export/build_type').text == 'ament_cmake'
    build_tools = {e.text for e in root.findall('buildtool_depend')}
    assert {'ament_cmake', 'rosidl_default_generators'} <= build_tools
    cmake = (PACKAGE_DIR / 'CMakeLists.txt').read_text()
    for path in MSG_DIR.glob('*.msg'):
        assert '"msg/{}"'.format(path.name) in cmake, path.name


def test_generated_classes_have_the_defined_fields():
    """The rosidl classes carry exactly the fields and constants of the .msg files."""
    assert Float64Stamped.get_fields_and_field_types() == {
        'header': 'std_msgs/Header', 'data': 'double'}
    assert BackscatterCommand.get_fields_and_field_types() == {
        'header': 'std_msgs/Header', 'mode': 'uint8', 'eta': 'double', 'slot': 'int32',
        'plan_id': 'uint32'}
    assert (BackscatterCommand.MODE_HARVEST, BackscatterCommand.MODE_BACKSCATTER) == (0, 1)
    assert Schedule.get_fields_and_field_types() == {
        'header': 'std_msgs/Header', 'plan_id': 'uint32',
        'start_time': 'builtin_interfaces/Time', 'slot_s': 'double',
        'tau': 'sequence<double>', 'eta': 'sequence<double>'}


def _command() -> BackscatterCommand:
    msg = BackscatterCommand(mode=BackscatterCommand.MODE_BACKSCATTER, eta=0.375, slot=17,
                             plan_id=3)
    msg.header.stamp.sec = 12
    msg.header.stamp.nanosec = 250_000_000
    msg.header.frame_id = 'ub0'
    return msg


def _schedule() -> Schedule:
    msg = Schedule(plan_id=4, slot_s=0.5, tau=[0.0, 0.25, 1.0], eta=[0.1, 0.2, 0.0])
    msg.header.stamp.sec = 1_700_000_000
    msg.header.stamp.nanosec = 123_456_789
    msg.header.frame_id = 'map'
    msg.start_time.sec = 1_699_999_990
    return msg


def test_cdr_round_trip_between_rclpy_and_rosbags():
    """CDR from rclpy decodes with rosbags to the same values, and rosbags' CDR with rclpy."""
    typestore = jazzy_typestore()
    sample = Float64Stamped(data=-1.5e-7)
    sample.header.stamp.sec = 3
    for msg, name in ((_command(), 'uavbc_interfaces/msg/BackscatterCommand'),
                      (sample, 'uavbc_interfaces/msg/Float64Stamped'),
                      (_schedule(), 'uavbc_interfaces/msg/Schedule')):
        raw = serialize_message(msg)
        decoded = typestore.deserialize_cdr(raw, name)
        assert decoded.header.stamp.sec == msg.header.stamp.sec
        assert decoded.header.stamp.nanosec == msg.header.stamp.nanosec
        assert decoded.header.frame_id == msg.header.frame_id
        for field in msg.get_fields_and_field_types():
            if field == 'start_time':
                assert (decoded.start_time.sec, decoded.start_time.nanosec) == (
                    msg.start_time.sec, msg.start_time.nanosec)
            elif isinstance(msg, Schedule) and field in ('tau', 'eta'):
                assert list(getattr(decoded, field)) == list(getattr(msg, field)), field
            elif field != 'header':
                assert getattr(decoded, field) == getattr(msg, field), field
        # padding bytes are unspecified in CDR (rclpy leaves them as they were), so the
        # bytes are compared through rclpy's decoder, not byte for byte
        assert len(typestore.serialize_cdr(decoded, name)) == len(raw)
        assert deserialize_message(bytes(typestore.serialize_cdr(decoded, name)),
                                   type(msg)) == msg


PUBLISHER = textwrap.dedent("""
    import sys
    import threading
    import time
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from uavbc_interfaces.msg import BackscatterCommand
    rclpy.init()
    node = rclpy.create_node('interfaces_test_publisher')
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = node.create_publisher(BackscatterCommand, 'interfaces_test/command', qos)
    msg = BackscatterCommand(mode=1, eta=0.375, slot=17, plan_id=3)
    msg.header.stamp.sec = 12
    msg.header.stamp.nanosec = 250000000
    msg.header.frame_id = 'ub0'
    pub.publish(msg)
    # stay up (the sample is latched) until the test closes stdin, at most 120 s
    reader = threading.Thread(target=sys.stdin.read, daemon=True)
    reader.start()
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and reader.is_alive():
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()
    rclpy.try_shutdown()
""")


def test_message_crosses_dds_between_processes():
    """A BackscatterCommand published by another process arrives intact over DDS."""
    proc = subprocess.Popen([sys.executable, '-c', PUBLISHER], env=dict(os.environ),
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    received = []
    try:
        node = rclpy.create_node('interfaces_test_subscriber', context=context)
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        sub = node.create_subscription(BackscatterCommand, 'interfaces_test/command',
                                       received.append, qos)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        for _ in range(600):       # up to 60 s: wait for the data, not a fixed time
            if received or proc.poll() is not None:
                break
            executor.spin_once(timeout_sec=0.1)
        node.destroy_subscription(sub)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    try:
        output = proc.communicate(input='', timeout=60)[0]
    except subprocess.TimeoutExpired:
        proc.kill()
        output = proc.communicate()[0]
    assert received, 'no message from the publisher process; its output:\n' + output
    assert received[0] == _command()
    assert proc.returncode == 0, output
