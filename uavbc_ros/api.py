"""Functions of the public Python API that are not the core's own (docs/python_api.md).

:func:`evaluate_plan` accepts a :class:`~uavbc_ros.core.config.Config` as well as a
:class:`~uavbc_ros.core.model.Scenario`; :func:`plot_plan` draws a plan with matplotlib,
which it imports when called.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .core.config import Config
from .core.evaluate import evaluate_plan as _evaluate
from .core.evaluate import PlanEvaluation
from .core.model import Scenario
from .core.planning.result import PlanResult


def evaluate_plan(config: Config | Scenario, q_xy_m, tau, eta,
                  check_demand: bool = True) -> PlanEvaluation:
    """Objective (P1:a) and every true constraint of P1 / P2 for any plan (q, tau, eta).

    ``config``: a Config (as from :func:`uavbc_ros.load_config`) or a Scenario.  ``q_xy_m``
    has shape (N + 1, 2) [m], ``tau`` and ``eta`` shape (N + 1,), N = T / delta_t.  The
    result's ``feasible`` says whether every constraint holds, ``constraints`` has each
    verdict with its largest violation, ``objective_bits`` the delivered bits.
    """
    sc = Scenario.from_config(config) if isinstance(config, Config) else config
    return _evaluate(sc, np.asarray(q_xy_m, dtype=float), np.asarray(tau, dtype=float),
                     np.asarray(eta, dtype=float), check_demand=check_demand)


def plot_plan(result: PlanResult, ax: Any = None, label: str | None = None):
    """Draw the plan's trajectory, coloured by tau, with source, destination, start and end.

    ``ax``: matplotlib Axes to draw on (default: a new figure from pyplot).  Each waypoint
    q_n is a dot whose colour is tau_n (the backscatter share of slot n: 0 harvests only,
    1 backscatters only).  Returns the Axes.
    """
    if ax is None:
        import matplotlib.pyplot as plt
        _, ax = plt.subplots(figsize=(6.0, 4.5))
    q = np.asarray(result.q_xy_m, dtype=float)
    ax.plot(q[:, 0], q[:, 1], '-', color='0.55', linewidth=1.0,
            label=label or 'trajectory ({})'.format(result.scheme))
    dots = ax.scatter(q[:, 0], q[:, 1], c=np.asarray(result.tau, dtype=float), cmap='viridis',
                      vmin=0.0, vmax=1.0, s=14, zorder=3)
    ax.figure.colorbar(dots, ax=ax, label=r'$\tau_n$ (backscatter share of slot n)')
    sc = result.scenario
    if sc is not None:
        ax.plot(*sc.source_xy_m, 'r^', markersize=10, label='source S')
        ax.plot(*sc.destination_xy_m, 'bs', markersize=9, label='destination D')
    ax.plot(*q[0], 'ko', markerfacecolor='none', markersize=9, label=r'start $q_I$')
    ax.plot(*q[-1], 'kD', markerfacecolor='none', markersize=9, label=r'end $q_F$')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize='small')
    ax.set_title('{}: {:.4g} Mbit delivered{}'.format(
        result.scheme, result.objective_bits / 1e6, '' if result.feasible else ' (infeasible)'))
    return ax
