"""The recorder records, at exit, what its readers hold but the executor never dispatched.

A reliable sample that its publisher saw acknowledged sits in the recorder's reader queue
until the executor takes it.  SIGINT stops the executor first; before the drain those
samples were lost with the node (a window found by the test audit).  Here the recorder is
taken off the executor once subscribed, so nothing is dispatched: every sample in its
bag came from :meth:`Recorder.drain`.
"""

import time

import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
import rclpy.parameter
from uavbc_interfaces.msg import Float64Stamped

from uavbc_ros.analysis.bag import iter_raw, read_info
from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.qos import stream_qos
from uavbc_ros.nodes.recorder_node import Recorder

pytestmark = pytest.mark.ros

NS = '/drain_ub'


def test_messages_queued_at_exit_are_recorded(tmp_path):
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    bag = tmp_path / 'bag'
    recorder = Recorder(context=context, namespace=NS, parameter_overrides=[
        rclpy.parameter.Parameter('bag_dir', value=str(bag)),
        rclpy.parameter.Parameter('topics', value=['energy_j']),
        rclpy.parameter.Parameter('discovery_period_s', value=0.1)])
    source = rclpy.create_node('drain_source', namespace=NS, context=context)
    pub = source.create_publisher(Float64Stamped, 'energy_j', stream_qos())
    try:
        executor.add_node(recorder)
        executor.add_node(source)
        deadline = time.monotonic() + 60.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert pub.get_subscription_count() >= 1, 'the recorder never subscribed'
        executor.remove_node(recorder)        # from here on its callbacks never run
        values = [float(k) for k in range(5)]  # within the reader's depth of 10
        for value in values:
            pub.publish(cv.stamped_msg(value, 1.0 + value))
        assert pub.wait_for_all_acked(Duration(seconds=30.0))
        assert recorder.drain() == len(values)
        path, count = recorder.close()
    finally:
        executor.shutdown()
        source.destroy_node()
        recorder.destroy_node()
        rclpy.try_shutdown(context=context)
    assert count == len(values)
    topic = NS + '/energy_j'
    assert read_info(bag).topics[topic].message_count == len(values)
    assert len(list(iter_raw(bag, [topic]))) == len(values)
