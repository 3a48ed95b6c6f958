"""``uavbc sweep``: SPEC parsing, invalid input, outputs, the resumable cache and dask."""

import csv
import json
import os
from pathlib import Path
import subprocess
import sys

from package_info import REPO_ROOT
import pytest

from uavbc_ros import cli
from uavbc_ros.commands.sweep import CSV_COLUMNS, parse_values, SpecError, sweep_grid
from uavbc_ros.core.config import load_config
from uavbc_ros.core.planning.planner import plan_mission, Planner

VENV_BIN = Path(sys.executable).parent
#: A small sweep: two altitudes, two schemes, 20 slots each.
BASE = ['--set', 'scenario.duration_s=10', '--scheme', 'proposed',
        '--scheme', 'fixed-trajectory']


def _uavbc(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(VENV_BIN / 'uavbc'), *args], capture_output=True, text=True,
                          cwd=REPO_ROOT, env=dict(os.environ, MPLBACKEND='Agg'), timeout=600)


def _rows(path: Path) -> list:
    with path.open() as stream:
        return list(csv.DictReader(stream))


# --- SPEC ----------------------------------------------------------------------------------
def test_range_spec_includes_stop_on_the_grid_and_rounds_to_decimal_steps():
    """start:stop:step: stop included when on the grid; 0.1 steps give 0.3, not 0.30000004."""
    assert parse_values('scenario.altitude_m', '8:12:2') == [8.0, 10.0, 12.0]
    assert parse_values('scenario.altitude_m', '8:11:2') == [8.0, 10.0]
    assert parse_values('cache.sigma', '0.1:0.5:0.1') == [0.1, 0.2, 0.3, 0.4, 0.5]
    assert parse_values('scenario.altitude_m', '12:8:-2') == [12.0, 10.0, 8.0]
    assert parse_values('solver.max_iterations', '10:30:10') == [10, 20, 30]


def test_comma_and_yaml_list_specs_are_typed_by_the_key():
    """Comma items are converted to the key's type; a YAML list carries list values."""
    assert parse_values('harvest.model', 'linear, nonlinear') == ['linear', 'nonlinear']
    assert parse_values('radio.source_power_w', '0.5,1,2,1') == [0.5, 1.0, 2.0]
    assert parse_values('solver.warm_start', 'true,false') == [True, False]
    pairs = parse_values('scenario.source_xy_m', '[[5, 0], [7, 1]]')
    assert pairs == [[5.0, 0.0], [7.0, 1.0]]


@pytest.mark.parametrize('key, spec, words', [
    ('radio.nope', '1,2', ['--key radio.nope', 'unknown configuration key']),
    ('nosection.x', '1', ['--key nosection.x', 'known sections']),
    ('scenario.altitude_m', '1:5:0', ['scenario.altitude_m', 'step must not be 0']),
    ('scenario.altitude_m', '5:1:1', ['scenario.altitude_m', 'range is empty']),
    ('scenario.altitude_m', '1:x:1', ['scenario.altitude_m', 'three numbers']),
    ('scenario.altitude_m', '1:5', ['scenario.altitude_m', 'start:stop:step']),
    ('scenario.altitude_m', '8,,10', ['scenario.altitude_m', 'empty item']),
    ('scenario.altitude_m', '8,-1', ['scenario.altitude_m', 'must be a finite number > 0']),
    ('harvest.model', 'linear,cubic', ['harvest.model', 'one of linear, nonlinear']),
    ('solver.max_iterations', '1:3:0.5', ['solver.max_iterations', 'integer']),
    ('scenario.altitude_m', '1:100000:1', ['scenario.altitude_m', 'at most 10000']),
    ('scenario.source_xy_m', '[1, 2', ['scenario.source_xy_m', 'YAML list']),
])
def test_invalid_spec_names_the_key_and_the_reason(key, spec, words):
    """Every invalid key or SPEC raises SpecError with one line naming it."""
    with pytest.raises(SpecError) as info:
        parse_values(key, spec)
    message = str(info.value)
    assert '\n' not in message
    for word in words:
        assert word in message, message


def test_keys_and_values_must_pair_up():
    """Unpaired --key/--values, no key, or a key given twice: SpecError."""
    with pytest.raises(SpecError, match='pairs'):
        sweep_grid(['scenario.altitude_m'], [])
    with pytest.raises(SpecError, match='at least one'):
        sweep_grid([], [])
    with pytest.raises(SpecError, match='given twice'):
        sweep_grid(['cache.sigma', 'cache.sigma'], ['0.1', '0.2'])


@pytest.mark.parametrize('args, words', [
    (['--key', 'radio.nope', '--values', '1'], ['radio.nope']),
    (['--key', 'scenario.altitude_m', '--values', '4:2:1'], ['altitude_m', '4:2:1']),
    (['--key', 'scenario.altitude_m'], ['--values']),
    (['--key', 'scenario.duration_s', '--values', '10.3'], ['duration_s=10.3', 'whole']),
    (['--key', 'cache.sigma', '--values', '0.5', '--jobs', '0'], ['--jobs']),
])
def test_cli_invalid_input_exits_2_with_one_line(args, words, tmp_path):
    """The command line: status 2, one stderr line naming the key or spec, no traceback."""
    proc = _uavbc('sweep', *args, '--out', str(tmp_path / 'out'), '--no-progress')
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('uavbc: error: '), proc.stderr
    for word in words:
        assert word in lines[0]
    assert not (tmp_path / 'out').exists()


# --- a whole sweep -------------------------------------------------------------------------
@pytest.mark.slow
def test_sweep_writes_csv_png_json_and_resumes_from_its_cache(tmp_path):
    """CSV rows equal plan_mission's numbers; a rerun plans nothing; new values only."""
    out = tmp_path / 'sweep'
    proc = _uavbc('sweep', '--key', 'scenario.altitude_m', '--values', '8,10', *BASE,
                  '--set', 'scenario.altitude_m=30', '--out', str(out), '--jobs', '2')
    assert proc.returncode == 0, proc.stderr
    assert '2 points x 2 schemes = 4 plans (4 computed, 0 cached)' in proc.stdout
    assert 'scenario.altitude_m is overridden' in proc.stderr
    assert 'sweep (0 cached): 100%' in proc.stderr and '4/4' in proc.stderr   # tqdm
    rows = _rows(out / 'sweep.csv')
    assert list(rows[0]) == ['scenario.altitude_m'] + list(CSV_COLUMNS)
    assert [(r['scenario.altitude_m'], r['scheme']) for r in rows] == [
        ('8.0', 'proposed'), ('8.0', 'fixed-trajectory'), ('10.0', 'proposed'),
        ('10.0', 'fixed-trajectory')]
    planner = Planner()
    for row in rows:
        cfg = load_config(overrides={'scenario.duration_s': 10.0,
                                     'scenario.altitude_m': float(row['scenario.altitude_m'])})
        result = plan_mission(cfg, row['scheme'], planner=planner)
        assert float(row['served_bits']) == result.served_bits
        assert float(row['delivered_bits']) == result.objective_bits
        assert row['status'] == result.status.value
        assert row['feasible'] == str(result.feasible)
    for ref, other in ((rows[0], rows[1]), (rows[2], rows[3])):
        assert ref['gain_percent'] == ''
        expected = 100.0 * (float(ref['served_bits']) / float(other['served_bits']) - 1.0)
        assert float(other['gain_percent']) == pytest.approx(expected, rel=1e-12)
    png = (out / 'sweep.png').read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 20000
    data = json.loads((out / 'sweep.json').read_text())
    assert data['schema_version'] == 1
    assert data['keys'] == [{'key': 'scenario.altitude_m', 'spec': '8,10', 'unit': 'm',
                             'values': [8.0, 10.0]}]
    assert data['schemes'] == ['proposed', 'fixed-trajectory']
    assert data['reference_scheme'] == 'proposed'
    assert data['base_config']['scenario']['altitude_m'] == 30.0      # the --set value
    assert [p['config']['scenario.altitude_m'] for p in data['points']] == [8, 8, 10, 10]
    assert all(p['config']['scenario.duration_s'] == 10.0 for p in data['points'])
    assert [p['served_bits'] for p in data['points']] == [float(r['served_bits'])
                                                          for r in rows]
    again = _uavbc('sweep', '--key', 'scenario.altitude_m', '--values', '8,10', *BASE,
                   '--out', str(out), '--no-progress')
    assert again.returncode == 0, again.stderr
    assert '(0 computed, 4 cached)' in again.stdout
    assert _rows(out / 'sweep.csv') == rows
    more = _uavbc('sweep', '--key', 'scenario.altitude_m', '--values', '8:12:2', *BASE,
                  '--out', str(out), '--no-progress')
    assert more.returncode == 0, more.stderr
    assert '3 points x 2 schemes = 6 plans (2 computed, 4 cached)' in more.stdout


def test_two_keys_sweep_their_product_and_a_word_key(tmp_path):
    """Two keys: the grid is their product; a string-valued key works as a category."""
    out = tmp_path / 'grid'
    code = cli.main(['sweep', '--key', 'harvest.model', '--values', 'linear,nonlinear',
                     '--key', 'cache.sigma', '--values', '0.2,0.6', '--set',
                     'scenario.duration_s=10', '--scheme', 'proposed', '--scheme', 'no-cache',
                     '--out', str(out), '--jobs', '1', '--no-progress'])
    assert code == 0
    rows = _rows(out / 'sweep.csv')
    assert [(r['harvest.model'], r['cache.sigma'], r['scheme']) for r in rows] == [
        (m, s, k) for m in ('linear', 'nonlinear') for s in ('0.2', '0.6')
        for k in ('proposed', 'no-cache')]
    for i in range(0, len(rows), 2):
        ours, no_cache = rows[i], rows[i + 1]
        # no cache: the same delivered bits, sigma S less served (sigma S = sigma * 2 Mbit)
        assert float(ours['delivered_bits']) == pytest.approx(
            float(no_cache['delivered_bits']), rel=1e-6)
        assert float(ours['served_bits']) - float(no_cache['served_bits']) == \
            pytest.approx(float(ours['cache.sigma']) * 2e6, rel=1e-6)
    assert (out / 'sweep.png').stat().st_size > 20000


@pytest.mark.slow
def test_dask_cluster_runs_the_plans_with_the_same_results(tmp_path):
    """--dask ADDRESS: a LocalCluster (1 worker, threads) plans the points; same CSV."""
    distributed = pytest.importorskip('dask.distributed')
    args = ['sweep', '--key', 'scenario.altitude_m', '--values', '8,10', *BASE,
            '--no-progress']
    assert cli.main(args + ['--out', str(tmp_path / 'local'), '--jobs', '1']) == 0
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert cli.main(args + ['--out', str(tmp_path / 'dask'), '--dask',
                                cluster.scheduler_address]) == 0
        prefixes = set(cluster.scheduler.task_prefixes)
    assert any(p.startswith('compute_point') for p in prefixes), prefixes
    local, remote = _rows(tmp_path / 'local' / 'sweep.csv'), _rows(tmp_path / 'dask' /
                                                                   'sweep.csv')
    assert len(remote) == 4
    for a, b in zip(local, remote):
        a.pop('solve_time_s')
        b.pop('solve_time_s')
        assert a == b
    # the cache written through dask is the local runner's: a local rerun plans nothing
    rerun = _uavbc(*args, '--out', str(tmp_path / 'dask'))
    assert rerun.returncode == 0 and '(0 computed, 4 cached)' in rerun.stdout


@pytest.mark.slow
def test_dask_without_a_scheduler_exits_2_naming_the_address(tmp_path):
    """An address where no scheduler listens: status 2, one line naming --dask."""
    proc = _uavbc('sweep', '--key', 'cache.sigma', '--values', '0.5', '--dask',
                  'tcp://127.0.0.1:9', '--out', str(tmp_path / 'x'), '--no-progress')
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and '--dask tcp://127.0.0.1:9' in lines[0], proc.stderr
