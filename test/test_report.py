"""``uavbc report`` on a bag written independently with rosbags' standard Jazzy types.

The bag (``synthetic_bag.py``) is written with ``rosbags`` only, none of the project's code;
every expected number is constructed by hand there.  The report itself must need no ROS
runtime: one test runs it with rclpy and the ROS message packages made unimportable.
"""

import json
from pathlib import Path
import subprocess
import sys

import pytest
from synthetic_bag import write_mission_bag

from uavbc_ros.cli import main as uavbc_main

HERE = Path(__file__).resolve().parent
EXACT = ('delivered_bits', 'energy_min_j', 'backscatter_time_s', 'deviation_samples',
         'replans', 'plan_ids', 'plan_messages', 'schedule_messages', 'planned_bits_planner',
         'source_xy_m', 'destination_xy_m', 'positions_source')
CLOSE = ('planned_bits', 'energy_mean_j', 'harvest_time_s', 'deviation_max_m',
         'deviation_mean_m', 'planned_backscatter_time_s')


@pytest.mark.parametrize('with_positions, layout', [
    (True, 'legacy'), (False, 'legacy'),
    pytest.param(True, 'current', marks=pytest.mark.slow),    # draws the plots too
    (False, 'current')])
def test_report_numbers_on_independent_bag(tmp_path, capsys, with_positions, layout):
    """The same numbers from a bag of the legacy layout and one of the current types.

    The numbers do not depend on the plots: one case draws them (and checks the files).
    """
    bag = tmp_path / 'bag'
    expected = write_mission_bag(bag, with_positions=with_positions, layout=layout)
    out = tmp_path / 'out'
    plots = with_positions and layout == 'current'
    assert uavbc_main(['report', str(bag), '--out', str(out)]
                      + ([] if plots else ['--no-plots'])) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / 'summary.json').read_text())
    for key in EXACT:
        assert summary[key] == expected[key], key
    for key in CLOSE:
        assert summary[key] == pytest.approx(expected[key], rel=1e-9, abs=1e-12), key
    assert summary['namespace'] == '/ub1'
    assert summary['config_source'].startswith('defaults')
    assert summary['delivered_fraction'] == pytest.approx(
        expected['delivered_bits'] / expected['planned_bits'], rel=1e-9)
    assert summary['warnings'] == []
    assert summary['message_counts']['/chatter'] == 1  # recorded but not a mission topic
    assert '{:,.0f} bit'.format(expected['delivered_bits']) in printed
    assert 'replans' in printed and 'positions: {}'.format(expected['positions_source']) in printed
    for name in ('trajectory.png', 'schedule.png', 'energy.png', 'delivered_bits.png'):
        if not plots:
            assert not (out / name).exists(), name
            continue
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name
        assert (out / name).stat().st_size > 10_000, name


def test_report_config_from_command_line_changes_planned_bits(tmp_path):
    bag = tmp_path / 'bag'
    write_mission_bag(bag, with_positions=False)
    base = tmp_path / 'base'
    strong = tmp_path / 'strong'
    assert uavbc_main(['report', str(bag), '--out', str(base), '--no-plots']) == 0
    assert uavbc_main(['report', str(bag), '--out', str(strong), '--no-plots',
                       '--set', 'radio.source_power_w=50.0']) == 0
    low = json.loads((base / 'summary.json').read_text())
    high = json.loads((strong / 'summary.json').read_text())
    assert high['config_source'].startswith('command line')
    assert high['planned_bits'] > 1.5 * low['planned_bits']
    assert not (strong / 'trajectory.png').exists()


@pytest.mark.slow
def test_report_runs_without_any_ros_runtime(tmp_path):
    bag = tmp_path / 'bag'
    expected = write_mission_bag(bag)
    out = tmp_path / 'out'
    blocked = ['rclpy', 'rosidl_runtime_py', 'std_msgs', 'nav_msgs', 'geometry_msgs',
               'diagnostic_msgs', 'builtin_interfaces', 'rosgraph_msgs']
    code = ('import sys\n'
            'for name in {!r}:\n'
            '    sys.modules[name] = None\n'
            'import argparse\n'
            'from uavbc_ros.commands import report\n'
            'parser = argparse.ArgumentParser()\n'
            'report.add_arguments(parser)\n'
            'sys.exit(report.run(parser.parse_args(sys.argv[1:])))\n').format(blocked)
    proc = subprocess.run([sys.executable, '-c', code, str(bag), '--out', str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['delivered_bits'] == expected['delivered_bits']
    assert summary['planned_bits'] == pytest.approx(expected['planned_bits'], rel=1e-9)


def test_report_picks_namespace_when_bag_holds_several(tmp_path, capsys):
    bag = tmp_path / 'bag'
    write_mission_bag(bag, namespace='/ub7')
    out = tmp_path / 'out'
    assert uavbc_main(['report', str(bag), '--out', str(out), '--no-plots',
                       '--namespace', 'ub7']) == 0
    assert json.loads((out / 'summary.json').read_text())['namespace'] == '/ub7'
    capsys.readouterr()
    assert uavbc_main(['report', str(bag), '--out', str(out), '--namespace', 'ub1']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'ub1' in err[0]


@pytest.mark.parametrize('layout, paired', [('current', True), ('legacy', False)])
def test_report_pairs_the_final_schedule_with_its_plan_by_stamp(tmp_path, layout, paired):
    """A Path recorded after the final schedule but stamped as another plan is not used.

    With plan stamps (current layout) the final plan is the one whose header.stamp is the
    final schedule's; a legacy bag has none, and the last Path received is taken.
    """
    bag = tmp_path / 'bag'
    expected = write_mission_bag(bag, layout=layout, hostile={'stale_plan_at_s': 102.6})
    out = tmp_path / 'out'
    assert uavbc_main(['report', str(bag), '--out', str(out), '--no-plots']) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['plan_messages'] == 3
    same = summary['planned_bits'] == pytest.approx(expected['planned_bits'], rel=1e-9)
    assert same == paired, (summary['planned_bits'], expected['planned_bits'])
