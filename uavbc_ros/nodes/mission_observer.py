"""In-process node of ``uavbc mission``: publishes /clock and observes the mission topics.

Not a console script: :mod:`uavbc_ros.commands.mission` creates it in its own rclpy
context.  It uses wall-clock ROS time itself (it is the clock source) and records:

* every ``plan`` / ``schedule`` (latched), to know the mission start/end, the planned bits
  (evaluated with the core model) and the number of replans (plan_id increments);
* ``pose``: distance from the plan in force (linear between q_n and q_{n+1}, as the
  vehicle's reference) and the speed between consecutive poses;
* ``energy_j`` (statistics in the mission window, negative samples), ``delivered_bits``
  (last value);
* the planner's status on ``/diagnostics`` (failed replans, status);
* in lockstep, ``lockstep/ack`` (the ROS time each simulated node has fully processed),
  which the runner waits for before the next ``/clock`` step.

Foreign planners (issue 20 D12): :meth:`MissionObserver.domain_busy` tells whether other
uavbc nodes or publishers of ``plan`` / ``schedule`` are on the domain before the mission
starts; :meth:`MissionObserver.foreign_planner` whether another planner appeared since: a
schedule or plan whose mission start differs from the first schedule's, a plan_id that goes
back, or a publisher of ``plan`` / ``schedule`` other than the first one seen (by endpoint
GID).  Such schedules and plans are kept out of the summary, so ``replans`` (never
negative) and the planned bits are those of the mission's own planner.

The summary uses the key names and definitions of ``uavbc report``
(:mod:`uavbc_ros.analysis.vocabulary`), with the older names as aliases.
The poses are also kept (stamp, x, y) for ``as_flown_bits``: the final schedule (slots
before a replan are copied from the plan they were flown with) executed with the model on
the positions actually flown, including the energy buffer rule of eqs. 7-8 (harvest in
1 - tau, spend P_c in tau, a phase the buffer cannot pay for shortened as by the
controller); ``as_flown_unlimited_bits`` counts the full backscatter windows instead
(:func:`uavbc_ros.core.execution.stamped.as_flown_bits`).
"""

from __future__ import annotations

import math
import threading
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header
from uavbc_interfaces.msg import Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from . import conversions as cv
from .lockstep import ack_qos, ACK_TOPIC, clear_report_from_msg, clock_qos, plan_report_from_msg
from .plan_intake import plan_from_cdr
from .planner_node import LATCHED_QOS, POSE_QOS, SCALAR_QOS
from .qos import DIAGNOSTICS_TOPIC
from ..analysis.vocabulary import (energy_stats, mission_window_s, replans_from_plan_ids,
                                   with_mission_aliases)
from ..core.config import Config
from ..core.evaluate import delivered_bits_per_slot
from ..core.execution.energy_buffer import BufferParams
from ..core.execution.stamped import as_flown_bits
from ..core.model import downlink_rate_bps, harvest_power_w, Scenario
from ..core.model.acceleration import peak_accel_mps2

CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
DIAG_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
#: Pose subscription in lockstep: reliable and deep, so that no flown pose is missed.
LOCKSTEP_POSE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE,
                               history=HistoryPolicy.KEEP_LAST)
#: Poses closer in time than this are not used for the speed estimate [s].
MIN_SPEED_DT_S = 1e-3
#: DiagnosticStatus.WARN as a number.
WARN_LEVEL = DiagnosticStatus.WARN[0]
#: Topics only the mission's own planner publishes.
PLANNER_TOPICS = ('plan', 'schedule')
#: Node names of uavbc (the runner's own observer is ``uavbc_mission``).
UAVBC_NODE_NAMES = frozenset({'planner', 'backscatter_controller', 'channel_sim',
                              'vehicle_sim', 'recorder', 'setpoint_bridge', 'px4_bridge',
                              'uavbc_mission'})
#: Largest difference of mission start between the schedules of one mission [s] (as the
#: controller's default ``schedule_timing_tol_s``).
START_TOL_S = 1e-3


class MissionObserver(Node):
    """Clock source and passive observer of one mission (module docstring)."""

    def __init__(self, cfg: Config, context: Context, lockstep: bool = False,
                 namespace: str | None = None):
        # namespace: UB k's ``ub<k>`` in a fleet mission (every topic below is relative)
        super().__init__('uavbc_mission', context=context, namespace=namespace)
        self.cfg = cfg
        self.lockstep = lockstep
        self._acks: dict[str, float] = {}
        self._plan_reports: dict[str, int] = {}   # node -> latest plan stamp reported [ns]
        self._clears: dict[str, float] = {}   # node -> latest clear report [s] (lockstep)
        self._ack_cond = threading.Condition()
        self._pose_log: list[tuple[float, float, float]] = []
        self._sc = Scenario.from_config(cfg)
        self._lock = threading.Lock()
        self._frozen = False
        self._completed = False
        self._plans: list[cv.PathPlan] = []
        self._schedules: list[cv.Schedule] = []
        self._first_pair: tuple[cv.PathPlan, cv.Schedule] | None = None
        self._last_pose: tuple[float, np.ndarray] | None = None
        self._poses = 0
        self._dev_max = 0.0
        self._dev_sum = 0.0
        self._dev_n = 0
        self._dev_stamp = -math.inf   # stamp of the last pose counted [s]
        self._speed_max = 0.0
        self._energy_min = math.inf
        self._energy_last = math.nan
        self._energy_negative = 0
        self._energy_log: list[tuple[float, float]] = []    # (stamp, J)
        self._delivered = math.nan
        self._delivered_stamp_s = -math.inf
        self._energy_stamp_s = -math.inf
        self._planner_diag: dict[str, str] = {}
        self._rejected: dict[str, int] = {}
        self._foreign = ''
        self._own_gids: dict[str, set[bytes]] = {}
        self._recording_failure = ''
        # lockstep: every step must reach every node (reliable; a reliable writer serves the
        # nodes' best-effort time sources too) and every pose must be seen for as_flown_bits
        self._pub_clock = self.create_publisher(Clock, '/clock',
                                                clock_qos() if lockstep else CLOCK_QOS)
        # raw: a big plan is read from its bytes in milliseconds (plan_intake), not turned
        # into 100 000 Python objects on the thread that also takes the lockstep reports
        self.create_subscription(Path, 'plan', self._on_plan, LATCHED_QOS, raw=True)
        self.create_subscription(ScheduleMsg, 'schedule', self._on_schedule, LATCHED_QOS)
        self.create_subscription(PoseStamped, 'pose', self._on_pose,
                                 LOCKSTEP_POSE_QOS if lockstep else POSE_QOS['sensor_data'])
        if lockstep:
            self.create_subscription(Header, ACK_TOPIC, self._on_ack, ack_qos())
        self.create_subscription(Float64Stamped, 'energy_j', self._on_energy, SCALAR_QOS)
        self.create_subscription(Float64Stamped, 'delivered_bits', self._on_delivered,
                                 SCALAR_QOS)
        # /diagnostics is shared by every namespace: only this namespace's planner counts
        self._planner_status_name = self.get_namespace().rstrip('/') + '/planner'
        self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diag, DIAG_QOS)

    # --- clock and graph (called from the runner's threads) ---------------------------
    def publish_clock(self, t_s: float) -> None:
        """Publish /clock = t_s."""
        self._pub_clock.publish(Clock(clock=cv.time_to_msg(t_s)))

    def acks(self) -> dict[str, float]:
        """Latest ROS time each lockstep node reported as processed."""
        with self._ack_cond:
            return dict(self._acks)

    def wait_acks(self, names: set[str], t_s: float, timeout_s: float) -> set[str]:
        """Wait up to ``timeout_s`` (wall) until every node of ``names`` has processed t_s.

        Returns the nodes still missing (empty when all reported).
        """
        return self.wait_acks_until({name: t_s for name in names}, timeout_s)

    def wait_acks_until(self, required: dict[str, float], timeout_s: float,
                        cleared: dict[str, float] | None = None) -> set[str]:
        """Wait up to ``timeout_s`` (wall) until each node has processed its time.

        ``required`` maps node name -> ROS time; returns the nodes still missing.  A node
        of ``cleared`` (name -> ROS time) also counts once it has sent a clear report of at
        least that time (:mod:`.lockstep`: it has nothing but an ack to do in the step).
        """
        cleared = cleared or {}

        def missing() -> set[str]:
            return {n for n, t_s in required.items()
                    if self._acks.get(n, -math.inf) < t_s - 1e-9
                    and not (n in cleared
                             and self._clears.get(n, -math.inf) >= cleared[n] - 1e-9)}
        with self._ack_cond:
            self._ack_cond.wait_for(lambda: not missing(), timeout=timeout_s)
            return missing()

    def pose_log(self) -> np.ndarray:
        """Every pose received, as rows (stamp [s], x [m], y [m]); shape (P, 3)."""
        with self._lock:
            return np.asarray(self._pose_log, dtype=float).reshape(-1, 3)

    def delivered_stamp_s(self) -> float:
        """Stamp of the latest ``delivered_bits`` received (-inf before the first)."""
        with self._lock:
            return self._delivered_stamp_s

    def plan_reports(self) -> dict[str, int]:
        """Latest plan stamp [ns] each lockstep node reported (published or adopted)."""
        with self._ack_cond:
            return dict(self._plan_reports)

    def wait_plans(self, source: str, consumers: set[str], timeout_s: float) -> set[str]:
        """Wait up to ``timeout_s`` until ``consumers`` hold the latest plan of ``source``.

        ``source`` (the planner) reports each plan it publishes; every consumer must have
        reported a plan stamp at least as recent, and this observer must have received the
        schedule of that plan.  Returns the consumers still missing (this node's own name
        when its schedule is missing), empty when none is.
        """
        def missing() -> set[str]:
            need = self._plan_reports.get(source)
            if need is None:
                return set()
            out = {n for n in consumers if self._plan_reports.get(n, -1) < need}
            with self._lock:
                got = self._schedules[-1].stamp_ns if self._schedules else None
            if got is None or got < need:
                out.add(self.get_name())
            return out
        with self._ack_cond:
            self._ack_cond.wait_for(lambda: not missing(), timeout=timeout_s)
            return missing()

    def _on_ack(self, msg: Header) -> None:
        report = plan_report_from_msg(msg)
        if report is not None:
            with self._ack_cond:
                if report[1] > self._plan_reports.get(report[0], -1):
                    self._plan_reports[report[0]] = report[1]
                    self._ack_cond.notify_all()
            return
        clear = clear_report_from_msg(msg)
        if clear is not None:
            with self._ack_cond:
                if clear[1] > self._clears.get(clear[0], -math.inf):
                    self._clears[clear[0]] = clear[1]
                    self._ack_cond.notify_all()
            return
        name, t_s = cv.lockstep_ack_from_msg(msg)
        with self._ack_cond:
            if t_s > self._acks.get(name, -math.inf):
                self._acks[name] = t_s
                self._ack_cond.notify_all()

    def node_names(self) -> set[str]:
        """Names of the nodes currently discovered."""
        return set(self.get_node_names())

    def subscriber_nodes(self, topic: str) -> set[str]:
        """Names of the nodes with a subscription to ``topic`` (relative name)."""
        name = self.resolve_topic_name(topic)
        return {info.node_name for info in self.get_subscriptions_info_by_topic(name)}

    def domain_busy(self) -> str:
        """'' when the domain has no other uavbc node, publisher of plan/schedule or schedule.

        Otherwise a one-line reason naming what was found (called before the nodes start).
        """
        names = [name for name, _ in self.get_node_names_and_namespaces()]
        if self.get_name() in names:
            names.remove(self.get_name())   # this node itself
        found = sorted({name for name in names if name in UAVBC_NODE_NAMES})
        if found:
            return 'uavbc node(s) {} already running'.format(', '.join(found))
        for topic in PLANNER_TOPICS:
            nodes = sorted({_node_text(info) for info in self._planner_topic_publishers(topic)})
            if nodes:
                return '{} already published by node(s) {}'.format(
                    self.resolve_topic_name(topic), ', '.join(nodes))
        with self._lock:
            if self._schedules or self._plans:
                return 'a latched plan/schedule of another mission was received'
        return ''

    def _planner_topic_publishers(self, topic: str) -> list:
        return self.get_publishers_info_by_topic(self.resolve_topic_name(topic))

    def foreign_planner(self) -> str:
        """'' or why another planner than the mission's own is on the domain (D12).

        The first publisher of each of ``plan`` / ``schedule`` seen (after
        :meth:`domain_busy` found the domain empty) is the mission's planner; any other one,
        and any schedule or plan of another mission start, is foreign.  Sticky.
        """
        with self._lock:
            if self._foreign:
                return self._foreign
        for topic in PLANNER_TOPICS:
            infos = self._planner_topic_publishers(topic)
            gids = {bytes(info.endpoint_gid): info for info in infos}
            own = self._own_gids.get(topic)
            if own is None:
                if len(gids) > 1:
                    return self._set_foreign('{} publishers of {} (nodes {})'.format(
                        len(gids), self.resolve_topic_name(topic),
                        ', '.join(sorted({_node_text(i) for i in infos}))))
                if gids:
                    self._own_gids[topic] = set(gids)
                continue
            other = [info for gid, info in gids.items() if gid not in own]
            if other:
                return self._set_foreign('another publisher of {} appeared: node {}'.format(
                    self.resolve_topic_name(topic),
                    ', '.join(sorted({_node_text(i) for i in other}))))
        return ''

    def _set_foreign(self, reason: str) -> str:
        with self._lock:
            self._foreign = self._foreign or reason
            return self._foreign

    def planner_diagnostics(self) -> dict[str, str]:
        """Key/values of this namespace's planner status (``_message``: its message)."""
        with self._lock:
            return dict(self._planner_diag)

    def planner_matches(self) -> tuple[int, int]:
        """Subscriptions matched by the planner's plan and schedule publishers."""
        with self._lock:
            diag = self._planner_diag
            return (int(diag.get('plan_subscribers', 0)),
                    int(diag.get('schedule_subscribers', 0)))

    def has_schedule(self) -> bool:
        """Return True once a schedule and a plan have been received."""
        with self._lock:
            return bool(self._schedules) and bool(self._plans)

    def mission_start_s(self) -> float:
        """Mission start (ROS time) of the latest schedule."""
        with self._lock:
            return self._schedules[-1].start_time_s

    def latest_schedule(self) -> cv.Schedule:
        """Return the latest schedule received."""
        with self._lock:
            return self._schedules[-1]

    def mission_end_s(self) -> float:
        """Mission end (ROS time): start + (N + 1) slot_s of the latest schedule."""
        with self._lock:
            return self._schedules[-1].end_time_s

    def mark_completed(self) -> None:
        """Record that the clock reached the mission end."""
        with self._lock:
            self._completed = True

    def freeze(self) -> None:
        """Ignore messages from now on (the nodes are being stopped)."""
        with self._lock:
            self._frozen = True

    # --- callbacks ----------------------------------------------------------------------
    def _reject(self, topic: str) -> None:
        self._rejected[topic] = self._rejected.get(topic, 0) + 1

    def _on_plan(self, raw: bytes) -> None:
        try:
            plan = plan_from_cdr(raw)
        except ValueError:
            self._reject('plan')
            return
        with self._lock:
            if self._frozen:
                return
            if self._schedules and abs(plan.start_time_s - self._schedules[0].start_time_s) \
                    > START_TOL_S:
                self._foreign = self._foreign or (
                    'a plan of another mission start ({:.3f} s, not {:.3f} s)'.format(
                        plan.start_time_s, self._schedules[0].start_time_s))
                return
            self._plans.append(plan)
            self._pair_first()

    def _on_schedule(self, msg: ScheduleMsg) -> None:
        try:
            sched = cv.schedule_from_msg(msg)
        except ValueError:
            self._reject('schedule')
            return
        with self._lock:
            if self._frozen:
                return
            if self._schedules:
                first, last = self._schedules[0], self._schedules[-1]
                reason = ''
                if abs(sched.start_time_s - first.start_time_s) > START_TOL_S:
                    reason = 'a schedule of another mission start ({:.3f} s, not {:.3f} s)'\
                        .format(sched.start_time_s, first.start_time_s)
                elif sched.plan_id < last.plan_id:
                    reason = 'a schedule whose plan_id went back from {} to {}'.format(
                        last.plan_id, sched.plan_id)
                if reason:
                    self._foreign = self._foreign or reason
                    return
            self._schedules.append(sched)
            self._pair_first()
        with self._ack_cond:    # wait_plans waits for this schedule too
            self._ack_cond.notify_all()

    def _pair_first(self) -> None:
        if self._first_pair is None and self._plans and self._schedules:
            plan = self._plan_of(self._schedules[0])
            if plan is not None:
                self._first_pair = (plan, self._schedules[0])

    def final_plan_xy(self) -> np.ndarray | None:
        """q_0..q_N of the plan of the latest schedule, shape (N + 1, 2), or None."""
        with self._lock:
            plan = self._plan_of(self._schedules[-1]) if self._schedules else None
            return None if plan is None else np.array(plan.q_xy_m, dtype=float)

    def _plan_of(self, sched: cv.Schedule) -> cv.PathPlan | None:
        """Return the plan with the plan stamp of ``sched`` (legacy: the latest plan)."""
        if sched.stamp_ns is None:
            return self._plans[-1] if self._plans else None
        for plan in reversed(self._plans):
            if plan.stamp_ns == sched.stamp_ns:
                return plan
        return None

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            stamp, pos = cv.pose_from_msg(msg)
        except ValueError:
            self._reject('pose')
            return
        with self._lock:
            if self._frozen:
                return
            self._poses += 1
            if not self._pose_log or stamp > self._pose_log[-1][0]:
                self._pose_log.append((stamp, float(pos[0]), float(pos[1])))
            last = self._last_pose
            if last is not None and stamp - last[0] >= MIN_SPEED_DT_S:
                speed = float(np.linalg.norm(pos[:2] - last[1][:2])) / (stamp - last[0])
                self._speed_max = max(self._speed_max, speed)
            if last is None or stamp - last[0] >= MIN_SPEED_DT_S:
                self._last_pose = (stamp, pos)
            if not self._plans:
                return
            plan = self._plans[-1]
            t = stamp - plan.start_time_s
            # one sample per stamp: lockstep re-sends a repeated step's pose (same stamp)
            if 0.0 <= t <= (plan.num_slots + 1) * plan.slot_s and stamp > self._dev_stamp:
                self._dev_stamp = stamp
                ref = cv.planned_xy_at(plan.q_xy_m, plan.slot_s, t)
                dev = float(np.linalg.norm(pos[:2] - ref))
                self._dev_max = max(self._dev_max, dev)
                self._dev_sum += dev
                self._dev_n += 1

    def _on_energy(self, msg: Float64Stamped) -> None:
        value = float(msg.data)
        stamp = cv.time_from_msg(msg.header.stamp)
        with self._lock:
            if self._frozen:
                return
            if not math.isfinite(value):
                self._reject('energy_j')
                return
            self._energy_min = min(self._energy_min, value)
            if stamp >= self._energy_stamp_s:
                # the latest by stamp (messages of different topics may overtake each other)
                self._energy_last, self._energy_stamp_s = value, stamp
            self._energy_log.append((stamp, value))
            if value < 0.0:
                self._energy_negative += 1

    def _on_delivered(self, msg: Float64Stamped) -> None:
        value = float(msg.data)
        stamp = cv.time_from_msg(msg.header.stamp)
        with self._lock:
            if (not self._frozen and math.isfinite(value)
                    and stamp >= self._delivered_stamp_s):
                self._delivered, self._delivered_stamp_s = value, stamp

    def _on_diag(self, msg: DiagnosticArray) -> None:
        with self._lock:
            if self._frozen:
                return
            for status in msg.status:
                node = status.name.rsplit('/', 1)[-1]
                if status.name == self._planner_status_name:
                    self._planner_diag = cv.diagnostic_values(status)
                    self._planner_diag['_message'] = status.message
                elif node == 'recorder' and cv.diagnostic_level(status) >= WARN_LEVEL \
                        and not self._recording_failure:
                    # a full disk or another write error stopped the recording (D11)
                    self._recording_failure = status.message

    # --- summary ------------------------------------------------------------------------
    def _bits(self, plan: cv.PathPlan, sched: cv.Schedule) -> float:
        if plan.q_xy_m.shape[0] != sched.tau.shape[0]:
            return math.nan
        return float(np.sum(delivered_bits_per_slot(self._sc, plan.q_xy_m, sched.tau,
                                                    sched.eta)))

    def _as_flown(self, sched: cv.Schedule, energy: bool = True) -> float:
        """Model bits on the flown poses; ``energy``: with the buffer rule (eqs. 7-8)."""
        if not self._pose_log:
            return math.nan
        log = np.asarray(self._pose_log)
        extra = {}
        if energy:
            buf = self.cfg.buffer
            try:
                params = BufferParams(float(buf.capacity_j), float(buf.initial_energy_j),
                                      float(self.cfg.backscatter.circuit_power_w))
            except ValueError:
                return math.nan
            extra = {'harvest_power_of_xy': lambda xy: harvest_power_w(self._sc, xy),
                     'buffer_params': params}
        return as_flown_bits(lambda xy, eta: downlink_rate_bps(self._sc, xy, eta),
                             sched.start_time_s, sched.slot_s, sched.tau, sched.eta,
                             log[:, 0], log[:, 1:3], **extra)

    def summary(self) -> dict[str, Any]:
        """Everything observed, as a JSON-ready dictionary."""
        with self._lock:
            planned = initial = as_flown = as_flown_unlimited = math.nan
            final_plan = self._plan_of(self._schedules[-1]) if self._schedules else None
            if final_plan is not None:
                planned = self._bits(final_plan, self._schedules[-1])
                as_flown = self._as_flown(self._schedules[-1])
                as_flown_unlimited = self._as_flown(self._schedules[-1], energy=False)
                if self._first_pair is not None:
                    initial = self._bits(*self._first_pair)
            plan_ids = sorted({s.plan_id for s in self._schedules})
            final = self._schedules[-1] if self._schedules else None
            window = None if final is None else mission_window_s(
                final.start_time_s, final.slot_s, final.num_slots)
            energy = energy_stats([t for t, _ in self._energy_log],
                                  [v for _, v in self._energy_log], window)
            delivered = self._delivered
            gap = delivered - planned
            diag = dict(self._planner_diag)
            failed = int(diag['failed_replans']) if 'failed_replans' in diag else None
            out = {
                'planned_bits': _num(planned),
                'initial_planned_bits': _num(initial),
                'delivered_bits': _num(delivered),
                'gap_bits': _num(gap),
                'as_flown_bits': _num(as_flown),
                'as_flown_gap_percent': _num(100.0 * (delivered - as_flown) / as_flown)
                if as_flown and math.isfinite(as_flown) else None,
                'as_flown_unlimited_bits': _num(as_flown_unlimited),
                'gap_percent': _num(100.0 * gap / planned) if planned and
                math.isfinite(planned) else None,
                **energy,
                'energy_negative_samples': self._energy_negative,
                'energy_never_negative': bool(math.isfinite(self._energy_min)
                                              and self._energy_negative == 0),
                'replans': replans_from_plan_ids(plan_ids),
                'plan_ids': plan_ids,
                'failed_replans': failed,
                'plan_messages': len(self._plans),
                'schedule_messages': len(self._schedules),
                'deviation_max_m': _num(self._dev_max) if self._dev_n else None,
                'deviation_mean_m': _num(self._dev_sum / self._dev_n) if self._dev_n else None,
                'deviation_samples': self._dev_n,
                'max_speed_mps': _num(self._speed_max) if self._poses > 1 else None,
                'speed_limit_mps': float(self.cfg.scenario.max_speed_mps),
                # largest |q_{n+1} - 2 q_n + q_{n-1}| / delta_t^2 of the plan in force, at
                # rest at both ends (the true constraint 'acceleration', docs/model.md D11)
                'plan_max_accel_mps2': _num(peak_accel_mps2(self._sc, self._plans[-1].q_xy_m))
                if self._plans else None,
                'accel_limit_mps2': float(self.cfg.scenario.max_accel_mps2),
                'poses_received': self._poses,
                'num_slots': self.cfg.num_slots,
                'slot_s': float(self.cfg.scenario.slot_s),
                'mission_start_s': self._schedules[-1].start_time_s if self._schedules
                else None,
                'mission_end_s': self._schedules[-1].end_time_s if self._schedules else None,
                'mission_completed': self._completed,
                'planner_status': diag.get('status'),
                'planner_message': diag.get('_message'),
                'fading': self.cfg.channel.fading,
                'rejected_messages': dict(self._rejected),
                'foreign_planner': self._foreign or None,
                'recording_failure': self._recording_failure or None,
            }
        return with_mission_aliases(out)


def _node_text(info) -> str:
    """Fully qualified node name of an endpoint (its graph entry may not be discovered yet)."""
    if not info.node_name or info.node_name.startswith('_NODE_NAME_UNKNOWN'):
        return '(not yet named, endpoint {})'.format(bytes(info.endpoint_gid).hex()[:16])
    return info.node_namespace.rstrip('/') + '/' + info.node_name


def _num(value: float) -> float | None:
    """Float for JSON; None for NaN/inf (no data)."""
    return float(value) if value is not None and math.isfinite(value) else None
