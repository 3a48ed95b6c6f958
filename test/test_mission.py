"""Full missions with ``uavbc mission``: five processes over real DDS, /clock at a speed-up.

Shortened scenario (T = 20 s, 41 slots).  The missions run in lockstep (the default): the
runner advances /clock only when vehicle_sim, channel_sim, backscatter_controller and the
planner have processed the previous step (the planner solves a replan within its step),
so the bits and energies asserted here do not depend on machine load; one mission
(Rician fading, recorded) keeps the free-running clock (--no-lockstep).  The summary is
what the runner observed on the topics (plan, schedule, pose, energy_j, delivered_bits,
diagnostics, lockstep/ack).
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
SHORT = ['--set', 'scenario.duration_s=20', '--speed', 'max', '--quiet']
NO_FADING = ['--set', 'channel.fading=none']
#: The plan and vehicle_sim share an acceleration limit (docs/model.md D11): an unlimited
#: plan jumps by 20 m/s between slots, which vehicle_sim's 5 m/s^2 default lags behind by
#: metres, and replans follow; the limited plan is tracked within a dt^2 / 8 and never
#: replanned.
LIMITED = ['--set', 'scenario.max_accel_mps2=2', '--param', 'vehicle.max_accel_mps2=2']


def mission(tmp_path: Path, *args: str, timeout_s: float = 180.0):
    summary = tmp_path / 'summary.json'
    done = subprocess.run([str(BIN / 'uavbc'), 'mission', *SHORT, '--summary-json',
                           str(summary), *args], capture_output=True, text=True,
                          timeout=timeout_s, env=dict(os.environ))
    data = json.loads(summary.read_text()) if summary.exists() else None
    return done, data


def check_common(done, data):
    assert done.returncode == 0, done.stdout + done.stderr
    assert data['ok'] and data['nodes_ok'] and data['mission_completed']
    assert set(data['nodes']) >= {'planner', 'backscatter_controller', 'channel_sim',
                                  'vehicle_sim'}
    assert all(info['exit_code'] == 0 for info in data['nodes'].values()), data['nodes']
    for key in ('planned_bits', 'delivered_bits', 'min_energy_j', 'replans',
                'max_deviation_m', 'nodes_ok'):
        assert key in data, key
    assert data['num_slots'] == 40
    assert data['poses_received'] > 100
    # Energy causality: the buffer never goes negative.
    assert data['energy_never_negative'] and data['min_energy_j'] >= 0.0
    assert 'planned bits' in done.stdout and 'delivered bits' in done.stdout


def test_mission_without_fading_or_wind_delivers_the_planned_bits(tmp_path):
    # Lockstep: no latency becomes ROS time.  What is left between plan and delivery is
    # the model's discretisation (slot n is evaluated at q_n, the vehicle moves within the
    # slot: about -0.9 %), and as_flown_bits (the model on the flown poses) takes it out.
    done, data = mission(tmp_path, *NO_FADING, *LIMITED)
    check_common(done, data)
    assert data['lockstep'] and data['lockstep_steps'] > 400
    assert data['planned_bits'] > 1e6
    assert data['delivered_bits'] == pytest.approx(data['planned_bits'], rel=0.02)
    assert data['delivered_bits'] == pytest.approx(data['as_flown_bits'], rel=5e-4)
    assert data['replans'] == 0 and data['failed_replans'] == 0
    assert data['max_deviation_m'] < 0.1
    assert data['max_speed_mps'] <= data['speed_limit_mps'] * 1.001


def test_mission_with_wind_replans_and_respects_speed_and_energy(tmp_path):
    done, data = mission(tmp_path, '--param', 'vehicle.wind_mps=[4.0,3.0]')
    check_common(done, data)
    assert data['replans'] >= 1
    assert data['max_deviation_m'] > 2.0  # replan.deviation_m, the trigger
    assert data['max_speed_mps'] <= data['speed_limit_mps'] * 1.001
    assert data['planned_bits'] != data['initial_planned_bits']


def test_lockstep_missions_deliver_the_same_bits_at_any_speed(tmp_path):
    first_dir, second_dir = tmp_path / 'a', tmp_path / 'b'
    first_dir.mkdir()
    second_dir.mkdir()
    done, first = mission(first_dir, *NO_FADING, *LIMITED)
    check_common(done, first)
    done, second = mission(second_dir, *NO_FADING, *LIMITED, '--speed', '10')
    check_common(done, second)
    assert first['speed'] == 'max' and second['speed'] == 10.0
    assert second['delivered_bits'] == pytest.approx(first['delivered_bits'], rel=1e-9)
    assert second['min_energy_j'] == pytest.approx(first['min_energy_j'], rel=1e-9, abs=1e-15)
    assert second['final_energy_j'] == pytest.approx(first['final_energy_j'], rel=1e-9)


def test_lockstep_missions_with_replans_deliver_the_same_bits(tmp_path):
    # The planner is a lockstep node: a replan is solved while the step is held and
    # published at that step's ROS time, so the replans, the plan stamps and the bits do
    # not depend on how long the solves take (different speeds: different wall timing).
    wind = ['--param', 'vehicle.wind_mps=[4.0,3.0]']
    runs = []
    for name, extra in (('a', []), ('b', ['--speed', '10'])):
        (tmp_path / name).mkdir()
        done, data = mission(tmp_path / name, *NO_FADING, *wind, *extra)
        check_common(done, data)
        runs.append(data)
    first, second = runs
    assert first['replans'] >= 1
    for key in ('replans', 'failed_replans', 'plan_ids', 'mission_start_s', 'lockstep_steps'):
        assert second.get(key) == first.get(key), key
    for key in ('delivered_bits', 'as_flown_bits', 'planned_bits', 'final_energy_j'):
        assert second[key] == pytest.approx(first[key], rel=1e-9), key
    assert first['delivered_bits'] == pytest.approx(first['as_flown_bits'], rel=5e-4)
    # the energy buffer can only shorten backscatter: at most the full windows' bits
    assert first['as_flown_bits'] <= first['as_flown_unlimited_bits'] * (1 + 1e-12)


def test_mission_with_rician_fading_reports_the_gap_and_records_a_bag(tmp_path):
    # In lockstep: the gap is then the channel's alone, the same on every run (+48.3 % on
    # 2026-12-23).  With the free clock (as this test ran before, at --speed 10) message
    # latency moved the delivered bits by percents either way with machine load (+4 %
    # seen), so the 1 % bound below judged the load as much as the fading.
    bag = tmp_path / 'bag'
    done, data = mission(tmp_path, '--set', 'channel.fading=rician', '--set',
                         'channel.rician_k_db=3', '--bag', str(bag))
    check_common(done, data)
    assert data['lockstep']
    assert data['fading'] == 'rician'
    assert data['nodes']['recorder']['ok']
    assert data['gap_bits'] == pytest.approx(data['delivered_bits'] - data['planned_bits'])
    assert abs(data['gap_percent']) > 1.0  # Lemma 1 is not what Rician fading delivers
    assert 'gap' in done.stdout
    assert (bag / 'metadata.yaml').exists()


def test_mission_with_the_free_clock_completes(tmp_path):
    # the free-running clock of --no-lockstep, end to end; the bits depend on machine load
    # there (latency becomes ROS time), so only their bookkeeping is checked.  --speed 2,
    # not 10: a node descheduled for 3 s loses 6 s of ROS time, not 30 of the 20 s mission.
    done, data = mission(tmp_path, '--set', 'channel.fading=rician', '--set',
                         'channel.rician_k_db=3', '--no-lockstep', '--speed', '2')
    check_common(done, data)
    assert not data['lockstep']
    assert data['gap_bits'] == pytest.approx(data['delivered_bits'] - data['planned_bits'])
    assert data['delivered_bits'] > 0.0


def test_mission_fails_when_a_node_fails(tmp_path):
    # a missing file is found by the node that reads it (an out-of-range --param such as
    # rate_hz=-5.0 is now refused before any node starts)
    missing = tmp_path / 'missing_planner_config.yaml'
    done, data = mission(tmp_path, '--param', 'config_file={}'.format(missing),
                         timeout_s=120.0)
    assert done.returncode == 1, done.stdout + done.stderr
    assert not data['ok'] and not data['nodes_ok']
    assert 'exited with status' in done.stderr
    assert 'missing_planner_config.yaml' in done.stderr


@pytest.mark.parametrize('args, reason', [
    (['--set', 'scenario.altitude_m=-3'], 'scenario.altitude_m must be'),
    (['--set', 'scenario.duration_s=10.3'], 'whole number'),
    (['--config', '/nonexistent/uavbc.yaml'], 'does not exist'),
    (['--speed', '0'], '--speed'),
    (['--speed', 'fast'], '--speed must be a number in (0, 1000] or max'),
    (['--speed', 'nan'], '--speed must be a number in (0, 1000] or max'),
    (['--speed', 'max', '--no-lockstep'], '--speed max needs lockstep'),
    (['--lockstep-timeout', '0'], '--lockstep-timeout'),
    (['--lockstep-step', '5'], '--lockstep-step'),
    (['--param', 'lockstep=false'], 'set by the runner'),
    (['--param', 'scenario.altitude_m=3'], 'given with --set'),
    (['--param', 'rate_hz=-5.0'], '--param rate_hz must be a finite number > 0'),
    (['--param', 'replan.deviaton_m=1.0'], 'did you mean replan.deviation_m?'),
])
def test_mission_bad_input_exits_2_with_one_line(tmp_path, args, reason):
    done = subprocess.run([str(BIN / 'uavbc'), 'mission', *args], capture_output=True,
                          text=True, timeout=60, env=dict(os.environ))
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and reason in lines[0], done.stderr


def test_mission_interrupted_stops_every_node(tmp_path):
    summary = tmp_path / 'summary.json'
    proc = subprocess.Popen([str(BIN / 'uavbc'), 'mission', '--set', 'scenario.duration_s=20',
                             '--speed', '1', '--summary-json', str(summary)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    deadline = time.monotonic() + 90.0
    while time.monotonic() < deadline and proc.poll() is None:
        # Progress lines mean the nodes are up and the clock runs.
        if proc.stderr.readline().startswith('mission: sim'):
            break
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, out + err
    assert 'interrupted' in err
    data = json.loads(summary.read_text())
    assert not data['ok'] and not data['mission_completed']
    assert len(data['nodes']) == 4
    for name, info in data['nodes'].items():
        assert info['ok'] and info['exit_code'] == 0, (name, info)


def _children(pid):
    """Pids and command lines of the processes whose parent is ``pid``."""
    out = {}
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
            if int(fields[1]) == pid:
                cmd = (stat.parent / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
                out[int(stat.parent.name)] = cmd
        except (OSError, IndexError, ValueError):
            continue
    return out


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = Path('/proc/{}/stat'.format(pid)).read_text().rsplit(')', 1)[1].split()[0]
    return state != 'Z'


def _mission_with_fault(tmp_path, fault, *extra):
    """Start a lockstep mission, apply ``fault(pid of channel_sim)`` mid-flight, finish it."""
    summary = tmp_path / 'summary.json'
    proc = subprocess.Popen([str(BIN / 'uavbc'), 'mission', '--set', 'scenario.duration_s=20',
                             '--speed', '2', '--summary-json', str(summary), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and proc.poll() is None:
        # progress lines: the nodes are up and the clock steps
        if proc.stderr.readline().startswith('mission: sim'):
            break
    children = _children(proc.pid)
    channel = [pid for pid, cmd in children.items() if 'channel_sim' in cmd]
    assert len(channel) == 1, children
    fault(channel[0])
    out, err = proc.communicate(timeout=120)
    assert all(not _alive(pid) for pid in children), [children[p] for p in children
                                                      if _alive(p)]
    return proc.returncode, out, err, json.loads(summary.read_text())


def test_lockstep_node_that_dies_stops_the_mission_naming_it(tmp_path):
    code, out, err, data = _mission_with_fault(
        tmp_path, lambda pid: os.kill(pid, signal.SIGKILL))
    assert code == 1, out + err
    failure = [line for line in err.splitlines() if line.startswith('uavbc mission:')]
    assert failure and 'node channel_sim exited with status -9' in failure[0], err
    assert not data['ok'] and not data['mission_completed']
    assert data['nodes']['channel_sim']['exit_code'] == -signal.SIGKILL


def test_lockstep_node_that_never_reports_stops_the_mission_naming_it(tmp_path):
    # 10 s, not 3: a healthy node descheduled for ~3 s by machine load must not be the one
    # that times out before the stopped one does
    code, out, err, data = _mission_with_fault(
        tmp_path, lambda pid: os.kill(pid, signal.SIGSTOP), '--lockstep-timeout', '10')
    assert code == 1, out + err
    failure = [line for line in err.splitlines() if line.startswith('uavbc mission:')]
    assert len(failure) == 1, err
    assert 'lockstep: node channel_sim did not report ROS time' in failure[0]
    assert 'within 10 s' in failure[0]
    assert not data['ok'] and not data['mission_completed']
    # the stopped node was continued and stopped like the others
    assert data['nodes']['channel_sim']['exit_code'] is not None
