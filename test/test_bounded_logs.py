"""Text from a message is bounded before a node logs or reports it (issue D22).

A pose or plan with a 1 MB ``frame_id`` is rejected (wrong frame) by every node that reads
it, and the rejection reason quotes the frame: before, each rejection wrote a 1 MB log line
and put 1 MB into the diagnostics.  Now :func:`uavbc_ros.nodes.log_throttle.bounded` cuts
it to :data:`~uavbc_ros.nodes.log_throttle.MAX_MESSAGE_TEXT_CHARS` characters.  In-process
nodes over real DDS (exec_harness); the log lines are read from the captured stderr.
"""

import time

from exec_harness import overrides, SimHarness
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest

from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.backscatter_controller import BackscatterController
from uavbc_ros.nodes.channel_sim import ChannelSim
from uavbc_ros.nodes.log_throttle import bounded, MAX_MESSAGE_TEXT_CHARS
from uavbc_ros.nodes.qos import latched_qos, sensor_qos
from uavbc_ros.nodes.setpoint_bridge import SetpointBridge
from uavbc_ros.nodes.vehicle_sim import VehicleSim

pytestmark = pytest.mark.ros

HUGE_FRAME = 'f' * 1_000_000
#: A log line may hold the bounded text plus the node's own words and the logger prefix.
MAX_LINE_CHARS = MAX_MESSAGE_TEXT_CHARS + 300


def test_bounded_cuts_long_text_and_says_how_much():
    assert bounded('short') == 'short'
    text = bounded('x' * 1000)
    assert text == 'x' * MAX_MESSAGE_TEXT_CHARS + '... (800 more characters)'
    assert bounded(ValueError('y' * 10), limit=4) == 'yyyy... (6 more characters)'


@pytest.fixture
def harness():
    h = SimHarness(start_s=50.0)
    yield h
    h.close()


def _send_until(h, pub, msg, counter, timeout_s=30.0):
    """Publish ``msg`` again every 0.2 s until ``counter()`` grows (best effort may drop)."""
    before = counter()
    deadline = time.monotonic() + timeout_s
    while counter() == before:
        assert time.monotonic() < deadline, 'the message was never rejected'
        pub.publish(msg)
        h.wait_for(lambda: counter() > before, 0.2)


def test_huge_frame_ids_give_bounded_rejections_and_log_lines(harness, capfd):
    h = harness
    controller = h.add(BackscatterController, parameter_overrides=overrides())
    channel = h.add(ChannelSim, parameter_overrides=overrides())
    bridge = h.add(SetpointBridge, parameter_overrides=overrides())
    vehicle = h.add(VehicleSim, parameter_overrides=overrides())
    pose_pub = h.node.create_publisher(PoseStamped, 'pose', sensor_qos())
    plan_pub = h.node.create_publisher(cv.Path, 'plan', latched_qos())
    h.settle()
    pose = cv.pose_to_msg((0.0, 0.0, 10.0), h.now_s, frame_id=HUGE_FRAME)
    for node in (controller, channel, bridge):
        _send_until(h, pose_pub, pose, lambda n=node: n.pose_rejections)
        reason = node.last_pose_rejection
        assert reason.startswith("pose frame must be 'map', got 'fff")
        assert len(reason) <= MAX_MESSAGE_TEXT_CHARS + 40
    plan = cv.plan_to_path(np.zeros((5, 2)), 10.0, h.now_s, 0.5)
    plan.header.frame_id = HUGE_FRAME
    for pose_msg in plan.poses:
        pose_msg.header.frame_id = HUGE_FRAME
    plan_pub.publish(plan)
    assert h.wait_for(lambda: controller.rejections and bridge.plan_rejections
                      and vehicle.plan_rejections, 30.0), 'the plan was never rejected'
    for reason in (controller.last_rejection, bridge.last_plan_rejection,
                   vehicle.last_plan_rejection):
        assert 'frame' in reason and len(reason) <= MAX_MESSAGE_TEXT_CHARS + 40, reason[:300]
    err = capfd.readouterr().err
    assert 'more characters' in err
    longest = max((len(line) for line in err.splitlines()), default=0)
    assert longest <= MAX_LINE_CHARS
