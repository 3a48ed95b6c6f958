"""Bad bags: ``uavbc report`` and ``uavbc replay`` print one line and exit 2, no traceback.

Cases: missing path, a directory that is not a bag, a file that is not a bag, a truncated
storage file, corrupt chunk data, a missing storage file, broken metadata.yaml, an empty
bag, a bag with an unknown message type only, a mission topic with the wrong type, and an
unknown ``--topics`` name.  Hostile bags (each printed a traceback before): a string
length beyond the message, a sequence length of 2^31 - 1, CDR encapsulation 7,
``message_count: many``, zstd claimed on a plain file, a stored configuration that is not
a mapping, and replay options that are not finite.  The bags are written with rosbags (no
ROS runtime needed).
"""

import json
import os
from pathlib import Path
import shutil
import struct
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from synthetic_bag import write_mission_bag

from uavbc_ros.cli import main as uavbc_main


@pytest.fixture(scope='module')
def good_bag(tmp_path_factory):
    """Write a valid mission bag to damage."""
    bag = tmp_path_factory.mktemp('good') / 'bag'
    write_mission_bag(bag)
    return bag


def _copy(good_bag: Path, dst: Path) -> Path:
    shutil.copytree(good_bag, dst)
    return dst


def _truncated(good_bag, tmp):
    bag = _copy(good_bag, tmp / 'truncated')
    mcap = bag / 'bag.mcap'
    size = mcap.stat().st_size
    with mcap.open('r+b') as stream:
        stream.truncate(size // 2)
    return bag, 'cannot read bag'


def _corrupt_chunk(good_bag, tmp):
    bag = _copy(good_bag, tmp / 'corrupt')
    with (bag / 'bag.mcap').open('r+b') as stream:
        stream.seek(200)
        stream.write(bytes(range(256)) * 8)
    return bag, 'bag'


def _missing_storage(good_bag, tmp):
    bag = _copy(good_bag, tmp / 'nostorage')
    (bag / 'bag.mcap').unlink()
    return bag, 'missing'


def _broken_metadata(good_bag, tmp):
    bag = _copy(good_bag, tmp / 'badyaml')
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
    return bag, 'cannot read bag'


def _missing(_good, tmp):
    return tmp / 'no_such_bag', 'does not exist'


def _not_a_bag_dir(_good, tmp):
    path = tmp / 'plain_dir'
    path.mkdir()
    (path / 'notes.txt').write_text('hello')
    return path, 'not a rosbag2 bag'


def _not_a_bag_file(_good, tmp):
    path = tmp / 'notes.txt'
    path.write_text('hello')
    return path, 'not a rosbag2 bag'


def _empty(_good, tmp):
    path = tmp / 'empty'
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection('/ub1/energy_j', 'std_msgs/msg/Float64', typestore=ts)
    return path, 'no messages'


def _unknown_type(_good, tmp):
    path = tmp / 'unknown_type'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/gizmo', 'gizmo_msgs/msg/Widget', msgdef='int32 x\n',
                                     rihs01='RIHS01_' + '0' * 64)
        writer.write(conn, 1_000, b'\x00\x01\x00\x00\x07\x00\x00\x00')
    return path, 'gizmo'


def _wrong_mission_type(_good, tmp):
    path = tmp / 'wrong_type'
    ts = get_typestore(Stores.ROS2_JAZZY)
    string = ts.types['std_msgs/msg/String']
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/ub1/plan', 'std_msgs/msg/String', typestore=ts)
        writer.write(conn, 1_000, ts.serialize_cdr(string(data='x'), 'std_msgs/msg/String'))
    return path, 'nav_msgs/msg/Path'


CDR_LE = b'\x00\x01\x00\x00'     # CDR little-endian encapsulation header


def _raw_bag(path: Path, topic: str, msgtype: str, raw: bytes) -> Path:
    """One message of hand-made serialized bytes (rosbags' writer does not check them)."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topic, msgtype, typestore=ts)
        writer.write(conn, 1_000, raw)
    return path


def _string_length(_good, tmp):
    # plan header: stamp (8 bytes), then frame_id with a length of 2^31 - 1 and 4 bytes
    raw = CDR_LE + struct.pack('<iII', 1, 0, 0x7FFFFFFF) + b'map\x00'
    return _raw_bag(tmp / 'strlen', '/ub1/plan', 'nav_msgs/msg/Path', raw), \
        'Invalid string length 2147483647'


def _sequence_length(_good, tmp):
    # plan: frame_id 'map', then a pose sequence of 2^31 - 1 elements and no data
    raw = CDR_LE + struct.pack('<iII', 1, 0, 4) + b'map\x00' + struct.pack('<I', 0x7FFFFFFF)
    return _raw_bag(tmp / 'seqlen', '/ub1/plan', 'nav_msgs/msg/Path', raw), \
        'Invalid sequence length 2147483647'


def _encapsulation_7(_good, tmp):
    raw = b'\x00\x07\x00\x00' + struct.pack('<d', 1.0)
    return _raw_bag(tmp / 'encap7', '/ub1/energy_j', 'std_msgs/msg/Float64', raw), \
        'unsupported CDR encapsulation'


def _edit_metadata(good_bag, dst, old, new):
    bag = _copy(good_bag, dst)
    meta = bag / 'metadata.yaml'
    text = meta.read_text()
    assert old in text
    meta.write_text(text.replace(old, new, 1))
    return bag


def _message_count_many(good_bag, tmp):
    bag = _copy(good_bag, tmp / 'many')
    meta = bag / 'metadata.yaml'
    lines = meta.read_text().splitlines()
    first = next(i for i, line in enumerate(lines) if line.strip().startswith('- message_count'))
    lines[first] = lines[first].split(':')[0] + ': many'
    meta.write_text('\n'.join(lines) + '\n')
    return bag, "= 'many', expected an integer >= 0"


def _zstd_claimed(good_bag, tmp):
    bag = _edit_metadata(good_bag, tmp / 'zstd', "compression_format: ''",
                         'compression_format: zstd')
    meta = bag / 'metadata.yaml'
    meta.write_text(meta.read_text().replace("compression_mode: ''", 'compression_mode: FILE'))
    return bag, 'Zstandard'


def _config_not_a_mapping(_good, tmp):
    path = tmp / 'config_list'
    write_mission_bag(path, hostile={'config_text': '[1, 2]'})
    return path, 'the stored configuration (custom_data uavbc_ros.config) must be a mapping'


def _config_out_of_range(_good, tmp):
    path = tmp / 'config_range'
    write_mission_bag(path, hostile={'config_text': '{"scenario.altitude_m": -1}'})
    return path, 'scenario.altitude_m must be a finite number > 0'


def _oversized_metadata(good_bag, tmp):
    bag = _copy(good_bag, tmp / 'bigmeta')
    with (bag / 'metadata.yaml').open('a') as stream:
        stream.truncate(17 * 1024 * 1024)
    return bag, 'metadata.yaml has 17825792 bytes'


REPORT_CASES = [_missing, _not_a_bag_dir, _not_a_bag_file, _truncated, _corrupt_chunk,
                _missing_storage, _broken_metadata, _empty, _unknown_type,
                _wrong_mission_type, _string_length, _sequence_length, _encapsulation_7,
                _message_count_many, _zstd_claimed, _config_not_a_mapping,
                _config_out_of_range, _oversized_metadata]
REPLAY_CASES = [_missing, _not_a_bag_dir, _truncated, _corrupt_chunk, _broken_metadata,
                _empty, _unknown_type, _string_length, _sequence_length, _encapsulation_7,
                _message_count_many, _zstd_claimed, _oversized_metadata]


def _assert_one_line(capsys, needle):
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert 'Traceback' not in captured.err
    assert needle in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize('case', REPORT_CASES, ids=lambda c: c.__name__.strip('_'))
def test_report_rejects_bad_bag(case, good_bag, tmp_path, capsys):
    path, needle = case(good_bag, tmp_path)
    assert uavbc_main(['report', str(path), '--out', str(tmp_path / 'out')]) == 2
    line = _assert_one_line(capsys, needle)
    assert line.startswith('uavbc report: ')
    assert not (tmp_path / 'out' / 'summary.json').exists()


@pytest.mark.parametrize('case', REPLAY_CASES, ids=lambda c: c.__name__.strip('_'))
def test_replay_rejects_bad_bag(case, good_bag, tmp_path, capsys):
    path, needle = case(good_bag, tmp_path)
    assert uavbc_main(['replay', str(path), '--delay', '0']) == 2
    line = _assert_one_line(capsys, needle if case is not _unknown_type else 'not installed')
    assert line.startswith('uavbc replay: ')


def test_replay_rejects_unknown_topic_and_bad_rate(good_bag, capsys):
    assert uavbc_main(['replay', str(good_bag), '--topics', '/ub1/nope']) == 2
    _assert_one_line(capsys, '/ub1/nope')
    assert uavbc_main(['replay', str(good_bag), '--rate', '0']) == 2
    _assert_one_line(capsys, '--rate')


@pytest.mark.parametrize('option, value', [('--delay', 'nan'), ('--delay', 'inf'),
                                           ('--delay', '-1'), ('--rate', 'nan'),
                                           ('--rate', 'inf'), ('--clock-hz', 'nan'),
                                           ('--wait-for-subscribers', 'inf')])
def test_replay_rejects_non_finite_options(option, value, good_bag, capsys):
    """``--delay nan`` was a ValueError traceback from time.sleep; inf would wait forever."""
    assert uavbc_main(['replay', str(good_bag), option + '=' + value]) == 2
    line = _assert_one_line(capsys, option + ' must be a finite number')
    assert line.startswith('uavbc replay: ')


@pytest.mark.slow
def test_report_skips_values_out_of_range_with_one_warning_per_topic(tmp_path, capsys):
    """Values out of range are skipped with one warning per topic, the rest is reported.

    Plan positions of 1e300 (an OverflowError traceback), tau of -5 and 7, slot_s of
    -1e308, eta of 1.5.
    """
    cases = {
        'huge_plan': ({'plan_b': np.full((5, 3), 1e300)},
                      '1 message on /ub1/plan skipped', 'plan positions must be within'),
        'bad_tau': ({'tau_b': [-5.0, 7.0, 0.5, 0.5, 0.5]},
                    '2 messages on /ub1/schedule skipped', 'tau outside [0, 1]'),
        'bad_slot': ({'slot_s_b': -1e308},
                     '2 messages on /ub1/schedule skipped', 'slot_s = -1e+308 s is outside'),
        'bad_eta': ({'eta_b': [0.5, 0.5, 1.5, 0.4, 0.3]},
                    '2 messages on /ub1/schedule skipped', 'eta outside [0, 1)'),
    }
    for name, (hostile, *fragments) in cases.items():
        bag = tmp_path / name
        write_mission_bag(bag, hostile=hostile)
        out = tmp_path / (name + '_out')
        assert uavbc_main(['report', str(bag), '--out', str(out), '--no-plots']) == 0, name
        captured = capsys.readouterr()
        assert captured.err == '', captured.err      # no RuntimeWarning text, no traceback
        summary = json.loads((out / 'summary.json').read_text())
        assert len(summary['warnings']) == 1, summary['warnings']
        for fragment in fragments:
            assert fragment in summary['warnings'][0]
            assert fragment in captured.out
        # the first, valid plan and schedule are what is reported
        assert summary['plan_ids'] == ([0, 1] if name == 'huge_plan' else [0])
        for key in ('planned_bits', 'planned_harvest_time_s', 'deviation_max_m'):
            assert summary[key] is None or np.isfinite(summary[key]), key


def test_report_names_missing_mission_topics(tmp_path, capsys):
    """A bag with only /pose: exit 0, and a warning naming every topic the rows need."""
    path = tmp_path / 'pose_only'
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = ts.types
    msg = types['geometry_msgs/msg/PoseStamped'](
        header=types['std_msgs/msg/Header'](stamp=types['builtin_interfaces/msg/Time'](
            sec=1, nanosec=0), frame_id='map'),
        pose=types['geometry_msgs/msg/Pose'](
            position=types['geometry_msgs/msg/Point'](x=1.0, y=2.0, z=10.0),
            orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)))
    _raw_bag(path, '/pose', 'geometry_msgs/msg/PoseStamped',
             ts.serialize_cdr(msg, 'geometry_msgs/msg/PoseStamped'))
    out = tmp_path / 'out'
    assert uavbc_main(['report', str(path), '--out', str(out), '--no-plots']) == 0
    captured = capsys.readouterr()
    summary = json.loads((out / 'summary.json').read_text())
    assert len(summary['warnings']) == 1
    warning = summary['warnings'][0]
    assert 'no messages on the mission topics plan, schedule, energy_j, delivered_bits, ' \
        'backscatter/command, diagnostics' in warning
    assert str(path) in warning and 'pose,' not in warning
    assert 'warning: ' + warning in captured.out


@pytest.mark.slow
def test_bad_bag_from_the_shell_has_no_traceback(good_bag, tmp_path):
    bag, _needle = _truncated(good_bag, tmp_path)
    uavbc = str(Path(sys.executable).parent / 'uavbc')
    for argv in ([uavbc, 'report', str(bag), '--out', str(tmp_path / 'o')],
                 [uavbc, 'replay', str(bag)]):
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=120,
                              env=dict(os.environ))
        assert proc.returncode == 2
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert 'Traceback' not in proc.stderr
