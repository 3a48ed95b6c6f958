"""Solver failures and time-outs (docs/reliability.md): clear status, fallback, no bad plan.

The real planner runs on a short scenario.  Failures are forced in-process by replacing the
planner's compiled trajectory steps with ones that raise SubproblemError (the error every
step raises when its solver reports failure), and the time limit by
``solver.time_limit_s`` = 1 us.  Whatever happens, :func:`plan_mission` returns a result
whose status says what happened, and a plan that is marked feasible meets every true
constraint of P1/P2; one that does not is never marked optimal.
"""

import numpy as np
import pytest

from uavbc_ros.cli import main
from uavbc_ros.core.config import load_config
from uavbc_ros.core.planning import bcd_run
from uavbc_ros.core.planning import planner as planner_module
from uavbc_ros.core.planning.planner import plan_mission, Planner
from uavbc_ros.core.planning.result import PlanStatus
from uavbc_ros.core.planning.tau_step import SubproblemError

SHORT = {'scenario.duration_s': 20.0}


class FailingStep:
    """A trajectory step whose solver always fails."""

    def __init__(self):
        self.calls = 0

    def solve(self, *args, **kwargs):
        self.calls += 1
        raise SubproblemError('forced solver failure')


def assert_never_a_bad_plan(result):
    """Feasible <=> every true constraint holds; an infeasible plan is never 'optimal'."""
    cons = result.evaluation.constraints
    assert result.feasible == all(c.holds for c in cons.values())
    if not result.feasible:
        assert result.status in (PlanStatus.INFEASIBLE, PlanStatus.SOLVER_ERROR)
        assert result.message
    n1 = len(result.tau)
    assert result.q_xy_m.shape == (n1, 2) and np.all(np.isfinite(result.q_xy_m))
    assert np.all((result.tau >= 0.0) & (result.tau <= 1.0))


@pytest.fixture(scope='module')
def reference():
    return plan_mission(load_config(overrides=SHORT))


def test_every_trajectory_solver_failing_keeps_the_initial_plan(reference):
    """Primary and fallback backends fail: the polished initial path is returned."""
    planner = Planner()
    failing = FailingStep()
    planner._cache.get = lambda *args, **kwargs: failing
    planner._cache.joint = lambda *args, **kwargs: failing
    result = plan_mission(load_config(overrides=SHORT), planner=planner)
    assert failing.calls >= 2            # the joint step, then the BCD step and its fallback
    assert 'forced solver failure' in result.message
    assert result.status != PlanStatus.OPTIMAL
    assert_never_a_bad_plan(result)
    assert result.feasible
    assert 0.0 < result.objective_bits <= reference.objective_bits * (1 + 1e-9)


def test_primary_backend_failure_uses_the_fallback_backend(reference):
    """The configured backend fails: the step is retried with the other backend (ECOS)."""
    planner = Planner()
    real_get = planner._cache.get
    failing = FailingStep()
    backends = []
    cfg = load_config(overrides={**SHORT, 'solver.initial_trajectory': 'straight'})
    assert cfg.solver.backend == 'slot_ipm'         # the default

    def get(num_slots, backend, trust, capped=False, accel=0):
        backends.append(backend)
        return failing if backend == cfg.solver.backend else real_get(num_slots, backend,
                                                                      trust, capped, accel)
    planner._cache.get = get
    planner._cache.joint = lambda *args, **kwargs: failing
    result = plan_mission(cfg, planner=planner)
    assert 'cvxpy_ecos' in backends and failing.calls >= 1
    assert_never_a_bad_plan(result)
    assert result.feasible and result.iterations >= 2
    assert result.objective_bits == pytest.approx(reference.objective_bits, rel=0.02)


def test_tiny_time_limit_returns_time_limit_status_and_a_valid_plan():
    """solver.time_limit_s = 1 us: status time_limit, the best plan so far (the start)."""
    cfg = load_config(overrides={**SHORT, 'solver.time_limit_s': 1e-6})
    result = plan_mission(cfg)
    assert result.status == PlanStatus.TIME_LIMIT
    assert 'time limit' in result.message
    assert_never_a_bad_plan(result)
    assert result.feasible


def test_tiny_time_limit_through_uavbc_plan(capsys):
    """The CLI reports the status and exits 0 with a flyable, constraint-meeting plan."""
    code = main(['plan', '--set', 'scenario.duration_s=20', '--set', 'solver.time_limit_s=1e-6'])
    out = capsys.readouterr().out
    assert code == 0 and 'time_limit' in out and 'VIOLATED' not in out


def test_tau_lp_failure_falls_back_to_theorem_1(monkeypatch):
    """A failing tau LP falls back to Theorem 1's candidates: a valid plan, no error."""
    def failing_tau(*args, **kwargs):
        raise SubproblemError('tau LP (HiGHS) failed: forced')
    monkeypatch.setattr(planner_module, 'tau_exact', failing_tau)
    monkeypatch.setattr(planner_module, 'tau_lp_capped', failing_tau)
    monkeypatch.setattr(bcd_run, 'scenario_parameters', lambda *args: None)   # numpy
    result = planner_module.plan_mission(load_config(overrides={
        'scenario.duration_s': 20.0, 'cache.demand_bits': 1e5}))
    assert result.feasible, result.evaluation.failed()
    assert result.objective_bits > 0


def test_tau_solver_failure_is_a_one_line_solver_failure(monkeypatch, capsys):
    """A tau step no method can solve: ``uavbc plan`` exits 1 with one line, no traceback."""
    def failing_tau(*args, **kwargs):
        raise SubproblemError('tau LP (HiGHS) failed: forced')
    monkeypatch.setattr(planner_module, 'tau_exact', failing_tau)
    monkeypatch.setattr(planner_module, 'tau_lp_capped', failing_tau)
    monkeypatch.setattr(planner_module, 'tau_closed_form', failing_tau)
    # the compiled candidates (candidate.py) run the greedy themselves: here the numpy path
    # must run, as where the compiled library is not built
    monkeypatch.setattr(bcd_run, 'scenario_parameters', lambda *args: None)
    code = main(['plan', '--set', 'scenario.duration_s=20'])
    err = capsys.readouterr().err
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and 'solver failure' in lines[0] and 'forced' in lines[0], err
