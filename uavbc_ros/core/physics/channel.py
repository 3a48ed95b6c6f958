"""Geometry (eq. 3), large-scale fading (eq. 5) and the rates of Lemma 1, each written once.

The functions take the :class:`uavbc_ros.core.model.Scenario` for its parameters and an
array namespace ``xp`` (numpy, or :data:`.namespace.CASADI`).  The squared distance
d^2 = H^2 + ||q - w||^2 is the variable every formula is written in; the trajectory steps
also need the derivatives, which are given next to each value.
"""

from __future__ import annotations

import math

import numpy as np

from .namespace import as_float_array


# --- geometry (eq. 3) ---------------------------------------------------------------------
def squared_distance_m2(q_xy_m: np.ndarray, w_xy_m: np.ndarray, altitude_m: float
                        ) -> np.ndarray:
    """(d_iu^n)^2 = H^2 + ||q_n - w_i||^2 (eq. 3); ``q_xy_m`` shape (..., 2), numpy."""
    diff = np.asarray(q_xy_m, dtype=float) - np.asarray(w_xy_m, dtype=float)
    return altitude_m ** 2 + np.add.reduce(diff * diff, axis=-1)     # np.sum without dispatch


def squared_distance_xy_m2(q_x_m, q_y_m, w_xy_m: np.ndarray, altitude_m: float):
    """Return H^2 + ||q - w||^2 (eq. 3) from separate coordinates (any namespace, CasADi)."""
    dx = q_x_m - float(w_xy_m[0])
    dy = q_y_m - float(w_xy_m[1])
    return altitude_m ** 2 + (dx * dx + dy * dy)


# --- large-scale fading (eq. 5) and received power (eq. 9) --------------------------------
def path_gain(sc, d2_m2):
    """Return psi = omega_0 d^-alpha (eq. 5) at squared distance ``d2_m2``."""
    return sc.ref_gain * d2_m2 ** (-sc.path_loss_exponent / 2.0)


def received_power_w(sc, d2s_m2, lumped: bool = False):
    """RF power at the UB, P_s omega_0 d_su^-alpha (eq. 9), at squared distance d2s.

    ``lumped``: the same value with P_s omega_0 multiplied first, the rounding the
    trajectory steps' tangents have always used (so that plans keep their bits).
    """
    if lumped:
        return sc.source_power_w * sc.ref_gain * d2s_m2 ** (-sc.path_loss_exponent / 2.0)
    return sc.source_power_w * path_gain(sc, d2s_m2)


def received_power_slope(sc, d2s_m2, p_in_w):
    """dP_in / d(d_su^2) = -(alpha / 2) P_in / d_su^2, with ``p_in_w`` = P_in at d2s."""
    return -(sc.path_loss_exponent / 2.0) * p_in_w / d2s_m2


def path_loss_product(sc, d2s_m2, d2d_m2, lumped: bool = False):
    """d_su^alpha d_ud^alpha from the squared distances (the denominator of Lemma 1's R_d).

    ``lumped``: as (d_su^2 d_ud^2)^(alpha / 2), the rounding of the trajectory steps.
    """
    a = sc.path_loss_exponent / 2.0
    if lumped:
        return (d2s_m2 * d2d_m2) ** a
    return d2s_m2 ** a * d2d_m2 ** a


# --- rates (Lemma 1) ----------------------------------------------------------------------
def uplink_snr(sc, d2s_m2, lumped: bool = False):
    """omega_0 P_s / d_su^alpha over the uplink noise (Lemma 1; docs/model.md D1)."""
    return received_power_w(sc, d2s_m2, lumped) / sc.uplink_noise_w


def downlink_snr(sc, eta, path, xp=np):
    """Theta eta P_s / (d_su^alpha d_ud^alpha) (Lemma 1), ``path`` from path_loss_product.

    Theta is ``Scenario.theta``.
    """
    return sc.theta * as_float_array(eta, xp) * sc.source_power_w / path


def rate_bps(sc, snr, xp=np):
    """B log2(1 + SNR) (Lemma 1, both R_u and R_d)."""
    return sc.bandwidth_hz * xp.log2(1.0 + snr)


def rate_log_slope(snr, weight=1.0):
    """``weight`` times d log2(1 + SNR) / d ln(SNR) = SNR / ((1 + SNR) ln 2).

    With SNR proportional to (d^2)^(-alpha/2), d log2(1 + SNR) / d(d^2) is
    -(alpha / 2) / d^2 times this: the tangents of the trajectory steps (Lemma 2, eq. 49),
    which pass weight = B tau delta_t alpha / 2.
    """
    return weight * snr / ((1.0 + snr) * math.log(2.0))
