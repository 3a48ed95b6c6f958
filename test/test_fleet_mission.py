"""Fleet missions with ``uavbc mission --set fleet.size=2`` over real DDS (issue 21, nodes).

The first mission is recorded into one bag, and ``uavbc report`` on it reports every UB
and draws the fleet together.

One fleet planner, and per UB a vehicle_sim, channel_sim and backscatter_controller in
namespace ``ub<k>``; lockstep (the default), so the bits and energies asserted do not
depend on machine load.  Shortened scenario (T = 20 s, 41 slots, no fading, the plan and
the vehicle share an acceleration limit, as test_mission.py).
"""

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading

import pytest

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
FLEET = ['--set', 'scenario.duration_s=20', '--set', 'fleet.size=2', '--set',
         'channel.fading=none', '--set', 'scenario.max_accel_mps2=2', '--param',
         'vehicle.max_accel_mps2=2', '--quiet']


def domain_args():
    return ['--domain-id', os.environ.get('UAVBC_TEST_DOMAIN_ID', '69')]


def uavbc(*args: str) -> list[str]:
    return [str(BIN / 'uavbc'), *args]


def test_fleet_mission_flies_both_ubs_and_summarises_them(tmp_path):
    summary = tmp_path / 'summary.json'
    bag = tmp_path / 'bag'
    done = subprocess.run(uavbc('mission', *FLEET, '--speed', 'max', '--summary-json',
                                str(summary), '--bag', str(bag), *domain_args()),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    data = json.loads(summary.read_text())
    assert data['ok'] and data['mission_completed'] and data['nodes_ok']
    assert set(data['nodes']) == {'planner', 'recorder'} | {
        'ub{}/{}'.format(k, n) for k in (0, 1)
        for n in ('vehicle_sim', 'channel_sim', 'backscatter_controller')}
    fleet = data['fleet']
    assert fleet['size'] == 2 and fleet['lost_ubs'] == []
    assert [ub['namespace'] for ub in fleet['ubs']] == ['ub0', 'ub1']
    for ub in fleet['ubs']:
        for key in ('planned_bits', 'delivered_bits', 'min_energy_j', 'as_flown_bits'):
            assert isinstance(ub[key], float), key
        assert ub['mission_completed'] and ub['poses_received'] > 100
        assert ub['energy_never_negative'] and ub['min_energy_j'] >= 0.0
    # the fleet totals are the sums; the single-UB keys carry them
    assert fleet['planned_bits'] == pytest.approx(sum(u['planned_bits'] for u in fleet['ubs']))
    assert fleet['delivered_bits'] == pytest.approx(
        sum(u['delivered_bits'] for u in fleet['ubs']))
    assert data['planned_bits'] == fleet['planned_bits']
    assert data['delivered_bits'] == fleet['delivered_bits']
    assert data['min_energy_j'] == min(u['min_energy_j'] for u in fleet['ubs'])
    # lockstep: the fleet delivers its plan up to the model's discretisation
    assert abs(fleet['delivered_bits'] - fleet['planned_bits']) <= 0.01 * fleet['planned_bits']
    # time sharing of the schedules flown, separation of the poses flown (within the
    # tracking error of the two vehicles)
    assert fleet['max_tau_sum'] <= 1.0 + 1e-9
    track = max(u['max_deviation_m'] for u in fleet['ubs'])
    assert fleet['min_separation_flown_m'] >= fleet['min_separation_m'] - 2.0 * track - 1e-6
    assert 'ub0' in done.stdout and 'ub1' in done.stdout and 'fleet' in done.stdout
    # one bag holds the whole fleet; the report draws every UB together
    assert data['nodes']['recorder']['ok']
    out = tmp_path / 'report'
    report = subprocess.run(uavbc('report', str(bag), '--out', str(out)), capture_output=True,
                            text=True, timeout=300)
    assert report.returncode == 0, report.stdout + report.stderr
    rep = json.loads((out / 'summary.json').read_text())
    assert rep['fleet']['namespaces'] == ['/ub0', '/ub1']
    for k, ub in enumerate(rep['fleet']['ubs']):
        assert ub['namespace'] == '/ub{}'.format(k)
        assert ub['delivered_bits'] == pytest.approx(fleet['ubs'][k]['delivered_bits'],
                                                     rel=1e-9)
        assert ub['planned_bits'] == pytest.approx(fleet['ubs'][k]['planned_bits'], rel=1e-6)
        assert all((out / name).is_file() for name in ub['plots'])
    assert rep['planned_bits'] == pytest.approx(fleet['planned_bits'], rel=1e-6)
    assert rep['fleet']['max_tau_sum'] <= 1.0 + 1e-9
    assert rep['fleet']['min_separation_flown_m'] == pytest.approx(
        fleet['min_separation_flown_m'], abs=0.05)
    for name in ('fleet_trajectory.png', 'fleet_schedule.png'):
        assert name in rep['plots'] and (out / name).stat().st_size > 10_000
    # one namespace of the fleet's bag, as for one UB
    one = subprocess.run(uavbc('report', str(bag), '--out', str(tmp_path / 'ub1'),
                               '--namespace', 'ub1', '--no-plots'), capture_output=True,
                         text=True, timeout=300)
    assert one.returncode == 0, one.stderr
    assert json.loads((tmp_path / 'ub1' / 'summary.json').read_text())['namespace'] == '/ub1'


def _children(pid: int) -> list[int]:
    out = []
    for task in Path('/proc/{}/task'.format(pid)).glob('*'):
        try:
            out += [int(c) for c in (task / 'children').read_text().split()]
        except OSError:
            pass
    return out


def _cmdline(pid: int) -> str:
    try:
        return Path('/proc/{}/cmdline'.format(pid)).read_bytes().replace(b'\0', b' ').decode()
    except OSError:
        return ''


def test_a_dead_ub_node_leaves_the_other_ub_flying(tmp_path):
    summary = tmp_path / 'summary.json'
    proc = subprocess.Popen(uavbc('mission', *[a for a in FLEET if a != '--quiet'],
                                  '--speed', '4', '--summary-json', str(summary),
                                  *domain_args()),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = []
    lines = []

    def watch():
        # progress lines 'mission: sim 4.1 / 20.5 s' (stderr is not a terminal)
        for line in proc.stderr:
            lines.append(line)
            match = re.match(r'mission: sim ([0-9.]+) /', line)
            if match and float(match.group(1)) >= 4.0 and not killed:
                victim = [c for c in _children(proc.pid)
                          if '__ns:=/ub1' in _cmdline(c) and 'vehicle_sim' in _cmdline(c)]
                for pid in victim:
                    os.kill(pid, signal.SIGKILL)
                killed.extend(victim or [-1])

    reader = threading.Thread(target=watch, daemon=True)
    reader.start()
    try:
        out = proc.stdout.read()    # stderr is the reader's alone
        proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(timeout=10)
    err = ''.join(lines)
    assert killed and killed[0] > 0, err
    assert proc.returncode == 1, out + err
    data = json.loads(summary.read_text())
    fleet = data['fleet']
    assert fleet['lost_ubs'] == [1]
    lost = fleet['ubs'][1]['lost']
    assert 'ub1/vehicle_sim' in lost and 'status -9' in lost
    assert 'UB 1 lost: node ub1/vehicle_sim' in err
    # UB 0 flew the whole mission and delivered its plan
    ub0 = fleet['ubs'][0]
    assert ub0['lost'] is None and ub0['mission_completed']
    assert data['mission_completed'] and not data['ok']
    assert abs(ub0['delivered_bits'] - ub0['planned_bits']) <= 0.1 * ub0['planned_bits']
    assert ub0['energy_never_negative']
    assert data['nodes']['ub0/vehicle_sim']['ok'] and data['nodes']['planner']['ok']
    assert not data['nodes']['ub1/vehicle_sim']['ok']
    assert 'LOST' in out


@pytest.mark.parametrize('sets, key', [
    (['fleet.size=0'], 'fleet.size'),
    (['fleet.size=2', 'fleet.start_xy_m=[[0,0]]'], 'fleet.start_xy_m'),
    (['fleet.size=2', 'fleet.start_xy_m=[[0,0],[0,1]]', 'fleet.min_separation_m=5'],
     'fleet.start_xy_m'),
])
def test_bad_fleet_input_is_one_line_naming_the_key(sets, key):
    args = []
    for item in sets:
        args += ['--set', item]
    done = subprocess.run(uavbc('mission', *args, *domain_args()), capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0], done.stderr
    assert 'Traceback' not in done.stderr


def test_a_fleet_needs_lockstep_and_the_sim_vehicle():
    done = subprocess.run(uavbc('mission', '--set', 'fleet.size=2', '--no-lockstep',
                                *domain_args()), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and 'lockstep' in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_replans_of_one_ub_keep_the_fleet_time_sharing_and_separation(tmp_path):
    # A replan threshold below the vehicles' tracking error (about 0.06 m with the
    # acceleration limit) makes the planner replan single UBs during the mission; each
    # replan is planned against the other UBs' plans in force.
    summary = tmp_path / 'summary.json'
    done = subprocess.run(uavbc('mission', *FLEET, '--speed', 'max', '--param',
                                'replan.deviation_m=0.02', '--param',
                                'replan.min_interval_s=3.0', '--summary-json', str(summary),
                                *domain_args()),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    data = json.loads(summary.read_text())
    fleet = data['fleet']
    # (a replan may be refused: a UB found closer than d_min to another at the replan
    # slot cannot be separated there; the plans in force are then kept)
    assert sum(ub['replans'] for ub in fleet['ubs']) >= 1, fleet['ubs']
    # on the final (replanned) plans and schedules
    assert fleet['max_tau_sum'] <= 1.0 + 1e-9
    assert fleet['planned_min_separation_m'] >= fleet['min_separation_m'] - 1e-6
    for ub in fleet['ubs']:
        assert ub['energy_never_negative'] and ub['min_energy_j'] >= 0.0
        assert ub['mission_completed']


def test_an_unseparable_fleet_is_not_flown_exit_3_naming_the_key(tmp_path):
    # The two UBs swap places at 0.55 m/s in 20 s: no path keeps them 5 m apart.  The
    # explicit start / end lists reach the nodes through the configuration file.
    summary = tmp_path / 'summary.json'
    done = subprocess.run(uavbc('mission', '--set', 'scenario.duration_s=20', '--set',
                                'fleet.size=2', '--set', 'fleet.start_xy_m=[[0,0],[10,0]]',
                                '--set', 'fleet.end_xy_m=[[10,0],[0,0]]', '--set',
                                'fleet.min_separation_m=5', '--set',
                                'scenario.max_speed_mps=0.55', '--speed', 'max', '--quiet',
                                '--summary-json', str(summary), *domain_args()),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 3, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and 'fleet.min_separation_m' in lines[0], done.stderr
    data = json.loads(summary.read_text())
    assert 'fleet.min_separation_m' in data['fleet']['infeasible'] and not data['ok']
    assert all(info['ok'] for info in data['nodes'].values()), data['nodes']
