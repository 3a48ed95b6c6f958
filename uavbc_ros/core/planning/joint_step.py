"""Joint (trajectory, time-splitting) SCA step: refinement after the paper's BCD.

The BCD of Algorithms 1 and 2 optimises q with tau fixed.  The energy-causality constraints
(P1:d) couple the two blocks, so BCD can stop at a point that is optimal block by block but
not for the joint problem (docs/model.md, "joint refinement", has measured examples: a slot
whose tau is 0 gets no weight in the trajectory step, so it is never moved to where it would
be worth backscattering).  This step convexifies P1 / P2 in (q, tau) together around the
current plan, with minorants that are tight there, so every step is feasible for the true
constraints and never lowers the true objective:

* tau_n R_n(u) with R_n convex in the squared distances u (Lemma 2): R_n >= its tangent l_n,
  and for x = tau_n >= 0 the bilinear x l is bounded below by the concave quadratic
      x y >= 1/2 m (a x + y / a) - m^2 / 4 - (a x - y / a)^2 / 4,  m = a x^j + y^j / a,
  (from x y = ((a x + y/a)^2 - (a x - y/a)^2) / 4 with the convex square linearised);
* (1 - tau_n) delta_t P_h(u_s) in the energy constraints the same way, with x = 1 - tau_n;
* the slacks u may exceed the true squared distances: R and P_h decrease in u, so the bounds
  stay valid.

The result is a second-order cone program in (q, u_s, u_d, tau, v), assembled directly for
Clarabel (:class:`DirectJointStep`; cvxpy reference model in :mod:`.cvxpy_steps`).  It is
used only when (P1:b) is implied (noise-normalised uplink, see
:func:`uavbc_ros.core.trajectory_step.caching_implied`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .trajectory_step import harvest_power_and_slope
from .. import physics
from ..model import Scenario, squared_distance_m2
from ..solvers import slot_ipm
from ..solvers.conic import add_geometry, add_prefix_sums, ConeProgram
from ..solvers.slot_ipm import SlotQcqp


@dataclasses.dataclass(frozen=True)
class JointData:
    """Coefficients of the joint step at the previous iterate (see the module docstring).

    Objective (maximise): obj_tau . tau + obj_us . u_s + obj_ud . u_d
    - 1/4 |sq_a * tau + sq_c + sq_us * u_s + sq_ud * u_d|^2, in units of the largest
    per-slot rate.  Energy: v >= (en_b * tau + en_c + en_hb * u_s)^2 and
    cumsum(en_tau * tau + en_us * u_s - v / 4) >= en_rhs, in units of the largest per-slot
    harvest.  u_s, u_d include H^2.
    """

    obj_tau: np.ndarray
    obj_us: np.ndarray
    obj_ud: np.ndarray
    sq_a: np.ndarray
    sq_c: np.ndarray
    sq_us: np.ndarray
    sq_ud: np.ndarray
    en_tau: np.ndarray
    en_us: np.ndarray
    en_b: np.ndarray
    en_c: np.ndarray
    en_hb: np.ndarray
    en_rhs: np.ndarray


def joint_data(sc: Scenario, q_prev: np.ndarray, tau_prev: np.ndarray, eta: np.ndarray
               ) -> JointData:
    """Minorants of the joint step at (q_prev, tau_prev) for fixed eta."""
    k = sc.path_loss_exponent / 2.0
    tau0 = np.clip(np.asarray(tau_prev, dtype=float), 0.0, 1.0)
    us0 = squared_distance_m2(q_prev, sc.source_xy_m, sc.altitude_m)
    ud0 = squared_distance_m2(q_prev, sc.destination_xy_m, sc.altitude_m)
    # rate per unit tau R_n (bits) and its tangent slopes in u (Lemma 2, eq. 49)
    w_bits = sc.bandwidth_hz * sc.slot_s
    snr = physics.downlink_snr(sc, eta, physics.path_loss_product(sc, us0, ud0, lumped=True))
    rate0 = w_bits * np.log2(1.0 + snr)
    common = physics.rate_log_slope(snr, w_bits * k)
    bits = max(float(np.max(rate0)), 1e-300)
    r0 = rate0 / bits
    cs = common / us0 / bits
    cd = common / ud0 / bits
    l0 = r0 + cs * us0 + cd * ud0          # y = l0 - cs u_s - cd u_d (tangent, scaled)
    a = np.sqrt(np.maximum(r0, 1e-6))
    m = a * tau0 + r0 / a
    # harvested energy per slot at tau = 0 and its tangent slope (eq. 7, Lemma 3)
    g, dg = harvest_power_and_slope(sc, us0)
    e0 = sc.slot_s * g
    e_scale = max(float(np.max(e0)), sc.slot_s * sc.circuit_power_w, 1e-300)
    e0s = e0 / e_scale
    hs = -sc.slot_s * dg / e_scale                 # >= 0
    k0 = e0s + hs * us0                            # y' = k0 - hs u_s
    b = np.sqrt(np.maximum(e0s, 1e-6))
    mp = b * (1.0 - tau0) + e0s / b
    circuit = sc.slot_s * sc.circuit_power_w / e_scale
    # minorant of (1 - tau) y': 1/2 m' (b (1 - tau) + y' / b) - m'^2 / 4 - v / 4,
    # v >= (b (1 - tau) - y' / b)^2 = (-b tau + b - k0 / b + (hs / b) u_s)^2
    const = 0.5 * mp * (b + k0 / b) - 0.25 * mp ** 2
    return JointData(
        obj_tau=0.5 * m * a, obj_us=-0.5 * m * cs / a, obj_ud=-0.5 * m * cd / a,
        # a tau - y / a = a tau - l0 / a + (cs / a) u_s + (cd / a) u_d
        sq_a=a, sq_c=-l0 / a, sq_us=cs / a, sq_ud=cd / a,
        en_tau=-0.5 * mp * b - circuit, en_us=-0.5 * mp * hs / b, en_b=-b,
        en_c=b - k0 / b, en_hb=hs / b,
        en_rhs=-sc.initial_energy_j / e_scale - np.cumsum(const))


class DirectJointStep:
    """The joint step assembled directly for Clarabel (see :mod:`.conic`) or slot-structured.

    Variables: q_x, q_y, u_s, u_d, tau, v, z (energy state), each of length N + 1.
    """

    def __init__(self, num_slots: int, structured: bool = False):
        self.num_slots = num_slots
        self.structured = structured and slot_ipm.available()
        self.backend = 'slot_ipm' if self.structured else 'clarabel'

    def solve(self, sc: Scenario, q_prev: np.ndarray, tau_prev: np.ndarray,
              eta: np.ndarray, warm: slot_ipm.WarmStart | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """Solve the step of :meth:`JointStep.solve` (same result up to solver tolerance).

        With ``structured`` the slot-structured interior-point solver (:mod:`.slot_ipm`)
        runs first, warm-started from ``warm`` when given; should it not converge, Clarabel
        solves the same program.  The same as :meth:`prepare`,
        :func:`uavbc_ros.core.slot_ipm.solve_x` on its program, then :meth:`complete`.
        """
        d, prob = self.prepare(sc, q_prev, tau_prev, eta)
        return self.complete(sc, d, slot_ipm.solve_x(prob, warm) if prob is not None
                             else None)

    def prepare(self, sc: Scenario, q_prev: np.ndarray, tau_prev: np.ndarray,
                eta: np.ndarray) -> tuple[JointData, SlotQcqp | None]:
        """Minorants at the previous iterate and, when ``structured``, the QCQP to solve."""
        d = joint_data(sc, q_prev, tau_prev, eta)
        # the acceleration limit (D11) couples three slots: Clarabel solves that step
        structured = self.structured and not sc.accel_step_m > 0.0
        return d, joint_qcqp(sc, d, q_prev, tau_prev) if structured else None

    def complete(self, sc: Scenario, d: JointData, x: np.ndarray | None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(q, tau) from the structured solution ``x``; when it is None, Clarabel solves."""
        if x is not None:
            q = x[:, :2].copy()
            q[0] = sc.start_xy_m
            q[-1] = sc.end_xy_m
            return q, np.clip(x[:, 4], 0.0, 1.0)
        n1 = self.num_slots + 1
        ix = np.arange(n1)
        us, ud, tau, v, z = 2 * n1, 3 * n1, 4 * n1, 5 * n1, 6 * n1
        num = 7 * n1
        prog = ConeProgram(num)
        add_geometry(prog, sc, n1, u_d_includes_altitude=True)
        # v_n >= r_n^2:  |(2 r, v - 1)| <= v + 1,  r = en_b tau + en_c + en_hb u_s
        base = 3 * ix
        prog.add('soc',
                 np.concatenate([base, base + 1, base + 1, base + 2]),
                 np.concatenate([v + ix, tau + ix, us + ix, v + ix]),
                 np.concatenate([-np.ones(n1), -2.0 * d.en_b, -2.0 * d.en_hb, -np.ones(n1)]),
                 np.column_stack([np.ones(n1), 2.0 * d.en_c, -np.ones(n1)]).ravel(),
                 soc_dim=3)
        add_prefix_sums(prog, n1, z, [(tau, d.en_tau), (us, d.en_us),
                                      (v, np.full(n1, -0.25))], lower=d.en_rhs)
        prog.add('nonneg', np.concatenate([ix, n1 + ix]), np.concatenate([tau + ix, tau + ix]),
                 np.concatenate([-np.ones(n1), np.ones(n1)]),
                 np.concatenate([np.zeros(n1), np.ones(n1)]))
        # objective: min -lin.x + 1/4 |M x + sq_c|^2 = 1/2 x' (M'M / 2) x + (M' sq_c / 2 - lin).x
        import scipy.sparse     # here: the compiled solver needs no scipy
        m_mat = scipy.sparse.csr_matrix(
            (np.concatenate([d.sq_a, d.sq_us, d.sq_ud]),
             (np.concatenate([ix, ix, ix]), np.concatenate([tau + ix, us + ix, ud + ix]))),
            shape=(n1, num))
        p_mat = (0.5 * (m_mat.T @ m_mat)).tocsc()
        c = np.asarray(0.5 * (m_mat.T @ d.sq_c)).ravel()
        c[tau:tau + n1] -= d.obj_tau
        c[us:us + n1] -= d.obj_us
        c[ud:ud + n1] -= d.obj_ud
        x = prog.solve(p_mat, c)
        q = np.column_stack([x[:n1], x[n1:2 * n1]])
        q[0] = sc.start_xy_m
        q[-1] = sc.end_xy_m
        return q, np.clip(x[tau:tau + n1], 0.0, 1.0)


#: Per-slot variables of the joint step in the structured solver (:mod:`.slot_ipm`).
JOINT_VARS = ('q_x', 'q_y', 'u_s', 'u_d', 'tau', 'z')


def joint_qcqp(sc: Scenario, d: JointData, q_prev: np.ndarray, tau_prev: np.ndarray
               ) -> SlotQcqp:
    """Write the joint step as a slot-structured QCQP (the program of DirectJointStep).

    Per slot x_n = (q_x, q_y, u_s, u_d, tau, z); constraints u_s >= H^2 + |q - w_s|^2,
    u_d >= H^2 + |q - w_d|^2, 0 <= tau <= 1, z >= en_rhs, the speed limit, the end points,
    and the energy state as one convex constraint per slot,

        z_n - z_{n-1} <= en_tau tau + en_us u_s - (en_b tau + en_hb u_s + en_c)^2 / 4,

    (z_{-1} = 0).  With z_n >= en_rhs_n this holds for some z exactly when the prefix sums
    of DirectJointStep do (take z at its upper bound); it replaces that program's slack
    v >= (...)^2 and the equality z_n = z_{n-1} + ... - v / 4, so a slot has 6 variables and
    no equality row, and the solver's blocks shrink from 8 to 6 (CHANGELOG.md, performance
    item 23).  Unlike the trajectory step (``reach_bound_m2``) no upper bound on u is needed:
    the square term of the objective (coefficients sq_us, sq_ud > 0) keeps the optimal set
    bounded.  The start point is the previous iterate with tight slacks.
    """
    n1 = q_prev.shape[0]
    qx, qy, us, ud, tau, z = range(6)
    p = SlotQcqp.empty(n1, 6, 6)
    p.has_eq = False
    h2 = sc.altitude_m ** 2
    for i, (u, w) in enumerate(((us, sc.source_xy_m), (ud, sc.destination_xy_m))):
        p.qd[:, i, 0, qx] = 1.0
        p.qd[:, i, 1, qy] = 1.0
        p.qe[:, i, 0] = -w[0]
        p.qe[:, i, 1] = -w[1]
        p.qa[:, i, u] = -1.0
        p.qb[:, i] = h2
    # energy state: (r / 2)^2 - en_tau tau - en_us u_s + z_n - z_{n-1} <= 0
    p.qd[:, 2, 0, tau] = 0.5 * d.en_b
    p.qd[:, 2, 0, us] = 0.5 * d.en_hb
    p.qe[:, 2, 0] = 0.5 * d.en_c
    p.qa[:, 2, tau] = -d.en_tau
    p.qa[:, 2, us] = -d.en_us
    p.qa[:, 2, z] = 1.0
    p.qf[1:, 2, z] = -1.0
    p.qa[:, 3, tau] = -1.0
    p.qa[:, 4, tau] = 1.0
    p.qb[:, 4] = -1.0
    p.qa[:, 5, z] = -1.0
    p.qb[:, 5] = d.en_rhs
    p.active[:] = True
    # objective: 1/4 (sq_a tau + sq_us u_s + sq_ud u_d + sq_c)^2 - obj . x
    mvec = np.zeros((n1, 6))
    mvec[:, tau], mvec[:, us], mvec[:, ud] = d.sq_a, d.sq_us, d.sq_ud
    p.P = 0.5 * mvec[:, :, None] * mvec[:, None, :]
    p.c = 0.5 * d.sq_c[:, None] * mvec
    p.c[:, tau] -= d.obj_tau
    p.c[:, us] -= d.obj_us
    p.c[:, ud] -= d.obj_ud
    p.step2 = sc.step_m ** 2
    x0 = p.x0
    x0[:, qx], x0[:, qy] = q_prev[:, 0], q_prev[:, 1]
    x0[0, :2], x0[-1, :2] = sc.start_xy_m, sc.end_xy_m
    x0[:, us] = squared_distance_m2(x0[:, :2], sc.source_xy_m, sc.altitude_m)
    x0[:, ud] = squared_distance_m2(x0[:, :2], sc.destination_xy_m, sc.altitude_m)
    x0[:, tau] = np.clip(tau_prev, 0.0, 1.0)
    r = d.en_b * x0[:, tau] + d.en_hb * x0[:, us] + d.en_c
    x0[:, z] = np.cumsum(d.en_tau * x0[:, tau] + d.en_us * x0[:, us] - 0.25 * r ** 2)
    p.fixed[0, :2] = p.fixed[-1, :2] = True
    return p
