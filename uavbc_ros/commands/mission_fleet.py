"""``uavbc mission`` for a fleet (``fleet.size`` = K > 1): K UBs flown together over DDS.

One ``planner`` (:mod:`uavbc_ros.nodes.fleet_planner_node`, root namespace) plans the fleet
and publishes UB k's plan and schedule on ``ub<k>/plan`` / ``ub<k>/schedule``; UB k's
``vehicle_sim``, ``channel_sim`` and ``backscatter_controller`` run in namespace ``ub<k>``
(``--ros-args -r __ns:=/ub<k>``; their topics are relative, so they see their own plan,
schedule, pose, ...), ``vehicle_sim`` starting at UB k's q_I (``fleet.start_xy_m``).  The
runner observes each namespace with its own :class:`MissionObserver` and drives one
``/clock`` in lockstep for all of them: a step is published when every live node of every
UB has reported the previous one (``ub<k>/lockstep/ack``).

A dead UB node leaves the others flying: when a node of UB k exits, the runner stops UB k's
other nodes, takes them out of the lockstep, prints one line (``UB k lost: ...``) and flies
the other UBs to the mission end; the summary says which UB was lost and why
(``fleet.lost_ubs``, ``fleet.ubs[k].lost``) and the run fails (exit 1).  A dead planner, or
every UB lost, stops the mission as for one UB.

The summary keeps the single-UB keys (for the fleet: planned, delivered and as-flown bits
summed over the UBs, the minimum energy over the UBs, the rest of UB 0) and adds
``fleet``: ``size``, ``ubs`` (the single-UB summary of each UB, with ``ub`` and
``namespace``), the fleet totals, ``min_separation_flown_m`` (closest horizontal distance
between two UBs' poses at the same ROS time), of the final schedules and plans (after any
replan) ``max_tau_sum`` (time sharing: <= 1) and ``planned_min_separation_m`` (>= d_min),
and ``lost_ubs``.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np

from uavbc_ros.commands import mission as base
from uavbc_ros.core.config import Config, ConfigError
from uavbc_ros.core.errors import MissionError
from uavbc_ros.core.fleet.scenario import FleetScenario
from uavbc_ros.nodes.lockstep import ACK_TOPIC
import yaml

#: The fleet planner node (root namespace, node name ``planner``).
FLEET_PLANNER = ('planner', 'uavbc_ros.nodes.fleet_planner_node')
#: Per-UB nodes: name -> module (started once per UB, in its namespace).
UB_NODES = {name: module for name, module in base.MISSION_NODES.items() if name != 'planner'}
#: The lockstep nodes of one UB (the fleet planner does not take part in lockstep).
UB_LOCKSTEP_NODES = tuple(name for name in base.LOCKSTEP_NODES if name in UB_NODES)


def ub_namespace(k: int) -> str:
    """Namespace of UB k."""
    return 'ub{}'.format(int(k))


def check_fleet_options(cfg: Config, options: base.MissionOptions) -> FleetScenario:
    """Return the fleet of ``cfg``; ConfigError (exit 2, one line) if it cannot be flown."""
    fsc = FleetScenario.from_config(cfg)
    if options.vehicle != 'sim':
        raise ConfigError('fleet.size > 1 needs --vehicle sim, got --vehicle {}'.format(
            options.vehicle))
    if not options.lockstep:
        raise ConfigError('fleet.size > 1 needs lockstep (drop --no-lockstep)')
    return fsc


class FleetAcks:
    """Lockstep view of K observers: node names ``ub<k>/<node>``; lost UBs are ignored."""

    def __init__(self, observers: list):
        self.observers = observers
        self.lost: set[int] = set()

    def publish_clock(self, t_s: float) -> None:
        """Publish /clock (one publisher, UB 0's observer)."""
        self.observers[0].publish_clock(t_s)

    def acks(self) -> dict[str, float]:
        """Latest ROS time reported by each node, ``ub<k>/<node>``."""
        out = {}
        for k, obs in enumerate(self.observers):
            out.update({'{}/{}'.format(ub_namespace(k), name): t_s
                        for name, t_s in obs.acks().items()})
        return out

    def _by_ub(self, times: dict[str, float]) -> dict[int, dict[str, float]]:
        """Split ``ub<k>/<node>`` -> time into UB k -> node -> time (live UBs only)."""
        groups: dict[int, dict[str, float]] = {}
        for name, t_s in times.items():
            ns, node = name.split('/', 1)
            k = int(ns[2:])
            if k not in self.lost:
                groups.setdefault(k, {})[node] = t_s
        return groups

    def wait_acks_until(self, required: dict[str, float], timeout_s: float,
                        cleared: dict[str, float] | None = None) -> set[str]:
        """Wait until each live node has processed its time; the live nodes still missing.

        ``cleared`` as in :meth:`MissionObserver.wait_acks_until`, with namespaced names.
        """
        deadline = time.monotonic() + timeout_s
        clears = self._by_ub(cleared or {})
        missing = set()
        for k, group in self._by_ub(required).items():
            left = max(deadline - time.monotonic(), 0.0)
            missing |= {'{}/{}'.format(ub_namespace(k), node)
                        for node in self.observers[k].wait_acks_until(
                            group, left, clears.get(k))}
        return missing


class FleetMissionRunner(base.MissionRunner):
    """The mission runner for K > 1 UBs (module docstring)."""

    def __init__(self, cfg: Config, options: base.MissionOptions):
        self.fsc = check_fleet_options(cfg, options)
        super().__init__(cfg, options)
        self.size = self.fsc.size
        self.lost: dict[int, str] = {}
        #: the planner's reason when it refused to fly its plan (exit 3)
        self.infeasible = ''

    # --- processes ----------------------------------------------------------------------
    def _write_params(self) -> Path:
        path = super()._write_params()
        data = yaml.safe_load(path.read_text())
        # the fleet lists are configuration keys only (rcl cannot parse nested lists in a
        # params file); the fleet planner and the recorder read them from config_file
        from uavbc_ros.core.config import SCHEMA
        from uavbc_ros.nodes.ros_params import NOT_ROS_KINDS
        for section in data.values():
            params = section.get('ros__parameters', {})
            for key in [k for k in params if k in SCHEMA and SCHEMA[k].kind in NOT_ROS_KINDS]:
                del params[key]
        for k, sc in enumerate(self.fsc.ubs):
            data['/{}/vehicle_sim'.format(ub_namespace(k))] = {'ros__parameters': {
                'scenario.start_xy_m': [float(v) for v in sc.start_xy_m]}}
        cfg_path = self.log_dir / 'fleet_config.yaml'
        error = base.write_output(cfg_path, yaml.safe_dump(self.cfg.nested(), sort_keys=False,
                                                           default_flow_style=None))
        if error:
            raise MissionError('configuration file: {}'.format(error))
        data.setdefault('/planner', {'ros__parameters': {}})['ros__parameters'][
            'config_file'] = str(cfg_path)
        if self.options.bag_dir is not None:
            # one bag for the whole fleet: every UB's topics, namespaced, and /diagnostics
            data['/recorder'] = {'ros__parameters': {
                'topics': self.recorded_topics(), 'config_file': str(cfg_path)}}
        error = base.write_output(path, yaml.safe_dump(data, sort_keys=False,
                                                       default_flow_style=None))
        if error:
            raise MissionError('parameter file: {}'.format(error))
        return path

    def recorded_topics(self) -> list[str]:
        """Topics of the fleet's bag: ``ub<k>/<topic>`` per UB, and ``/diagnostics``."""
        from uavbc_ros.analysis.topics import MISSION_TOPICS
        topics = ['{}/{}'.format(ub_namespace(k), spec.name) for k in range(self.size)
                  for spec in MISSION_TOPICS if not spec.absolute]
        return topics + [spec.record_name for spec in MISSION_TOPICS if spec.absolute]

    @staticmethod
    def _command(name: str, module: str) -> list[str]:
        if module == FLEET_PLANNER[1]:
            return [sys.executable, '-m', module]
        return base.MissionRunner._command(name.rsplit('/', 1)[-1], module)

    def _start_fleet(self, params_file: Path) -> None:
        self._start(FLEET_PLANNER[0], FLEET_PLANNER[1], params_file, [])
        for k in range(self.size):
            ns = ub_namespace(k)
            (self.log_dir / ns).mkdir(exist_ok=True)
            for name, module in UB_NODES.items():
                self._start('{}/{}'.format(ns, name), module, params_file,
                            ['-r', '__ns:=/{}'.format(ns)])
        if self.options.bag_dir is not None:
            self._start(base.RECORDER[0], base.RECORDER[1], params_file,
                        ['-p', 'bag_dir:={}'.format(self.options.bag_dir)])

    @staticmethod
    def _ub_of(name: str) -> int | None:
        head = name.split('/', 1)[0]
        return int(head[2:]) if '/' in name and head.startswith('ub') else None

    def _fatal_dead(self) -> list:
        """Dead nodes that stop the mission; a dead UB node only takes its UB out."""
        dead = self._dead()
        fatal = []
        for node in dead:
            k = self._ub_of(node.name)
            if k is None:
                fatal.append(node)
                continue
            if k in self.lost:
                continue
            self.lost[k] = 'node {} exited with status {} (log {})'.format(
                node.name, node.proc.returncode, node.log_path)
            self._acks.lost.add(k)
            print('uavbc mission: UB {} lost: {}; the other UBs fly on'.format(
                k, self.lost[k]), file=sys.stderr, flush=True)
            others = [n for n in self.nodes if self._ub_of(n.name) == k
                      and n.proc.poll() is None]
            self._stop_nodes(others, 5.0, 2.0)
        if len(self.lost) == self.size:
            fatal = dead
        return fatal

    def _dead_or_foreign(self) -> str:
        dead = self._fatal_dead()
        if dead:
            return self._death_text(dead)
        return self._foreign()

    def _foreign(self) -> str:
        if time.monotonic() - self._foreign_checked < base.FOREIGN_CHECK_S:
            return ''
        self._foreign_checked = time.monotonic()
        for k, obs in enumerate(self.observers):
            reason = obs.foreign_planner()
            if reason:
                return ('foreign planner on ROS domain {}: {}; the mission was stopped'
                        .format(self.options.domain_id, reason))
        return ''

    # --- the mission: the hooks of base.MissionRunner.run() -----------------------------
    def _lockstep(self) -> bool:
        return True

    def _first_observer(self, context):
        """Return UB 0's observer (it publishes /clock); the others join in _start_and_fly."""
        from uavbc_ros.nodes.mission_observer import MissionObserver
        self.observers = [MissionObserver(self.cfg, context, lockstep=True,
                                          namespace=ub_namespace(0))]
        return self.observers[0]

    def _all_observers(self, observer) -> list:
        return list(self.observers)

    def _make_clock(self, observer):
        """Return one lockstep /clock over every UB's acks."""
        self._acks = FleetAcks(self.observers)
        nodes = {'{}/{}'.format(ub_namespace(k), name)
                 for k in range(self.size) for name in UB_LOCKSTEP_NODES}
        trailing = tuple('{}/{}'.format(ub_namespace(k), name)
                         for k in range(self.size) for name in base.LOCKSTEP_TRAILING
                         if name in UB_LOCKSTEP_NODES)
        return base.LockstepClock(self._acks, nodes, self.options.speed,
                                  self.options.lockstep_timeout_s, self._fatal_dead,
                                  self._death_text, trailing=trailing)

    def _start_and_fly(self, context, executor, params_file: Path, observer, clock) -> str:
        from uavbc_ros.nodes.mission_observer import MissionObserver
        for k in range(1, self.size):
            obs = MissionObserver(self.cfg, context, lockstep=True, namespace=ub_namespace(k))
            self.observers.append(obs)
            executor.add_node(obs)
        self._start_fleet(params_file)
        failure = self._wait_ready_fleet(clock)
        if not failure:
            failure = self._fly_fleet(clock)
        return failure

    def _run_summary(self, observer) -> dict[str, Any]:
        return self._fleet_summary()

    def _run_ok(self) -> bool:
        return not self.lost

    def _required_names(self) -> set[str]:
        names = {FLEET_PLANNER[0]} | set(UB_NODES)
        return names | ({base.RECORDER[0]} if self.options.bag_dir else set())

    def _live(self) -> list[int]:
        return [k for k in range(self.size) if k not in self.lost]

    def _wait_ready_fleet(self, clock) -> str:
        """Every UB's nodes up and matched, the first step reported, every plan latched."""
        deadline = time.monotonic() + self.options.startup_timeout_s
        required = self._required_names()
        recorded = base.RECORDER_READY_TOPICS + ('pose',) if self.options.bag_dir else ()
        ready_since = None
        while time.monotonic() < deadline:
            failure = self._dead_or_foreign()
            if failure:
                return failure
            if self.lost:
                return 'UB {} lost before the mission started: {}'.format(
                    *next(iter(self.lost.items())))
            obs0 = self.observers[0]
            up = (required <= obs0.node_names()
                  and set(UB_LOCKSTEP_NODES) <= obs0.subscriber_nodes('/clock')
                  and all(all(obs.count_publishers(t) >= 1 for t in base.READY_PUBLISHERS)
                          and all(nodes <= obs.subscriber_nodes(t)
                                  for t, nodes in base.READY_SUBSCRIPTIONS.items())
                          and obs.count_publishers(ACK_TOPIC) >= len(UB_LOCKSTEP_NODES)
                          and all(base.RECORDER[0] in obs.subscriber_nodes(t)
                                  for t in recorded)
                          for obs in self.observers))
            if up:
                ready_since = ready_since or time.monotonic()
                if time.monotonic() - ready_since >= base.LOCKSTEP_SETTLE_S:
                    break
            else:
                ready_since = None
            time.sleep(0.02)
        else:
            missing = sorted(required - self.observers[0].node_names())
            return ('nodes not ready within {:g} s (missing: {}; lockstep topics matched: '
                    'no)'.format(self.options.startup_timeout_s, ', '.join(missing) or 'none'))
        failure = clock.start_at(base.SIM_START_S, deadline)
        if failure:
            return failure
        extra = 1 if self.options.bag_dir else 0
        want = (3 + extra, 2 + extra)
        ready_since = None
        while time.monotonic() < deadline:
            failure = self._dead_or_foreign()
            if failure:
                return failure
            diag = self.observers[0].planner_diagnostics()
            if diag.get('plan_refused') == 'true':
                self.infeasible = diag.get('_message') or 'fleet plan not flown'
                return self.infeasible
            up = all(obs.has_schedule() and all(
                got >= w for got, w in zip(obs.planner_matches(), want))
                for obs in self.observers)
            if up:
                ready_since = ready_since or time.monotonic()
                if time.monotonic() - ready_since >= (base.BAG_SETTLE_S if extra
                                                      else base.SETTLE_S):
                    return ''
            else:
                ready_since = None
            time.sleep(0.05)
            clock.keep_alive()
        latched = [k for k, obs in enumerate(self.observers) if obs.has_schedule()]
        return 'nodes not ready within {:g} s (plan latched for UBs: {})'.format(
            self.options.startup_timeout_s, ', '.join(map(str, latched)) or 'none')

    def _fly_fleet(self, clock) -> str:
        """Step /clock to the mission end for every live UB; '' or the failure."""
        from uavbc_ros.core.execution.stamped import lockstep_next_s, phase_boundaries_s
        obs0 = self.observers[0]
        end_s = max(obs.mission_end_s() for obs in self.observers)
        start_s = min(obs.mission_start_s() for obs in self.observers)
        stop_s = end_s + 2.0 * self.cfg.scenario.slot_s
        progress = base.Progress(self.options.progress, end_s - start_s)
        clock.run()
        scheds: list = [None] * self.size
        boundaries = np.zeros(0)
        last_print = 0.0
        while clock.now_s() < stop_s - 1e-9:
            latest = [obs.latest_schedule() for obs in self.observers]
            if any(a is not b for a, b in zip(latest, scheds)):
                scheds = latest
                boundaries = np.unique(np.concatenate([
                    np.asarray(phase_boundaries_s(s.start_time_s, s.slot_s, s.tau), float)
                    for s in scheds]))
            failure = clock.advance(min(lockstep_next_s(
                clock.now_s(), self.options.lockstep_step_s, boundaries), stop_s)) \
                or self._dead_or_foreign()
            if failure:
                progress.done()
                return failure
            if time.monotonic() - last_print > 0.5:
                last_print = time.monotonic()
                progress.show(clock.now_s() - start_s)
        failure = clock.finish()
        t_s = clock.now_s()
        wait_until = time.monotonic() + self.options.lockstep_timeout_s
        while not failure:
            failure = self._dead_or_foreign()
            late = [k for k in self._live()
                    if self.observers[k].delivered_stamp_s() < t_s - 1e-9]
            if not late:
                break
            if time.monotonic() > wait_until:
                failure = ('lockstep: no delivered_bits stamped {:.3f} s of UB {} within {:g} s'
                           ' (--lockstep-timeout)'.format(t_s, late[0],
                                                          self.options.lockstep_timeout_s))
            time.sleep(0.002)
        progress.show(end_s - start_s)
        progress.done()
        if failure:
            return failure
        for k in self._live():
            self.observers[k].mark_completed()
        del obs0
        return ''

    # --- summary ------------------------------------------------------------------------
    def _fleet_summary(self) -> dict[str, Any]:
        ubs = []
        for k, obs in enumerate(self.observers):
            one = obs.summary()
            one.update({'ub': k, 'namespace': ub_namespace(k), 'lost': self.lost.get(k)})
            ubs.append(one)
        while len(ubs) < self.size:     # observers not created (the domain was busy)
            ubs.append({'ub': len(ubs), 'namespace': ub_namespace(len(ubs)),
                        'lost': None, 'mission_completed': False})
        top = dict(ubs[0])
        for key in ('ub', 'namespace', 'lost'):
            top.pop(key, None)

        def total(key: str):
            values = [u.get(key) for u in ubs]
            return float(sum(values)) if all(isinstance(v, (int, float)) for v in values) \
                else None

        def lowest(key: str):
            values = [u.get(key) for u in ubs if isinstance(u.get(key), (int, float))]
            return float(min(values)) if values else None

        fleet = {
            'size': self.size,
            'planned_bits': total('planned_bits'),
            'initial_planned_bits': total('initial_planned_bits'),
            'delivered_bits': total('delivered_bits'),
            'as_flown_bits': total('as_flown_bits'),
            'min_energy_j': lowest('energy_min_j'),
            'min_separation_m': float(self.fsc.min_separation_m),
            'min_separation_flown_m': self._closest_flown_m(),
            'max_tau_sum': self._max_tau_sum(),
            'planned_min_separation_m': self._closest_planned_m(),
            'lost_ubs': sorted(self.lost),
            'infeasible': self.infeasible or None,
            'ubs': ubs,
        }
        fleet['gap_bits'] = (fleet['delivered_bits'] - fleet['planned_bits']
                             if fleet['delivered_bits'] is not None
                             and fleet['planned_bits'] is not None else None)
        top.update({key: fleet[key] for key in ('planned_bits', 'initial_planned_bits',
                                                'delivered_bits', 'as_flown_bits',
                                                'gap_bits')})
        planned, delivered, flown = (fleet['planned_bits'], fleet['delivered_bits'],
                                     fleet['as_flown_bits'])
        top['gap_percent'] = 100.0 * fleet['gap_bits'] / planned \
            if fleet['gap_bits'] is not None and planned else None
        top['as_flown_gap_percent'] = 100.0 * (delivered - flown) / flown \
            if delivered is not None and flown else None
        for key in ('energy_min_j', 'min_energy_j'):
            if key in top:
                top[key] = lowest(key)
        top['energy_never_negative'] = all(u.get('energy_never_negative') for u in ubs
                                           if u['ub'] not in self.lost)
        top['mission_completed'] = all(u.get('mission_completed') for u in ubs
                                       if u['ub'] not in self.lost) and \
            len(self.lost) < self.size
        top['fleet'] = fleet
        return top

    def _closest_flown_m(self) -> float | None:
        """Closest horizontal distance of two UBs' poses at the same ROS time [m]."""
        logs = [obs.pose_log() for obs in getattr(self, 'observers', [])]
        best = math.inf
        for i, j in itertools.combinations(range(len(logs)), 2):
            a, b = logs[i], logs[j]
            if a.shape[0] < 2 or b.shape[0] < 2:
                continue
            inside = (a[:, 0] >= b[0, 0]) & (a[:, 0] <= b[-1, 0])
            if not np.any(inside):
                continue
            t = a[inside, 0]
            bx = np.interp(t, b[:, 0], b[:, 1])
            by = np.interp(t, b[:, 0], b[:, 2])
            best = min(best, float(np.min(np.hypot(a[inside, 1] - bx, a[inside, 2] - by))))
        return best if math.isfinite(best) else None

    def _closest_planned_m(self) -> float | None:
        """Closest distance of two UBs' final plans in one slot [m] (separation of plans)."""
        from uavbc_ros.core.fleet.evaluate import separation_m
        qs = [obs.final_plan_xy() for obs in getattr(self, 'observers', [])]
        if len(qs) != self.size or any(q is None for q in qs) or len({q.shape for q in qs}) > 1:
            return None
        return float(np.min(separation_m(qs)))

    def _max_tau_sum(self) -> float | None:
        """Largest sum over the UBs of the final schedules' tau in one slot (<= 1)."""
        taus = []
        for obs in getattr(self, 'observers', []):
            if not obs.has_schedule():
                return None
            taus.append(np.asarray(obs.latest_schedule().tau, dtype=float))
        if len(taus) != self.size or len({t.shape for t in taus}) != 1:
            return None
        return float(np.max(np.sum(taus, axis=0)))


def format_fleet_summary(fleet: dict[str, Any]) -> str:
    """Human-readable fleet lines (after the single-UB lines of the totals)."""
    def num(value: Any, fmt: str = '{:.6g}') -> str:
        return fmt.format(value) if isinstance(value, (int, float)) else 'n/a'
    closest = num(fleet.get('min_separation_flown_m'), '{:.4g}')
    lines = ['  fleet             {} UBs, closest flown {} m (min {:g} m), max sum tau {}'
             .format(fleet['size'], closest, fleet.get('min_separation_m', 0.0),
                     num(fleet.get('max_tau_sum')))]
    for ub in fleet.get('ubs', []):
        lines.append('  {:<17} planned {} bit, delivered {} bit, minimum energy {} J{}'.format(
            ub.get('namespace', '?'), num(ub.get('planned_bits')),
            num(ub.get('delivered_bits')), num(ub.get('energy_min_j')),
            '; LOST: {}'.format(ub['lost']) if ub.get('lost') else ''))
    return '\n'.join(lines)
