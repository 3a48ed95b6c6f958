"""Acceleration limit of the UB path (docs/model.md D11; not in the paper).

With ``scenario.max_accel_mps2`` = a_max > 0 every plan must meet

    |q_{n+1} - 2 q_n + q_{n-1}| <= a_max delta_t^2,   n = 1..N-1,

the change of the per-slot velocity (q_{n+1} - q_n) / delta_t between consecutive slots is
at most a_max delta_t.  The paper's q_I and q_F are positions without a velocity state, so
the ends need a boundary condition.  The UB is at rest at both ends: q_1 = q_0 and
q_{N-1} = q_N (it hovers the first and the last slot).  That is the causal choice: a
follower that turns each corner of the plan within half a slot on either side
(:func:`.kinematics.blended_reference_at`) then leaves q_I no earlier than t_0 + delta_t / 2
and is at rest at q_F by t_N - delta_t / 2, with at most a_max of acceleration.  The
weaker condition with a virtual q_{-1} = q_0 (only |q_1 - q_0| <= a_max delta_t^2) lets the
UB be moving at t_0, so a vehicle that is handed the plan at t_0 starts half a slot late
and, on a plan that uses the whole limit, never catches up (measured: 2 m of lag at
a_max = 2 m/s^2, a replan).  A replan from a moving UB passes its velocity as
``Scenario.before_xy_m`` (a virtual q_{-1}) instead of the rest condition at the start:
|q_1 - 2 q_0 + q_{-1}| <= a_max delta_t^2.

The constraint is convex (a second-order cone per slot and two equalities), so it is kept
exactly in the convex trajectory and joint steps (:func:`add_acceleration`), it is
preserved by the line search's convex combinations of feasible paths, and
:func:`project_path` makes any start path feasible by the nearest feasible path.
a_max = 0 means unlimited (nothing is added).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse

from ..errors import SubproblemError
from ..model import Scenario

#: Relative tightening of the speed and acceleration bounds in :func:`project_path`, so
#: that the interior-point answer meets them in :func:`.evaluate.evaluate_plan` too.
PROJECTION_MARGIN = 1.0e-7


def limited(sc: Scenario) -> bool:
    """Tell whether ``sc`` limits the acceleration (a_max > 0)."""
    return sc.max_accel_mps2 > 0.0


def rest_pairs(sc: Scenario, n1: int) -> list[tuple[int, int]]:
    """Index pairs (i, j) with q_i = q_j: (1, 0) at rest at the start, (N - 1, N) at the end."""
    if n1 < 2:
        return []
    pairs = [] if sc.before_xy_m is not None else [(1, 0)]
    if (n1 - 2, n1 - 1) not in [(j, i) for i, j in pairs]:
        pairs.append((n1 - 2, n1 - 1))
    return pairs


def difference_operator(sc: Scenario, n1: int) -> tuple[scipy.sparse.csr_matrix, np.ndarray]:
    """Return (D, c): the bounded second differences are the rows of D q + c.

    Rows n = 1..N-1 are q_{n+1} - 2 q_n + q_{n-1}; with ``sc.before_xy_m`` a first row
    q_1 - 2 q_0 + q_{-1} with q_{-1} = before_xy_m (the constant in c).  Shapes (m, n1) and
    (m, 2).
    """
    interior = np.arange(1, max(n1 - 1, 1))          # n = 1..N-1
    first = sc.before_xy_m is not None and n1 >= 2
    off = 1 if first else 0
    m = interior.size + off
    r = off + np.arange(interior.size)
    rows = [np.repeat(r, 3)]
    cols = [np.column_stack([interior - 1, interior, interior + 1]).ravel()]
    vals = [np.tile([1.0, -2.0, 1.0], interior.size)]
    const = np.zeros((m, 2))
    if first:
        rows.insert(0, np.array([0, 0]))
        cols.insert(0, np.array([0, 1]))
        vals.insert(0, np.array([-2.0, 1.0]))
        const[0] = np.asarray(sc.before_xy_m, dtype=float)
    d = scipy.sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                        np.concatenate(cols))), shape=(m, n1))
    return d, const


def second_differences_m(sc: Scenario, q_xy_m: np.ndarray) -> np.ndarray:
    """Return |D q + c| of :func:`difference_operator`, the bounded second differences [m]."""
    q = np.asarray(q_xy_m, dtype=float)
    d2 = q[2:] - 2.0 * q[1:-1] + q[:-2]
    if sc.before_xy_m is not None and q.shape[0] >= 2:
        d2 = np.vstack([q[1] - 2.0 * q[0] + np.asarray(sc.before_xy_m, dtype=float), d2])
    return np.sqrt(np.add.reduce(d2 * d2, axis=1))


def rest_excess_m(sc: Scenario, q_xy_m: np.ndarray) -> float:
    """Largest |q_i - q_j| over :func:`rest_pairs` [m] (0: at rest where D11 requires it)."""
    q = np.asarray(q_xy_m, dtype=float)
    gaps = [float(np.hypot(*(q[i] - q[j]))) for i, j in rest_pairs(sc, q.shape[0])]
    return max(gaps, default=0.0)


def excess_m(sc: Scenario, q_xy_m: np.ndarray) -> float:
    """Largest violation of D11 [m]: second difference minus a_max delta_t^2, or rest gap.

    <= 0 (or 0 with no bounded row) when the limit holds.
    """
    d2 = second_differences_m(sc, q_xy_m)
    worst = float(np.max(d2)) - sc.accel_step_m if d2.size else -sc.accel_step_m
    return max(worst, rest_excess_m(sc, q_xy_m))


def peak_accel_mps2(sc: Scenario, q_xy_m: np.ndarray) -> float:
    """Return the largest |q_{n+1} - 2 q_n + q_{n-1}| / delta_t^2 of a path [m/s^2].

    With q_{-1} = q_0 and q_{N+1} = q_N: the velocity jumps a follower sees at t_0 and t_N.
    """
    q = np.asarray(q_xy_m, dtype=float)
    ext = np.vstack([q[:1], q, q[-1:]])
    d2 = ext[2:] - 2.0 * ext[1:-1] + ext[:-2]
    return float(np.max(np.sqrt(np.add.reduce(d2 * d2, axis=1)))) / sc.slot_s ** 2


def add_acceleration(prog, sc: Scenario, n1: int, qx0: int, qy0: int,
                     bound_m: float) -> None:
    """Add D11 to a program: |D q + c|_n <= ``bound_m`` (SOC, dimension 3) and the rests.

    ``prog`` is a :class:`.conic.ConeProgram`; ``qx0``, ``qy0`` are the first columns of
    its q_x, q_y blocks.  The rest conditions q_i = q_j of :func:`rest_pairs` are equality
    rows.
    """
    pairs = rest_pairs(sc, n1)
    if pairs:
        k = np.arange(len(pairs))
        i = np.array([p[0] for p in pairs])
        j = np.array([p[1] for p in pairs])
        rows = np.concatenate([2 * k, 2 * k, 2 * k + 1, 2 * k + 1])
        cols = np.concatenate([qx0 + i, qx0 + j, qy0 + i, qy0 + j])
        vals = np.concatenate([np.ones(k.size), -np.ones(k.size), np.ones(k.size),
                               -np.ones(k.size)])
        prog.add('zero', rows, cols, vals, np.zeros(2 * k.size))
    d, const = difference_operator(sc, n1)
    m = d.shape[0]
    if m == 0:
        return
    coo = d.tocoo()
    base = 3 * coo.row
    rows = np.concatenate([base + 1, base + 2])
    cols = np.concatenate([qx0 + coo.col, qy0 + coo.col])
    vals = -np.concatenate([coo.data, coo.data])
    b = np.zeros(3 * m)
    b[0::3] = bound_m
    b[1::3] = const[:, 0]
    b[2::3] = const[:, 1]
    order = np.lexsort((cols, rows))
    prog.add('soc', rows[order], cols[order], vals[order], b, soc_dim=3)


def max_reach_m(sc: Scenario, max_accel_mps2: float | None = None) -> float:
    """Longest straight distance flown in N slots from rest to rest (the D11 ends).

    The largest displacement along any direction is that of the 1-D problem (project a
    path onto the direction): steps s_0 = s_{N-1} = 0 (rest) and s_n <= min(V delta_t,
    n A, (N - 1 - n) A) with A = a_max delta_t^2, which a path meets with equality.
    Infinite when a_max = 0.
    """
    a = sc.max_accel_mps2 if max_accel_mps2 is None else max_accel_mps2
    if a <= 0.0:
        return math.inf
    big_a = a * sc.slot_s ** 2
    n = sc.num_slots
    k = np.arange(1, max(n - 1, 1), dtype=float)
    steps = np.minimum(np.minimum(k * big_a, (n - 1 - k) * big_a), sc.step_m)
    return float(np.sum(np.maximum(steps, 0.0)))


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
    from ..solvers.conic import ConeProgram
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
    for i, j in rest_pairs(sc, n1):      # exact rests (the solver meets them to ~1e-9)
        q[i] = q[j]
    return q


def mode(sc: Scenario) -> int:
    """0: no limit; 1: limit, at rest at the start; 2: limit, moving start (before_xy_m)."""
    if sc.max_accel_mps2 <= 0.0:
        return 0
    return 1 if sc.before_xy_m is None else 2
