"""Lemma 1 against Monte Carlo: how close are the closed-form expected rates.

Lemma 1 of the paper replaces the expected rates (eqs. 17 and 18) under Rician fading
(eq. 6) by closed forms: R_u = B log2(1 + E[gamma_u]) (Jensen, an upper bound) and
R_d = B log2(1 + e^{-E} E[gamma_d]) (Appendix A, eq. A5 uses the Rayleigh value of
E[ln |h_su|^2]; neither a lower nor an upper bound, docs/reproduction.md).  This module
estimates B E[log2(1 + gamma)] by sampling the fading with
:func:`uavbc_ros.core.model.rician_power_gain` and tabulates the relative error of Lemma 1.
It also provides exact references for the estimator: the Rayleigh (K = 0) uplink rate
B e^{1/s} E_1(1/s) / ln 2 and its integral over a second exponential gain for the downlink.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import integrate, special

from ..core.config import Config
from ..core.model import (downlink_rate_bps, path_gain, rician_power_gain, Scenario,
                          squared_distance_m2, uplink_rate_bps, uplink_snr)

#: Rician factors of the table: (label, linear K).
K_FACTORS = (('0 (Rayleigh)', 0.0), ('3 dB', 10.0 ** 0.3), ('10 dB', 10.0),
             ('20 dB', 100.0))
#: horizontal UB positions of the table [m]: above the source, the source-destination
#: midpoint, q_I, and a far point.
POSITIONS_XY_M = ((5.0, 0.0), (10.0, 0.0), (0.0, 10.0), (40.0, 30.0))
#: reflection coefficient used for the downlink rows.
ETA = 0.5


def mc_rate_bps(bandwidth_hz: float, mean_snr: float, k_linear: float, links: int,
                rng: np.random.Generator, samples: int) -> tuple[float, float]:
    """Monte Carlo B E[log2(1 + mean_snr prod_i |h_i|^2)] over ``links`` independent gains.

    Each |h_i|^2 is Rician with factor ``k_linear`` and unit mean (eq. 6), so
    ``mean_snr`` is E[gamma].  ``links`` = 1 is the uplink gamma_u, 2 the downlink gamma_d
    (eq. 14: |h_su|^2 |h_ud|^2).  Returns (estimate, standard error) in bit/s.
    """
    gain = np.ones(samples)
    for _ in range(links):
        gain = gain * rician_power_gain(k_linear, samples, rng)
    rate = bandwidth_hz * np.log2(1.0 + mean_snr * gain)
    return float(np.mean(rate)), float(np.std(rate, ddof=1) / math.sqrt(samples))


def scaled_exp1(x: np.ndarray | float) -> np.ndarray:
    """e^x E_1(x) for x > 0, without overflow (asymptotic series for x > 600)."""
    x = np.asarray(x, dtype=float)
    small = np.minimum(x, 600.0)
    exact = np.exp(small) * special.exp1(small)
    series = (1.0 - 1.0 / x + 2.0 / x ** 2 - 6.0 / x ** 3 + 24.0 / x ** 4) / x
    return np.where(x <= 600.0, exact, series)


def rayleigh_uplink_rate_bps(bandwidth_hz: float, mean_snr: float) -> float:
    """Exact B E[log2(1 + s X)] for X ~ Exp(1): B e^{1/s} E_1(1/s) / ln 2."""
    return float(bandwidth_hz * scaled_exp1(1.0 / mean_snr) / math.log(2.0))


def rayleigh_downlink_rate_bps(bandwidth_hz: float, mean_snr: float) -> float:
    """Exact B E[log2(1 + s X Y)] for independent X, Y ~ Exp(1) (numerical integral over X)."""
    def integrand(x: float) -> float:
        return math.exp(-x) * float(scaled_exp1(1.0 / (mean_snr * x))) if x > 0 else 0.0

    value, _ = integrate.quad(integrand, 0.0, np.inf, limit=200)
    return bandwidth_hz * value / math.log(2.0)


@dataclasses.dataclass(frozen=True)
class Lemma1Row:
    """One row of the Lemma 1 table (rates in bit/s, errors relative to Monte Carlo)."""

    k_label: str
    k_linear: float
    x_m: float
    y_m: float
    d_su_m: float
    d_ud_m: float
    uplink_lemma_bps: float
    uplink_mc_bps: float
    uplink_mc_se_bps: float
    downlink_lemma_bps: float
    downlink_mc_bps: float
    downlink_mc_se_bps: float

    @property
    def uplink_rel_error(self) -> float:
        """(Lemma 1 - Monte Carlo) / Monte Carlo for R_u."""
        return self.uplink_lemma_bps / self.uplink_mc_bps - 1.0

    @property
    def downlink_rel_error(self) -> float:
        """(Lemma 1 - Monte Carlo) / Monte Carlo for R_d."""
        return self.downlink_lemma_bps / self.downlink_mc_bps - 1.0


def lemma1_table(cfg: Config, rng: np.random.Generator, samples: int = 200000,
                 eta: float = ETA) -> list[Lemma1Row]:
    """Lemma 1 against Monte Carlo for every K of :data:`K_FACTORS` and position."""
    sc = Scenario.from_config(cfg)
    rows = []
    for label, k_linear in K_FACTORS:
        for x_m, y_m in POSITIONS_XY_M:
            q = np.array([[x_m, y_m]])
            snr_u = float(uplink_snr(sc, q)[0])
            snr_d = float(eta * sc.source_power_w * path_gain(sc, q, sc.source_xy_m)[0]
                          * path_gain(sc, q, sc.destination_xy_m)[0] / sc.noise_power_w)
            up_mc, up_se = mc_rate_bps(sc.bandwidth_hz, snr_u, k_linear, 1, rng, samples)
            down_mc, down_se = mc_rate_bps(sc.bandwidth_hz, snr_d, k_linear, 2, rng, samples)
            rows.append(Lemma1Row(
                k_label=label, k_linear=k_linear, x_m=x_m, y_m=y_m,
                d_su_m=math.sqrt(float(squared_distance_m2(q, sc.source_xy_m,
                                                           sc.altitude_m)[0])),
                d_ud_m=math.sqrt(float(squared_distance_m2(q, sc.destination_xy_m,
                                                           sc.altitude_m)[0])),
                uplink_lemma_bps=float(uplink_rate_bps(sc, q)[0]), uplink_mc_bps=up_mc,
                uplink_mc_se_bps=up_se,
                downlink_lemma_bps=float(downlink_rate_bps(sc, q, eta)[0]),
                downlink_mc_bps=down_mc, downlink_mc_se_bps=down_se))
    return rows


LEMMA1_CSV_HEADER = ('K', 'x_m', 'y_m', 'd_su_m', 'd_ud_m', 'Ru_lemma_Mbps', 'Ru_mc_Mbps',
                     'Ru_rel_error', 'Rd_lemma_kbps', 'Rd_mc_kbps', 'Rd_mc_se_kbps',
                     'Rd_rel_error')


def lemma1_csv_rows(rows: list[Lemma1Row]) -> list[list[str]]:
    """Rows of ``lemma1.csv`` (header :data:`LEMMA1_CSV_HEADER`)."""
    return [[r.k_label, '{:g}'.format(r.x_m), '{:g}'.format(r.y_m), '{:.3f}'.format(r.d_su_m),
             '{:.3f}'.format(r.d_ud_m), '{:.6f}'.format(r.uplink_lemma_bps / 1e6),
             '{:.6f}'.format(r.uplink_mc_bps / 1e6), '{:.5f}'.format(r.uplink_rel_error),
             '{:.4f}'.format(r.downlink_lemma_bps / 1e3),
             '{:.4f}'.format(r.downlink_mc_bps / 1e3),
             '{:.4f}'.format(r.downlink_mc_se_bps / 1e3),
             '{:.5f}'.format(r.downlink_rel_error)] for r in rows]
