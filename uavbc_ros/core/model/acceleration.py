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
exactly in the convex trajectory and joint steps: in their Clarabel programs
(:func:`add_acceleration`) and in the compiled slot solver's (:func:`with_acceleration`,
two slots per block), it is preserved by the line search's convex combinations of
feasible paths, and :func:`project_path` makes any start path feasible by the nearest
feasible path.
a_max = 0 means unlimited (nothing is added).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse

from ..errors import SubproblemError
from ..model import Scenario
from ..solvers.slot_ipm import SlotQcqp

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


def with_acceleration(sc: Scenario, prob: SlotQcqp) -> SlotQcqp | None:
    """Add D11 to a slot-structured step program (:mod:`.slot_ipm`); ``prob`` without a limit.

    ``prob`` is the trajectory or joint step (q_x, q_y its variables 0 and 1, the speed limit
    of eq. 1 its neighbour difference).  The solver's constraints couple two neighbouring
    blocks, a second difference three slots, so the program is rewritten with two slots per
    block: block J holds x_{2J} and x_{2J+1} (a dummy slot, fixed and unconstrained, pads an
    odd count).  Then every second difference q_{n+1} - 2 q_n + q_{n-1} lies in one block
    and the one before, and is a constraint with squares in both (qg):

    * per block, the constraints and equality rows of its two slots (the second slot's terms
      in x_{n-1} are terms in the first slot of the same block);
    * the speed limit between slots 2J-1, 2J and 2J, 2J+1: |q_n - q_{n-1}|^2 <= (V delta_t)^2;
    * the acceleration limit at the centres n = 2J and 2J - 1 (rows n = 1..N-1 of
      :func:`difference_operator`; n = 0 with ``sc.before_xy_m``), divided by its bound:
      |(q_{n+1} - 2 q_n + q_{n-1}) / (a_max delta_t^2)|^2 <= 1;
    * the rests of :func:`rest_pairs` as fixed positions, q_1 = q_I and q_{N-1} = q_F.

    The x-part of each block stays positive definite (no equality rows are added), which the
    block recursion needs near the optimum, where many of these constraints are active.
    :func:`.slot_ipm.solve` returns x by slot (``slot_shape``).  Returns ``prob`` itself
    when ``sc`` has no limit, None for fewer than two slots (then Clarabel solves the step).
    """
    if not limited(sc):
        return prob
    n1, k = prob.x0.shape
    if n1 < 3 or prob.step2 < 0.0 or prob.qg is not None or prob.slot_shape is not None:
        return None
    m, neq = prob.qb.shape[1], prob.neq
    nb = (n1 + 1) // 2
    pad = 2 * nb - n1                  # 1: a dummy slot after q_N

    def padded(a, fill=0.0):
        a = np.asarray(a)
        if not pad:
            return a
        return np.concatenate([a, np.full((pad,) + a.shape[1:], fill, dtype=a.dtype)])

    kk, mm = 2 * k, 2 * m + 4
    first, second = slice(0, k), slice(k, kk)            # the block's slots 2J and 2J + 1
    even, odd = slice(0, None, 2), slice(1, None, 2)
    out = SlotQcqp.empty(nb, kk, mm, 2 * neq)
    P, qd, qe, qa, qb, qf = (padded(a) for a in (prob.P, prob.qd, prob.qe, prob.qa, prob.qb,
                                                 prob.qf))
    active = padded(prob.active, False)
    out.P[:, first, first], out.P[:, second, second] = P[even], P[odd]
    out.c = padded(prob.c).reshape(nb, kk).copy()
    for rows, part, slots in ((slice(0, m), first, even), (slice(m, 2 * m), second, odd)):
        out.qd[:, rows, :, part] = qd[slots]
        out.qe[:, rows] = qe[slots]
        out.qa[:, rows, part] = qa[slots]
        out.qb[:, rows] = qb[slots]
        out.active[:, rows] = active[slots]
    out.qf[:, :m, second] = qf[even]          # slot 2J: terms in slot 2J - 1, block J - 1
    out.qa[:, m:2 * m, first] += qf[odd]      # slot 2J + 1: terms in slot 2J, this block
    if neq:
        ee, ef = (padded(np.reshape(a, (n1, neq, k))) for a in (prob.ee, prob.ef))
        eh = padded(np.reshape(prob.eh, (n1, neq)))
        out.ee[:, :neq, first], out.ef[:, :neq, second] = ee[even], ef[even]
        out.ee[:, neq:, second], out.ee[:, neq:, first] = ee[odd], ef[odd]
        out.eh[:, :neq], out.eh[:, neq:] = eh[even], eh[odd]
    fixed = padded(prob.fixed, True)
    x0 = np.concatenate([prob.x0, prob.x0[-pad:]]) if pad else prob.x0
    # the speed limit (eq. 1) and D11 at the centres 2J and 2J - 1
    speed_in, speed_out, centre, centre_before = range(2 * m, 2 * m + 4)
    qg = np.zeros((nb, mm, 2, kk))
    inv_a = 1.0 / sc.accel_step_m
    for t in range(2):
        a, b = t, k + t                       # q_{2J}[t] and q_{2J+1}[t] in the block
        out.qd[:, speed_in, t, a], qg[:, speed_in, t, b] = 1.0, -1.0
        out.qd[:, speed_out, t, b], out.qd[:, speed_out, t, a] = 1.0, -1.0
        out.qd[:, centre, t, b], out.qd[:, centre, t, a] = inv_a, -2.0 * inv_a
        qg[:, centre, t, b] = inv_a
        out.qd[:, centre_before, t, a] = inv_a
        qg[:, centre_before, t, b], qg[:, centre_before, t, a] = -2.0 * inv_a, inv_a
    out.qb[:, [speed_in, speed_out]] = -prob.step2
    out.qb[:, [centre, centre_before]] = -1.0
    blocks = np.arange(nb)
    last = n1 - 1                             # N
    out.active[:, speed_in] = (blocks >= 1) & (2 * blocks <= last)
    out.active[:, speed_out] = 2 * blocks + 1 <= last
    out.active[:, centre] = (blocks >= 1) & (2 * blocks <= last - 1)
    out.active[:, centre_before] = (blocks >= 1) & (2 * blocks <= last)
    if sc.before_xy_m is not None:            # centre 0: q_1 - 2 q_0 + q_{-1}
        out.active[0, centre] = True
        out.qe[0, centre] = np.asarray(sc.before_xy_m, dtype=float) * inv_a
    out.fixed = fixed.reshape(nb, kk).copy()
    out.x0 = x0.reshape(nb, kk).copy()
    for i, j in rest_pairs(sc, n1):           # q_i = q_j, q_j the fixed end point
        blk, half = divmod(i, 2)
        out.fixed[blk, half * k:half * k + 2] = True
        out.x0[blk, half * k:half * k + 2] = prob.x0[j, :2]
    out.qg = qg
    out.step2 = -1.0
    out.has_eq = neq > 0
    out.slot_shape = (n1, k)
    return out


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
