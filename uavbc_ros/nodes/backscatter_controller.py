"""``backscatter_controller`` node: executes the (tau, eta) schedule slot by slot.

In slot n the UB harvests for (1 - tau_n) delta_t, then backscatters with reflection
coefficient eta_n for tau_n delta_t (Sec. II-B; docs/model.md D3).  An energy buffer
(``buffer.capacity_j``, ``buffer.initial_energy_j``, ``backscatter.circuit_power_w``)
integrates harvested power minus the circuit consumption and never goes below 0 J: a
backscatter phase it cannot pay for is shortened and the shortened time is reported.  The
logic is :class:`uavbc_ros.core.execution.executor_schedule.SlotExecutor` (no rclpy); this
node feeds it ROS time and messages.

Subscribes: ``plan`` (nav_msgs/Path) and ``schedule`` (uavbc_interfaces/Schedule), both
reliable transient_local; ``pose`` (geometry_msgs/PoseStamped, QoS ``pose_qos``);
``harvested_power_w`` and ``rate_bps`` (uavbc_interfaces/Float64Stamped, from
``channel_sim`` or a real front end; each sample is integrated over the time it refers to,
its stamp, and is fresh for ``channel_timeout_s``).  Publishes at ``rate_hz`` on ROS time
(``use_sim_time`` honoured; in lockstep once per ``/clock`` step): ``backscatter/command``
(uavbc_interfaces/BackscatterCommand, stamped with the time it holds from),
``energy_j``, ``delivered_bits`` (Float64Stamped; cumulative integral of ``rate_bps`` over
the backscatter time covered by fresh samples), and ``diagnostics`` every
``diagnostics_period_s``.

Safety: the node starts in harvest-only mode and stays there until a valid schedule
arrives; before the mission start and after the last slot it harvests.  It backscatters
only while poses are fresh (younger than ``pose_timeout_s``, ROS time of reception) and
falls back to harvest-only, with a warning and a WARN diagnostic, when they stop.  Poses in
another frame, with a NaN position, or stamped stale (older than ``pose_timeout_s``), in the
future (by more than ``pose_timeout_s``) or out of order are ignored with a throttled
warning (diagnostics ``rejected_poses``, ``last_pose_rejection``); see
:class:`uavbc_ros.core.execution.pose_gate.PoseGate`.
Malformed schedules or paths (layout, NaN, tau outside [0, 1], eta outside [0, eta_max],
schedule length or timing different from the plan's) are rejected with a logged reason and
the last good schedule stays in force.  A schedule whose plan has not arrived yet is
adopted; once a plan is known, a schedule and a plan are adopted together only when they
are the same plan: the schedule's ``header.stamp`` (the plan stamp) equals the Path's, and
start, slot and N agree (the pair of a replan may arrive in either order; a part whose
counterpart has not arrived yet waits, without a rejection).  ``plan`` is taken raw and converted
on a worker thread (:mod:`uavbc_ros.nodes.plan_intake`, issue 20 D7), so the loop keeps its
rate at any N; a schedule waits for a plan in conversion, and in lockstep so does the next
step.

Foreign planners (issue 20 D12): while the active mission has not ended, a schedule whose
mission start differs from the active one (by more than ``schedule_timing_tol_s``) or whose
plan_id goes back comes from another planner (a restarted planner resumes the mission with
the same start and the next plan_ids).  It is still adopted (the newest writer wins, as
before), but with a throttled warning, a WARN diagnostic ``foreign schedule: ...`` until
both missions have ended, and the values ``foreign_schedules`` / ``last_foreign_schedule``;
``schedule_publishers`` counts the writers of ``schedule``.
"""

from __future__ import annotations

import dataclasses
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rclpy.node import Node
from uavbc_interfaces.msg import BackscatterCommand, Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from . import conversions as cv
from .lockstep import LOCKSTEP_FIELD, LockstepStepper
from .log_throttle import bounded
from .node_main import run_node
from .node_params import declare_node_parameters, now_s
from .plan_intake import PlanIntakeNode
from .pose_input import declare_pose_frame_id, PoseInput, PoseRejections
from .qos import (diagnostic_name, diagnostics_qos, DIAGNOSTICS_TOPIC, latched_qos,
                  POSE_QOS_CHOICES, pose_subscription_qos, stream_qos)
from .ros_params import config_from_node, declare_config_parameters
from ..core.config import ConfigError, Field
from ..core.execution.energy_buffer import BufferParams
from ..core.execution.executor_schedule import (Mode, Schedule, ScheduleError, SlotExecutor,
                                                validate_schedule)
from ..core.execution.stamped import SampleHold

NODE_NAME = 'backscatter_controller'
#: Largest accepted harvested_power_w (W) or rate_bps (bit/s) sample: far above any physical
#: value, low enough that no product with a time can overflow (issue 20 D6).
SAMPLE_LIMIT = 1e30
#: Configuration keys this node reads (declared read-only).
CONFIG_KEYS = ('buffer.capacity_j', 'buffer.initial_energy_j', 'backscatter.circuit_power_w',
               'backscatter.eta_max')
#: Node-specific parameters.
NODE_PARAMETERS = {
    'rate_hz': Field('float', 50.0, 'execution and publication rate', 'Hz', low=0.0,
                     low_open=True, high=10000.0),
    'pose_timeout_s': Field('float', 1.0, 'poses older than this stop backscattering '
                            '(harvest-only fallback)', 's', low=0.0, low_open=True,
                            high=3600.0),
    'channel_timeout_s': Field('float', 1.0, 'harvested_power_w / rate_bps samples older '
                               'than this count as 0', 's', low=0.0, low_open=True,
                               high=3600.0),
    'pose_qos': Field('str', 'sensor_data', 'QoS of the pose subscription', '',
                      choices=POSE_QOS_CHOICES),
    'frame_id': Field('str', cv.DEFAULT_FRAME_ID, 'expected frame of plan and pose', ''),
    'diagnostics_period_s': Field('float', 0.5, 'period of the diagnostics message', 's',
                                  low=0.0, low_open=True, high=3600.0),
    'max_gap_s': Field('float', 30.0, 'longer ROS time gaps between ticks (clock jumps) are '
                       'not integrated', 's', low=0.0, low_open=True, high=1.0e6),
    'schedule_timing_tol_s': Field('float', 1e-3, 'largest difference between the '
                                   'schedule start / slot and the plan stamps', 's', low=0.0,
                                   high=10.0),
    'lockstep': LOCKSTEP_FIELD,
}


class BackscatterController(PoseRejections, PlanIntakeNode, Node):
    """Executes the latest valid schedule against the energy buffer (module docstring)."""

    def __init__(self, **kwargs):
        """Declare parameters, set up topics and the ROS-time execution timer.

        ``kwargs`` go to :class:`rclpy.node.Node` (``parameter_overrides``, ``namespace``,
        ``context`` ...).  Raises ConfigError when a parameter is invalid.
        """
        super().__init__(NODE_NAME, **kwargs)
        declare_config_parameters(self, keys=CONFIG_KEYS, read_only_keys=CONFIG_KEYS)
        cfg = config_from_node(self)
        self._p = declare_node_parameters(self, NODE_PARAMETERS)
        try:
            params = BufferParams(cfg.buffer.capacity_j, cfg.buffer.initial_energy_j,
                                  cfg.backscatter.circuit_power_w)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        self._eta_max = float(cfg.backscatter.eta_max)
        timeout_s = self._p['channel_timeout_s']
        self._slots = SlotExecutor(params, max_pending_s=timeout_s)
        self._plan: cv.PathPlan | None = None
        self._candidate_plan: cv.PathPlan | None = None
        self._candidate_schedule: Schedule | None = None
        self._rejections = 0
        self._last_rejection = ''
        self._published = 0  # ticks published (one command, energy_j, delivered_bits each)
        self._last_t: float | None = None
        self._pose_xy: np.ndarray | None = None
        self._pose_rx_s: float | None = None
        self._pose_fresh = False
        self._had_pose = False
        pose_frame_id = declare_pose_frame_id(self, self._p['frame_id'])
        self._pose_input = PoseInput(self.get_logger(), pose_frame_id,
                                     max_age_s=self._p['pose_timeout_s'],
                                     max_future_s=self._p['pose_timeout_s'])
        # Stamped channel samples, integrated by the time they refer to (core.stamped).
        self._harvest = SampleHold(timeout_s)
        self._rate = SampleHold(timeout_s)
        self._sample_rejections = 0
        self._last_sample_rejection = ''
        self._stale_warned = False
        self._command = self._slots.command_at(0.0)
        self._last_report = None
        self._foreign_schedules = 0
        self._last_foreign = ''
        self._foreign_warn_until_s = -math.inf

        self._pub_command = self.create_publisher(BackscatterCommand, 'backscatter/command',
                                                  stream_qos())
        self._pub_energy = self.create_publisher(Float64Stamped, 'energy_j', stream_qos())
        self._pub_bits = self.create_publisher(Float64Stamped, 'delivered_bits', stream_qos())
        self._pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               diagnostics_qos())
        # The pair being executed, re-offered latched so that a planner restarted after a
        # crash (whose own latched samples died with it) can resume the mission.
        self._pub_active_plan = self.create_publisher(Path, 'plan/active', latched_qos())
        self._pub_active_schedule = self.create_publisher(ScheduleMsg, 'schedule/active',
                                                          latched_qos())
        self._candidate_plan_msg: bytes | None = None
        self._schedule_waits = False   # a candidate schedule waits for a plan in conversion
        self._candidate_schedule_msg: ScheduleMsg | None = None
        # plan stamps [ns] of the candidate and of the active schedule (None: unknown)
        self._candidate_stamp_ns: int | None = None
        self._active_stamp_ns: int | None = None
        # a plan of N + 1 poses is deserialized and converted off the executor thread, so
        # the control loop keeps its rate at any N (issue 20 D7; plan_intake)
        self.start_plan_intake(self._p['frame_id'])
        self.create_subscription(ScheduleMsg, 'schedule', self._on_schedule, latched_qos())
        self.create_subscription(PoseStamped, 'pose', self._on_pose,
                                 pose_subscription_qos(self._p['pose_qos']))
        self.create_subscription(Float64Stamped, 'harvested_power_w', self._on_harvest,
                                 stream_qos())
        self.create_subscription(Float64Stamped, 'rate_bps', self._on_rate, stream_qos())
        self.lockstep: LockstepStepper | None = None
        if self._p['lockstep']:
            self.lockstep = LockstepStepper(self, NODE_NAME, self._lockstep_step)
        else:
            self.create_timer(1.0 / self._p['rate_hz'], self._tick)
        self.create_timer(self._p['diagnostics_period_s'], self._publish_diagnostics)
        self.get_logger().info(
            'harvest-only until a valid schedule arrives (capacity {:g} J, initial {:g} J, '
            'P_c {:g} W, {:g} Hz)'.format(params.capacity_j, params.initial_energy_j,
                                          params.circuit_power_w, self._p['rate_hz']))

    # --- public state (used by tests and diagnostics) ---------------------------------
    @property
    def slot_executor(self) -> SlotExecutor:
        """Return the slot executor: buffer, bits and active schedule."""
        return self._slots

    @property
    def rejections(self) -> int:
        """Return the number of rejected plan/schedule messages."""
        return self._rejections

    @property
    def last_rejection(self) -> str:
        """Reason of the last rejected message ('' if none)."""
        return self._last_rejection

    @property
    def pose_fresh(self) -> bool:
        """Whether the last pose is younger than ``pose_timeout_s``."""
        return self._pose_fresh

    # --- inputs -----------------------------------------------------------------------
    def _reject(self, what: str, reason: str) -> None:
        reason = bounded(reason)
        self._rejections += 1
        self._last_rejection = '{}: {}'.format(what, reason)
        active = self._slots.schedule
        self.get_logger().error('rejected {} ({}); keeping {}'.format(
            what, reason, 'schedule plan_id {}'.format(active.plan_id) if active is not None
            else 'harvest-only mode (no valid schedule yet)'))

    def _on_bad_plan(self, err: ValueError) -> None:
        self._count_plan_rejection(err)
        self._reject('plan', str(err))
        if self._schedule_waits:
            self._try_adopt()   # the schedule held for this plan, against the last good one

    def _on_plan(self, plan: cv.PathPlan, raw: bytes) -> None:
        self._candidate_plan = plan
        self._candidate_plan_msg = raw   # re-published as it came, on plan/active
        self._try_adopt()

    def _on_schedule(self, msg: ScheduleMsg) -> None:
        try:
            schedule = validate_schedule(cv.schedule_from_msg(msg, eta_max=self._eta_max),
                                         self._eta_max)
        except (ValueError, ScheduleError) as err:
            self._reject('schedule', str(err))
            return
        self._candidate_schedule = schedule
        self._candidate_schedule_msg = msg
        self._candidate_stamp_ns = schedule.stamp_ns
        self._try_adopt()

    @staticmethod
    def _other_plan(stamp_ns: int | None, plan: cv.PathPlan) -> bool:
        """Whether a schedule stamped ``stamp_ns`` belongs to another plan than ``plan``."""
        return stamp_ns is not None and plan.stamp_ns is not None and \
            stamp_ns != plan.stamp_ns

    def _mismatch(self, schedule: Schedule, plan: cv.PathPlan) -> str | None:
        if schedule.num_points != plan.num_points:
            return 'schedule has {} tau/eta entries but the plan has {} poses'.format(
                schedule.num_points, plan.num_points)
        tol = self._p['schedule_timing_tol_s']
        if (abs(schedule.start_time_s - plan.start_time_s) > tol
                or abs(schedule.slot_s - plan.slot_s) > tol):
            return ('schedule start {:.6f} s / slot {:g} s differ from the plan stamps '
                    '({:.6f} s / {:g} s)'.format(schedule.start_time_s, schedule.slot_s,
                                                 plan.start_time_s, plan.slot_s))
        return None

    def _try_adopt(self) -> None:
        schedule, plan = self._candidate_schedule, self._candidate_plan
        self._schedule_waits = schedule is not None and self._plan_intake.busy
        if self._schedule_waits:
            return   # a plan is being converted: judge the pair when it is here
        if schedule is None:
            active = self._slots.schedule
            if plan is not None and active is not None and \
                    not self._other_plan(self._active_stamp_ns, plan) and \
                    self._mismatch(active, plan) is None:
                self._plan = plan
                self._pub_active_plan.publish(self._candidate_plan_msg)
                self._report_plan(plan)
            return
        if plan is not None:
            if self._other_plan(self._candidate_stamp_ns, plan):
                return      # the other part of this pair has not arrived yet: wait for it
            reason = self._mismatch(schedule, plan)
            if reason is not None:
                # Keep both candidates: the matching counterpart of a replan may follow.
                self._reject('schedule/plan pair', reason)
                return
        previous = self._slots.schedule
        if previous is not None:
            self._check_foreign(previous, schedule)
        self._slots.set_schedule(schedule)
        self._plan = plan
        self._candidate_schedule = None
        self._active_stamp_ns = self._candidate_stamp_ns
        self._pub_active_schedule.publish(self._candidate_schedule_msg)
        if plan is not None:
            self._pub_active_plan.publish(self._candidate_plan_msg)
            self._report_plan(plan)
        if previous is None or previous.plan_id != schedule.plan_id:
            self.get_logger().info(
                'executing schedule plan_id {} ({} slots of {:g} s from t = {:.3f} s)'.format(
                    schedule.plan_id, schedule.num_points, schedule.slot_s,
                    schedule.start_time_s))

    def _report_plan(self, plan: cv.PathPlan) -> None:
        """Lockstep: report the plan now executed (schedule and path) to the runner."""
        if self.lockstep is not None and plan.stamp_ns is not None:
            self.lockstep.report_plan(plan.stamp_ns)

    def foreign_reason(self, previous: Schedule, schedule: Schedule, now: float) -> str | None:
        """Why ``schedule`` comes from another planner than ``previous`` (None: it does not).

        Only while ``previous``'s mission runs (``now`` before its end): then a different
        mission start or a plan_id that goes back is foreign.  After its end a new mission
        may start.
        """
        if now >= previous.end_time_s:
            return None
        if abs(schedule.start_time_s - previous.start_time_s) > self._p['schedule_timing_tol_s']:
            return ('mission start jumped from {:.3f} s to {:.3f} s (plan_id {} -> {}) while '
                    'the mission runs'.format(previous.start_time_s, schedule.start_time_s,
                                              previous.plan_id, schedule.plan_id))
        if schedule.plan_id < previous.plan_id:
            return 'plan_id went back from {} to {} (same mission start {:.3f} s)'.format(
                previous.plan_id, schedule.plan_id, schedule.start_time_s)
        return None

    def _check_foreign(self, previous: Schedule, schedule: Schedule) -> None:
        now = now_s(self)
        reason = self.foreign_reason(previous, schedule, now)
        if reason is None:
            return
        self._foreign_schedules += 1
        self._last_foreign = reason
        self._foreign_warn_until_s = max(previous.end_time_s, schedule.end_time_s)
        self.get_logger().warning(
            'schedule from another planner ({} publisher(s) of schedule): {}; adopting '
            'it'.format(self.count_publishers('schedule'), reason), throttle_duration_sec=5.0)

    @property
    def foreign_schedules(self) -> int:
        """Return how many schedules were adopted from another planner (issue 20 D12)."""
        return self._foreign_schedules

    def _on_pose(self, msg: PoseStamped) -> None:
        now = now_s(self)
        accepted = self._pose_input.accept(msg, now)
        if accepted is not None:
            self._pose_xy = accepted[1][:2].copy()
            self._pose_rx_s = now

    def _on_sample(self, hold: SampleHold, msg, name: str) -> None:
        try:
            sample = cv.sample_from_msg(msg, name, low=0.0)
            if sample.value > SAMPLE_LIMIT:
                raise ValueError('{} must be <= {:g}, got {!r}'.format(
                    name, SAMPLE_LIMIT, sample.value))
        except ValueError as err:
            self._sample_rejections += 1
            self._last_sample_rejection = str(err)[:200]
            self.get_logger().warning('ignored {} sample: {}'.format(name, err),
                                      throttle_duration_sec=5.0)
            return
        hold.add(sample)
        if self.lockstep is not None:
            self.lockstep.poll()

    def _on_harvest(self, msg: Float64Stamped) -> None:
        self._on_sample(self._harvest, msg, 'harvested_power_w')

    def _on_rate(self, msg: Float64Stamped) -> None:
        self._on_sample(self._rate, msg, 'rate_bps')

    # --- execution --------------------------------------------------------------------
    def _fresh(self, rx_s: float | None, now: float, timeout_s: float) -> bool:
        return rx_s is not None and now - rx_s <= timeout_s

    def pose_age_s(self, now: float | None = None) -> float:
        """Age of the last pose in ROS time (inf before the first)."""
        if self._pose_rx_s is None:
            return math.inf
        return (now_s(self) if now is None else now) - self._pose_rx_s

    def _lockstep_step(self, t_s: float) -> bool:
        """One lockstep tick at t_s, once the channel's samples of the last step are in."""
        if self._plan_intake.busy:
            return False   # a received plan first (it is polled again when handed over)
        last = self._last_t
        if last is not None and last < t_s and not (self._harvest.covers(last)
                                                    and self._rate.covers(last)):
            return False
        self._tick_at(t_s)
        return True

    def _tick(self) -> None:
        self._tick_at(now_s(self))

    def _tick_at(self, now: float) -> None:
        if now <= 0.0:
            return  # use_sim_time and no /clock yet
        fresh = self._fresh(self._pose_rx_s, now, self._p['pose_timeout_s'])
        if fresh != self._pose_fresh:
            if fresh:
                self.get_logger().info('poses are back: resuming the schedule'
                                       if self._had_pose else 'receiving poses')
                self._had_pose = True
            elif self._pose_rx_s is not None:
                self.get_logger().warning(
                    'no pose for {:.2f} s (> pose_timeout_s {:g}): harvest-only fallback'.format(
                        now - self._pose_rx_s, self._p['pose_timeout_s']))
            self._pose_fresh = fresh
        if self._last_t is not None and not 0.0 <= now - self._last_t <= self._p['max_gap_s']:
            self.get_logger().warning('ROS time jumped by {:+.3f} s (> max_gap_s): not '
                                      'integrated'.format(now - self._last_t))
            self._last_t = None
        if self._last_t is not None and now > self._last_t:
            report = self._slots.advance(self._last_t, now, self._harvest, self._rate,
                                         allow_backscatter=fresh)
            self._warn_stale(report, now)
            if report.shortened_s > 0.0:
                self.get_logger().warning(
                    'energy buffer empty: backscatter of slot {} shortened by {:.4f} s'.format(
                        self._slots.last_shortened_slot, report.shortened_s),
                    throttle_duration_sec=2.0)
            self._last_report = report
            self._command = report.command
        else:
            self._command = self._slots.command_at(now, allow_backscatter=fresh)
        self._last_t = now
        self._harvest.prune(now)
        self._rate.prune(now)
        cmd = self._command
        schedule = self._slots.schedule
        # every value refers to this tick: the command holds from now, the energy and the
        # bit count are those integrated up to now
        command = cv.command_to_msg(
            dataclasses.replace(cmd, slot=max(0, cmd.slot)), stamp_s=now,
            plan_id=schedule.plan_id if schedule is not None else 0)
        for pub, msg in ((self._pub_command, command),
                         (self._pub_energy, cv.stamped_msg(self._slots.buffer.energy_j, now)),
                         (self._pub_bits, cv.stamped_msg(self._slots.bits.bits, now))):
            if self.lockstep is not None:
                self.lockstep.publish(pub, msg)
            else:
                pub.publish(msg)
        self._published += 1

    def _warn_stale(self, report, now: float) -> None:
        stale = report.uncovered_s > 0.0
        if stale and not self._stale_warned:
            self.get_logger().warning(
                'no fresh rate_bps sample for {:.3f} s of backscatter (older than '
                'channel_timeout_s {:g}): no bits credited for it'.format(
                    report.uncovered_s, self._p['channel_timeout_s']))
        elif not stale and self._stale_warned and report.backscatter_s > 0.0:
            self.get_logger().info('rate_bps samples are fresh again')
        if report.backscatter_s > 0.0 or stale:
            self._stale_warned = stale

    def channel_age_s(self, hold: SampleHold, now: float) -> float:
        """Age of the newest sample of ``hold`` at ``now`` (inf before the first)."""
        last = hold.latest
        return math.inf if last is None else now - last.stamp_s

    def plan_deviation_m(self, now: float) -> float:
        """Distance of the last pose from the plan at ``now`` (NaN without both)."""
        if self._plan is None or self._pose_xy is None:
            return math.nan
        ref = cv.planned_xy_at(self._plan.q_xy_m, self._plan.slot_s,
                               now - self._plan.start_time_s)
        return float(np.linalg.norm(self._pose_xy - ref))

    def _publish_diagnostics(self) -> None:
        now = now_s(self)
        ex = self._slots
        schedule = ex.schedule
        cmd = self._command
        if schedule is None:
            level, message = DiagnosticStatus.OK, 'harvest-only: no valid schedule yet'
        elif now < self._foreign_warn_until_s:
            level, message = (DiagnosticStatus.WARN,
                              'foreign schedule: ' + bounded(self._last_foreign))
        elif not self._pose_fresh:
            level, message = DiagnosticStatus.WARN, 'harvest-only fallback: no fresh pose'
        elif self._stale_warned or self.channel_age_s(self._rate, now) > \
                self._p['channel_timeout_s']:
            level, message = (DiagnosticStatus.WARN,
                              'channel stale: no fresh rate_bps, no bits credited')
        elif ex.last_shortened_s > 0.0 and ex.last_shortened_slot == cmd.slot:
            level, message = DiagnosticStatus.WARN, 'energy buffer empty: backscatter shortened'
        else:
            level, message = DiagnosticStatus.OK, 'executing schedule'
        values = {
            'mode': 'backscatter' if cmd.mode == Mode.BACKSCATTER else 'harvest',
            'eta': cmd.eta,
            'slot': cmd.slot,
            'energy_j': ex.buffer.energy_j,
            'min_energy_j': ex.buffer.min_energy_j,
            'harvested_j': ex.buffer.harvested_j,
            'spilled_j': ex.buffer.spilled_j,
            'delivered_bits': ex.bits.bits,
            'backscatter_s': ex.bits.backscatter_s,
            'shortened_last_slot': ex.last_shortened_slot,
            'shortened_last_s': ex.last_shortened_s,
            'shortened_total_s': ex.shortened_total_s,
            'held_total_s': ex.held_total_s,
            'uncovered_total_s': ex.uncovered_total_s,
            'unpowered_total_s': ex.unpowered_total_s,
            'dropped_pending_s': ex.bits.dropped_pending_s,
            'rate_age_s': self.channel_age_s(self._rate, now),
            'harvest_age_s': self.channel_age_s(self._harvest, now),
            'rejected_samples': self._sample_rejections + self._harvest.refused
            + self._rate.refused,
            'last_sample_rejection': self._last_sample_rejection,
            'pose_age_s': self.pose_age_s(now),
            'pose_fresh': self._pose_fresh,
            'plan_deviation_m': self.plan_deviation_m(now),
            'plan_id': schedule.plan_id if schedule is not None else -1,
            'rejected_messages': self._rejections,
            'last_rejection': self._last_rejection,
            'foreign_schedules': self._foreign_schedules,
            'last_foreign_schedule': self._last_foreign,
            'schedule_publishers': self.count_publishers('schedule'),
            'rejected_poses': self.pose_rejections,
            'last_pose_rejection': self.last_pose_rejection,
            'published_samples': self._published,
            'lockstep_steps': self.lockstep.steps if self.lockstep is not None else 0,
        }
        status = cv.diagnostic_status(diagnostic_name(self), level, message, values)
        self._pub_diag.publish(cv.diagnostic_array(now, [status]))


def main(args=None) -> int:
    """Run the node (console script ``backscatter_controller``); status 2 on a bad config."""
    return run_node('backscatter_controller', BackscatterController, args)


if __name__ == '__main__':
    raise SystemExit(main())
