"""Instantaneous channel of the SIMULATED link (``channel_sim``): harvest and rates at q.

``fading='none'`` returns exactly the quantities the planner assumes: the harvested power
of eq. (7) at the mean received power P_s omega_0 d_su^-alpha (eq. 9), the uplink rate R_u
and the backscatter rate R_d of Lemma 1 (with its factor e^{-E} in Theta).

``fading='rician'`` draws the small-scale power gains |h~_su|^2 and |h~_ud|^2 of eq. (6)
(unit mean, factor K) from the passed generator and evaluates the *instantaneous* values:
received power P_r = P_s psi_su |h~_su|^2, harvested power f_EH(P_r) (LEH or sigmoid NLEH),
uplink rate B log2(1 + P_r / sigma_u^2) and backscatter rate at the destination
B log2(1 + eta P_r psi_ud |h~_ud|^2 / sigma_d^2), psi = omega_0 d^-alpha (eq. 5).  Their
average differs from Lemma 1 (docs/model.md D9), which is what a Rician mission measures.
No rclpy here.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import physics
from ..model import (downlink_rate_bps, harvest_power_from_input_w, harvest_power_w, path_gain,
                     received_power_w, rician_power_gain, Scenario, uplink_rate_bps)

#: Accepted values of ``channel.fading``.
FADING_CHOICES = ('none', 'rician')


@dataclasses.dataclass(frozen=True)
class ChannelSample:
    """One channel update at the UB position.

    ``harvested_power_w`` is the DC power the UB harvests while in harvest mode;
    ``rate_bps`` the backscatter rate at the destination (0 unless backscattering);
    ``uplink_rate_bps`` the source -> UB rate; ``gain_su`` / ``gain_ud`` the small-scale
    power gains used (1 without fading).
    """

    harvested_power_w: float
    rate_bps: float
    uplink_rate_bps: float
    gain_su: float
    gain_ud: float


def sample_channel(sc: Scenario, q_xy_m: np.ndarray, backscattering: bool, eta: float,
                   fading: str = 'none', rician_k_db: float = 10.0,
                   rng: np.random.Generator | None = None) -> ChannelSample:
    """Evaluate the channel at horizontal position ``q_xy_m`` (2,), altitude ``sc.altitude_m``.

    ``rng`` is required for ``fading='rician'`` (two gains are drawn per call).

    Raises
    ------
    ValueError
        for an unknown ``fading`` or a Rician call without a generator.

    """
    q = np.asarray(q_xy_m, dtype=float)
    eta = float(eta) if backscattering else 0.0
    if fading == 'none':
        rate = float(downlink_rate_bps(sc, q, eta)) if backscattering else 0.0
        return ChannelSample(float(harvest_power_w(sc, q)), rate,
                             float(uplink_rate_bps(sc, q)), 1.0, 1.0)
    if fading != 'rician':
        raise ValueError('channel.fading must be one of {}, got {!r}'.format(
            ', '.join(FADING_CHOICES), fading))
    if rng is None:
        raise ValueError('Rician fading needs a numpy Generator (channel.seed)')
    gain_su, gain_ud = rician_power_gain(10.0 ** (rician_k_db / 10.0), 2, rng)
    p_in_w = float(received_power_w(sc, q)) * float(gain_su)
    harvest_w = float(harvest_power_from_input_w(sc, p_in_w))
    uplink = float(physics.rate_bps(sc, p_in_w / sc.uplink_noise_w))
    rate = 0.0
    if backscattering:
        snr = eta * p_in_w * float(path_gain(sc, q, sc.destination_xy_m)) * float(gain_ud) \
            / sc.noise_power_w
        rate = float(physics.rate_bps(sc, snr))
    return ChannelSample(harvest_w, rate, uplink, float(gain_su), float(gain_ud))
