"""The compiled evaluation of line-search candidates (uavbc_ros/core/candidate.py).

``_plan_candidate.c`` replaces, for each candidate path of the planner, the exact tau step,
the exact eta step (one or two rounds of Planner._polish) and evaluate_plan.  It must give
the same bits as that numpy code: on random perturbations of converged plans, for LEH and
NLEH, path-loss exponents with and without numpy's power fast paths, an energy-limited
buffer (the greedy's round-off repair runs), a negative cache credit (the eta bisection
runs), eta below eta_max (two rounds), and whole plans with and without it.  Where it does
not apply it must say so (None) rather than answer.
"""

import dataclasses

import numpy as np
import pytest

from uavbc_ros.core import candidate, slot_ipm, tau_step
from uavbc_ros.core.config import load_config
from uavbc_ros.core.evaluate import evaluate_plan
from uavbc_ros.core.model import Scenario, squared_distances
from uavbc_ros.core.planner import plan_mission, Planner, SolverOptions

SHORT = ['scenario.duration_s=30']
VARIANTS = {
    'leh': [],
    'nleh': ['harvest.model=nonlinear'],
    'alpha-2.5': ['radio.path_loss_exponent=2.5'],
    'nleh-alpha-3': ['harvest.model=nonlinear', 'radio.path_loss_exponent=3'],
    'energy-limited': ['buffer.initial_energy_j=0.0001', 'backscatter.circuit_power_w=0.02'],
}


def _numpy_candidate(planner, sc, opts, q, tau, eta):
    d2 = squared_distances(sc, q)
    tau, eta = planner._polish(sc, q, tau, eta, opts, False, d2)
    return tau, eta, evaluate_plan(sc, q, tau, eta, check_demand=False, d2=d2)


def _candidates(sc, plan, rng, count):
    """Perturbations of a plan's path (0 to 30 m), with eta at or below eta_max."""
    for t in range(count):
        q = plan.q_xy_m + rng.normal(0.0, (0.0, 0.5, 5.0, 30.0)[t % 4], plan.q_xy_m.shape)
        q[0], q[-1] = sc.start_xy_m, sc.end_xy_m
        eta = plan.eta if t % 3 else sc.eta_max * rng.uniform(0.5, 1.0, plan.eta.shape)
        yield q, eta


@pytest.fixture(scope='module')
def converged():
    """Converged plans of the variants (short missions), by name."""
    plans = {}
    for name, sets in VARIANTS.items():
        cfg = load_config(None, SHORT + sets)
        plans[name] = (cfg, plan_mission(cfg))
    return plans


def _compare(sc, cfg, plan, rng, count):
    """Compare compiled and numpy on ``count`` candidates; (scaled, declined) counts."""
    opts = SolverOptions.from_config(cfg)
    params = candidate.scenario_parameters(sc)
    assert params is not None
    planner = Planner()
    scaled = declined = 0
    for q, eta in _candidates(sc, plan, rng, count):
        got = candidate.evaluate_candidate(sc, params, q, eta)
        if got is None:
            declined += 1
            continue
        want_tau, want_eta, want = _numpy_candidate(planner, sc, opts, q, plan.tau, eta)
        got_tau, got_eta, ev = got
        assert np.array_equal(got_tau, want_tau)
        assert np.array_equal(got_eta, want_eta)
        assert ev == want                  # objective, uplink and every ConstraintCheck
        scaled += bool((got_eta < sc.eta_max).any())
    return scaled, declined


@pytest.mark.parametrize('name', list(VARIANTS))
def test_compiled_candidate_equals_numpy_bit_for_bit(name, converged):
    """Same tau, eta, objective and verdicts (values included) as _polish + evaluate_plan."""
    cfg, plan = converged[name]
    sc = Scenario.from_config(cfg)
    scaled, declined = _compare(sc, cfg, plan, np.random.default_rng(7), 48)
    assert scaled == declined == 0           # (P1:b) implied: eta_max, the greedy's tau


@pytest.mark.parametrize('name', ['leh', 'nleh', 'alpha-2.5', 'energy-limited'])
def test_compiled_eta_bisection_equals_numpy(name, converged):
    """(P1e:b) binding: eta is scaled by bisection, the same bits as numpy.

    Each candidate starts from eta = eta_max / 2, with a cache credit halfway between the
    bits its greedy tau delivers at that eta and at eta_max (minus the uplink bits): that tau
    meets (P1t:b), and the eta step at eta_max breaks (P1e:b), so it must scale eta.  The
    second round of Planner._polish (eta was below eta_max) may then decline (None).
    """
    cfg, plan = converged[name]
    base = Scenario.from_config(cfg)
    opts = SolverOptions.from_config(cfg)
    planner = Planner()
    rng = np.random.default_rng(11)
    half = np.full_like(plan.eta, base.eta_max / 2.0)
    declined = 0
    for q, _ in _candidates(base, plan, rng, 12):
        prob = planner.tau_problem(base, q, half)
        tau = tau_step.tau_exact(prob)
        at_max = planner.tau_problem(base, q, np.full_like(half, base.eta_max))
        uplink = float(prob.uplink_bits_per_tau @ tau)
        credit = 0.5 * (prob.objective(tau) + at_max.objective(tau)) - uplink
        sc = base.replace(cache_credit_bits=credit)
        got = candidate.evaluate_candidate(sc, candidate.scenario_parameters(sc), q, half)
        if got is None:
            # the second round's greedy tau (at the scaled eta) broke (P1t:b): the LP decides
            declined += 1
            continue
        want_tau, want_eta, want = _numpy_candidate(planner, sc, opts, q, plan.tau, half)
        assert np.array_equal(got[0], want_tau) and np.array_equal(got[1], want_eta)
        assert got[2] == want
        assert (got[1] < sc.eta_max).all() and (got[1] > sc.eta_max / 2.0).all()
    assert declined <= 8                     # at least 4 of the 12 compared


def test_the_energy_repair_runs_in_the_compared_candidates(converged, monkeypatch):
    """The energy-limited variant exercises tau_step._repair_energy's loop (round-off)."""
    cfg, plan = converged['energy-limited']
    sc = Scenario.from_config(cfg)
    repaired = []
    real = tau_step._repair_energy

    def counting(prob, tau):
        repaired.append(bool(prob.energy_margin_j(tau).min() < 0.0))
        return real(prob, tau)
    monkeypatch.setattr(tau_step, '_repair_energy', counting)
    planner, opts = Planner(), SolverOptions.from_config(cfg)
    for q, eta in _candidates(sc, plan, np.random.default_rng(7), 48):
        _numpy_candidate(planner, sc, opts, q, plan.tau, eta)
    assert any(repaired)


def test_not_applicable_cases_are_declined(converged):
    """Closed forms, fixed tau, (P1:b) not implied, a greedy that breaks (P1:b): None."""
    cfg, plan = converged['leh']
    sc = Scenario.from_config(cfg)
    assert candidate.scenario_parameters(sc, tau_method='closed_form') is None
    assert candidate.scenario_parameters(sc, eta_method='closed_form') is None
    assert candidate.scenario_parameters(sc, fixed_tau=True) is None
    literal = Scenario.from_config(load_config(None, SHORT + [
        'radio.uplink_noise_normalised=false']))
    assert candidate.scenario_parameters(literal) is None
    # a cache credit so negative that the greedy's tau breaks (P1t:b): the LP must decide
    broke = sc.replace(cache_credit_bits=-1e15)
    params = candidate.scenario_parameters(broke)
    assert candidate.evaluate_candidate(broke, params, plan.q_xy_m, plan.eta) is None
    with pytest.raises(ValueError, match='candidate shapes'):
        candidate.evaluate_candidate(sc, candidate.scenario_parameters(sc),
                                     plan.q_xy_m[:-1], plan.eta)


@pytest.mark.parametrize('sets', [[], ['harvest.model=nonlinear']])
def test_plans_are_the_same_without_the_compiled_candidates(sets, monkeypatch):
    """The whole multi-start plan is bit-identical when every candidate runs in numpy."""
    cfg = load_config(None, SHORT + sets)
    compiled = plan_mission(cfg)
    calls = []
    real = candidate.evaluate_candidate

    def counting(*args):
        calls.append(1)
        return real(*args)
    monkeypatch.setattr('uavbc_ros.core.planner.evaluate_candidate', counting)
    again = plan_mission(cfg)
    assert calls                                 # the planner does use it
    monkeypatch.setattr('uavbc_ros.core.planner.scenario_parameters', lambda *a: None)
    plain = plan_mission(cfg)
    for a, b in ((compiled, again), (compiled, plain)):
        assert np.array_equal(a.q_xy_m, b.q_xy_m)
        assert np.array_equal(a.tau, b.tau) and np.array_equal(a.eta, b.eta)
        assert a.history_bits == b.history_bits
        assert dataclasses.astuple(a.evaluation) == dataclasses.astuple(b.evaluation)


def test_the_compiled_candidate_is_built():
    """setup.py links _plan_candidate.c into the _slot_ipm library."""
    assert slot_ipm.PLAN_CANDIDATE is not None
