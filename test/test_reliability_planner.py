"""Bad messages against a running ``planner`` process, tested from outside over DDS.

The planner runs as its own process; the probe publishes NaN, wrong-frame, stale, future
and out-of-order poses, NaN and negative ``energy_j``, and malformed ``plan``/``schedule``
messages.  The planner rejects them (counted per topic in its diagnostics,
``rejected.<topic>``), stays alive, keeps its latched plan (a late subscriber still gets
plan 0 unchanged), answers the ``replan`` service with a new full-horizon plan of the same
mission start and slot count, and rejects an out-of-range parameter set with its reason.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
from process_harness import NodeProcess, Probe
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from std_srvs.srv import Trigger
from uavbc_interfaces.msg import Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.qos import (diagnostics_qos, DIAGNOSTICS_TOPIC, latched_qos, sensor_qos,
                                 stream_qos)

pytestmark = pytest.mark.ros


def planner_diag(msg):
    for status in msg.status:
        if status.name.endswith('planner'):
            return cv.diagnostic_values(status)
    return None


def schedule_or_none(msg):
    try:
        return cv.schedule_from_msg(msg)
    except ValueError:   # the malformed schedule this test publishes itself
        return None


def call(probe, srv_type, name, request, timeout_s=60.0):
    client = probe.node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=30.0), name
    future = client.call_async(request)
    assert probe.spin_until(future.done, timeout_s), 'no answer from ' + name
    return future.result()


@pytest.fixture
def planner(tmp_path):
    proc = NodeProcess('planner', tmp_path, {'scenario.duration_s': 30.0,
                                             'diagnostics_period_s': 0.2,
                                             'replan.deviation_m': 1e4})
    proc.start()
    yield proc
    assert proc.stop() == 0, proc.log()


def test_planner_rejects_bad_messages_and_keeps_its_plan(planner):
    probe = Probe('planner_probe')
    try:
        plans = probe.record('plan', cv.Path, latched_qos())
        got = probe.record('schedule', ScheduleMsg, latched_qos(),
                           convert=schedule_or_none)

        class Good:
            def __getitem__(self, index):
                return [x for x in got if x[1] is not None][index]

            def __len__(self):
                return len([x for x in got if x[1] is not None])
        schedules = Good()
        diags = probe.record(DIAGNOSTICS_TOPIC, DiagnosticArray, diagnostics_qos(),
                             convert=planner_diag)
        assert probe.spin_until(lambda: plans and schedules, 60.0), planner.log()
        first = schedules[-1][1]
        pose_pub = probe.node.create_publisher(PoseStamped, 'pose', sensor_qos())
        energy_pub = probe.node.create_publisher(Float64Stamped, 'energy_j', stream_qos())
        plan_pub = probe.node.create_publisher(cv.Path, 'plan', latched_qos())
        sched_pub = probe.node.create_publisher(ScheduleMsg, 'schedule', latched_qos())
        probe.spin_until(lambda: pose_pub.get_subscription_count() > 0
                         and energy_pub.get_subscription_count() > 0, 20.0)

        def bad_inputs():
            now = probe.now_s()
            for xyz, stamp, frame in [((math.nan, 0.0, 10.0), now, 'map'),
                                      ((1.0, 1.0, 10.0), now, 'odom'),
                                      ((1.0, 1.0, 10.0), now - 60.0, 'map'),
                                      ((1.0, 1.0, 10.0), now + 60.0, 'map')]:
                pose_pub.publish(cv.pose_to_msg(xyz, stamp, frame_id=frame))
            energy_pub.publish(cv.stamped_msg(math.nan, now))
            energy_pub.publish(cv.stamped_msg(-1.0, now))
        # the planner's own plan/schedule writers stay; a malformed second writer is ignored
        empty = cv.Path()
        empty.header.frame_id = 'map'
        plan_pub.publish(empty)
        sched_pub.publish(ScheduleMsg(tau=[1.0, 2.0]))

        def rejected(topic):
            values = [d for _, d in diags if d is not None]
            return int(values[-1].get('rejected.' + topic, 0)) if values else 0
        assert probe.spin_until(lambda: rejected('pose') >= 4 and rejected('energy_j') >= 2,
                                30.0, every=bad_inputs), (diags[-1:], planner.log())
        assert 'ignored pose: ' in planner.log()   # the shared pose input's log line
        assert planner.alive()
        # out of order: a good pose, then one stamped earlier (best effort: the pair is sent
        # again on every turn; the count is read once the bad inputs still in flight and
        # their diagnostics, every 0.2 s, are in)
        probe.spin_for(1.0)
        before = rejected('pose')

        def out_of_order():
            now = probe.now_s()
            pose_pub.publish(cv.pose_to_msg((0.0, 10.0, 10.0), now))
            pose_pub.publish(cv.pose_to_msg((0.0, 10.0, 10.0), now - 0.5))
        assert probe.spin_until(lambda: rejected('pose') > before, 10.0, every=out_of_order)
        # the latched plan is unchanged: a late subscriber gets plan 0
        late = Probe('late_probe')
        try:
            late_sched = late.record('schedule', ScheduleMsg, latched_qos(),
                                     convert=schedule_or_none)
            assert late.spin_until(lambda: any(s is not None and s.plan_id == first.plan_id
                                               for _, s in late_sched), 20.0)
            kept = [s for _, s in late_sched if s is not None and s.plan_id == first.plan_id]
            np.testing.assert_array_equal(kept[0].tau, first.tau)
        finally:
            late.close()
        # the replan service still answers with a new full-horizon plan of the same mission
        answer = call(probe, Trigger, 'replan', Trigger.Request())
        assert answer.success, answer.message
        assert probe.spin_until(lambda: schedules[-1][1].plan_id > first.plan_id, 30.0)
        new = schedules[-1][1]
        assert new.start_time_s == first.start_time_s and new.num_slots == first.num_slots
        # an out-of-range parameter set is rejected with its reason; no replan follows
        count = len(schedules)
        result = call(probe, SetParameters, '/planner/set_parameters', SetParameters.Request(
            parameters=[ParameterMsg(name='backscatter.eta_max', value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE, double_value=1.5))])).results[0]
        assert not result.successful and 'backscatter.eta_max' in result.reason
        probe.spin_for(1.0)
        assert len(schedules) == count
        assert planner.alive()
    finally:
        probe.close()
