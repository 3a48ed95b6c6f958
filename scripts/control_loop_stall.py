#!/usr/bin/env python3
"""Print how long the control loops stall when a big plan arrives (issue 20 D7).

Runs ``backscatter_controller`` and ``setpoint_bridge`` (50 Hz, wall-clock ROS time) in one
executor with a probe node, lets them stream on a small plan, then publishes a plan and
schedule of N + 1 slots (serialized beforehand, so the probe's own work is not measured)
and prints, per node, the largest gap between two of its output messages in the window
from just before the publication until every node has converted the plan, and how long
the conversion took.  Figures, not a test: they depend on the machine and its load.

    PYTHONPATH=. .venv/bin/python scripts/control_loop_stall.py --slots 20000 100000
"""

from __future__ import annotations

import argparse
import os
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from uavbc_interfaces.msg import BackscatterCommand
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.backscatter_controller import BackscatterController
from uavbc_ros.nodes.qos import latched_qos, stream_qos
from uavbc_ros.nodes.setpoint_bridge import SetpointBridge


def measure(n_slots: int, start_s: float) -> dict:
    """One run with a plan of ``n_slots`` + 1 poses; returns the figures."""
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    probe = rclpy.create_node('stall_probe', context=context)
    ctrl = BackscatterController(context=context, parameter_overrides=[
        Parameter('rate_hz', value=50.0)])
    bridge = SetpointBridge(context=context, parameter_overrides=[
        Parameter('rate_hz', value=50.0)])
    for node in (probe, ctrl, bridge):
        executor.add_node(node)
    stamps = {'backscatter_controller': [], 'setpoint_bridge': []}
    probe.create_subscription(BackscatterCommand, 'backscatter/command',
                              lambda m: stamps['backscatter_controller'].append(
                                  time.monotonic()), stream_qos())
    probe.create_subscription(PoseStamped, 'setpoint/pose',
                              lambda m: stamps['setpoint_bridge'].append(time.monotonic()),
                              stream_qos())
    plan_pub = probe.create_publisher(cv.Path, 'plan', latched_qos())
    sched_pub = probe.create_publisher(ScheduleMsg, 'schedule', latched_qos())

    def pair(n):
        q = np.zeros((n + 1, 2))
        q[:, 0] = np.linspace(0.0, 10.0, n + 1)
        return (serialize_message(cv.plan_to_path(q, 10.0, start_s, 0.5)),
                serialize_message(cv.schedule_to_msg(cv.Schedule(
                    start_s, 0.5, n, np.full(n + 1, 0.5), np.full(n + 1, 0.2)))))
    small, big = pair(4), pair(n_slots)
    try:
        plan_pub.publish(small[0])
        sched_pub.publish(small[1])
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        # works on the code before the fix too (no plan intake): wait for the objects
        old_plan, old_path = ctrl._plan, bridge._path
        t_pub = time.monotonic()
        plan_pub.publish(big[0])
        sched_pub.publish(big[1])
        publish_s = time.monotonic() - t_pub
        deadline = t_pub + 600.0
        while time.monotonic() < deadline and (ctrl._plan is old_plan
                                               or bridge._path is old_path):
            executor.spin_once(timeout_sec=0.01)
        t_done = time.monotonic()
        end = t_done + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        out = {'slots': n_slots, 'converted_s': t_done - t_pub, 'publish_s': publish_s,
               'adopted': ctrl.slot_executor.schedule is not None
               and ctrl.slot_executor.schedule.plan_id == n_slots}
        for name, times in stamps.items():
            window = [t for t in times if t_pub - 0.1 <= t <= t_done + 0.5]
            gaps = np.diff(window) if len(window) > 1 else np.array([np.inf])
            out[name] = float(np.max(gaps))
        return out
    finally:
        for node in (ctrl, bridge, probe):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def main() -> int:
    """Measure each ``--slots`` value and print one line per run."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--slots', type=int, nargs='+', default=[20000, 100000])
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    print('N        publish_s  conversion_s  controller_max_gap_s  setpoint_bridge_max_gap_s  '
          'adopted')
    for n in args.slots:
        r = measure(n, start_s=time.time() + 5.0)
        print('{:<8d} {:9.3f}  {:12.2f}  {:20.3f}  {:25.3f}  {}'.format(
            r['slots'], r['publish_s'], r['converted_s'], r['backscatter_controller'],
            r['setpoint_bridge'], r['adopted']))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
