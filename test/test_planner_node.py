"""The planner node in-process (real rclpy and DDS, real planner), with parameter overrides.

The node runs in a MultiThreadedExecutor on a background thread (as in its ``main``), next
to a probe node that subscribes late, sets parameters and calls the ``replan`` service.
Wall-clock ROS time (no sim time): the scenario is long enough (60 s) for the tests.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from inprocess_ros import InProcessRos, namespace_of, wait_for
from nav_msgs.msg import Path
import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.planner_node import LATCHED_QOS, POSE_QOS
from uavbc_ros.nodes.qos import diagnostics_qos, DIAGNOSTICS_TOPIC

pytestmark = pytest.mark.ros

DURATION_S = 60.0
SLOT_S = 0.5


class Ros(InProcessRos):
    """In-process ROS (inprocess_ros) with the planner's latched topics recorded."""

    def __init__(self, namespace: str):
        """Start the context and its probe; nothing is subscribed yet (:meth:`subscribe`)."""
        super().__init__(namespace)
        self.received = {'plan': [], 'schedule': [], 'diagnostics': []}

    def subscribe(self):
        """Late-joining subscriptions to the planner's latched topics."""
        self.probe.create_subscription(Path, 'plan', self.received['plan'].append, LATCHED_QOS)
        self.probe.create_subscription(ScheduleMsg, 'schedule',
                                       self.received['schedule'].append, LATCHED_QOS)
        self.probe.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                       self.received['diagnostics'].append, diagnostics_qos())


@pytest.fixture
def ros(request):
    # One namespace per test: nothing latched by another test can reach this one.
    env = Ros(namespace_of(request))
    yield env
    env.close()


@pytest.fixture
def planner(ros):
    node = ros.add_planner(scenario__duration_s=DURATION_S, scenario__altitude_m=8.0,
                           resume__wait_s=0.2)
    assert wait_for(lambda: node.diagnostic_values()['plan_id'] == 0), 'no initial plan'
    return node


def test_late_subscriber_gets_plan_schedule_and_diagnostics(ros, planner):
    ros.subscribe()
    assert wait_for(lambda: all(ros.received.values()), 60.0), 'latched data not received'
    n1 = int(DURATION_S / SLOT_S) + 1
    plan = cv.path_to_plan(ros.received['plan'][-1])
    assert plan.q_xy_m.shape == (n1, 2)
    assert plan.altitude_m == 8.0
    assert plan.slot_s == pytest.approx(SLOT_S)
    np.testing.assert_allclose(plan.q_xy_m[0], [0.0, 10.0], atol=1e-6)
    np.testing.assert_allclose(plan.q_xy_m[-1], [20.0, 10.0], atol=1e-6)
    sched = cv.schedule_from_msg(ros.received['schedule'][-1], eta_max=0.5,
                                 expected_slots=n1 - 1)
    assert sched.plan_id == 0
    # float64 seconds since the epoch resolve 2.4e-7 s; the Path stamps are integer ns
    assert sched.start_time_s == pytest.approx(plan.start_time_s, abs=1e-6)
    # one plan stamp on both (exact, in ns), and the plan's frame on the schedule
    assert sched.stamp_ns is not None and sched.stamp_ns == plan.stamp_ns
    assert sched.frame_id == 'map'
    # Mission start = ROS (wall) time of the first publication: seconds to a minute ago on
    # a loaded machine (the waits above, up to 2 min); the bound catches another time base
    # (sim time 0, ms) without timing the planner
    assert abs(sched.start_time_s - time.time()) < 600.0
    # the diagnostics latched at the time of matching may be those of 'planning' (a slow
    # initial solve publishes them in between): wait for the plan's
    assert wait_for(lambda: 'feasible' in cv.diagnostic_values(
        ros.received['diagnostics'][-1].status[0]), 60.0)
    status = ros.received['diagnostics'][-1].status[0]
    assert status.name == ros.namespace + '/planner'
    assert cv.diagnostic_level(status) == DiagnosticStatus.OK[0]
    values = cv.diagnostic_values(status)
    assert values['feasible'] == 'true'
    assert float(values['planned_bits']) > 0.0
    for name in ('speed', 'endpoints', 'energy_causality', 'caching', 'demand'):
        assert values['constraint.' + name].startswith('holds'), name
    assert int(values['iterations']) >= 1 and float(values['solve_time_s']) > 0.0


def test_rejected_parameter_changes_leave_everything_as_it_was(ros, planner):
    before = planner.get_parameter('scenario.altitude_m').value
    cases = [
        (Parameter('scenario.altitude_m', value=-3.0), 'scenario.altitude_m'),
        (Parameter('scenario.altitude_m', value=0.0), 'scenario.altitude_m must be'),
        (Parameter('harvest.model', value='cubic'), 'harvest.model must be one of'),
        (Parameter('scenario.slot_s', value=0.25), 'read-only'),
        (Parameter('scenario.start_xy_m', value=[1.0, 2.0, 3.0]), 'scenario.start_xy_m'),
        (Parameter('pose_qos', value='fast'), 'read-only'),
    ]
    for param, reason in cases:
        result = planner.set_parameters([param])[0]
        assert not result.successful, param.name
        assert reason in result.reason, (param.name, result.reason)
    # An atomic set with one bad value changes nothing.
    result = planner.set_parameters_atomically([
        Parameter('radio.source_power_w', value=8.0),
        Parameter('backscatter.eta_max', value=1.5)])
    assert not result.successful and 'backscatter.eta_max' in result.reason
    assert planner.get_parameter('radio.source_power_w').value == 5.0
    assert planner.get_parameter('scenario.altitude_m').value == before
    time.sleep(0.5)
    assert planner.diagnostic_values()['plan_id'] == 0


def test_accepted_parameter_change_replans(ros, planner):
    ros.subscribe()
    result = planner.set_parameters([Parameter('scenario.altitude_m', value=9)])[0]
    assert result.successful, result.reason
    assert planner.get_parameter('scenario.altitude_m').value == 9.0
    assert wait_for(lambda: planner.diagnostic_values()['plan_id'] == 1)
    # the plan id is set before the replan count and reason: wait for those too
    assert wait_for(lambda: planner.diagnostic_values()['replans'] == 1, 60.0)
    values = planner.diagnostic_values()
    assert values['last_replan_reason'].startswith('parameter change: scenario.altitude_m')
    assert wait_for(lambda: ros.received['plan'] and cv.path_to_plan(
        ros.received['plan'][-1]).altitude_m == 9.0, 60.0)
    # The path and the schedule are two topics: neither's delivery waits for the other's.
    assert wait_for(lambda: ros.received['schedule'] and cv.schedule_from_msg(
        ros.received['schedule'][-1]).plan_id == 1, 60.0), 'the schedule of plan 1 did not arrive'
    # plans 0 and 1 share t0, slot_s and N; their plan stamps tell them apart, exactly
    plans = {cv.path_to_plan(m).stamp_ns: cv.path_to_plan(m) for m in ros.received['plan']}
    scheds = [cv.schedule_from_msg(m) for m in ros.received['schedule']]
    assert [s.plan_id for s in scheds][-1] == 1
    assert scheds[-1].stamp_ns in plans and plans[scheds[-1].stamp_ns].altitude_m == 9.0
    stamps = [s.stamp_ns for s in scheds]
    assert stamps == sorted(stamps) and len(set(stamps)) == len({s.plan_id for s in scheds})
    assert len({s.start_time_s for s in scheds}) == 1
    # the markers of the current plan (module uavbc_ros.nodes.markers; test_viz_markers.py)
    specs = planner.marker_specs()
    assert specs[0].stamp_ns == scheds[-1].stamp_ns
    assert {m.ns for m in specs} >= {'source', 'destination', 'q_I', 'q_F', 'plan', 'hover',
                                     'hover_text', 'labels'}
    assert any(m.text == 'q_F (plan 1)' for m in specs)


def test_replan_service_and_failed_replan_keeps_last_plan(ros, planner):
    client = ros.probe.create_client(Trigger, 'replan')
    assert client.wait_for_service(timeout_sec=10.0)
    response = client.call(Trigger.Request(), timeout_sec=60.0)
    assert response.success, response.message
    assert 'plan 1 published' in response.message
    good = planner.diagnostic_values()
    # A demand that cannot be met: the replan is infeasible and the plan stays.
    result = planner.set_parameters([Parameter('cache.demand_bits', value=1e13)])[0]
    assert result.successful
    assert wait_for(lambda: planner.diagnostic_values()['failed_replans'] == 1)
    response = client.call(Trigger.Request(), timeout_sec=60.0)
    assert not response.success
    assert 'demand' in response.message and 'keeping plan 1' in response.message
    values = planner.diagnostic_values()
    assert values['plan_id'] == 1 and values['failed_replans'] == 2
    assert values['planned_bits'] == good['planned_bits']
    assert 'demand' in values['last_failure']


def test_bad_poses_are_rejected_and_a_deviation_triggers_a_replan(ros, planner):
    pub = ros.probe.create_publisher(PoseStamped, 'pose', POSE_QOS['sensor_data'])
    assert wait_for(lambda: pub.get_subscription_count() >= 1, 60.0)
    now = time.time()
    bad = [cv.pose_to_msg([math.nan, 0.0, 8.0], now),
           cv.pose_to_msg([0.0, 10.0, 8.0], now, frame_id='odom'),
           cv.pose_to_msg([0.0, 10.0, 8.0], now - 30.0)]
    for _ in range(200):  # best effort: repeat until every kind arrived
        for msg in bad:
            pub.publish(msg)
        if planner.diagnostic_values().get('rejected.pose', 0) >= 3:
            break
        time.sleep(0.1)
    assert planner.diagnostic_values().get('rejected.pose', 0) >= 3
    assert planner.diagnostic_values()['plan_id'] == 0
    # 40 m off the plan: replan from the displaced position.
    for _ in range(50):
        pub.publish(cv.pose_to_msg([0.0, 50.0, 8.0], time.time()))
        if planner.diagnostic_values()['plan_id'] >= 1:
            break
        time.sleep(0.1)
    # a replan solves in this process, which shares 2 loaded cores: a deadline, not a bound
    assert wait_for(lambda: planner.diagnostic_values()['plan_id'] >= 1, 120.0)
    assert wait_for(lambda: planner.diagnostic_values()['last_replan_reason'].startswith(
        'deviation'), 30.0), planner.diagnostic_values()['last_replan_reason']
    values = planner.diagnostic_values()
    assert values['max_deviation_m'] > 30.0
    # Out of order: older than the last accepted pose, but not stale.
    before = planner.diagnostic_values()['rejected.pose']
    for _ in range(200):
        # stamped now on every turn: a stamp taken once before the loop grows stale while
        # the loop runs (slowly, on a loaded machine), and a stale pose is rejected too
        last = time.time()
        pub.publish(cv.pose_to_msg([0.0, 50.0, 8.0], last))
        pub.publish(cv.pose_to_msg([0.0, 50.0, 8.0], last - 0.3))
        if planner.diagnostic_values()['rejected.pose'] > before:
            break
        time.sleep(0.05)
    assert planner.diagnostic_values()['rejected.pose'] > before


def test_markers_are_latched_for_a_late_subscriber(ros, planner):
    """With visualization_msgs installed: `markers` of plan 0 in map, valid, then the UB."""
    msgs = pytest.importorskip('visualization_msgs.msg')
    got = []
    ros.probe.create_subscription(msgs.MarkerArray, 'markers', got.append, LATCHED_QOS)
    assert wait_for(lambda: got, 15.0), 'no latched markers'
    markers = got[-1].markers
    assert markers[0].action == msgs.Marker.DELETEALL
    keys = [(m.ns, m.id) for m in markers]
    assert len(keys) == len(set(keys))
    assert {m.header.frame_id for m in markers} == {'map'}
    for m in markers[1:]:
        assert m.action == msgs.Marker.ADD
        assert all(0.0 <= c <= 1.0 for c in (m.color.r, m.color.g, m.color.b, m.color.a))
        assert all(math.isfinite(v) for p in m.points for v in (p.x, p.y, p.z))
    plan = planner.marker_specs()
    assert [k for k in keys if k[0] != 'ub'] == [(s.ns, s.id) for s in plan if s.ns != 'ub']
    # a pose: the UB marker follows within a diagnostics period
    pub = ros.probe.create_publisher(PoseStamped, 'pose', POSE_QOS['sensor_data'])
    assert wait_for(lambda: pub.get_subscription_count() >= 1, 10.0)

    def ub_shown():
        pub.publish(cv.pose_to_msg([0.5, 9.5, 8.0], time.time()))
        return any(m.ns == 'ub' and abs(m.pose.position.x - 0.5) < 1e-9
                   for m in got[-1].markers)
    assert wait_for(ub_shown, 15.0), 'the UB marker did not appear'


def test_a_destroyed_planner_leaves_the_ros_graph(request):
    """``destroy_node`` takes the planner out of the graph, replan_action server and all.

    rclpy's ``Node.destroy_node`` leaves waitables alone, and the action server holds the
    node's handle: the planner stayed discoverable in the process, and a later
    ``uavbc mission`` refused the domain ("uavbc node(s) planner already running").
    """
    namespace = namespace_of(request)
    watcher = Ros('/graph_watcher')
    try:
        def planner_seen():
            return ('planner', namespace) in watcher.probe.get_node_names_and_namespaces()
        env = Ros(namespace)
        try:
            node = env.add_planner(scenario__duration_s=DURATION_S, resume__wait_s=0.2)
            assert wait_for(lambda: node.diagnostic_values()['plan_id'] == 0), 'no plan'
            assert wait_for(planner_seen, 60.0), 'the watcher never discovered the planner'
        finally:
            env.close()
        assert wait_for(lambda: not planner_seen(), 30.0), 'the planner is still in the graph'
    finally:
        watcher.close()
