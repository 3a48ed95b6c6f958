"""Faults with real node processes over DDS (docs/reliability.md, "Faults").

Each test starts the console scripts as subprocesses (test/process_harness.py; the test's
ROS_DOMAIN_ID and localhost discovery are passed through) and plays the missing parts of
the system from a probe node: the vehicle (poses at the planned position) and the channel
(constant harvested power and rate), or a lossy relay, or ``/clock``.

* the pose stream stops: the controller falls back to harvest-only after pose_timeout_s,
  says so in its diagnostics, and resumes when poses return;
* the planner is SIGKILLed mid-mission: the controller keeps executing the last schedule;
  a restarted planner (the pair re-offered by the controller on schedule/active and
  plan/active) resumes the mission: same start time and slot count, next plan_id, adopted;
* the controller is SIGKILLed and restarted: it starts harvest-only and rejoins the
  latched schedule at the current slot;
* 20 % of the best-effort poses are dropped (seeded relay, controller remapped to it), in
  lockstep (the probe drives /clock, process_harness.LockstepClock): the mission completes,
  energy never negative, delivered bits near the plan;
* ``/clock`` jumps back 30 s: no node crashes; the controller does not integrate the jump,
  keeps its buffer and bit count, accepts poses of the new time line and follows the
  schedule by the new mission time.
"""

import math
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
from process_harness import LockstepClock, NodeProcess, Probe
import pytest
from uavbc_interfaces.msg import BackscatterCommand, Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.core.config import load_config
from uavbc_ros.core.evaluate import evaluate_plan
from uavbc_ros.core.execution.stamped import phase_boundaries_s
from uavbc_ros.core.model import Scenario
from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.qos import (diagnostics_qos, DIAGNOSTICS_TOPIC, latched_qos, sensor_qos,
                                 stream_qos)

pytestmark = pytest.mark.ros

CONTROLLER = {'buffer.capacity_j': 1.0, 'buffer.initial_energy_j': 1e-3, 'rate_hz': 50.0,
              'pose_timeout_s': 0.5, 'diagnostics_period_s': 0.1}
HARVEST_W = 1e-4
RATE_BPS = 1000.0


@pytest.fixture
def procs():
    started = []
    yield started
    for p in started:
        p.stop()


@pytest.fixture
def probe():
    p = Probe()
    yield p
    p.close()


def controller_diag(msg):
    for status in msg.status:
        if status.name.endswith('backscatter_controller'):
            values = cv.diagnostic_values(status)
            values['_message'] = status.message
            values['_level'] = status.level
            return values
    return None


class Io:
    """Probe-side vehicle and channel: poses on the latest plan, constant channel values."""

    def __init__(self, probe, pose_topic='pose'):
        self.probe = probe
        n = probe.node
        self.pose_pub = n.create_publisher(PoseStamped, pose_topic, sensor_qos())
        self.harvest_pub = n.create_publisher(Float64Stamped, 'harvested_power_w', stream_qos())
        self.rate_pub = n.create_publisher(Float64Stamped, 'rate_bps', stream_qos())
        self.commands = probe.record('backscatter/command', BackscatterCommand, stream_qos(),
                                     convert=cv.command_from_msg)
        self.energy = probe.record('energy_j', Float64Stamped, stream_qos(),
                                   convert=lambda m: m.data)
        self.bits = probe.record('delivered_bits', Float64Stamped, stream_qos(),
                                 convert=lambda m: m.data)
        # (stamp = the controller's ROS time, bits): judged on stamps, not on receipt times
        self.stamped_bits = probe.record('delivered_bits', Float64Stamped, stream_qos(),
                                         key='delivered_bits/stamped',
                                         convert=lambda m: (cv.time_from_msg(m.header.stamp),
                                                            m.data))
        self.diag = probe.record(DIAGNOSTICS_TOPIC, DiagnosticArray, diagnostics_qos(),
                                 convert=controller_diag)
        self.plans = probe.record('plan', cv.Path, latched_qos())
        self.schedules = probe.record('schedule', ScheduleMsg, latched_qos())
        self.poses_on = True
        self.last_pose_s = None     # ROS (wall) time stamp of the last pose published
        self._next = 0.0

    def controller(self, since=0.0):
        return [d for t, d in self.diag if d is not None and t >= since]

    def last_schedule(self):
        return cv.schedule_from_msg(self.schedules[-1][1]) if self.schedules else None

    def tick(self):
        """Publish inputs every 50 ms of wall time."""
        if time.monotonic() < self._next:
            return
        self._next = time.monotonic() + 0.05
        now = self.probe.now_s()
        xy = np.zeros(2)
        if self.plans:
            plan = cv.path_to_plan(self.plans[-1][1])
            xy = cv.planned_xy_at(plan.q_xy_m, plan.slot_s, now - plan.start_time_s)
        if self.poses_on:
            self.pose_pub.publish(cv.pose_to_msg((xy[0], xy[1], 10.0), now))
            self.last_pose_s = now
        self.harvest_pub.publish(cv.stamped_msg(HARVEST_W, now))
        self.rate_pub.publish(cv.stamped_msg(RATE_BPS, now))

    def run(self, seconds):
        self.probe.spin_until(lambda: False, seconds, every=self.tick)

    def until(self, predicate, timeout_s=30.0):
        return self.probe.spin_until(predicate, timeout_s, every=self.tick)


def test_pose_stream_stops_controller_falls_back_and_resumes(tmp_path, procs, probe):
    ctrl = NodeProcess('backscatter_controller', tmp_path, CONTROLLER)
    procs.append(ctrl.start())
    io = Io(probe)
    assert io.until(lambda: io.energy, 30.0), ctrl.log()
    n = 80
    start = probe.now_s()
    plan_pub = probe.node.create_publisher(cv.Path, 'plan', latched_qos())
    sched_pub = probe.node.create_publisher(ScheduleMsg, 'schedule', latched_qos())
    plan_pub.publish(cv.plan_to_path(np.zeros((n, 2)), 10.0, start, 0.5))
    sched_pub.publish(cv.schedule_to_msg(cv.Schedule(start, 0.5, 0, np.ones(n),
                                                     np.full(n, 0.2))))
    assert io.until(lambda: io.commands and io.commands[-1][1].mode == cv.Mode.BACKSCATTER,
                    20.0), ctrl.log()
    io.run(1.0)
    io.poses_on = False
    last_pose_s = io.last_pose_s
    stopped = time.monotonic()
    # Judged on the stamps of the commands (the controller's ROS time = the wall clock the
    # poses were stamped with), not on when the probe received them or when it stopped the
    # poses: a probe descheduled between its last pose and `stopped` (or a backlog of
    # commands in flight) made the receipt times say nothing about the controller.  All
    # slots have tau = 1: the controller backscatters whenever its pose is fresh, so the
    # harvest commands stamped after the last pose are the fallback.

    def fallback():
        return [c for _, c in io.commands
                if c.stamp_s > last_pose_s and c.mode == cv.Mode.HARVEST]
    assert io.until(lambda: fallback(), 60.0), ctrl.log()
    fell_back_s = fallback()[0].stamp_s
    # not before pose_timeout_s (0.5 s) after the last pose (0.3: the last pose is best
    # effort, the one before it was sent 50 ms earlier); how much later depends on machine
    # load, so the upper bound is only the wait above
    assert fell_back_s - last_pose_s > 0.3, fell_back_s - last_pose_s
    assert io.until(lambda: any('fallback' in d['_message']
                                for d in io.controller(stopped + 0.6)), 30.0)
    warn = [d for d in io.controller(stopped + 0.6) if 'fallback' in d['_message']][-1]
    assert warn['_level'] == b'\x01' and warn['pose_fresh'] == 'false'
    # bits are frozen from the fallback on: every count stamped from 0.1 s after it (the
    # count of the step that switched may still grow) to over a second later is the same
    # (keep-last depth 10 at 50 Hz may lose samples to a stalled probe: not all are seen)
    assert io.until(lambda: io.stamped_bits and io.stamped_bits[-1][1][0] > fell_back_s + 1.1,
                    60.0)
    held = [b for _, (t, b) in io.stamped_bits if t >= fell_back_s + 0.1]
    assert len(held) >= 2, io.stamped_bits[-20:]
    bits_held = held[0]
    assert held == pytest.approx([bits_held] * len(held)), held
    assert all(c.mode == cv.Mode.HARVEST for _, c in io.commands if c.stamp_s >= fell_back_s)
    assert 'harvest-only fallback' in ctrl.log()
    io.poses_on = True
    back = time.monotonic()
    assert io.until(lambda: io.commands[-1][1].mode == cv.Mode.BACKSCATTER, 60.0)
    assert io.until(lambda: io.bits[-1][1] > bits_held + 100.0, 60.0), io.bits[-5:]
    # recovered: an 'executing schedule' report after the poses came back (not 'the last
    # report', which a probe stalled for more than pose_timeout_s, i.e. no poses, makes a
    # legitimate fallback again)
    assert io.until(lambda: any(d['_message'] == 'executing schedule'
                                for d in io.controller(back + 0.5)), 60.0)
    assert 'poses are back' in ctrl.log()
    assert min(e for _, e in io.energy) >= 0.0
    assert ctrl.alive()


PLANNER = {'scenario.duration_s': 40.0, 'resume.wait_s': 0.5, 'replan.deviation_m': 50.0}


def start_mission(tmp_path, procs, probe, planner_params=None):
    planner = NodeProcess('planner', tmp_path, {**PLANNER, **(planner_params or {})})
    # a looser pose timeout than the pose-loss test: the probe shares 2 busy cores
    ctrl = NodeProcess('backscatter_controller', tmp_path, {**CONTROLLER,
                                                            'pose_timeout_s': 1.0})
    procs += [planner.start(), ctrl.start()]
    io = Io(probe)
    assert io.until(lambda: io.schedules and io.energy, 60.0), planner.log() + ctrl.log()
    sched = io.last_schedule()
    assert io.until(lambda: any(d['plan_id'] == str(sched.plan_id)
                                for d in io.controller()), 20.0), ctrl.log()
    return planner, ctrl, io


def received_since(io, since):
    """Count what the probe received after ``since``, per topic, with times (s after since).

    Tells a controller that stopped publishing (its every topic stops) from a probe that
    stopped receiving (every topic stops, the planner's latched ones included).
    """
    out = {}
    for topic, store in io.probe.got.items():
        times = [round(t - since, 3) for t, _ in store if t > since]
        out[topic] = (len(times), times[:3], times[-3:])
    return out


def check_follows(io, schedule, since, log=None, wait_s=60.0):
    """Commands after ``since`` are those of ``schedule`` (eta, backscatter only if tau > 0).

    Spins up to ``wait_s`` for more than 20 commands with a backscatter one among them: a
    fixed window was once too short in a CI run on 2 shared cores (the probe had received
    1 command in 3 s, and 10 s was short too: the spin ends as soon as the commands are in,
    so the deadline is generous); if it fails, the assertion prints what every topic delivered.
    """
    def commands():
        return [c for t, c in io.commands if t > since]
    io.until(lambda: len(commands()) > 20 and any(c.mode == cv.Mode.BACKSCATTER
                                                  for c in commands()), wait_s)
    cmds = commands()
    assert len(cmds) > 20, (received_since(io, since), log() if log else None)
    slots = [c.slot_index for c in cmds]
    assert slots == sorted(slots) and slots[-1] > slots[0]
    back = [c for c in cmds if c.mode == cv.Mode.BACKSCATTER]
    assert back, 'no backscatter while following the schedule'
    for c in back:
        assert schedule.tau[c.slot_index] > 0.0
        assert c.eta == pytest.approx(schedule.eta[c.slot_index])
    return cmds


def test_planner_killed_and_restarted_mission_goes_on(tmp_path, procs, probe):
    planner, ctrl, io = start_mission(tmp_path, procs, probe)
    io.run(2.0)
    before = io.last_schedule()
    assert planner.kill(signal.SIGKILL) == -signal.SIGKILL
    killed = time.monotonic()
    io.run(3.0)
    # the controller keeps executing the last schedule
    check_follows(io, before, killed, ctrl.log)
    assert all(d['plan_id'] == str(before.plan_id) for d in io.controller(killed))
    assert ctrl.alive()
    # nothing but the controller holds the mission now: it re-offers the pair it executes
    # latched on schedule/active and plan/active, from which the restarted planner resumes
    # two discovery repair periods (about 3 s each): a CI run lost the pair with 3.0 and
    # the restarted planner started a new mission
    planner.params['resume.wait_s'] = 6.0
    restart_s = probe.now_s()
    planner.start()
    planner.wait_log('resuming the mission started at {:.3f} s'.format(before.start_time_s),
                     60.0, probe, every=io.tick)
    assert io.until(lambda: io.last_schedule().plan_id > before.plan_id + 1, 30.0), \
        planner.log()
    after = io.last_schedule()
    assert after.start_time_s == before.start_time_s
    assert after.num_slots == before.num_slots and after.slot_s == before.slot_s
    assert io.until(lambda: io.controller() and
                    io.controller()[-1]['plan_id'] == str(after.plan_id), 20.0), ctrl.log()
    # past slots were kept as planned; the restarted plan starts from the current state.
    # The slots before the restart were past when the planner replanned, however late that
    # was (the time of this check, taken before, depended on how long the waits above took)
    restart_slot = int((restart_s - after.start_time_s) / after.slot_s)
    past = slice(0, max(0, restart_slot - 2))
    assert past.stop > 0, (restart_s, after.start_time_s)
    np.testing.assert_allclose(after.tau[past], before.tau[past])
    assert 'plan {} published (resume'.format(after.plan_id) in planner.log()
    assert min(e for _, e in io.energy) >= 0.0


def test_controller_restart_starts_safe_and_rejoins(tmp_path, procs, probe):
    planner, ctrl, io = start_mission(tmp_path, procs, probe)
    io.run(1.5)
    sched = io.last_schedule()
    assert ctrl.kill(signal.SIGKILL) == -signal.SIGKILL
    # no poses while the new controller comes up: the probe is matched to its command
    # writer before poses could make backscatter legal, so its first commands are seen
    io.poses_on = False
    io.run(0.5)
    restarted = time.monotonic()
    ctrl.start()
    # a process start under load takes 10+ s
    assert io.until(lambda: len([t for t, _ in io.commands if t > restarted]) > 20, 120.0), \
        ctrl.log()
    first = [c for t, c in io.commands if t > restarted]
    assert all(c.mode == cv.Mode.HARVEST and c.eta == 0.0 for c in first)
    assert io.until(lambda: any(d['plan_id'] == str(sched.plan_id)
                                for d in io.controller(restarted)), 60.0), ctrl.log()
    adopted_text = 'executing schedule plan_id {}'.format(sched.plan_id)
    ctrl.wait_log(adopted_text, 60.0, probe, every=io.tick)
    log = ctrl.log()
    assert log.index('harvest-only until a valid schedule arrives') < log.index(adopted_text)
    io.poses_on = True
    adopted = time.monotonic()
    io.run(2.0)
    cmds = check_follows(io, io.last_schedule(), adopted, ctrl.log)
    # the slot of the command's own stamp, not of the probe's clock when it is read: the
    # command may have been in flight for a while on a loaded machine
    slot_then = int(math.floor((cmds[-1].stamp_s - sched.start_time_s) / sched.slot_s))
    assert abs(cmds[-1].slot_index - slot_then) <= 1
    assert planner.alive() and ctrl.alive()


def test_twenty_percent_pose_drops_mission_completes(tmp_path, procs, probe):
    # In lockstep (the probe drives /clock), so the delivered bits do not depend on load:
    # only the dropped poses may change what the controller does.
    cfg_sets = {'scenario.duration_s': 8.0, 'cache.demand_bits': 1e5}
    cfg = load_config(overrides=cfg_sets)
    t0 = 1.0
    start = t0 + 2.0
    lockstep = {'use_sim_time': True, 'lockstep': True, 'pose_qos': 'reliable'}
    planner = NodeProcess('planner', tmp_path, {**cfg_sets, 'mission.start_time_s': start,
                                                'replan.deviation_m': 50.0,
                                                'use_sim_time': True})
    ctrl = NodeProcess('backscatter_controller', tmp_path,
                       {'rate_hz': 50.0, 'use_sim_time': True, 'lockstep': True},
                       remaps={'pose': 'pose_lossy'})
    procs += [planner.start(), ctrl.start(),
              # unlimited acceleration: the unlimited plan is flown as planned
              NodeProcess('vehicle_sim', tmp_path, {**cfg_sets, **lockstep,
                                                    'vehicle.max_accel_mps2': 0.0}).start(),
              NodeProcess('channel_sim', tmp_path, {**cfg_sets, **lockstep}).start()]
    rng = np.random.default_rng(20)
    lossy = probe.node.create_publisher(PoseStamped, 'pose_lossy', sensor_qos())
    counts = {'in': 0, 'out': 0}

    def relay(msg):
        counts['in'] += 1
        if rng.random() >= 0.2:
            counts['out'] += 1
            lossy.publish(msg)
    probe.node.create_subscription(PoseStamped, 'pose', relay, sensor_qos())
    energy = probe.record('energy_j', Float64Stamped, stream_qos(), convert=lambda m: m.data)
    bits = probe.record('delivered_bits', Float64Stamped, stream_qos(),
                        convert=lambda m: (cv.time_from_msg(m.header.stamp), m.data))
    plans = probe.record('plan', cv.Path, latched_qos())
    schedules = probe.record('schedule', ScheduleMsg, latched_qos())
    diags = probe.record(DIAGNOSTICS_TOPIC, DiagnosticArray, diagnostics_qos(),
                         convert=controller_diag)
    adopted = probe.record('schedule/active', ScheduleMsg, latched_qos())
    clock = LockstepClock(probe, ('vehicle_sim', 'channel_sim', 'backscatter_controller'), t0)
    clock.start()
    # time stands still until the plan is there and the controller executes it (it
    # re-offers the pair it adopted on schedule/active)
    assert probe.spin_until(lambda: schedules and plans and adopted, 120.0,
                            every=clock.keep_alive), planner.log() + ctrl.log()
    sched = cv.schedule_from_msg(schedules[-1][1])
    cuts = phase_boundaries_s(sched.start_time_s, sched.slot_s, sched.tau)
    end = start + (cfg.num_slots + 1) * cfg.scenario.slot_s
    clock.run_until(end + 0.5, boundaries=lambda: cuts)
    # the count of the last step (stamped with it) may still be on its way to the probe
    assert probe.spin_until(lambda: bits and bits[-1][1][0] >= clock.now_s - 1e-6, 30.0)
    assert all(p.alive() for p in procs), [p.log() for p in procs if not p.alive()]
    assert counts['in'] > 100
    # seeded: the drop share of every prefix of more than 100 draws of this generator is in
    # (0.15, 0.25) (checked up to 5000), so how many poses arrive does not change the verdict
    assert 0.15 < 1.0 - counts['out'] / counts['in'] < 0.25
    sched = cv.schedule_from_msg(schedules[-1][1])
    plan = cv.path_to_plan(plans[-1][1])
    planned = evaluate_plan(Scenario.from_config(cfg), plan.q_xy_m, sched.tau,
                            sched.eta).objective_bits
    assert sched.start_time_s == pytest.approx(start)
    assert min(e for _, e in energy) >= 0.0
    delivered = bits[-1][1][1]
    assert 0.95 * planned < delivered < 1.01 * planned, (delivered, planned)
    # a harvest-only fallback during a long drop streak is allowed (that is what the pose
    # timeout is for); the controller must come back from it and finish the mission
    fallbacks = [t for t, d in diags if d is not None and 'fallback' in d['_message']]
    assert not fallbacks or any(t > fallbacks[-1] and 'fallback' not in d['_message']
                                for t, d in diags if d is not None)


def test_clock_jumping_back_crashes_no_node(tmp_path, procs, probe):
    sets = {'scenario.duration_s': 20.0, 'use_sim_time': True}
    nodes = [NodeProcess('planner', tmp_path, {**sets, 'replan.deviation_m': 50.0}),
             NodeProcess('backscatter_controller', tmp_path,
                         {**CONTROLLER, 'use_sim_time': True}),
             NodeProcess('vehicle_sim', tmp_path, sets),
             NodeProcess('channel_sim', tmp_path, sets),
             NodeProcess('setpoint_bridge', tmp_path, sets)]
    procs += [p.start() for p in nodes]
    ctrl = nodes[1]
    energy = probe.record('energy_j', Float64Stamped, stream_qos(), convert=lambda m: m.data)
    bits = probe.record('delivered_bits', Float64Stamped, stream_qos(), convert=lambda m: m.data)
    diags = probe.record(DIAGNOSTICS_TOPIC, DiagnosticArray, diagnostics_qos(),
                         convert=controller_diag)
    schedules = probe.record('schedule', ScheduleMsg, latched_qos())
    clock = {'t': 100.0, 'wall': time.monotonic()}

    def tick():
        wall = time.monotonic()
        if wall - clock['wall'] >= 0.01:
            clock['t'] += wall - clock['wall']
            clock['wall'] = wall
            probe.publish_clock(clock['t'])
    assert probe.spin_until(lambda: schedules and energy, 60.0, every=tick), \
        nodes[0].log() + ctrl.log()
    assert probe.spin_until(lambda: any(d and d['pose_fresh'] == 'true' and d['plan_id'] == '0'
                                        for _, d in diags), 20.0, every=tick), ctrl.log()
    probe.spin_until(lambda: False, 2.0, every=tick)
    bits_before, energy_count = bits[-1][1], len(energy)
    jumped = time.monotonic()
    clock['t'] -= 30.0
    probe.publish_clock(clock['t'])
    probe.spin_until(lambda: False, 3.0, every=tick)
    # what follows comes over three processes (clock -> vehicle -> controller): 15 s and
    # more on a loaded machine; the spin ends as soon as it is all in
    probe.spin_until(lambda: 'ROS time jumped by -' in ctrl.log() and
                     len(energy) > energy_count + 50 and
                     any(d and d['pose_fresh'] == 'true' for t, d in diags if t > jumped + 1.5),
                     60.0, every=tick)
    assert all(p.alive() for p in nodes), [p.name + ':\n' + p.log() for p in nodes
                                           if not p.alive()]
    assert 'ROS time jumped by -' in ctrl.log()
    assert len(energy) > energy_count + 50
    assert min(e for _, e in energy) >= 0.0
    assert bits[-1][1] >= bits_before   # the bit count is kept, never reset or decreased
    after = [d for t, d in diags if d is not None and t > jumped + 1.5]
    assert after and after[-1]['pose_fresh'] == 'true', ctrl.log()
    assert after[-1]['mode'] == 'harvest'     # mission time < 0 again: harvest-only
    for p in nodes:
        assert p.stop() == 0, p.name + ':\n' + p.log()
