"""End to end: ``uavbc mission --bag`` records through the recorder, ``uavbc report`` reads it.

A short simulated mission (10 s, 20 slots, speed x5) over real DDS with the recorder started
by the mission runner; the report of the bag must agree with the runner's own summary: the
same key names (``uavbc_ros.analysis.vocabulary.SHARED_KEYS``) with the same values, the
older mission names kept as aliases.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest
from uavbc_ros.analysis.vocabulary import MISSION_ALIASES, SHARED_KEYS
import yaml

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent


def test_mission_bag_report_matches_the_runner_summary(tmp_path):
    bag = tmp_path / 'bag'
    summary_json = tmp_path / 'mission.json'
    proc = subprocess.run(
        [str(BIN / 'uavbc'), 'mission', '--set', 'scenario.duration_s=10', '--speed', '5',
         # a plan vehicle_sim can fly (docs/model.md D11): tracked within 0.5 m
         '--set', 'scenario.max_accel_mps2=2', '--param', 'vehicle.max_accel_mps2=2',
         '--bag', str(bag), '--summary-json', str(summary_json), '--quiet'],
        capture_output=True, text=True, timeout=240, env=dict(os.environ))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    mission = json.loads(summary_json.read_text())
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    names = {t['topic_metadata']['name'] for t in meta['topics_with_message_count']}
    assert {'/plan', '/schedule', '/pose', '/energy_j', '/delivered_bits',
            '/backscatter/command', '/harvested_power_w', '/rate_bps', '/uplink_rate_bps',
            '/diagnostics'} <= names
    out = tmp_path / 'report'
    rep = subprocess.run([str(BIN / 'uavbc'), 'report', str(bag), '--out', str(out)],
                         capture_output=True, text=True, timeout=120, env=dict(os.environ))
    assert rep.returncode == 0, rep.stderr
    report = json.loads((out / 'summary.json').read_text())
    # The recorder stored the mission's configuration (from the runner's params file).
    assert report['config_source'] == 'bag custom_data'
    assert report['planned_bits'] == pytest.approx(mission['planned_bits'], rel=1e-6)
    assert report['delivered_bits'] == pytest.approx(mission['delivered_bits'], rel=1e-3)
    assert report['delivered_bits'] == pytest.approx(report['planned_bits'], rel=0.02)
    assert report['energy_min_j'] >= 0.0
    assert report['replans'] == mission['replans']
    # Executed time split within the mission window against the schedule (2 slots slack).
    slot_s = report['slot_s']
    assert abs(report['backscatter_time_s'] - report['planned_backscatter_time_s']) < 2 * slot_s
    assert report['deviation_max_m'] < 0.5

    # One vocabulary: every shared key in both, computed the same way.
    for key in SHARED_KEYS:
        assert key in mission and key in report, key
    for key in ('plan_ids', 'replans', 'num_slots', 'slot_s', 'mission_start_s',
                'mission_end_s', 'plan_messages', 'schedule_messages'):
        assert report[key] == mission[key], (key, report[key], mission[key])
    assert report['planned_bits'] == pytest.approx(mission['planned_bits'], rel=1e-9)
    assert report['delivered_bits'] == pytest.approx(mission['delivered_bits'], rel=1e-9)
    # energy_j samples stamped in the mission window [t0, t0 + (N + 1) slot_s]: the same
    # samples for both (reliable), so the same minimum and final value
    for key in ('energy_min_j', 'energy_final_j'):
        assert report[key] == pytest.approx(mission[key], rel=1e-9, abs=1e-15), key
    # the bag can only miss samples, never add any: with the pipelined lockstep of main the
    # recorder (not part of the lockstep) missed 35 of 257 in-window energy_j samples in a
    # run of 2026-12-23 (reported to the lead); with all of them the means are equal
    assert report['energy_samples'] <= mission['energy_samples']
    if report['energy_samples'] == mission['energy_samples']:
        assert report['energy_mean_j'] == pytest.approx(mission['energy_mean_j'], rel=1e-9)
    # pose is best effort (sensor data): the runner and the recorder may each miss a few
    for key in ('deviation_max_m', 'deviation_mean_m'):
        assert report[key] == pytest.approx(mission[key], abs=0.01), key
    assert report['deviation_samples'] == pytest.approx(mission['deviation_samples'],
                                                        rel=0.1)
    for old, new in MISSION_ALIASES.items():
        assert mission[old] == mission[new], old
