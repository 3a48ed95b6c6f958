"""Signals to ``uavbc mission``: no node outlives the runner, and every stop is a stop.

* SIGKILL of the runner: its nodes get a SIGTERM from the kernel (``PR_SET_PDEATHSIG``,
  armed by :func:`uavbc_ros.nodes.node_main.stop_with_parent` when the runner's pid is in
  their environment) and are gone within seconds;
* SIGHUP (the terminal closed) stops the mission like SIGINT;
* started from a script in the background, SIGINT is inherited as ignored; the runner
  installs its own handler, so SIGINT still stops the mission.

Each test starts a 200 s mission at speed 1 (it would run for minutes), waits until the four
node processes have logged that they are up, sends the signal, and waits (generous
deadlines) for the processes to be gone.  Processes are found in ``/proc``.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
LONG_MISSION = ['--set', 'scenario.duration_s=200', '--speed', '1', '--quiet']
#: The line each node logs once it is up (its signal handlers are installed by then).
STARTED = {'planner': 'planning the mission',
           'backscatter_controller': 'harvest-only until a valid schedule arrives',
           'channel_sim': 'SIMULATED channel', 'vehicle_sim': 'SIMULATED vehicle'}


def _children(pid):
    out = []
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                stat = Path('/proc', entry, 'stat').read_text()
            except OSError:
                continue
            if int(stat.rsplit(')', 1)[1].split()[1]) == pid:
                out.append(int(entry))
    return out


def _alive(pid):
    """Tell whether ``pid`` exists and is not a zombie (an exited, unreaped process)."""
    try:
        return Path('/proc', str(pid), 'stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def _wait_for(predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError('timed out waiting for ' + what)
        time.sleep(0.1)


def _log_has(log_dir, name):
    try:
        return STARTED[name] in (log_dir / '{}.log'.format(name)).read_text(errors='replace')
    except OSError:
        return False


def _start_mission(tmp_path, ignore_sigint=False):
    log_dir = tmp_path / 'logs'
    preexec = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if ignore_sigint else None
    proc = subprocess.Popen([str(BIN / 'uavbc'), 'mission', *LONG_MISSION, '--log-dir',
                             str(log_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=dict(os.environ), preexec_fn=preexec)
    nodes = []
    try:
        _wait_for(lambda: len(_children(proc.pid)) >= 4 or proc.poll() is not None, 120.0,
                  'the runner to start its four nodes')
        assert proc.poll() is None, proc.communicate()
        nodes = _children(proc.pid)
        _wait_for(lambda: all(_log_has(log_dir, name) for name in STARTED)
                  or proc.poll() is not None, 120.0, 'the four nodes to be up')
        assert proc.poll() is None, proc.communicate()
    except BaseException:
        _cleanup(proc, nodes)
        raise
    return proc, nodes


def _cleanup(proc, nodes):
    for pid in [proc.pid] + list(nodes):
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)
    if proc.poll() is None:
        proc.wait()


def test_nodes_are_gone_soon_after_the_runner_is_sigkilled(tmp_path):
    proc, nodes = _start_mission(tmp_path)
    try:
        assert len(nodes) == 4
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        _wait_for(lambda: not any(_alive(pid) for pid in nodes), 30.0,
                  'every node of the SIGKILLed runner to exit')
    finally:
        _cleanup(proc, nodes)


def test_sighup_stops_the_mission_and_its_nodes(tmp_path):
    proc, nodes = _start_mission(tmp_path)
    try:
        proc.send_signal(signal.SIGHUP)
        out, err = proc.communicate(timeout=90)
        assert not any(_alive(pid) for pid in nodes)
    finally:
        _cleanup(proc, nodes)
    assert 'Traceback' not in err
    assert 'interrupted' in out + err
    assert proc.returncode not in (0, -signal.SIGHUP)


def test_sigint_stops_a_mission_started_with_sigint_ignored(tmp_path):
    proc, nodes = _start_mission(tmp_path, ignore_sigint=True)
    try:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=90)   # the mission itself lasts 200 s
        assert not any(_alive(pid) for pid in nodes)
    finally:
        _cleanup(proc, nodes)
    assert 'Traceback' not in err
    assert 'interrupted' in out + err


def test_parent_death_signal_is_armed_only_with_the_runner_variable():
    if not sys.platform.startswith('linux'):
        pytest.skip('PR_SET_PDEATHSIG is Linux only')
    # in a child process: prctl would otherwise arm the test runner itself
    code = (
        'import os, sys\n'
        'from uavbc_ros.nodes.node_main import PARENT_PID_ENV, stop_with_parent\n'
        'calls = []\n'
        'print(stop_with_parent(lambda: calls.append(0), environ={}), calls)\n'
        'print(stop_with_parent(lambda: calls.append(1), environ={PARENT_PID_ENV: "x"}), '
        'calls)\n'
        'print(stop_with_parent(lambda: calls.append(2), '
        'environ={PARENT_PID_ENV: str(os.getppid())}), calls)\n'
        'print(stop_with_parent(lambda: calls.append(3), environ={PARENT_PID_ENV: "1"}), '
        'calls)\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ))
    assert done.returncode == 0, done.stderr
    # no variable or a bad one: not armed; our parent's pid: armed, no stop; a pid that is
    # not our parent (it died before prctl ran): armed and stopped at once
    assert done.stdout.splitlines() == ['False []', 'False []', 'True []', 'True [3]']
