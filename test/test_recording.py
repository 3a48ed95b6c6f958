"""Recorder node, report and replay on a bag recorded over real DDS.

One module-scoped recording: the ``recorder`` executable runs as its own process in the
``/ub1`` namespace with ``use_sim_time``, while this process publishes the mission topics
with the contract's QoS and a simulated ``/clock`` that runs 10 times faster than the wall
clock.  SIGINT closes the bag.  The tests then check the rosbag2 metadata (storage, types,
counts, offered QoS, type hashes, custom data), that every message deserializes with rclpy,
the report's numbers, and a replay received by a subscriber in another process.
"""

import json
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
import numpy as np
import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
from uavbc_interfaces.msg import BackscatterCommand, Float64Stamped
from uavbc_interfaces.msg import Schedule as ScheduleMsg

from uavbc_ros.analysis.bag import iter_raw, read_info
from uavbc_ros.cli import main as uavbc_main
from uavbc_ros.core.config import load_config
from uavbc_ros.core.evaluate import delivered_bits_per_slot
from uavbc_ros.core.model import Scenario
from uavbc_ros.nodes import conversions as cv
from uavbc_ros.nodes.qos import (diagnostics_qos, DIAGNOSTICS_TOPIC, latched_qos, sensor_qos,
                                 stream_qos)
import yaml

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
HERE = Path(__file__).resolve().parent
START_S = 1000.0
SLOT_S = 0.5
PLAN_Q = np.array([[0.0, 10.0], [5.0, 5.0], [10.0, 0.0], [15.0, 5.0], [20.0, 10.0]])
TAU = [np.full(5, 0.5), np.array([0.5, 0.5, 0.9, 0.9, 0.1])]
ETA = [np.full(5, 0.5), np.array([0.5, 0.5, 0.4, 0.4, 0.3])]
ENERGY = [0.0, 2e-6, 5e-6, 4e-6, 7e-6, 6e-6, 9e-6, 8e-6, 1.1e-5, 1.0e-5]
DELIVERED = [0.0, 800.0, 2500.0, 4000.0, 9000.0]
POSE_DY_M = 0.2
N_POSES = 20
#: Reliable messages the recording fixture publishes, per topic (under /ub1).
EXPECTED_COUNTS = {'plan': 2, 'schedule': 2, 'energy_j': len(ENERGY),
                   'delivered_bits': len(DELIVERED), 'backscatter/command': len(DELIVERED),
                   'diagnostics': 1}
TYPES = {'plan': PathMsg, 'schedule': ScheduleMsg, 'pose': PoseStamped,
         'energy_j': Float64Stamped, 'delivered_bits': Float64Stamped,
         'backscatter/command': BackscatterCommand,
         'diagnostics': DiagnosticArray}
QOS = {'plan': latched_qos, 'schedule': latched_qos, 'pose': sensor_qos}


def _abs(name):
    """Return the recorded name of mission topic ``name`` of /ub1 (/diagnostics is shared)."""
    return '/diagnostics' if name == 'diagnostics' else '/ub1/' + name


#: Recorded topic name -> message type.
RECORDED_TYPES = {_abs(name): cls for name, cls in TYPES.items()}


def _wait_for(predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError('timed out waiting for ' + what)
        time.sleep(0.05)


def _clock(seconds):
    ns = int(round(seconds * 1e9))
    return Clock(clock=Time(sec=ns // 10**9, nanosec=ns % 10**9))


def _planned_xy(t_s):
    times = START_S + SLOT_S * np.arange(PLAN_Q.shape[0])
    return np.interp(t_s, times, PLAN_Q[:, 0]), np.interp(t_s, times, PLAN_Q[:, 1])


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    """Record a small mission; return the bag path and what was published."""
    root = tmp_path_factory.mktemp('recording')
    bag = root / 'mission_bag'
    config = root / 'mission.yaml'
    config.write_text('radio:\n  source_power_w: 8.0\n')
    proc = subprocess.Popen(
        [str(BIN / 'recorder'), '--ros-args', '-r', '__ns:=/ub1', '-p', 'bag_dir:={}'.format(bag),
         '-p', 'use_sim_time:=true', '-p', 'config_file:={}'.format(config)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('mission_publishers', namespace='/ub1', context=context)
    pubs = {name: node.create_publisher(cls, _abs(name), QOS.get(name, stream_qos)())
            for name, cls in TYPES.items()}
    clock_pub = node.create_publisher(Clock, '/clock', QoSProfile(depth=10))
    hashes = {}
    try:
        _wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs.values())
                  and clock_pub.get_subscription_count() > 0, 40.0, 'the recorder to match')
        for name in TYPES:
            infos = node.get_publishers_info_by_topic(_abs(name))
            hashes[_abs(name)] = str(infos[0].topic_type_hash)
        sim_s = START_S - 1.0
        clock_pub.publish(_clock(sim_s))
        time.sleep(0.3)

        def tick(dt_sim_s=0.2):
            nonlocal sim_s
            sim_s += dt_sim_s
            clock_pub.publish(_clock(sim_s))
            time.sleep(0.02)

        pubs['plan'].publish(cv.plan_to_path(PLAN_Q, 10.0, START_S, SLOT_S))
        pubs['schedule'].publish(cv.schedule_to_msg(cv.Schedule(START_S, SLOT_S, 0, TAU[0],
                                                                ETA[0])))
        # /diagnostics is shared: the report reads only the statuses of its namespace
        pubs['diagnostics'].publish(cv.diagnostic_array(START_S, [
            cv.diagnostic_status('/ub2/planner', 0, 'ok', {'objective_bits': 9999.0}),
            cv.diagnostic_status('/ub1/planner', 0, 'ok', {'objective_bits': 4321.0})]))
        # the report counts the poses received after the plan: the plan is in first
        for name in ('plan', 'schedule', 'diagnostics'):
            assert pubs[name].wait_for_all_acked(Duration(seconds=10.0)), name
        time.sleep(0.2)
        tick()
        for k in range(N_POSES):
            stamp = START_S + 0.1 * k
            x, y = _planned_xy(stamp)
            pubs['pose'].publish(cv.pose_to_msg((x, y + POSE_DY_M, 10.0), stamp))
            if k % 2 == 0:
                pubs['energy_j'].publish(cv.stamped_msg(ENERGY[k // 2], stamp))
            if k % 4 == 0:
                pubs['delivered_bits'].publish(cv.stamped_msg(DELIVERED[k // 4], stamp))
                pubs['backscatter/command'].publish(cv.command_to_msg(cv.Command(
                    cv.Mode((k // 4) % 2), 0.5 * ((k // 4) % 2), k // 4), stamp_s=stamp))
            if k == 10:  # a replan: new schedule (plan_id 1) and the plan again
                pubs['plan'].publish(cv.plan_to_path(PLAN_Q, 10.0, START_S, SLOT_S))
                pubs['schedule'].publish(cv.schedule_to_msg(cv.Schedule(
                    START_S, SLOT_S, 1, TAU[1], ETA[1])))
            tick()
        # every reliable sample acknowledged by the recorder, then written: an acknowledged
        # sample is in the recorder's reader, not yet in the bag, and the recorder does not
        # drain its readers on SIGINT, so a fixed 1 s sleep lost samples of a recorder
        # stalled by machine load; the committed chunks (every <= 1 s) are waited for
        for name, pub in pubs.items():
            if name != 'pose':     # best effort: never acknowledged
                assert pub.wait_for_all_acked(Duration(seconds=30.0)), name
        expected = {_abs(name): count for name, count in EXPECTED_COUNTS.items()}
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            committed = _committed_counts(bag, root / 'scratch')
            if all(committed.get(topic, 0) >= n for topic, n in expected.items()):
                break
            time.sleep(0.5)
        time.sleep(0.5)     # the best-effort poses sent before the last reliable sample
        proc.send_signal(signal.SIGINT)
        _out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
        rclpy.shutdown(context=context)
    return {'bag': bag, 'returncode': proc.returncode, 'stderr': err, 'hashes': hashes,
            'sim_end_s': sim_s, 'root': root}


def _metadata(bag):
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def test_recorder_closes_bag_on_sigint_with_jazzy_metadata(recording):
    assert recording['returncode'] == 0, recording['stderr']
    assert 'closed bag' in recording['stderr']
    meta = _metadata(recording['bag'])
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == ['mission_bag.mcap']
    assert (recording['bag'] / 'mission_bag.mcap').is_file()
    assert meta['compression_mode'] == '' and meta['compression_format'] == ''
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    for name, count in EXPECTED_COUNTS.items():
        assert topics[_abs(name)]['message_count'] == count, name
    # Best effort over localhost: allow a few drops, but not many.
    assert N_POSES - 3 <= topics['/ub1/pose']['message_count'] <= N_POSES
    assert meta['message_count'] == sum(t['message_count'] for t in topics.values())
    for name, cls in TYPES.items():
        tmeta = topics[_abs(name)]['topic_metadata']
        assert tmeta['type'] == '{}/msg/{}'.format(cls.__module__.split('.')[0], cls.__name__)
        assert tmeta['serialization_format'] == 'cdr'
        # rosbags' Jazzy typestore hash equals the hash rclpy advertises on the graph.
        assert tmeta['type_description_hash'] == recording['hashes'][_abs(name)]
        assert tmeta['type_description_hash'].startswith('RIHS01_')
        (qos,) = tmeta['offered_qos_profiles']
        assert set(qos) == {'history', 'depth', 'reliability', 'durability', 'deadline',
                            'lifespan', 'liveliness', 'liveliness_lease_duration',
                            'avoid_ros_namespace_conventions'}
        assert set(qos['deadline']) == {'sec', 'nsec'}
    qos = {name: topics[_abs(name)]['topic_metadata']['offered_qos_profiles'][0]
           for name in TYPES}
    assert (qos['plan']['reliability'], qos['plan']['durability']) == (
        'reliable', 'transient_local')
    assert (qos['schedule']['reliability'], qos['schedule']['durability']) == (
        'reliable', 'transient_local')
    assert (qos['pose']['reliability'], qos['pose']['durability']) == ('best_effort', 'volatile')
    assert (qos['energy_j']['reliability'], qos['energy_j']['durability']) == (
        'reliable', 'volatile')
    assert meta['custom_data']['uavbc_ros.namespace'] == '/ub1'
    stored = json.loads(meta['custom_data']['uavbc_ros.config'])
    assert stored['radio.source_power_w'] == 8.0


def test_mcap_file_reads_with_the_reference_mcap_library(recording):
    # Foxglove's mcap package: the same format spec as the MCAP storage plugin of rosbag2.
    from mcap.reader import make_reader
    meta = _metadata(recording['bag'])
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in meta['topics_with_message_count']}
    with (recording['bag'] / 'mission_bag.mcap').open('rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == meta['message_count']
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == 'cdr'
            assert schema.encoding == 'ros2msg'
            assert schema.name == {t: '{}/msg/{}'.format(
                c.__module__.split('.')[0], c.__name__) for t, c in RECORDED_TYPES.items()}[
                    channel.topic]
            # The channel metadata carries the same offered QoS as metadata.yaml.
            assert yaml.safe_load(channel.metadata['offered_qos_profiles']) == qos[channel.topic]
            assert summary.statistics.channel_message_counts[channel.id] == counts[channel.topic]
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        assert set(records) == {'rosbag2'}
        embedded = yaml.safe_load(records['rosbag2']['serialized_metadata'])
        assert embedded['version'] == 9 and embedded['message_count'] == meta['message_count']
        times = [message.log_time for _s, _c, message in reader.iter_messages()]
    stamps = [s for _t, _m, s, _r in iter_raw(recording['bag'])]
    assert times == stamps


def test_every_recorded_message_deserializes_with_rclpy(recording):
    by_topic = {}
    stamps = []
    for topic, _msgtype, stamp_ns, raw in iter_raw(recording['bag']):
        msg = deserialize_message(raw, RECORDED_TYPES[topic])
        by_topic.setdefault(topic, []).append(msg)
        stamps.append(stamp_ns)
    assert [m.data for m in by_topic['/ub1/energy_j']] == ENERGY
    assert [m.data for m in by_topic['/ub1/delivered_bits']] == DELIVERED
    plans = by_topic['/ub1/plan']
    assert [len(p.poses) for p in plans] == [5, 5]
    assert plans[0].poses[3].pose.position.x == 15.0
    schedules = [cv.schedule_from_msg(m) for m in by_topic['/ub1/schedule']]
    assert [s.plan_id for s in schedules] == [0, 1]
    np.testing.assert_array_equal(schedules[1].tau, TAU[1])
    poses = [cv.pose_from_msg(m)[0] for m in by_topic['/ub1/pose']]
    assert poses == sorted(poses)
    status = by_topic['/diagnostics'][0].status[1]
    assert status.name == '/ub1/planner'
    assert cv.diagnostic_values(status)['objective_bits'] == '4321.0'
    # Bag timestamps are the receive times on the simulated clock (use_sim_time), which
    # started at START_S - 1 s, not wall time.
    assert min(stamps) >= (START_S - 1.0) * 1e9
    assert max(stamps) <= recording['sim_end_s'] * 1e9 + 1


def test_report_on_recorded_bag(recording, tmp_path, capsys):
    out = tmp_path / 'report'
    assert uavbc_main(['report', str(recording['bag']), '--out', str(out)]) == 0
    table = capsys.readouterr().out
    assert 'delivered bits' in table and 'replans' in table
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['namespace'] == '/ub1'
    assert summary['config_source'] == 'bag custom_data'
    assert summary['delivered_bits'] == DELIVERED[-1]
    assert summary['energy_min_j'] == min(ENERGY)
    assert summary['energy_mean_j'] == pytest.approx(np.mean(ENERGY), rel=1e-12)
    assert summary['replans'] == 1 and summary['plan_ids'] == [0, 1]
    # Planned bits from the final schedule with the stored config (P_s = 8 W).
    sc = Scenario.from_config(load_config(None, ['radio.source_power_w=8.0']))
    expected = float(np.sum(delivered_bits_per_slot(sc, PLAN_Q, TAU[1], ETA[1])))
    assert summary['planned_bits'] == pytest.approx(expected, rel=1e-12)
    assert summary['planned_bits_planner'] == 4321.0
    assert summary['deviation_samples'] == topic_count(recording['bag'], '/ub1/pose')
    assert summary['deviation_max_m'] == pytest.approx(POSE_DY_M, abs=1e-9)
    assert summary['deviation_mean_m'] == pytest.approx(POSE_DY_M, abs=1e-9)
    assert summary['harvest_time_s'] > 0.0 and summary['backscatter_time_s'] > 0.0
    for name in ('trajectory.png', 'schedule.png', 'energy.png', 'delivered_bits.png'):
        assert (out / name).stat().st_size > 10_000, name


def topic_count(bag, topic):
    """Messages recorded on ``topic``."""
    return read_info(bag).topics[topic].message_count


def test_replay_over_dds_to_another_process(recording, tmp_path):
    bag = recording['bag']
    out = tmp_path / 'listener.json'
    # the listener ends by itself once every energy sample and both plans are in (it is
    # not stopped after a fixed sleep); 120 s is only its deadline
    env = dict(os.environ, REPLAY_LISTENER_UNTIL='/ub1/energy_j:{},/ub1/plan:2'.format(
        len(ENERGY)))
    listener = subprocess.Popen(
        [sys.executable, str(HERE / 'replay_listener.py'), str(out), '120',
         '/ub1/energy_j=uavbc_interfaces/msg/Float64Stamped=reliable',
         '/ub1/plan=nav_msgs/msg/Path=latched',
         '/ub1/pose=geometry_msgs/msg/PoseStamped=best_effort',
         '/clock=rosgraph_msgs/msg/Clock=best_effort'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert listener.stdout.readline().strip() == 'ready'
        rate = 2.0
        replay = subprocess.run(
            [str(BIN / 'uavbc'), 'replay', str(bag), '--rate', str(rate), '--clock',
             '--topics', '/ub1/energy_j', '/ub1/plan', '/ub1/pose',
             '--wait-for-subscribers', '30', '--delay', '0.5'],
            capture_output=True, text=True, timeout=90, env=dict(os.environ))
        assert replay.returncode == 0, replay.stderr
        assert 'Traceback' not in replay.stderr
        assert 'replay: done' in replay.stderr
        listener.communicate(timeout=150)
    finally:
        if listener.poll() is None:
            listener.kill()
            listener.wait()
    data = json.loads(out.read_text())
    received = data['received']
    energy = [r for r in received if r[0] == '/ub1/energy_j']
    assert [r[2] for r in energy] == ENERGY  # all, in order
    plans = [r for r in received if r[0] == '/ub1/plan']
    assert [r[2] for r in plans] == [5, 5]
    # Timing, judged where it does not depend on machine load: the player's own pass span is
    # the bag span over the rate, plus at most the lateness it reports (a player that
    # ignored --rate would be a whole span off with no lateness).  On the receiving side
    # only the lower bound holds under load: nothing arrives before it was sent.
    every_ns = [s for t, _m, s, _r in iter_raw(bag, ['/ub1/energy_j', '/ub1/plan',
                                                     '/ub1/pose'])]
    pass_s = (max(every_ns) - read_info(bag).start_ns) * 1e-9 / rate   # due of the last
    done = re.search(r'last pass ([0-9.]+) s, at most ([0-9.]+) s behind', replay.stderr)
    assert done, replay.stderr
    span_s, late_s = float(done.group(1)), float(done.group(2))
    assert pass_s > 0.5
    assert pass_s - 1e-3 <= span_s <= pass_s + late_s + 1e-3
    bag_ns = [s for t, _m, s, _r in iter_raw(bag, ['/ub1/energy_j'])]
    expected_s = (bag_ns[-1] - bag_ns[0]) * 1e-9 / rate
    wall_s = energy[-1][1] - energy[0][1]
    assert 0.6 * expected_s - 0.1 <= wall_s
    # /clock carries the bag time (the simulated clock of the recording), never backwards.
    clock = [r[2] for r in received if r[0] == '/clock']
    info = read_info(bag)
    assert len(clock) > 5
    assert all(b >= a for a, b in zip(clock, clock[1:]))
    assert info.start_ns * 1e-9 - 1e-6 <= clock[0] and clock[-1] <= info.end_ns * 1e-9
    # Replayed with the recorded QoS: plan reliable + transient_local, pose best effort.
    assert data['offered']['/ub1/plan'] == [[1, 1]]
    assert data['offered']['/ub1/pose'] == [[2, 2]]
    assert data['offered']['/ub1/energy_j'] == [[1, 2]]


def test_recorder_closes_bag_on_sigterm(tmp_path):
    bag = tmp_path / 'idle_bag'
    proc = subprocess.Popen(
        [str(BIN / 'recorder'), '--ros-args', '-r', '__ns:=/ub9', '-p',
         'bag_dir:={}'.format(bag)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, env=dict(os.environ))
    try:
        line = proc.stdout.readline()
        assert 'recording 10 topics' in line, line
        proc.send_signal(signal.SIGTERM)
        rest, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, rest
    assert 'Traceback' not in rest
    meta = _metadata(bag)
    assert meta['message_count'] == 0 and meta['storage_identifier'] == 'mcap'
    info = read_info(bag, require_messages=False)
    assert info.message_count == 0 and info.custom_data['uavbc_ros.namespace'] == '/ub9'


def test_recorder_refuses_a_non_empty_bag_dir(tmp_path):
    bag = tmp_path / 'taken'
    bag.mkdir()
    (bag / 'keep.txt').write_text('do not overwrite')
    proc = subprocess.run([str(BIN / 'recorder'), '--ros-args', '-p', 'bag_dir:={}'.format(bag)],
                          capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'exists already' in lines[0] and str(bag) in lines[0]
    assert (bag / 'keep.txt').read_text() == 'do not overwrite'


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_replay_stops_cleanly_on_signal(recording, sig):
    proc = subprocess.Popen(
        [str(BIN / 'uavbc'), 'replay', str(recording['bag']), '--loop', '--clock',
         '--delay', '0'], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ))
    try:
        first = proc.stderr.readline()
        assert first.startswith('replay: '), first
        time.sleep(0.5)
        proc.send_signal(sig)
        _out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert 'Traceback' not in err
    assert 'replay: stopped' in err


def _recorder(namespace, bag, *params):
    cmd = [str(BIN / 'recorder'), '--ros-args', '-r', '__ns:=' + namespace,
           '-p', 'bag_dir:={}'.format(bag)]
    for param in params:
        cmd += ['-p', param]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))


def _committed_counts(bag, scratch):
    """Messages per topic recoverable from ``bag`` right now (repaired in a copy of it)."""
    from uavbc_ros.analysis.bag_repair import repair_bag
    shutil.rmtree(scratch, ignore_errors=True)
    try:
        shutil.copytree(bag, scratch)
        repair_bag(scratch)
        counts = {}
        for topic, _m, _s, _raw in iter_raw(scratch):
            counts[topic] = counts.get(topic, 0) + 1
        return counts
    except Exception:   # noqa: BLE001 - not written yet (empty file, no channel)
        return {}


def _committed_energy(bag, scratch):
    """Energy values recoverable from ``bag`` right now (repaired in a copy of it)."""
    from uavbc_ros.analysis.bag_repair import repair_bag
    shutil.rmtree(scratch, ignore_errors=True)
    try:
        shutil.copytree(bag, scratch)
        repair_bag(scratch)
        return [deserialize_message(raw, Float64Stamped).data for _t, _m, _s, raw
                in iter_raw(scratch, ['/ub7/energy_j'])]
    except Exception:   # noqa: BLE001 - not written yet (empty file, no channel)
        return []


def test_sigkill_of_the_recorder_then_bag_repair_loses_only_the_last_chunk(tmp_path):
    # Before chunked commits the whole recording sat in one in-memory chunk: a SIGKILL left
    # a 0-byte mcap.  Now everything committed survives: the test waits until the first
    # 200 messages are on disk (without closing the bag), publishes 50 more, SIGKILLs, and
    # `uavbc bag repair` must give back the first 200 and a gap-free prefix of the rest.
    bag = tmp_path / 'killed_bag'
    proc = _recorder('/ub7', bag)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('killed_publishers', namespace='/ub7', context=context)
    # a keep-all writer: no sample is dropped from its history before the recorder has it,
    # however long machine load stalls the recorder (a keep-last-10 writer needed an ack
    # wait every 5 samples, and each wait can take a heartbeat period of 3 s: 125 s)
    keep_all = stream_qos()
    keep_all.history = HistoryPolicy.KEEP_ALL
    energy = node.create_publisher(Float64Stamped, 'energy_j', keep_all)
    try:
        _wait_for(lambda: energy.get_subscription_count() > 0, 40.0, 'the recorder to match')
        # the first sample acknowledged before the rest: the recorder's reader has matched
        # this writer too (a sample sent before that is not delivered: volatile)
        energy.publish(cv.stamped_msg(0.0, 0.0))
        assert energy.wait_for_all_acked(Duration(seconds=10.0))
        for k in range(1, 200):
            energy.publish(cv.stamped_msg(float(k), 0.0))
            time.sleep(0.005)
        assert energy.wait_for_all_acked(Duration(seconds=30.0))
        scratch = tmp_path / 'scratch'
        _wait_for(lambda: len(_committed_energy(bag, scratch)) >= 200, 30.0,
                  'the recorder to commit 200 messages while recording')
        for k in range(200, 250):
            energy.publish(cv.stamped_msg(float(k), 0.0))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert proc.returncode == -signal.SIGKILL
    repair = subprocess.run([str(BIN / 'uavbc'), 'bag', 'repair', str(bag)],
                            capture_output=True, text=True, timeout=120, env=dict(os.environ))
    assert repair.returncode == 0, repair.stderr
    values = [deserialize_message(raw, Float64Stamped).data
              for _t, _m, _s, raw in iter_raw(bag, ['/ub7/energy_j'])]
    assert len(values) >= 200
    assert values == [float(k) for k in range(len(values))]
    from mcap.reader import make_reader
    with (bag / 'killed_bag.mcap').open('rb') as stream:
        reader = make_reader(stream)
        assert reader.get_summary().statistics.message_count == len(values)
        mcap_values = [deserialize_message(m.data, Float64Stamped).data
                       for _s, _c, m in reader.iter_messages()]
    assert mcap_values == values
    out = tmp_path / 'report'
    report = subprocess.run([str(BIN / 'uavbc'), 'report', str(bag), '--out', str(out),
                             '--no-plots'], capture_output=True, text=True, timeout=120,
                            env=dict(os.environ))
    assert report.returncode == 0, report.stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['energy_final_j'] == values[-1]
    assert summary['namespace'] == '/ub7'


@pytest.fixture
def tmpfs(tmp_path):
    """Mount real tmpfs file systems (``mount(size_kib, read_only)``); skipped if refused."""
    mounted = []

    def mount(name, size_kib, read_only=False):
        point = tmp_path / name
        point.mkdir()
        options = 'size={}k'.format(size_kib) + (',ro' if read_only else '')
        proc = subprocess.run(['mount', '-t', 'tmpfs', '-o', options, 'tmpfs', str(point)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            pytest.skip('cannot mount a tmpfs (needs root with CAP_SYS_ADMIN): '
                        + proc.stderr.strip())
        mounted.append(point)
        return point

    yield mount
    for point in reversed(mounted):
        subprocess.run(['umount', '-l', str(point)], check=False)


def test_recorder_on_a_full_disk_warns_and_closes_the_bag_with_what_fits(tmpfs):
    # A real ENOSPC: the bag is on a 256 KiB tmpfs, and 16 KiB command messages fill it.
    # Before: no warning during the flight, an ENOSPC traceback at exit, no metadata.yaml.
    disk = tmpfs('small', 256)
    bag = disk / 'bag'
    proc = _recorder('/ub8', bag)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('full_disk_publishers', namespace='/ub8', context=context)
    command = node.create_publisher(Float64MultiArray, 'backscatter/command', stream_qos())
    warnings = []
    node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC,
                             lambda msg: warnings.extend(msg.status), diagnostics_qos())
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    payload = np.arange(2000, dtype=float)
    sent = 0
    try:
        _wait_for(lambda: command.get_subscription_count() > 0, 40.0, 'the recorder to match')
        command.publish(Float64MultiArray(data=list(payload)))   # acknowledged first, as in
        sent = 1                                                  # the SIGKILL test
        assert command.wait_for_all_acked(Duration(seconds=10.0))
        mcap = bag / 'bag.mcap'
        while not warnings and sent < 200:
            size = mcap.stat().st_size if mcap.exists() else 0
            for _ in range(3):
                command.publish(Float64MultiArray(data=list(payload + sent)))
                sent += 1
            # wait for the commit of these messages (or for the failure's warning)
            deadline = time.monotonic() + 20.0
            while (not warnings and time.monotonic() < deadline
                   and (mcap.stat().st_size if mcap.exists() else 0) == size):
                executor.spin_once(timeout_sec=0.05)
        _wait_for(lambda: executor.spin_once(timeout_sec=0.05) or warnings, 20.0,
                  'the recorder WARN on diagnostics')
        proc.send_signal(signal.SIGINT)
        _out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    (status,) = warnings[:1]
    assert status.level == DiagnosticStatus.WARN and status.name == '/ub8/recorder'
    assert 'No space left on device' in status.message and 'recording stopped' in status.message
    assert proc.returncode == 0, err
    assert 'Traceback' not in err
    assert 'No space left on device' in err
    # the bag is closed (no repair needed) and holds a gap-free prefix of what was sent
    meta = _metadata(bag)
    rows = [deserialize_message(raw, Float64MultiArray).data
            for _t, _m, _s, raw in iter_raw(bag, ['/ub8/backscatter/command'])]
    assert 0 < len(rows) < sent
    assert meta['message_count'] == len(rows)
    for k, row in enumerate(rows):
        np.testing.assert_array_equal(row, payload + k)
    kept = int(status.values[[kv.key for kv in status.values].index('recorded_messages')].value)
    assert kept == len(rows)
    from mcap.reader import make_reader
    with (bag / 'bag.mcap').open('rb') as stream:
        assert make_reader(stream).get_summary().statistics.message_count == len(rows)


@pytest.mark.parametrize('existing', [False, True], ids=['new_dir', 'empty_dir'])
def test_recorder_in_a_read_only_directory_exits_2_with_one_line(tmpfs, existing):
    # As root, chmod does not make a directory read-only: a read-only mount does.
    read_only = tmpfs('ro', 16, read_only=True)
    bag = read_only / 'bag'
    if existing:   # an empty bag_dir on a read-only file system (its rmdir fails)
        subprocess.run(['mount', '-o', 'remount,rw', str(read_only)], check=True)
        bag.mkdir()
        subprocess.run(['mount', '-o', 'remount,ro', str(read_only)], check=True)
    proc = subprocess.run([str(BIN / 'recorder'), '--ros-args', '-p', 'bag_dir:={}'.format(bag)],
                          capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith('recorder: cannot create bag {}'.format(bag))
    assert 'Read-only file system' in lines[0]
