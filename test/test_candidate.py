"""The compiled evaluation of line-search candidates (uavbc_ros/core/solvers/candidate.py).

``_plan_candidate.c`` replaces, for each candidate path of the planner, the exact tau step,
the exact eta step (one or two rounds of Planner.polish) and evaluate_plan.  It must agree
with that numpy code, the single Python definition, within 1e-9 relative: on random
perturbations of converged plans, for LEH and NLEH, path-loss exponents with and without
numpy's power fast paths, an energy-limited buffer (the greedy's round-off repair runs), a
negative cache credit (the eta bisection runs), eta below eta_max (two rounds), and whole
plans with and without it.  The physics it evaluates itself (rates, harvested power, path
loss) is held against model.py over the whole input range.  Where it does not apply it
must say so (None) rather than answer; a harvest model it lacks is refused loudly.  The
checks marked ``build`` also run against a copy compiled with FMA contraction
(test/c_build.py).
"""

import dataclasses
import math

import c_build
import numpy as np
import pytest

from uavbc_ros.core import model
from uavbc_ros.core.config import load_config
from uavbc_ros.core.evaluate import evaluate_plan
from uavbc_ros.core.model import Scenario, squared_distances
from uavbc_ros.core.physics import kernel_layout
from uavbc_ros.core.planning import tau_step
from uavbc_ros.core.planning.planner import plan_mission, Planner, SolverOptions
from uavbc_ros.core.solvers import candidate, slot_ipm

NOT_BUILT = ('the compiled solver uavbc_ros/core/solvers/_slot_ipm is not built (run python '
             'setup.py build_ext --inplace, or pip install -e . with a C compiler)')
pytestmark = pytest.mark.skipif(not slot_ipm.available(), reason=NOT_BUILT)
#: relative agreement of the kernel with the numpy code
RTOL = 1e-9


@pytest.fixture(params=['setup.py', pytest.param('fp-contract', marks=pytest.mark.slow)])
def build(request, monkeypatch):
    """Use the library setup.py built, then the FMA-contracted copy (c_build)."""
    if request.param == 'fp-contract':
        monkeypatch.setattr(slot_ipm, '_LIB', c_build.contraction_library())
    return slot_ipm.library()


def assert_evaluations_close(got, want, sc):
    """Objective, uplink and every constraint's value within RTOL (of its scale); verdicts.

    The scales: bits of the plan for 'bit', the step V_max delta_t for 'm', the energy the
    buffer starts with and the schedule uses for 'J', 1 for ratios.
    """
    bits = max(abs(want.objective_bits), abs(want.uplink_bits), 1.0)
    assert got.objective_bits == pytest.approx(want.objective_bits, rel=RTOL, abs=RTOL)
    assert got.uplink_bits == pytest.approx(want.uplink_bits, rel=RTOL, abs=RTOL)
    assert got.constraints.keys() == want.constraints.keys()
    energy_j = sc.initial_energy_j + sc.duration_s * (sc.circuit_power_w + sc.max_harvest_w)
    scale = {'bit': bits, 'm': sc.step_m, 'J': energy_j, '': 1.0}
    for name, check in want.constraints.items():
        other = got.constraints[name]
        assert math.isclose(other.max_violation, check.max_violation, rel_tol=RTOL,
                            abs_tol=RTOL * scale[check.unit]), name
        assert (other.holds, other.unit, other.equation) == (check.holds, check.unit,
                                                             check.equation), name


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
    tau, eta = planner.polish(sc, q, tau, eta, opts, False, d2)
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
        np.testing.assert_allclose(got_tau, want_tau, rtol=RTOL, atol=RTOL)
        np.testing.assert_allclose(got_eta, want_eta, rtol=RTOL, atol=RTOL * sc.eta_max)
        assert_evaluations_close(ev, want, sc)
        scaled += bool((got_eta < sc.eta_max).any())
    return scaled, declined


@pytest.mark.parametrize('name', list(VARIANTS))
def test_compiled_candidate_matches_numpy(name, converged, build):
    """Tau, eta, objective and verdicts (values included) of polish + evaluate_plan."""
    cfg, plan = converged[name]
    sc = Scenario.from_config(cfg)
    scaled, declined = _compare(sc, cfg, plan, np.random.default_rng(7), 48)
    assert scaled == declined == 0           # (P1:b) implied: eta_max, the greedy's tau


@pytest.mark.parametrize('name', ['leh', 'nleh', 'alpha-2.5', 'energy-limited'])
def test_compiled_eta_bisection_matches_numpy(name, converged, build):
    """(P1e:b) binding: eta is scaled by bisection, the same bits as numpy.

    Each candidate starts from eta = eta_max / 2, with a cache credit halfway between the
    bits its greedy tau delivers at that eta and at eta_max (minus the uplink bits): that tau
    meets (P1t:b), and the eta step at eta_max breaks (P1e:b), so it must scale eta.  The
    second round of Planner.polish (eta was below eta_max) may then decline (None).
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
        np.testing.assert_allclose(got[0], want_tau, rtol=RTOL, atol=RTOL)
        np.testing.assert_allclose(got[1], want_eta, rtol=RTOL, atol=RTOL * sc.eta_max)
        assert_evaluations_close(got[2], want, sc)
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
    """The whole multi-start plan is the same when every candidate runs in numpy.

    Within 1e-9 relative; the same call twice gives the same bits.
    """
    cfg = load_config(None, SHORT + sets)
    compiled = plan_mission(cfg)
    calls = []
    real = candidate.evaluate_candidate

    def counting(*args):
        calls.append(1)
        return real(*args)
    monkeypatch.setattr('uavbc_ros.core.planning.bcd_run.evaluate_candidate', counting)
    again = plan_mission(cfg)
    assert calls                                 # the planner does use it
    monkeypatch.setattr('uavbc_ros.core.planning.bcd_run.scenario_parameters', lambda *a: None)
    plain = plan_mission(cfg)
    assert np.array_equal(compiled.q_xy_m, again.q_xy_m)
    assert dataclasses.astuple(compiled.evaluation) == dataclasses.astuple(again.evaluation)
    np.testing.assert_allclose(plain.q_xy_m, compiled.q_xy_m, rtol=RTOL, atol=RTOL)
    np.testing.assert_allclose(plain.tau, compiled.tau, rtol=RTOL, atol=RTOL)
    np.testing.assert_allclose(plain.eta, compiled.eta, rtol=RTOL, atol=RTOL)
    np.testing.assert_allclose(plain.history_bits, compiled.history_bits, rtol=RTOL)
    sc = Scenario.from_config(cfg)
    assert_evaluations_close(plain.evaluation, compiled.evaluation, sc)


def _wide_paths(sc, rng):
    """Return points over the whole input range, shape (n, 2).

    At the source and the destination (d = H), 1 mm to 10 km away, and random points.
    """
    radial = np.geomspace(1e-3, 1e4, 60)[:, None] * np.array([[0.6, 0.8]])
    return np.concatenate([sc.source_xy_m[None, :], sc.destination_xy_m[None, :],
                           sc.source_xy_m + radial, sc.destination_xy_m - radial,
                           rng.uniform(-500.0, 500.0, (60, 2))])


@pytest.mark.parametrize('sets', [
    # every harvest model the kernel implements (physics.HarvestModel.kernel_code)
    *(['harvest.model=' + name] for name in kernel_layout.kernel_models()),
    ['radio.path_loss_exponent=2.5'],
    ['radio.path_loss_exponent=3', 'harvest.model=nonlinear', 'scenario.altitude_m=0.5'],
    ['radio.path_loss_exponent=4', 'scenario.altitude_m=100', 'radio.source_power_w=20'],
    ['harvest.model=nonlinear', 'radio.source_power_w=0.01', 'radio.path_loss_exponent=2.2'],
    ['radio.uplink_noise_normalised=false']])
def test_kernel_physics_matches_the_python_definitions(sets, build):
    """R_u (Lemma 1), P_h (eq. 7) and d_su^a d_ud^a (eq. 3) as core/physics defines them.

    model.py evaluates the physics package's formulas; the kernel evaluates its own copy for
    speed, and this is the test that holds that copy to the one Python definition.
    Over distances from the altitude alone to 10 km, for every kernel harvest model and several
    exponents, altitudes and powers: relative 1e-12 (the sigmoid near P_in = 0 is a
    difference of two terms near phi, so its tolerance is relative to Xi there).
    """
    sc = Scenario.from_config(load_config(None, SHORT + sets))
    q = _wide_paths(sc, np.random.default_rng(3))
    params = candidate.kernel_parameters(sc, slot_ipm.library())
    ru, ph, path = candidate.slot_terms(sc, params, q)
    np.testing.assert_allclose(ru, model.uplink_rate_bps(sc, q), rtol=1e-12)
    np.testing.assert_allclose(ph, model.harvest_power_w(sc, q), rtol=1e-12,
                               atol=1e-12 * sc.max_harvest_w)
    snr = model.downlink_snr(sc, q, 1.0)
    np.testing.assert_allclose(sc.theta * sc.source_power_w / path, snr, rtol=1e-12)
    p_in = model.received_power_w(sc, q)
    assert p_in.max() > 1e5 * p_in.min()            # from the altitude alone to 10 km


def test_a_harvest_model_the_kernel_lacks_is_refused_loudly(converged):
    """Unknown to the kernel: a warning and the numpy path, never another model's numbers.

    The kernel itself refuses a model code it does not implement and a parameter array of
    the wrong length (CandidateKernelError), so a table out of step with the C code cannot
    compute silently either.
    """
    cfg, plan = converged['leh']
    sc = Scenario.from_config(cfg)
    toy = sc.replace(harvest_model='toy-saturating')
    with pytest.warns(RuntimeWarning, match="harvest.model 'toy-saturating'.*numpy"):
        assert candidate.scenario_parameters(toy) is None
    params = candidate.scenario_parameters(sc)
    lib = slot_ipm.library()
    bad = params.copy()
    bad[lib.candidate_parameters.index('harvest_model')] = 7.0
    with pytest.raises(candidate.CandidateKernelError, match='harvest model'):
        candidate.evaluate_candidate(sc, bad, plan.q_xy_m, plan.eta)
    with pytest.raises(candidate.CandidateKernelError, match='harvest model'):
        candidate.slot_terms(sc, bad, plan.q_xy_m)
    with pytest.raises(candidate.CandidateKernelError, match='count'):
        candidate.evaluate_candidate(sc, params[:-1], plan.q_xy_m, plan.eta)
    assert candidate.evaluate_candidate(sc, params, plan.q_xy_m, plan.eta) is not None
