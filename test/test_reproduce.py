"""Tests of ``uavbc reproduce`` on its ``--quick`` output, one check per trend claim of Sec. V.

The quick reproduction (every figure, the Lemma 1 table and the sensitivity grid) runs once
per test session through the real command line into a temporary directory; the tests read
its CSV files.  Where a claim of the paper does not hold under our model, the test asserts
what does hold instead (see docs/reproduction.md).

The command runs on its resumable cache, seeded with the stored plans of its 148 points
(test/fixtures/reproduce_quick_points.json.gz, written by scripts/gen_reproduce_golden.py):
it writes and checks everything as after a fresh run, in seconds instead of a minute of
planning.  One point of each scheme is replanned live in the fast set, every point in a
test marked ``slow``.
"""

import csv
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from conftest import REPO_ROOT, VENV_BIN
import numpy as np
import pytest
from scipy import special

from uavbc_ros.cli import main as uavbc_main
from uavbc_ros.core.config import Config
from uavbc_ros.core.model import EULER_GAMMA
from uavbc_ros.reproduction import lemma1
from uavbc_ros.reproduction.figures import REPRODUCTION_BASE, SCHEME_COLUMNS, SWEEP_FIGURES
from uavbc_ros.reproduction.outputs import hover_spots
from uavbc_ros.reproduction.progress import progress_bar
from uavbc_ros.reproduction.runner import (code_version, compute_point, PointCache, PointTask,
                                           run_points)
from uavbc_ros.reproduction.sensitivity import point_task

sys.path.insert(0, str(REPO_ROOT / 'scripts'))
import gen_reproduce_golden  # noqa: E402,I100  (scripts/gen_reproduce_golden.py)

SWEEP_NAMES = {4: 'T_s', 5: 'S_Mbit', 6: 'P_s_W', 7: 'sigma', 8: 'eta_max'}
#: relative slack of 'proposed >= benchmark' between two locally optimal plans.
REL_TOL = 1e-3
#: absolute slack for equalities read from the CSV files (6 decimals in Mbit).
MBIT_TOL = 1e-5
SIGMA = 0.5  # default cache.sigma


def _uavbc(*args, timeout=300):
    """Run ``uavbc ARGS`` in its own process group; on timeout the whole group is killed."""
    proc = subprocess.Popen([str(VENV_BIN / 'uavbc'), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ),
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.fixture(scope='session')
def golden():
    """Return the stored plans of the quick reproduction (scripts/gen_reproduce_golden.py)."""
    return gen_reproduce_golden.load()


def _seed_cache(out, points):
    """Write the stored point summaries into ``out/.cache``, keyed for today's code."""
    cache = PointCache(out / '.cache', code_version())
    for point in points:
        cache.store(gen_reproduce_golden.task_of(point), point['summary'])


def _quick_reproduction(out, golden, *options):
    """Run ``uavbc reproduce --figure all --quick`` on a cache seeded with the stored plans."""
    _seed_cache(out, golden['points'])
    proc = _uavbc('reproduce', '--figure', 'all', '--quick', '--out', str(out), '--jobs', '2',
                  *options, timeout=540)
    assert proc.returncode == 0, proc.stderr
    assert 'trend claims hold' in proc.stdout
    # every point came from the stored plans: a point they lack means the figures changed,
    # and the file must be regenerated (python scripts/gen_reproduce_golden.py)
    assert '(0 plans computed, {} cached)'.format(len(golden['points'])) in proc.stdout, \
        proc.stdout
    return out


@pytest.fixture(scope='session')
def quick_dir(tmp_path_factory, golden):
    """Directory with the output of ``uavbc reproduce --figure all --quick --no-plots``.

    The real command runs on its own cache seeded with the stored plans of every point
    (test/fixtures/reproduce_quick_points.json.gz): it writes every file but the PNGs and
    checks every claim as it does after a fresh run.  The stored plans are today's plans:
    the tests ``test_stored_plans_are_todays_plans*`` below replan them.
    """
    out = _quick_reproduction(tmp_path_factory.mktemp('reproduce_quick'), golden, '--no-plots')
    assert not list(out.glob('*.png')), '--no-plots wrote PNG files'
    return out


@pytest.fixture(scope='session')
def quick_plots_dir(tmp_path_factory, golden):
    """Return the directory of the same run with its PNGs (drawing them is the slow part)."""
    return _quick_reproduction(tmp_path_factory.mktemp('reproduce_quick_plots'), golden)


def _replan(points):
    """Plan ``points`` again (two processes) and list how each differs from its summary."""
    tasks = {gen_reproduce_golden.task_of(p): p for p in points}
    done = run_points(list(tasks), None, 2, progress=False)
    return {'{} {} {} ({})'.format(i, p['scheme'], dict(p['flat'])['harvest.model'],
                                   t.key('label')):
            gen_reproduce_golden.differences(p, done[t])
            for i, (t, p) in enumerate(tasks.items())}


def _cheapest_per_scheme(points):
    """Of each (harvest model, scheme), the point with the fewest slots."""
    best = {}
    for point in points:
        task = gen_reproduce_golden.task_of(point)
        kind = (dict(point['flat'])['harvest.model'], point['scheme'])
        if kind not in best or task.cost < best[kind][0]:
            best[kind] = (task.cost, point)
    return [point for _, point in best.values()]


def test_stored_plans_are_todays_plans_for_one_point_of_each_scheme(golden):
    """Replan the cheapest stored point of each EH model and scheme (8 plans) live."""
    points = _cheapest_per_scheme(golden['points'])
    assert len(points) == 8
    diffs = _replan(points)
    assert not any(diffs.values()), 'regenerate with python scripts/gen_reproduce_golden.py ' \
        'if the change is intended: {}'.format({k: v for k, v in diffs.items() if v})


@pytest.mark.slow
def test_stored_plans_are_todays_plans(golden):
    """Replan every stored point of the quick reproduction (148 plans, about 40 s CPU)."""
    diffs = _replan(golden['points'])
    assert len(diffs) == len(golden['points'])
    assert not any(diffs.values()), 'regenerate with python scripts/gen_reproduce_golden.py ' \
        'if the change is intended: {}'.format({k: v for k, v in diffs.items() if v})


def _read(path):
    with Path(path).open(newline='') as handle:
        return list(csv.DictReader(handle))


def _table(quick_dir, number, suffix=''):
    """Swept values and {column: values} of figN{suffix}.csv (Mbit columns: <scheme>_Mbit)."""
    rows = _read(quick_dir / 'fig{}{}.csv'.format(number, suffix))
    x = np.array([float(r[SWEEP_NAMES[number]]) for r in rows])
    if suffix == '_status':
        return x, {c: [r[c] for r in rows] for c in SCHEME_COLUMNS}
    return x, {c: np.array([float(r[c + '_Mbit']) for r in rows]) for c in SCHEME_COLUMNS}


# --- files ---------------------------------------------------------------------------------
@pytest.mark.parametrize('number', sorted(SWEEP_NAMES))
def test_sweep_csv_columns_are_exactly_the_scheme_names(quick_dir, number):
    """figN.csv, figN_delivered.csv: swept value then the 8 schemes in Mbit; status: names."""
    names = ['LEH', 'LNC', 'LFTau', 'LFTra', 'NLEH', 'NLNC', 'NLFTau', 'NLFTra']
    for suffix in ('', '_delivered', '_status'):
        with (quick_dir / 'fig{}{}.csv'.format(number, suffix)).open() as handle:
            header = next(csv.reader(handle))
        unit = '' if suffix == '_status' else '_Mbit'
        assert header == [SWEEP_NAMES[number]] + [n + unit for n in names]
    x, _ = _table(quick_dir, number)
    assert list(x) == list(SWEEP_FIGURES[number].quick_values)


@pytest.mark.slow
@pytest.mark.parametrize('number', [2, 3, 4, 5, 6, 7, 8])
def test_png_files_are_images_with_the_paper_layout(quick_plots_dir, number):
    """Every figure is a PNG; Figs 3-8 have the two EH models side by side (wider than tall).

    Figs 4-8 add a row of relative-gain panels below the absolute values.
    """
    from matplotlib import image

    path = quick_plots_dir / 'fig{}.png'.format(number)
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    pixels = image.imread(str(path))
    height, width = pixels.shape[:2]
    assert width > 500 and height > 300
    if number == 3:
        assert width > 2 * height
    elif number >= 4:
        assert 1.4 * height < width < 2 * height
    # not a blank canvas: a plot has many distinct colours (8-bit channels packed into one
    # integer per pixel, so np.unique sorts numbers, not rows)
    channels = np.round(pixels * 255.0).astype(np.uint64)
    packed = sum(channels[..., i] << np.uint64(8 * i) for i in range(channels.shape[2]))
    assert len(np.unique(packed)) > 50


def test_delivered_plus_cached_is_served(quick_dir):
    """figN.csv (plotted metric) = figN_delivered.csv + sigma S, and + 0 for LNC/NLNC."""
    for number in SWEEP_NAMES:
        fig = SWEEP_FIGURES[number]
        x, served = _table(quick_dir, number)
        _, delivered = _table(quick_dir, number, '_delivered')
        for i, value in enumerate(x):
            cfg = Config.from_flat(fig.overrides(value))
            cached = cfg.cache.sigma * cfg.cache.demand_bits / 1e6
            for column in SCHEME_COLUMNS:
                extra = 0.0 if column in ('LNC', 'NLNC') else cached
                assert served[column][i] == pytest.approx(delivered[column][i] + extra,
                                                          abs=MBIT_TOL)


# --- trend claims --------------------------------------------------------------------------
@pytest.mark.parametrize('number', sorted(SWEEP_NAMES))
def test_proposed_is_at_least_every_benchmark_at_every_point(quick_dir, number):
    """LEH >= LNC, LFTau, LFTra and NLEH >= NLNC, NLFTau, NLFTra (small tolerance)."""
    _, t = _table(quick_dir, number)
    for proposed, benchmarks in (('LEH', ('LNC', 'LFTau', 'LFTra')),
                                 ('NLEH', ('NLNC', 'NLFTau', 'NLFTra'))):
        for bench in benchmarks:
            assert np.all(t[bench] <= t[proposed] * (1 + REL_TOL)), (bench, t[bench],
                                                                     t[proposed])


@pytest.mark.parametrize('number', sorted(SWEEP_NAMES))
def test_linear_eh_is_at_least_nonlinear_eh(quick_dir, number):
    """LEH >= NLEH for each scheme at every point (the sigmoid harvests less here)."""
    _, t = _table(quick_dir, number)
    for lin, nonlin in zip(SCHEME_COLUMNS[:4], SCHEME_COLUMNS[4:]):
        assert np.all(t[nonlin] <= t[lin] * (1 + REL_TOL)), (lin, t[lin], t[nonlin])
    assert np.all(t['NLEH'] < t['LEH'])  # strictly, for the proposed scheme


def test_fig4_throughput_grows_linearly_in_T(quick_dir):
    """Every scheme increases with T and is close to affine in T (R^2 >= 0.999)."""
    x, t = _table(quick_dir, 4)
    for column, y in t.items():
        assert np.all(np.diff(y) > 0), column
        fit = np.polyval(np.polyfit(x, y, 1), x)
        r2 = 1 - np.sum((y - fit) ** 2) / np.sum((y - y.mean()) ** 2)
        assert r2 >= 0.999, (column, r2)


def test_fig4_gap_between_proposed_and_no_cache_is_sigma_s(quick_dir):
    """LEH - LNC = NLEH - NLNC = sigma S = 1 Mbit at every T (the paper's fixed gap)."""
    _, t = _table(quick_dir, 4)
    np.testing.assert_allclose(t['LEH'] - t['LNC'], SIGMA * 2.0, atol=MBIT_TOL)
    np.testing.assert_allclose(t['NLEH'] - t['NLNC'], SIGMA * 2.0, atol=MBIT_TOL)


def test_fig5_no_cache_is_flat_in_s(quick_dir):
    """LNC and NLNC do not depend on the demand S."""
    _, t = _table(quick_dir, 5)
    for column in ('LNC', 'NLNC'):
        np.testing.assert_allclose(t[column], t[column][0], rtol=REL_TOL)


def test_fig5_nleh_grows_by_sigma_s_instead_of_saturating(quick_dir):
    """The text says NLEH saturates in S; under our model it grows by exactly sigma S.

    With the noise-normalised uplink (P1:b) is slack, so the delivered bits do not depend on
    S (until S exceeds what can be delivered) and the plotted value is that plus sigma S.
    """
    x, t = _table(quick_dir, 5)
    _, delivered = _table(quick_dir, 5, '_delivered')
    np.testing.assert_allclose(t['NLEH'] - t['NLNC'], SIGMA * x, atol=MBIT_TOL)
    np.testing.assert_allclose(delivered['NLEH'], delivered['NLEH'][0], rtol=REL_TOL)
    slopes = np.diff(t['NLEH']) / np.diff(x)
    np.testing.assert_allclose(slopes, SIGMA, rtol=1e-3)  # affine: no saturation


def test_fig5_unmet_demand_is_marked_infeasible_with_best_value(quick_dir):
    """Where the delivered bits fall short of S the status says infeasible, else feasible.

    The quick sweep contains such points (S = 25 Mbit is beyond the fixed-tau schemes).
    """
    x, delivered = _table(quick_dir, 5, '_delivered')
    _, status = _table(quick_dir, 5, '_status')
    marked = 0
    for column in SCHEME_COLUMNS:
        for i, s_mbit in enumerate(x):
            short = delivered[column][i] < s_mbit * (1 - 1e-9)
            if short:
                assert status[column][i] == 'infeasible', (column, s_mbit)
                assert delivered[column][i] > 0.0  # the best achievable value is recorded
                marked += 1
            else:
                assert status[column][i] in ('optimal', 'max_iterations', 'time_limit')
    assert marked >= 2
    assert status['LFTau'][-1] == 'infeasible' and status['LEH'][0] != 'infeasible'


def test_fig6_throughput_grows_with_source_power(quick_dir):
    """Every scheme increases with P_s."""
    _, t = _table(quick_dir, 6)
    for column, y in t.items():
        assert np.all(np.diff(y) > 0), column


def test_fig7_no_cache_is_flat_in_sigma_and_gap_is_sigma_s(quick_dir):
    """LNC/NLNC do not depend on sigma; LEH - LNC = sigma S (0 at sigma = 0)."""
    x, t = _table(quick_dir, 7)
    for column in ('LNC', 'NLNC'):
        np.testing.assert_allclose(t[column], t[column][0], rtol=REL_TOL)
    np.testing.assert_allclose(t['LEH'] - t['LNC'], x * 2.0, atol=MBIT_TOL)
    np.testing.assert_allclose(t['NLEH'] - t['NLNC'], x * 2.0, atol=MBIT_TOL)


def test_fig8_throughput_rises_with_diminishing_slope_in_eta_max(quick_dir):
    """All schemes rise with eta_max and their slope shrinks (the saturation of the text).

    R_d = B log2(1 + c eta) is concave in eta; how much the slope shrinks depends on the
    SNR: the claims table calls it saturation when the last slope is <= 0.9 x the first.
    """
    x, t = _table(quick_dir, 8)
    worst = 0.0
    for column, y in t.items():
        slopes = np.diff(y) / np.diff(x)
        assert np.all(slopes > 0), column
        assert np.all(np.diff(slopes) < 0), (column, slopes)
        worst = max(worst, slopes[-1] / slopes[0])
    verdict = {r['claim']: r['holds'] for r in _read(quick_dir / 'claims.csv')
               if r['figure'] == 'fig8'}['throughput saturates in eta_max']
    assert verdict == str(worst <= 0.9).lower(), worst


def test_fig8_no_cache_is_sigma_s_below_proposed_even_for_small_eta_max(quick_dir):
    """The text says LNC = LEH for eta_max <= 0.4; under our model LEH - LNC = sigma S."""
    x, t = _table(quick_dir, 8)
    small = x <= 0.4
    assert np.any(small)
    np.testing.assert_allclose((t['LEH'] - t['LNC'])[small], SIGMA * 2.0, atol=MBIT_TOL)
    np.testing.assert_allclose(t['NLEH'] - t['NLNC'], SIGMA * 2.0, atol=MBIT_TOL)


def test_fig3_trajectories_head_for_the_source_more_so_for_larger_t(quick_dir):
    """From q_I to q_F; the closest approach to w_s does not grow and the dwell there grows."""
    rows = _read(quick_dir / 'fig3.csv')
    status = _read(quick_dir / 'fig3_status.csv')
    assert [r['T_s'] for r in status] == ['6', '20']
    assert all(r[c] == 'optimal' for r in status for c in ('LEH', 'NLEH'))
    source = np.array([5.0, 0.0])  # w_s of Sec. V
    for column in ('LEH', 'NLEH'):
        closest, dwell = [], []
        for duration_s in (6.0, 20.0):
            pts = [r for r in rows if r['scheme'] == column and float(r['T_s']) == duration_s]
            q = np.array([[float(r['x_m']), float(r['y_m'])] for r in pts])
            assert len(q) == int(round(duration_s / 0.2)) + 1
            np.testing.assert_allclose(q[0], [0.0, 10.0], atol=1e-6)
            np.testing.assert_allclose(q[-1], [20.0, 10.0], atol=1e-6)
            d = np.linalg.norm(q - source, axis=1)
            closest.append(d.min())
            dwell.append(np.sum(d <= 1.0) * 0.2)
        assert closest[1] <= closest[0] + 0.01, (column, closest)
        assert closest[1] < 1.0, (column, closest)
        assert dwell[1] > dwell[0], (column, dwell)


def test_fig2_models_agree_at_low_input_and_part_above(quick_dir):
    """Fig 2: close below about 4 mW, the sigmoid saturates at (1 - tau) dt Xi = 1.4 mJ."""
    rows = _read(quick_dir / 'fig2.csv')
    p_mw = np.array([float(r['input_power_mW']) for r in rows])
    lin = np.array([float(r['linear_mJ']) for r in rows])
    nonlin = np.array([float(r['nonlinear_mJ']) for r in rows])
    np.testing.assert_allclose(lin, 0.7 * 0.5 * 1.0 * p_mw, atol=1e-6)
    assert nonlin[0] == pytest.approx(0.0, abs=1e-9)
    low = p_mw <= 4.0
    assert np.max(np.abs(lin[low] - nonlin[low])) < 0.2 * 1.4
    assert nonlin[-1] == pytest.approx(0.5 * 2.8, rel=1e-3)
    assert lin[-1] > 2 * nonlin[-1]


def test_claims_csv_agrees_with_these_tests(quick_dir):
    """The report's verdicts: all hold except the two this file shows to differ."""
    rows = _read(quick_dir / 'claims.csv')
    failing = sorted((r['figure'], r['claim']) for r in rows if r['holds'] != 'true')
    # the fig8 saturation verdict is checked against the CSV in its own test
    failing = [f for f in failing if f != ('fig8', 'throughput saturates in eta_max')]
    assert failing == [('fig5', 'throughput saturates in S (NLEH)'),
                       ('fig8', 'LNC = LEH and NLNC = NLEH for eta_max <= 0.4')]
    assert len(rows) >= 25


# --- printed numbers, sensitivity, Lemma 1 table -------------------------------------------
def test_printed_numbers_sit_beside_ours_with_their_ratio(quick_dir):
    """All 10 numbers the text prints, with ours from the figure CSVs and the ratio."""
    rows = _read(quick_dir / 'printed_numbers.csv')
    assert len(rows) == 10
    for r in rows:
        x, t = _table(quick_dir, int(r['figure']))
        ours = t[r['column']][list(x).index(float(r['value']))]
        assert float(r['ours_Mbit']) == pytest.approx(ours, abs=1e-4)
        assert float(r['ratio']) == pytest.approx(ours / float(r['paper_Mbit']), rel=1e-3)
    report = (quick_dir / 'report.md').read_text()
    assert '22.2865' in report and 'Closest: alpha =' in report


def test_printed_numbers_are_within_15_percent_under_the_fitted_assumptions(quick_dir):
    """The goal of the fit (source: the numbers printed in Sec. V of the paper).

    Under the fitted set of each group (the default of ``--assumptions``) every printed
    number is within 15 % of ours, except Fig 4's NLFTau, which no alpha brings closer than
    about 26 % below: the paper's NLFTau / NLEH ratio (0.79) needs an NLEH that backscatters
    about 64 % of the time, ours backscatters about 90 % (docs/reproduction.md).
    """
    rows = _read(quick_dir / 'printed_numbers.csv')
    off = {(r['figure'], r['column']): float(r['ratio']) for r in rows
           if abs(float(r['ratio']) - 1.0) > 0.15}
    assert list(off) == [('4', 'NLFTau')], off
    assert 0.70 < off['4', 'NLFTau'] < 0.80


def test_sensitivity_grid_covers_alpha_and_the_uplink_noise_option(quick_dir):
    """6 assumption sets x 4 points (quick: Fig 7); each cell is the plan of that point."""
    rows = _read(quick_dir / 'sensitivity.csv')
    assert len(rows) == 24 and {r['figure'] for r in rows} == {'7'}
    assert {(r['alpha'], r['uplink_noise_normalised']) for r in rows} == {
        (a, n) for a in ('2', '2.2', '2.5') for n in ('true', 'false')}
    summary = _read(quick_dir / 'sensitivity_summary.csv')
    assert [int(r['rank']) for r in summary] == list(range(1, 7))
    scores = [float(r['mean_abs_log_ratio']) for r in summary]
    assert scores == sorted(scores)
    for r in rows:
        if r['alpha'] == '2' and r['uplink_noise_normalised'] == 'true':
            task = point_task(Config.from_flat(REPRODUCTION_BASE), SWEEP_FIGURES[7],
                              float(r['value']), r['column'], alpha=2.0, noise=True)
            assert float(r['ours_Mbit']) == pytest.approx(
                compute_point(task)['served_bits'] / 1e6, abs=1e-4)
    # literal uplink (no noise): (P1:b) caps the no-cache scheme at a few kbit
    literal_lnc = [float(r['ours_Mbit']) for r in rows
                   if r['uplink_noise_normalised'] == 'false' and r['column'] == 'LNC']
    assert max(literal_lnc) < 0.05


def test_lemma1_table_has_every_k_and_distance(quick_dir):
    """lemma1.csv: 4 K x 4 positions; R_u of Lemma 1 is a Jensen upper bound (error > 0)."""
    rows = _read(quick_dir / 'lemma1.csv')
    assert len(rows) == len(lemma1.K_FACTORS) * len(lemma1.POSITIONS_XY_M)
    assert {r['K'] for r in rows} == {label for label, _ in lemma1.K_FACTORS}
    assert all(float(r['Ru_rel_error']) > 0 for r in rows)
    # low-SNR downlink: Lemma 1 keeps the Rayleigh e^{-E} factor, about -44 % off
    far = [r for r in rows if r['x_m'] == '40' and r['K'] == '20 dB'][0]
    assert float(far['Rd_rel_error']) == pytest.approx(math.exp(-EULER_GAMMA) - 1,
                                                       abs=0.01)


# --- the Monte Carlo estimator itself ------------------------------------------------------
def test_monte_carlo_with_huge_k_is_the_deterministic_rate():
    """K -> infinity removes the fading: the estimate is B log2(1 + E[gamma]) exactly."""
    rng = np.random.default_rng(11)
    for links, snr in ((1, 1.0e4), (2, 0.05), (2, 3.0)):
        rate, se = lemma1.mc_rate_bps(1e6, snr, 1e14, links, rng, 20000)
        assert rate == pytest.approx(1e6 * math.log2(1 + snr), rel=1e-6)
        assert se < 1e-6 * rate


def test_monte_carlo_rayleigh_uplink_matches_the_exact_expectation():
    """K = 0: E[log2(1 + s X)] = e^{1/s} E1(1/s) / ln 2 for X ~ Exp(1), within 4 SE."""
    rng = np.random.default_rng(12)
    for snr in (0.1, 10.0, 3.0e4):
        exact = 1e6 * math.exp(1 / snr) * special.exp1(1 / snr) / math.log(2)
        assert lemma1.rayleigh_uplink_rate_bps(1e6, snr) == pytest.approx(exact, rel=1e-12)
        rate, se = lemma1.mc_rate_bps(1e6, snr, 0.0, 1, rng, 100000)
        assert abs(rate - exact) < 4 * se, (snr, rate, exact, se)


def test_monte_carlo_rayleigh_downlink_matches_numerical_integral():
    """K = 0, product of two Exp(1) gains: MC against a quadrature of the exact uplink form."""
    rng = np.random.default_rng(13)
    for snr in (0.05, 50.0):
        exact = lemma1.rayleigh_downlink_rate_bps(1e6, snr)
        rate, se = lemma1.mc_rate_bps(1e6, snr, 0.0, 2, rng, 100000)
        assert abs(rate - exact) < 4 * se, (snr, rate, exact, se)
    # the overflow-free e^x E1(x) joins the exact value smoothly
    assert float(lemma1.scaled_exp1(601.0)) == pytest.approx(
        float(lemma1.scaled_exp1(599.0)) * 599.0 / 601.0, rel=1e-4)


# --- runner, cache, progress, command line -------------------------------------------------
def test_hover_spots_merge_nearby_runs_and_ignore_fly_through():
    """Fig 3's hover labels: runs of >= 3 slots at one place, nearby runs merged."""
    q = np.array([[0, 0], [1, 0], [2, 0], [2, 0], [2, 0], [2.01, 0], [2.3, 0], [2.3, 0],
                  [2.3, 0], [4, 0], [5, 0], [5, 0]], dtype=float)
    assert hover_spots(q) == [((2.0, 0.0), 7)]
    assert hover_spots(q, merge_m=0.1) == [((2.0, 0.0), 4), ((2.3, 0.0), 3)]
    assert hover_spots(q[:2]) == []


def test_cache_key_depends_on_config_scheme_and_code(tmp_path):
    """Different config, scheme or code version: different key; damaged files are misses."""
    base = Config.from_flat()
    task = PointTask.make(base, 'proposed')
    assert task.key('v1') == PointTask.make(Config.from_flat(), 'proposed').key('v1')
    assert task.key('v1') != task.key('v2')
    assert task.key('v1') != PointTask.make(base, 'no-cache').key('v1')
    other = PointTask.make(base.updated({'radio.path_loss_exponent': 2.2}), 'proposed')
    assert task.key('v1') != other.key('v1')
    assert task.config() == base
    cache = PointCache(tmp_path, 'v1')
    assert cache.load(task) is None
    cache.store(task, {'served_bits': 1.0})
    assert cache.load(task) == {'served_bits': 1.0}
    cache.path(task).write_text('{"truncated')
    assert cache.load(task) is None


def test_progress_bar_writes_few_lines_to_a_pipe(tmp_path):
    """Not a terminal: the tqdm bar is redrawn once per tenth of the work, ending at 37/37."""
    path = tmp_path / 'bar.txt'
    with path.open('w') as stream:
        with progress_bar(37, label='plans', stream=stream) as bar:
            for _ in range(37):
                bar.set_postfix_str('x', refresh=False)
                bar.update()
    text = path.read_text()
    draws = [d for d in text.replace('\r', '\n').splitlines() if d.strip()]
    assert 10 <= len(draws) <= 14, draws      # the empty bar, 12 steps of 3, the final one
    assert draws[-1].startswith('plans: 100%') and '37/37' in draws[-1], draws[-1]
    assert text.endswith('\n')


@pytest.mark.slow
def test_interrupted_run_resumes_from_the_cache(tmp_path):
    """SIGINT in the middle of a run: exit 130; the rerun only plans what was missing.

    Fig 3 has 4 plans, the longest first; the run is interrupted after the first is stored.
    The reference backend (cvxpy + Clarabel) takes seconds per plan (measured: 3-15 s, the
    compiled one 0.2-1.5 s), so the other three are still being planned when the interrupt
    arrives even if this process is descheduled for a while on a loaded machine.
    """
    out = tmp_path / 'resume'
    args = [str(VENV_BIN / 'uavbc'), 'reproduce', '--figure', '3', '--out', str(out),
            '--jobs', '1', '--no-progress', '--set', 'solver.backend=cvxpy_clarabel']
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if list((out / '.cache').glob('*.json')):
            break
        time.sleep(0.01)
    assert proc.poll() is None, 'run finished before it could be interrupted'
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert 'interrupted' in err and 'Traceback' not in err
    done_before = len(list((out / '.cache').glob('*.json')))
    assert 1 <= done_before < 4
    assert not list((out / '.cache').glob('*.tmp*'))  # no half-written summaries
    rerun = _uavbc(*args[1:])
    assert rerun.returncode == 0, rerun.stderr
    assert '({} plans computed, {} cached)'.format(4 - done_before, done_before) in \
        rerun.stdout
    again = _uavbc(*args[1:])
    assert '(0 plans computed, 4 cached)' in again.stdout


@pytest.mark.slow
def test_workers_die_with_a_killed_parent_and_ctrl_c_stops_the_pool(tmp_path):
    """SIGKILL of the parent leaves no worker behind; SIGINT exits 130 with one line."""
    import psutil

    for sig, out in ((signal.SIGKILL, tmp_path / 'killed'), (signal.SIGINT, tmp_path / 'int')):
        proc = subprocess.Popen(
            [str(VENV_BIN / 'uavbc'), 'reproduce', '--figure', '7', '--quick', '--out',
             str(out), '--jobs', '2', '--no-progress'], stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True, env=dict(os.environ), start_new_session=True)
        try:
            parent = psutil.Process(proc.pid)
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and proc.poll() is None and \
                    len(parent.children()) < 2:
                time.sleep(0.05)
            workers = parent.children()
            if len(workers) != 2:
                proc.kill()
                _, err = proc.communicate()
                pytest.fail('the pool did not start (exit {}): {}'.format(proc.returncode, err))
            proc.send_signal(sig)
            _, err = proc.communicate(timeout=120)
            _, alive = psutil.wait_procs(workers, timeout=60)
            assert not alive, 'workers outlived their parent'
        finally:  # never leave the group behind, even when an assertion failed
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            if proc.poll() is None:
                proc.communicate()
        if sig == signal.SIGINT:
            assert proc.returncode == 130
            assert err.strip().splitlines()[-1] == 'uavbc: interrupted'
            assert 'Traceback' not in err


@pytest.mark.parametrize('args, word', [
    (['--figure', '9'], '--figure'),
    (['--set', 'radio.path_loss_exponent=9'], 'radio.path_loss_exponent'),
    (['--jobs', '0'], '--jobs'),
])
def test_bad_input_is_a_one_line_usage_error(tmp_path, args, word, capsys):
    """Exit 2 with one line naming the bad option, never a traceback (run in-process).

    The installed command's shell path (no traceback) is tested in test_reliability_cli.
    """
    assert uavbc_main(['reproduce', '--out', str(tmp_path), *args]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and word in lines[0] and 'Traceback' not in err
    assert not list(tmp_path.iterdir()), 'bad input wrote output'


@pytest.mark.slow
def test_core_reproduction_imports_without_rclpy():
    """The reproduction package is numerical-core code: importing it loads no rclpy."""
    code = ('import sys; import uavbc_ros.reproduction.reproduce; '
            'import uavbc_ros.commands.reproduce; '
            'sys.exit(1 if any(m.startswith("rclpy") for m in sys.modules) else 0)')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
