"""Fit the unstated inputs of each figure group to the numbers the paper prints.

The paper does not give the path-loss exponent alpha (eq. 5), and its fixed-trajectory
benchmark and tau step leave choices open.  ``uavbc reproduce --figure fit`` takes, per
figure group (:data:`.figures.FIT_GROUPS`: Fig 4; Figs 5-8), every combination of the
discrete choices of :data:`DISCRETE_CHOICES` and finds the alpha in :data:`ALPHA_BOUNDS` that
minimises the mean |ln(ours / paper)| over the group's printed numbers by golden-section
search (:func:`golden_section`).  Only the printed points are planned, through the runner's
cache, so a repeated fit takes seconds.  The best combination of a group is its fitted
assumption set (:data:`.figures.FITTED`); the report lists the residual of each number.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path
import sys
from typing import Any, Callable, Iterable, Sequence

from .figures import FIT_GROUPS, printed_points, SweepFigure
from .outputs import write_csv
from .runner import PointCache, run_points
from .sensitivity import point_task
from ..core.config import Config

#: search interval of alpha: at 2.0 every printed number is below ours, at 2.6 above.
ALPHA_BOUNDS = (2.0, 2.6)
#: golden-section stops when the bracket is this narrow.
ALPHA_TOL = 2.0e-3
#: discrete unstated inputs tried, every combination, each with its own alpha.
DISCRETE_CHOICES: dict[str, tuple[Any, ...]] = {
    'benchmark.fixed_path': ('evenly_spaced', 'vmax_hover'),
    'solver.tau_method': ('exact', 'closed_form'),
}
#: the goal: every printed number within this relative distance of ours.
WITHIN = 0.15
INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


def golden_section(f: Callable[[float], float], lo: float, hi: float, tol: float
                   ) -> tuple[float, float, list[tuple[float, float]]]:
    """Minimise a unimodal ``f`` on [lo, hi]: (x, f(x), every (x, f) evaluated in order).

    Each step keeps the part of the bracket that contains the lower of two interior points,
    which shrinks it by 1 / phi = 0.618 per evaluation, until it is narrower than ``tol``.
    The best point evaluated is returned (a minimum on a bound converges to the bound).
    """
    if not hi > lo:
        raise ValueError('golden_section needs lo < hi, got [{}, {}]'.format(lo, hi))
    trace: list[tuple[float, float]] = []

    def value(x: float) -> float:
        y = float(f(x))
        trace.append((x, y))
        return y

    a, b = float(lo), float(hi)
    c, d = b - INV_PHI * (b - a), a + INV_PHI * (b - a)
    fc, fd = value(c), value(d)
    while b - a > tol:
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - INV_PHI * (b - a)
            fc = value(c)
        else:
            a, c, fc = c, d, fd
            d = a + INV_PHI * (b - a)
            fd = value(d)
    for x in (a, b):  # the bounds themselves, for a minimum at the edge of the interval
        if x in (lo, hi):
            value(x)
    best = min(trace, key=lambda item: item[1])
    return best[0], best[1], trace


@dataclasses.dataclass(frozen=True)
class PrintedPoint:
    """A number the paper prints: figure, swept value (shown unit), scheme column, Mbit."""

    figure: SweepFigure
    value: float
    column: str
    paper_mbit: float


@dataclasses.dataclass
class AlphaFit:
    """The alpha fitted under one assumption set, its score and each point's residual."""

    choices: dict[str, Any]
    alpha: float
    score: float
    max_abs_log_ratio: float
    trace: list[tuple[float, float]]
    points: list[dict[str, Any]]

    @property
    def within(self) -> int:
        """Count the printed numbers within :data:`WITHIN` of ours."""
        return sum(1 for p in self.points if p['within'])


def group_points(group: str) -> list[PrintedPoint]:
    """List the printed numbers of a figure group of :data:`FIT_GROUPS`."""
    numbers = FIT_GROUPS[group]
    return [PrintedPoint(fig, value, column, mbit) for fig, value, column, mbit
            in printed_points() if fig.number in numbers]


def score(ratios: Sequence[float]) -> float:
    """Mean |ln(ours / paper)| (0 is exact; 0.14 is a typical factor of 1.15)."""
    return sum(abs(math.log(max(r, 1e-12))) for r in ratios) / len(ratios)


def _evaluate(base: Config, points: Sequence[PrintedPoint], alpha: float,
              cache: PointCache | None, jobs: int) -> list[dict[str, Any]]:
    tasks = [point_task(base, p.figure, p.value, p.column, alpha=alpha) for p in points]
    done = run_points(tasks, cache, jobs, progress=False)
    rows = []
    for p, task in zip(points, tasks):
        summary = done[task]
        ours = summary['served_bits'] / 1e6
        ratio = ours / p.paper_mbit
        rows.append({'figure': p.figure.number, 'swept': p.figure.sweep_name,
                     'value': p.value, 'column': p.column, 'paper_Mbit': p.paper_mbit,
                     'ours_Mbit': ours, 'ratio': ratio, 'residual': ratio - 1.0,
                     'within': abs(ratio - 1.0) <= WITHIN, 'status': summary['status']})
    return rows


def fit_alpha(base: Config, points: Sequence[PrintedPoint], cache: PointCache | None,
              jobs: int = 1, bounds: tuple[float, float] = ALPHA_BOUNDS,
              tol: float = ALPHA_TOL, choices: dict[str, Any] | None = None) -> AlphaFit:
    """Alpha minimising the mean |ln(ours / paper)| over ``points``, with ``base`` otherwise."""
    memo: dict[float, list[dict[str, Any]]] = {}

    def objective(alpha: float) -> float:
        memo[alpha] = _evaluate(base, points, alpha, cache, jobs)
        return score([r['ratio'] for r in memo[alpha]])

    alpha, best, trace = golden_section(objective, bounds[0], bounds[1], tol)
    rows = memo[alpha]
    return AlphaFit(dict(choices or {}), alpha, best,
                    max(abs(math.log(max(r['ratio'], 1e-12))) for r in rows), trace, rows)


def choice_sets(user_keys: Iterable[str], base: Config) -> list[dict[str, Any]]:
    """Every combination of :data:`DISCRETE_CHOICES`; a key the user set keeps its value."""
    fixed = set(user_keys)
    axes = [[(key, base.get(key))] if key in fixed else [(key, v) for v in values]
            for key, values in DISCRETE_CHOICES.items()]
    return [dict(combo) for combo in itertools.product(*axes)]


def fit_group(base: Config, group: str, cache: PointCache | None, jobs: int,
              user_keys: Iterable[str] = (), progress: bool = True) -> list[AlphaFit]:
    """Fit alpha under every discrete choice set for ``group``; best (lowest score) first."""
    points = group_points(group)
    fits = []
    for choices in choice_sets(user_keys, base):
        fit = fit_alpha(base.updated(choices), points, cache, jobs, choices=choices)
        fits.append(fit)
        if progress:
            print('fit {}: {} -> alpha = {:.4f}, mean |ln ratio| = {:.4f} ({} evaluations)'
                  .format(group, ', '.join('{}={}'.format(k, v) for k, v in choices.items()),
                          fit.alpha, fit.score, len(fit.trace)), file=sys.stderr, flush=True)
    return sorted(fits, key=lambda f: f.score)


def _choice_text(choices: dict[str, Any]) -> str:
    return ', '.join('{} = {}'.format(k, v) for k, v in choices.items())


def write_fit(fits: dict[str, list[AlphaFit]], out_dir: Path) -> list[Path]:
    """Write ``fit.csv``, ``fit_points.csv`` and ``fit_trace.csv``; return their paths.

    ``fit.csv``: one row per group and choice set, best first; ``fit_points.csv``: the
    residual of every printed number under each; ``fit_trace.csv``: every alpha tried.
    """
    keys = list(DISCRETE_CHOICES)
    summary, points, trace = [], [], []
    for group, ranked in fits.items():
        for rank, fit in enumerate(ranked, start=1):
            choice = [str(fit.choices.get(k, '')) for k in keys]
            summary.append([group, rank] + choice + [
                '{:.4f}'.format(fit.alpha), '{:.4f}'.format(fit.score),
                '{:.4f}'.format(fit.max_abs_log_ratio), fit.within, len(fit.points),
                len(fit.trace)])
            for p in fit.points:
                points.append([group, rank] + choice + [
                    '{:.4f}'.format(fit.alpha), p['figure'], p['swept'],
                    '{:g}'.format(p['value']), p['column'], '{:.4f}'.format(p['paper_Mbit']),
                    '{:.4f}'.format(p['ours_Mbit']), '{:.4f}'.format(p['ratio']),
                    '{:+.1f}'.format(100.0 * p['residual']), str(p['within']).lower(),
                    p['status']])
            for alpha, value in fit.trace:
                trace.append([group] + choice + ['{:.5f}'.format(alpha),
                                                 '{:.5f}'.format(value)])
    paths = [out_dir / 'fit.csv', out_dir / 'fit_points.csv', out_dir / 'fit_trace.csv']
    write_csv(paths[0], ['group', 'rank'] + keys + [
        'alpha', 'mean_abs_log_ratio', 'max_abs_log_ratio', 'within_15pct', 'points',
        'evaluations'], summary)
    write_csv(paths[1], ['group', 'rank'] + keys + [
        'alpha', 'figure', 'swept', 'value', 'column', 'paper_Mbit', 'ours_Mbit', 'ratio',
        'residual_pct', 'within_15pct', 'status'], points)
    write_csv(paths[2], ['group'] + keys + ['alpha', 'mean_abs_log_ratio'], trace)
    return paths


def fit_markdown(fits: dict[str, list[AlphaFit]]) -> list[str]:
    """Report section: the best set of each group and the residual of each printed number."""
    parts = ['## Fit of the unstated inputs\n',
             'Per figure group, alpha in [{:g}, {:g}] by golden-section search (to {:g}) under '
             'each combination of {}; score = mean |ln(ours / paper)| over the printed '
             'numbers; goal: every number within {:.0f} %.\n'.format(
                 ALPHA_BOUNDS[0], ALPHA_BOUNDS[1], ALPHA_TOL,
                 ' x '.join('{} in {{{}}}'.format(k, ', '.join(str(v) for v in vals))
                            for k, vals in DISCRETE_CHOICES.items()), 100 * WITHIN)]
    for group, ranked in fits.items():
        parts.append('### {}\n'.format(group))
        lines = ['| rank | ' + ' | '.join(DISCRETE_CHOICES) + ' | alpha | mean abs ln ratio | '
                 'within 15 % |', '|' + '---|' * (len(DISCRETE_CHOICES) + 4)]
        for rank, fit in enumerate(ranked, start=1):
            lines.append('| {} | {} | {:.4f} | {:.4f} | {} of {} |'.format(
                rank, ' | '.join(str(fit.choices.get(k, '')) for k in DISCRETE_CHOICES),
                fit.alpha, fit.score, fit.within, len(fit.points)))
        parts.append('\n'.join(lines) + '\n')
        best = ranked[0]
        rows = ['| point | scheme | paper [Mbit] | ours [Mbit] | residual | within 15 % |',
                '|---|---|---|---|---|---|']
        for p in best.points:
            rows.append('| Fig. {} {} = {:g} | {} | {:.4f} | {:.4f} | {:+.1f} % | {} |'.format(
                p['figure'], p['swept'], p['value'], p['column'], p['paper_Mbit'],
                p['ours_Mbit'], 100 * p['residual'], 'yes' if p['within'] else '**no**'))
        head = 'Best: {}, alpha = {:.4f}.\n\n'.format(_choice_text(best.choices), best.alpha)
        parts.append(head + '\n'.join(rows) + '\n')
    return parts
