"""Diagnostics follow the ROS convention: absolute ``/diagnostics``, one QoS, namespaced names.

Issue 19, item 3.  Every node (built in-process, in a namespace, with real rclpy and DDS)
publishes on the absolute ``/diagnostics`` with reliable, volatile QoS, and names its status
by its fully qualified name, so two namespaces stay distinct on the shared topic; the
diagnostic_aggregator configuration groups every node of every namespace exactly once.
"""

from pathlib import Path
import re
import time

from diagnostic_msgs.msg import DiagnosticArray
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from uavbc_ros.nodes.backscatter_controller import BackscatterController
from uavbc_ros.nodes.channel_sim import ChannelSim
from uavbc_ros.nodes.planner_node import PlannerNode
from uavbc_ros.nodes.px4_bridge import Px4Bridge
from uavbc_ros.nodes.qos import diagnostics_qos, DIAGNOSTICS_TOPIC
from uavbc_ros.nodes.recorder_node import Recorder
from uavbc_ros.nodes.setpoint_bridge import SetpointBridge
from uavbc_ros.nodes.vehicle_sim import VehicleSim
import yaml

REPO_ROOT = Path(__file__).resolve().parents[1]
AGGREGATOR_YAML = REPO_ROOT / 'config' / 'diagnostics_aggregator.yaml'
NODE_NAMES = ('planner', 'backscatter_controller', 'channel_sim', 'vehicle_sim',
              'setpoint_bridge', 'px4_bridge', 'recorder')


def _analyzers():
    params = yaml.safe_load(AGGREGATOR_YAML.read_text())['analyzers']['ros__parameters']
    return params['path'], {k: v for k, v in params.items() if isinstance(v, dict)}


def _matches(analyzer, name):
    """Return True when a GenericAnalyzer matches status ``name`` (name, startswith, ...)."""
    return (name in analyzer.get('name', []) or name in analyzer.get('expected', [])
            or any(name.startswith(p) for p in analyzer.get('startswith', []))
            or any(p in name for p in analyzer.get('contains', []))
            or any(re.search(p, name) for p in analyzer.get('regex', [])))


def test_aggregator_groups_every_node_of_every_namespace_once():
    path, analyzers = _analyzers()
    assert path == 'uavbc'
    assert all(a['type'] == 'diagnostic_aggregator/GenericAnalyzer' and a['path']
               for a in analyzers.values())
    for namespace in ('', '/ub1', '/fleet/ub2'):
        for node in NODE_NAMES:
            name = namespace + '/' + node
            hits = [key for key, a in analyzers.items() if _matches(a, name)]
            assert hits == [node], (name, hits)


@pytest.fixture
def ros():
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    nodes = []
    yield context, executor, nodes
    executor.shutdown()
    for node in nodes:
        if isinstance(node, Recorder):
            node.close()
        node.destroy_node()
    rclpy.try_shutdown(context=context)


def _spin_until(executor, predicate, timeout_s):
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


def test_every_node_publishes_on_absolute_diagnostics_volatile_reliable(ros, tmp_path):
    context, executor, nodes = ros
    ns = '/diag_ub7'
    kinds = [PlannerNode, BackscatterController, ChannelSim, VehicleSim, SetpointBridge,
             Px4Bridge]
    for kind in kinds:
        nodes.append(kind(context=context, namespace=ns))
    nodes.append(Recorder(context=context, namespace=ns, parameter_overrides=[
        rclpy.parameter.Parameter('bag_dir', value=str(tmp_path / 'bag'))]))
    # a second UB: same node name in another namespace
    nodes.append(VehicleSim(context=context, namespace='/diag_ub8'))
    probe = rclpy.create_node('probe', context=context)
    nodes.append(probe)
    names = set()
    probe.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                              lambda msg: names.update(s.name for s in msg.status),
                              diagnostics_qos())
    for node in nodes:
        executor.add_node(node)
    # the recorder publishes only after a write failure; every other node periodically
    expected = {ns + '/' + n for n in NODE_NAMES if n != 'recorder'} | {'/diag_ub8/vehicle_sim'}

    def publishers():
        return {(i.node_namespace + '/' + i.node_name): i.qos_profile
                for i in probe.get_publishers_info_by_topic(DIAGNOSTICS_TOPIC)}
    assert _spin_until(executor, lambda: set(publishers()) == expected, 20.0), \
        sorted(publishers())
    for name, qos in publishers().items():
        assert qos.reliability == ReliabilityPolicy.RELIABLE, name
        assert qos.durability == DurabilityPolicy.VOLATILE, name
    # nothing is left on the relative topic of the namespace (the old layout)
    assert probe.get_publishers_info_by_topic(ns + '/diagnostics') == []
    # status name = fully qualified node name: the two vehicle_sim stay distinct
    assert _spin_until(executor, lambda: expected <= names, 20.0), sorted(expected - names)
