"""The eta step (P1^eta): exact solution vs an independent convex solver, Theorem 2."""

import cvxpy as cp
import numpy as np
import pytest

from uavbc_ros.core.planning.eta_step import delivered_bits, eta_closed_form, eta_exact


def cvxpy_eta(weights, phi1, cap, eta_max):
    """Solve max min(F(eta), cap) over the box with Clarabel; returns the optimum value.

    F is concave, so min(F, cap) is concave and the problem is convex; its optimum value
    equals that of P1^eta (max F s.t. F <= cap).
    """
    eta = cp.Variable(phi1.size)
    f = cp.sum(cp.multiply(weights / np.log(2.0), cp.log1p(cp.multiply(phi1, eta))))
    prob = cp.Problem(cp.Maximize(cp.minimum(f, cap)), [eta >= 0, eta <= eta_max])
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == cp.OPTIMAL
    return prob.value


@pytest.mark.parametrize('seed', range(6))
def test_exact_eta_matches_convex_solver(seed):
    """Optimum value of P1^eta (slack or binding caching) equals an independent solve."""
    rng = np.random.default_rng(seed)
    n1 = 40
    weights = rng.uniform(1e4, 5e5, n1)
    phi1 = rng.uniform(0.01, 0.5, n1)
    full = delivered_bits(weights, phi1, np.full(n1, 0.5))
    cap = full * (rng.uniform(0.3, 0.9) if seed % 2 else 2.0)
    eta = eta_exact(weights, phi1, uplink_bits=cap, cached_bits=0.0, eta_max=0.5)
    assert np.all((eta >= 0) & (eta <= 0.5))
    value = delivered_bits(weights, phi1, eta)
    assert value <= cap * (1 + 1e-12)
    assert value == pytest.approx(cvxpy_eta(weights, phi1, cap, 0.5), rel=1e-6)


def test_slack_caching_gives_eta_max():
    """docs/model.md D5: when (P1:b) is slack the answer is eta_max everywhere."""
    weights = np.full(5, 1e5)
    phi1 = np.linspace(0.05, 0.2, 5)
    for method in ('exact', 'closed'):
        if method == 'exact':
            eta = eta_exact(weights, phi1, 1e12, 0.0, 0.4)
        else:
            eta = eta_closed_form(weights, phi1, 1e12, 0.0, 0.4, np.full(5, 0.1))
        np.testing.assert_allclose(eta, 0.4)


def test_theorem_2_result_is_feasible_and_not_better_than_exact():
    """Eq. (45) clipped (and scaled back when needed) meets (P1e:b) and <= exact optimum."""
    rng = np.random.default_rng(11)
    weights = rng.uniform(1e4, 5e5, 30)
    phi1 = rng.uniform(0.01, 0.5, 30)
    cap = 0.5 * delivered_bits(weights, phi1, np.full(30, 0.5))
    closed = eta_closed_form(weights, phi1, cap, 0.0, 0.5, np.full(30, 0.25))
    exact = eta_exact(weights, phi1, cap, 0.0, 0.5)
    assert delivered_bits(weights, phi1, closed) <= cap * (1 + 1e-12)
    assert delivered_bits(weights, phi1, closed) <= delivered_bits(weights, phi1, exact) + 1e-6
