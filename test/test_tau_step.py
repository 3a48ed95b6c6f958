"""The tau step (P1^tau / P2^tau): greedy vs an independent LP solver, Theorem 1 as written."""

import numpy as np
import pytest

from uavbc_ros.core.config import load_config
from uavbc_ros.core.model import Scenario, straight_line
from uavbc_ros.core.planning.planner import Planner
from uavbc_ros.core.planning.tau_step import (tau_closed_form, tau_exact, tau_greedy, tau_lp,
                                              TauProblem)


def random_problem(rng, n1, caching_slack=True, initial_j=0.0):
    """Draw a P1^tau instance with magnitudes like the default scenario (uJ, Mbit)."""
    r = rng.uniform(1e3, 1e5, n1)
    u = r * (rng.uniform(10.0, 100.0, n1) if caching_slack else rng.uniform(0.0, 0.9, n1))
    e = rng.uniform(0.0, 4e-5, n1) * rng.choice([0.0, 1.0], n1, p=[0.1, 0.9])
    return TauProblem(bits_per_tau=r, uplink_bits_per_tau=u, harvest_j=e,
                      circuit_j=5e-7, initial_j=initial_j,
                      cached_bits=0.0 if caching_slack else 0.3 * float(np.sum(r)))


@pytest.mark.parametrize('seed', range(12))
def test_greedy_equals_highs_lp(seed):
    """Polymatroid greedy reaches the LP optimum found by HiGHS (relative 1e-7)."""
    rng = np.random.default_rng(seed)
    prob = random_problem(rng, int(rng.integers(5, 300)), initial_j=float(
        rng.choice([0.0, 3e-6])))
    tau_g = tau_greedy(prob)
    tau_h = tau_lp(prob, include_caching=False)
    assert prob.is_feasible(tau_g)
    assert prob.objective(tau_g) == pytest.approx(prob.objective(tau_h), rel=1e-7)


@pytest.mark.parametrize('seed', range(6))
def test_exact_with_binding_caching_matches_lp(seed):
    """When (P1t:b) binds, tau_exact falls back to the LP and meets the constraint."""
    rng = np.random.default_rng(100 + seed)
    prob = random_problem(rng, 60, caching_slack=False)
    tau = tau_exact(prob)
    assert prob.is_feasible(tau)
    assert prob.objective(tau) == pytest.approx(
        prob.objective(tau_lp(prob, include_caching=True)), rel=1e-6)


def test_greedy_against_brute_force_vertices():
    """On a 4-slot instance, greedy matches the best of a fine grid over tau in [0,1]^4.

    The 21^4 grid points are checked at once: the true constraints of TauProblem written
    for a batch of candidates, held against ``prob.is_feasible`` on a sample of points and
    on the best one.
    """
    rng = np.random.default_rng(7)
    prob = random_problem(rng, 4)
    grid = np.linspace(0.0, 1.0, 21)
    cands = np.stack(np.meshgrid(grid, grid, grid, grid, indexing='ij'), axis=-1).reshape(-1, 4)
    energy_scale = max(float(np.sum(prob.harvest_j)) + prob.initial_j, 1e-30)
    bits_scale = max(float(np.sum(prob.bits_per_tau)), prob.cached_bits, 1.0)
    margin_j = prob.initial_j + np.cumsum(
        prob.harvest_j - (prob.harvest_j + prob.circuit_j) * cands, axis=1)
    caching_bits = prob.cached_bits - cands @ (prob.bits_per_tau - prob.uplink_bits_per_tau)
    feasible = ((margin_j.min(axis=1) >= -1e-9 * energy_scale)
                & (caching_bits >= -1e-9 * bits_scale))
    sample = rng.choice(len(cands), 1000, replace=False)
    assert [prob.is_feasible(cands[i]) for i in sample] == list(feasible[sample])
    assert 0 < feasible.sum() < len(cands)          # the energy constraint does cut the grid
    values = np.where(feasible, cands @ prob.bits_per_tau, -np.inf)
    top = int(np.argmax(values))
    assert prob.is_feasible(cands[top])
    best = prob.objective(cands[top])
    got = prob.objective(tau_greedy(prob))
    assert got >= best - 1e-9 * best
    assert got <= best * 1.10  # the grid optimum is within one grid step of the LP optimum


@pytest.mark.parametrize('seed', range(8))
def test_exact_never_worse_than_theorem_1(seed):
    """The exact LP optimum is >= the best feasible candidate of eq. (23)."""
    rng = np.random.default_rng(200 + seed)
    prob = random_problem(rng, 80)
    closed = tau_closed_form(prob, num_slots=79, slot_s=0.5)
    assert prob.is_feasible(closed)
    assert prob.objective(tau_exact(prob)) >= prob.objective(closed) * (1 - 1e-12)


def test_theorem_1_candidate_23b_balances_every_slot():
    """(23b) tau_n = chi/(chi + dt Pc) spends exactly what slot n harvests."""
    rng = np.random.default_rng(3)
    prob = random_problem(rng, 30)
    tau = tau_closed_form(prob, num_slots=29, slot_s=0.5)
    per_slot = prob.harvest_j * (1 - tau) - prob.circuit_j * tau
    np.testing.assert_allclose(per_slot, 0.0, atol=1e-18)


def test_reference_measurement_straight_line():
    """docs/model.md D4: default scenario, straight line, alpha = 2, eta = eta_max.

    Closed form 3.069 Mbit, exact LP 3.137 Mbit (measured with an independent prototype).
    """
    sc = Scenario.from_config(load_config())
    q = straight_line(sc)
    eta = np.full(sc.num_slots + 1, sc.eta_max)
    prob = Planner.tau_problem(sc, q, eta)
    exact = prob.objective(tau_exact(prob))
    closed = prob.objective(tau_closed_form(prob, sc.num_slots, sc.slot_s))
    assert exact == pytest.approx(3.137e6, rel=5e-4)
    assert closed == pytest.approx(3.069e6, rel=5e-4)
    assert exact == pytest.approx(prob.objective(tau_lp(prob)), rel=1e-7)
