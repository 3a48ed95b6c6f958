"""CSV and PNG files of the reproduction, one set per figure.

Sweep figures (4-8) write ``figN.csv`` (served Mbit: delivered + sigma S, the paper's
plotted metric), ``figN_delivered.csv`` (Mbit over the backscatter link, the objective
P1:a), both with one ``<scheme>_Mbit`` column per scheme, and ``figN_status.csv`` (planner
status per point: ``optimal``, ``max_iterations``, ``time_limit``, or ``infeasible`` when a
constraint, usually the demand S of (P1:c), cannot be met; the value is then the best
achievable one).  ``figN.png`` has the absolute values on top and, below, the gain of each
proposed scheme over each of its benchmarks in %, where the absolute curves overlap.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Sequence

from matplotlib.figure import Figure
import numpy as np

from .figures import (HarvestFigure, LINEAR_COLUMNS, NONLINEAR_COLUMNS, PROPOSED_OF,
                      SweepFigure, TrajectoryFigure)
from ..core.config import Config
from ..core.model import harvest_power_from_input_w, Scenario

#: line style per scheme suffix (same style in the linear and the non-linear panel).
STYLES = {'EH': ('tab:red', 'o', '-'), 'NC': ('tab:blue', 's', '--'),
          'FTau': ('tab:green', '^', '-.'), 'FTra': ('tab:purple', 'D', ':')}
FEASIBLE_STATUSES = ('optimal', 'max_iterations', 'time_limit', 'cancelled')
#: unit suffix of the scheme columns of figN.csv and figN_delivered.csv.
MBIT_SUFFIX = '_Mbit'


def _style(column: str) -> tuple[str, str, str]:
    return STYLES[column[2:] if column.startswith('NL') else column[1:]]


def write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    """Write one CSV file with a header row."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows)


def read_csv(path: Path) -> list[dict[str, str]]:
    """Rows of a CSV file as dicts keyed by the header."""
    with Path(path).open(newline='') as handle:
        return list(csv.DictReader(handle))


def _fmt(value: float) -> str:
    return '{:.6f}'.format(value)


def _shown(value: float) -> str:
    return '{:g}'.format(value)


# --- Fig 2 -------------------------------------------------------------------------------
def harvest_curves(fig: HarvestFigure, base: Config) -> tuple[np.ndarray, np.ndarray,
                                                              np.ndarray]:
    """Input power [W] and harvested energy [J] of the linear and sigmoid models (eq. 7).

    E = (1 - tau) delta_t P_h(P_in) with the caption's tau and delta_t.
    """
    p_in_w = np.asarray(fig.input_power_mw) * 1e-3
    energies = []
    for model in ('linear', 'nonlinear'):
        sc = Scenario.from_config(base.updated(dict(fig.fixed, **{'harvest.model': model})))
        energies.append((1.0 - fig.tau) * fig.slot_s * harvest_power_from_input_w(sc, p_in_w))
    return p_in_w, energies[0], energies[1]


def write_fig2(fig: HarvestFigure, base: Config, out_dir: Path,
               plots: bool = True) -> list[Path]:
    """``fig2.csv`` and (``plots``) ``fig2.png``: harvested energy versus input power."""
    p_in_w, linear_j, nonlinear_j = harvest_curves(fig, base)
    csv_path = out_dir / 'fig2.csv'
    write_csv(csv_path, ('input_power_mW', 'linear_mJ', 'nonlinear_mJ'),
              [[_shown(p * 1e3), _fmt(a * 1e3), _fmt(b * 1e3)]
               for p, a, b in zip(p_in_w, linear_j, nonlinear_j)])
    if not plots:
        return [csv_path]
    figure = Figure(figsize=(7.0, 4.2))
    ax = figure.subplots()
    ax.plot(p_in_w * 1e3, linear_j * 1e3, 'r-', marker='o', markevery=10,
            label=r'linear EH (eq. 7a), $\mu$ = {:g}'.format(fig.fixed['harvest.efficiency']))
    ax.plot(p_in_w * 1e3, nonlinear_j * 1e3, 'b--', marker='s', markevery=10,
            label='non-linear EH (eq. 7b)')
    ax.set_xlabel(r'input power $P_s\,\mathbb{E}[|h_{su}|^2]$ [mW]')
    ax.set_ylabel('harvested energy [mJ]')
    ax.set_title('Fig. 2: ' + fig.caption, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend()
    figure.tight_layout()
    png_path = out_dir / 'fig2.png'
    figure.savefig(png_path, dpi=110)
    return [csv_path, png_path]


# --- Fig 3 -------------------------------------------------------------------------------
def write_fig3(fig: TrajectoryFigure, base: Config,
               summaries: dict[tuple[float, str], dict[str, Any]], out_dir: Path,
               plots: bool = True) -> list[Path]:
    """``fig3.csv`` (trajectories), ``fig3_status.csv`` and (``plots``) ``fig3.png``."""
    rows, status_rows = [], []
    for duration_s in fig.durations_s:
        status_rows.append([_shown(duration_s)] + [summaries[duration_s, c]['status']
                                                   for c in fig.columns])
        for column in fig.columns:
            s = summaries[duration_s, column]
            slot_s = fig.fixed['scenario.slot_s']
            for n, ((x, y), tau, eta) in enumerate(zip(s['q_xy_m'], s['tau'], s['eta'])):
                rows.append([_shown(duration_s), column, n, '{:.4f}'.format(n * slot_s),
                             '{:.6f}'.format(x), '{:.6f}'.format(y), '{:.6f}'.format(tau),
                             '{:.6f}'.format(eta)])
    paths = [out_dir / 'fig3.csv', out_dir / 'fig3_status.csv', out_dir / 'fig3.png']
    write_csv(paths[0], ('T_s', 'scheme', 'n', 't_s', 'x_m', 'y_m', 'tau', 'eta'), rows)
    write_csv(paths[1], ('T_s',) + tuple(fig.columns), status_rows)
    if not plots:
        return paths[:2]
    cfg = base.updated(fig.fixed)
    slot_s = fig.fixed['scenario.slot_s']
    source, dest = cfg.scenario.source_xy_m, cfg.scenario.destination_xy_m
    start, end = cfg.scenario.start_xy_m, cfg.scenario.end_xy_m
    figure = Figure(figsize=(12.0, 5.0))
    axes = figure.subplots(1, len(fig.durations_s))
    for letter, ax, duration_s in zip('abcdefgh', np.atleast_1d(axes), fig.durations_s):
        styles = (('tab:red', 'o', '-', 0.6), ('tab:blue', 's', '--', -0.9))
        for column, (color, marker, line, text_dy) in zip(fig.columns, styles):
            q = np.asarray(summaries[duration_s, column]['q_xy_m'])
            ax.plot(q[:, 0], q[:, 1], color=color, marker=marker, linestyle=line,
                    markersize=3.0, label='{} (one marker per slot)'.format(column),
                    alpha=0.8)
            for (x, y), slots in hover_spots(q):
                ax.plot(x, y, marker='o', markersize=4 + 2 * np.sqrt(slots), color=color,
                        markerfacecolor='none', linestyle='none')
                ax.annotate('{:.1f} s'.format(slots * slot_s), (x, y), color=color,
                            xytext=(0, 28 * text_dy), textcoords='offset points',
                            ha='center', fontsize=8)
        ax.plot(*source, 'k^', markersize=11, label='source $w_s$')
        ax.plot(*dest, 'kv', markersize=11, markerfacecolor='none',
                label='destination $w_d$')
        ax.plot(*start, 'go', markersize=9, label='start $q_I$')
        ax.plot(*end, 'g*', markersize=12, label='end $q_F$')
        ax.set_title('({}) T = {:g} s'.format(letter, duration_s))
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc='upper center')
    figure.suptitle('Fig. 3: ' + fig.caption, fontsize=10)
    figure.tight_layout()
    figure.savefig(paths[2], dpi=110)
    return paths


def hover_spots(q_xy_m: np.ndarray, radius_m: float = 0.05, min_slots: int = 3,
                merge_m: float = 0.5) -> list[tuple[tuple[float, float], int]]:
    """Places where the UB hovers: (position, number of slots spent there).

    A hover is a run of at least ``min_slots`` consecutive positions within ``radius_m`` of
    its first; runs less than ``merge_m`` apart count as one place (Fig 3 annotates them).
    """
    runs, start = [], 0
    for i in range(1, len(q_xy_m) + 1):
        if i == len(q_xy_m) or np.linalg.norm(q_xy_m[i] - q_xy_m[start]) > radius_m:
            if i - start >= min_slots:
                runs.append((np.asarray(q_xy_m[start], dtype=float), i - start))
            start = i
    spots: list[list] = []
    for point, slots in runs:
        for spot in spots:
            if np.linalg.norm(spot[0] - point) <= merge_m:
                spot[1] += slots
                break
        else:
            spots.append([point, slots])
    return [((float(p[0]), float(p[1])), n) for p, n in spots]


# --- Figs 4-8 ----------------------------------------------------------------------------
def write_sweep(fig: SweepFigure, values: Sequence[float],
                summaries: dict[tuple[float, str], dict[str, Any]], out_dir: Path,
                plots: bool = True) -> list[Path]:
    """``figN.csv``, ``figN_delivered.csv``, ``figN_status.csv`` and (``plots``) ``figN.png``."""
    header = (fig.sweep_name,) + tuple(c + MBIT_SUFFIX for c in fig.columns)
    served, delivered, status = [], [], []
    for value in values:
        row = [summaries[value, c] for c in fig.columns]
        served.append([_shown(value)] + [_fmt(s['served_bits'] / 1e6) for s in row])
        delivered.append([_shown(value)] + [_fmt(s['delivered_bits'] / 1e6) for s in row])
        status.append([_shown(value)] + [s['status'] for s in row])
    paths = [out_dir / (fig.name + suffix) for suffix in
             ('.csv', '_delivered.csv', '_status.csv', '.png')]
    write_csv(paths[0], header, served)
    write_csv(paths[1], header, delivered)
    write_csv(paths[2], (fig.sweep_name,) + tuple(fig.columns), status)
    if not plots:
        return paths[:3]
    figure = Figure(figsize=(12.0, 7.2))
    axes = figure.subplots(2, 2, sharex=True, gridspec_kw={'height_ratios': (2.0, 1.0)})
    x = np.asarray(values, dtype=float)
    any_infeasible = False

    def served(column: str) -> np.ndarray:
        return np.array([summaries[v, column]['served_bits'] / 1e6 for v in values])

    for ax, gain_ax, title, columns in (
            (axes[0, 0], axes[1, 0], '(a) Linear EH model', LINEAR_COLUMNS),
            (axes[0, 1], axes[1, 1], '(b) Non-linear EH model', NONLINEAR_COLUMNS)):
        for column in (c for c in columns if c in fig.columns):
            color, marker, line = _style(column)
            y = served(column)
            ok = np.array([summaries[v, column]['status'] in FEASIBLE_STATUSES
                           for v in values])
            # one handle with line and marker, markers only where the demand is met
            ax.plot(x, y, color=color, linestyle=line, marker=marker,
                    markevery=[int(i) for i in np.flatnonzero(ok)], label=column)
            if np.any(~ok):
                any_infeasible = True
                ax.plot(x[~ok], y[~ok], color=color, marker='x', markersize=9,
                        linestyle='none')
            proposed = PROPOSED_OF[column]
            if column != proposed and proposed in fig.columns:
                with np.errstate(divide='ignore', invalid='ignore'):
                    gain = 100.0 * (served(proposed) / y - 1.0)
                gain_ax.plot(x, gain, color=color, linestyle=line, marker=marker,
                             label='{} over {}'.format(proposed, column))
        printed = [(v, c, m) for (v, c), m in fig.printed.items() if c in columns]
        for v, c, m in printed:
            ax.plot(v, m, marker='*', color=_style(c)[0], markeredgecolor='k',
                    markersize=13, linestyle='none')
        if printed:
            ax.plot([], [], 'k*', markersize=11, label='printed in the paper')
        if any_infeasible:
            ax.plot([], [], 'kx', label='infeasible (best achievable)')
        ax.set_title(title)
        gain_ax.set_xlabel(fig.axis_label)
        gain_ax.axhline(0.0, color='0.3', lw=0.8)
        for a in (ax, gain_ax):
            a.grid(True, alpha=0.3)
            a.legend(fontsize=8)
    axes[0, 1].sharey(axes[0, 0])
    axes[0, 0].set_ylabel(r'total throughput (delivered + $\sigma S$) [Mbit]')
    axes[1, 0].set_ylabel('gain of the proposed scheme [%]')
    figure.suptitle('Fig. {}: {}'.format(fig.number, fig.caption), fontsize=10)
    figure.tight_layout()
    figure.savefig(paths[3], dpi=110)
    return paths
