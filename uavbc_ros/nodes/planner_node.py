"""``planner`` node: plans the UB mission (Algorithms 1/2) and replans it online.

On start it plans the whole mission from the configured start q_I (``plan_mission``) and
publishes, latched (reliable, transient_local, depth 1):

* ``plan`` (nav_msgs/Path): q_0..q_N at z = H, pose n stamped mission_start + n slot_s;
* ``schedule`` (uavbc_interfaces/Schedule): plan_id, mission start, slot_s, tau, eta;
  its ``header.stamp`` (the plan stamp, the ROS time of publication, unique per plan) is
  the ``header.stamp`` of the plan's Path, so consumers pair the two exactly;
* ``markers`` (visualization_msgs/MarkerArray): the scene of the plan, for RViz / Foxglove;
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray; volatile, republished every
  ``diagnostics_period_s``): status, objective, iterations, solve time and the verdict of
  every true constraint of P1/P2.

The mission starts (mission time 0) at the ROS time the first plan is published, unless
``mission.start_time_s`` pins it.  Online it subscribes to ``pose`` and ``energy_j`` and
replans the remaining slots (core ``replan``: slots before the replan slot are kept, the rest
is re-optimised from the predicted position and stored energy) when

* the UB deviates from the planned position at the current mission time by more than
  ``replan.deviation_m`` (at most once per ``replan.min_interval_s`` of ROS time),
* an accepted parameter changes, or
* the ``replan`` service (std_srvs/Trigger) is called; its response says what happened, or
* a ``replan_action`` goal (uavbc_interfaces/action/Replan) arrives: the same with
  feedback, cancel (the solve stops at its next BCD iteration and is not adopted) and
  preemption (a new goal aborts the one being served and cancels its solve).

When to replan and from which state is :mod:`.replan_policy` (pure, no rclpy).

Solving never blocks the executor: solves run in a worker thread and their results are
handed back through a guard condition and published from the executor; the ``replan`` and
``start`` service callbacks are coroutines that await the answer, so no executor thread
waits for a solve.  A failed or infeasible replan keeps the last good plan and says why
(diagnostics, log, Trigger response).

Lockstep (parameter ``lockstep``, set by ``uavbc mission``; :mod:`.lockstep`): the node
reports every ``/clock`` step on ``lockstep/ack``.  In the step at t it checks the deviation
of the pose of the previous step and solves a requested replan (deviation, service,
parameter change) while holding the step, so the plan is published at ROS time t whatever
the solve's wall time, with the lookahead ``replan.min_lookahead_slots`` and the energy of
the previous step; it also reports the plan stamp, and the runner starts no further step
until the vehicle and the controller have that plan.  A mission with replans is then
repeatable.  The check of the next step needs only the pose and the energy of the step
processed last: as soon as they are here the node makes it and, when no replan is due,
sends a clear report, so that the runner does not wait for its ack of the next step.

Resume after a restart: during the first ``resume.wait_s`` seconds (wall clock) the node
listens to ``schedule`` and ``plan``.  If another writer still offers a latched schedule of a
mission that has not ended (transient_local samples live in their writer, so this is the
case when the old planner is still shutting down, a standby planner runs, or a relay holds
them), the node adopts its mission start time and plan_id, republishes that plan and replans
from the current state instead of starting a new mission.
"""

from __future__ import annotations

import dataclasses
import sys
import threading
import time
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from std_srvs.srv import Trigger
from uavbc_interfaces.msg import Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

try:    # built by scripts/build_interfaces.py since the replan action; without it: no action
    from uavbc_interfaces.action import Replan as ReplanAction
except ImportError:     # pragma: no cover - an interface package built before the action
    ReplanAction = None
try:    # ros-jazzy-visualization-msgs (requirements.txt); without it: no markers
    from visualization_msgs.msg import MarkerArray
except ImportError:     # pragma: no cover - depends on the installation
    MarkerArray = None

from . import conversions as cv
from . import replan_policy as policy
from .lockstep import LOCKSTEP_FIELD, LockstepStepper
from .log_throttle import bounded, KeyedThrottle
from .markers import plan_markers, to_marker_array
from .node_main import run_node
from .node_params import declare_node_parameters
from .pose_input import PoseInput
from .qos import (diagnostic_name, diagnostics_qos, DIAGNOSTICS_TOPIC, latched_qos,
                  POSE_QOS_CHOICES, pose_subscription_qos, stream_qos)
from .ros_params import config_from_node, declare_config_parameters, install_config_validator
from ..core.config import Config, ConfigError, Field, load_config
from ..core.evaluate import delivered_bits_per_slot, evaluate_plan
from ..core.model import energy_margin_j, Scenario
from ..core.planning.planner import plan_mission, Planner
from ..core.planning.replanning import replan
from ..core.planning.result import PlanResult, PlanStatus
from ..core.planning.schemes import SCHEMES as SCHEME_REGISTRY
from ..core.solvers.slot_ipm import describe_backend

#: QoS of the latched topics plan and schedule (the shared profile of :mod:`.qos`).
LATCHED_QOS = latched_qos()
#: QoS of the scalar topics (energy_j, delivered_bits, ...).
SCALAR_QOS = stream_qos()
#: Subscriber QoS of ``pose`` selectable with the ``pose_qos`` parameter.
POSE_QOS = {choice: pose_subscription_qos(choice) for choice in POSE_QOS_CHOICES}
#: True constraints that make a plan flyable (the demand P1:c may fail and still be flown).
FLYABLE_CONSTRAINTS = ('speed', 'endpoints', 'energy_causality', 'tau_bounds', 'eta_bounds',
                       'acceleration')     # only evaluated with scenario.max_accel_mps2 > 0
#: The planning schemes (the registry of :mod:`uavbc_ros.core.schemes`, not a copy).
SCHEMES = SCHEME_REGISTRY
LOG_THROTTLE_S = 5.0
#: Reason of the solve requested by the ``start`` service.
START_REASON = 'start service'
#: QoS of the ``replan`` service: keep every request (the default depth of 10 dropped the
#: requests of a burst before they were taken, and those calls were never answered).
REPLAN_SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.VOLATILE)
#: How long shutdown waits for a running solve before abandoning it (daemon thread).
WORKER_JOIN_S = 2.0


#: Node-specific parameters: name -> Field (the same Field type as the configuration keys,
#: declared by :func:`.node_params.declare_node_parameters`).
NODE_PARAMETERS: dict[str, Field] = {
    'frame_id': Field('str', 'map', 'frame of plan and of the accepted poses (ENU)'),
    'pose_qos': Field('str', 'sensor_data', 'QoS of the pose subscription: sensor_data (best '
                      'effort) or reliable', choices=POSE_QOS_CHOICES),
    'config_file': Field('str', '', 'optional YAML config file (uavbc format) loaded before '
                         'the parameters; parameters given directly override it'),
    'scheme': Field('str', 'proposed', 'planning scheme of the initial plan: '
                    + ', '.join(SCHEMES), choices=tuple(SCHEMES)),
    'replan.deviation_m': Field('float', 2.0, 'replan when the UB is farther than this from '
                                'the planned position', 'm', low=0.0, high=1e6),
    'replan.min_interval_s': Field('float', 2.0, 'minimum ROS time between deviation-'
                                   'triggered replans', 's', low=0.0, high=1e6),
    'replan.min_lookahead_slots': Field(
        'int', 1, 'a replan re-optimises from at least this many slots after the current one '
        '(more when the expected solve time needs it)', 'slots', low=1, high=100000),
    'pose.max_age_s': Field('float', 1.0, 'poses older than this (ROS time) are rejected as '
                            'stale', 's', low=0.0, high=1e6),
    'mission.start_time_s': Field('float', 0.0, 'mission start (ROS time); 0 = when the first '
                                  'plan is published', 's', low=0.0, high=1e12),
    'mission.auto_start': Field('bool', True, 'true: the mission starts with the first plan; '
                                'false: a preview plan is published on plan/preview and the '
                                'mission waits for the start service'),
    'mission.start_lead_s': Field('float', 2.0, 'time from the start service call to the '
                                  'mission start t0', 's', low=0.0, high=3600.0),
    'pose_frame_id': Field('str', 'map', 'frame_id of the accepted poses, ENU axes with the '
                           'plan origin (ArduPilot DDS labels its local ENU pose base_link)'),
    'resume.wait_s': Field('float', 0.5, 'wall time to listen for a latched schedule of a '
                           'running mission before starting a new one', 's', low=0.0,
                           high=60.0),
    'diagnostics_period_s': Field('float', 1.0, 'wall-clock period of the diagnostics '
                                  'republication', 's', low=0.05, high=3600.0),
    'lockstep': dataclasses.replace(LOCKSTEP_FIELD, description=LOCKSTEP_FIELD.description
                                    + '; a replan is solved while the step is held'),
}
#: The node parameters that may change while the node runs (the others are read-only).
WRITABLE_PARAMETERS = frozenset({'replan.deviation_m', 'replan.min_interval_s',
                                 'replan.min_lookahead_slots', 'pose.max_age_s'})
#: Energy samples kept for lockstep (the one of the previous step is used) [samples].
ENERGY_LOG_LEN = 16


@dataclasses.dataclass
class SolveJob:
    """One solve request captured in the executor: what to solve and from which state."""

    kind: str  # 'initial' (whole mission) or 'replan' (remaining slots)
    reason: str
    cfg: Config
    ticket: int
    scheme: str = 'proposed'
    previous: PlanResult | None = None
    slot_index: int = 0
    position_xy_m: np.ndarray | None = None
    energy_j: float = 0.0
    cancelled: str = ''   # set (the why) when the solve was cancelled: its plan is not adopted


@dataclasses.dataclass
class SolveOutcome:
    """Result of a job from the worker thread: a plan or an error text."""

    job: SolveJob
    result: PlanResult | None
    error: str
    wall_s: float


def _latest_until(log: Sequence[tuple[float, Any]], t_s: float) -> tuple[float, Any] | None:
    """Return the last (stamp, value) of ``log`` (in stamp order) stamped at or before ``t_s``."""
    for sample in reversed(log):
        if sample[0] <= t_s + 1e-9:
            return sample
    return None


class _Turn:
    """Awaitable that yields one executor turn unless ``future`` is done (coroutine polling)."""

    def __init__(self, future: Future):
        self._future = future

    def __await__(self):
        if not self._future.done():
            yield


def _next_turn(future: Future) -> _Turn:
    return _Turn(future)


def is_flyable(result: PlanResult) -> bool:
    """Speed, end points, energy causality, bounds (and acceleration) hold; demand may fail."""
    cons = result.evaluation.constraints
    return all(cons[name].holds for name in FLYABLE_CONSTRAINTS if name in cons)


def constraint_text(check) -> str:
    """Describe a ConstraintCheck: 'holds (...)' or 'violated by X unit (equation)'."""
    unit = ' ' + check.unit if check.unit else ''
    if check.holds:
        return 'holds (margin {:.3g}{})'.format(abs(check.max_violation), unit)
    return 'violated by {:.6g}{} ({})'.format(check.max_violation, unit, check.equation)


def _respond(response: Trigger.Response, answer: tuple[bool, str] | None,
             timeout_s: float) -> Trigger.Response:
    """Fill a Trigger response with ``answer`` (success, text), or say it timed out."""
    if answer is None:
        response.success = False
        response.message = 'no answer within {:g} s; see diagnostics'.format(timeout_s)
    else:
        response.success, response.message = answer
    return response


class PlannerNode(Node):
    """Mission planner node; see the module docstring for topics, services and behaviour."""

    def __init__(self, node_name: str = 'planner', **kwargs):
        super().__init__(node_name, **kwargs)
        self._lock = threading.Condition()
        self._closed = False
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._declare_node_parameters()
        base = None
        config_file = self.get_parameter('config_file').value
        if config_file:
            base = load_config(config_file)
        declare_config_parameters(self, defaults=base)
        self._base = base
        self._cfg = config_from_node(self, base)
        reason = self._check_node_parameters(
            [self.get_parameter(name) for name in NODE_PARAMETERS])
        if reason:
            raise ConfigError(reason)
        install_config_validator(self, on_accepted=self._on_config_changed,
                                 extra_validator=self._check_node_parameters, base=base)
        self._frame_id = self.get_parameter('frame_id').value
        self._pose_frame_id = self.get_parameter('pose_frame_id').value
        self._pose_input = PoseInput(self.get_logger(), self._pose_frame_id)
        self._auto_start = bool(self.get_parameter('mission.auto_start').value)
        self._planner = Planner()

        # --- state (touched only from the default callback group unless under _lock) ---
        self._current: PlanResult | None = None
        self._start_s: float | None = None
        self._plan_id = -1
        self._plan_stamp_ns = 0
        self._replans = 0
        self._failed_replans = 0
        self._last_replan_reason = ''
        self._last_failure = ''
        self._last_refusal = ''
        self._policy = policy.ReplanPolicy()
        self._pose: tuple[float, np.ndarray] | None = None
        self._energy_j: float | None = None
        self._energy_log: list[tuple[float, float]] = []    # lockstep: (stamp, J)
        self._pose_log: list[tuple[float, np.ndarray]] = []  # lockstep: (stamp, xyz)
        self._step_pose: tuple[float, np.ndarray] | None = None  # lockstep: checked pose
        self._rejected: dict[str, int] = {}
        self._held_s: float | None = None      # lockstep: the step whose pose was checked
        self._checked_prev_s: float | None = None   # lockstep: stamp of the pose checked
        self._log_throttle = KeyedThrottle(LOG_THROTTLE_S)
        self._mission_done = False
        self._started_mono = time.monotonic()
        self._decided = False
        self._initial_outcome: SolveOutcome | None = None
        self._foreign_schedule: cv.Schedule | None = None
        self._foreign_plan: cv.PathPlan | None = None
        self._solve_wall_s = 1.0
        self._rate = 1.0
        self._rate_sample: tuple[float, float] | None = None
        # --- worker hand-off (under _lock) ---
        self._worker: threading.Thread | None = None
        self._running_job: SolveJob | None = None
        self._outcome: SolveOutcome | None = None
        self._ticket = 0
        self._pending: str | None = None
        self._served: list[tuple[int, bool, str]] = []
        # service calls awaiting the answer to a ticket: (ticket, deadline monotonic, future)
        self._waiters: list[tuple[int, float, Future]] = []
        # --- mission start (mission.auto_start false) ---
        self._start_cfg: Config | None = None
        self._start_t0_s: float | None = None
        self._start_requested = False
        self._preview: PlanResult | None = None

        self._pub_plan = self.create_publisher(Path, 'plan', LATCHED_QOS)
        self._pub_schedule = self.create_publisher(ScheduleMsg, 'schedule', LATCHED_QOS)
        self._pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               diagnostics_qos())
        self._pub_markers = None
        self._markers_pose_stamp: float | None = None
        if MarkerArray is not None:
            self._pub_markers = self.create_publisher(MarkerArray, 'markers', LATCHED_QOS)
        else:
            self.get_logger().warning('visualization_msgs is not installed: no markers '
                                      '(install ros-jazzy-visualization-msgs)')
        self.create_subscription(PoseStamped, 'pose', self._on_pose,
                                 POSE_QOS[self.get_parameter('pose_qos').value])
        self.create_subscription(Float64Stamped, 'energy_j', self._on_energy, SCALAR_QOS)
        # resume: a mission already under way is offered on `schedule` / `plan` (another
        # planner, a standby) or re-offered by the controller on `schedule/active` /
        # `plan/active` (after this planner crashed, its own latched samples are gone)
        # No QoS event handlers on these: they are destroyed when the resume window closes,
        # and an event handler being destroyed while the MultiThreadedExecutor adds it to
        # its wait set raises InvalidHandle in spin (seen at start-up under load).
        no_events = SubscriptionEventCallbacks(use_default_callbacks=False)
        self._resume_subs = [
            self.create_subscription(ScheduleMsg, topic, self._on_foreign_schedule,
                                     LATCHED_QOS, event_callbacks=no_events)
            for topic in ('schedule', 'schedule/active')
        ] + [
            self.create_subscription(Path, topic, self._on_foreign_plan, LATCHED_QOS,
                                     event_callbacks=no_events)
            for topic in ('plan', 'plan/active')
        ]
        # Reentrant: while one call waits for its solve, the next calls are taken at once
        # and refused as busy (_on_replan_service), instead of queueing behind it.
        self._srv_group = ReentrantCallbackGroup()
        self._service_busy = False
        self.create_service(Trigger, 'replan', self._on_replan_service,
                            qos_profile=REPLAN_SERVICE_QOS, callback_group=self._srv_group)
        self._goals: dict[bytes, tuple[Any, int, float]] = {}  # goal id -> (handle, ticket, t0)
        self._goal = None   # the goal being served (a new one preempts it)
        self._action_warned = False
        self._replan_action = self._create_replan_action()
        self._pub_preview = None
        if not self._auto_start:
            self._pub_preview = self.create_publisher(Path, 'plan/preview', LATCHED_QOS)
            self.create_service(Trigger, 'start', self._on_start_service,
                                callback_group=MutuallyExclusiveCallbackGroup())
        self._kick = self.create_guard_condition(self._on_kick)
        self.lockstep: LockstepStepper | None = None
        #: run_node: the guard condition and the coroutine services need a Python executor;
        #: in lockstep one thread (the step is on every step's critical path), else three
        self.events_executor_ok = False
        self.executor_threads = 3
        if self.get_parameter('lockstep').value:
            self.lockstep = LockstepStepper(self, self.get_name(), self._lockstep_step,
                                            on_processed=lambda _t: self._pre_clear())
            self.executor_threads = 1
        self._decide_timer = self.create_timer(0.05, self._try_decide, clock=self._steady)
        self.create_timer(self.get_parameter('diagnostics_period_s').value,
                          self._publish_diagnostics, clock=self._steady)
        self.create_timer(0.5, self._update_rate, clock=self._steady)
        self.create_timer(0.5, self._expire_waiters, clock=self._steady)

        self._start_job(SolveJob(kind='initial', reason='initial plan', cfg=self._cfg,
                                 ticket=0, scheme=self.get_parameter('scheme').value))
        self.get_logger().info(
            'planning the mission (N = {} slots of {:g} s, scheme {}; step solver {})'.format(
                self._cfg.num_slots, self._cfg.scenario.slot_s,
                self.get_parameter('scheme').value,
                describe_backend(self._cfg.solver.backend)))

    # --- parameters -------------------------------------------------------------------
    def _declare_node_parameters(self) -> None:
        """Declare NODE_PARAMETERS (node_params); ``pose_frame_id`` defaults to ``frame_id``."""
        fields = dict(NODE_PARAMETERS)
        pose_frame = fields.pop('pose_frame_id')
        values = declare_node_parameters(self, fields, writable=WRITABLE_PARAMETERS)
        declare_node_parameters(self, {'pose_frame_id': dataclasses.replace(
            pose_frame, default=values['frame_id'])})

    def _check_node_parameters(self, parameters: Sequence[Parameter]) -> str | None:
        for param in parameters:
            if param.name == 'pose_qos' and param.value not in POSE_QOS:
                return 'pose_qos must be one of {}, got {!r}'.format(
                    ', '.join(POSE_QOS), param.value)
            if param.name == 'scheme' and param.value not in SCHEMES:
                return 'scheme must be one of {}, got {!r}'.format(
                    ', '.join(SCHEMES), param.value)
            if param.name in ('frame_id', 'pose_frame_id') and not param.value:
                return '{} must not be empty'.format(param.name)
        return None

    def _on_config_changed(self, cfg: Config, keys: list[str]) -> None:
        self._cfg = cfg
        self.get_logger().info('parameters changed ({}): replanning'.format(', '.join(keys)))
        self._request('parameter change: ' + ', '.join(keys))

    # --- time helpers -------------------------------------------------------------------
    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _time_active(self) -> bool:
        """Return False while use_sim_time is on and no /clock message arrived (time 0)."""
        return self.get_clock().now().nanoseconds > 0

    def _update_rate(self) -> None:
        """Estimate the ROS-time / wall-time rate (the mission runner's speed-up)."""
        sample = (time.monotonic(), self._now_s())
        if self._rate_sample is not None:
            d_wall = sample[0] - self._rate_sample[0]
            d_ros = sample[1] - self._rate_sample[1]
            if d_wall > 0.2 and d_ros >= 0.0:
                self._rate = max(d_ros / d_wall, 0.0)
        self._rate_sample = sample

    # --- worker hand-off ----------------------------------------------------------------
    def _request(self, reason: str) -> int:
        """Queue a solve (thread-safe); returns the ticket the answer will carry."""
        with self._lock:
            self._ticket += 1
            self._pending = reason
            ticket = self._ticket
        self._kick.trigger()
        return ticket

    def _start_job(self, job: SolveJob) -> None:
        with self._lock:
            self._pending = None
            thread = threading.Thread(target=self._work, args=(job,), daemon=True,
                                      name='planner-solve')
            self._worker = thread
            self._running_job = job
        thread.start()
        self._goal_feedback('solving', job.ticket)

    def cancel_solve(self, ticket: int, why: str) -> bool:
        """Cancel the replan that will answer ``ticket``; return False if there is none.

        A running replan stops at its next BCD iteration and its plan is not adopted; a
        request not started yet is dropped.  Either way every request it would have
        answered gets (False, "replan cancelled (why); keeping plan K").
        """
        with self._lock:
            job = self._running_job if self._worker is not None else None
            if job is not None and job.ticket >= ticket and job.kind == 'replan':
                job.cancelled = why
            elif self._pending is not None and self._ticket >= ticket and \
                    self._current is not None:
                job, self._pending = None, None
                served = self._ticket
            else:
                return False
        if job is not None:
            self._planner.cancel()
        else:
            self._serve(served, False, self._cancel_text(why))
        return True

    def _cancel_text(self, why: str) -> str:
        return 'replan cancelled ({}); keeping plan {}'.format(why, self._plan_id)

    def _work(self, job: SolveJob) -> None:
        """Worker thread: run one solve, hand the outcome back, wake the executor."""
        t0 = time.monotonic()
        result, error = None, ''
        try:
            if job.kind == 'initial':
                result = plan_mission(job.cfg, job.scheme, planner=self._planner)
            else:
                result = replan(job.cfg, job.previous, job.slot_index, job.position_xy_m,
                                job.energy_j, planner=self._planner)
        except Exception as err:  # any solver failure must keep the node alive
            error = '{}: {}'.format(type(err).__name__, err)
        with self._lock:
            self._outcome = SolveOutcome(job, result, error, time.monotonic() - t0)
            if self._closed:
                return
            try:
                self._kick.trigger()
            except RuntimeError:  # the guard condition was destroyed meanwhile
                pass

    def destroy_node(self) -> None:
        """Destroy the node; a running solve is cancelled, and abandoned after ``WORKER_JOIN_S``.

        Called by :func:`.node_main.run_node` after the executor has stopped, so no callback
        runs any more; the worker never touches the node once ``_closed`` is set.
        """
        with self._lock:
            self._closed = True
            worker = self._worker
        self._planner.shutdown()      # a running solve stops at its next BCD iteration
        if worker is not None and worker is not threading.current_thread():
            worker.join(timeout=WORKER_JOIN_S)
        # rclpy's Node.destroy_node leaves waitables alone, and the action server holds
        # the node's handle: without this the node stays in the ROS graph of the process
        if self._replan_action is not None:
            self._replan_action.destroy()
            self._replan_action = None
        super().destroy_node()

    def _on_kick(self) -> None:
        """Executor side of the hand-off: handle a finished solve, start a pending one."""
        with self._lock:
            outcome, self._outcome = self._outcome, None
            if outcome is not None:
                self._worker = None
        if outcome is not None:
            self._handle_outcome(outcome)
        if self.lockstep is not None:
            # in lockstep a solve starts only in a held step (_lockstep_step), at its time
            self.lockstep.poll()
            return
        with self._lock:
            busy = self._worker is not None
            pending = self._pending
        if busy or pending is None or not self._decided:
            return
        job = self._capture_job(pending)
        if job is None:
            return
        self._start_job(job)

    def _capture_job(self, reason: str) -> SolveJob | None:
        """Snapshot the state a solve needs (in the executor); None when nothing to do."""
        with self._lock:
            ticket = self._ticket
        if self._current is None or self._start_s is None:
            cfg = self._start_cfg if self._start_requested else self._cfg
            if not self._auto_start and not self._start_requested:
                reason = 'initial plan'  # a parameter change before start: a new preview
            return SolveJob(kind='initial', reason=reason, cfg=cfg, ticket=ticket,
                            scheme=self.get_parameter('scheme').value)
        state = self._replan_state()
        if state is None:
            refusal = ('no replan: the mission has (almost) ended, no slot is left to '
                       're-optimise after the solve time (requested by {}); keeping plan '
                       '{}'.format(reason, self._plan_id))
            self._last_refusal = refusal
            self.get_logger().warning(refusal)
            self._serve(ticket, False, refusal)
            with self._lock:
                self._pending = None
            self._publish_diagnostics()
            return None
        slot_index, position, energy = state
        return SolveJob(kind='replan', reason=reason, cfg=self._cfg, ticket=ticket,
                        previous=self._current, slot_index=slot_index,
                        position_xy_m=position, energy_j=energy)

    def _replan_state(self) -> tuple[int, np.ndarray, float] | None:
        """Slot to replan from, predicted position and stored energy there (replan_policy).

        Free-running: the lookahead covers the expected solve time in ROS time (it scales
        with the /clock speed-up), and the latest pose and energy count as now.  Lockstep:
        the minimum lookahead, the pose and energy of the previous step at their stamps.
        """
        cfg = self._cfg
        slot_s = cfg.scenario.slot_s
        t = max(self._now_s() - self._start_s, 0.0)
        ahead = policy.lookahead_slots(self._policy_settings(), slot_s, self._solve_wall_s,
                                       self._rate, lockstep=self.lockstep is not None)
        sc = Scenario.from_config(cfg)
        q = self._current.q_xy_m
        margin = energy_margin_j(sc, q, self._current.tau)
        stored = np.concatenate([[sc.initial_energy_j], margin])  # stored[n]: at n slot_s
        pose = self._replan_pose()
        if pose is not None:
            pose = (t if self.lockstep is None else pose[0] - self._start_s, pose[1])
        energy = self._energy_sample()
        if energy is not None:
            energy = (t if energy[0] is None else energy[0] - self._start_s, energy[1])
        return policy.replan_state(q, stored, slot_s, sc.capacity_j, t, ahead, pose, energy)

    def _replan_pose(self) -> tuple[float, np.ndarray] | None:
        """Return the pose to replan from: the latest (free-running), the step's (lockstep)."""
        return self._pose if self.lockstep is None else self._step_pose

    def _energy_sample(self) -> tuple[float | None, float] | None:
        """Return the stored energy to replan from: (stamp or None for now, J); None if unknown.

        Free-running: the latest ``energy_j``, taken as now.  Lockstep: the sample of the
        previous step (the controller's sample of the current one may or may not be here).
        """
        if self.lockstep is None:
            return None if self._energy_j is None else (None, self._energy_j)
        prev = self.lockstep.processed_s
        if prev is None:
            return None
        return _latest_until(self._energy_log, prev)

    def _serve(self, ticket: int, success: bool, message: str) -> None:
        with self._lock:
            self._served.append((ticket, success, message))
            del self._served[:-50]
            self._lock.notify_all()
            waiting = [w for w in self._waiters if w[0] <= ticket]
            self._waiters = [w for w in self._waiters if w[0] > ticket]
        for _, _, fut in waiting:
            if not fut.done():
                fut.set_result((success, message))

    def _answer_of(self, ticket: int, timeout_s: float) -> Future:
        """Return a future of the answer (success, text) to ``ticket``; None after ``timeout_s``.

        Awaited by the service callbacks (coroutines): waiting for a solve blocks no
        executor thread.  The answer is the first one served with a ticket >= ``ticket``.
        """
        fut = Future(executor=self.executor)
        fut.add_done_callback(lambda _: None)    # set_result wakes the executor
        with self._lock:
            answer = next(((ok, text) for t, ok, text in self._served if t >= ticket), None)
            if answer is None:
                self._waiters.append((ticket, time.monotonic() + timeout_s, fut))
        if answer is not None:
            fut.set_result(answer)
        return fut

    def _expire_waiters(self) -> None:
        """Answer None to the service calls whose wait has timed out (steady timer)."""
        now = time.monotonic()
        with self._lock:
            expired = [w for w in self._waiters if w[1] <= now]
            self._waiters = [w for w in self._waiters if w[1] > now]
        for _, _, fut in expired:
            if not fut.done():
                fut.set_result(None)

    # --- outcomes -----------------------------------------------------------------------
    def _handle_outcome(self, outcome: SolveOutcome) -> None:
        job = outcome.job
        if job.cancelled:
            text = self._cancel_text(job.cancelled)
            self.get_logger().info(text)
            self._serve(job.ticket, False, text)
            self._publish_diagnostics()
            return
        self._solve_wall_s = max(outcome.wall_s, 0.05)
        if job.kind == 'initial' and not self._decided:
            self._initial_outcome = outcome
            self._try_decide()
            return
        if outcome.result is None:
            self._reject(job, 'solver failed: ' + outcome.error)
            return
        result = outcome.result
        if job.kind == 'initial' and self._current is not None and job.reason == 'initial plan':
            # A resumed mission already has its plan: the fresh whole-mission plan is moot.
            self._serve(job.ticket, True, 'initial plan superseded by the resumed mission')
            return
        if job.kind == 'initial' and not self._auto_start and self._start_s is None:
            self._handle_start_outcome(job, result)
            return
        if job.kind == 'initial':
            if not is_flyable(result):
                self._reject(job, 'plan not flyable ({}): {}'.format(
                    result.status.value, ', '.join(result.evaluation.failed())))
                return
            if self._start_s is None:
                self._start_s = self._mission_start()
            self._adopt(result, job, replanned=False)
            return
        current_ok = self._current is not None and self._current.feasible
        if result.feasible or (not current_ok and is_flyable(result)):
            late_s = self._now_s() - (self._start_s + job.slot_index * job.cfg.scenario.slot_s)
            if late_s > 0.0:
                self.get_logger().warning(
                    'replan arrived {:.3g} s after its first slot {} started'.format(
                        late_s, job.slot_index))
            self._adopt(result, job, replanned=True)
        else:
            self._reject(job, 'replan {} ({}): {}'.format(
                result.status.value, ', '.join(result.evaluation.failed()) or 'no plan',
                result.message))

    # --- mission start service (mission.auto_start false) ----------------------------------
    def _handle_start_outcome(self, job: SolveJob, result: PlanResult) -> None:
        """Publish a preview plan (before ``start``) or adopt the plan of ``start``."""
        if job.reason != START_REASON:
            self._preview = result
            self._pub_preview.publish(cv.plan_to_path(
                result.q_xy_m, job.cfg.scenario.altitude_m, self._now_s(),
                job.cfg.scenario.slot_s, self._frame_id))
            text = 'preview plan published on plan/preview ({}, {:.6g} bit); waiting for ' \
                'the start service'.format(result.status.value, float(result.objective_bits))
            self.get_logger().info(text)
            self._serve(job.ticket, True, text)
            self._publish_diagnostics()
            return
        if not is_flyable(result):
            self._start_requested = False
            self._reject(job, 'plan not flyable ({}): {}'.format(
                result.status.value, ', '.join(result.evaluation.failed())))
            return
        now = self._now_s()
        t0 = self._start_t0_s
        if t0 < now:
            # The solve took longer than mission.start_lead_s: the plan starts at the pose the
            # vehicle holds, so starting it now instead of in the past is safe.
            self.get_logger().warning('start plan ready {:.3g} s after the requested t0; '
                                      'mission starts now'.format(now - t0))
            t0 = now
        self._start_s = t0
        self._cfg = job.cfg
        self._adopt(result, job, replanned=False)

    def start_refusal(self) -> str | None:
        """Return why ``start`` is refused now (state, pose, reach), None when it may start."""
        if self._auto_start:
            return 'mission.auto_start is true: the mission started with the first plan'
        if self._start_requested or self._start_s is not None:
            return 'the mission is already {} (start requested for t0 = {:.3f} s)'.format(
                self.mission_state(), self._start_t0_s or 0.0)
        if self._pose is None:
            return 'no pose received yet on {} (frame {!r}): cannot plan from the vehicle ' \
                'position'.format(self.resolve_topic_name('pose'), self._pose_frame_id)
        sc = self._cfg.scenario
        position = np.asarray(self._pose[1][:2], dtype=float)
        distance_m = float(np.linalg.norm(np.asarray(sc.end_xy_m, dtype=float) - position))
        reach_m = float(sc.max_speed_mps) * float(sc.duration_s)
        if distance_m > reach_m:
            return ('q_F {} cannot be reached in time from the pose ({:.3f}, {:.3f}): '
                    '{:.6g} m > V_max * T = {:g} m/s * {:g} s = {:.6g} m'.format(
                        list(sc.end_xy_m), position[0], position[1], distance_m,
                        sc.max_speed_mps, sc.duration_s, reach_m))
        return None

    def mission_state(self) -> str:
        """Return the state: waiting for start, planning, running or ended (diagnostics)."""
        if self._start_s is None:
            if not self._auto_start and not self._start_requested:
                return 'waiting for start'
            return 'planning'
        end_s = self._start_s + (self._cfg.num_slots + 1) * self._cfg.scenario.slot_s
        return 'ended' if self._now_s() > end_s else 'running'

    async def _on_start_service(self, request: Trigger.Request,
                                response: Trigger.Response) -> Trigger.Response:
        """``start``: plan from the current pose and stored energy, t0 = now + lead."""
        refusal = self.start_refusal()
        if refusal is not None:
            response.success, response.message = False, 'start refused: ' + refusal
            self.get_logger().warning(response.message)
            return response
        cfg = self._cfg
        energy_j = self._energy_j if self._energy_j is not None else \
            cfg.buffer.initial_energy_j
        energy_j = float(min(max(energy_j, 0.0), cfg.buffer.capacity_j))
        position = self._pose[1][:2]
        try:
            start_cfg = cfg.updated({'scenario.start_xy_m': [float(v) for v in position],
                                     'buffer.initial_energy_j': energy_j})
        except ConfigError as err:
            response.success, response.message = False, 'start refused: {}'.format(err)
            return response
        self._start_cfg = start_cfg
        self._start_t0_s = self._now_s() + float(
            self.get_parameter('mission.start_lead_s').value)
        self._start_requested = True
        self.get_logger().info('start: planning from ({:.3f}, {:.3f}) with {:.6g} J stored, '
                               't0 = {:.3f} s'.format(position[0], position[1], energy_j,
                                                      self._start_t0_s))
        ticket = self._request(START_REASON)
        timeout = float(cfg.solver.time_limit_s) + 30.0
        return _respond(response, await self._answer_of(ticket, timeout), timeout)

    def _mission_start(self) -> float:
        pinned = float(self.get_parameter('mission.start_time_s').value)
        return pinned if pinned > 0.0 else self._now_s()

    def _adopt(self, result: PlanResult, job: SolveJob, replanned: bool) -> None:
        self._current = result
        self._plan_id += 1
        if replanned:
            self._replans += 1
            self._last_replan_reason = job.reason
            self._policy.adopted(self._now_s())
        self._publish_plan()
        text = 'plan {} published ({}, {}: {:.6g} bit planned, {} iterations, {:.3g} s)'.format(
            self._plan_id, job.reason, result.status.value, self._planned_bits(),
            result.iterations, result.solve_time_s)
        self.get_logger().info(text)
        self._serve(job.ticket, True, text)
        self._publish_diagnostics()

    def _reject(self, job: SolveJob, why: str) -> None:
        if job.kind == 'replan':
            self._failed_replans += 1
        self._last_failure = '{}: {}'.format(job.reason, why)
        keep = ('keeping plan {}'.format(self._plan_id) if self._current is not None
                else 'no plan published')
        text = '{} failed: {}; {}'.format(job.reason, why, keep)
        self.get_logger().error(text)
        self._serve(job.ticket, False, text)
        self._publish_diagnostics()

    # --- start / resume -----------------------------------------------------------------
    def _try_decide(self) -> None:
        """After resume.wait_s and the initial solve: start a new mission or resume one."""
        if self._decided:
            return
        if self._replan_action is None and not self._action_warned:
            self._action_warned = True
            self.get_logger().warning(
                'uavbc_interfaces has no Replan action (built before it; rebuild it with '
                'scripts/build_interfaces.py): no replan_action, the replan service works')
        waited = time.monotonic() - self._started_mono
        if waited < self.get_parameter('resume.wait_s').value or not self._time_active():
            return
        foreign = self._foreign_schedule
        if foreign is not None and foreign.num_slots == self._cfg.num_slots and \
                foreign.end_time_s > self._now_s():
            self._decided = True
            self._drop_resume_subs()
            self._resume(foreign)
            return
        if self._initial_outcome is None:
            return
        if foreign is not None:
            self.get_logger().info('a latched schedule of another mission was found ({}); '
                                   'starting a new mission'.format(
                                       'ended' if foreign.end_time_s <= self._now_s()
                                       else 'different N'))
        self._decided = True
        self._drop_resume_subs()
        outcome, self._initial_outcome = self._initial_outcome, None
        self._handle_outcome(outcome)
        self._kick.trigger()

    def _drop_resume_subs(self) -> None:
        self._decide_timer.cancel()
        for sub in self._resume_subs:
            self.destroy_subscription(sub)
        self._resume_subs = []

    def _resume(self, foreign: cv.Schedule) -> None:
        cfg = self._cfg
        sc = Scenario.from_config(cfg)
        self._start_s = foreign.start_time_s
        self._plan_id = foreign.plan_id
        self._plan_stamp_ns = max(self._plan_stamp_ns, foreign.stamp_ns or 0)
        plan = self._foreign_plan
        if plan is not None and plan.num_slots == cfg.num_slots and (
                foreign.stamp_ns is None or plan.stamp_ns == foreign.stamp_ns):
            q = plan.q_xy_m
        elif self._initial_outcome is not None and self._initial_outcome.result is not None:
            q = self._initial_outcome.result.q_xy_m
        else:
            q = None
        if q is not None:
            ev = evaluate_plan(sc, q, foreign.tau, foreign.eta)
            adopted = PlanResult(
                status=PlanStatus.OPTIMAL if ev.feasible else PlanStatus.INFEASIBLE,
                q_xy_m=np.array(q), tau=foreign.tau.copy(), eta=foreign.eta.copy(),
                evaluation=ev, history_bits=[ev.objective_bits], iterations=0,
                solve_time_s=0.0, message='adopted from the latched plan/schedule')
            job = SolveJob(kind='resume', reason='resume of mission started at {:.3f} s'.format(
                foreign.start_time_s), cfg=cfg, ticket=0)
            self._adopt(adopted, job, replanned=False)
        self.get_logger().info('resuming the mission started at {:.3f} s (plan {}); '
                               'replanning from the current state'.format(
                                   foreign.start_time_s, foreign.plan_id))
        self._initial_outcome = None
        self._request('resume')

    def _on_foreign_schedule(self, msg: ScheduleMsg) -> None:
        if self._decided or self._plan_id >= 0:
            return
        try:
            self._foreign_schedule = cv.schedule_from_msg(msg)
        except ValueError as err:
            self._reject_msg('schedule', str(err))

    def _on_foreign_plan(self, msg: Path) -> None:
        if self._decided or self._plan_id >= 0:
            return
        try:
            self._foreign_plan = cv.path_to_plan(msg, self._frame_id)
        except ValueError as err:
            self._reject_msg('plan', str(err))

    # --- inputs -------------------------------------------------------------------------
    def _reject_msg(self, topic: str, reason: str) -> None:
        reason = bounded(reason)
        self._rejected[topic] = self._rejected.get(topic, 0) + 1
        if self._log_throttle.allow(topic):   # one period per topic, not per call site
            self.get_logger().warning('rejected {} message: {}'.format(topic, reason))

    def _on_energy(self, msg: Float64Stamped) -> None:
        try:
            sample = cv.sample_from_msg(msg, 'energy_j', low=0.0)
        except ValueError as err:
            self._reject_msg('energy_j', str(err))
            return
        self._energy_j = sample.value
        if self.lockstep is not None:
            log = self._energy_log
            if not log or sample.stamp_s > log[-1][0]:
                log.append((sample.stamp_s, sample.value))
                del log[:-ENERGY_LOG_LEN]
            self.lockstep.poll()
            self._pre_clear()

    def _on_pose(self, msg: PoseStamped) -> None:
        # frame, finite position, stale / future (pose.max_age_s, which may change at run
        # time) and out of order: the pose input shared with the execution nodes
        max_age = float(self.get_parameter('pose.max_age_s').value)
        self._pose_input.gate.max_age_s = max_age
        self._pose_input.gate.max_future_s = max_age
        accepted = self._pose_input.accept(msg, self._now_s())
        if accepted is None:
            return
        stamp, pos = accepted
        self._pose = (stamp, pos)
        if self.lockstep is not None:
            log = self._pose_log
            if not log or stamp > log[-1][0]:
                log.append((stamp, pos))
                del log[:-ENERGY_LOG_LEN]
            self.lockstep.poll()    # the deviation is checked in the next step
            self._pre_clear()       # ... or now, when the step after this one is known
            return
        self._check_deviation(stamp, pos)

    def _check_deviation(self, stamp: float, pos: np.ndarray) -> None:
        """Deviation from the plan at ``stamp``; request a replan when it is too large."""
        if self._current is None or self._start_s is None:
            return
        slot_s = self._cfg.scenario.slot_s
        t = stamp - self._start_s
        if not policy.mission_time_in_range(t, slot_s, self._cfg.num_slots):
            if t > 0.0 and not self._mission_done:
                self._mission_done = True
                self.get_logger().info('mission complete (plan {}, {} replans)'.format(
                    self._plan_id, self._replans))
            return
        dev = float(np.linalg.norm(pos[:2] - policy.planned_position(
            self._current.q_xy_m, slot_s, t)))
        with self._lock:
            busy = self._worker is not None or self._pending is not None
        reason = self._policy.observe(policy.Deviation(stamp, t, dev),
                                      self._policy_settings(), busy)
        if reason is not None:
            self._request(reason)

    def _policy_settings(self) -> policy.ReplanSettings:
        """Return the ``replan.*`` parameters now (they may change while the node runs)."""
        return policy.ReplanSettings(
            deviation_m=float(self.get_parameter('replan.deviation_m').value),
            min_interval_s=float(self.get_parameter('replan.min_interval_s').value),
            min_lookahead_slots=int(self.get_parameter('replan.min_lookahead_slots').value))

    def _lockstep_step(self, t_s: float) -> bool:
        """Lockstep tick at t_s: check the pose of the previous step, solve a replan at t_s.

        Needs the vehicle's pose and the controller's energy of the previous step (they
        were published before those nodes reported it, so they are normally here when t_s
        arrives; samples of t_s that may have arrived too are not used).  The step is held
        (not reported) while a solve runs: ROS time stands still, and the plan is published
        at t_s, whatever the solve's wall time (the runner then waits until the vehicle and
        the controller have it before the next step).
        """
        prev = self.lockstep.processed_s
        if prev is not None:
            pose = _latest_until(self._pose_log, prev)
            energy = _latest_until(self._energy_log, prev)
            if pose is None or pose[0] < prev - 1e-9 or energy is None or \
                    energy[0] < prev - 1e-9:
                return False
        with self._lock:
            busy = self._worker is not None or self._outcome is not None
        if busy or not self._decided:
            return False
        if prev is not None and (self._held_s is None or self._held_s < t_s - 1e-9):
            self._held_s = t_s      # once per step (a replan adopted at t_s is not rechecked)
            self._check_step_pose(prev, pose)
        if prev is not None and self.lockstep.cleared_s is not None and \
                self.lockstep.cleared_s >= prev - 1e-9:
            return True     # cleared in advance (_pre_clear): a request since waits a step
        with self._lock:
            pending = self._pending
        if pending is None:
            return True
        job = self._capture_job(pending)
        if job is None:
            return True
        self._start_job(job)
        return False

    def _check_step_pose(self, prev_s: float, pose: tuple[float, np.ndarray]) -> None:
        """Check the deviation of the pose of step ``prev_s``, once per step."""
        if self._checked_prev_s is not None and self._checked_prev_s >= prev_s - 1e-9:
            return
        self._checked_prev_s = prev_s
        self._step_pose = pose
        self._check_deviation(pose[0], pose[1])

    def _pre_clear(self) -> None:
        """Lockstep: report in advance that the next step needs no replan (clear report).

        The check of the next step uses only the pose and the energy of the step processed
        last, so once they are here the node knows whether it will hold the next step.  When
        it will not, the runner need not wait for its ack of that step (:mod:`.lockstep`).
        The check is the same as :meth:`_lockstep_step` would make (and is not repeated).
        """
        stepper = self.lockstep
        if stepper is None or stepper.waiting_for_s() is not None:
            return
        prev = stepper.processed_s
        if prev is None or (stepper.cleared_s is not None and stepper.cleared_s >= prev - 1e-9):
            return
        pose = _latest_until(self._pose_log, prev)
        energy = _latest_until(self._energy_log, prev)
        if pose is None or pose[0] < prev - 1e-9 or energy is None or energy[0] < prev - 1e-9:
            return
        with self._lock:
            busy = self._worker is not None or self._outcome is not None
        if busy or not self._decided:
            return
        self._check_step_pose(prev, pose)
        with self._lock:
            pending = self._pending
        if pending is None:
            stepper.report_clear(prev)

    # --- service ------------------------------------------------------------------------
    async def _on_replan_service(self, request: Trigger.Request,
                                 response: Trigger.Response) -> Trigger.Response:
        """Replan and answer with the outcome; while another call waits: refuse as busy."""
        with self._lock:
            busy, self._service_busy = self._service_busy, True
        if busy:
            response.success = False
            response.message = ('busy: another replan call is being served; call again when '
                                'it has been answered')
            return response
        try:
            ticket = self._request('replan service')
            timeout = float(self._cfg.solver.time_limit_s) + 30.0
            answer = await self._answer_of(ticket, timeout)
        finally:
            with self._lock:
                self._service_busy = False
        return _respond(response, answer, timeout)

    # --- replan action (replan_action) ------------------------------------------------------
    def _create_replan_action(self):
        """Create the ``replan_action`` server (None without the interface's action)."""
        if ReplanAction is None:
            return None     # said once the node runs (_try_decide), not amid start-up errors
        from rclpy.action import ActionServer, CancelResponse, GoalResponse
        return ActionServer(
            self, ReplanAction, 'replan_action', execute_callback=self._execute_goal,
            goal_callback=lambda goal: GoalResponse.ACCEPT,
            handle_accepted_callback=self._on_goal_accepted,
            cancel_callback=lambda handle: CancelResponse.ACCEPT,
            callback_group=self._srv_group)

    def _on_goal_accepted(self, handle) -> None:
        """One goal at a time: a new goal preempts (aborts, cancels the solve of) the old."""
        old, self._goal = self._goal, handle
        if old is not None and old.is_active:
            entry = self._goals.get(bytes(old.goal_id.uuid))
            old.abort()
            if entry is not None:
                self.cancel_solve(entry[1], 'preempted by a new replan_action goal')
        handle.execute()

    async def _execute_goal(self, handle):
        """Serve a goal: request a replan, await its answer; cancel stops the solve."""
        key = bytes(handle.goal_id.uuid)
        reason = 'replan action' + (': ' + bounded(handle.request.reason)
                                    if handle.request.reason else '')
        started = time.monotonic()
        ticket = self._request(reason)
        self._goals[key] = (handle, ticket, started)
        self._send_feedback(handle, 'queued', started)
        timeout = float(self._cfg.solver.time_limit_s) + 30.0
        answer = self._answer_of(ticket, timeout)
        cancelling = False
        while not answer.done():
            if handle.is_cancel_requested and not cancelling:
                cancelling = True
                if not self.cancel_solve(ticket, 'cancelled by the replan_action client'):
                    break      # nothing cancellable (an initial plan): answer as it is
            await _next_turn(answer)
        self._goals.pop(key, None)
        result = ReplanAction.Result()
        got = answer.result() if answer.done() else None
        if got is None and not answer.done():
            result.success, result.message = False, self._cancel_text(
                'cancelled by the replan_action client')
        elif got is None:
            result.success = False
            result.message = 'no answer within {:g} s; see diagnostics'.format(timeout)
        else:
            result.success, result.message = bool(got[0]), got[1]
        result.plan_id = int(self._plan_id)
        if handle.is_cancel_requested:
            handle.canceled()
        elif not handle.is_active:
            pass        # aborted: preempted by a newer goal
        elif result.success:
            handle.succeed()
        else:
            handle.abort()
        return result

    def _send_feedback(self, handle, state: str, started: float) -> None:
        feedback = ReplanAction.Feedback()
        feedback.state = state
        feedback.elapsed_s = time.monotonic() - started
        try:
            handle.publish_feedback(feedback)
        except Exception:       # noqa: BLE001 - the goal ended meanwhile: no feedback
            pass

    def _goal_feedback(self, state: str, ticket: int) -> None:
        """Feedback ``state`` to every goal the solve of ``ticket`` answers."""
        for handle, goal_ticket, started in list(self._goals.values()):
            if goal_ticket <= ticket and handle.is_active:
                self._send_feedback(handle, state, started)

    # --- outputs ------------------------------------------------------------------------
    def _planned_bits(self) -> float:
        if self._current is None:
            return 0.0
        sc = Scenario.from_config(self._cfg)
        return float(np.sum(delivered_bits_per_slot(sc, self._current.q_xy_m,
                                                    self._current.tau, self._current.eta)))

    def _next_plan_stamp_ns(self) -> int:
        """Plan stamp: ROS time now [ns], strictly later than the previous plan's."""
        now_ns = int(self.get_clock().now().nanoseconds)
        self._plan_stamp_ns = max(now_ns, self._plan_stamp_ns + 1)
        return self._plan_stamp_ns

    def _publish_plan(self) -> None:
        cfg = self._cfg
        res = self._current
        stamp_ns = self._next_plan_stamp_ns()
        self._pub_plan.publish(cv.plan_to_path(res.q_xy_m, cfg.scenario.altitude_m,
                                               self._start_s, cfg.scenario.slot_s,
                                               self._frame_id, stamp_ns=stamp_ns))
        self._pub_schedule.publish(cv.schedule_to_msg(cv.Schedule(
            start_time_s=self._start_s, slot_s=cfg.scenario.slot_s, plan_id=self._plan_id,
            tau=np.clip(res.tau, 0.0, 1.0),
            eta=np.clip(res.eta, 0.0, np.nextafter(1.0, 0.0)), stamp_ns=stamp_ns,
            frame_id=self._frame_id)))
        if self.lockstep is not None:
            self.lockstep.report_plan(stamp_ns)
        self._publish_markers()

    def marker_specs(self) -> list:
        """Return the markers of the current plan and the last pose (tests use it too)."""
        if self._current is None:
            return []
        sc = self._cfg.scenario
        pose = self._pose
        return plan_markers(
            self._current.q_xy_m, self._current.tau, sc.slot_s, sc.altitude_m,
            sc.source_xy_m, sc.destination_xy_m, self._plan_id, stamp_ns=self._plan_stamp_ns,
            ub_xyz_m=None if pose is None else pose[1],
            ub_stamp_ns=0 if pose is None else max(0, int(round(pose[0] * 1e9))))

    def _publish_markers(self, only_if_moved: bool = False) -> None:
        """Publish ``markers`` (latched): on every plan, and when the UB has moved."""
        if self._pub_markers is None or self._current is None:
            return
        pose_stamp = None if self._pose is None else self._pose[0]
        if only_if_moved and pose_stamp == self._markers_pose_stamp:
            return
        self._markers_pose_stamp = pose_stamp
        self._pub_markers.publish(to_marker_array(self.marker_specs(), self._frame_id))

    def diagnostic_values(self) -> dict[str, Any]:
        """Key/values of the planner's DiagnosticStatus (also used by tests)."""
        values: dict[str, Any] = {
            'plan_id': self._plan_id,
            'replans': self._replans,
            'failed_replans': self._failed_replans,
            'last_replan_reason': self._last_replan_reason,
            'last_failure': self._last_failure,
            'last_refused_replan': self._last_refusal,
            'deviation_m': self._policy.deviation_m,
            'max_deviation_m': self._policy.max_deviation_m,
            'mean_deviation_m': self._policy.mean_deviation_m,
            'plan_subscribers': self._pub_plan.get_subscription_count(),
            'mission_state': self.mission_state(),
            'schedule_subscribers': self._pub_schedule.get_subscription_count(),
        }
        if self._start_s is not None:
            values['mission_start_time_s'] = self._start_s
            values['mission_end_time_s'] = self._start_s + (
                self._cfg.num_slots + 1) * self._cfg.scenario.slot_s
        res = self._current
        if res is not None:
            values.update({
                'status': res.status.value,
                'feasible': bool(res.feasible),
                'planned_bits': self._planned_bits(),
                'objective_bits': float(res.objective_bits),
                'served_bits': float(res.served_bits),
                'first_slot': int(getattr(res, 'first_slot', 0)),
                'iterations': int(res.iterations),
                'solve_time_s': float(res.solve_time_s),
                'message': res.message,
            })
            for name, check in res.evaluation.constraints.items():
                values['constraint.' + name] = constraint_text(check)
        rejected = dict(self._rejected)
        if self._pose_input.rejections:
            rejected['pose'] = self._pose_input.rejections
        for topic, count in sorted(rejected.items()):
            values['rejected.' + topic] = count
        return values

    def _publish_diagnostics(self) -> None:
        if self._current is None:
            level = DiagnosticStatus.ERROR if self._last_failure else DiagnosticStatus.OK
            message = self._last_failure or self.mission_state()
        elif not self._current.feasible or self._last_failure:
            level = DiagnosticStatus.WARN
            message = self._last_failure or 'plan {} does not meet: {}'.format(
                self._plan_id, ', '.join(self._current.evaluation.failed()))
        else:
            level = DiagnosticStatus.OK
            message = 'plan {} ({})'.format(self._plan_id, self._current.status.value)
        status = cv.diagnostic_status(diagnostic_name(self), level, message,
                                      self.diagnostic_values())
        self._pub_diag.publish(cv.diagnostic_array(self._now_s(), [status]))
        self._publish_markers(only_if_moved=True)


def main(args: list[str] | None = None) -> int:
    """Console script ``planner``; exit status 2 on an invalid configuration."""
    return run_node('planner', PlannerNode, args, threads=3)


if __name__ == '__main__':
    sys.exit(main())
