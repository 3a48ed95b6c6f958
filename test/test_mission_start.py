"""``mission.auto_start: false``: preview plan, the ``start`` service and its refusals.

The planner runs in-process (real rclpy over DDS, real planner, wall-clock ROS time) in a
MultiThreadedExecutor, as in its ``main``.  The probe holds the vehicle 8 m away from q_I,
calls ``start`` and checks the published plan against the true constraints of the problem
that starts at the vehicle's position (``evaluate_plan``, P1/P2 constraints).
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from inprocess_ros import InProcessRos, namespace_of, wait_for
from nav_msgs.msg import Path
import numpy as np
import pytest
from std_srvs.srv import Trigger
from uavbc_interfaces.msg import Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.core.config import Config
from uavbc_ros.core.evaluate import evaluate_plan
from uavbc_ros.core.model import Scenario
from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.planner_node import LATCHED_QOS, POSE_QOS, SCALAR_QOS
from uavbc_ros.nodes.qos import diagnostics_qos, DIAGNOSTICS_TOPIC

pytestmark = pytest.mark.ros

DURATION_S = 60.0
ALTITUDE_M = 8.0
Q_I = np.array([0.0, 10.0])      # scenario.start_xy_m default
HELD_XY_M = np.array([0.0, 18.0])  # 8 m from q_I
LEAD_S = 3.0


class Ros(InProcessRos):
    """In-process ROS (inprocess_ros) recording plan, schedule, preview and diagnostics."""

    def __init__(self, namespace: str):
        """Start the context and its probe, subscribed to the planner's topics."""
        super().__init__(namespace)
        self.got = {'plan': [], 'schedule': [], 'plan/preview': [], 'diagnostics': []}
        for topic, kind in (('plan', Path), ('schedule', ScheduleMsg),
                            ('plan/preview', Path)):
            self.probe.create_subscription(kind, topic, self.got[topic].append, LATCHED_QOS)
        self.probe.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                       self.got['diagnostics'].append, diagnostics_qos())


@pytest.fixture
def ros(request):
    env = Ros(namespace_of(request))
    yield env
    env.close()


def call(ros, service='start', timeout_s=120.0):
    client = ros.probe.create_client(Trigger, service)
    assert client.wait_for_service(timeout_sec=20.0), 'no {} service'.format(service)
    return client.call(Trigger.Request(), timeout_sec=timeout_s)


def test_start_plans_from_the_held_vehicle_and_meets_every_true_constraint(ros):
    planner = ros.add_planner(scenario__duration_s=DURATION_S,
                              scenario__altitude_m=ALTITUDE_M, resume__wait_s=0.2,
                              mission__auto_start=False, mission__start_lead_s=LEAD_S)
    # the preview is published, nothing on `plan`: the mission waits for `start`
    assert wait_for(lambda: ros.got['plan/preview']), 'no preview plan'
    preview = cv.path_to_plan(ros.got['plan/preview'][-1])
    np.testing.assert_allclose(preview.q_xy_m[0], Q_I, atol=1e-9)
    assert planner.mission_state() == 'waiting for start'
    assert wait_for(lambda: any(cv.diagnostic_values(d.status[0]).get('mission_state') ==
                                'waiting for start' for d in ros.got['diagnostics']), 60.0)
    assert not ros.got['plan'] and planner.diagnostic_values()['plan_id'] == -1

    # no pose yet: refused with the reason
    response = call(ros)
    assert not response.success and 'no pose' in response.message, response.message

    pose_pub = ros.probe.create_publisher(PoseStamped, 'pose', POSE_QOS['sensor_data'])
    energy_pub = ros.probe.create_publisher(Float64Stamped, 'energy_j', SCALAR_QOS)
    stored_j = 2.0e-4

    def hold():
        pose_pub.publish(cv.pose_to_msg([HELD_XY_M[0], HELD_XY_M[1], ALTITUDE_M], time.time()))
        energy_pub.publish(cv.stamped_msg(stored_j, time.time()))
    assert wait_for(lambda: planner._pose is not None and planner._energy_j is not None,
                    20.0, every=hold)

    called_s = time.time()
    response = call(ros)
    assert response.success, response.message
    assert wait_for(lambda: ros.got['plan'] and ros.got['schedule'], 60.0)
    plan = cv.path_to_plan(ros.got['plan'][-1])
    schedule = cv.schedule_from_msg(ros.got['schedule'][-1])
    # the plan begins at the vehicle's position, t0 = call time + lead (or later)
    np.testing.assert_allclose(plan.q_xy_m[0], HELD_XY_M, atol=1e-6)
    assert called_s + LEAD_S - 0.5 <= schedule.start_time_s <= time.time() + LEAD_S
    assert plan.start_time_s == pytest.approx(schedule.start_time_s, abs=1e-6)
    # every true constraint of the problem from (held position, stored energy) to q_F
    cfg = Config.from_flat({'scenario.duration_s': DURATION_S,
                            'scenario.altitude_m': ALTITUDE_M,
                            'scenario.start_xy_m': HELD_XY_M.tolist(),
                            'buffer.initial_energy_j': stored_j})
    ev = evaluate_plan(Scenario.from_config(cfg), plan.q_xy_m, schedule.tau, schedule.eta)
    failed = {name: c.max_violation for name, c in ev.constraints.items() if not c.holds}
    assert not failed, failed
    assert ev.objective_bits > 0.0
    assert planner.mission_state() == 'running'

    # a second start on a running mission is refused
    response = call(ros)
    assert not response.success and 'already running' in response.message, response.message


def test_start_refused_when_q_f_is_out_of_reach(ros):
    # V_max * T = 0.5 m/s * 30 s = 15 m < |q_F - pose| = 20 m
    planner = ros.add_planner(scenario__duration_s=30.0, scenario__max_speed_mps=0.5,
                              scenario__altitude_m=ALTITUDE_M, scenario__start_xy_m=[20.0, 10.0],
                              resume__wait_s=0.2, mission__auto_start=False)
    pose_pub = ros.probe.create_publisher(PoseStamped, 'pose', POSE_QOS['sensor_data'])
    assert wait_for(lambda: planner._pose is not None, 20.0, every=lambda: pose_pub.publish(
        cv.pose_to_msg([0.0, 10.0, ALTITUDE_M], time.time())))
    response = call(ros)
    assert not response.success
    assert 'cannot be reached in time' in response.message and '15 m' in response.message, \
        response.message
    assert planner.mission_state() == 'waiting for start'
    assert not ros.got['plan']


def test_auto_start_default_has_no_start_service(ros):
    planner = ros.add_planner(scenario__duration_s=DURATION_S, scenario__altitude_m=ALTITUDE_M,
                              resume__wait_s=0.2)
    assert wait_for(lambda: planner.diagnostic_values()['plan_id'] == 0, 60.0)
    assert planner.mission_state() == 'running'
    names = [n for n, _ in ros.probe.get_service_names_and_types()]
    assert ros.namespace + '/replan' in names or wait_for(
        lambda: ros.namespace + '/replan' in
        [n for n, _ in ros.probe.get_service_names_and_types()], 60.0)
    assert ros.namespace + '/start' not in [
        n for n, _ in ros.probe.get_service_names_and_types()]
