"""Drive a reproduction: plan every point of the chosen figures and write every output.

``run_reproduction`` collects the plans of all requested figures (Fig 3, Figs 4-8 and the
sensitivity grid) into one task list, runs it on a process pool with a resumable cache
(:mod:`.runner`), then writes the CSV/PNG files (:mod:`.outputs`), the Lemma 1 table
(:mod:`.lemma1`), the sensitivity table (:mod:`.sensitivity`), the fit of the unstated
inputs (:mod:`.fit`) and ``report.md`` (printed numbers beside ours, claim verdicts, every
value each figure used, tables) into the output directory.

Precedence of the values of a figure, lowest first: the project defaults, ``--config`` and
``--set`` (the base), the assumption set of ``--assumptions`` for keys the user did not set
(:func:`.figures.assumption_values`), then the figure's own caption values, swept key and
EH model, which always win (:func:`overridden_settings` warns about each user key they
replace).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from . import claims as cl
from . import fit as ft
from .figures import (assumption_values, COLUMN_SCHEMES, FIG2, FIG3, FIGURE_NUMBERS,
                      FIT_GROUPS, printed_points, SWEEP_FIGURES, SweepFigure)
from .lemma1 import LEMMA1_CSV_HEADER, lemma1_csv_rows, lemma1_table
from .outputs import harvest_curves, write_csv, write_fig2, write_fig3, write_sweep
from .runner import code_version, PointCache, PointTask, run_points
from .sensitivity import ALPHAS, NOISE_OPTIONS, point_task, sensitivity_tasks, \
    write_sensitivity
from ..core.config import Config, SCHEMA

#: what ``--figure all`` runs besides the figure numbers.
EXTRA_TARGETS = ('lemma1', 'sensitivity')
ALL_TARGETS = tuple(str(n) for n in FIGURE_NUMBERS) + EXTRA_TARGETS
#: targets only run when named: the fit re-plans the printed points many times.
NAMED_TARGETS = ('fit',)
#: radius around w_s within which Fig 3 counts the UB's dwell time [m].
SOURCE_RADIUS_M = 1.0
#: input power below which Fig 2's text says the EH models agree [W].
AGREE_BELOW_W = 4.0e-3


def parse_selection(text: str) -> list[str]:
    """``'all'``, a figure number, ``lemma1``, ``sensitivity``, ``fit`` or a comma list.

    Raises ValueError naming the bad item.
    """
    items = [t.strip().lower() for t in text.split(',') if t.strip()]
    if not items:
        raise ValueError('--figure must name a figure, got {!r}'.format(text))
    out: list[str] = []
    for item in items:
        if item == 'all':
            out.extend(ALL_TARGETS)
        elif item in ALL_TARGETS + NAMED_TARGETS:
            out.append(item)
        else:
            raise ValueError('--figure must be one of {} or all, got {!r}'.format(
                ', '.join(ALL_TARGETS + NAMED_TARGETS), item))
    return list(dict.fromkeys(out))


@dataclasses.dataclass
class Reproduction:
    """What a run wrote and concluded."""

    out_dir: Path
    paths: list[Path] = dataclasses.field(default_factory=list)
    claims: list[cl.Claim] = dataclasses.field(default_factory=list)
    sensitivity: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    printed: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    lemma1_rows: list[list[str]] = dataclasses.field(default_factory=list)
    fits: dict[str, list[ft.AlphaFit]] = dataclasses.field(default_factory=dict)
    warnings: list[str] = dataclasses.field(default_factory=list)
    values: dict[str, dict[str, tuple[str, str]]] = dataclasses.field(default_factory=dict)
    computed: int = 0
    cached: int = 0


def figure_base(base: Config, number: int, assumptions: str,
                user_keys: Mapping[str, str]) -> Config:
    """Return the base of figure ``number``: the assumption set on the keys not user-set."""
    return base.updated({k: v for k, v in assumption_values(number, assumptions).items()
                         if k not in user_keys})


def figure_fixed(target: str) -> dict[str, tuple[Any, str]]:
    """Keys a target sets itself: ``{key: (value or None when it varies, why)}``."""
    columns = (None, 'one EH model per scheme column')
    if target == '2':
        return dict({k: (v, 'caption') for k, v in FIG2.fixed.items()},
                    **{'harvest.model': (None, 'both EH models')})
    if target == '3':
        return dict({k: (v, 'caption') for k, v in FIG3.fixed.items()},
                    **{'scenario.duration_s': (None, 'T = 6 s and 20 s'),
                       'harvest.model': columns})
    if target.isdigit() and int(target) in SWEEP_FIGURES:
        fig = SWEEP_FIGURES[int(target)]
        return dict({k: (v, 'caption') for k, v in fig.fixed.items()},
                    **{fig.sweep_key: (None, 'swept'), 'harvest.model': columns})
    if target in ('sensitivity', 'fit'):
        out: dict[str, tuple[Any, str]] = {}
        for number in sorted({p[0].number for p in printed_points()}):
            for key, (value, why) in figure_fixed(str(number)).items():
                if key in out and out[key][0] != value:
                    value = None
                out[key] = (value, why)
        grid = 'swept (sensitivity grid)' if target == 'sensitivity' else 'fitted'
        out['radio.path_loss_exponent'] = (None, grid)
        if target == 'sensitivity':
            out['radio.uplink_noise_normalised'] = (None, grid)
        return out
    return {}


def overridden_settings(selection: Sequence[str], base: Config,
                        user_keys: Mapping[str, str]) -> list[str]:
    """One warning per user-set key that a selected target replaces by another value.

    ``user_keys`` maps each key given by ``--set`` or ``--config`` to where it came from.
    """
    out = []
    for key, origin in user_keys.items():
        where = []
        for target in selection:
            fixed = figure_fixed(target).get(key)
            if fixed is None:
                continue
            value, why = fixed
            if value is None or value != base.get(key):
                name = target if not target.isdigit() else 'fig' + target
                where.append('{} ({})'.format(name, why if value is None else
                                              '{}: {}'.format(why, _text(value))))
        if where:
            out.append('warning: {} {} = {} is overridden by {}'.format(
                origin, key, _text(base.get(key)), ', '.join(where)))
    return out


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return '{:g}'.format(value)
    if isinstance(value, (list, tuple)):
        return '[{}]'.format(', '.join(_text(v) for v in value))
    return str(value)


def figure_values(target: str, base: Config, fig_base: Config, quick: bool,
                  user_keys: Mapping[str, str], assumptions: str
                  ) -> dict[str, tuple[str, str]]:
    """Every configuration value a figure used: ``{key: (value text, source)}``.

    Sources: ``caption``, ``swept``, ``column`` (one EH model per scheme column),
    ``assumption`` (the ``--assumptions`` set), ``--set``/``--config`` and ``default``.
    """
    number = int(target)
    fixed = figure_fixed(target)
    assumed = assumption_values(number, assumptions)
    default = Config.from_flat()
    swept = {}
    if number in SWEEP_FIGURES:
        fig = SWEEP_FIGURES[number]
        swept[fig.sweep_key] = ', '.join('{:g}'.format(v * fig.to_config)
                                         for v in fig.sweep_values(quick))
    elif number == 3:
        swept['scenario.duration_s'] = ', '.join('{:g}'.format(t) for t in FIG3.durations_s)
    out = {}
    for key in SCHEMA:
        if key in swept:
            out[key] = (swept[key], 'swept')
        elif key == 'harvest.model':
            out[key] = ('linear, nonlinear', 'column')
        elif key in fixed:
            out[key] = (_text(fixed[key][0]), 'caption')
        elif key in assumed and key not in user_keys:
            out[key] = (_text(fig_base.get(key)), 'assumption ({})'.format(assumptions))
        elif key in user_keys:
            out[key] = (_text(base.get(key)), user_keys[key].split(' ')[0])
        else:
            out[key] = (_text(default.get(key)), 'default')
    return out


def _sweep_tasks(base: Config, fig: SweepFigure, quick: bool
                 ) -> dict[tuple[float, str], PointTask]:
    return {(value, column): point_task(base, fig, value, column)
            for value in fig.sweep_values(quick) for column in fig.columns}


def _fig3_tasks(base: Config) -> dict[tuple[float, str], PointTask]:
    return {(duration_s, column): PointTask.make(
        base.updated(dict(FIG3.overrides(duration_s),
                          **{'harvest.model': COLUMN_SCHEMES[column][0]})),
        COLUMN_SCHEMES[column][1])
        for duration_s in FIG3.durations_s for column in FIG3.columns}


def run_reproduction(selection: Sequence[str], out_dir: Path, base: Config, quick: bool,
                     jobs: int, progress: bool = True, use_cache: bool = True,
                     seed: int = 0, assumptions: str = 'fitted',
                     user_keys: Mapping[str, str] | None = None,
                     plots: bool = True) -> Reproduction:
    """Plan, write and check every target of ``selection`` (see :func:`parse_selection`).

    ``assumptions`` picks the unstated inputs (:data:`.figures.ASSUMPTION_SETS`);
    ``user_keys`` maps the keys given by ``--set``/``--config`` to their origin: they win
    over the assumption set, and the figures' own values win over them (with a warning in
    ``Reproduction.warnings``).  ``plots=False`` writes every file but the PNGs.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    user_keys = dict(user_keys or {})
    rep = Reproduction(out_dir)
    rep.warnings = overridden_settings(selection, base, user_keys)
    version = code_version()
    cache = PointCache(out_dir / '.cache', version) if use_cache else None
    bases = {n: figure_base(base, n, assumptions, user_keys) for n in FIGURE_NUMBERS}
    # the sensitivity grid and the fit vary alpha themselves; the rest as under alpha2
    grid_base = figure_base(base, 0, 'alpha2', user_keys)

    groups: dict[str, dict[Any, PointTask]] = {}
    if '3' in selection:
        groups['3'] = _fig3_tasks(bases[3])
    for number, fig in SWEEP_FIGURES.items():
        if str(number) in selection:
            groups[str(number)] = _sweep_tasks(bases[number], fig, quick)
    if 'sensitivity' in selection:
        groups['sensitivity'] = sensitivity_tasks(grid_base, quick)
    every = [t for group in groups.values() for t in group.values()]
    before = sum(1 for t in dict.fromkeys(every) if cache is not None and cache.load(t))
    done = run_points(every, cache, jobs, progress=progress, label='plans')
    rep.cached, rep.computed = before, len(done) - before

    for target in selection:
        if target.isdigit():
            rep.values[target] = figure_values(target, base, bases[int(target)], quick,
                                               user_keys, assumptions)
    if '2' in selection:
        rep.paths += write_fig2(FIG2, bases[2], out_dir, plots)
        rep.claims.append(_fig2_claim(bases[2]))
    if '3' in selection:
        summaries = {k: done[t] for k, t in groups['3'].items()}
        rep.paths += write_fig3(FIG3, bases[3], summaries, out_dir, plots)
        rep.claims += _fig3_claims(bases[3], summaries)
    for number, fig in SWEEP_FIGURES.items():
        if str(number) not in selection:
            continue
        values = fig.sweep_values(quick)
        summaries = {k: done[t] for k, t in groups[str(number)].items()}
        rep.paths += write_sweep(fig, values, summaries, out_dir, plots)
        table = {c: [summaries[v, c]['served_bits'] / 1e6 for v in values]
                 for c in fig.columns}
        rep.claims += _sweep_claims(fig, bases[number], values, table)
        for (value, column), paper in fig.printed.items():
            if value in values:
                ours = summaries[value, column]['served_bits'] / 1e6
                rep.printed.append({'figure': number, 'swept': fig.sweep_name, 'value': value,
                                    'column': column, 'paper_Mbit': paper, 'ours_Mbit': ours,
                                    'ratio': ours / paper,
                                    'status': summaries[value, column]['status']})
    if 'sensitivity' in selection:
        paths, rep.sensitivity = write_sensitivity(
            grid_base, {k: done[t] for k, t in groups['sensitivity'].items()}, out_dir, quick)
        rep.paths += paths
    if 'fit' in selection:
        for group in FIT_GROUPS:
            rep.fits[group] = ft.fit_group(grid_base, group, cache, jobs, user_keys,
                                           progress=progress)
        rep.paths += ft.write_fit(rep.fits, out_dir)
    if 'lemma1' in selection:
        rows = lemma1_table(base, np.random.default_rng(seed),
                            samples=50000 if quick else 400000)
        rep.lemma1_rows = lemma1_csv_rows(rows)
        path = out_dir / 'lemma1.csv'
        write_csv(path, LEMMA1_CSV_HEADER, rep.lemma1_rows)
        rep.paths.append(path)
    if rep.printed:
        path = out_dir / 'printed_numbers.csv'
        write_csv(path, ('figure', 'swept', 'value', 'column', 'paper_Mbit', 'ours_Mbit',
                         'ratio', 'status'),
                  [[p['figure'], p['swept'], '{:g}'.format(p['value']), p['column'],
                    '{:.4f}'.format(p['paper_Mbit']), '{:.4f}'.format(p['ours_Mbit']),
                    '{:.4f}'.format(p['ratio']), p['status']] for p in rep.printed])
        rep.paths.append(path)
    if rep.claims:
        path = out_dir / 'claims.csv'
        write_csv(path, ('figure', 'claim', 'holds', 'detail'),
                  [[c.figure, c.claim, str(c.holds).lower(), c.detail] for c in rep.claims])
        rep.paths.append(path)
    if rep.values:
        path = out_dir / 'config_used.json'
        path.write_text(json.dumps({'fig' + t: {k: {'value': v, 'source': src}
                                                for k, (v, src) in values.items()}
                                    for t, values in rep.values.items()}, indent=1) + '\n')
        rep.paths.append(path)
    path = out_dir / 'report.md'
    path.write_text(report_markdown(rep, base, quick, version, assumptions))
    rep.paths.append(path)
    return rep


def _fig2_claim(base: Config) -> cl.Claim:
    """Check that the EH models agree up to about 4 mW input and part above (Fig 2)."""
    p_in_w, linear_j, nonlinear_j = harvest_curves(FIG2, base)
    low = p_in_w <= AGREE_BELOW_W + 1e-12
    at_knee = float(np.interp(AGREE_BELOW_W, p_in_w, linear_j))
    low_gap = float(np.max(np.abs(linear_j[low] - nonlinear_j[low]))) / at_knee
    high_ratio = float(nonlinear_j[-1] / linear_j[-1])
    return cl.Claim('fig2', 'LEH and NLEH agree up to about 4 mW input and part above',
                    low_gap <= 0.2 and high_ratio <= 0.5,
                    'largest |E_L - E_NL| up to 4 mW = {:.3f} x E_L(4 mW); E_NL / E_L at {:g} '
                    'mW = {:.3f}'.format(low_gap, p_in_w[-1] * 1e3, high_ratio))


def _fig3_claims(base: Config, summaries: dict[tuple[float, str], dict[str, Any]]
                 ) -> list[cl.Claim]:
    """Check that the UB heads for the source, more so for larger T (Fig 3)."""
    source = np.asarray(base.scenario.source_xy_m)
    slot_s = FIG3.fixed['scenario.slot_s']
    out = []
    for column in FIG3.columns:
        dist = [np.linalg.norm(np.asarray(summaries[t, column]['q_xy_m']) - source, axis=1)
                for t in FIG3.durations_s]
        closest = [float(np.min(d)) for d in dist]
        dwell = [float(np.sum(d <= SOURCE_RADIUS_M)) * slot_s for d in dist]
        holds = all(b <= a + 0.01 for a, b in zip(closest, closest[1:])) and \
            all(b > a for a, b in zip(dwell, dwell[1:]))
        out.append(cl.Claim(
            'fig3', '{}: the UB heads for the source, more so for larger T'.format(column),
            holds, '; '.join('T = {:g} s: closest {:.2f} m, {:.1f} s within {:g} m of w_s'.format(
                t, c, w, SOURCE_RADIUS_M) for t, c, w in zip(FIG3.durations_s, closest, dwell))))
    return out


def _sweep_claims(fig: SweepFigure, base: Config, values: Sequence[float],
                  table: cl.Table) -> list[cl.Claim]:
    name = fig.name
    out = [cl.proposed_dominates(name, table), cl.linear_dominates(name, table)]
    cfgs = [base.updated(fig.overrides(v)) for v in values]
    cached = [c.cache.sigma * c.cache.demand_bits / 1e6 for c in cfgs]
    pairs = [('LEH', 'LNC'), ('NLEH', 'NLNC')]
    if fig.number == 4:
        out += [cl.increasing(name, table, 'T'), cl.linear_growth(name, values, table),
                cl.gap_equals(name, table, pairs, cached,
                              'LEH - LNC = NLEH - NLNC = sigma S')]
    elif fig.number == 5:
        out += [cl.flat(name, table, ('LNC', 'NLNC'), 'S'),
                cl.saturates(name, values, {'NLEH': table['NLEH']}, 'S (NLEH)'),
                cl.gap_equals(name, table, pairs, cached,
                              'LEH - LNC = NLEH - NLNC = sigma S (grows with S)')]
    elif fig.number == 6:
        out += [cl.increasing(name, table, 'P_s')]
    elif fig.number == 7:
        out += [cl.flat(name, table, ('LNC', 'NLNC'), 'sigma'),
                cl.gap_equals(name, table, pairs, cached,
                              'LEH - LNC = NLEH - NLNC = sigma S')]
    elif fig.number == 8:
        small = [i for i, v in enumerate(values) if v <= 0.4 + 1e-9]
        sub = {c: [table[c][i] for i in small] for c in table}
        out += [cl.increasing(name, table, 'eta_max'),
                cl.saturates(name, values, table, 'eta_max'),
                cl.gap_equals(name, sub, pairs, [0.0] * len(small),
                              'LNC = LEH and NLNC = NLEH for eta_max <= 0.4'),
                cl.gap_equals(name, table, pairs, cached,
                              'LEH - LNC = NLEH - NLNC = sigma S')]
    return out


def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(str(c) for c in row) + ' |' for row in rows]
    return '\n'.join(lines) + '\n'


def report_markdown(rep: Reproduction, base: Config, quick: bool, version: str,
                    assumptions: str = 'fitted') -> str:
    """Markdown summary of a run: assumptions, printed numbers, claims, values and tables."""
    def listed(number: int) -> str:
        return ', '.join('{} = {}'.format(k, _text(v))
                         for k, v in assumption_values(number, assumptions).items())

    sets = '; '.join('{}: {}'.format(group, listed(numbers[0]))
                     for group, numbers in FIT_GROUPS.items())
    parts = ['# Reproduction report\n',
             '{} run, code version `{}`; {} plans computed, {} from the cache.\n'.format(
                 'Quick' if quick else 'Full', version, rep.computed, rep.cached),
             "Assumption set `{}` (unstated inputs, under each figure's own values and any "
             '--set/--config key): {}; Figs 2-3: {}. Throughput = bits delivered over the '
             'backscatter link + sigma S (sigma = 0 for LNC/NLNC). Every value each figure '
             'used is listed under "Values each figure used".\n'.format(
                 assumptions, sets, listed(3))]
    if rep.warnings:
        parts += ['## Warnings\n', '\n'.join('- ' + w for w in rep.warnings) + '\n']
    if rep.printed:
        parts += ['## Numbers printed in the paper beside ours\n', _md_table(
            ('figure', 'point', 'scheme', 'paper [Mbit]', 'ours [Mbit]', 'ours / paper',
             'status'),
            [['Fig. {}'.format(p['figure']), '{} = {:g}'.format(p['swept'], p['value']),
              p['column'], '{:.4f}'.format(p['paper_Mbit']), '{:.4f}'.format(p['ours_Mbit']),
              '{:.3f}'.format(p['ratio']), p['status']] for p in rep.printed])]
    if rep.claims:
        parts += ['## Trend claims\n', _md_table(
            ('figure', 'claim', 'holds', 'detail'),
            [[c.figure, c.claim, 'yes' if c.holds else '**no**', c.detail]
             for c in rep.claims])]
    if rep.sensitivity:
        best = rep.sensitivity[0]
        parts += ['## Sensitivity to alpha and the uplink-noise option\n',
                  'Grid: alpha in {{{}}} x uplink_noise_normalised in {{{}}}; score = mean '
                  '|ln(ours / paper)| over the printed numbers. Closest: alpha = {:g}, '
                  'uplink_noise_normalised = {}.\n'.format(
                      ', '.join('{:g}'.format(a) for a in ALPHAS),
                      ', '.join(str(n).lower() for n in NOISE_OPTIONS), best['alpha'],
                      str(best['uplink_noise_normalised']).lower()),
                  _md_table(('rank', 'alpha', 'uplink_noise_normalised', 'mean |ln ratio|',
                             'max |ln ratio|', 'typical factor'),
                            [[i + 1, '{:g}'.format(r['alpha']),
                              str(r['uplink_noise_normalised']).lower(),
                              '{:.3f}'.format(r['mean_abs_log_ratio']),
                              '{:.3f}'.format(r['max_abs_log_ratio']),
                              '{:.2f}'.format(math.exp(r['mean_abs_log_ratio']))]
                             for i, r in enumerate(rep.sensitivity)])]
    if rep.lemma1_rows:
        parts += ['## Lemma 1 against Monte Carlo\n',
                  _md_table(LEMMA1_CSV_HEADER, rep.lemma1_rows)]
    if rep.fits:
        parts += ft.fit_markdown(rep.fits)
    if rep.values:
        targets = list(rep.values)
        parts += ['## Values each figure used\n',
                  'Each cell: value [source]; sources: caption, swept, column (one EH model '
                  'per scheme column), assumption, --set/--config, default.\n',
                  _md_table(['key'] + ['Fig. ' + t for t in targets],
                            [[key] + ['{} [{}]'.format(*rep.values[t][key]) for t in targets]
                             for key in SCHEMA])]
    parts += ['## Files\n', '\n'.join('- `{}`'.format(p.name) for p in rep.paths) + '\n']
    return '\n'.join(parts)
