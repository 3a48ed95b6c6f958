"""Directly assembled Clarabel programs agree with the readable cvxpy formulations."""

import clarabel
import numpy as np
import pytest
import scipy.sparse

from uavbc_ros.core.config import Config
from uavbc_ros.core.evaluate import evaluate_plan
from uavbc_ros.core.model import midpoint, Scenario, squared_distance_m2, via_point
from uavbc_ros.core.planning.joint_step import DirectJointStep
from uavbc_ros.core.planning.planner import Planner, SolverOptions
from uavbc_ros.core.planning.trajectory_step import (caching_implied, DirectTrajectoryStep,
                                                     trajectory_data)
from uavbc_ros.core.reference.cvxpy_steps import JointStep, TrajectoryStep
from uavbc_ros.core.solvers import conic

CASES = {
    'leh': {'scenario.duration_s': 20.0},
    'nleh-alpha2.2': {'scenario.duration_s': 15.0, 'harvest.model': 'nonlinear',
                      'radio.path_loss_exponent': 2.2},
    'literal-uplink': {'scenario.duration_s': 15.0, 'radio.uplink_noise_normalised': False,
                       'cache.demand_bits': 1e4},
    'trust-region': {'scenario.duration_s': 15.0, 'solver.trust_region_m': 1.0},
}


def start_plan(sc):
    """Via-midpoint path with the exact tau and eta on it."""
    q = via_point(sc, midpoint(sc))
    n1 = sc.num_slots + 1
    tau, eta = Planner().polish(sc, q, np.zeros(n1), np.full(n1, sc.eta_max),
                                SolverOptions(), False)
    return q, tau, eta


def model_value(sc, data, q, capped):
    """Objective of the linearised trajectory subproblem at q (u tight), to maximise."""
    u_s = squared_distance_m2(q, sc.source_xy_m, sc.altitude_m)
    u_d = squared_distance_m2(q, sc.destination_xy_m, sc.altitude_m)
    if capped:
        return min(data.f0 - data.c_s @ u_s - data.c_d @ u_d, data.g0 - data.c_u @ u_s)
    return -(data.c_s @ u_s + data.c_d @ u_d)


def polished_bits(sc, q, tau, eta):
    """Return the true objective after the exact tau/eta steps on trajectory q."""
    tau, eta = Planner().polish(sc, q, tau, eta, SolverOptions(), False)
    ev = evaluate_plan(sc, q, tau, eta, check_demand=False)
    assert ev.feasible, ev.failed()
    return ev.objective_bits


@pytest.mark.parametrize('name', list(CASES))
def test_trajectory_step_direct_matches_cvxpy(name):
    """Same SCA step (P1.2^q / P2.2^q): equal subproblem optimum, both feasible for it.

    The trajectory of a slot with tau = 0 is not unique (it has no weight), so the
    comparison is on the subproblem's objective value at the returned q, not on q.
    """
    cfg = Config.from_flat(CASES[name])
    sc = Scenario.from_config(cfg)
    q, tau, eta = start_plan(sc)
    capped = not caching_implied(sc)
    trust = cfg.solver.trust_region_m > 0
    radius = cfg.solver.trust_region_m
    q_ref = TrajectoryStep(sc.num_slots, 'cvxpy_clarabel', trust, capped).solve(
        sc, q, tau, eta, radius)
    q_dir = DirectTrajectoryStep(sc.num_slots, trust, capped).solve(sc, q, tau, eta, radius)
    data = trajectory_data(sc, q, tau, eta, capped)
    assert model_value(sc, data, q_dir, capped) == pytest.approx(
        model_value(sc, data, q_ref, capped), rel=1e-5, abs=1e-7)
    for q_new in (q_ref, q_dir):
        polished_bits(sc, q_new, tau, eta)   # asserts the re-optimised plan is feasible
    if trust:
        assert np.max(np.linalg.norm(q_dir - q, axis=1)) <= radius + 1e-6


@pytest.mark.parametrize('name', ['leh', 'nleh-alpha2.2'])
def test_joint_step_direct_matches_cvxpy(name):
    """The joint (q, tau) step has a strictly concave objective in tau: same q and tau."""
    sc = Scenario.from_config(Config.from_flat(CASES[name]))
    q, tau, eta = start_plan(sc)
    q_ref, tau_ref = JointStep(sc.num_slots).solve(sc, q, tau, eta)
    q_dir, tau_dir = DirectJointStep(sc.num_slots).solve(sc, q, tau, eta)
    np.testing.assert_allclose(q_dir, q_ref, atol=1e-3)
    np.testing.assert_allclose(tau_dir, tau_ref, atol=1e-3)


@pytest.mark.parametrize('name', ['leh', 'nleh-alpha2.2'])
def test_joint_step_is_a_true_minorant_step(name):
    """The joint step's (q, tau) meets the TRUE energy constraints and does not lose bits."""
    sc = Scenario.from_config(Config.from_flat(CASES[name]))
    q, tau, eta = start_plan(sc)
    before = evaluate_plan(sc, q, tau, eta, check_demand=False).objective_bits
    q_new, tau_new = DirectJointStep(sc.num_slots).solve(sc, q, tau, eta)
    ev = evaluate_plan(sc, q_new, tau_new, eta, check_demand=False)
    assert ev.constraints['energy_causality'].holds
    assert ev.constraints['speed'].holds and ev.constraints['endpoints'].holds
    assert ev.objective_bits >= before * (1 - 1e-7)


@pytest.mark.parametrize('name', ['leh', 'nleh-alpha2.2'])
def test_fast_clarabel_settings_give_the_step_of_the_defaults(name, monkeypatch):
    """Without iterative refinement (the first attempt) the joint step is the same step."""
    sc = Scenario.from_config(Config.from_flat(CASES[name]))
    q, tau, eta = start_plan(sc)
    q_fast, tau_fast = DirectJointStep(sc.num_slots).solve(sc, q, tau, eta)
    monkeypatch.setattr(conic, 'FAST_SETTINGS', {})
    q_def, tau_def = DirectJointStep(sc.num_slots).solve(sc, q, tau, eta)
    np.testing.assert_allclose(q_fast, q_def, atol=1e-4)
    np.testing.assert_allclose(tau_fast, tau_def, atol=1e-4)


def test_failed_fast_attempt_is_solved_again_with_the_defaults(monkeypatch):
    """A first attempt that does not reach Solved (here: one iteration allowed) is retried."""
    sc = Scenario.from_config(Config.from_flat(CASES['leh']))
    q, tau, eta = start_plan(sc)
    q_ref, tau_ref = DirectJointStep(sc.num_slots).solve(sc, q, tau, eta)
    attempts = []
    real = clarabel.DefaultSolver

    def counting(*args):
        attempts.append(args[-1].max_iter)
        return real(*args)
    monkeypatch.setattr(clarabel, 'DefaultSolver', counting)
    monkeypatch.setattr(conic, 'FAST_SETTINGS', {'max_iter': 1})
    q_new, tau_new = DirectJointStep(sc.num_slots).solve(sc, q, tau, eta)
    assert attempts[0] == 1 and len(attempts) == 2
    np.testing.assert_allclose(q_new, q_ref, atol=1e-4)
    np.testing.assert_allclose(tau_new, tau_ref, atol=1e-4)


def test_reused_solver_gives_the_answer_of_a_fresh_one():
    """conic.SOLVER_POOL re-uses a solver for a program of the same pattern: same bits.

    Clarabel's data update keeps the KKT factorisation's symbolic part; with equilibration
    off (FAST_SETTINGS) nothing else carries over, so plans stay independent of what was
    solved before and of the thread (test_threaded_portfolio_gives_the_same_plan_as_serial).
    """
    sc = Scenario.from_config(Config.from_flat(CASES['leh']))
    q, tau, eta = start_plan(sc)
    step = DirectJointStep(sc.num_slots)
    q_other, tau_other = step.solve(sc, q, tau, eta)       # a different program first
    conic.SOLVER_POOL.clear()
    q_fresh, tau_fresh = step.solve(sc, q_other, tau_other, eta)
    made = []
    real = clarabel.DefaultSolver
    conic.SOLVER_POOL.clear()
    step.solve(sc, q, tau, eta)                            # leaves its solver in the pool
    clarabel.DefaultSolver = lambda *args: made.append(1) or real(*args)
    try:
        q_reused, tau_reused = step.solve(sc, q_other, tau_other, eta)
    finally:
        clarabel.DefaultSolver = real
    assert not made                                        # the pooled solver was used
    np.testing.assert_array_equal(q_reused, q_fresh)
    np.testing.assert_array_equal(tau_reused, tau_fresh)


def test_solver_pool_never_hands_one_solver_to_two_users():
    """A solver is out of the pool while it is used; other patterns get no solver."""
    pool = conic._SolverPool(size=2)
    a = scipy.sparse.csc_matrix(np.eye(3))
    p = scipy.sparse.csc_matrix((3, 3))
    pattern = pool.pattern(p, a)
    pool.give('k', 'solver-1', pattern)
    assert pool.take('k', p, a) == ('solver-1', pattern)
    assert pool.take('k', p, a) is None                    # taken: not handed out twice
    other = scipy.sparse.csc_matrix(np.ones((3, 3)))
    pool.give('k', 'solver-1', pattern)
    assert pool.take('k', p, other) is None                # another sparsity pattern
    assert pool.take('j', p, a) is None                    # another layout or settings
    for name in ('solver-2', 'solver-3'):
        pool.give('k', name, pattern)
    taken = [pool.take('k', p, a) for _ in range(3)]
    assert {t[0] if t else None for t in taken} == {
        'solver-2', 'solver-3', None}                      # oldest dropped beyond size
