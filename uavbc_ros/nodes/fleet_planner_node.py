"""``planner`` of a fleet (``fleet.size`` > 1): plans every UB jointly, one namespace per UB.

The fleet is planned by the core fleet BCD (``plan_fleet``, docs/model.md "Fleets") from the
configuration file ``config_file`` (the ``fleet.*`` lists are configuration keys only, not
ROS parameters; the scalar keys can still be set as parameters).  UB k's plan and schedule
are published latched (the QoS of the single-UB planner) in UB k's namespace:

* ``ub<k>/plan`` (nav_msgs/Path) and ``ub<k>/schedule`` (uavbc_interfaces/Schedule), the
  single-UB messages of ``FleetResult.plans[k]``; every UB has the same mission start (the
  ROS time of the first publication) and the same plan_id;
* ``/diagnostics``: one status per UB named ``/ub<k>/planner`` (what the single-UB planner
  reports for its UB: plan_subscribers, schedule_subscribers, planned bits, the per-UB
  constraints) and one ``/planner`` for the fleet (time_sharing, separation, demand).

It subscribes to ``ub<k>/pose`` and ``ub<k>/energy_j``.  When UB k deviates from its plan
by more than ``replan.deviation_m`` (at most once per ``replan.min_interval_s`` of ROS time
per UB), UB k alone is replanned from ``replan.min_lookahead_slots`` slots ahead against the
others' fixed plans (core ``replan_ub``: the share the others leave in each slot, the
separation from their paths), so the time sharing and the separation of the fleet hold on
the new plans; UB k's new plan and schedule are published with the next plan_id, the
others' stay as they are.  A replan that fails or is infeasible keeps the plans (counted
in ``failed_replans`` of UB k's status).  Each UB's controller, channel and vehicle nodes run in
namespace ``ub<k>`` and see their own ``plan`` and ``schedule`` (``uavbc mission --set
fleet.size=2``, ``ros2 launch uavbc_ros uavbc.launch.py fleet_size:=2``).

One planner for the fleet, not one per UB: the time sharing (sum_k tau_{k,n} <= 1) and the
separation couple the UBs in every slot, so a UB's plan is only valid together with the
others' (docs/design.md, "Fleets").  For K = 1 the mission runs the single-UB ``planner``
(planner_node.py) with every topic name unchanged.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from uavbc_interfaces.msg import Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from . import conversions as cv
from .node_main import run_node
from .planner_node import (constraint_text, FLYABLE_CONSTRAINTS, LATCHED_QOS, POSE_QOS,
                           SCALAR_QOS)
from .qos import diagnostics_qos, DIAGNOSTICS_TOPIC
from .ros_params import config_from_node, declare_config_parameters
from ..core.config import Config, ConfigError, load_config
from ..core.evaluate import delivered_bits_per_slot
from ..core.fleet.planner import FleetResult, plan_fleet
from ..core.fleet.replan import replan_ub
from ..core.fleet.scenario import FleetScenario
from ..core.model import energy_margin_j
from ..core.planning.planner import SolverOptions


#: The single-UB planner's replan parameters (same names and defaults).
REPLAN_PARAMETERS = (
    ('replan.deviation_m', 2.0, 'replan a UB deviating more than this from its plan [m]'),
    ('replan.min_interval_s', 2.0, 'shortest ROS time between two replans of one UB [s]'),
    ('replan.min_lookahead_slots', 1, 'the replan starts this many slots ahead'),
)


def ub_namespace(k: int) -> str:
    """Namespace of UB k (``ub0``, ``ub1``, ...)."""
    return 'ub{}'.format(int(k))


class FleetPlannerNode(Node):
    """Fleet planner node; see the module docstring."""

    def __init__(self, node_name: str = 'planner', **kwargs):
        super().__init__(node_name, **kwargs)
        self.declare_parameter('config_file', '', ParameterDescriptor(
            description='YAML configuration with the fleet.* lists', read_only=True))
        self.declare_parameter('frame_id', 'map', ParameterDescriptor(
            description='frame of the plans', read_only=True))
        self.declare_parameter('pose_qos', 'sensor_data', ParameterDescriptor(
            description='QoS of the pose subscriptions', read_only=True))
        self.declare_parameter('diagnostics_period_s', 1.0, ParameterDescriptor(
            description='period of /diagnostics [s]', read_only=True))
        self.declare_parameter('mission.start_time_s', 0.0, ParameterDescriptor(
            description='mission start [s ROS time]; 0: the first publication'))
        for name, default, text in REPLAN_PARAMETERS:
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        config_file = self.get_parameter('config_file').value
        base = load_config(config_file) if config_file else None
        declare_config_parameters(self, defaults=base)
        self._cfg: Config = config_from_node(self, base)
        self._fsc = FleetScenario.from_config(self._cfg)   # ConfigError: exit 2, one line
        qos_name = self.get_parameter('pose_qos').value
        if qos_name not in POSE_QOS:
            raise ConfigError('pose_qos must be one of {}, got {!r}'.format(
                ', '.join(POSE_QOS), qos_name))
        self._frame_id = self.get_parameter('frame_id').value
        self._size = self._fsc.size
        self._lock = threading.Lock()
        self._result: FleetResult | None = None
        self._failure = ''
        self._refused = False
        self._start_s: float | None = None
        self._plan_id = -1
        self._deviation_m = [0.0] * self._size
        self._energy_j = [math.nan] * self._size
        self._pose: list[np.ndarray | None] = [None] * self._size
        self._last_replan_s = [-math.inf] * self._size
        self._replans = [0] * self._size
        self._failed_replans = [0] * self._size
        self._last_failure = [''] * self._size
        self._replanning = False
        self._replanned: tuple | None = None
        self._stamp_ns = 0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._pub_plan, self._pub_schedule = [], []
        for k in range(self._size):
            ns = ub_namespace(k)
            self._pub_plan.append(self.create_publisher(Path, ns + '/plan', LATCHED_QOS))
            self._pub_schedule.append(self.create_publisher(ScheduleMsg, ns + '/schedule',
                                                            LATCHED_QOS))
            self.create_subscription(PoseStamped, ns + '/pose',
                                     lambda msg, k=k: self._on_pose(k, msg),
                                     POSE_QOS[qos_name])
            self.create_subscription(Float64Stamped, ns + '/energy_j',
                                     lambda msg, k=k: self._on_energy(k, msg), SCALAR_QOS)
        self._pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               diagnostics_qos())
        self.create_timer(0.05, self._try_publish, clock=self._steady)
        self.create_timer(self.get_parameter('diagnostics_period_s').value,
                          self._publish_diagnostics, clock=self._steady)
        self._worker = threading.Thread(target=self._plan, daemon=True, name='fleet-plan')
        self._worker.start()
        self.get_logger().info('planning a fleet of {} UBs (N = {} slots of {:g} s)'.format(
            self._size, self._cfg.num_slots, self._cfg.scenario.slot_s))

    # --- planning ----------------------------------------------------------------------
    def _plan(self) -> None:
        try:
            result = plan_fleet(self._cfg)
        except Exception as err:    # noqa: BLE001 - reported, the node keeps running
            with self._lock:
                self._failure = 'fleet plan failed: {}'.format(' '.join(str(err).split()))
            self.get_logger().error(self._failure)
            return
        refused = [name for name, check in result.evaluation.constraints.items()
                   if name != 'demand' and not check.holds] + [
            'ub{}.{}'.format(k, name) for k, plan in enumerate(result.plans)
            for name in FLYABLE_CONSTRAINTS
            if name in plan.evaluation.constraints
            and not plan.evaluation.constraints[name].holds]
        if refused:
            # not flyable (the demand alone may fail, as for one UB): nothing is published
            with self._lock:
                self._failure = 'fleet plan not flown: {}'.format(
                    result.message or 'constraints {} do not hold'.format(', '.join(refused)))
                self._refused = True
            self.get_logger().error(self._failure)
            return
        with self._lock:
            self._result = result
        self.get_logger().info('fleet planned ({}: {:.6g} bit, closest {:.3g} m, {:.3g} s)'
                               .format(result.status.value, result.objective_bits,
                                       result.evaluation.min_separation_m,
                                       result.solve_time_s))

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _publish_ub(self, k: int, plan) -> None:
        sc = self._cfg.scenario
        self._stamp_ns = max(int(self.get_clock().now().nanoseconds), self._stamp_ns + 1)
        self._pub_plan[k].publish(cv.plan_to_path(plan.q_xy_m, sc.altitude_m, self._start_s,
                                                  sc.slot_s, self._frame_id,
                                                  stamp_ns=self._stamp_ns))
        self._pub_schedule[k].publish(cv.schedule_to_msg(cv.Schedule(
            start_time_s=self._start_s, slot_s=sc.slot_s, plan_id=self._plan_id,
            tau=np.clip(plan.tau, 0.0, 1.0),
            eta=np.clip(plan.eta, 0.0, np.nextafter(1.0, 0.0)), stamp_ns=self._stamp_ns,
            frame_id=self._frame_id)))

    def _try_publish(self) -> None:
        """Publish every UB's plan once the plan is ready and ROS time runs; replans."""
        with self._lock:
            result = self._result
            replanned, self._replanned = self._replanned, None
        if replanned is not None:
            self._adopt_replan(*replanned)
        if result is None or self._plan_id >= 0 or self.get_clock().now().nanoseconds <= 0:
            return
        pinned = float(self.get_parameter('mission.start_time_s').value)
        self._start_s = pinned if pinned > 0.0 else self._now_s()
        self._plan_id = 0
        for k, plan in enumerate(result.plans):
            self._publish_ub(k, plan)
        self.get_logger().info('plan {} published for {} UBs'.format(self._plan_id, self._size))
        self._publish_diagnostics()

    # --- replanning one UB -------------------------------------------------------------
    def _maybe_replan(self, k: int, t_s: float) -> None:
        if self._replanning or self._start_s is None or self._result is None:
            return
        if self._deviation_m[k] <= float(self.get_parameter('replan.deviation_m').value):
            return
        if t_s - self._last_replan_s[k] < float(
                self.get_parameter('replan.min_interval_s').value):
            return
        slot_s = self._cfg.scenario.slot_s
        current = int(math.floor(max(t_s - self._start_s, 0.0) / slot_s + 1e-9))
        m = current + max(int(self.get_parameter('replan.min_lookahead_slots').value), 1)
        if m >= self._cfg.num_slots:
            return
        plans = list(self._result.plans)
        plan, sc = plans[k], self._fsc.ubs[k]
        planned_now = cv.planned_xy_at(plan.q_xy_m, slot_s, t_s - self._start_s)
        position = plan.q_xy_m[m] + (self._pose[k] - planned_now)
        stored = np.concatenate([[sc.initial_energy_j],
                                 energy_margin_j(sc, plan.q_xy_m, plan.tau)])
        energy = float(stored[m])
        if math.isfinite(self._energy_j[k]):
            energy = self._energy_j[k] + float(stored[m] - stored[min(current,
                                                                      stored.size - 1)])
        energy = float(min(max(energy, 0.0), sc.capacity_j))
        self._replanning = True
        self._last_replan_s[k] = t_s
        reason = 'UB {} deviates {:.3g} m from its plan'.format(k, self._deviation_m[k])
        job = (k, m, position, energy, plans, reason)
        threading.Thread(target=self._replan_worker, args=job, daemon=True,
                         name='fleet-replan').start()

    def _replan_worker(self, k: int, m: int, position, energy: float, plans, reason: str
                       ) -> None:
        try:
            out = replan_ub(self._fsc, plans, k, m, position, energy,
                            SolverOptions.from_config(self._cfg))
            outcome = (k, out, reason, '')
        except Exception as err:    # noqa: BLE001 - reported, the plans are kept
            outcome = (k, None, reason, ' '.join(str(err).split()))
        with self._lock:
            self._replanned = outcome

    def _adopt_replan(self, k: int, out, reason: str, error: str) -> None:
        self._replanning = False
        if out is None or not out.feasible:
            self._failed_replans[k] += 1
            self._last_failure[k] = '{}: {}'.format(reason, error or out.message)
            self.get_logger().error('replan failed ({}); keeping plan {}'.format(
                self._last_failure[k], self._plan_id))
            return
        with self._lock:
            self._result = dataclasses.replace(self._result, plans=out.plans)
        self._plan_id += 1
        self._replans[k] += 1
        self._publish_ub(k, out.plans[k])
        self.get_logger().info('plan {} published for UB {} ({}; from slot {}, max sum tau '
                               '{:.6g})'.format(self._plan_id, k, reason, out.first_slot,
                                                float(np.max(np.sum([p.tau for p in out.plans],
                                                                    axis=0)))))
        self._publish_diagnostics()

    # --- inputs ------------------------------------------------------------------------
    def _on_pose(self, k: int, msg: PoseStamped) -> None:
        result, start = self._result, self._start_s
        if result is None or start is None:
            return
        t_s = cv.time_from_msg(msg.header.stamp)
        xy = np.array([msg.pose.position.x, msg.pose.position.y])
        if not np.all(np.isfinite(xy)):
            return
        planned = cv.planned_xy_at(result.plans[k].q_xy_m, self._cfg.scenario.slot_s,
                                   t_s - start)
        self._pose[k] = xy
        self._deviation_m[k] = float(np.linalg.norm(xy - planned))
        self._maybe_replan(k, t_s)

    def _on_energy(self, k: int, msg: Float64Stamped) -> None:
        self._energy_j[k] = float(msg.data)

    # --- diagnostics -------------------------------------------------------------------
    def ub_values(self, k: int) -> dict:
        """Key/values of UB k's status (the single-UB planner's names)."""
        values = {'plan_id': self._plan_id, 'ub': k, 'plan_refused': self._refused,
                  'plan_subscribers': self._pub_plan[k].get_subscription_count(),
                  'schedule_subscribers': self._pub_schedule[k].get_subscription_count(),
                  'deviation_m': self._deviation_m[k], 'replans': self._replans[k],
                  'failed_replans': self._failed_replans[k],
                  'last_failure': self._last_failure[k]}
        result = self._result
        if result is not None:
            plan = result.plans[k]
            values.update({
                'status': plan.status.value, 'feasible': bool(plan.evaluation.feasible),
                'planned_bits': float(np.sum(delivered_bits_per_slot(
                    self._fsc.ubs[k], plan.q_xy_m, plan.tau, plan.eta)))})
            for name, check in plan.evaluation.constraints.items():
                values['constraint.' + name] = constraint_text(check)
        if self._start_s is not None:
            values['mission_start_time_s'] = self._start_s
        return values

    def fleet_values(self) -> dict:
        """Key/values of the fleet status."""
        values = {'plan_id': self._plan_id, 'fleet_size': self._size}
        result = self._result
        if result is not None:
            values.update({'status': result.status.value, 'feasible': bool(result.feasible),
                           'objective_bits': float(result.objective_bits),
                           'closest_separation_m': float(result.evaluation.min_separation_m),
                           'iterations': int(result.iterations),
                           'solve_time_s': float(result.solve_time_s)})
            for name, check in result.evaluation.constraints.items():
                values['constraint.' + name] = constraint_text(check)
        return values

    def _publish_diagnostics(self) -> None:
        result = self._result
        if result is None:
            level = DiagnosticStatus.ERROR if self._failure else DiagnosticStatus.OK
            message = self._failure or 'planning'
        elif not result.feasible:
            level, message = DiagnosticStatus.WARN, result.message or 'infeasible'
        else:
            level, message = DiagnosticStatus.OK, 'plan {} ({})'.format(
                self._plan_id, result.status.value)
        root = self.get_namespace().rstrip('/')
        statuses = [cv.diagnostic_status(self.get_fully_qualified_name(), level, message,
                                         self.fleet_values())]
        for k in range(self._size):
            statuses.append(cv.diagnostic_status(
                '{}/{}/{}'.format(root, ub_namespace(k), self.get_name()), level, message,
                self.ub_values(k)))
        self._pub_diag.publish(cv.diagnostic_array(self._now_s(), statuses))


def main(args: list[str] | None = None) -> int:
    """Console script ``fleet_planner``; exit status 2 on an invalid configuration."""
    return run_node('fleet_planner', FleetPlannerNode, args, threads=2)


if __name__ == '__main__':
    sys.exit(main())
