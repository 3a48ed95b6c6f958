"""Energy causality at the float resolution of a schedule (core/evaluate.py, eq. 8).

At a micro-metre altitude over the source the harvested power is 4.5e9 W, so one float
step of tau near 1 (eps / 2) moves 2.5e-7 J: the planner's plan was called infeasible
on a shortfall of a few micro-joules although it delivers 200 times the demand.  The judge
now forgives what the schedule's floats cannot express (ENERGY_EPS_TOL machine epsilons of
the energy a slot could harvest or use) and nothing more.
"""

import numpy as np
import pytest

from uavbc_ros.core.config import load_config
from uavbc_ros.core.evaluate import ENERGY_EPS_TOL, ENERGY_TOL_J, evaluate_plan
from uavbc_ros.core.model import harvest_power_at, Scenario, straight_line
from uavbc_ros.core.planning.planner import plan_mission

EPS = np.finfo(float).eps
MICRO = ['scenario.altitude_m=1e-6', 'scenario.start_xy_m=[5,0]', 'scenario.duration_s=10']


def test_plan_at_micro_altitude_over_the_source_is_feasible():
    """The reproduction of the report: before the tolerance, status infeasible (energy)."""
    cfg = load_config(sets=MICRO)
    result = plan_mission(cfg)
    energy = result.evaluation.constraints['energy_causality']
    assert result.feasible, (result.status, result.message, energy)
    assert result.objective_bits > 100 * cfg.cache.demand_bits
    # what is forgiven is within the float resolution of the schedule, not more
    sc = Scenario.from_config(cfg)
    power = harvest_power_at(sc, result.q_xy_m, None)
    resolution = ENERGY_EPS_TOL * EPS * sc.slot_s * np.sum(power + sc.circuit_power_w)
    assert energy.max_violation <= ENERGY_TOL_J + resolution


@pytest.mark.parametrize('sets', [[], ['scenario.altitude_m=1e-6']],
                         ids=['default', 'micro_altitude_far_from_source'])
def test_energy_shortfalls_beyond_float_resolution_stay_violations(sets):
    """A schedule of tau = 1 (nothing harvested, E_0 = 0) or 1e-11 J short: infeasible."""
    sc = Scenario.from_config(load_config(sets=['scenario.duration_s=10', *sets]))
    q = straight_line(sc)
    n1 = q.shape[0]
    tau, eta = np.ones(n1), np.full(n1, 0.25)
    check = evaluate_plan(sc, q, tau, eta, check_demand=False).constraints['energy_causality']
    assert not check.holds
    assert check.max_violation == pytest.approx(n1 * sc.slot_s * sc.circuit_power_w)
    # harvest in slot 0 what the whole schedule uses, less 1e-11 J: the last margin is
    # -1e-11 J, (1 - tau_0) dt P_0 - dt P_c (tau_0 + N) = -1e-11
    power = harvest_power_at(sc, q, None)
    dt, pc = sc.slot_s, sc.circuit_power_w
    tau[0] = (dt * power[0] - dt * pc * (n1 - 1) + 1e-11) / (dt * (power[0] + pc))
    assert 0.0 < tau[0] < 1.0
    check = evaluate_plan(sc, q, tau, eta, check_demand=False).constraints['energy_causality']
    assert not check.holds
    assert 5e-12 < check.max_violation < 2e-11
    # the resolution term at ordinary geometry is far below ENERGY_TOL_J
    if not sets:
        assert ENERGY_EPS_TOL * EPS * sc.slot_s * (power.max() + sc.circuit_power_w) < 1e-19


def test_margin_exactly_met_holds():
    """A schedule whose last slot ends with an energy margin of 0 (to rounding) holds."""
    sc = Scenario.from_config(load_config(sets=['scenario.duration_s=10',
                                                'scenario.altitude_m=3']))
    q = straight_line(sc)
    n1 = q.shape[0]
    tau, eta = np.ones(n1), np.full(n1, 0.25)
    power = harvest_power_at(sc, q, None)
    # harvest in slot 0 exactly what all slots use: (1 - tau_0) P_0 = N1 P_c - tau_0 P_c ...
    # solved for tau_0: tau_0 = (P_0 - (N1 - 1) P_c) / (P_0 + P_c)
    pc = sc.circuit_power_w
    tau[0] = (power[0] - (n1 - 1) * pc) / (power[0] + pc)
    assert 0.0 < tau[0] < 1.0
    check = evaluate_plan(sc, q, tau, eta, check_demand=False).constraints['energy_causality']
    assert check.holds, check
