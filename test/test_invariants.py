"""Invariants as property tests (hypothesis, derandomized: the same examples on every run).

* The energy buffer stays in [0, capacity] under any sequence of harvests and backscatters.
* The slot executor, fed any valid schedule and any tick sequence and channel samples,
  keeps the buffer in [0, capacity], commands tau in [0, 1] (the backscatter time of a slot
  never exceeds tau_n delta_t) and eta in [0, eta_max].
* A schedule is accepted exactly when tau is in [0, 1] and eta in [0, eta_max].
* Every plan of :func:`plan_mission` on random small scenarios (N <= 30, random geometry,
  altitude, path-loss exponent, EH model, speed) is within the speed limit and the end
  points and meets every true constraint, or is marked infeasible with the failing
  constraint named.
"""

import math

from hypothesis import event, given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

from uavbc_ros.core.config import load_config
from uavbc_ros.core.execution.energy_buffer import BufferParams, EnergyBuffer
from uavbc_ros.core.execution.executor_schedule import (Mode, Schedule, ScheduleError, segments,
                                                        SlotExecutor, validate_schedule)
from uavbc_ros.core.planning.planner import plan_mission, Planner
from uavbc_ros.core.planning.result import PlanStatus

FAST = settings(derandomize=True, max_examples=200, deadline=None, database=None)
PLANS = settings(derandomize=True, max_examples=24, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.too_slow])
PLANNER = Planner()

finite = st.floats(allow_nan=False, allow_infinity=False)
any_float = st.floats(allow_nan=True, allow_infinity=True)


@st.composite
def buffer_params(draw):
    capacity = draw(st.floats(1e-9, 1.0))
    initial = draw(st.floats(0.0, 1.0)) * capacity
    return BufferParams(capacity, initial, draw(st.floats(0.0, 1e-3)))


@FAST
@given(params=buffer_params(), actions=st.lists(st.tuples(
    st.booleans(), st.floats(-1.0, 10.0), any_float), max_size=40))
def test_energy_buffer_stays_within_zero_and_capacity(params, actions):
    buf = EnergyBuffer(params)
    for harvest, duration_s, power_w in actions:
        if harvest:
            buf.harvest(duration_s, power_w)
        else:
            granted = buf.backscatter(duration_s)
            assert 0.0 <= granted <= max(0.0, duration_s)
        assert 0.0 <= buf.energy_j <= params.capacity_j
    assert buf.min_energy_j >= 0.0


@st.composite
def schedules(draw, eta_max):
    n1 = draw(st.integers(2, 12))
    tau = draw(st.lists(st.floats(0.0, 1.0), min_size=n1, max_size=n1))
    eta = draw(st.lists(st.floats(0.0, eta_max), min_size=n1, max_size=n1))
    slot_s = draw(st.sampled_from([0.1, 0.2, 0.5, 1.0]))
    return Schedule(10.0, slot_s, 0, np.array(tau), np.array(eta))


@FAST
@given(data=st.data(), eta_max=st.floats(0.05, 0.95), params=buffer_params())
def test_slot_executor_keeps_energy_tau_and_eta_bounds(data, eta_max, params):
    schedule = validate_schedule(data.draw(schedules(eta_max)), eta_max)
    ex = SlotExecutor(params)
    ex.set_schedule(schedule)
    t = 9.5
    backscatter_s = np.zeros(schedule.num_points)
    steps = data.draw(st.lists(st.tuples(st.floats(1e-4, 0.3), st.floats(0.0, 1e-2),
                                         st.floats(0.0, 1e6), st.booleans()),
                               min_size=1, max_size=60))
    for dt, harvest_w, rate_bps, allow in steps:
        cmd = ex.command_at(t, allow)
        assert cmd.mode in (Mode.HARVEST, Mode.BACKSCATTER)
        assert 0.0 <= cmd.eta <= eta_max
        if cmd.mode == Mode.HARVEST:
            assert cmd.eta == 0.0
        report = ex.advance(t, t + dt, harvest_w, rate_bps, allow)
        planned = [p for p in segments(schedule, t, t + dt) if p.mode == Mode.BACKSCATTER]
        # never more backscatter than the schedule's tau_n delta_t phases in the interval
        assert 0.0 <= report.backscatter_s <= sum(p.duration_s for p in planned) + 1e-12
        for p in planned:
            backscatter_s[p.slot] += p.duration_s
        assert 0.0 <= ex.buffer.energy_j <= params.capacity_j
        t += dt
    # the scheduled backscatter fraction of a slot never exceeds its tau_n
    assert np.all(backscatter_s / schedule.slot_s <= schedule.tau + 1e-6)
    assert ex.bits.bits >= 0.0


@FAST
@given(tau=st.lists(any_float, min_size=2, max_size=6), eta_max=st.floats(0.05, 0.95),
       scale=st.floats(-0.5, 1.5))
def test_schedule_accepted_iff_tau_and_eta_in_bounds(tau, eta_max, scale):
    n1 = len(tau)
    tau = np.array(tau)
    eta = np.full(n1, scale * eta_max)
    ok = bool(np.all(np.isfinite(tau)) and np.all((tau >= 0.0) & (tau <= 1.0))
              and 0.0 <= scale * eta_max <= eta_max)
    try:
        validate_schedule(Schedule(10.0, 0.5, 0, tau, eta), eta_max)
        accepted = True
    except (ScheduleError, ValueError):
        accepted = False
    assert accepted == ok


@st.composite
def scenarios(draw):
    slot_s = draw(st.sampled_from([0.5, 1.0]))
    n = draw(st.integers(4, 30))
    xy = st.tuples(st.floats(-20.0, 40.0), st.floats(-20.0, 30.0)).map(list)
    return {
        'scenario.slot_s': slot_s,
        'scenario.duration_s': n * slot_s,
        'scenario.altitude_m': draw(st.floats(3.0, 25.0)),
        'scenario.max_speed_mps': draw(st.floats(0.5, 25.0)),
        'scenario.start_xy_m': draw(xy),
        'scenario.end_xy_m': draw(xy),
        'scenario.source_xy_m': draw(xy),
        'scenario.destination_xy_m': draw(xy),
        'radio.path_loss_exponent': draw(st.floats(2.0, 3.5)),
        'harvest.model': draw(st.sampled_from(['linear', 'nonlinear'])),
        'cache.sigma': draw(st.floats(0.0, 1.0)),
        'cache.demand_bits': draw(st.sampled_from([0.0, 1e4, 1e6, 1e8])),
        'backscatter.eta_max': draw(st.floats(0.1, 0.9)),
    }


@PLANS
@given(sets=scenarios())
def test_every_plan_meets_true_constraints_or_is_marked_infeasible(sets):
    cfg = load_config(overrides=sets)
    result = plan_mission(cfg, planner=PLANNER)
    event('status {}'.format(result.status.value))
    sc = cfg.scenario
    n1 = cfg.num_slots + 1
    q, tau, eta = result.q_xy_m, result.tau, result.eta
    assert q.shape == (n1, 2) and tau.shape == (n1,) and eta.shape == (n1,)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(tau)) and np.all(np.isfinite(eta))
    assert np.all((tau >= -1e-9) & (tau <= 1.0 + 1e-9))
    assert np.all((eta >= -1e-9) & (eta <= cfg.backscatter.eta_max + 1e-9))
    cons = result.evaluation.constraints
    if result.feasible:
        assert result.status not in (PlanStatus.INFEASIBLE, PlanStatus.SOLVER_ERROR)
        assert all(c.holds for c in cons.values()), result.evaluation.failed()
        # checked here independently of evaluate_plan: speed limit (eq. 1), end points (2)
        steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
        assert np.all(steps <= sc.max_speed_mps * sc.slot_s * (1 + 1e-6) + 1e-9)
        assert np.allclose(q[0], sc.start_xy_m, atol=1e-6)
        assert np.allclose(q[-1], sc.end_xy_m, atol=1e-6)
    else:
        assert result.status in (PlanStatus.INFEASIBLE, PlanStatus.SOLVER_ERROR)
        failed = result.evaluation.failed()
        assert failed, 'infeasible without a failing constraint'
        assert 'infeasible' in result.message or result.status == PlanStatus.SOLVER_ERROR
        named = failed + ['end point', 'demand']
        assert any(name in result.message for name in named), (failed, result.message)


def test_property_profile_is_deterministic():
    """Derandomized settings: the example set is fixed (seeded), so failures reproduce."""
    assert FAST.derandomize and PLANS.derandomize
    assert PLANS.max_examples <= 30


@pytest.mark.parametrize('bad', [math.nan, -1e-3])
def test_buffer_params_reject_bad_values(bad):
    with pytest.raises(ValueError):
        BufferParams(1.0, bad, 0.0)
