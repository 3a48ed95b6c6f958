"""Reflection-coefficient step: P1^eta (eqs. 33-35), exactly and as Theorem 2 writes it.

For fixed q and tau, with phi_1^n = Theta P_s / (d_su^alpha d_ud^alpha) and
F(eta) = B sum_n tau_n delta_t log2(1 + phi_1^n eta_n) the delivered bits,

    max_eta F(eta)   s.t.   F(eta) <= U + sigma S  (P1e:b),   0 <= eta_n <= eta_max (P1e:d)

where U = B sum_n tau_n delta_t log2(1 + phi_2^n) are the uplink bits.  (P1e:c), the
demand, is again a feasibility question left to the planner.

* :func:`eta_exact`: F is increasing in every eta_n, so the optimum value of P1^eta is
  min(F(eta_max), U + sigma S).  When (P1e:b) is slack the answer is eta_max everywhere
  (docs/model.md D5); otherwise a common scale s eta_max with F = U + sigma S is found by
  bisection (any point on that level set is optimal; this one keeps the slots' ratios).
* :func:`eta_closed_form`: eq. (45) as written, with phi_3, phi_4, phi_5 the sums of
  eqs. (40)-(41), clipped to [0, eta_max]; if the result breaks (P1e:b) it is scaled back
  onto the constraint like the exact step (the clipped formula alone does not guarantee it).
"""

from __future__ import annotations

import math

import numpy as np


def delivered_bits(weights_bits: np.ndarray, phi1: np.ndarray, eta: np.ndarray) -> float:
    """F(eta) = sum_n w_n log2(1 + phi_1^n eta_n), with w_n = B tau_n delta_t."""
    return float((weights_bits * np.log2(1.0 + phi1 * eta)).sum())


def _scale_onto_cap(weights_bits: np.ndarray, phi1: np.ndarray, eta_top: np.ndarray,
                    cap_bits: float) -> np.ndarray:
    """Largest s in [0, 1] with F(s eta_top) <= cap (bisection, 60 halvings)."""
    if cap_bits <= 0.0:
        return np.zeros_like(eta_top)
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if delivered_bits(weights_bits, phi1, mid * eta_top) <= cap_bits:
            lo = mid
        else:
            hi = mid
    return lo * eta_top


def eta_exact(weights_bits: np.ndarray, phi1: np.ndarray, uplink_bits: float,
              cached_bits: float, eta_max: float) -> np.ndarray:
    """Exact optimum of P1^eta / P2^eta (see module docstring); shape (N + 1,)."""
    eta_top = np.full(np.shape(phi1), eta_max, dtype=float)
    cap = uplink_bits + cached_bits
    if delivered_bits(weights_bits, phi1, eta_top) <= cap:
        return eta_top
    return _scale_onto_cap(weights_bits, phi1, eta_top, cap)


def eta_closed_form(weights_bits: np.ndarray, phi1: np.ndarray, uplink_bits: float,
                    cached_bits: float, eta_max: float, eta_prev: np.ndarray) -> np.ndarray:
    """Theorem 2, eq. (45): eta_n = [(phi_3 - phi_4 + phi_5 eta_n^j) / phi_5]_0^eta_max.

    phi_3 = U + sigma S, phi_4 = F(eta^j), phi_5 = sum_n w_n phi_1^n / (ln 2 (1 + phi_1^n
    eta_n^j)) as printed after eq. (41) (a sum over all slots, docs/model.md D5).
    """
    eta_prev = np.asarray(eta_prev, dtype=float)
    phi3 = uplink_bits + cached_bits
    phi4 = delivered_bits(weights_bits, phi1, eta_prev)
    phi5 = float(np.sum(weights_bits * phi1 / (math.log(2.0) * (1.0 + phi1 * eta_prev))))
    if phi5 <= 0.0:
        return np.full(np.shape(phi1), eta_max, dtype=float)
    eta = np.clip((phi3 - phi4 + phi5 * eta_prev) / phi5, 0.0, eta_max)
    if delivered_bits(weights_bits, phi1, eta) > phi3:
        eta = _scale_onto_cap(weights_bits, phi1, eta, phi3)
    return eta
