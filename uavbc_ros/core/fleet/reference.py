"""IPOPT reference of the fleet problem: all UBs' (q, tau, eta) jointly, non-convex.

The single-UB terms of :func:`..reference_ipopt.symbolic_terms` (P1:a, the uplink of
(P1:b) and the per-slot energy of eq. 8, in megabits and microjoules) per UB, plus the
fleet rows: sum_k tau_{k,n} <= 1 and |q_{k,n} - q_{j,n}|^2 >= d_min^2 for every pair
and slot.  Every answer is judged by :func:`.evaluate.evaluate_fleet` (true constraints,
SI units); a start is a fleet plan (e.g. the BCD's) or ``'straight'``.
"""

from __future__ import annotations

import itertools
import time

import casadi as ca
import numpy as np

from .evaluate import evaluate_fleet
from .scenario import FleetScenario
from ..model import energy_margin_j, straight_line
from ..reference.reference_ipopt import BITS_PER_MBIT, energy_neutral_tau, repair_energy
from ..reference.reference_ipopt import SPEED_MARGIN, symbolic_terms, UJ_PER_J


def solve_fleet_reference(fsc: FleetScenario, start='straight', max_wall_time_s: float = 120.0,
                          tolerance: float = 1e-9):
    """IPOPT on the joint fleet problem (no demand row); returns (qs, taus, etas, ev, info)."""
    n1 = fsc.num_slots + 1
    k_ubs = fsc.size
    xs, lbx, ubx, x0, g, lbg, ubg = [], [], [], [], [], [], []
    objective = 0
    taus_sym, q_sym = [], []
    for k, sc in enumerate(fsc.ubs):
        if start == 'straight':
            q0 = straight_line(sc)
            tau0 = energy_neutral_tau(sc, q0) / k_ubs
            eta0 = np.full(n1, sc.eta_max)
        else:
            q0 = start.plans[k].q_xy_m
            tau0, eta0 = start.plans[k].tau, start.plans[k].eta
        qx, qy = ca.SX.sym('qx%d' % k, n1), ca.SX.sym('qy%d' % k, n1)
        tau, eta = ca.SX.sym('tau%d' % k, n1), ca.SX.sym('eta%d' % k, n1)
        e = ca.SX.sym('e%d' % k, n1)
        delivered, uplink, slot_energy = symbolic_terms(sc)(qx, qy, tau, eta)
        objective += delivered
        prev = ca.vertcat(UJ_PER_J * sc.initial_energy_j, e[:-1])
        g += [e - prev - slot_energy,
              ((qx[1:] - qx[:-1]) ** 2 + (qy[1:] - qy[:-1]) ** 2) / sc.step_m ** 2,
              delivered - uplink - sc.cache_budget_bits / BITS_PER_MBIT]
        lbg += [np.zeros(n1), np.full(n1 - 1, -np.inf), [-np.inf]]
        ubg += [np.zeros(n1), np.full(n1 - 1, 1.0 - SPEED_MARGIN), [0.0]]
        lo_x, hi_x = np.full(n1, -1e6), np.full(n1, 1e6)
        lo_y, hi_y = np.full(n1, -1e6), np.full(n1, 1e6)
        lo_x[0] = hi_x[0] = sc.start_xy_m[0]
        lo_y[0] = hi_y[0] = sc.start_xy_m[1]
        lo_x[-1] = hi_x[-1] = sc.end_xy_m[0]
        lo_y[-1] = hi_y[-1] = sc.end_xy_m[1]
        xs += [qx, qy, tau, eta, e]
        lbx += [lo_x, lo_y, np.zeros(n1), np.zeros(n1), np.zeros(n1)]
        ubx += [hi_x, hi_y, np.ones(n1), np.full(n1, sc.eta_max), np.full(n1, np.inf)]
        x0 += [q0[:, 0], q0[:, 1], tau0, eta0,
               np.maximum(UJ_PER_J * energy_margin_j(sc, q0, tau0), 0.0)]
        taus_sym.append(tau)
        q_sym.append((qx, qy))
    g.append(sum(taus_sym))
    lbg.append(np.full(n1, -np.inf))
    ubg.append(np.ones(n1))
    if fsc.min_separation_m > 0.0:
        for i, j in itertools.combinations(range(k_ubs), 2):
            d2 = (q_sym[i][0] - q_sym[j][0]) ** 2 + (q_sym[i][1] - q_sym[j][1]) ** 2
            g.append(d2 / fsc.min_separation_m ** 2)
            lbg.append(np.full(n1, 1.0 + 1e-9))
            ubg.append(np.full(n1, np.inf))
    nlp = {'x': ca.vertcat(*xs), 'f': -objective, 'g': ca.vertcat(*g)}
    solver = ca.nlpsol('fleet_ipopt', 'ipopt', nlp, {
        'print_time': False, 'ipopt.print_level': 0, 'ipopt.sb': 'yes',
        'ipopt.max_iter': 3000, 'ipopt.max_wall_time': float(max_wall_time_s),
        'ipopt.tol': tolerance, 'ipopt.constr_viol_tol': 1e-10})
    t0 = time.perf_counter()
    out = solver(x0=np.concatenate(x0), lbx=np.concatenate(lbx), ubx=np.concatenate(ubx),
                 lbg=np.concatenate([np.ravel(v) for v in lbg]),
                 ubg=np.concatenate([np.ravel(v) for v in ubg]))
    solve_s = time.perf_counter() - t0
    x = np.asarray(out['x']).ravel()
    qs, taus, etas = [], [], []
    for k, sc in enumerate(fsc.ubs):
        blk = x[5 * n1 * k:5 * n1 * (k + 1)]
        q = np.column_stack([blk[:n1], blk[n1:2 * n1]])
        q[0], q[-1] = sc.start_xy_m, sc.end_xy_m
        qs.append(q)
        taus.append(repair_energy(sc, q, np.clip(blk[2 * n1:3 * n1], 0.0, 1.0)))
        etas.append(np.clip(blk[3 * n1:4 * n1], 0.0, sc.eta_max))
    total = np.sum(taus, axis=0)
    if total.max() > 1.0:
        taus = [t / np.maximum(total, 1.0) for t in taus]
    ev = evaluate_fleet(fsc, qs, taus, etas, check_demand=False)
    stats = solver.stats()
    return qs, taus, etas, ev, {'status': str(stats['return_status']), 'solve_time_s': solve_s,
                                'start': start if isinstance(start, str) else 'bcd'}
