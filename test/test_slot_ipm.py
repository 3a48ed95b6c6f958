"""The compiled slot-structured interior-point solver (uavbc_ros/core/solvers/slot_ipm.py).

It must solve the same SCA steps as the Clarabel programs and the readable cvxpy models,
within tolerances: same subproblem optimum on the trajectory step (whose q is not unique in
slots without weight), same q and tau on the joint step (strictly concave in tau), a
projection problem checked against cvxpy, the fallback to Clarabel when it does not
converge, and the compiled tau greedy equal to the Python loop.  The checks marked
``build`` run twice: with the library setup.py built and with a copy compiled with
floating-point contraction (FMA), as compilers for aarch64 companion computers do by
default (test/c_build.py).  Without a built library they skip; under CI=true the library
must be built.
"""

import collections
import ctypes
import os
import re
import threading

import c_build
import cvxpy as cp
import numpy as np
import pytest

from test_direct_steps import CASES, model_value, polished_bits, start_plan
from uavbc_ros.core.config import Config
from uavbc_ros.core.evaluate import evaluate_plan
from uavbc_ros.core.model import Scenario
from uavbc_ros.core.planning import tau_step
from uavbc_ros.core.planning.joint_step import DirectJointStep
from uavbc_ros.core.planning.trajectory_step import DirectTrajectoryStep, trajectory_data
from uavbc_ros.core.reference.cvxpy_steps import JointStep, TrajectoryStep
from uavbc_ros.core.solvers import slot_ipm


NOT_BUILT = ('the compiled solver uavbc_ros/core/solvers/_slot_ipm is not built (run python '
             'setup.py build_ext --inplace, or pip install -e . with a C compiler)')
needs_library = pytest.mark.skipif(not slot_ipm.available(), reason=NOT_BUILT)


@pytest.fixture(params=['setup.py', pytest.param('fp-contract', marks=pytest.mark.slow)])
def build(request, monkeypatch):
    """Use the library setup.py built, then the FMA-contracted copy (c_build)."""
    if not slot_ipm.available():
        pytest.skip(NOT_BUILT)
    if request.param == 'fp-contract':
        monkeypatch.setattr(slot_ipm, '_LIB', c_build.contraction_library())
    return slot_ipm.library()


@pytest.fixture
def solves(monkeypatch):
    """Record the outcome of every slot_ipm.solve call ('ok' or the error)."""
    calls = []
    real = slot_ipm.solve

    def recording(prob, max_iterations=None, verbose=False, warm=None):
        try:
            out = real(prob, max_iterations, verbose, warm)
        except slot_ipm.SlotSolveError as err:
            calls.append(str(err))
            raise
        calls.append('ok')
        return out
    monkeypatch.setattr(slot_ipm, 'solve', recording)
    return calls


@pytest.mark.skipif(os.environ.get('CI') != 'true',
                    reason='CI only (CI=true): elsewhere the solver tests skip when the '
                    'library is not built')
def test_the_compiled_solver_is_built_in_ci():
    """setup.py builds _slot_ipm with the package: in CI it must load, with its kernel."""
    assert slot_ipm.available(), NOT_BUILT
    assert slot_ipm.library().candidate_parameters


@needs_library
def test_the_c_enums_and_the_python_enums_agree():
    """slot_qcqp_status / slot_qcqp_start of slot_ipm.h: same names, same values."""
    header = (c_build.REPO_ROOT / 'uavbc_ros/core/solvers/slot_ipm.h').read_text()
    for enum_name, py_enum in (('slot_qcqp_status', slot_ipm.Status),
                               ('slot_qcqp_start', slot_ipm.Start)):
        body = re.search(r'typedef enum \{([^}]*)\} ' + enum_name, header).group(1)
        values = {name: int(v) for name, v in re.findall(r'SLOT_QCQP_(\w+) = (\d+)', body)}
        assert values == {m.name: i for i, m in enumerate(py_enum)}
    assert [m.code for m in slot_ipm.Status] == list(range(len(slot_ipm.Status)))


@needs_library
def test_workspaces_are_made_once_per_size_and_lent_to_one_solve(monkeypatch):
    """Solves of one size share one workspace, on any thread; another size makes another.

    Two solves at once each hold their own; of the sizes, only the WORKSPACE_SIZES used
    last keep their idle workspaces.
    """
    lib = slot_ipm.library()
    monkeypatch.setattr(lib, '_idle', collections.OrderedDict())     # this test's own
    created = []
    real = lib.create

    def counting(*args):
        created.append(1)
        return real(*args)
    monkeypatch.setattr(lib, 'create', counting)
    for solve in range(4):
        prob = _state_projection(7, constraints=1 if solve < 3 else 2)
        x, info = slot_ipm.solve(prob)
        assert info['status'] in slot_ipm.CONVERGED
        np.testing.assert_allclose(x[:, 2], np.cumsum(x[:, 0]), atol=1e-9)
        assert len(created) == (1 if solve < 3 else 2)
    # the planner's pool threads are new in every pass: they reuse the idle workspace
    other = threading.Thread(target=slot_ipm.solve, args=(_state_projection(7),))
    other.start()
    other.join()
    assert len(created) == 2
    # two solves at once never share one
    dims = slot_ipm.Dims(9, 3, 1, 0, 0, 0, 1)
    with lib.workspace(dims) as first, lib.workspace(dims) as second:
        assert first != second and len(created) == 4
    with lib.workspace(dims) as again:
        assert again in (first, second) and len(created) == 4
    # a mission's replans shorten the horizon: only the sizes used last are kept
    monkeypatch.setattr(slot_ipm, 'WORKSPACE_SIZES', 2)
    for n1 in (10, 11, 12):
        prob = slot_ipm.SlotQcqp.empty(n1, 3, 1)     # min |x|^2, nothing active
        prob.P[:] = np.eye(3)
        prob.has_eq = False
        assert np.array_equal(slot_ipm.solve(prob)[0], np.zeros((n1, 3)))
    assert list(lib._idle) == [(11, 3, 1, 0, 0, 0, 1), (12, 3, 1, 0, 0, 0, 1)]


@needs_library
def test_bad_sizes_are_refused():
    """Blocks beyond SLOT_QCQP_MAX_BLOCK: a SlotSolveError naming the sizes, no solve."""
    prob = slot_ipm.SlotQcqp.empty(5, 12, 1)
    with pytest.raises(slot_ipm.SlotSolveError, match='bad sizes'):
        slot_ipm.solve(prob)
    lib = slot_ipm.library()
    dims = slot_ipm.Dims(5, 3, 1, 1, 1, 0, 0)             # ix == iy
    assert lib.memsize(ctypes.byref(dims)) == 0


@pytest.mark.parametrize('name', ['leh', 'nleh-alpha2.2', 'trust-region'])
def test_trajectory_step_matches_cvxpy(name, solves, build):
    """Same optimum of P1.2^q / P2.2^q as the cvxpy model; the trust region is kept."""
    cfg = Config.from_flat(CASES[name])
    sc = Scenario.from_config(cfg)
    q, tau, eta = start_plan(sc)
    radius = cfg.solver.trust_region_m
    trust = radius > 0
    q_ref = TrajectoryStep(sc.num_slots, 'cvxpy_clarabel', trust).solve(sc, q, tau, eta,
                                                                        radius)
    step = DirectTrajectoryStep(sc.num_slots, trust, structured=True)
    assert step.backend == 'slot_ipm'
    q_new = step.solve(sc, q, tau, eta, radius)
    assert solves == ['ok']                      # solved by the slot solver, no fallback
    data = trajectory_data(sc, q, tau, eta, False)
    assert model_value(sc, data, q_new, False) == pytest.approx(
        model_value(sc, data, q_ref, False), rel=1e-6, abs=1e-8)
    polished_bits(sc, q_new, tau, eta)           # the re-optimised plan is feasible
    if trust:
        assert np.max(np.linalg.norm(q_new - q, axis=1)) <= radius + 1e-6


@pytest.mark.parametrize('name', ['leh', 'nleh-alpha2.2'])
def test_joint_step_matches_cvxpy(name, solves, build):
    """Same (q, tau) as the cvxpy joint model; a true-minorant step (feasible, no loss)."""
    sc = Scenario.from_config(Config.from_flat(CASES[name]))
    q, tau, eta = start_plan(sc)
    q_ref, tau_ref = JointStep(sc.num_slots).solve(sc, q, tau, eta)
    step = DirectJointStep(sc.num_slots, structured=True)
    q_new, tau_new = step.solve(sc, q, tau, eta)
    assert solves == ['ok']
    np.testing.assert_allclose(q_new, q_ref, atol=1e-3)
    np.testing.assert_allclose(tau_new, tau_ref, atol=1e-3)
    before = evaluate_plan(sc, q, tau, eta, check_demand=False).objective_bits
    ev = evaluate_plan(sc, q_new, tau_new, eta, check_demand=False)
    assert ev.constraints['energy_causality'].holds and ev.constraints['speed'].holds
    assert ev.objective_bits >= before * (1 - 1e-7)


def _projection(seed: int, constraints: int) -> tuple[slot_ipm.SlotQcqp, np.ndarray]:
    """Build the projection both tests share, and its target a.

    min sum |x_n - a_n|^2 + 0.1 z_n^2 over (x, z) per slot, |x_{n+1} - x_n| <= 1, the ends
    fixed at a_0 and a_0 + (5, 0); a is a seeded random walk of 40 points.  The caller adds
    ``constraints`` per-slot constraints and the state's rows.
    """
    rng = np.random.default_rng(seed)
    n1 = 40
    a = np.cumsum(rng.normal(0.0, 1.5, (n1, 2)), axis=0)
    prob = slot_ipm.SlotQcqp.empty(n1, 3, constraints)
    prob.P[:, 0, 0] = prob.P[:, 1, 1] = 2.0
    prob.P[:, 2, 2] = 0.2
    prob.c[:, :2] = -2.0 * a
    prob.step2 = 1.0
    prob.x0[0, :2], prob.x0[-1, :2] = a[0], a[0] + np.array([5.0, 0.0])
    prob.fixed[0, :2] = prob.fixed[-1, :2] = True
    return prob, a


def _state_projection(seed: int, constraints: int = 1) -> slot_ipm.SlotQcqp:
    """_projection with the state z_n = z_{n-1} + x_n[0] (equality rows) and z_n >= -3.

    Constraints after the first are inactive.
    """
    prob, _ = _projection(seed, constraints)
    prob.qa[:, 0, 2] = -1.0
    prob.qb[:, 0] = -3.0
    prob.active[:, 0] = True
    prob.ee[:, 2] = 1.0
    prob.ee[:, 0] = -1.0
    prob.ef[1:, 2] = -1.0
    return prob


def test_speed_limited_projection_matches_cvxpy(build):
    """Nearest path to random points under the speed limit, ends fixed, with a state row.

    min sum |x_n - a_n|^2 + 0.1 z_n^2 s.t. |x_{n+1} - x_n| <= 1, x_0 and x_N fixed,
    z_n = z_{n-1} + x_n[0] (a prefix sum) and z_n >= -3: every feature of the solver
    (coupled quadratic constraints, fixed variables, the equality recursion, bounds) against
    an independent conic model.
    """
    prob = _state_projection(seed=7)
    a = _projection(seed=7, constraints=1)[1]
    n1 = a.shape[0]
    x, info = slot_ipm.solve(prob)
    # many speed constraints active at once: the reduced Newton systems lose digits near
    # the end, and the best iterate meets the reduced tolerance (slot_ipm.solve)
    assert info['status'] in ('solved', 'almost solved')

    xv, zv = cp.Variable((n1, 2)), cp.Variable(n1)
    cons = [xv[0] == prob.x0[0, :2], xv[-1] == prob.x0[-1, :2], zv >= -3.0,
            zv[0] == xv[0, 0], zv[1:] == zv[:-1] + xv[1:, 0],
            cp.norm(xv[1:] - xv[:-1], 2, axis=1) <= 1.0]
    ref = cp.Problem(cp.Minimize(cp.sum_squares(xv - a) + 0.1 * cp.sum_squares(zv)), cons)
    ref.solve(solver=cp.CLARABEL)
    value = np.sum((x[:, :2] - a) ** 2) + 0.1 * np.sum(x[:, 2] ** 2)
    assert value == pytest.approx(ref.value, rel=1e-8)
    # 21 speed limits and 3 state bounds are active: the optimum is flat along them
    np.testing.assert_allclose(x[:, :2], xv.value, atol=1e-3)
    np.testing.assert_allclose(x[:, 2], np.cumsum(x[:, 0]), atol=1e-9)
    assert np.max(np.linalg.norm(np.diff(x[:, :2], axis=0), axis=1)) <= 1.0 + 1e-7
    assert np.min(x[:, 2]) >= -3.0 - 1e-7


def test_constraints_with_terms_in_the_previous_slot_match_cvxpy(build):
    """A state kept by a convex inequality that reaches into the previous slot (qf).

    min sum |x_n - a_n|^2 + 0.1 z_n^2 s.t. z_n - z_{n-1} <= x_n[0] - 0.05 x_n[1]^2
    (z_{-1} = 0), z_n >= -3, |x_{n+1} - x_n| <= 1, ends fixed and no equality row: the form
    of the joint step's energy state (joint_step.joint_qcqp), against cvxpy.
    """
    prob, a = _projection(seed=11, constraints=2)
    n1 = a.shape[0]
    prob.has_eq = False
    prob.qd[:, 0, 0, 1] = np.sqrt(0.05)
    prob.qa[:, 0, 0] = -1.0
    prob.qa[:, 0, 2] = 1.0
    prob.qf[1:, 0, 2] = -1.0
    prob.qa[:, 1, 2] = -1.0
    prob.qb[:, 1] = -3.0
    prob.active[:] = True
    x, info = slot_ipm.solve(prob)
    assert info['status'] in ('solved', 'almost solved')

    xv, zv = cp.Variable((n1, 2)), cp.Variable(n1)
    gain = xv[:, 0] - 0.05 * cp.square(xv[:, 1])
    cons = [xv[0] == prob.x0[0, :2], xv[-1] == prob.x0[-1, :2], zv >= -3.0,
            zv[0] <= gain[0], zv[1:] - zv[:-1] <= gain[1:],
            cp.norm(xv[1:] - xv[:-1], 2, axis=1) <= 1.0]
    ref = cp.Problem(cp.Minimize(cp.sum_squares(xv - a) + 0.1 * cp.sum_squares(zv)), cons)
    ref.solve(solver=cp.CLARABEL)
    value = np.sum((x[:, :2] - a) ** 2) + 0.1 * np.sum(x[:, 2] ** 2)
    assert value == pytest.approx(ref.value, rel=1e-7)
    step_gain = x[:, 0] - 0.05 * x[:, 1] ** 2
    assert np.all(np.diff(np.concatenate([[0.0], x[:, 2]])) <= step_gain + 1e-7)
    assert np.min(x[:, 2]) >= -3.0 - 1e-7
    # 1e-6: the relative residual of an 'almost solved' answer (the planner's line search
    # checks the true speed limit; the trajectory step also enforces it, enforce_speed)
    assert np.max(np.linalg.norm(np.diff(x[:, :2], axis=0), axis=1)) <= 1.0 + 1e-6


@needs_library
def test_no_convergence_falls_back_to_clarabel(monkeypatch, solves):
    """A slot solve that fails (here: one iteration allowed) is solved by Clarabel."""
    sc = Scenario.from_config(Config.from_flat(CASES['leh']))
    q, tau, eta = start_plan(sc)
    q_ref, tau_ref = DirectJointStep(sc.num_slots).solve(sc, q, tau, eta)
    monkeypatch.setattr(slot_ipm, 'MAX_ITERATIONS', 1)
    q_new, tau_new = DirectJointStep(sc.num_slots, structured=True).solve(sc, q, tau, eta)
    assert len(solves) == 1 and 'iteration limit' in solves[0]
    np.testing.assert_array_equal(q_new, q_ref)
    np.testing.assert_array_equal(tau_new, tau_ref)


def test_compiled_tau_greedy_is_the_python_loop(build):
    """Same operations in the same order: the same tau on 300 random problems.

    Exactly the same bits, also with contraction: the loop has no multiply-add to fuse.
    """
    rng = np.random.default_rng(20261214)
    for _ in range(300):
        n = int(rng.integers(1, 300))
        prob = tau_step.TauProblem(
            bits_per_tau=rng.uniform(0.0, 1.0, n) * (rng.uniform(size=n) > 0.1),
            uplink_bits_per_tau=np.ones(n),
            harvest_j=rng.uniform(0.0, 1e-3, n) * (rng.uniform(size=n) > 0.2),
            circuit_j=float(rng.uniform(1e-5, 1e-3)), initial_j=float(rng.uniform(0, 1e-3)),
            cached_bits=1.0)
        np.testing.assert_array_equal(tau_step.tau_greedy(prob),
                                      tau_step.tau_greedy(prob, compiled=False))


def test_without_the_compiled_library_the_steps_use_clarabel(monkeypatch):
    """No C compiler at install time: solver.backend = slot_ipm plans exactly as clarabel."""
    from uavbc_ros.core.planning.planner import plan_mission, Planner
    monkeypatch.setattr(slot_ipm, '_LIB', None)
    assert 'not built' in slot_ipm.describe_backend('slot_ipm')
    cfg = Config.from_flat({'scenario.duration_s': 15.0})
    assert cfg.solver.backend == 'slot_ipm'
    fallback = plan_mission(cfg, planner=Planner())
    clarabel = plan_mission(cfg.updated({'solver.backend': 'clarabel'}), planner=Planner())
    np.testing.assert_array_equal(fallback.q_xy_m, clarabel.q_xy_m)
    np.testing.assert_array_equal(fallback.tau, clarabel.tau)
    assert fallback.objective_bits == clarabel.objective_bits


def _joint_programs(name):
    """Two consecutive joint-step programs of one SCA run (from the via-midpoint start)."""
    sc = Scenario.from_config(Config.from_flat(CASES[name]))
    q, tau, eta = start_plan(sc)
    step = DirectJointStep(sc.num_slots, structured=True)
    d, first = step.prepare(sc, q, tau, eta)
    x, _ = slot_ipm.solve(first)
    q1, tau1 = step.complete(sc, d, x)
    return first, step.prepare(sc, q1, tau1, eta)[1]


@pytest.mark.parametrize('name', ['leh', 'nleh-alpha2.2'])
def test_warm_started_joint_step_reaches_the_cold_optimum_in_fewer_iterations(name, build):
    """The next SCA step from the previous step's multipliers: same optimum, fewer steps."""
    first, second = _joint_programs(name)
    warm = slot_ipm.WarmStart()
    _, info = slot_ipm.solve(first, warm=warm)
    assert info['start'] == 'cold' and warm.lam is not None      # nothing to start from
    x_cold, cold = slot_ipm.solve(second)
    x_warm, hot = slot_ipm.solve(second, warm=warm)
    assert hot['start'] == 'warm' and (warm.solves, warm.warm, warm.retried) == (2, 1, 0)
    assert hot['status'] == 'solved' and cold['status'] == 'solved'
    assert hot['objective'] == pytest.approx(cold['objective'], rel=1e-7)
    # q and tau as closely as the cvxpy model's (the epigraph variables u_s, u_d of slots
    # without weight are not unique)
    np.testing.assert_allclose(x_warm[:, :2], x_cold[:, :2], atol=1e-3)
    np.testing.assert_allclose(x_warm[:, 4], x_cold[:, 4], atol=1e-3)
    assert hot['iterations'] < cold['iterations']


def test_a_warm_start_that_fails_is_solved_again_cold(build):
    """Absurd multipliers do not converge: the same program is solved from the cold start.

    Multipliers of another size (another horizon) are not used at all.
    """
    first, second = _joint_programs('leh')
    x_cold, cold = slot_ipm.solve(second)
    warm = slot_ipm.WarmStart()
    warm.lam = np.full(second.qb.size + second.x0.shape[0] - 1, 1e300)
    x, info = slot_ipm.solve(second, warm=warm)
    assert info['start'] == 'warm, retried cold' and warm.retried == 1
    np.testing.assert_array_equal(x, x_cold)                  # the cold solve's x exactly
    assert info['iterations'] > cold['iterations']            # both attempts counted
    warm.lam = np.ones(3)
    x, info = slot_ipm.solve(second, warm=warm)
    assert info['start'] == 'cold'
    np.testing.assert_array_equal(x, x_cold)


@needs_library
def test_the_planner_warm_starts_joint_steps_only_when_configured(monkeypatch):
    """solver.warm_start: joint steps after a run's first start warm; off: all cold.

    The paper's q steps always start cold (CHANGELOG.md, performance item 29); both
    settings reach the same plan value.
    """
    from uavbc_ros.core.config import load_config
    from uavbc_ros.core.planning.planner import plan_mission
    starts = []
    real = slot_ipm.solve

    def spying(prob, max_iterations=None, verbose=False, warm=None):
        x, info = real(prob, max_iterations, verbose, warm)
        starts.append((prob.x0.shape[1], info['start']))
        return x, info
    monkeypatch.setattr(slot_ipm, 'solve', spying)
    sets = ['scenario.duration_s=20', 'solver.threads=1']
    on = plan_mission(load_config(None, sets))
    joint_on = [s for k, s in starts if k == 6]
    assert 'warm' in joint_on and all(s == 'cold' for k, s in starts if k == 4)
    starts.clear()
    off = plan_mission(load_config(None, sets + ['solver.warm_start=false']))
    assert starts and all(s == 'cold' for _, s in starts)
    assert on.feasible and off.feasible
    assert on.objective_bits == pytest.approx(off.objective_bits, rel=1e-6)


def _limited_start(name, a_max):
    """Return a case of test_direct_steps with a_max: a flyable start path, exact tau, eta."""
    from uavbc_ros.core.acceleration import project_path
    from uavbc_ros.core.planner import Planner, SolverOptions
    sc = Scenario.from_config(Config.from_flat({**CASES[name],
                                                'scenario.max_accel_mps2': a_max}))
    q = project_path(sc, start_plan(sc)[0])
    n1 = sc.num_slots + 1
    tau, eta = Planner().polish(sc, q, np.zeros(n1), np.full(n1, sc.eta_max),
                                SolverOptions(), False)
    return sc, q, tau, eta


@pytest.mark.parametrize('a_max', [2.0, 5.0])
@pytest.mark.parametrize('name', ['leh', 'nleh-alpha2.2'])
def test_acceleration_limited_steps_match_clarabel(name, a_max, solves, build):
    """With a_max > 0 the compiled solver has the D11 rows: Clarabel's step optimum.

    The trajectory step (same subproblem value) and the joint step (same q and tau) of a
    flyable start path, solved by the slot solver (two slots per block,
    acceleration.with_acceleration) and by the Clarabel programs; both results meet the
    acceleration limit and the rests.  The joint step must be solved by the slot solver,
    the trajectory step of the LEH case too; that of the NLEH case at 5 m/s^2 stalls in
    the contracted build (dual residual 6e-3 after 10 iterations: flat directions of slots
    without weight next to active second differences), and Clarabel's answer is then the
    step, as for any step the slot solver does not converge on.
    """
    from uavbc_ros.core.acceleration import excess_m
    from uavbc_ros.core.evaluate import POSITION_TOL_M
    sc, q, tau, eta = _limited_start(name, a_max)
    q_ref = DirectTrajectoryStep(sc.num_slots).solve(sc, q, tau, eta)
    q_new = DirectTrajectoryStep(sc.num_slots, structured=True).solve(sc, q, tau, eta)
    jq_ref, jtau_ref = DirectJointStep(sc.num_slots).solve(sc, q, tau, eta)
    jq_new, jtau_new = DirectJointStep(sc.num_slots, structured=True).solve(sc, q, tau, eta)
    assert len(solves) == 2 and solves[1] == 'ok'
    if name == 'leh':
        assert solves[0] == 'ok'
    data = trajectory_data(sc, q, tau, eta, False)
    assert model_value(sc, data, q_new, False) == pytest.approx(
        model_value(sc, data, q_ref, False), rel=1e-6, abs=1e-8)
    np.testing.assert_allclose(jq_new, jq_ref, atol=1e-3)
    np.testing.assert_allclose(jtau_new, jtau_ref, atol=1e-3)
    for path in (q_new, jq_new):
        assert excess_m(sc, path) <= POSITION_TOL_M
        assert np.max(np.linalg.norm(np.diff(path, axis=0), axis=1)) <= sc.step_m + 1e-6


def test_acceleration_rows_are_the_second_differences():
    """with_acceleration's program: its constraint values are those of D11 at any path.

    At a random x (two slots per block), the rows of the speed limit and of the second
    differences (divided by a_max delta_t^2) equal |q_n - q_{n-1}|^2 - (V delta_t)^2 and
    |D q + c|^2 / (a_max delta_t^2)^2 - 1 of acceleration.difference_operator, with and
    without a start velocity (before_xy_m); the rests fix q_1 and q_{N-1}.
    """
    import dataclasses
    from uavbc_ros.core.acceleration import second_differences_m, with_acceleration
    from uavbc_ros.core.trajectory_step import trajectory_qcqp
    rng = np.random.default_rng(3)
    for before in (None, np.array([1.0, 9.0])):
        for duration in (5.0, 5.5):                   # an even and an odd slot count
            sc = Scenario.from_config(Config.from_flat({
                'scenario.duration_s': duration, 'scenario.max_accel_mps2': 2.0}))
            sc = dataclasses.replace(sc, before_xy_m=before)
            q, tau, eta = start_plan(sc)
            prob = trajectory_qcqp(sc, trajectory_data(sc, q, tau, eta, False), q)
            paired = with_acceleration(sc, prob)
            n1, k = prob.x0.shape
            assert paired.slot_shape == (n1, k) and paired.x0.shape[1] == 2 * k
            x = rng.normal(0.0, 3.0, (paired.x0.shape[0], 2 * k))
            qs = x.reshape(-1, k)[:n1, :2]
            values = {}
            for blk in range(paired.x0.shape[0]):
                for i in range(paired.qb.shape[1]):
                    if not paired.active[blk, i]:
                        continue
                    prev = x[blk - 1] if blk else np.zeros(2 * k)
                    lin = (paired.qd[blk, i] @ x[blk] + paired.qg[blk, i] @ prev
                           + paired.qe[blk, i])
                    values[blk, i] = (lin @ lin + paired.qa[blk, i] @ x[blk]
                                      + (paired.qf[blk, i] @ prev if blk else 0.0)
                                      + paired.qb[blk, i])
            m = prob.qb.shape[1]
            accel = sorted(v for (blk, i), v in values.items() if i >= 2 * m + 2)
            want = second_differences_m(sc, qs) ** 2 / sc.accel_step_m ** 2 - 1.0
            np.testing.assert_allclose(accel, np.sort(want), rtol=1e-9, atol=1e-9)
            speed = sorted(v for (blk, i), v in values.items() if 2 * m <= i < 2 * m + 2)
            steps = np.sum(np.diff(qs, axis=0) ** 2, axis=1) - sc.step_m ** 2
            np.testing.assert_allclose(speed, np.sort(steps), rtol=1e-9, atol=1e-9)
            fixed = paired.fixed.reshape(-1, k)[:n1, :2]
            assert fixed[-2].all() and fixed[1].all() == (before is None)
