"""One scenario per figure of Sec. V (Tran et al., arXiv 2011.07955).

The fixed values come from the text of Sec. V and each figure's caption; the unstated inputs
come from an assumption set (:data:`ASSUMPTION_SETS`: the values fitted to the printed numbers
per figure group, or the project's alpha = 2); everything else is the project default
(``config/default.yaml``: sigma = 0.5, S = 2 Mbit, noise-normalised uplink SNR).  The paper's
plots are not in its LaTeX source, so the sweep ranges are chosen to contain every value the
text prints a number for (docs/reproduction.md).

Scheme columns (Table II of the paper): the proposed Algorithm 1 (LEH) or 2 (NLEH), without
caching (LNC/NLNC), with tau_n = 0.5 fixed (LFTau/NLFTau) and with the fixed trajectory
q_I -> source-destination midpoint -> q_F (LFTra/NLFTra, ``benchmark.fixed_path``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

#: CSV column names of the eight schemes, in the paper's order.
SCHEME_COLUMNS = ('LEH', 'LNC', 'LFTau', 'LFTra', 'NLEH', 'NLNC', 'NLFTau', 'NLFTra')
LINEAR_COLUMNS = SCHEME_COLUMNS[:4]
NONLINEAR_COLUMNS = SCHEME_COLUMNS[4:]

#: column -> (harvest.model, planner scheme of ``plan_mission``).
COLUMN_SCHEMES: dict[str, tuple[str, str]] = {
    'LEH': ('linear', 'proposed'),
    'LNC': ('linear', 'no-cache'),
    'LFTau': ('linear', 'fixed-tau'),
    'LFTra': ('linear', 'fixed-trajectory'),
    'NLEH': ('nonlinear', 'proposed'),
    'NLNC': ('nonlinear', 'no-cache'),
    'NLFTau': ('nonlinear', 'fixed-tau'),
    'NLFTra': ('nonlinear', 'fixed-trajectory'),
}

#: column of the proposed scheme for each column (its benchmark family).
PROPOSED_OF = {c: ('LEH' if c in LINEAR_COLUMNS else 'NLEH') for c in SCHEME_COLUMNS}
#: the NLEH column of the same scheme as a LEH column.
NONLINEAR_OF = dict(zip(LINEAR_COLUMNS, NONLINEAR_COLUMNS))


@dataclasses.dataclass(frozen=True)
class SweepFigure:
    """A throughput-versus-parameter figure (Figs 4-8).

    ``sweep_key`` is the configuration key swept; the swept value is shown (CSV, axis) in
    the unit of ``sweep_name`` and converted to the config unit by ``to_config``.
    ``printed`` holds the numbers the text prints: ``{(shown value, column): Mbit}``.
    """

    number: int
    caption: str
    sweep_key: str
    sweep_name: str
    axis_label: str
    values: tuple[float, ...]
    quick_values: tuple[float, ...]
    fixed: dict[str, Any]
    to_config: float = 1.0
    columns: tuple[str, ...] = SCHEME_COLUMNS
    printed: dict[tuple[float, str], float] = dataclasses.field(default_factory=dict)

    @property
    def name(self) -> str:
        """File stem, e.g. ``fig4``."""
        return 'fig{}'.format(self.number)

    def sweep_values(self, quick: bool) -> tuple[float, ...]:
        """Swept values in the shown unit (fewer with ``quick``)."""
        return self.quick_values if quick else self.values

    def overrides(self, value: float) -> dict[str, Any]:
        """Config overrides of one point of the sweep."""
        out = dict(self.fixed)
        out[self.sweep_key] = float(value) * self.to_config
        return out


@dataclasses.dataclass(frozen=True)
class TrajectoryFigure:
    """Fig 3: trajectories of LEH and NLEH for several flight times T."""

    number: int
    caption: str
    durations_s: tuple[float, ...]
    fixed: dict[str, Any]
    columns: tuple[str, ...] = ('LEH', 'NLEH')

    @property
    def name(self) -> str:
        """File stem, ``fig3``."""
        return 'fig{}'.format(self.number)

    def overrides(self, duration_s: float) -> dict[str, Any]:
        """Config overrides of the plan with flight time ``duration_s``."""
        out = dict(self.fixed)
        out['scenario.duration_s'] = float(duration_s)
        return out


@dataclasses.dataclass(frozen=True)
class HarvestFigure:
    """Fig 2: harvested energy of the linear and sigmoid EH models versus input power."""

    number: int
    caption: str
    input_power_mw: tuple[float, ...]
    tau: float
    slot_s: float
    fixed: dict[str, Any]

    @property
    def name(self) -> str:
        """File stem, ``fig2``."""
        return 'fig{}'.format(self.number)


FIG2 = HarvestFigure(
    number=2, caption=r'EH models, $\tau$ = 0.5, $\delta_t$ = 1 s, $\mu$ = 0.7, $\Xi$ = 2.8 mW, '
    r'$\beta$ = 1500, $\nu$ = 0.0022',
    input_power_mw=tuple(round(0.1 * i, 1) for i in range(0, 101)), tau=0.5, slot_s=1.0,
    fixed={'harvest.efficiency': 0.7, 'harvest.max_power_w': 2.8e-3, 'harvest.beta': 1500.0,
           'harvest.nu': 0.0022})

# The paper gives no demand S for Fig 3; a small one keeps (P1:c) satisfiable at T = 6 s.
FIG3 = TrajectoryFigure(
    number=3, caption=r'UB trajectories of LEH and NLEH, $\delta_t$ = 0.2 s, $P_s$ = 1 W',
    durations_s=(6.0, 20.0),
    fixed={'scenario.slot_s': 0.2, 'radio.source_power_w': 1.0, 'cache.demand_bits': 5.0e4})

FIG4 = SweepFigure(
    number=4, caption=r'total throughput versus $T$, $\delta_t$ = 0.5 s, $P_s$ = 10 W, '
    '$S$ = 2 Mbit',
    sweep_key='scenario.duration_s', sweep_name='T_s', axis_label='flight time $T$ [s]',
    values=tuple(25.0 * i for i in range(1, 11)), quick_values=(50.0, 150.0, 250.0),
    fixed={'scenario.slot_s': 0.5, 'radio.source_power_w': 10.0, 'cache.demand_bits': 2.0e6},
    printed={(250.0, 'NLEH'): 22.2865, (250.0, 'NLNC'): 21.2865, (250.0, 'NLFTau'): 17.6326,
             (250.0, 'NLFTra'): 12.4695})

_FIGS_5_TO_8 = {'scenario.duration_s': 100.0, 'scenario.max_speed_mps': 10.0,
                'scenario.altitude_m': 8.0}

FIG5 = SweepFigure(
    number=5, caption=r'total throughput versus $S$, $T$ = 100 s, $P_s$ = 8 W, '
    r'$V_{\max}$ = 10 m/s, $H$ = 8 m', sweep_key='cache.demand_bits', sweep_name='S_Mbit',
    axis_label='demand $S$ [Mbit]', to_config=1.0e6,
    values=(1.0, 2.0, 4.0, 6.0, 8.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0),
    quick_values=(1.0, 10.0, 25.0),
    fixed=dict(_FIGS_5_TO_8, **{'radio.source_power_w': 8.0}))

FIG6 = SweepFigure(
    number=6, caption=r'total throughput versus $P_s$, $T$ = 100 s, $V_{\max}$ = 10 m/s, '
    '$H$ = 8 m, $S$ = 1 Mbit', sweep_key='radio.source_power_w', sweep_name='P_s_W',
    axis_label='source power $P_s$ [W]',
    values=tuple(float(v) for v in range(2, 11)), quick_values=(2.0, 6.0, 10.0),
    fixed=dict(_FIGS_5_TO_8, **{'cache.demand_bits': 1.0e6}),
    printed={(2.0, 'LEH'): 2.656, (10.0, 'LEH'): 11.495})

FIG7 = SweepFigure(
    number=7, caption=r'total throughput versus $\sigma$, $T$ = 100 s, $V_{\max}$ = 10 m/s, '
    '$P_s$ = 5 W, $H$ = 8 m, $S$ = 2 Mbit', sweep_key='cache.sigma', sweep_name='sigma',
    axis_label=r'caching coefficient $\sigma$',
    values=tuple(round(0.1 * i, 1) for i in range(0, 11)), quick_values=(0.0, 0.4, 1.0),
    fixed=dict(_FIGS_5_TO_8, **{'radio.source_power_w': 5.0, 'cache.demand_bits': 2.0e6}),
    printed={(0.4, 'LEH'): 6.33, (0.4, 'LNC'): 5.53, (0.4, 'LFTau'): 3.52,
             (0.4, 'LFTra'): 3.68})

FIG8 = SweepFigure(
    number=8, caption=r'total throughput versus $\eta_{\max}$, $T$ = 100 s, '
    r'$V_{\max}$ = 10 m/s, $P_s$ = 20 W, $H$ = 8 m, $S$ = 2 Mbit', sweep_key='backscatter.eta_max',
    sweep_name='eta_max', axis_label=r'maximum reflection coefficient $\eta_{\max}$',
    values=tuple(round(0.1 * i, 1) for i in range(1, 10)), quick_values=(0.1, 0.4, 0.9),
    fixed=dict(_FIGS_5_TO_8, **{'radio.source_power_w': 20.0, 'cache.demand_bits': 2.0e6}))

SWEEP_FIGURES: dict[int, SweepFigure] = {f.number: f for f in (FIG4, FIG5, FIG6, FIG7, FIG8)}

#: figure groups of ``uavbc reproduce --figure fit``: Fig 4 (Sec. V geometry, H = 10 m,
#: V_max = 20 m/s) and Figs 5-8 (H = 8 m, V_max = 10 m/s, T = 100 s).
FIT_GROUPS: dict[str, tuple[int, ...]] = {'fig4': (4,), 'figs5-8': (5, 6, 7, 8)}
GROUP_OF = {n: group for group, numbers in FIT_GROUPS.items() for n in numbers}

#: what ``--assumptions`` accepts: the fitted unstated inputs per figure group, or alpha = 2.
ASSUMPTION_SETS = ('fitted', 'alpha2')
#: unstated inputs of every figure in both sets: the fixed-trajectory benchmark flies the
#: evenly spaced path of the lineage MATLAB code (closer to the printed LFTra/NLFTra
#: numbers than the V_max-and-hover path, see docs/reproduction.md).
REPRODUCTION_BASE: dict[str, Any] = {'benchmark.fixed_path': 'evenly_spaced'}
#: the alpha and tau step of each group minimising the mean |ln(ours / paper)| over its
#: printed numbers, as found by ``uavbc reproduce --figure fit`` (fit.csv, rank 1; the
#: closed-form tau step is the paper's Theorem 1 / Proposition 1; docs/reproduction.md).
FITTED: dict[str, dict[str, Any]] = {
    'fig4': {'radio.path_loss_exponent': 2.198, 'solver.tau_method': 'closed_form'},
    'figs5-8': {'radio.path_loss_exponent': 2.3276, 'solver.tau_method': 'exact'},
}


def assumption_values(number: int, assumptions: str) -> dict[str, Any]:
    """Unstated inputs of figure ``number`` under an assumption set (config overrides).

    ``alpha2`` is the project default alpha = 2; ``fitted`` adds the fitted inputs of the
    figure's group (Figs 2 and 3 print no numbers and keep alpha = 2).
    """
    if assumptions not in ASSUMPTION_SETS:
        raise ValueError('--assumptions must be one of {}, got {!r}'.format(
            ', '.join(ASSUMPTION_SETS), assumptions))
    out = dict(REPRODUCTION_BASE)
    if assumptions == 'fitted' and number in GROUP_OF:
        out.update(FITTED[GROUP_OF[number]])
    return out


#: every figure number handled by ``uavbc reproduce``.
FIGURE_NUMBERS = (2, 3, 4, 5, 6, 7, 8)


def printed_points() -> list[tuple[SweepFigure, float, str, float]]:
    """Every (figure, swept value, column, printed Mbit) number printed in Sec. V."""
    return [(fig, value, column, mbit) for fig in SWEEP_FIGURES.values()
            for (value, column), mbit in fig.printed.items()]
