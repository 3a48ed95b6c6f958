"""Bad input through the command line: ``uavbc plan`` and ``uavbc mission`` (docs/reliability.md).

Every bad configuration fixture of ``test/fixtures/bad_config`` (the ones test_config.py
checks at the config layer) and a list of bad ``--set`` options go through the real command
line: exit status 2, exactly one line on stderr naming the key or file and what is allowed
(the fixture's ``# expect:`` fragments), nothing on stdout, and no traceback.  ``uavbc
plan`` and ``uavbc mission`` run in-process through :func:`uavbc_ros.cli.main` (fast); a few
cases run as subprocesses of the installed ``uavbc`` to prove that no traceback escapes.
Geometry that cannot be flown in time and demand that cannot be met exit 3 with
"infeasible" and the best achievable value.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest
from uavbc_ros.cli import main
from uavbc_ros.core import slot_ipm

BIN = Path(sys.executable).parent
BAD_CONFIG_DIR = Path(__file__).resolve().parent / 'fixtures' / 'bad_config'
BAD_CONFIGS = sorted(BAD_CONFIG_DIR.glob('*.yaml'))
SHORT = ['--set', 'scenario.duration_s=20']

#: (--set option, fragments the one-line message must contain).
BAD_SETS = [
    ('scenario.altitdue_m=10', ["unknown configuration key 'scenario.altitdue_m'"]),
    ('nope.x=1', ["unknown configuration key 'nope.x'", 'known sections']),
    ('scenario.altitude_m', ['--set expects KEY=VALUE']),
    ('scenario.altitude_m=abc', ['scenario.altitude_m must be a finite number > 0', "'abc'"]),
    ('scenario.altitude_m=nan', ['scenario.altitude_m must be a finite number', 'nan']),
    ('radio.source_power_w=inf', ['radio.source_power_w must be a finite number']),
    ('radio.source_power_w=-inf', ['radio.source_power_w must be a finite number']),
    ('radio.source_power_w=0', ['radio.source_power_w must be a finite number > 0']),
    ('scenario.altitude_m=-3', ['scenario.altitude_m must be a finite number > 0']),
    ('scenario.slot_s=0', ['scenario.slot_s must be a finite number > 0']),
    ('scenario.duration_s=-10', ['scenario.duration_s must be a finite number > 0']),
    ('scenario.max_speed_mps=0', ['scenario.max_speed_mps must be a finite number > 0']),
    ('backscatter.circuit_power_w=-1e-6', ['backscatter.circuit_power_w must be']),
    ('backscatter.eta_max=0', ['backscatter.eta_max must be a finite number > 0 and < 1']),
    ('backscatter.eta_max=1', ['backscatter.eta_max must be a finite number > 0 and < 1']),
    ('backscatter.eta_max=1.5', ['backscatter.eta_max must be']),
    ('cache.sigma=-0.1', ['cache.sigma must be a finite number >= 0 and <= 1']),
    ('cache.sigma=1.01', ['cache.sigma must be a finite number >= 0 and <= 1']),
    ('harvest.model=cubic', ['harvest.model must be one of', 'linear']),
    ('channel.fading=nakagami', ['channel.fading must be one of']),
    ('scenario.duration_s=10.3', ['whole number']),
    ('solver.max_iterations=2.5', ['solver.max_iterations must be']),
    ('scenario.start_xy_m=1', ['scenario.start_xy_m']),
    ('scenario.source_xy_m=[1e155,0]', ['scenario.source_xy_m must be a list [x, y] of two '
                                        'finite numbers, each >= -1e+06 and <= 1e+06']),
    ('scenario.end_xy_m=[0,-1e7]', ['scenario.end_xy_m must be', '<= 1e+06']),
]


def expected_fragments(path: Path) -> list:
    """Fragments listed in the ``# expect:`` lines of a fixture."""
    return [line[len('# expect: '):] for line in path.read_text().splitlines()
            if line.startswith('# expect: ')]


def check_one_line(code, out, err, fragments, status=2):
    """Exit status ``status``, one stderr line with every fragment, no traceback."""
    assert code == status, (code, out, err)
    assert 'Traceback' not in out + err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for fragment in fragments:
        assert fragment in lines[0], '{!r} not in {!r}'.format(fragment, lines[0])


def test_fixtures_exist():
    """The bad-config fixture set is there (test_config.py checks it has 49 cases)."""
    assert len(BAD_CONFIGS) >= 40


@pytest.mark.parametrize('command', ['plan', 'mission'])
@pytest.mark.parametrize('path', BAD_CONFIGS, ids=[p.stem for p in BAD_CONFIGS])
def test_bad_config_file_exits_2_with_one_line(path, command, capsys):
    """Each fixture: exit 2, one line naming the key/file and the allowed values."""
    code = main([command, '--config', str(path)])
    captured = capsys.readouterr()
    check_one_line(code, captured.out, captured.err, expected_fragments(path))
    assert captured.out == ''


@pytest.mark.parametrize('command', ['plan', 'mission'])
@pytest.mark.parametrize('option, fragments', BAD_SETS, ids=[s for s, _ in BAD_SETS])
def test_bad_set_option_exits_2_with_one_line(option, fragments, command, capsys):
    """Each bad ``--set``: exit 2, one line naming the key and what is allowed."""
    code = main([command, '--set', option])
    captured = capsys.readouterr()
    check_one_line(code, captured.out, captured.err, fragments)


@pytest.mark.parametrize('command', ['plan', 'mission'])
def test_missing_and_unreadable_config_file(command, tmp_path, capsys):
    """A missing file, a directory and an undecodable file are named in the message."""
    missing = tmp_path / 'missing.yaml'
    code = main([command, '--config', str(missing)])
    captured = capsys.readouterr()
    check_one_line(code, captured.out, captured.err, [str(missing), 'does not exist'])
    code = main([command, '--config', str(tmp_path)])
    captured = capsys.readouterr()
    check_one_line(code, captured.out, captured.err, [str(tmp_path)])
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'\xff\xfe\x00scenario: {')
    code = main([command, '--config', str(binary)])
    captured = capsys.readouterr()
    check_one_line(code, captured.out, captured.err, ['binary.yaml'])


@pytest.mark.parametrize('command', ['plan', 'mission'])
@pytest.mark.parametrize('device', ['/dev/zero', '/dev/urandom'])
def test_device_as_config_file_exits_2_at_once(command, device, capsys):
    """``--config /dev/zero`` (read 7.5 GB) and ``/dev/urandom`` (hung): refused unread."""
    code = main([command, '--config', device])
    captured = capsys.readouterr()
    check_one_line(code, captured.out, captured.err, [device, 'not a regular file'])


@pytest.mark.parametrize('command', ['plan', 'mission'])
def test_oversized_config_file_exits_2(command, tmp_path, capsys):
    """A 50 MB YAML file (not parsed in 300 s) is refused from its size."""
    big = tmp_path / 'big.yaml'
    with big.open('w') as stream:
        stream.write('scenario:\n')
        stream.truncate(50 * 1024 * 1024)
    code = main([command, '--config', str(big)])
    captured = capsys.readouterr()
    check_one_line(code, captured.out, captured.err, [str(big), '52428800 bytes',
                                                      'at most 65536'])


def test_python_object_tags_are_not_executed(tmp_path, capsys):
    """YAML is read with safe_load: a !!python tag is an error, never code run."""
    marker = tmp_path / 'executed'
    evil = tmp_path / 'evil.yaml'
    evil.write_text('scenario: !!python/object/apply:os.system ["touch {}"]\n'.format(marker))
    code = main(['plan', '--config', str(evil)])
    captured = capsys.readouterr()
    check_one_line(code, captured.out, captured.err, ['evil.yaml'])
    assert not marker.exists()


@pytest.mark.parametrize('args, fragments', [
    (['plan', '--config', str(BAD_CONFIG_DIR / 'broken_yaml.yaml')], ['not valid YAML']),
    (['plan', '--set', 'backscatter.eta_max=1.5'], ['backscatter.eta_max must be']),
    (['mission', '--config', str(BAD_CONFIG_DIR / 'unknown_harvest_model.yaml')],
     ['harvest.model must be one of']),
    (['mission', '--set', 'cache.sigma=nan'], ['cache.sigma must be']),
])
def test_installed_uavbc_prints_no_traceback(args, fragments):
    """The console script itself: exit 2, one stderr line, no traceback."""
    done = subprocess.run([str(BIN / 'uavbc'), *args], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ))
    check_one_line(done.returncode, done.stdout, done.stderr, fragments)


@pytest.mark.parametrize('sets, fragments', [
    (['scenario.max_speed_mps=0.1'], ['infeasible', 'end point', 'needs >= 1 m/s',
                                      'best achievable delivery is 0 bit']),
    (['cache.demand_bits=5e7'], ['infeasible', 'demand S = 5e+07 bit cannot be met',
                                 'best achievable delivery is']),
])
def test_infeasible_problem_exits_3_with_best_value(sets, fragments, capsys):
    """Unflyable geometry or unmeetable demand: exit 3, 'infeasible' and the best value."""
    args = ['plan', *SHORT]
    for item in sets:
        args += ['--set', item]
    code = main(args)
    captured = capsys.readouterr()
    check_one_line(code, '', captured.err, fragments, status=3)
    assert 'VIOLATED' in captured.out


# --- output paths are checked before any work (a mission is not flown for nothing) --------

@pytest.mark.parametrize('make, fragments', [
    (lambda tmp: tmp, ['is a directory']),
    (lambda tmp: tmp / 'nodir' / 'out.json', ['does not exist']),
    (lambda tmp: tmp / 'afile' / 'out.json', ['is not a directory']),
], ids=['directory', 'missing_parent', 'file_parent'])
@pytest.mark.parametrize('command, option', [('plan', '--out'),
                                             ('mission', '--summary-json')])
def test_bad_output_file_exits_2_before_any_work(command, option, make, fragments, tmp_path,
                                                 capsys):
    """An output file that cannot be written: exit 2 before planning or flying.

    Before the check, ``uavbc mission --summary-json DIR`` flew the whole mission and lost
    the summary to an IsADirectoryError traceback.
    """
    (tmp_path / 'afile').write_text('x')
    path = make(tmp_path)
    code = main([command, *SHORT, option, str(path)])
    captured = capsys.readouterr()
    check_one_line(code, captured.out, captured.err, [option, str(path), *fragments])
    assert captured.out == ''       # nothing was planned or flown


@pytest.mark.parametrize('command, option', [('mission', '--bag'), ('report', '--out')])
def test_bad_output_directory_exits_2_before_any_work(command, option, tmp_path, capsys):
    """An output directory that is a file, or below one: exit 2, nothing read or flown."""
    afile = tmp_path / 'afile'
    afile.write_text('x')
    head = [command, *SHORT] if command == 'mission' else [command, str(tmp_path / 'nobag')]
    for path, fragment in ((afile, 'exists and is not a directory'),
                           (afile / 'sub', 'is not a directory')):
        code = main([*head, option, str(path)])
        captured = capsys.readouterr()
        check_one_line(code, captured.out, captured.err, [option, str(path), fragment])
        assert captured.out == ''


@pytest.mark.skipif(os.geteuid() == 0, reason='root may write into a read-only-mode '
                    'directory, so the check cannot be observed as root')
def test_unwritable_output_directory_exits_2(tmp_path, capsys):
    """A directory without write permission is refused for every output option."""
    locked = tmp_path / 'locked'
    locked.mkdir()
    locked.chmod(0o500)
    try:
        for argv, option in ((['plan', *SHORT, '--out', str(locked / 'p.json')], '--out'),
                             (['mission', *SHORT, '--summary-json', str(locked / 's.json')],
                              '--summary-json'),
                             (['report', str(tmp_path), '--out', str(locked / 'r')], '--out')):
            code = main(argv)
            captured = capsys.readouterr()
            check_one_line(code, captured.out, captured.err, [option, 'not writable'])
    finally:
        locked.chmod(0o700)


@pytest.mark.skipif(not slot_ipm.available(), reason=(
    'the compiled solver uavbc_ros/core/_slot_ipm is not built (run python setup.py '
    'build_ext --inplace, or pip install -e . with a C compiler): the overflow is in the '
    "compiled joint step's data, Clarabel's path raises no warning"))
def test_solver_warnings_are_one_line_each_and_in_the_json(tmp_path, capsys):
    """The RuntimeWarnings of a solve are one stdout line each and the JSON ``warnings``.

    ``radio.ref_gain_db=-200`` overflows the joint step's matrices (the problem is then
    infeasible, exit 3); before, four lines of warning text and source went to stderr
    beside the one ``infeasible`` line.
    """
    out = tmp_path / 'plan.json'
    code = main(['plan', '--set', 'scenario.duration_s=10', '--set', 'radio.ref_gain_db=-200',
                 '--out', str(out)])
    captured = capsys.readouterr()
    check_one_line(code, captured.out, captured.err, ['infeasible'], status=3)
    data = json.loads(out.read_text())
    assert data['warnings'], data.get('warnings')
    for line in data['warnings']:
        assert line.startswith('RuntimeWarning: overflow encountered') and '\n' not in line
        assert '  warning         ' + line in captured.out


def test_collected_warnings_records_other_threads_and_counts_repeats():
    """The helper records warnings of solver threads too and merges repeats into one line."""
    import threading
    import warnings

    from uavbc_ros.commands.common import collected_warnings

    def warn():
        warnings.warn('Solution may be inaccurate.\nTry another solver.', UserWarning)
    with collected_warnings() as log:
        workers = [threading.Thread(target=warn) for _ in range(3)]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
    assert len(log) == 1, log
    assert log[0].startswith('UserWarning: Solution may be inaccurate. (test_reliability_cli')
    assert log[0].endswith(', 3 times)')
