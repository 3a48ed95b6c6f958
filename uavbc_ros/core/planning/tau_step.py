"""Time-splitting step: P1^tau (eqs. 19-22) and P2^tau, exact and as Theorem 1 writes it.

For a fixed trajectory q and reflection coefficients eta, P1^tau is the linear program

    max_tau   sum_n r_n tau_n                                  r_n = delta_t R_d^n   (P1t:a)
    s.t.      sum_n (r_n - u_n) tau_n <= sigma S              u_n = delta_t R_u^n   (P1t:b)
              E_0 + sum_{i<=n} (e_i - (e_i + c) tau_i) >= 0   for every n             (P1t:d)
              0 <= tau_n <= 1                                                        (P1t:e)

with e_n = delta_t P_h(q_n) the energy slot n harvests when tau_n = 0 (eq. 7a or 7b) and
c = delta_t P_c.  The demand constraint (P1t:c) is left out of the step: the step maximises
the same quantity, so it only decides feasibility, which the planner checks on the result.

* :func:`tau_exact` solves the LP exactly.  Substituting x_n = (e_n + c) tau_n turns the
  energy constraints into capacities on the nested prefix sets {0..n} plus box bounds: a
  laminar family, whose feasible set is a polymatroid, so the greedy order by
  r_n / (e_n + c) is optimal (Edmonds).  When the greedy plan violates (P1t:b) (possible only
  when R_d can exceed R_u, i.e. the literal uplink SNR of docs/model.md D1), the LP is solved
  by HiGHS instead.
* :func:`tau_closed_form` implements eq. (23) / eq. (56) as written: candidates (23a) and
  (23b), keeping the best one that meets the true constraints (docs/model.md D4).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import SubproblemError
from ..solvers import slot_ipm


@dataclasses.dataclass(frozen=True)
class TauProblem:
    """Data of P1^tau / P2^tau in SI units; arrays of shape (N + 1,).

    ``bits_per_tau`` r_n = delta_t R_d^n, ``uplink_bits_per_tau`` u_n = delta_t R_u^n,
    ``harvest_j`` e_n = delta_t P_h(q_n), ``circuit_j`` c = delta_t P_c, ``initial_j`` E_0,
    ``cached_bits`` sigma S.
    """

    bits_per_tau: np.ndarray
    uplink_bits_per_tau: np.ndarray
    harvest_j: np.ndarray
    circuit_j: float
    initial_j: float
    cached_bits: float

    def objective(self, tau: np.ndarray) -> float:
        """sum_n r_n tau_n [bit]."""
        return float(self.bits_per_tau @ tau)

    def energy_margin_j(self, tau: np.ndarray) -> np.ndarray:
        """E_0 + prefix sums of e_i - (e_i + c) tau_i; must be >= 0."""
        return self.initial_j + (self.harvest_j - (self.harvest_j + self.circuit_j)
                                 * tau).cumsum()

    def caching_margin_bits(self, tau: np.ndarray) -> float:
        """Return sigma S - sum (r_n - u_n) tau_n, which must be >= 0."""
        return float(self.cached_bits - (self.bits_per_tau - self.uplink_bits_per_tau) @ tau)

    def is_feasible(self, tau: np.ndarray, rel_tol: float = 1e-9) -> bool:
        """True-constraint check of a candidate tau (with a small relative tolerance)."""
        energy_scale = max(float(np.sum(self.harvest_j)) + self.initial_j, 1e-30)
        bits_scale = max(float(np.sum(self.bits_per_tau)), self.cached_bits, 1.0)
        return bool(np.all(tau >= -rel_tol) and np.all(tau <= 1 + rel_tol)
                    and np.min(self.energy_margin_j(tau)) >= -rel_tol * energy_scale
                    and self.caching_margin_bits(tau) >= -rel_tol * bits_scale)


def tau_greedy(prob: TauProblem, compiled: bool = True) -> np.ndarray:
    """Exact optimum of P1^tau without (P1t:b), by the polymatroid greedy (module doc).

    Slots are taken in decreasing bits-per-joule order r_n / (e_n + c); each receives the
    largest tau_n that keeps every later prefix energy constraint satisfied.  O(N^2) in the
    worst case with vectorised prefix updates; slots left of an exhausted prefix are skipped
    in O(1).  The loop runs compiled (:func:`uavbc_ros.core.slot_ipm.tau_greedy_fill`, the
    same operations in the same order) when the library is built, else (or with
    ``compiled=False``) in Python.
    """
    r = np.asarray(prob.bits_per_tau, dtype=float)
    e = np.asarray(prob.harvest_j, dtype=float)
    w = e + prob.circuit_j
    n1 = r.size
    tau = np.zeros(n1)
    # slack_n = E_0 + sum_{i<=n} e_i - sum_{i<=n} w_i tau_i (current choice)
    # ndarray methods: the same operations as np.cumsum / np.argsort / np.clip, without
    # their dispatch (the greedy runs for every line-search candidate of the planner)
    slack = prob.initial_j + e.cumsum()
    order = (-(r / np.where(w > 0, w, np.inf))).argsort(kind='stable')
    if compiled:
        filled = slot_ipm.tau_greedy_fill(r, w, order, slack)
        if filled is not None:
            return filled.clip(0.0, 1.0)
    # Once the slack of slot j is exhausted, no slot i <= j can take any tau (its room is
    # min(slack[i:]) <= slack[j] = 0): those are skipped without touching the array.
    dead_upto = -1
    r_list, w_list = r.tolist(), w.tolist()
    for i in order.tolist():
        w_i = w_list[i]
        if i <= dead_upto or r_list[i] <= 0.0 or w_i <= 0.0:
            continue
        tail = slack[i:]
        j = int(tail.argmin())
        room = float(tail[j])
        if room <= 0.0:
            dead_upto = max(dead_upto, i + j)
            continue
        if w_i < room:
            tau[i] = 1.0
            tail -= w_i
        else:
            tau[i] = room / w_i
            tail -= room            # tail[j] becomes exactly 0
            dead_upto = max(dead_upto, i + j)
    return np.clip(tau, 0.0, 1.0)


def _energy_rows(prob: TauProblem, extra_columns: int = 0):
    """Energy causality (P1t:d) as LP rows over [tau (N+1), s (N+1), ``extra_columns``].

    s_n - s_{n-1} + w_n tau_n = e_n with s_{-1} = E_0 (sparse, two nonzeros per row), in
    units of the largest per-slot harvest + circuit energy; bits are in units of
    ``b_scale``, the largest bits per unit tau (docs/model.md D8).  Returns
    ``(b_scale, a_eq, b_eq)``.
    """
    from scipy import sparse    # here: most plans never solve an LP, and scipy is slow to load

    r = np.asarray(prob.bits_per_tau, dtype=float)
    n1 = r.size
    e_scale = max(float(np.max(prob.harvest_j + prob.circuit_j)), 1e-30)
    b_scale = max(float(np.max(np.abs(r))), 1e-30)
    e = prob.harvest_j / e_scale
    w = (prob.harvest_j + prob.circuit_j) / e_scale
    eye = sparse.identity(n1, format='csr')
    shift = sparse.eye(n1, k=-1, format='csr')
    blocks = [sparse.diags(w), eye - shift]
    if extra_columns:
        blocks.append(sparse.csr_matrix((n1, extra_columns)))
    a_eq = sparse.hstack(blocks, format='csr')
    b_eq = e.copy()
    b_eq[0] += prob.initial_j / e_scale
    return b_scale, a_eq, b_eq


def _solve_lp(what: str, cost, a_ub, b_ub, a_eq, b_eq, bounds) -> np.ndarray:
    """Solve one tau LP with HiGHS; SubproblemError naming ``what`` when it fails."""
    from scipy.optimize import linprog  # here, as scipy.sparse in _energy_rows

    res = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq,
                  bounds=bounds, method='highs')
    if res.status != 0:
        raise SubproblemError('{} (HiGHS) failed: {}'.format(what, res.message))
    return res.x


def tau_lp(prob: TauProblem, include_caching: bool = True) -> np.ndarray:
    """Optimum of P1^tau by the HiGHS LP solver (independent of the greedy).

    Variables [tau (N+1), s (N+1)] with the energy states of :func:`_energy_rows`,
    s >= 0; scaled to microjoules and megabits (docs/model.md D8).
    """
    from scipy import sparse

    r = np.asarray(prob.bits_per_tau, dtype=float)
    n1 = r.size
    b_scale, a_eq, b_eq = _energy_rows(prob)
    cost = np.concatenate([-r / b_scale, np.zeros(n1)])
    a_ub = b_ub = None
    if include_caching:
        a_ub = sparse.csr_matrix(np.concatenate(
            [(r - prob.uplink_bits_per_tau) / b_scale, np.zeros(n1)])[None, :])
        b_ub = np.array([prob.cached_bits / b_scale])
    bounds = [(0.0, 1.0)] * n1 + [(0.0, None)] * n1
    x = _solve_lp('tau LP', cost, a_ub, b_ub, a_eq, b_eq, bounds)
    return np.clip(x[:n1], 0.0, 1.0)


def tau_lp_capped(prob: TauProblem) -> np.ndarray:
    """Joint optimum of the tau and eta blocks when (P1:b) may bind.

    ``prob.bits_per_tau`` must be evaluated at eta = eta_max.  For any tau, the best eta
    delivers min(F(tau, eta_max), U(tau) + sigma S) (scale eta down onto the cap,
    :func:`uavbc_ros.core.eta_step.eta_exact`), so the two blocks together are the LP

        max t   s.t.  t <= sum_n r_n tau_n,   t <= sigma S + sum_n u_n tau_n,
                      energy causality (P1t:d),   0 <= tau_n <= 1,

    solved here with HiGHS (variables [tau, s, t], scaled as in :func:`tau_lp`).  Solving tau
    at fixed eta_max and then capping eta would waste the uplink: a lower eta lets more slots
    backscatter within the same cache budget.
    """
    from scipy import sparse

    r = np.asarray(prob.bits_per_tau, dtype=float)
    u = np.asarray(prob.uplink_bits_per_tau, dtype=float)
    n1 = r.size
    b_scale, a_eq, b_eq = _energy_rows(prob, extra_columns=1)
    cost = np.concatenate([np.zeros(2 * n1), [-1.0]])
    a_ub = sparse.csr_matrix(np.vstack([
        np.concatenate([-r / b_scale, np.zeros(n1), [1.0]]),
        np.concatenate([-u / b_scale, np.zeros(n1), [1.0]])]))
    b_ub = np.array([0.0, prob.cached_bits / b_scale])
    bounds = [(0.0, 1.0)] * n1 + [(0.0, None)] * n1 + [(None, None)]
    x = _solve_lp('capped tau LP', cost, a_ub, b_ub, a_eq, b_eq, bounds)
    return _repair_energy(prob, np.clip(x[:n1], 0.0, 1.0))


def tau_exact(prob: TauProblem) -> np.ndarray:
    """Exact optimum of P1^tau / P2^tau (greedy, HiGHS when the caching constraint binds)."""
    tau = tau_greedy(prob)
    if prob.caching_margin_bits(tau) >= -1e-9 * max(prob.objective(tau), 1.0):
        return _repair_energy(prob, tau)
    return _repair_energy(prob, tau_lp(prob, include_caching=True))


def _repair_energy(prob: TauProblem, tau: np.ndarray) -> np.ndarray:
    """Remove round-off energy deficits by shrinking the offending slots' tau."""
    margin = prob.energy_margin_j(tau)
    if margin.min() >= 0.0:
        return tau
    tau = tau.copy()
    w = prob.harvest_j + prob.circuit_j
    for n in np.nonzero(margin < 0.0)[0]:
        deficit = -prob.energy_margin_j(tau)[n]
        if deficit <= 0.0:
            continue
        # take the deficit (plus one ulp-level pad) back from the last active slot <= n
        for i in range(n, -1, -1):
            if tau[i] > 0.0:
                cut = min(tau[i], deficit * (1.0 + 1e-12) / w[i] + 1e-15)
                tau[i] -= cut
                deficit -= cut * w[i]
                if deficit <= 0.0:
                    break
    return np.clip(tau, 0.0, 1.0)


def tau_closed_form(prob: TauProblem, num_slots: int, slot_s: float) -> np.ndarray:
    """Theorem 1 (eq. 23) / Proposition 1 (eq. 56) as written, best feasible candidate.

    (23a): tau_n = [sigma S / (N delta_t (R_d^n - R_u^n))]_0^1, only if R_d^n > R_u^n for all
    n.  (23b): tau_n = [chi_n / (chi_n + delta_t P_c)]_0^1 with chi_n = e_n, the energy the
    slot harvests at tau_n = 0 (chi_1 of eq. B5 for LEH, chi_2 of eq. 56 for NLEH).  Of the
    candidates that meet the true constraints the one with the larger objective is kept;
    tau = 0 is the fallback when neither does.  ``num_slots`` is N, ``slot_s`` delta_t.
    """
    r = prob.bits_per_tau
    u = prob.uplink_bits_per_tau
    candidates = []
    rd_minus_ru = (r - u) / slot_s
    if np.all(rd_minus_ru > 0.0):
        candidates.append(np.clip(prob.cached_bits / (num_slots * slot_s * rd_minus_ru),
                                  0.0, 1.0))
    chi = prob.harvest_j
    candidates.append(np.clip(chi / (chi + prob.circuit_j), 0.0, 1.0))
    best = np.zeros_like(r)
    for cand in candidates:
        if prob.is_feasible(cand) and prob.objective(cand) > prob.objective(best):
            best = cand
    return best
