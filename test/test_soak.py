"""Short CI run of scripts/soak.py (the full 4000-slot soak is run by hand: docs/reliability.md).

A 150-slot mission at 5x through the real node processes: no energy_j / delivered_bits
sample lost (received == the controller's published count), plan_ids contiguous, RSS
growth under 10 %, energy never negative, every node exits 0.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]


def test_short_soak_loses_nothing(tmp_path):
    out = tmp_path / 'soak.json'
    done = subprocess.run(
        [sys.executable, str(REPO / 'scripts' / 'soak.py'), '--slots', '150', '--speed', '5',
         '--json', str(out), '--log-dir', str(tmp_path / 'logs')],
        capture_output=True, text=True, timeout=240, env=dict(os.environ))
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads(out.read_text())
    assert summary['ok'] and summary['failed'] == []
    assert summary['published_samples'] > 100
    # (-1: the sample of the held start time, sent before the probe matched; soak.py
    # accepts it only when the first stamp received is later than the start)
    assert summary['received_energy_j'] - summary['published_samples'] in (-1, 0, 1)
    assert summary['received_delivered_bits'] - summary['published_samples'] in (-1, 0, 1)
    assert summary['plan_ids'] == [0]
    assert summary['energy_min_j'] >= 0.0
    assert summary['delivered_bits'] >= 0.9 * summary['planned_bits']
    assert all(g < 0.10 for g in summary['rss_growth'].values())
    assert set(summary['exit_codes'].values()) == {0}


def test_soak_rejects_bad_arguments():
    done = subprocess.run([sys.executable, str(REPO / 'scripts' / 'soak.py'), '--slots', '2'],
                          capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert done.returncode == 2 and '--slots >= 4' in done.stderr
