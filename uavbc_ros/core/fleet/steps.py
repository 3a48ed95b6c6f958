"""The fleet's blocks: the joint time split (an LP) and the separated trajectory step.

* :func:`time_split`: for fixed trajectories and eta, the time-splitting block of all UBs
  together is the linear program

      max  sum_k sum_n r_{k,n} tau_{k,n}
      s.t. energy causality of every UB's own buffer (P1t:d, per UB),
           caching of every UB, sum_n (r_{k,n} - u_{k,n}) tau_{k,n} <= sigma_k S (P1t:b),
           when it can bind (:func:`..trajectory_step.caching_implied`),
           sum_k tau_{k,n} <= c_n (time sharing in slot n; c_n = 1, or 1 / K for the
           benchmark with a fixed equal split), 0 <= tau <= 1,

  with the data of :meth:`..planner.Planner.tau_problem` per UB (P1^tau of each UB).  The
  time sharing couples the UBs slot by slot, so the single-UB greedy does not apply; HiGHS
  solves it in the energy-state form of :func:`..tau_step.tau_lp`.
* :func:`separated_step`: the trajectory step of one UB (P1.2^q / P2.2^q, the coefficients
  of :func:`..trajectory_step.trajectory_data`) with the other UBs' paths fixed and the
  separation |q_{k,n} - q_{j,n}| >= d_min linearised: |.| is convex, so its tangent at
  the current relative position r_n = q_{k,n}^j - q_{j,n}, e_n . (q_{k,n} - q_{j,n}) with
  e_n = r_n / |r_n|, is a global minorant, and e_n . (q_{k,n} - q_{j,n}) >= d_min implies
  the true constraint (the SCA of Wu, Zeng and Zhang, IEEE TWC 2018, applied to the
  distance instead of its square: the same constraint when |r_n| = d_min, a larger
  half-plane when |r_n| > d_min).  Clarabel solves the cone program of
  :class:`..trajectory_step.DirectTrajectoryStep` with these rows added.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..errors import SubproblemError
from ..model import Scenario
from ..planning.tau_step import TauProblem
from ..planning.trajectory_step import enforce_speed, trajectory_data
from ..solvers.conic import add_geometry, add_prefix_sums, ConeProgram


def time_split(problems: Sequence[TauProblem], share: np.ndarray | float = 1.0,
               include_caching: bool = False) -> list[np.ndarray]:
    """Optimum of the fleet's time-splitting LP (module docstring); one tau per UB.

    ``share`` is c_n (scalar or shape (N + 1,)).  Scaled to the largest rate and each UB's
    largest slot energy (docs/model.md D8); the answer is clipped onto [0, 1], onto the
    time sharing and onto each buffer's energy causality (HiGHS meets its rows to 1e-7).
    """
    from scipy import sparse
    from scipy.optimize import linprog

    k_ubs = len(problems)
    n1 = problems[0].bits_per_tau.size
    num = 2 * n1 * k_ubs
    b_scale = max(max(float(np.max(np.abs(p.bits_per_tau))) for p in problems), 1e-30)
    ix = np.arange(n1)
    # energy state of UB k (columns tau: 2 n1 k + i, s: 2 n1 k + n1 + i), row n1 k + i:
    # w_i tau_i + s_i - s_{i-1} = e_i (s_{-1} = E_0), as tau_step.tau_lp
    rows, cols, vals, b_eq, cost = [], [], [], [], np.zeros(num)
    ub_rows, ub_cols, ub_vals, b_ub = [], [], [], []
    for k, prob in enumerate(problems):
        o = 2 * n1 * k
        e_scale = max(float(np.max(prob.harvest_j + prob.circuit_j)), 1e-30)
        rows += [n1 * k + ix, n1 * k + ix, n1 * k + ix[1:]]
        cols += [o + ix, o + n1 + ix, o + n1 + ix[:-1]]
        vals += [(prob.harvest_j + prob.circuit_j) / e_scale, np.ones(n1), -np.ones(n1 - 1)]
        rhs = prob.harvest_j / e_scale
        rhs[0] += prob.initial_j / e_scale
        b_eq.append(rhs)
        cost[o:o + n1] = -prob.bits_per_tau / b_scale
        if include_caching:
            ub_rows.append(np.full(n1, len(b_ub)))
            ub_cols.append(o + ix)
            ub_vals.append((prob.bits_per_tau - prob.uplink_bits_per_tau) / b_scale)
            b_ub.append(np.array([prob.cached_bits / b_scale]))
    first = len(b_ub)
    for k in range(k_ubs):                   # sum_k tau_{k,i} <= c_i
        ub_rows.append(first + ix)
        ub_cols.append(2 * n1 * k + ix)
        ub_vals.append(np.ones(n1))
    share_n = np.broadcast_to(np.asarray(share, dtype=float), (n1,))
    b_ub.append(share_n)
    a_eq = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                     np.concatenate(cols))),
                             shape=(n1 * k_ubs, num))
    a_ub = sparse.csr_matrix((np.concatenate(ub_vals), (np.concatenate(ub_rows),
                                                        np.concatenate(ub_cols))),
                             shape=(first + n1, num))
    lower = np.zeros(num)
    upper = np.tile(np.concatenate([np.ones(n1), np.full(n1, np.inf)]), k_ubs)
    res = linprog(cost, A_ub=a_ub, b_ub=np.concatenate(b_ub), A_eq=a_eq,
                  b_eq=np.concatenate(b_eq), bounds=np.column_stack([lower, upper]),
                  method='highs')
    if res.status != 0:
        raise SubproblemError('fleet time-split LP (HiGHS) failed: ' + str(res.message))
    taus = [np.clip(res.x[2 * n1 * k:2 * n1 * k + n1], 0.0, 1.0) for k in range(k_ubs)]
    total = np.sum(taus, axis=0)
    over = total > share_n
    if over.any():                         # round-off of the LP: scale the slot down
        factor = np.where(over, share_n / np.where(total > 0, total, 1.0), 1.0)
        taus = [t * factor for t in taus]
    # lowering tau never breaks the time sharing or a later energy margin
    return [_onto_energy(prob, t) for prob, t in zip(problems, taus)]


def _onto_energy(prob: TauProblem, tau: np.ndarray) -> np.ndarray:
    """Scale ``tau`` by the largest s <= 1 that meets every energy margin of ``prob``.

    The margin is affine in tau, margin(s tau) = A - s B with A = margin(0) >= 0 and
    B = A - margin(tau) (P1t:d), so s = min(1, min_n A_n / B_n) (B_n > 0).
    """
    margin = prob.energy_margin_j(tau)
    if margin.min() >= 0.0:
        return tau
    full = prob.energy_margin_j(np.zeros_like(tau))
    used = full - margin
    ratio = np.where(used > 0.0, np.maximum(full, 0.0) / np.where(used > 0.0, used, 1.0), 1.0)
    scaled = tau * min(1.0, float(ratio.min()))
    if prob.energy_margin_j(scaled).min() < 0.0:      # round-off of the product
        scaled = scaled * (1.0 - 1e-12)
    return scaled


def separation_rows(q_prev: np.ndarray, others: Sequence[tuple[int, np.ndarray]],
                    d_min: float, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Half-planes e_n . q_n >= d_min + e_n . q_{j,n} of one UB; (E, rhs), E (M, N + 1, 2).

    ``others`` lists (j, q_j) of the other UBs.  Where two UBs coincide (|r_n| = 0) e_n is
    the direction from u_j to u_k, u_k the unit vector at k golden angles from the
    right of the UB's direction of flight: distinct for every pair, so coincident UBs are
    pushed apart in different directions.
    """
    normals, rhs = [], []
    travel = q_prev[-1] - q_prev[0]
    norm = float(np.linalg.norm(travel))
    right = np.array([travel[1], -travel[0]]) / norm if norm > 0 else np.array([0.0, -1.0])
    for j, q_j in others:
        r = q_prev - q_j
        dist = np.linalg.norm(r, axis=1)
        e = np.empty_like(r)
        ok = dist > 1e-9
        e[ok] = r[ok] / dist[ok, None]
        apart = _spread(right, index) - _spread(right, j)
        e[~ok] = apart / np.linalg.norm(apart)
        normals.append(e)
        rhs.append(d_min + np.einsum('ij,ij->i', e, q_j))
    return np.array(normals), np.array(rhs)


def _spread(right: np.ndarray, k: int) -> np.ndarray:
    """``right`` turned by k golden angles (the default direction of UB k, see above)."""
    angle = k * GOLDEN_ANGLE
    c, s = np.cos(angle), np.sin(angle)
    return np.array([c * right[0] - s * right[1], s * right[0] + c * right[1]])


#: 2 pi (1 - 1 / phi): consecutive multiples never coincide.
GOLDEN_ANGLE = 2.399963229728653


def separated_step(sc: Scenario, q_prev: np.ndarray, tau: np.ndarray, eta: np.ndarray,
                   others: Sequence[tuple[int, np.ndarray]], d_min: float, index: int,
                   energy: bool = True, near_m: float | None = None) -> np.ndarray:
    """One SCA trajectory step of UB ``index``, the others' paths ``others`` ((j, q_j)) fixed.

    The program of :class:`..trajectory_step.DirectTrajectoryStep` (uncapped: the fleet
    needs (P1:b) implied) plus the separation half-planes of :func:`separation_rows`
    (none when ``d_min`` is 0).  ``energy=False`` leaves out the energy rows (the repair of
    start paths: the exact time split that follows restores energy causality, at
    worst with tau = 0), and ``near_m`` keeps the half-planes of the slots where the UBs
    are closer than that only (the others can then come closer, which the true check
    judges).  Raises :class:`SubproblemError` when Clarabel fails (for
    example when the half-planes and the speed limit leave no path).
    """
    n1 = q_prev.shape[0]
    data = trajectory_data(sc, q_prev, tau, eta, False)
    num = 4 * n1
    prog = ConeProgram(num)
    add_geometry(prog, sc, n1, u_d_includes_altitude=True, with_u_d=False)
    add_prefix_sums(prog, n1, 3 * n1, [(2 * n1, data.e_coef)],
                    upper=data.e_rhs if energy else None)
    if d_min > 0.0 and others:
        normals, rhs = separation_rows(q_prev, others, d_min, index)
        ix = np.arange(n1)
        for m, (_, q_j) in enumerate(others):
            keep = ix if near_m is None else np.nonzero(
                np.linalg.norm(q_prev - q_j, axis=1) < near_m)[0]
            if keep.size == 0:
                continue
            local = np.arange(keep.size)
            rows = np.concatenate([local, local])
            cols = np.concatenate([keep, n1 + keep])
            vals = -np.concatenate([normals[m][keep, 0], normals[m][keep, 1]])
            prog.add('nonneg', rows, cols, vals, -rhs[m][keep])
    c = np.zeros(num)
    c[2 * n1:3 * n1] = data.c_s
    w_d = sc.destination_xy_m
    c[:n1] = -2.0 * data.c_d * w_d[0]
    c[n1:2 * n1] = -2.0 * data.c_d * w_d[1]
    import scipy.sparse
    iq = np.arange(2 * n1)
    p_mat = scipy.sparse.csc_matrix((np.tile(2.0 * data.c_d, 2), (iq, iq)), shape=(num, num))
    x = prog.solve(p_mat, c)
    q = np.column_stack([x[:n1], x[n1:2 * n1]])
    q[0] = sc.start_xy_m
    q[-1] = sc.end_xy_m
    return enforce_speed(q, sc.step_m)
