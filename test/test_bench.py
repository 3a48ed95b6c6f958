"""``uavbc bench``: the quick run works end to end and writes every field (not timings)."""

import json
import os
import subprocess
import sys

from conftest import REPO_ROOT, VENV_BIN

import pytest

from uavbc_ros.cli import main
from uavbc_ros.commands.bench import fit_exponent, TARGETS


def _run(*args, timeout=180):
    return subprocess.run([str(VENV_BIN / 'uavbc'), 'bench', *args], capture_output=True,
                          text=True, timeout=timeout, env=dict(os.environ))


@pytest.mark.slow
def test_bench_quick_writes_json_and_plot(tmp_path):
    """`uavbc bench --quick --out --plot --markdown` exits 0 with every report section."""
    out = tmp_path / 'bench.json'
    png = tmp_path / 'time_vs_n.png'
    md = tmp_path / 'bench.md'
    proc = _run('--quick', '--out', str(out), '--plot', str(png), '--markdown', str(md))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert 'measured' in proc.stdout and 'target' in proc.stdout
    assert png.stat().st_size > 10000
    assert '| measurement | measured | target | verdict |' in md.read_text()
    report = json.loads(out.read_text())
    assert report['quick'] is True
    assert report['ok'] is True
    for key in ('machine', 'config', 'bcd_leh', 'bcd_nleh', 'ipopt', 'ipopt_start', 'replan',
                'scaling', 'tau_methods', 'variants', 'targets', 'bench_wall_s'):
        assert key in report, key
    leh = report['bcd_leh']
    assert leh['harvest_model'] == 'linear' and leh['num_slots'] == 200
    assert report['bcd_nleh']['harvest_model'] == 'nonlinear'
    assert leh['feasible'] and leh['status'] == 'optimal'
    assert len(leh['solve_times_s']) == report['repeats']
    # the default scenario's golden value (docs/model.md, reference measurements:
    # 12.100 Mbit) within 0.1%
    assert abs(leh['objective_bits'] - 12.100e6) < 0.001 * 12.1e6
    ipopt = [r for r in report['ipopt'] if r['harvest_model'] == 'linear']
    assert ipopt and ipopt[0]['energy_form'] == 'state' and ipopt[0]['feasible']
    # IPOPT's local optimum at N = 200 (docs/model.md, reference measurements: 12.1037 Mbit)
    assert abs(ipopt[0]['objective_bits'] - 12.1037e6) < 0.0005 * 12.1e6
    # the BCD from IPOPT's own start (the default plan is the multi-start portfolio)
    same = report['bcd_leh_same_start']
    assert report['ipopt_start'] == 'straight' and same['feasible']
    assert abs(same['objective_bits'] - 12.1037e6) < 0.0005 * 12.1e6
    assert sum(row['name'].startswith('same start (straight)')
               for row in report['targets']) == 2          # speed-up and objective gap
    replan = report['replan']
    assert replan['slots_left'] == 150 and replan['deviation_m'] == 2.0
    assert replan['feasible']
    points = report['scaling']['points']
    assert [p['num_slots'] for p in points] == [40, 70, 100]
    assert all(p['ok'] and p['peak_rss_mb'] > 0 for p in points)
    assert isinstance(report['scaling']['exponent_warm'], float)
    methods = {row['method']: row for row in report['tau_methods']}
    assert any(name.startswith('greedy') for name in methods)
    assert any('HiGHS' in name for name in methods)
    exact = [row for name, row in methods.items() if name.startswith('greedy')][0]
    assert exact['feasible'] and abs(exact['relative_to_lp']) < 1e-9
    keys = {row['key'] for row in report['targets']}
    assert keys == set(TARGETS)
    for row in report['targets']:
        assert row['passed'] in (True, False, None)
        assert row['target']


def test_bench_rejects_bad_input(tmp_path, capsys):
    """Invalid options exit 2 with a one-line message naming the option or key."""
    assert main(['bench', '--repeats', '0']) == 2
    err = capsys.readouterr().err
    assert '--repeats' in err and 'Traceback' not in err
    assert main(['bench', '--set', 'scenario.altitude_m=-3']) == 2
    err = capsys.readouterr().err
    assert 'scenario.altitude_m' in err and 'Traceback' not in err
    assert main(['bench', '--out', str(tmp_path / 'missing' / 'b.json')]) == 2
    assert '--out' in capsys.readouterr().err


@pytest.mark.parametrize('power', [1.0, 1.5])
def test_fit_exponent_recovers_a_power_law(power):
    """The log-log least-squares fit returns the exponent of an exact power law."""
    ns = [50, 100, 400, 2000]
    assert fit_exponent(ns, [3e-4 * n ** power for n in ns]) == pytest.approx(power)


def test_performance_doc_tables_are_generated_from_the_bench_json(tmp_path):
    """docs/performance.md holds exactly the tables of docs/data/bench.json; --check sees drift."""
    script = REPO_ROOT / 'scripts' / 'gen_perf_doc.py'
    done = subprocess.run([sys.executable, str(script), '--check'], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    stale = tmp_path / 'performance.md'
    text = (REPO_ROOT / 'docs' / 'performance.md').read_text()
    stale.write_text(text.replace('| measurement | measured |', '| measurement | old |', 1))
    done = subprocess.run([sys.executable, str(script), '--check', '--doc', str(stale)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 1 and 'out of date' in done.stderr
    done = subprocess.run([sys.executable, str(script), '--doc', str(stale)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and stale.read_text() == text
