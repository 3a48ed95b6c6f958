"""Acceleration limit of the UB path (docs/model.md D11; not in the paper).

With ``scenario.max_accel_mps2`` = a_max > 0 every plan must meet

    |q_{n+1} - 2 q_n + q_{n-1}| <= a_max delta_t^2,   n = 0..N,

the change of the per-slot velocity (q_{n+1} - q_n) / delta_t between consecutive slots is
at most a_max delta_t.  The paper's q_I and q_F are positions without a velocity state, so
the two ends use virtual positions: q_{-1} = q_0 and q_{N+1} = q_N (the UB is at rest before
t_0 and after t_N, as the reference of :func:`.kinematics.reference_at` holds it), which
gives |q_1 - q_0| <= a_max delta_t^2 and |q_N - q_{N-1}| <= a_max delta_t^2.  A replan
from a moving UB passes its velocity as ``Scenario.before_xy_m`` (q_{-1}) instead.

The constraint is convex (a second-order cone per slot), so it is kept exactly in the
convex trajectory and joint steps (:func:`add_acceleration`), it is preserved by the line
search's convex combinations of feasible paths, and :func:`project_path` makes any start
path feasible by the nearest feasible path.  a_max = 0 means unlimited (nothing is added).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse

from .model import Scenario
from .tau_step import SubproblemError

#: Relative tightening of the speed and acceleration bounds in :func:`project_path`, so
#: that the interior-point answer meets them in :func:`.evaluate.evaluate_plan` too.
PROJECTION_MARGIN = 1.0e-7


def limited(sc: Scenario) -> bool:
    """Tell whether ``sc`` limits the acceleration (a_max > 0)."""
    return sc.max_accel_mps2 > 0.0


def difference_operator(sc: Scenario, n1: int) -> tuple[scipy.sparse.csr_matrix, np.ndarray]:
    """Return (D, c) with second differences D q + c, shapes (n1, n1) and (n1, 2).

    Row n is q_{n+1} - 2 q_n + q_{n-1} with q_{-1} = ``sc.before_xy_m`` (or q_0 when it is
    None: at rest) and q_{N+1} = q_N (at rest at q_F).
    """
    rows, cols, vals = [], [], []
    const = np.zeros((n1, 2))
    for n in range(n1):
        rows.append(n)
        cols.append(n)
        vals.append(-2.0)
        if n > 0:
            rows.append(n)
            cols.append(n - 1)
            vals.append(1.0)
        elif sc.before_xy_m is not None:
            const[0] = np.asarray(sc.before_xy_m, dtype=float)
        else:
            rows.append(n)
            cols.append(0)
            vals.append(1.0)
        rows.append(n)
        cols.append(min(n + 1, n1 - 1))
        vals.append(1.0)
    d = scipy.sparse.csr_matrix((vals, (rows, cols)), shape=(n1, n1))
    d.sum_duplicates()
    return d, const


def second_differences_m(sc: Scenario, q_xy_m: np.ndarray) -> np.ndarray:
    """Return |q_{n+1} - 2 q_n + q_{n-1}| for n = 0..N with the virtual end points; (N + 1,)."""
    q = np.asarray(q_xy_m, dtype=float)
    before = q[0] if sc.before_xy_m is None else np.asarray(sc.before_xy_m, dtype=float)
    ext = np.vstack([before[None, :], q, q[-1:]])
    d2 = ext[2:] - 2.0 * ext[1:-1] + ext[:-2]
    return np.sqrt(np.add.reduce(d2 * d2, axis=1))


def excess_m(sc: Scenario, q_xy_m: np.ndarray) -> float:
    """Largest |q_{n+1} - 2 q_n + q_{n-1}| - a_max delta_t^2 [m] (<= 0: the limit holds)."""
    return float(np.max(second_differences_m(sc, q_xy_m))) - sc.accel_step_m


def peak_accel_mps2(sc: Scenario, q_xy_m: np.ndarray) -> float:
    """Largest |q_{n+1} - 2 q_n + q_{n-1}| / delta_t^2 of a path, the virtual ends included."""
    return float(np.max(second_differences_m(sc, q_xy_m))) / sc.slot_s ** 2


def add_acceleration(prog, sc: Scenario, n1: int, qx0: int, qy0: int,
                     bound_m: float) -> None:
    """Add |D q + c|_n <= ``bound_m`` per slot (second-order cones of dimension 3).

    ``prog`` is a :class:`.conic.ConeProgram`; ``qx0``, ``qy0`` are the first columns of
    its q_x, q_y blocks.
    """
    d, const = difference_operator(sc, n1)
    coo = d.tocoo()
    base = 3 * coo.row
    rows = np.concatenate([base + 1, base + 2])
    cols = np.concatenate([qx0 + coo.col, qy0 + coo.col])
    vals = -np.concatenate([coo.data, coo.data])
    b = np.zeros(3 * n1)
    b[0::3] = bound_m
    b[1::3] = const[:, 0]
    b[2::3] = const[:, 1]
    order = np.lexsort((cols, rows))
    prog.add('soc', rows[order], cols[order], vals[order], b, soc_dim=3)


def max_reach_m(sc: Scenario, max_accel_mps2: float | None = None) -> float:
    """Longest straight distance flown in N slots from rest to rest (D11 ends).

    The largest displacement along any direction is that of the 1-D problem (project a
    path onto the direction): steps s_n <= min(V delta_t, (n + 1) A, (N - n) A) with
    A = a_max delta_t^2, which a path meets with equality.  Infinite when a_max = 0.
    """
    a = sc.max_accel_mps2 if max_accel_mps2 is None else max_accel_mps2
    if a <= 0.0:
        return math.inf
    big_a = a * sc.slot_s ** 2
    n = sc.num_slots
    k = np.arange(n, dtype=float)
    steps = np.minimum(np.minimum((k + 1.0) * big_a, (n - k) * big_a), sc.step_m)
    return float(np.sum(steps))


def min_accel_mps2(sc: Scenario, distance_m: float) -> float:
    """Smallest a_max with which ``distance_m`` can be flown from rest to rest (bisection)."""
    lo, hi = 0.0, 1.0
    while max_reach_m(sc, hi) < distance_m and hi < 1e12:
        hi *= 2.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if max_reach_m(sc, mid) >= distance_m:
            hi = mid
        else:
            lo = mid
    return hi


def project_path(sc: Scenario, q_xy_m: np.ndarray) -> np.ndarray | None:
    """Nearest path (least squares) meeting the end points, speed and acceleration limits.

    Solves min sum_n |q_n - q~_n|^2 s.t. q_0 = q_I, q_N = q_F, |q_{n+1} - q_n| <= V delta_t
    (eq. 1) and |q_{n+1} - 2 q_n + q_{n-1}| <= a_max delta_t^2 (D11), both bounds tightened
    by :data:`PROJECTION_MARGIN`.  Returns None when no path meets them (the problem is
    infeasible: a_max too small for the distance in time, or a replan's start velocity).
    """
    from .conic import ConeProgram
    q0 = np.asarray(q_xy_m, dtype=float)
    n1 = q0.shape[0]
    num = 2 * n1
    prog = ConeProgram(num)
    prog.add('zero', np.arange(4), np.array([0, n1, n1 - 1, 2 * n1 - 1]), np.ones(4),
             np.array([sc.start_xy_m[0], sc.start_xy_m[1], sc.end_xy_m[0], sc.end_xy_m[1]]))
    if n1 > 1:
        m = n1 - 1
        k = np.arange(m)
        base = 3 * k
        rows = np.concatenate([base + 1, base + 1, base + 2, base + 2])
        cols = np.concatenate([k + 1, k, n1 + k + 1, n1 + k])
        vals = np.concatenate([-np.ones(m), np.ones(m), -np.ones(m), np.ones(m)])
        b = np.zeros(3 * m)
        b[0::3] = sc.step_m * (1.0 - PROJECTION_MARGIN)
        order = np.lexsort((cols, rows))
        prog.add('soc', rows[order], cols[order], vals[order], b, soc_dim=3)
    add_acceleration(prog, sc, n1, 0, n1, sc.accel_step_m * (1.0 - PROJECTION_MARGIN))
    # the objective |q - q~|^2 divided by (V delta_t)^2: O(1) per slot that moves a step
    scale2 = max(sc.step_m, 1e-9) ** 2
    p_mat = scipy.sparse.identity(num, format='csc') * (2.0 / scale2)
    c = -2.0 * np.concatenate([q0[:, 0], q0[:, 1]]) / scale2
    try:
        x = prog.solve(p_mat, c)
    except SubproblemError:
        return None
    q = np.column_stack([x[:n1], x[n1:]])
    q[0] = sc.start_xy_m
    q[-1] = sc.end_xy_m
    return q
