#!/usr/bin/env python3
"""Soak test: a long simulated mission at high speed-up, checked for lost messages and leaks.

Starts ``planner``, ``backscatter_controller``, ``channel_sim`` and ``vehicle_sim`` as
separate processes (``use_sim_time``, localhost DDS, the caller's ``ROS_DOMAIN_ID`` or
``--domain-id``), publishes ``/clock`` itself at ``--speed`` times real time, and checks:

* no sample lost on the reliable topics ``energy_j`` and ``delivered_bits``: the count
  received equals the controller's own count of published ticks (diagnostics value
  ``published_samples``, read after the clock was frozen; the one tick that may run in the
  same clock step after the diagnostics is allowed);
* the clock is back-pressured: it advances only while the newest sample received on both
  counted topics is at most ``--max-lag-ticks`` controller periods old, so a probe that is
  descheduled on a loaded machine never lets the controller's keep-last writer (depth 10)
  overwrite samples the probe has not taken yet; and one clock message advances the clock
  by at most one controller period, so the controller ticks once per period whatever the
  load.  ``--speed`` is therefore an upper bound; the summary reports the speed reached
  (``achieved_speed``);
* no ``plan``/``schedule`` lost: the plan_ids received are contiguous;
* resident memory (psutil RSS) of every node grows less than ``--max-growth`` between 25 %
  and 100 % of the mission;
* delivered bits >= 90 % of the final plan's objective (evaluated with the core model);
* energy never negative, every node alive until the end and exiting 0 on SIGINT.

The initial plan uses ``solver.initial_trajectory=straight`` and two BCD iterations, so a
4000-slot plan takes seconds instead of a minute (the soak is about execution, not the
optimum).  Prints a summary (and ``--json FILE``); exit status 0 when every check passes.

    .venv/bin/python scripts/soak.py                      # 4000 slots of 0.1 s at 10x
    .venv/bin/python scripts/soak.py --slots 200 --speed 5
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

NODES = ('planner', 'backscatter_controller', 'channel_sim', 'vehicle_sim')
SIM_START_S = 1.0
#: Mission start (ROS time, pinned in the planner): the clock runs LEAD_S before it, so the
#: controller's diagnostics can show that it adopted the schedule and has fresh poses.
LEAD_S = 4.0
#: Wall time the nodes get with the clock held, after discovery, before it runs [s].
SETTLE_S = 3.5


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--slots', type=int, default=4000, help='number of slots N')
    parser.add_argument('--slot-s', type=float, default=0.1, help='slot length [s]')
    parser.add_argument('--speed', type=float, default=10.0, help='sim time / wall time')
    parser.add_argument('--clock-hz', type=float, default=200.0, help='/clock rate (wall)')
    parser.add_argument('--controller-hz', type=float, default=50.0,
                        help='controller rate_hz (ROS time)')
    parser.add_argument('--max-lag-ticks', type=float, default=3.0,
                        help='hold the clock while the newest counted sample is older than '
                             'this many controller periods (back-pressure; 1 < value < 10)')
    parser.add_argument('--max-growth', type=float, default=0.10,
                        help='largest allowed RSS growth from 25 %% to 100 %% of the mission')
    parser.add_argument('--startup-timeout', type=float, default=180.0, help='[s] wall')
    parser.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID (default: inherited)')
    parser.add_argument('--log-dir', help='keep the node logs here')
    parser.add_argument('--json', help='write the summary as JSON to this file')
    args = parser.parse_args(argv)
    if args.slots < 4 or args.slot_s <= 0.0 or args.speed <= 0.0 or args.clock_hz <= 0.0:
        parser.error('--slots >= 4, --slot-s, --speed and --clock-hz > 0 are required')
    if not 1.0 < args.max_lag_ticks < 10.0:
        parser.error('--max-lag-ticks must be in (1, 10) (the writer keeps 10 samples), '
                     'got {:g}'.format(args.max_lag_ticks))
    return args


def spawn(name, params, log_dir, env):
    cmd = [str(Path(sys.executable).parent / name), '--ros-args']
    for key, value in params.items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        cmd += ['-p', '{}:={}'.format(key, value)]
    log = open(Path(log_dir) / (name + '.log'), 'wb')
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env), log


def planned_bits(schedule, plan_msg, duration_s, slot_s) -> float:
    """Objective (P1:a) of the final plan and schedule, evaluated with the core model."""
    from uavbc_ros.core.config import load_config
    from uavbc_ros.core.evaluate import evaluate_plan
    from uavbc_ros.core.model import Scenario
    from uavbc_ros.nodes import conversions as cv
    cfg = load_config(overrides={'scenario.duration_s': duration_s, 'scenario.slot_s': slot_s})
    plan = cv.path_to_plan(plan_msg)
    return float(evaluate_plan(Scenario.from_config(cfg), plan.q_xy_m, schedule.tau,
                               schedule.eta).objective_bits)


def run(args) -> dict:
    """Run the soak; return the summary with ``ok`` and the failed checks."""
    env = dict(os.environ)
    if args.domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(args.domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')
                       if k in env})
    # imported after the environment is set: rclpy reads it at init
    from diagnostic_msgs.msg import DiagnosticArray
    import psutil
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy
    from rosgraph_msgs.msg import Clock
    from uavbc_interfaces.msg import Float64Stamped
    from uavbc_interfaces.msg import Schedule as ScheduleMsg

    from uavbc_ros.nodes import conversions as cv
    from uavbc_ros.nodes.qos import diagnostics_qos, DIAGNOSTICS_TOPIC, latched_qos, stream_qos

    duration_s = args.slots * args.slot_s
    sets = {'use_sim_time': True, 'scenario.duration_s': duration_s,
            'scenario.slot_s': args.slot_s, 'solver.initial_trajectory': 'straight',
            'solver.max_iterations': 2, 'solver.time_limit_s': 600.0}
    node_params = {
        'planner': {**sets, 'replan.deviation_m': 1e5, 'diagnostics_period_s': 5.0,
                    'mission.start_time_s': SIM_START_S + LEAD_S},
        'backscatter_controller': {'use_sim_time': True, 'rate_hz': args.controller_hz,
                                   'diagnostics_period_s': 1.0, 'pose_timeout_s': 5.0,
                                   'max_gap_s': 1e5},
        'channel_sim': {**sets, 'rate_hz': 50.0},
        'vehicle_sim': {**sets, 'rate_hz': 20.0},
    }
    log_dir = args.log_dir or tempfile.mkdtemp(prefix='uavbc_soak_')
    Path(log_dir).mkdir(parents=True, exist_ok=True)
    procs = {name: spawn(name, node_params[name], log_dir, env) for name in NODES}
    ps = {name: psutil.Process(p.pid) for name, (p, _) in procs.items()}

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('soak', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    counts = {'energy_j': 0, 'delivered_bits': 0}
    #: stamps [s] received per counted topic, to name a lost tick when one is missing
    stamps = {'energy_j': [], 'delivered_bits': []}
    state = {'energy_min': float('inf'), 'bits': 0.0, 'diag': None, 'plan_ids': [],
             'plans': 0, 'held_wall_s': 0.0}

    def on_energy(msg):
        counts['energy_j'] += 1
        stamps['energy_j'].append(cv.time_from_msg(msg.header.stamp))
        state['energy_min'] = min(state['energy_min'], msg.data)

    def on_bits(msg):
        counts['delivered_bits'] += 1
        stamps['delivered_bits'].append(cv.time_from_msg(msg.header.stamp))
        state['bits'] = msg.data

    max_lag_s = args.max_lag_ticks / args.controller_hz

    def behind() -> bool:
        # the probe lags: the newest sample of some counted topic is too old to advance
        newest = min((v[-1] if v else SIM_START_S) for v in stamps.values())
        return sim['t'] - newest > max_lag_s

    def on_diag(msg):
        for status in msg.status:
            if status.name == '/backscatter_controller':   # root namespace
                state['diag'] = cv.diagnostic_values(status)

    def on_schedule(msg):
        state['plan_ids'].append(cv.schedule_from_msg(msg).plan_id)
        state['schedule'] = cv.schedule_from_msg(msg)

    def on_plan(msg):
        state['plans'] += 1
        state['plan_msg'] = msg
    # keep-all readers: the probe's own queue never drops what the writer delivered
    probe_qos = stream_qos()
    probe_qos.history = HistoryPolicy.KEEP_ALL
    counted = [node.create_subscription(Float64Stamped, 'energy_j', on_energy, probe_qos),
               node.create_subscription(Float64Stamped, 'delivered_bits', on_bits, probe_qos)]
    node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, on_diag, diagnostics_qos())
    node.create_subscription(ScheduleMsg, 'schedule', on_schedule, latched_qos())
    node.create_subscription(cv.Path, 'plan', on_plan, latched_qos())
    clock_pub = node.create_publisher(Clock, '/clock', 10)
    sim = {'t': SIM_START_S}

    def publish_clock():
        clock_pub.publish(Clock(clock=cv.time_to_msg(sim['t'])))

    def spin_wall(seconds, predicate=None, advance=False):
        period = 1.0 / args.clock_hz
        end = time.monotonic() + seconds
        last = time.monotonic()
        next_clock = last
        while time.monotonic() < end:
            if predicate is not None and predicate():
                return True
            now = time.monotonic()
            if now >= next_clock:
                if advance and not behind():
                    # at most one controller period per clock message: the tick count
                    # (one per period) then does not depend on how late this loop ran
                    sim['t'] += min(args.speed * (now - last), 1.0 / args.controller_hz)
                elif advance:
                    state['held_wall_s'] += now - last
                last = now
                publish_clock()
                next_clock = now + period
            executor.spin_once(timeout_sec=period / 4)
            if any(p.poll() is not None for p, _ in procs.values()):
                return False
        return predicate() if predicate is not None else True

    summary = {'slots': args.slots, 'slot_s': args.slot_s, 'speed': args.speed,
               'controller_hz': args.controller_hz, 'log_dir': str(log_dir),
               'failed': []}
    wall0 = time.monotonic()
    rss = {}
    try:
        # /clock is held at SIM_START_S (ROS timers do not fire) until the plan is latched
        # and every node's output is matched; then the nodes get SETTLE_S to settle
        # Both counted topics: energy_j alone was checked, and a CI run then lost the first
        # delivered_bits sample (400 of 401) while energy_j had all 401.
        ready = spin_wall(args.startup_timeout, lambda: (
            'schedule' in state and all(node.count_publishers(t) >= 1 for t in (
                'energy_j', 'delivered_bits', 'pose', 'harvested_power_w'))
            and all(sub.get_publisher_count() >= 1 for sub in counted)))
        # The probe seeing the controller's writer does not mean that writer has matched
        # the probe's reader yet (discovery is per side; a dropped announcement is repaired
        # after about 3 s): samples sent before that are not delivered (volatile) and would
        # count as lost.  Suspected cause of rare CI failures with one sample short (not
        # confirmed: 0 of 40 local runs reproduced it); wait out one repair period.
        ready = ready and spin_wall(SETTLE_S)
        if ready:
            # run the clock up to 1 s before the start; then the controller must be ready
            spin_wall(1e9, lambda: sim['t'] >= SIM_START_S + LEAD_S - 1.0, advance=True)
            diag = state['diag'] or {}
            ready = diag.get('plan_id') == '0' and diag.get('pose_fresh') == 'true'
        summary['startup_s'] = round(time.monotonic() - wall0, 2)
        if not ready:
            summary['failed'].append('start-up: the nodes did not come up with a plan '
                                     '(controller diagnostics {})'.format(state['diag']))
            return summary
        sched = state['schedule']
        end_s = sched.start_time_s + (sched.num_slots + 1) * sched.slot_s
        mark_25 = sched.start_time_s + 0.25 * (end_s - sched.start_time_s)
        t_run = time.monotonic()
        spin_wall(1e9, lambda: sim['t'] >= mark_25, advance=True)
        rss['25%'] = {n: p.memory_info().rss for n, p in ps.items()}
        spin_wall(1e9, lambda: sim['t'] >= end_s + 2 * sched.slot_s, advance=True)
        rss['100%'] = {n: p.memory_info().rss for n, p in ps.items()}
        summary['run_wall_s'] = round(time.monotonic() - t_run, 2)
        summary['sim_s'] = round(end_s - sched.start_time_s, 3)
        summary['achieved_speed'] = round(summary['sim_s'] / max(summary['run_wall_s'], 1e-9),
                                          2)
        summary['clock_held_wall_s'] = round(state['held_wall_s'], 3)
        # frozen clock: no ROS timer fires; everything published is delivered by now
        spin_wall(2.0)
        before = dict(counts)
        # one clock step past a diagnostics period: one diagnostics message with the count
        state['diag'] = None
        sim['t'] += 1.01
        spin_wall(3.0, lambda: state['diag'] is not None)
        published = int(state['diag']['published_samples']) if state['diag'] else -1
        # wait for the count instead of a fixed second: a reliable sample whose first
        # transmission was dropped arrives only after a repair (Fast DDS heartbeat: 3 s).
        # (Waiting alone did not remove the one-sample shortfall seen under load; see the
        # start-up settle above.)
        spin_wall(5.0, lambda: min(counts.values()) >= published)
        spin_wall(0.2)
        summary.update({
            'published_samples': published,
            'received_energy_j': counts['energy_j'],
            'received_delivered_bits': counts['delivered_bits'],
            'received_before_last_step': before,
            'plan_ids': sorted(set(state['plan_ids'])),
            'energy_min_j': state['energy_min'],
            'delivered_bits': state['bits'],
            'planned_bits': planned_bits(state['schedule'], state['plan_msg'], duration_s,
                                         args.slot_s),
            'rss_mb': {k: {n: round(v / 2 ** 20, 2) for n, v in r.items()}
                       for k, r in rss.items()},
        })
        for topic in counts:
            # the one tick at the held start time (SIM_START_S) runs while discovery may
            # not have matched the probe yet (volatile: then not delivered); a count short
            # by one is a loss only when that first sample did arrive
            first_lost = int(bool(stamps[topic]) and stamps[topic][0] > SIM_START_S + 1e-9)
            if not -first_lost <= counts[topic] - published <= 1:
                got = stamps[topic]
                gaps = sorted(zip((b - a for a, b in zip(got, got[1:])), got), reverse=True)
                summary['failed'].append(
                    '{}: received {} of {} published (first stamp {}, widest gaps {})'.format(
                        topic, counts[topic], published,
                        '{:.3f} s'.format(got[0]) if got else 'none',
                        ', '.join('{:.3f} s after {:.3f} s'.format(g, t)
                                  for g, t in gaps[:2])))
        ids = summary['plan_ids']
        if ids != list(range(ids[0], ids[-1] + 1)):
            summary['failed'].append('schedule plan_ids not contiguous: {}'.format(ids))
        if not summary['delivered_bits'] >= 0.9 * summary['planned_bits']:
            summary['failed'].append('delivered {:.6g} bit < 90 % of the planned {:.6g}'.format(
                summary['delivered_bits'], summary['planned_bits']))
        if state['energy_min'] < 0.0:
            summary['failed'].append('energy_j went negative')
        growth = {n: rss['100%'][n] / rss['25%'][n] - 1.0 for n in NODES}
        summary['rss_growth'] = {n: round(g, 4) for n, g in growth.items()}
        for n, g in growth.items():
            if g >= args.max_growth:
                summary['failed'].append('{} RSS grew {:.1%} (limit {:.0%})'.format(
                    n, g, args.max_growth))
    finally:
        dead = [n for n, (p, _) in procs.items() if p.poll() is not None]
        if dead:
            summary['failed'].append('died during the soak: ' + ', '.join(dead))
        codes = {}
        for name, (p, log) in procs.items():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for name, (p, log) in procs.items():
            try:
                codes[name] = p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = 'killed'
            log.close()
        summary['exit_codes'] = codes
        if any(c != 0 for c in codes.values()):
            summary['failed'].append('exit codes {}'.format(codes))
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
    summary['wall_s'] = round(time.monotonic() - wall0, 2)
    return summary


def main(argv=None) -> int:
    """Run the soak, print and optionally write the summary; 0 when every check passed."""
    args = parse_args(argv)
    summary = run(args)
    summary['ok'] = not summary['failed']
    text = json.dumps(summary, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(text + '\n')
    return 0 if summary['ok'] else 1


if __name__ == '__main__':
    sys.exit(main())
