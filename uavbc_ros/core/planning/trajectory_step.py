"""Trajectory step: the SCA subproblems P1.2^q (eqs. 46-53) and P2.2^q (eqs. 59-64).

The paper introduces slacks z_i^n >= (d_iu^n)^alpha and linearises in z (Lemmas 2 and 3).
Here the slacks are the squared distances themselves, u_i^n >= H^2 + ||q_n - w_i||^2, and
the same first-order bounds are taken in u (docs/model.md, "trajectory step"):

* the delivered bits log2(1 + A_n (u_s u_d)^(-alpha/2)) are convex in (u_s, u_d) for every
  alpha > 0, so their tangent at the previous iterate is a global lower bound (the role of
  Theta_2, eq. 49); maximising it with u tight gives the convex quadratic objective
  sum_n c_s^n ||q_n - w_s||^2 + c_d^n ||q_n - w_d||^2 to minimise;
* the harvested power g(u_s) (LEH: mu P_s omega_0 u_s^(-alpha/2); NLEH: the sigmoid of
  eq. 7b of that input power) is convex in u_s (always for LEH; for NLEH while the received
  power stays below nu, the convex branch of eq. 62), so its tangent is a lower bound and
  the per-slot energy-causality constraints become linear in u_s and conservative (the role
  of Lemma 3 / eqs. 52, 63, 64);
* (P1q2:c), the caching constraint, is implied for every trajectory when the uplink SNR is
  noise-normalised (R_u^n > R_d^n pointwise, see :func:`caching_implied`) and is then
  omitted; otherwise the planner re-imposes it exactly in the tau/eta steps and accepts a
  trajectory step only if the re-optimised plan is feasible and no worse (docs/model.md D6).

For alpha = 2 the slacks coincide with the paper's z and the subproblem is exactly
P1.2^q / P2.2^q without (P1q2:c).  The problem is a second-order cone program,
assembled directly for Clarabel (:class:`DirectTrajectoryStep`); the cvxpy model in
:mod:`.cvxpy_steps` is the readable reference.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import physics
from ..model import Scenario, squared_distance_m2
from ..solvers import slot_ipm
from ..solvers.conic import add_geometry, add_prefix_sums, ConeProgram
from ..solvers.slot_ipm import SlotQcqp


def caching_implied(sc: Scenario) -> bool:
    """Tell whether R_u^n >= R_d^n everywhere for eta <= eta_max, so (P1:b) always holds.

    SNR_d / SNR_u = e^{-E} omega_0 eta sigma_u^2 / (sigma_d^2 d_ud^alpha), largest at
    d_ud = H; with the noise-normalised uplink this is e^{-E} omega_0 eta_max / H^alpha.
    """
    ratio = (sc.theta * sc.uplink_noise_w * sc.eta_max
             / (sc.ref_gain * sc.altitude_m ** sc.path_loss_exponent))
    return ratio <= 1.0


def harvest_power_and_slope(sc: Scenario, u_s_m2: np.ndarray) -> tuple[np.ndarray,
                                                                       np.ndarray]:
    """g(u_s) and dg/du_s, harvested power as a function of the squared distance to w_s.

    :func:`.physics.harvest_power_and_slope`: the model's value and slope (eq. 7) through
    the received power (eq. 9).
    """
    return physics.harvest_power_and_slope(sc, u_s_m2)


@dataclasses.dataclass(frozen=True)
class TrajectoryData:
    """Coefficients of the trajectory step at the previous iterate (scaled, see below).

    Objective (minimise): c_s . u_s + c_d . u_d with u = H^2 + |q - w|^2 (slacks), the
    negated tangent of the delivered bits (Theta_2, eq. 49), divided by its largest weight.
    Energy: cumsum(e_coef * u_s) <= e_rhs, the tangent of the harvested energy (Lemma 3,
    eq. 63), divided by the largest per-slot energy.  Capped ((P1:b) may bind): maximise
    t <= f0 - c_s . u_s - c_d . u_d and t <= g0 - c_u . u_s, in units of the previous bits.
    """

    u_s0: np.ndarray
    u_d0: np.ndarray
    c_s: np.ndarray
    c_d: np.ndarray
    e_coef: np.ndarray
    e_rhs: np.ndarray
    f0: float = 0.0
    g0: float = 0.0
    c_u: np.ndarray | None = None


def trajectory_data(sc: Scenario, q_prev: np.ndarray, tau: np.ndarray, eta: np.ndarray,
                    capped: bool) -> TrajectoryData:
    """Linearise P1.2^q / P2.2^q at ``q_prev`` for fixed tau, eta (shapes (N + 1,))."""
    k = sc.path_loss_exponent / 2.0
    tau = np.asarray(tau, dtype=float)
    u_s0 = squared_distance_m2(q_prev, sc.source_xy_m, sc.altitude_m)
    u_d0 = squared_distance_m2(q_prev, sc.destination_xy_m, sc.altitude_m)
    weights = sc.bandwidth_hz * tau * sc.slot_s
    if capped:
        eta = np.full_like(tau, sc.eta_max)
    snr = physics.downlink_snr(sc, eta, physics.path_loss_product(sc, u_s0, u_d0, lumped=True))
    # gradient magnitude of log2(1 + snr(u_s, u_d)) wrt u_s and u_d (Theta_2, eq. 49)
    common = physics.rate_log_slope(snr, weights * k)
    c_s = common / u_s0
    c_d = common / u_d0
    scale = max(float(np.max(c_s)), float(np.max(c_d)), 1e-300)
    g, dg = harvest_power_and_slope(sc, u_s0)
    harvest_s = (1.0 - tau) * sc.slot_s
    coef = -harvest_s * dg                        # >= 0: harvest lost per m^2 away
    rhs = (sc.initial_energy_j
           + np.cumsum(harvest_s * (g - dg * u_s0) - tau * sc.slot_s * sc.circuit_power_w))
    e_scale = max(float(np.max(harvest_s * g)), sc.slot_s * sc.circuit_power_w, 1e-300)
    extra = {}
    if capped:
        snr_u = physics.uplink_snr(sc, u_s0, lumped=True)
        c_u = physics.rate_log_slope(snr_u, weights * k) / u_s0
        f_prev = float(np.sum(weights * np.log2(1.0 + snr)))
        g_prev = float(np.sum(weights * np.log2(1.0 + snr_u))) + sc.cache_budget_bits
        bits = max(min(f_prev, g_prev), 1.0)      # the binding side is O(1) after scaling
        extra = {'f0': (f_prev + c_s @ u_s0 + c_d @ u_d0) / bits,
                 'g0': (g_prev + c_u @ u_s0) / bits, 'c_u': c_u / bits}
        scale = bits
    return TrajectoryData(u_s0=u_s0, u_d0=u_d0, c_s=c_s / scale, c_d=c_d / scale,
                          e_coef=np.maximum(coef / e_scale, 0.0), e_rhs=rhs / e_scale,
                          **extra)


class DirectTrajectoryStep:
    """The trajectory step assembled directly for Clarabel (see :mod:`.conic`)."""

    def __init__(self, num_slots: int, trust_region: bool = False, capped: bool = False,
                 structured: bool = False):
        self.num_slots = num_slots
        self.capped = capped
        self.trust_region = trust_region
        # the capped step has a scalar epigraph variable: no slot structure, Clarabel only
        self.structured = structured and not capped and slot_ipm.available()
        self.backend = 'slot_ipm' if self.structured else 'clarabel'

    def solve(self, sc: Scenario, q_prev: np.ndarray, tau: np.ndarray, eta: np.ndarray,
              trust_radius_m: float = 0.0, warm: slot_ipm.WarmStart | None = None
              ) -> np.ndarray:
        """Solve the step of :meth:`TrajectoryStep.solve` (same result up to tolerance).

        With ``structured`` the slot-structured interior-point solver (:mod:`.slot_ipm`)
        runs first, warm-started from ``warm`` when given; should it not converge, Clarabel
        solves the same program.  The same as :meth:`prepare`,
        :func:`uavbc_ros.core.slot_ipm.solve_x` on its program, then :meth:`complete`.
        """
        data, prob = self.prepare(sc, q_prev, tau, eta, trust_radius_m)
        return self.complete(sc, q_prev, data, slot_ipm.solve_x(prob, warm)
                             if prob is not None else None, trust_radius_m)

    def prepare(self, sc: Scenario, q_prev: np.ndarray, tau: np.ndarray, eta: np.ndarray,
                trust_radius_m: float = 0.0) -> tuple[TrajectoryData, SlotQcqp | None]:
        """Step data at the previous iterate and, when ``structured``, the QCQP to solve.

        No QCQP (Clarabel solves the step) when ``sc`` limits the acceleration.
        """
        data = trajectory_data(sc, q_prev, tau, eta, self.capped)
        if not self.structured or sc.accel_step_m > 0.0:
            # the slot solver couples neighbouring slots only: the acceleration limit
            # (three slots, docs/model.md D11) is solved by Clarabel
            return data, None
        radius = trust_radius_m if self.trust_region else 0.0
        return data, trajectory_qcqp(sc, data, q_prev, radius)

    def complete(self, sc: Scenario, q_prev: np.ndarray, data: TrajectoryData,
                 x: np.ndarray | None, trust_radius_m: float = 0.0) -> np.ndarray:
        """Return the new trajectory from the structured solution ``x`` (or Clarabel's)."""
        n1 = self.num_slots + 1
        if x is not None:
            q = x[:, :2].copy()
            q[0] = sc.start_xy_m
            q[-1] = sc.end_xy_m
            return enforce_speed(q, sc.step_m)
        # uncapped, u_d only enters the objective: c_d . (H^2 + |q - w_d|^2) is written as a
        # diagonal quadratic in q, and the program has the blocks q_x, q_y, u_s, z only
        z0 = 4 * n1 if self.capped else 3 * n1
        num = 5 * n1 + 1 if self.capped else 4 * n1
        prog = ConeProgram(num)
        add_geometry(prog, sc, n1, u_d_includes_altitude=True,
                     trust_radius_m=trust_radius_m if self.trust_region else 0.0,
                     q_prev=q_prev, with_u_d=self.capped)
        add_prefix_sums(prog, n1, z0, [(2 * n1, data.e_coef)], upper=data.e_rhs)
        c = np.zeros(num)
        p_mat = None
        if self.capped:
            t = 5 * n1
            ix = np.arange(n1)
            # t + c_s.u_s + c_d.u_d <= f0 ;  t + c_u.u_s <= g0
            prog.add('nonneg', np.concatenate([[0], np.zeros(n1, int), np.zeros(n1, int),
                                               [1], np.ones(n1, int)]),
                     np.concatenate([[t], 2 * n1 + ix, 3 * n1 + ix, [t], 2 * n1 + ix]),
                     np.concatenate([[1.0], data.c_s, data.c_d, [1.0], data.c_u]),
                     np.array([data.f0, data.g0]))
            c[t] = -1.0
        else:
            c[2 * n1:3 * n1] = data.c_s
            w_d = sc.destination_xy_m
            c[:n1] = -2.0 * data.c_d * w_d[0]
            c[n1:2 * n1] = -2.0 * data.c_d * w_d[1]
            import scipy.sparse     # here: the compiled solver needs no scipy
            iq = np.arange(2 * n1)            # every q entry, zero or not: a fixed pattern
            p_mat = scipy.sparse.csc_matrix((np.tile(2.0 * data.c_d, 2), (iq, iq)),
                                            shape=(num, num))
        x = prog.solve(p_mat, c)
        q = np.column_stack([x[:n1], x[n1:2 * n1]])
        q[0] = sc.start_xy_m
        q[-1] = sc.end_xy_m
        return enforce_speed(q, sc.step_m)


def trajectory_qcqp(sc: Scenario, data: TrajectoryData, q_prev: np.ndarray,
                    trust_radius_m: float = 0.0) -> SlotQcqp:
    """Write the uncapped trajectory step as a slot-structured QCQP (:mod:`.slot_ipm`).

    Per slot x_n = (q_x, q_y, u_s, z): minimise c_s u_s + c_d |q - w_d|^2 subject to
    u_s >= H^2 + |q - w_s|^2, z <= e_rhs with the energy state z_n = z_{n-1} + e_coef u_s
    (eq. 63 as prefix sums), the speed limit, the end points and, with a radius, the trust
    region |q - q_prev| <= radius.  Same program as :class:`DirectTrajectoryStep`, with
    u_s <= :func:`reach_bound_m2` added: it holds for every flyable path, so no trajectory
    is cut off, but a slot with c_s = 0 and e_coef = 0 (tau = 1, no weight) no longer has
    an unbounded set of optimal u_s, on which an interior-point method diverges.
    """
    n1 = q_prev.shape[0]
    qx, qy, us, z = range(4)
    p = SlotQcqp.empty(n1, 4, 4 if trust_radius_m > 0.0 else 3)
    w_s, w_d = sc.source_xy_m, sc.destination_xy_m
    p.qd[:, 0, 0, qx] = 1.0
    p.qd[:, 0, 1, qy] = 1.0
    p.qe[:, 0, 0] = -w_s[0]
    p.qe[:, 0, 1] = -w_s[1]
    p.qa[:, 0, us] = -1.0
    p.qb[:, 0] = sc.altitude_m ** 2
    p.qa[:, 1, z] = 1.0
    p.qb[:, 1] = -data.e_rhs
    p.qa[:, 2, us] = 1.0
    p.qb[:, 2] = -reach_bound_m2(sc, n1, w_s)
    if trust_radius_m > 0.0:
        p.qd[:, 3, 0, qx] = 1.0
        p.qd[:, 3, 1, qy] = 1.0
        p.qe[:, 3, 0] = -q_prev[:, 0]
        p.qe[:, 3, 1] = -q_prev[:, 1]
        p.qb[:, 3] = -trust_radius_m ** 2
    p.active[:] = True
    p.ee[:, z] = 1.0
    p.ee[:, us] = -data.e_coef
    p.ef[1:, z] = -1.0
    p.P[:, qx, qx] = p.P[:, qy, qy] = 2.0 * data.c_d
    p.c[:, qx] = -2.0 * data.c_d * w_d[0]
    p.c[:, qy] = -2.0 * data.c_d * w_d[1]
    p.c[:, us] = data.c_s
    p.step2 = sc.step_m ** 2
    x0 = p.x0
    x0[:, :2] = q_prev
    x0[0, :2], x0[-1, :2] = sc.start_xy_m, sc.end_xy_m
    x0[:, us] = squared_distance_m2(x0[:, :2], w_s, sc.altitude_m)
    x0[:, z] = np.cumsum(data.e_coef * x0[:, us])
    p.fixed[0, :2] = p.fixed[-1, :2] = True
    return p


def reach_bound_m2(sc: Scenario, n1: int, w_xy_m: np.ndarray) -> np.ndarray:
    """Upper bound of H^2 + |q_n - w|^2 over every path that flies q_I -> q_F in N slots.

    |q_n - q_I| <= n V delta_t and |q_n - q_F| <= (N - n) V delta_t (eq. 1); 1 m of margin.
    """
    n = np.arange(n1)
    reach = np.minimum(np.linalg.norm(sc.start_xy_m - w_xy_m) + n * sc.step_m,
                       np.linalg.norm(sc.end_xy_m - w_xy_m) + (n1 - 1 - n) * sc.step_m)
    return sc.altitude_m ** 2 + (reach + 1.0) ** 2


def enforce_speed(q: np.ndarray, step_m: float) -> np.ndarray:
    """Meet ||q_{n+1} - q_n|| <= V delta_t (eq. 1) by blending with the straight line.

    Interior-point solutions can exceed the bound by ~1e-9 m; a warm start built from an
    earlier plan (replanning._feasible_warm_start) can exceed it by more.  The path
    (1 - lam) q + lam line, with line the straight line between the same end points (which is
    feasible whenever the problem is), has steps of at most (1 - lam) max_step + lam
    line_step, so the smallest such lam (with a margin) restores the bound exactly; for
    round-off no point moves by more than about the excess.  Returned unchanged when the
    straight line itself is at V max (then nothing else is flyable).
    """
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    if steps.size == 0 or np.max(steps) <= step_m:
        return q
    s = np.linspace(0.0, 1.0, q.shape[0])[:, None]
    line = (1.0 - s) * q[0] + s * q[-1]
    line_step = float(np.linalg.norm(q[-1] - q[0])) / max(q.shape[0] - 1, 1)
    excess = float(np.max(steps)) - step_m
    if line_step >= step_m:
        return q
    lam = min(1.0, excess / (step_m - line_step) * (1.0 + 1e-6) + 1e-12)
    return (1.0 - lam) * q + lam * line
