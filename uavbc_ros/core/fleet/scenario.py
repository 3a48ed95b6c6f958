"""The fleet's scenario: one single-UB :class:`..model.Scenario` per UB plus d_min."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from ..config import Config, ConfigError
from ..model import Scenario


@dataclasses.dataclass(frozen=True)
class FleetScenario:
    """K UBs sharing the source, the destination and the demand S.

    ``ubs[k]`` is UB k's scenario: its q_I, q_F, cache share sigma_k (``sigma``) and energy
    buffer; every other field is the same for all UBs.  ``min_separation_m`` is d_min
    (0: no separation constraint).
    """

    ubs: tuple[Scenario, ...]
    min_separation_m: float = 0.0

    @property
    def size(self) -> int:
        """K, the number of UBs."""
        return len(self.ubs)

    @property
    def demand_bits(self) -> float:
        """S, the demand of the destination, met by the whole fleet."""
        return self.ubs[0].demand_bits

    @property
    def cached_bits(self) -> float:
        """sum_k sigma_k S: the cached parts are distinct parts of the file."""
        return float(sum(sc.cached_bits for sc in self.ubs))

    @property
    def num_slots(self) -> int:
        """N, common to every UB."""
        return self.ubs[0].num_slots

    @classmethod
    def from_config(cls, cfg: Config) -> 'FleetScenario':
        """Build from ``cfg``; raise :class:`ConfigError` naming the key on bad fleet input.

        Checks: a start / end / cache-share list whose length is not ``fleet.size``, the
        cache shares summing to more than 1, and two UBs that start or end closer than
        ``fleet.min_separation_m``.
        """
        base = Scenario.from_config(cfg)
        k = int(cfg.fleet.size)
        d_min = float(cfg.fleet.min_separation_m)
        starts = _points(cfg, 'fleet.start_xy_m', base.start_xy_m, base, k, d_min)
        ends = _points(cfg, 'fleet.end_xy_m', base.end_xy_m, base, k, d_min)
        sigmas = list(cfg.fleet.cache_sigma)
        if not sigmas:
            sigmas = [base.sigma / k] * k      # K = 1: cache.sigma itself
        elif len(sigmas) != k:
            raise ConfigError('fleet.cache_sigma must list fleet.size = {} shares, got {}'
                              .format(k, len(sigmas)))
        if sum(sigmas) > 1.0 + 1e-12:
            raise ConfigError('fleet.cache_sigma must sum to <= 1 (distinct parts of the '
                              'file), got {:g}'.format(sum(sigmas)))
        for name, points in (('fleet.start_xy_m', starts), ('fleet.end_xy_m', ends)):
            for i, j in itertools.combinations(range(k), 2):
                gap = float(np.linalg.norm(points[i] - points[j]))
                if gap < d_min * (1.0 - 1e-12):
                    raise ConfigError(
                        '{}: UBs {} and {} are {:g} m apart, must be >= '
                        'fleet.min_separation_m = {:g} m'.format(name, i, j, gap, d_min))
        ubs = tuple(base.replace(start_xy_m=starts[i], end_xy_m=ends[i], sigma=sigmas[i])
                    for i in range(k))
        return cls(ubs, d_min)


def _points(cfg: Config, key: str, single: np.ndarray, base: Scenario, k: int,
            d_min: float) -> list[np.ndarray]:
    """Return the K points of ``key``, or the default row ``single`` + k 2 d_min (right)."""
    given = cfg.get(key)
    if given:
        if len(given) != k:
            raise ConfigError('{} must list fleet.size = {} points [x, y], got {}'.format(
                key, k, len(given)))
        return [np.asarray(p, dtype=float) for p in given]
    direction = base.end_xy_m - base.start_xy_m
    norm = float(np.linalg.norm(direction))
    right = np.array([direction[1], -direction[0]]) / norm if norm > 0 else \
        np.array([0.0, -1.0])
    spacing = 2.0 * d_min if d_min > 0 else 1.0
    return [np.asarray(single, dtype=float) + i * spacing * right for i in range(k)]
