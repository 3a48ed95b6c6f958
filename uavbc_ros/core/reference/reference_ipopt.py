"""Independent reference solver: the full non-convex P1 / P2 solved jointly by IPOPT.

The planner (Algorithms 1 and 2 of Tran et al., arXiv 2011.07955) splits the problem into
blocks (tau, eta, trajectory) and convexifies the trajectory block.  This module solves the
ORIGINAL problem instead, jointly in (q, tau, eta), with the interior-point solver IPOPT
through CasADi, so that the BCD result can be compared with an independent local optimum
(issue 3, "Verification"; issue 7, speed comparison).

The non-linear program, with the formulas of :mod:`uavbc_ros.core.model` written
symbolically (shapes: q (N + 1, 2), tau and eta (N + 1,)):

* objective (P1:a): max B sum_n tau_n delta_t log2(1 + Theta eta_n P_s / (d_su^a d_ud^a)),
  d^2 = H^2 + ||q_n - w||^2 (eq. 3), a = alpha / 2 (Lemma 1);
* caching (P1:b): delivered <= B sum_n tau_n delta_t log2(1 + omega_0 P_s / d_su^alpha
  [/ sigma_d^2]) + sigma S (or the remaining cache credit of a replan, ``cache_budget_bits``);
* demand (P1:c, optional): delivered >= S;
* energy causality (P1:d / P2:c, eq. 8 per slot as in docs/model.md D3): with the stored
  energy e_n = E_0 + sum_{i<=n} ((1 - tau_i) delta_t P_h(q_i) - tau_i delta_t P_c), e_n >= 0
  for every n; P_h is the linear model (eq. 7a) for P1 and the sigmoid (eq. 7b) for P2.
  By default the cumulative sums are carried by the auxiliary state e (one equality per
  slot) so that the constraint Jacobian stays sparse; ``energy_form='cumulative'`` writes
  the sums literally (dense Jacobian).  Both describe the same feasible set;
* speed (P1:e) in squared form ||q_{n+1} - q_n||^2 <= (V_max delta_t)^2;
* end points (P1:f) q_0 = q_I, q_N = q_F (fixed by bounds);
* with ``scenario.max_accel_mps2`` > 0 the acceleration limit of docs/model.md D11 in
  squared form |q_{n+1} - 2 q_n + q_{n-1}|^2 <= (a_max delta_t^2)^2 for n = 1..N-1, at
  rest in the first and last slot (q_1 = q_I, q_{N-1} = q_F by bounds; a replan's
  ``Scenario.before_xy_m`` replaces the first rest by a row with q_{-1}); path starts are
  then projected onto the feasible paths first (:func:`.acceleration.project_path`);
* 0 <= tau_n <= 1 (P1:g), 0 <= eta_n <= eta_max (P1:h).

Scaling (docs/model.md D8): bits in megabits, energies in microjoules, squared steps
divided by (V_max delta_t)^2.  The answer is always re-checked in SI units by
:func:`uavbc_ros.core.evaluate.evaluate_plan`, whose verdict is the ``feasible`` flag.
IPOPT meets the (scaled) equality constraints only to its tolerance, so the energy state
may be a few 1e-9 uJ off; :func:`repair_energy` then lowers tau in the affected slots by
exactly the missing amount (never more) and the result says so in ``repaired``.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Iterable

import casadi as ca
import numpy as np

from .. import physics
from ..config import Config
from ..evaluate import evaluate_plan, PlanEvaluation
from ..model import energy_margin_j, harvest_power_w, midpoint, Scenario, straight_line, via_point
from ..model.acceleration import project_path, rest_pairs

#: Scale factors of the NLP (docs/model.md D8).
BITS_PER_MBIT = 1.0e6
UJ_PER_J = 1.0e6

#: Relative tightening of the squared speed bound, so that a step meeting the NLP's bound
#: to IPOPT's tolerance still meets ||q_{n+1} - q_n|| <= V_max delta_t in evaluate_plan.
SPEED_MARGIN = 1.0e-9

#: IPOPT defaults of :func:`solve_reference` (max_iter, max_wall_time, tol, constr_viol_tol).
MAX_ITERATIONS = 3000
MAX_WALL_TIME_S = 60.0
TOLERANCE = 1.0e-9
CONSTRAINT_TOLERANCE = 1.0e-10


@dataclasses.dataclass
class ReferenceResult:
    """Outcome of one IPOPT solve of the full P1 / P2.

    ``q_xy_m`` has shape (N + 1, 2), ``tau`` and ``eta`` shape (N + 1,).
    ``objective_bits`` and ``feasible`` come from :func:`evaluate_plan` (SI units, true
    constraints); ``ipopt_objective_bits`` is IPOPT's own (scaled back) objective value.
    ``status`` is IPOPT's return status (e.g. ``Solve_Succeeded``,
    ``Maximum_Iterations_Exceeded``, ``Maximum_WallTime_Exceeded``).  ``solve_time_s`` is the
    wall time of the IPOPT call alone, ``build_time_s`` that of building the NLP.
    """

    q_xy_m: np.ndarray
    tau: np.ndarray
    eta: np.ndarray
    objective_bits: float
    ipopt_objective_bits: float
    status: str
    success: bool
    feasible: bool
    solve_time_s: float
    build_time_s: float
    iterations: int
    start: str
    repaired: bool
    evaluation: PlanEvaluation

    @property
    def served_bits(self) -> float:
        """Objective plus sigma S (docs/model.md D2)."""
        return self.evaluation.served_bits

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary without the plan arrays."""
        return {'start': self.start, 'status': self.status, 'success': bool(self.success),
                'feasible': bool(self.feasible), 'objective_bits': float(self.objective_bits),
                'ipopt_objective_bits': float(self.ipopt_objective_bits),
                'solve_time_s': float(self.solve_time_s),
                'build_time_s': float(self.build_time_s),
                'iterations': int(self.iterations), 'repaired': bool(self.repaired),
                'failed_constraints': self.evaluation.failed()}


# --- symbolic model: the formulas of uavbc_ros.core.physics on CasADi expressions -------
def _squared_distance(sc: Scenario, qx, qy, w_xy_m: np.ndarray):
    """H^2 + ||q_n - w||^2 (eq. 3), element-wise on CasADi vectors."""
    return physics.squared_distance_xy_m2(qx, qy, w_xy_m, sc.altitude_m)


def _harvest_power_uw(sc: Scenario, d2s):
    """Harvested power in microwatts at squared source distance d2s (eq. 7 of eq. 9)."""
    p_in_w = physics.received_power_w(sc, d2s)
    model = physics.harvest_model(sc.harvest_model)
    return UJ_PER_J * model.power_w(sc, p_in_w, xp=physics.CASADI)


def symbolic_terms(sc: Scenario) -> ca.Function:
    """Build the CasADi function (q_x, q_y, tau, eta) -> (delivered, uplink, slot energy).

    ``delivered`` is (P1:a) in megabits, ``uplink`` the right-hand side of (P1:b) without
    sigma S in megabits, and ``slot_energy`` has shape (N + 1,):
    (1 - tau_n) delta_t P_h(q_n) - tau_n delta_t P_c in microjoules (eq. 8).  Used by the NLP
    and by the tests that check these formulas against :func:`evaluate_plan`.
    """
    n1 = sc.num_slots + 1
    qx = ca.SX.sym('qx', n1)
    qy = ca.SX.sym('qy', n1)
    tau = ca.SX.sym('tau', n1)
    eta = ca.SX.sym('eta', n1)
    delivered, uplink, slot_energy = _terms(sc, qx, qy, tau, eta)
    return ca.Function('p1_terms', [qx, qy, tau, eta], [delivered, uplink, slot_energy],
                       ['qx', 'qy', 'tau', 'eta'], ['delivered_mbit', 'uplink_mbit',
                                                    'slot_energy_uj'])


def _terms(sc: Scenario, qx, qy, tau, eta):
    d2s = _squared_distance(sc, qx, qy, sc.source_xy_m)
    d2d = _squared_distance(sc, qx, qy, sc.destination_xy_m)
    snr_d = physics.downlink_snr(sc, eta, physics.path_loss_product(sc, d2s, d2d),
                                 xp=physics.CASADI)
    snr_u = physics.uplink_snr(sc, d2s)
    scale = sc.slot_s / BITS_PER_MBIT
    delivered = scale * ca.sum1(tau * physics.rate_bps(sc, snr_d, xp=physics.CASADI))
    uplink = scale * ca.sum1(tau * physics.rate_bps(sc, snr_u, xp=physics.CASADI))
    p_c_uw = UJ_PER_J * sc.circuit_power_w
    slot_energy = sc.slot_s * ((1.0 - tau) * _harvest_power_uw(sc, d2s) - tau * p_c_uw)
    return delivered, uplink, slot_energy


def _accel_rows(sc: Scenario, qx, qy):
    """Bounded second differences of D11 squared, over (a_max delta_t^2)^2.

    Rows n = 1..N-1, |q_{n+1} - 2 q_n + q_{n-1}|^2, and with ``Scenario.before_xy_m`` also
    |q_1 - 2 q_0 + q_{-1}|^2; the rests (q_1 = q_0 at the start without before_xy_m,
    q_{N-1} = q_N) are bounds of the variables.
    """
    d2x = qx[2:] - 2.0 * qx[1:-1] + qx[:-2]
    d2y = qy[2:] - 2.0 * qy[1:-1] + qy[:-2]
    if sc.before_xy_m is not None:
        d2x = ca.vertcat(qx[1] - 2.0 * qx[0] + float(sc.before_xy_m[0]), d2x)
        d2y = ca.vertcat(qy[1] - 2.0 * qy[0] + float(sc.before_xy_m[1]), d2y)
    return (d2x ** 2 + d2y ** 2) / sc.accel_step_m ** 2


# --- starts -------------------------------------------------------------------------------
def energy_neutral_tau(sc: Scenario, q_xy_m: np.ndarray) -> np.ndarray:
    """tau_n = P_h / (P_h + P_c): each slot spends exactly what it harvests (feasible, eq. 8)."""
    p_h = harvest_power_w(sc, q_xy_m)
    return np.clip(p_h / (p_h + sc.circuit_power_w), 0.0, 1.0)


def start_plan(sc: Scenario, start: Any) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """Resolve a start into (name, q, tau, eta).

    ``start`` is ``'straight'`` (q_I -> q_F at constant speed), ``'via_midpoint'`` (fly to
    the source-destination midpoint, hover, fly back: :func:`model.via_point`), a tuple
    ``(q, tau, eta)`` or any object with ``q_xy_m``, ``tau`` and ``eta`` attributes (e.g. a
    :class:`PlanResult`; its name is ``plan:<scheme>``).  Path-only starts use the
    energy-neutral tau and eta = eta_max.
    """
    if isinstance(start, str):
        if start == 'straight':
            q = straight_line(sc)
        elif start == 'via_midpoint':
            q = via_point(sc, midpoint(sc))
        else:
            raise ValueError('unknown start {!r}: use straight, via_midpoint, a (q, tau, eta) '
                             'tuple or a plan'.format(start))
        if sc.accel_step_m > 0.0:
            projected = project_path(sc, q)
            q = projected if projected is not None else q
        tau = energy_neutral_tau(sc, q)
        eta = np.full(sc.num_slots + 1, sc.eta_max)
        return start, q, tau, eta
    if isinstance(start, tuple) and len(start) == 3:
        q, tau, eta = start
        name = 'given'
    else:
        q, tau, eta = start.q_xy_m, start.tau, start.eta
        name = 'plan:' + str(getattr(start, 'scheme', 'given'))
    return (name, np.array(q, dtype=float), np.array(tau, dtype=float),
            np.array(eta, dtype=float))


# --- the solver ---------------------------------------------------------------------------
def repair_energy(sc: Scenario, q_xy_m: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Lower tau slot by slot, just enough that every energy margin of eq. (8) is >= 0.

    One forward pass over the slots: where the stored energy would become negative in slot
    n, tau_n is lowered to the value at which slot n ends with exactly zero stored energy
    (or to 0).  Lowering tau in a slot only raises the margins of later slots, so no slot
    is lowered more than necessary.
    """
    tau = np.clip(np.array(tau, dtype=float), 0.0, 1.0)
    p_h = harvest_power_w(sc, q_xy_m)
    stored_j = sc.initial_energy_j
    for n in range(tau.size):
        gain_j = sc.slot_s * ((1.0 - tau[n]) * p_h[n] - tau[n] * sc.circuit_power_w)
        if stored_j + gain_j < 0.0:
            tau[n] = max(0.0, (stored_j + sc.slot_s * p_h[n])
                         / (sc.slot_s * (p_h[n] + sc.circuit_power_w)))
            gain_j = sc.slot_s * ((1.0 - tau[n]) * p_h[n] - tau[n] * sc.circuit_power_w)
        stored_j += gain_j
    return tau


def solve_reference(cfg: Config | Scenario, start: Any = 'straight', check_demand: bool = True,
                    max_iterations: int = MAX_ITERATIONS,
                    max_wall_time_s: float = MAX_WALL_TIME_S,
                    tolerance: float = TOLERANCE,
                    constraint_tolerance: float = CONSTRAINT_TOLERANCE,
                    energy_form: str = 'state') -> ReferenceResult:
    """Solve the full P1 (linear EH) or P2 (sigmoid EH) jointly in (q, tau, eta) with IPOPT.

    Parameters
    ----------
    cfg : Config or Scenario
        The problem; the EH model comes from ``harvest.model``.
    start : str, tuple or plan
        Initial point, see :func:`start_plan`.
    check_demand : bool
        Impose (P1:c) delivered >= S.  Note that a start that does not meet S is an
        infeasible start for IPOPT (it copes, but may end in a local infeasibility).
    max_iterations, max_wall_time_s : int, float
        IPOPT ``max_iter`` and ``max_wall_time`` [s].
    tolerance, constraint_tolerance : float
        IPOPT ``tol`` and ``constr_viol_tol`` (in the scaled units).
    energy_form : str
        ``state``: auxiliary stored-energy variables e_n >= 0 with one equality per slot
        (sparse Jacobian, the default); ``cumulative``: the constraints of eq. (8) written
        literally, E_0 + sum_{i<=n} (...) >= 0 (a dense lower-triangular Jacobian).  Same
        feasible set.

    """
    sc = cfg if isinstance(cfg, Scenario) else Scenario.from_config(cfg)
    t_build = time.perf_counter()
    name, q0, tau0, eta0 = start_plan(sc, start)
    n1 = sc.num_slots + 1
    qx = ca.SX.sym('qx', n1)
    qy = ca.SX.sym('qy', n1)
    tau = ca.SX.sym('tau', n1)
    eta = ca.SX.sym('eta', n1)
    energy_uj = ca.SX.sym('e', n1)
    delivered, uplink, slot_energy = _terms(sc, qx, qy, tau, eta)

    e0_uj = UJ_PER_J * sc.initial_energy_j
    if energy_form == 'state':
        previous = ca.vertcat(e0_uj, energy_uj[:-1])
        g_energy = energy_uj - previous - slot_energy        # == 0
        energy_ub = np.zeros(n1)
    elif energy_form == 'cumulative':
        g_energy = e0_uj + ca.cumsum(slot_energy)            # >= 0
        energy_ub = np.full(n1, np.inf)
    else:
        raise ValueError('energy_form must be state or cumulative, got {!r}'.format(
            energy_form))
    step2 = (qx[1:] - qx[:-1]) ** 2 + (qy[1:] - qy[:-1]) ** 2
    g_speed = step2 / sc.step_m ** 2                          # <= 1 - margin
    g_cache = delivered - uplink - sc.cache_budget_bits / BITS_PER_MBIT   # <= 0
    g_list = [g_energy, g_speed, g_cache]
    lbg = [np.zeros(n1), np.full(n1 - 1, -np.inf), [-np.inf]]
    ubg = [energy_ub, np.full(n1 - 1, 1.0 - SPEED_MARGIN), [0.0]]
    if sc.accel_step_m > 0.0 and n1 > 2:
        g_accel = _accel_rows(sc, qx, qy)               # <= 1 - margin
        g_list.append(g_accel)
        lbg.append(np.full(g_accel.shape[0], -np.inf))
        ubg.append(np.full(g_accel.shape[0], 1.0 - SPEED_MARGIN))
    if check_demand:
        g_list.append(sc.demand_bits / BITS_PER_MBIT - delivered)   # <= 0
        lbg.append([-np.inf])
        ubg.append([0.0])

    x = ca.vertcat(qx, qy, tau, eta, *([energy_uj] if energy_form == 'state' else []))
    big = 1.0e6
    lbx_qx = np.full(n1, -big)
    ubx_qx = np.full(n1, big)
    lbx_qy = np.full(n1, -big)
    ubx_qy = np.full(n1, big)
    lbx_qx[0] = ubx_qx[0] = sc.start_xy_m[0]
    lbx_qy[0] = ubx_qy[0] = sc.start_xy_m[1]
    lbx_qx[-1] = ubx_qx[-1] = sc.end_xy_m[0]
    lbx_qy[-1] = ubx_qy[-1] = sc.end_xy_m[1]
    if sc.accel_step_m > 0.0:
        for i, j in rest_pairs(sc, n1):     # at rest in the first / last slot (D11)
            point = sc.start_xy_m if j == 0 else sc.end_xy_m
            lbx_qx[i] = ubx_qx[i] = point[0]
            lbx_qy[i] = ubx_qy[i] = point[1]
    lbx = [lbx_qx, lbx_qy, np.zeros(n1), np.zeros(n1)]
    ubx = [ubx_qx, ubx_qy, np.ones(n1), np.full(n1, sc.eta_max)]
    x0 = [q0[:, 0], q0[:, 1], np.clip(tau0, 0.0, 1.0), np.clip(eta0, 0.0, sc.eta_max)]
    if energy_form == 'state':
        lbx.append(np.zeros(n1))
        ubx.append(np.full(n1, np.inf))
        x0.append(np.maximum(UJ_PER_J * energy_margin_j(sc, q0, tau0), 0.0))
    lbx, ubx, x0 = np.concatenate(lbx), np.concatenate(ubx), np.concatenate(x0)
    nlp = {'x': x, 'f': -delivered, 'g': ca.vertcat(*g_list)}
    options = {
        'print_time': False,
        'ipopt.print_level': 0,
        'ipopt.sb': 'yes',
        'ipopt.max_iter': int(max_iterations),
        'ipopt.max_wall_time': float(max_wall_time_s),
        'ipopt.tol': float(tolerance),
        'ipopt.constr_viol_tol': float(constraint_tolerance),
    }
    solver = ca.nlpsol('p1_ipopt', 'ipopt', nlp, options)
    build_time = time.perf_counter() - t_build

    t_solve = time.perf_counter()
    out = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=np.concatenate([np.ravel(v) for v in lbg]),
                 ubg=np.concatenate([np.ravel(v) for v in ubg]))
    solve_time = time.perf_counter() - t_solve
    stats = solver.stats()

    xs = np.asarray(out['x']).ravel()
    q = np.column_stack([xs[:n1], xs[n1:2 * n1]])
    q[0] = sc.start_xy_m
    q[-1] = sc.end_xy_m
    tau_raw = np.clip(xs[2 * n1:3 * n1], 0.0, 1.0)
    eta_s = np.clip(xs[3 * n1:4 * n1], 0.0, sc.eta_max)
    tau_s = repair_energy(sc, q, tau_raw)
    repaired = bool(np.any(tau_s != tau_raw))
    evaluation = evaluate_plan(sc, q, tau_s, eta_s, check_demand=check_demand)
    return ReferenceResult(
        q_xy_m=q, tau=tau_s, eta=eta_s, objective_bits=evaluation.objective_bits,
        ipopt_objective_bits=-float(out['f']) * BITS_PER_MBIT,
        status=str(stats['return_status']), success=bool(stats['success']),
        feasible=evaluation.feasible, solve_time_s=solve_time, build_time_s=build_time,
        iterations=int(stats.get('iter_count', -1)), start=name, repaired=repaired,
        evaluation=evaluation)


DEFAULT_STARTS = ('straight', 'via_midpoint')


def best_reference(cfg: Config | Scenario, starts: Iterable[Any] = DEFAULT_STARTS,
                   **options: Any) -> tuple[ReferenceResult, list[ReferenceResult]]:
    """Solve from several starts; return (best feasible result, all results).

    The best is the feasible result with the highest ``objective_bits``; when none is
    feasible, the one with the highest objective.  ``options`` go to
    :func:`solve_reference`.
    """
    results = [solve_reference(cfg, start=s, **options) for s in starts]
    if not results:
        raise ValueError('best_reference needs at least one start')
    feasible = [r for r in results if r.feasible]
    pool = feasible or results
    return max(pool, key=lambda r: r.objective_bits), results
