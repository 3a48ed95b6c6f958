"""Tests of the IPOPT reference solver of the full P1 / P2 (core/reference/reference_ipopt.py).

Small horizons only (N <= 40): each solve takes well under a second.
"""

import numpy as np
import pytest
from scipy.optimize import minimize

from uavbc_ros.core.config import Config
from uavbc_ros.core.evaluate import evaluate_plan
from uavbc_ros.core.model import energy_margin_j, Scenario, straight_line
from uavbc_ros.core.reference.reference_ipopt import (best_reference, energy_neutral_tau,
                                                      repair_energy, solve_reference, start_plan,
                                                      symbolic_terms)

SHORT = {'scenario.duration_s': 10.0, 'cache.demand_bits': 4.0e5}   # N = 20 slots of 0.5 s

CASES = [
    pytest.param({}, id='default-leh'),
    pytest.param({'harvest.model': 'nonlinear'}, id='default-nleh'),
    pytest.param({'radio.path_loss_exponent': 2.2, 'scenario.altitude_m': 8.0,
                  'scenario.max_speed_mps': 10.0}, id='alpha2.2-h8-v10'),
    pytest.param({'radio.path_loss_exponent': 3.0, 'harvest.model': 'nonlinear',
                  'scenario.slot_s': 1.0, 'scenario.duration_s': 20.0,
                  'scenario.source_xy_m': [-5.0, 3.0], 'scenario.destination_xy_m': [25.0, -4.0],
                  'cache.demand_bits': 100.0},
                 id='alpha3-nleh-geometry'),
    pytest.param({'buffer.initial_energy_j': 2.0e-6, 'radio.source_power_w': 1.0,
                  'cache.demand_bits': 1.0e5},
                 id='initial-energy-ps1'),
]


def _cfg(overrides):
    merged = dict(SHORT)
    merged.update(overrides)
    return Config.from_flat(merged)


def _random_plan(sc, rng):
    n1 = sc.num_slots + 1
    q = straight_line(sc) + rng.normal(0.0, 4.0, size=(n1, 2))
    tau = rng.uniform(0.0, 1.0, n1)
    eta = rng.uniform(0.0, sc.eta_max, n1)
    return q, tau, eta


@pytest.mark.parametrize('overrides', CASES + [
    pytest.param({'radio.uplink_noise_normalised': False}, id='literal-uplink')])
def test_symbolic_terms_match_model(overrides):
    """The CasADi objective, uplink bits and slot energies equal the numpy model's."""
    sc = Scenario.from_config(_cfg(overrides))
    rng = np.random.default_rng(3)
    terms = symbolic_terms(sc)
    for _ in range(5):
        q, tau, eta = _random_plan(sc, rng)
        delivered, uplink, slot_uj = (np.asarray(v).ravel()
                                      for v in terms(q[:, 0], q[:, 1], tau, eta))
        ev = evaluate_plan(sc, q, tau, eta)
        assert delivered[0] * 1e6 == pytest.approx(ev.objective_bits, rel=1e-10)
        assert uplink[0] * 1e6 == pytest.approx(ev.uplink_bits, rel=1e-10)
        margin_j = sc.initial_energy_j + np.cumsum(slot_uj) * 1e-6
        np.testing.assert_allclose(margin_j, energy_margin_j(sc, q, tau), rtol=1e-10,
                                   atol=1e-18)


@pytest.mark.parametrize('overrides', CASES)
def test_reference_meets_every_true_constraint(overrides):
    """The IPOPT plan passes every true constraint in SI units; objectives agree."""
    cfg = _cfg(overrides)
    sc = Scenario.from_config(cfg)
    res = solve_reference(cfg, 'straight')
    assert res.success, res.status
    assert res.feasible, res.evaluation.failed()
    again = evaluate_plan(sc, res.q_xy_m, res.tau, res.eta)
    assert again.feasible
    assert set(again.constraints) == {'speed', 'endpoints', 'energy_causality', 'caching',
                                      'demand', 'tau_bounds', 'eta_bounds'}
    assert res.objective_bits == pytest.approx(again.objective_bits, rel=1e-12)
    assert res.ipopt_objective_bits == pytest.approx(res.objective_bits, rel=1e-7)
    # a local optimum is no worse than the (feasible) start it was started from
    _, q0, tau0, eta0 = start_plan(sc, 'straight')
    start_eval = evaluate_plan(sc, q0, tau0, eta0, check_demand=False)
    assert res.objective_bits >= start_eval.objective_bits * (1.0 - 1e-9)


def test_energy_forms_agree():
    """Sparse stored-energy form and literal cumulative form give the same optimum."""
    cfg = _cfg({'harvest.model': 'nonlinear'})
    state = solve_reference(cfg, 'via_midpoint', energy_form='state')
    literal = solve_reference(cfg, 'via_midpoint', energy_form='cumulative')
    assert state.feasible and literal.feasible
    assert state.objective_bits == pytest.approx(literal.objective_bits, rel=1e-6)
    with pytest.raises(ValueError, match='energy_form'):
        solve_reference(cfg, 'straight', energy_form='dense')


def test_demand_flag():
    """An unreachable demand S makes P1 infeasible; without (P1:c) the same plan is fine."""
    cfg = _cfg({'cache.demand_bits': 5.0e7})
    with_demand = solve_reference(cfg, 'straight', max_iterations=300)
    assert not with_demand.feasible
    assert 'demand' in with_demand.evaluation.failed()
    without = solve_reference(cfg, 'straight', check_demand=False)
    assert without.feasible
    assert 'demand' not in without.evaluation.constraints
    assert without.objective_bits < 5.0e7


def test_repair_energy_is_minimal():
    """The repair lowers tau only where a deficit appears, and exactly to a zero margin."""
    sc = Scenario.from_config(_cfg({}))
    q = straight_line(sc)
    tau = energy_neutral_tau(sc, q)
    assert np.all(energy_margin_j(sc, q, tau) >= -1e-18)
    broken = tau.copy()
    broken[[3, 10]] = 1.0
    assert np.min(energy_margin_j(sc, q, broken)) < 0.0
    fixed = repair_energy(sc, q, broken)
    margin = energy_margin_j(sc, q, fixed)
    assert np.all(margin >= -1e-18)
    changed = np.flatnonzero(fixed != broken)
    assert set(changed) <= {3, 10}
    assert np.all(fixed <= broken)
    assert abs(margin[3]) < 1e-15           # lowered exactly to an empty buffer
    untouched = repair_energy(sc, q, tau)
    np.testing.assert_array_equal(untouched, tau)


def test_best_reference_and_plan_start():
    """best_reference returns the best feasible start; a plan start is accepted."""
    cfg = _cfg({'radio.path_loss_exponent': 2.2})
    best, results = best_reference(cfg, starts=('straight', 'via_midpoint'))
    assert len(results) == 2
    assert best.objective_bits == max(r.objective_bits for r in results if r.feasible)
    warm = solve_reference(cfg, (best.q_xy_m, best.tau, best.eta))
    assert warm.start == 'given'
    assert warm.feasible
    assert warm.objective_bits >= best.objective_bits * (1.0 - 1e-7)
    with pytest.raises(ValueError, match='unknown start'):
        solve_reference(cfg, 'spiral')


@pytest.mark.slow
def test_ipopt_agrees_with_slsqp_on_a_tiny_problem():
    """Independent check of the reference itself: scipy SLSQP on N = 4 from many starts."""
    cfg = Config.from_flat({'scenario.duration_s': 2.0, 'scenario.max_speed_mps': 10.0,
                           'cache.demand_bits': 0.0})
    sc = Scenario.from_config(cfg)
    ref = solve_reference(cfg, 'straight')
    assert ref.feasible
    n1 = sc.num_slots + 1
    rng = np.random.default_rng(11)

    def unpack(x):
        q = np.vstack([sc.start_xy_m, x[:2 * (n1 - 2)].reshape(n1 - 2, 2), sc.end_xy_m])
        return q, x[2 * (n1 - 2):2 * (n1 - 2) + n1], x[2 * (n1 - 2) + n1:]

    def objective(x):
        q, tau, eta = unpack(x)
        return -evaluate_plan(sc, q, tau, eta).objective_bits / 1e6

    def constraints(x):
        q, tau, eta = unpack(x)
        step2 = np.sum(np.diff(q, axis=0) ** 2, axis=1) / sc.step_m ** 2
        return np.concatenate([1.0 - step2, 1e6 * energy_margin_j(sc, q, tau)])

    bounds = ([(None, None)] * (2 * (n1 - 2)) + [(0.0, 1.0)] * n1
              + [(0.0, sc.eta_max)] * n1)
    best = -np.inf
    for _ in range(8):
        q0 = straight_line(sc)[1:-1] + rng.normal(0.0, 2.0, size=(n1 - 2, 2))
        x0 = np.concatenate([q0.ravel(), rng.uniform(0.0, 0.5, n1),
                             rng.uniform(0.0, sc.eta_max, n1)])
        out = minimize(objective, x0, method='SLSQP', bounds=bounds,
                       constraints=[{'type': 'ineq', 'fun': constraints}],
                       options={'maxiter': 500, 'ftol': 1e-12})
        q, tau, eta = unpack(out.x)
        ev = evaluate_plan(sc, q, np.clip(tau, 0, 1), np.clip(eta, 0, sc.eta_max),
                           check_demand=False)
        if ev.constraints['energy_causality'].max_violation < 1e-12 and \
                ev.constraints['speed'].max_violation < 1e-6:
            best = max(best, ev.objective_bits)
    assert np.isfinite(best)
    assert ref.objective_bits >= best * (1.0 - 1e-6)
    assert ref.objective_bits == pytest.approx(best, rel=1e-3)
