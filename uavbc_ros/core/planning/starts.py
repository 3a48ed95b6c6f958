"""Start paths of the BCD: the candidate initial trajectories of ``solver.initial_trajectory``.

``straight`` (q_I to q_F), ``via_midpoint``, ``via_best`` (through the point of the best
instantaneous rate) and ``multi_start`` (all of them; near-duplicates removed).
"""

from __future__ import annotations

import math

import numpy as np

from ..model import midpoint, Scenario, straight_line, via_point


def best_rate_point(sc: Scenario) -> np.ndarray:
    """Horizontal point maximising the backscatter rate R_d (min of d_su^2 d_ud^2).

    Found by golden-section search on the source-destination segment, which contains the
    minimiser of the product of the squared distances (moving off the segment
    increases both factors).
    """
    a, b = sc.source_xy_m, sc.destination_xy_m
    h2 = sc.altitude_m ** 2

    def cost(s: float) -> float:
        p = a + s * (b - a)
        return (h2 + float(np.sum((p - a) ** 2))) * (h2 + float(np.sum((p - b) ** 2)))

    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    # the product is symmetric about s = 1/2 and unimodal on each half: search the half
    # nearer the source (which also harvests more)
    lo, hi = 0.0, 0.5
    for _ in range(60):
        m1 = hi - ratio * (hi - lo)
        m2 = lo + ratio * (hi - lo)
        if cost(m1) <= cost(m2):
            hi = m2
        else:
            lo = m1
    s_best = 0.5 * (lo + hi)
    return a + s_best * (b - a)


def initial_paths(sc: Scenario, choice: str) -> list[np.ndarray]:
    """Build the initial trajectories of ``solver.initial_trajectory`` (each (N + 1, 2)).

    ``straight``: q_I -> q_F at constant speed; ``via_midpoint``: to the source-destination
    midpoint and back; ``via_source``: to the source (best harvesting) and back;
    ``via_best_rate``: to the point of highest backscatter rate; ``multi_start``: all four.
    """
    table = {
        'straight': lambda: straight_line(sc),
        'via_midpoint': lambda: via_point(sc, midpoint(sc)),
        'via_source': lambda: via_point(sc, sc.source_xy_m),
        'via_best_rate': lambda: via_point(sc, best_rate_point(sc)),
    }
    if choice == 'multi_start':
        return [make() for make in table.values()]
    return [table[choice]()]


#: Initial paths whose waypoints all lie within this of an earlier one are the same start.
SAME_START_M = 1e-4


def distinct_paths(paths: list[np.ndarray]) -> list[np.ndarray]:
    """Drop paths that repeat an earlier one to within SAME_START_M at every waypoint.

    A BCD run is a deterministic function of its start, so a repeated start repeats the
    run.  This happens when the point of highest backscatter rate is the source-destination
    midpoint (for d_sd <= 2 H, e.g. the default scenario): via_best_rate is then
    via_midpoint.
    """
    kept: list[np.ndarray] = []
    for q in paths:
        if not any(np.max(np.linalg.norm(q - k, axis=1)) <= SAME_START_M for k in kept):
            kept.append(q)
    return kept
