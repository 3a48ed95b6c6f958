"""Replanning one UB of a fleet keeps the fleet's constraints (issue 21, nodes).

K = 2, T = 20 s (41 slots).  UB 1 is found 8 m off its plan at slot 10 and replanned
against UB 0's fixed plan (core/fleet/replan.py): the time sharing, the separation and
every UB's own constraints (energy causality from the stored energy, speed, end points)
hold on the new plans, UB 0's plan is untouched, and the single-UB replan of UB 1 alone
(which does not know UB 0's share) would break the time sharing.
"""

import numpy as np
import pytest

from uavbc_ros.core.config import Config
from uavbc_ros.core.evaluate import evaluate_plan
from uavbc_ros.core.fleet.evaluate import evaluate_fleet
from uavbc_ros.core.fleet.planner import plan_fleet
from uavbc_ros.core.fleet.replan import replan_ub
from uavbc_ros.core.planning.replanning import remaining_scenario, replan

SLOT = 10


@pytest.fixture(scope='module')
def fleet():
    cfg = Config.from_flat({'scenario.duration_s': 20.0, 'fleet.size': 2})
    result = plan_fleet(cfg)
    assert result.feasible, result.message
    return cfg, result


def perturbed(result):
    pose = result.plans[1].q_xy_m[SLOT] + np.array([0.0, 8.0])
    energy = float(result.plans[1].stored_energy_j[SLOT - 1])
    return pose, energy


def test_replan_of_one_ub_keeps_time_sharing_separation_and_energy(fleet):
    cfg, result = fleet
    fsc = result.scenario
    pose, energy = perturbed(result)
    out = replan_ub(fsc, result.plans, 1, SLOT, pose, energy)
    assert out.feasible, out.message
    new = out.plans
    # UB 0 keeps its plan; UB 1 keeps its flown slots and starts the rest at its pose
    assert new[0] is result.plans[0]
    np.testing.assert_array_equal(new[1].q_xy_m[:SLOT], result.plans[1].q_xy_m[:SLOT])
    np.testing.assert_allclose(new[1].q_xy_m[SLOT], pose)
    # the fleet's coupling constraints on the whole horizon of the new plans
    whole = evaluate_fleet(fsc, [p.q_xy_m for p in new], [p.tau for p in new],
                           [p.eta for p in new], check_demand=False)
    assert whole.constraints['time_sharing'].holds, whole.constraints['time_sharing']
    assert whole.constraints['separation'].holds, whole.constraints['separation']
    assert float(np.max(new[0].tau + new[1].tau)) <= 1.0 + 1e-9
    # each UB's own constraints: UB 0 on its plan, UB 1 from its pose and stored energy
    own0 = evaluate_plan(fsc.ubs[0], new[0].q_xy_m, new[0].tau, new[0].eta,
                         check_demand=False)
    assert own0.feasible, own0.failed()
    rest = remaining_scenario(fsc.ubs[1], result.plans[1], SLOT, pose, energy)
    own1 = evaluate_plan(rest, new[1].q_xy_m[SLOT:], new[1].tau[SLOT:], new[1].eta[SLOT:],
                         check_demand=False)
    assert own1.feasible, own1.failed()
    for name in ('energy_causality', 'speed', 'endpoints'):
        assert own1.constraints[name].holds, name
    assert out.evaluation.feasible and out.evaluation.ubs[1].objective_bits > 0.0


def test_single_ub_replan_alone_would_break_the_time_sharing(fleet):
    cfg, result = fleet
    fsc = result.scenario
    pose, energy = perturbed(result)
    alone = cfg.updated({'scenario.start_xy_m': [float(v) for v in fsc.ubs[1].start_xy_m],
                         'scenario.end_xy_m': [float(v) for v in fsc.ubs[1].end_xy_m]})
    naive = replan(alone, result.plans[1], SLOT, pose, energy)
    assert float(np.max(naive.tau + result.plans[0].tau)) > 1.0 + 1e-6


def test_replan_ub_refuses_a_bad_ub_or_slot(fleet):
    _, result = fleet
    pose, energy = perturbed(result)
    with pytest.raises(ValueError, match='ub'):
        replan_ub(result.scenario, result.plans, 2, SLOT, pose, energy)
    with pytest.raises(ValueError, match='slot_index'):
        replan_ub(result.scenario, result.plans, 1, result.scenario.num_slots, pose, energy)
