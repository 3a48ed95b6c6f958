"""Re-plan the points whose values the paper prints under other assumptions.

The paper does not give the path-loss exponent alpha, and its uplink SNR has no noise term
(docs/model.md).  For every printed number (Figs 4, 6 and 7) this module plans the same
point for alpha in :data:`ALPHAS` and both settings of ``radio.uplink_noise_normalised``,
and scores each assumption set by the mean absolute log ratio to the printed numbers
(0 is a perfect match; 0.1 is about 10 % off on average).  A quick run re-plans only the
Fig 7 points.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from .figures import COLUMN_SCHEMES, printed_points, SweepFigure
from .outputs import write_csv
from .runner import PointTask
from ..core.config import Config, SCHEMA

ALPHAS = (2.0, 2.2, 2.5)
NOISE_OPTIONS = (True, False)
#: the figure whose printed points a quick run re-plans.
QUICK_FIGURE = 7

Point = tuple[float, bool, int, float, str]


def point_task(base: Config, fig: SweepFigure, value: float, column: str,
               alpha: float | None = None, noise: bool | None = None) -> PointTask:
    """Task of one (figure, swept value, scheme column) point, optionally re-assumed."""
    model, scheme = COLUMN_SCHEMES[column]
    overrides = dict(fig.overrides(value), **{'harvest.model': model})
    if alpha is not None:
        overrides['radio.path_loss_exponent'] = alpha
    if noise is not None:
        overrides['radio.uplink_noise_normalised'] = noise
    if scheme != 'fixed-trajectory':
        # only that benchmark flies the fixed path: the others share one cache entry
        overrides['benchmark.fixed_path'] = SCHEMA['benchmark.fixed_path'].default
    return PointTask.make(base.updated(overrides), scheme)


def sensitivity_points(quick: bool) -> list[tuple[SweepFigure, float, str, float]]:
    """List the printed numbers the grid re-plans (only Fig 7's when quick)."""
    return [p for p in printed_points() if not quick or p[0].number == QUICK_FIGURE]


def sensitivity_tasks(base: Config, quick: bool = False) -> dict[Point, PointTask]:
    """``{(alpha, noise, figure number, value, column): task}`` for the whole grid."""
    return {(alpha, noise, fig.number, value, column):
            point_task(base, fig, value, column, alpha, noise)
            for alpha in ALPHAS for noise in NOISE_OPTIONS
            for fig, value, column, _ in sensitivity_points(quick)}


def write_sensitivity(base: Config, summaries: dict[Point, dict[str, Any]], out_dir: Path,
                      quick: bool = False) -> tuple[list[Path], list[dict[str, Any]]]:
    """``sensitivity.csv`` (every point) and ``sensitivity_summary.csv`` (one row per set).

    Returns the paths and the summary rows sorted best first.
    """
    rows, scores = [], {}
    for fig, value, column, paper_mbit in sensitivity_points(quick):
        for alpha in ALPHAS:
            for noise in NOISE_OPTIONS:
                s = summaries[alpha, noise, fig.number, value, column]
                ours = s['served_bits'] / 1e6
                ratio = ours / paper_mbit
                scores.setdefault((alpha, noise), []).append(
                    abs(math.log(max(ratio, 1e-12))))
                rows.append(['{:g}'.format(alpha), str(noise).lower(), fig.number,
                             fig.sweep_name, '{:g}'.format(value), column,
                             '{:.4f}'.format(paper_mbit), '{:.4f}'.format(ours),
                             '{:.4f}'.format(ratio), s['status']])
    summary = sorted(({'alpha': alpha, 'uplink_noise_normalised': noise,
                       'mean_abs_log_ratio': sum(v) / len(v),
                       'max_abs_log_ratio': max(v), 'points': len(v)}
                      for (alpha, noise), v in scores.items()),
                     key=lambda r: r['mean_abs_log_ratio'])
    paths = [out_dir / 'sensitivity.csv', out_dir / 'sensitivity_summary.csv']
    write_csv(paths[0], ('alpha', 'uplink_noise_normalised', 'figure', 'swept', 'value',
                         'column', 'paper_Mbit', 'ours_Mbit', 'ratio', 'status'), rows)
    write_csv(paths[1], ('rank', 'alpha', 'uplink_noise_normalised', 'mean_abs_log_ratio',
                         'max_abs_log_ratio', 'points'),
              [[i + 1, '{:g}'.format(r['alpha']), str(r['uplink_noise_normalised']).lower(),
                '{:.4f}'.format(r['mean_abs_log_ratio']),
                '{:.4f}'.format(r['max_abs_log_ratio']), r['points']]
               for i, r in enumerate(summary)])
    return paths, summary
