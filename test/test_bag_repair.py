"""The chunked bag writer and ``uavbc bag repair``, on real files (no ROS runtime).

The bags are checked with two independent readers: rosbags' rosbag2 reader (through
:mod:`uavbc_ros.analysis.bag`) and Foxglove's reference ``mcap`` library.  The full-disk
case writes into a real tmpfs of 64 KiB (mounted here; the test is skipped, with the mount
error, where mounting is not permitted).
"""

import os
from pathlib import Path
import random
import shutil
import subprocess
import sys

from mcap.reader import make_reader
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from uavbc_ros.analysis.bag import iter_raw, jazzy_typestore, read_info
from uavbc_ros.analysis.bag_repair import repair_bag, RepairError
from uavbc_ros.analysis.bag_writer import ChunkedWriter
from uavbc_ros.cli import main as uavbc_main
import yaml

F64 = 'std_msgs/msg/Float64'
STRING = 'std_msgs/msg/String'
TS = jazzy_typestore()
BIN = Path(sys.executable).parent


def _f64(value):
    return TS.serialize_cdr(TS.types[F64](data=float(value)), F64)


def _values(bag, topic='/ub1/energy_j'):
    return [TS.deserialize_cdr(raw, F64).data for t, _m, _s, raw in iter_raw(bag, [topic])]


def _mcap_messages(mcap_path):
    """(topic, log_time, data) of every message, and the summary, by the mcap library."""
    with open(mcap_path, 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        messages = [(c.topic, m.log_time, m.data) for _s, c, m in reader.iter_messages()]
    return messages, summary


def _metadata(bag):
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


@pytest.fixture
def small_tmpfs(tmp_path):
    """Mount a real 64 KiB tmpfs (ENOSPC when full); skip where mounting is not permitted."""
    mount_point = tmp_path / 'small_fs'
    mount_point.mkdir()
    proc = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=64k', 'tmpfs',
                           str(mount_point)], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip('cannot mount a 64 KiB tmpfs for a real ENOSPC (needs root with '
                    'CAP_SYS_ADMIN): ' + proc.stderr.strip())
    try:
        yield mount_point
    finally:
        subprocess.run(['umount', '-l', str(mount_point)], check=False)


def _killed_recording(tmp_path, n_messages=120, commit_every=10):
    """Write with ChunkedWriter, never close (as after a SIGKILL); return the commit log."""
    bag = tmp_path / 'killed'
    writer = ChunkedWriter(bag)
    writer.set_custom_data('uavbc_ros.namespace', '/ub1')
    writer.open()
    energy = writer.add_connection('/ub1/energy_j', F64, typestore=TS)
    text = writer.add_connection('/ub1/note', STRING, typestore=TS)
    commits = [(writer.storage.bio.committed, 0)]   # (file size, messages committed)
    for k in range(n_messages):
        writer.write(energy, 1_000_000_000 + k * 10_000_000, _f64(k))
        if k % 7 == 0:
            writer.write(text, 1_000_000_000 + k * 10_000_000 + 1,
                         TS.serialize_cdr(TS.types[STRING](data='x' * k), STRING))
        if k % commit_every == commit_every - 1:
            writer.commit()
            commits.append((writer.storage.bio.committed, k + 1))
    # the last messages stay in the open chunk: lost, as in a SIGKILL
    writer.write(energy, 9_000_000_000, _f64(-1))
    return bag, commits


@pytest.mark.slow
def test_writer_commits_complete_chunks_that_repair_recovers_at_any_cut(tmp_path):
    bag, commits = _killed_recording(tmp_path)
    mcap = bag / 'killed.mcap'
    full = mcap.read_bytes()
    assert len(full) == commits[-1][0]        # nothing but committed chunks on disk
    # rosbags' reader refuses the file as it is (no summary, no footer)
    with pytest.raises(Exception):
        read_info(bag)
    rng = random.Random(20)
    cuts = sorted({size for size, _n in commits[1:]}
                  | {rng.randrange(commits[1][0], len(full)) for _ in range(12)})
    for cut in cuts:
        copy = tmp_path / 'cut_{}'.format(cut) / 'killed'
        shutil.copytree(bag, copy)
        with open(copy / 'killed.mcap', 'r+b') as stream:
            stream.truncate(cut)
        report = repair_bag(copy)
        expected = max(n for size, n in commits if size <= cut)
        # every message of every complete chunk, in order, and nothing else
        assert _values(copy) == [float(k) for k in range(expected)], cut
        assert report.topic_counts['/ub1/energy_j'] == expected
        assert report.dropped_tail_bytes == cut - max(s for s, _n in commits if s <= cut)
        info = read_info(copy)
        meta = _metadata(copy)
        assert meta['message_count'] == info.message_count == report.message_count
        assert info.custom_data == {'uavbc_ros.namespace': '/ub1'}
        assert info.topics['/ub1/energy_j'].type_hash == TS.hash_rihs01(F64)
        messages, summary = _mcap_messages(copy / 'killed.mcap')
        assert summary.statistics.message_count == report.message_count
        energy = [TS.deserialize_cdr(d, F64).data for t, _l, d in messages
                  if t == '/ub1/energy_j']
        assert energy == [float(k) for k in range(expected)]
        notes = [d for t, _l, d in messages if t == '/ub1/note']
        assert len(notes) == len([k for k in range(expected) if k % 7 == 0])


def test_repair_of_a_closed_bag_keeps_every_message_and_its_time(tmp_path):
    bag = tmp_path / 'closed'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.set_custom_data('k', 'v')
        conn = writer.add_connection('/ub1/energy_j', F64, typestore=TS)
        text = writer.add_connection('/ub1/note', STRING, typestore=TS)
        for k in range(3000):      # about 3 MiB: rosbags closes a chunk at 1 MiB
            writer.write(conn, 5 + 3 * k, _f64(k * 0.5))
            note = TS.serialize_cdr(TS.types[STRING](data='y' * 1000), STRING)
            writer.write(text, 6 + 3 * k, note)
    with open(bag / 'closed.mcap', 'rb') as stream:
        assert len(make_reader(stream).get_summary().chunk_indexes) >= 3
    before = list(iter_raw(bag))
    report = repair_bag(bag)
    assert report.had_summary and report.dropped_tail_bytes == 0
    assert list(iter_raw(bag)) == before
    assert read_info(bag).custom_data == {'k': 'v'}
    assert not (bag / '.uavbc_repair').exists()


def test_writer_on_a_full_disk_closes_with_what_fits(small_tmpfs):
    bag = small_tmpfs / 'bag'
    writer = ChunkedWriter(bag)
    writer.open()
    conn = writer.add_connection('/ub1/energy_j', F64, typestore=TS)
    k = 0
    with pytest.raises(OSError) as failure:
        while True:
            writer.write(conn, 1000 + k, _f64(k))
            k += 1
            if k % 50 == 0:
                writer.commit()
    assert failure.value.errno == 28        # ENOSPC from the real tmpfs
    committed = writer.committed_count
    assert committed > 0 and committed % 50 == 0
    writer.close()                           # summary and metadata.yaml: what fits
    kept = committed - writer.dropped_on_close
    assert kept > 0
    assert _values(bag) == [float(i) for i in range(kept)]
    assert _metadata(bag)['message_count'] == kept
    messages, summary = _mcap_messages(bag / 'bag.mcap')
    assert len(messages) == summary.statistics.message_count == kept


def test_repair_cli_one_line_errors(tmp_path, capsys):
    assert uavbc_main(['bag', 'repair', str(tmp_path / 'nope')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ['uavbc bag repair: bag {} does not exist'.format(tmp_path / 'nope')]
    empty = tmp_path / 'empty'
    empty.mkdir()
    (empty / 'empty.mcap').write_bytes(b'')
    assert uavbc_main(['bag', 'repair', str(empty)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'nothing to recover' in err[0]
    junk = tmp_path / 'junk'
    junk.mkdir()
    (junk / 'junk.mcap').write_bytes(b'not an mcap file at all')
    assert uavbc_main(['bag', 'repair', str(junk)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'is not an MCAP file' in err[0]
    assert (junk / 'junk.mcap').read_bytes() == b'not an mcap file at all'
    with pytest.raises(RepairError):
        repair_bag(tmp_path)                 # a directory without storage


def test_repair_from_the_shell_then_report(tmp_path):
    bag, commits = _killed_recording(tmp_path)
    proc = subprocess.run([str(BIN / 'uavbc'), 'bag', 'repair', str(bag)],
                          capture_output=True, text=True, timeout=120, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    assert 'repaired bag' in proc.stdout and 'Traceback' not in proc.stderr
    assert _values(bag) == [float(k) for k in range(commits[-1][1])]
