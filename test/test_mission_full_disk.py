"""``uavbc mission`` outputs on a full disk (issue 20 D11): one line, never the mission lost.

A real full file system: a 1 MiB tmpfs mounted for the test (root with CAP_SYS_ADMIN; the
tests skip elsewhere), filled with a file until ENOSPC; and ``/dev/full`` as stdout.
Before: the mission flew, then ``--summary-json`` raised an ENOSPC traceback and the
summary JSON was lost; ``> /dev/full`` gave a traceback and skipped the JSON file.
"""

import errno
import json
import os
from pathlib import Path
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from uavbc_interfaces.msg import Float64Stamped

from uavbc_ros.nodes.qos import stream_qos

BIN = Path(sys.executable).parent
SHORT = ['--set', 'scenario.duration_s=20', '--speed', 'max', '--quiet']


@pytest.fixture
def tmpfs(tmp_path):
    """Mount a real 1 MiB tmpfs; skip where mounting is not permitted."""
    point = tmp_path / 'small_fs'
    point.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=1m', 'tmpfs', str(point)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip('cannot mount a tmpfs for a real ENOSPC (needs root with '
                    'CAP_SYS_ADMIN): ' + done.stderr.strip())
    yield point
    subprocess.run(['umount', '-l', str(point)], check=False)


def fill(directory):
    """Write a file in ``directory`` until the file system is full (a real ENOSPC)."""
    block = b'\0' * 4096
    with open(directory / 'filler', 'wb', buffering=0) as stream:
        while True:
            try:
                stream.write(block)
            except OSError as err:
                assert err.errno == errno.ENOSPC
                break
    stat = os.statvfs(directory)
    assert stat.f_bavail == 0


def test_outputs_on_a_full_disk_are_refused_before_flying(tmpfs):
    fill(tmpfs)
    for option, value in (('--summary-json', tmpfs / 'summary.json'),
                          ('--bag', tmpfs / 'bag'), ('--log-dir', tmpfs / 'logs')):
        started = time.monotonic()
        done = subprocess.run([str(BIN / 'uavbc'), 'mission', *SHORT, option, str(value)],
                              capture_output=True, text=True, timeout=60,
                              env=dict(os.environ))
        assert done.returncode == 2, done.stdout + done.stderr
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and 'Traceback' not in done.stderr, done.stderr
        assert option in lines[0] and 'no space left' in lines[0], lines[0]
        assert time.monotonic() - started < 30.0 and done.stdout == ''   # did not fly
    assert sorted(p.name for p in tmpfs.iterdir()) == ['filler']


def test_summary_json_on_a_disk_that_fills_during_the_mission(tmpfs):
    summary = tmpfs / 'summary.json'
    proc = subprocess.Popen([str(BIN / 'uavbc'), 'mission', *SHORT, '--summary-json',
                             str(summary)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=dict(os.environ))
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('full_disk_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    bits = []
    node.create_subscription(Float64Stamped, 'delivered_bits', bits.append, stream_qos())
    try:
        end = time.monotonic() + 180.0
        while not bits and proc.poll() is None and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert bits and proc.poll() is None, 'the mission did not fly'
        fill(tmpfs)                     # the disk fills while the UB flies
        out, err = proc.communicate(timeout=180)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, out + err
    assert 'Traceback' not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert '--summary-json' in lines[0] and 'No space left on device' in lines[0], lines[0]
    assert 'printed on stdout instead' in lines[0]
    # the mission is not lost: the text summary, then its JSON, on stdout
    assert 'mission completed' in out
    data = json.loads(out[out.index('\n{') + 1:])
    assert data['ok'] and data['mission_completed'] and data['delivered_bits'] > 0
    # no truncated file was left behind
    assert sorted(p.name for p in tmpfs.iterdir()) == ['filler']


def test_stdout_on_a_full_device_still_writes_the_summary_json(tmp_path):
    summary = tmp_path / 'summary.json'
    with open('/dev/full', 'w') as full:
        done = subprocess.run([str(BIN / 'uavbc'), 'mission', *SHORT, '--summary-json',
                               str(summary)], stdout=full, stderr=subprocess.PIPE,
                              text=True, timeout=180, env=dict(os.environ))
    assert done.returncode == 1, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in done.stderr, done.stderr
    assert 'cannot write to stdout' in lines[0] and 'No space left' in lines[0]
    assert str(summary) in lines[0]
    data = json.loads(summary.read_text())
    assert data['ok'] and data['mission_completed']


def test_bag_on_a_disk_that_fills_during_the_mission_fails_the_run_with_one_line(
        tmpfs, tmp_path):
    # The recorder stops and closes the bag with what fits (test_recording.py); the mission
    # said "completed", exit 0, as if the recording were whole.
    bag = tmpfs / 'bag'
    summary = tmp_path / 'summary.json'
    proc = subprocess.Popen([str(BIN / 'uavbc'), 'mission', *SHORT, '--bag', str(bag),
                             '--summary-json', str(summary)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        end = time.monotonic() + 180.0
        while not (bag / 'metadata.yaml').exists() and proc.poll() is None \
                and time.monotonic() < end:
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        time.sleep(2.0)                 # the mission flies at --speed max
        fill(tmpfs)
        out, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, out + err
    assert 'Traceback' not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and 'recording failed' in lines[0], err
    assert 'No space left on device' in lines[0] or 'metadata.yaml' in lines[0], lines[0]
    assert 'recording         FAILED' in out
    data = json.loads(summary.read_text())
    assert data['mission_completed'] and data['nodes_ok'] and not data['ok']
    assert data['recording_failure']
