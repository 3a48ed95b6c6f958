"""Subscriber process for the replay tests: records what it receives, as JSON.

Usage: ``python replay_listener.py OUT_JSON TIMEOUT_S TOPIC=TYPE=QOS ...`` with QOS one of
``reliable``, ``best_effort``, ``latched``; ``/clock=rosgraph_msgs/msg/Clock=best_effort``
may be listed too.  Prints ``ready`` once the subscriptions exist, records (topic, wall
receive time, payload summary) for every message, and at the end (timeout, or SIGINT /
SIGTERM) writes them with each topic's offered publisher QoS (from the graph) to OUT_JSON.

With ``REPLAY_LISTENER_UNTIL=TOPIC:COUNT,...`` in the environment it also ends (and writes)
once it received at least COUNT messages of every TOPIC listed, so that a test waits for
what it expects instead of sleeping a fixed time before SIGINT (a listener stalled by
machine load had not taken the last samples yet).
"""

import importlib
import json
import os
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

QOS = {
    'reliable': QoSProfile(depth=100),
    'best_effort': QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT),
    'latched': QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL),
}


def summary(msg):
    """Return a JSON-able summary of a received message."""
    if hasattr(msg, 'clock'):
        return msg.clock.sec + msg.clock.nanosec * 1e-9
    if hasattr(msg, 'poses'):
        return len(msg.poses)
    if hasattr(msg, 'pose'):
        return [msg.pose.position.x, msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9]
    if hasattr(msg, 'status'):
        return len(msg.status)
    if hasattr(msg, 'layout'):
        return list(msg.data)
    return msg.data


def main():
    """Subscribe, collect, write OUT_JSON."""
    out, timeout_s, specs = sys.argv[1], float(sys.argv[2]), sys.argv[3:]
    rclpy.init()
    node = rclpy.create_node('replay_listener')
    received = []
    for spec in specs:
        topic, msgtype, qos = spec.split('=')
        pkg, sub, name = msgtype.split('/')
        cls = getattr(importlib.import_module('{}.{}'.format(pkg, sub)), name)
        node.create_subscription(
            cls, topic, lambda m, t=topic: received.append([t, time.monotonic(), summary(m)]),
            QOS[qos])
    until = {}
    for item in filter(None, os.environ.get('REPLAY_LISTENER_UNTIL', '').split(',')):
        topic, count = item.rsplit(':', 1)
        until[topic] = int(count)

    def complete():
        return until and all(sum(1 for r in received if r[0] == topic) >= count
                             for topic, count in until.items())
    print('ready', flush=True)
    deadline = time.monotonic() + timeout_s
    offered = {}
    try:
        while time.monotonic() < deadline and not complete():
            rclpy.spin_once(node, timeout_sec=0.05)
            for spec in specs:
                topic = spec.split('=')[0]
                infos = node.get_publishers_info_by_topic(topic)
                if infos:
                    offered[topic] = [[int(i.qos_profile.reliability),
                                       int(i.qos_profile.durability)] for i in infos]
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        with open(out, 'w') as stream:
            json.dump({'received': received, 'offered': offered}, stream)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
