"""The fit of the unstated inputs, the assumption sets and the --set warnings of reproduce.

The fit is tested where its answer is known: golden-section search on functions with a
known minimum, and ``fit_alpha`` on a printed number that was itself planned at a known
alpha (a short 10 s horizon, so each of its plans takes a fraction of a second).
"""

import dataclasses
import json
import math
from pathlib import Path

import pytest

from uavbc_ros.cli import main as uavbc_main
from uavbc_ros.core.config import Config
from uavbc_ros.reproduction import fit as ft
from uavbc_ros.reproduction.figures import (assumption_values, FIG6, FIG7, FITTED,
                                            REPRODUCTION_BASE)
from uavbc_ros.reproduction.reproduce import (figure_base, figure_values,
                                              overridden_settings, parse_selection)
from uavbc_ros.reproduction.runner import compute_point, PointCache
from uavbc_ros.reproduction.sensitivity import point_task


@pytest.mark.parametrize('x_min', [2.0, 2.1234, 2.345, 2.6])
def test_golden_section_finds_the_minimum_of_a_v_shaped_function(x_min):
    """|x - x_min| + (x - x_min)^2 on [2, 2.6]: within the tolerance, also at a bound."""
    calls = []

    def f(x):
        calls.append(x)
        return abs(x - x_min) + (x - x_min) ** 2

    x, value, trace = ft.golden_section(f, 2.0, 2.6, 1e-3)
    assert abs(x - x_min) <= 1e-3
    assert value == pytest.approx(f(x))
    assert [t[0] for t in trace] == calls[:len(trace)]
    # the bracket shrinks by 0.618 per evaluation: about 16 for 0.6 -> 1e-3, +1 bound
    assert len(trace) <= math.ceil(math.log(0.6 / 1e-3) / math.log(1 / ft.INV_PHI)) + 3


def test_golden_section_rejects_an_empty_interval():
    """An interval with lo >= hi is a caller error."""
    with pytest.raises(ValueError, match='lo < hi'):
        ft.golden_section(abs, 1.0, 1.0, 1e-3)


def test_fit_alpha_recovers_the_alpha_a_printed_number_was_planned_with(tmp_path):
    """Plan a short Fig 7 point at alpha = 2.3, call it 'printed', fit: alpha = 2.3."""
    fig = dataclasses.replace(FIG7, fixed=dict(FIG7.fixed, **{'scenario.duration_s': 10.0}))
    base = Config.from_flat(REPRODUCTION_BASE)
    target = compute_point(point_task(base, fig, 0.4, 'LEH', alpha=2.3))['served_bits'] / 1e6
    points = [ft.PrintedPoint(fig, 0.4, 'LEH', target)]
    cache = PointCache(tmp_path / 'cache', 'test')
    result = ft.fit_alpha(base, points, cache, jobs=1, tol=1e-3)
    assert result.alpha == pytest.approx(2.3, abs=1e-3)
    assert result.score < 1e-3 and result.within == 1
    assert result.points[0]['ours_Mbit'] == pytest.approx(target, rel=2e-3)
    # every alpha tried is cached: the same fit again plans nothing new
    stored = len(list((tmp_path / 'cache').glob('*.json')))
    assert stored == len({a for a, _ in result.trace})
    again = ft.fit_alpha(base, points, cache, jobs=1, tol=1e-3)
    assert again.alpha == result.alpha
    assert len(list((tmp_path / 'cache').glob('*.json'))) == stored


def test_choice_sets_keep_a_key_the_user_set():
    base = Config.from_flat({'benchmark.fixed_path': 'vmax_hover'})
    every = ft.choice_sets((), base)
    assert len(every) == 4
    assert {c['benchmark.fixed_path'] for c in every} == {'evenly_spaced', 'vmax_hover'}
    kept = ft.choice_sets(['benchmark.fixed_path'], base)
    assert {c['benchmark.fixed_path'] for c in kept} == {'vmax_hover'}
    assert len(kept) == 2


def test_group_points_are_the_printed_numbers_of_each_group():
    assert [(p.figure.number, p.column) for p in ft.group_points('fig4')] == [
        (4, 'NLEH'), (4, 'NLNC'), (4, 'NLFTau'), (4, 'NLFTra')]
    assert sorted({p.figure.number for p in ft.group_points('figs5-8')}) == [6, 7]
    assert len(ft.group_points('figs5-8')) == 6


def test_assumption_sets_and_their_precedence():
    """Set fitted: the group's fitted inputs; alpha2: defaults; a user key wins over both."""
    assert assumption_values(4, 'fitted') == dict(REPRODUCTION_BASE, **FITTED['fig4'])
    assert assumption_values(7, 'fitted') == dict(REPRODUCTION_BASE, **FITTED['figs5-8'])
    assert assumption_values(7, 'alpha2') == REPRODUCTION_BASE
    assert assumption_values(3, 'fitted') == REPRODUCTION_BASE
    with pytest.raises(ValueError, match='--assumptions'):
        assumption_values(4, 'best')
    base = Config.from_flat({'radio.path_loss_exponent': 2.5})
    fitted = figure_base(base, 6, 'fitted', {})
    assert fitted.radio.path_loss_exponent == FITTED['figs5-8']['radio.path_loss_exponent']
    user = figure_base(base, 6, 'fitted', {'radio.path_loss_exponent': '--set'})
    assert user.radio.path_loss_exponent == 2.5
    assert figure_base(Config.from_flat(), 6, 'alpha2', {}).radio.path_loss_exponent == 2.0


def test_overridden_settings_name_each_key_the_figures_replace():
    base = Config.from_flat({'scenario.altitude_m': 12.0, 'radio.source_power_w': 5.0,
                             'harvest.efficiency': 0.8})
    user = {'scenario.altitude_m': '--set', 'radio.source_power_w': '--set',
            'harvest.efficiency': '--config my.yaml'}
    warnings = overridden_settings(['4', '6', '7'], base, user)
    assert len(warnings) == 2, warnings
    altitude = [w for w in warnings if 'scenario.altitude_m' in w][0]
    assert altitude == ('warning: --set scenario.altitude_m = 12 is overridden by '
                        'fig6 (caption: 8), fig7 (caption: 8)')
    power = [w for w in warnings if 'radio.source_power_w' in w][0]
    # Fig 7's caption says 5 W, as given: only Figs 4 (10 W) and 6 (swept) override it
    assert 'fig4 (caption: 10)' in power and 'fig6 (swept)' in power and 'fig7' not in power
    assert overridden_settings(['2'], base, user) == [
        'warning: --config my.yaml harvest.efficiency = 0.8 is overridden by fig2 '
        '(caption: 0.7)']
    assert overridden_settings(['4'], base, {}) == []


def test_figure_values_list_every_key_with_its_source():
    base = Config.from_flat({'scenario.altitude_m': 12.0, 'cache.sigma': 0.3})
    user = {'scenario.altitude_m': '--set', 'cache.sigma': '--set'}
    values = figure_values('6', base, figure_base(base, 6, 'fitted', user), True, user,
                           'fitted')
    assert len(values) == len(Config.from_flat().flat())
    assert values['scenario.altitude_m'] == ('8', 'caption')
    assert values['radio.source_power_w'] == ('2, 6, 10', 'swept')
    assert values['cache.sigma'] == ('0.3', '--set')
    assert values['radio.path_loss_exponent'] == ('2.3276', 'assumption (fitted)')
    assert values['harvest.model'][1] == 'column'
    assert values['radio.bandwidth_hz'] == ('1e+06', 'default')


def test_fit_is_a_named_target_outside_all():
    assert 'fit' not in parse_selection('all')
    assert parse_selection('7,fit') == ['7', 'fit']


def test_cli_warns_about_an_overridden_set_and_reports_every_value(tmp_path, capsys):
    """``--figure 2`` plans nothing: the warning names the key, the report lists values."""
    out = tmp_path / 'out'
    assert uavbc_main(['reproduce', '--figure', '2', '--out', str(out),
                       '--set', 'harvest.efficiency=0.9', '--set', 'radio.bandwidth_hz=2e6',
                       '--no-progress']) == 0
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        'uavbc reproduce: warning: --set harvest.efficiency = 0.9 is overridden by fig2 '
        '(caption: 0.7)']
    report = (out / 'report.md').read_text()
    assert '## Values each figure used' in report
    assert '| harvest.efficiency | 0.7 [caption] |' in report
    assert '| radio.bandwidth_hz | 2e+06 [--set] |' in report
    used = json.loads((out / 'config_used.json').read_text())
    assert used['fig2']['harvest.efficiency'] == {'value': '0.7', 'source': 'caption'}
    assert len(used['fig2']) == len(Config.from_flat().flat())
    assert Path(out / 'fig2.png').read_bytes()[:4] == b'\x89PNG'


def test_fit_fixed_path_choice_changes_only_the_fixed_trajectory_tasks():
    """Schemes that do not fly the fixed path share one cache entry for both paths."""
    hover = Config.from_flat({'benchmark.fixed_path': 'vmax_hover'})
    even = Config.from_flat({'benchmark.fixed_path': 'evenly_spaced'})
    assert point_task(hover, FIG6, 2.0, 'LEH') == point_task(even, FIG6, 2.0, 'LEH')
    assert point_task(hover, FIG6, 2.0, 'LFTra') != point_task(even, FIG6, 2.0, 'LFTra')
