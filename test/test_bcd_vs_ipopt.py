"""BCD planner (Algorithms 1 and 2) against the independent IPOPT reference of P1 / P2.

Goal of issue 3 ("Verification"): the BCD objective is at least 99.9% of the best IPOPT
value over several starts (straight line, via the midpoint, and the BCD plan itself, so a
local optimum of IPOPT does not lower the bar).  Scenarios vary geometry, alpha, altitude,
duration, slot length and the EH model; most use a short horizon (N = 30) to keep the run
short.  The demand (P1:c) is left out on both sides: it only decides feasibility (tested
elsewhere) and both solvers maximise the quantity it bounds; S still sets the cache budget
sigma S of (P1:b).

IPOPT is most of the cost.  ``test_bcd_reaches_best_ipopt`` (marker ``slow``) solves it
live for every scenario.  The fast test holds the live BCD plan against the best IPOPT plan
stored by scripts/gen_ipopt_golden.py (test/fixtures/bcd_vs_ipopt_reference.json.gz), after
checking that stored plan under today's model and true constraints; a few scenarios are
solved by IPOPT live.
"""

from pathlib import Path
import sys

import numpy as np
import pytest

from uavbc_ros.core.config import Config
from uavbc_ros.core.evaluate import evaluate_plan
from uavbc_ros.core.model import Scenario
from uavbc_ros.core.planning.planner import plan_mission, Planner
from uavbc_ros.core.reference.reference_ipopt import best_reference

SCRIPTS = Path(__file__).resolve().parents[1] / 'scripts'

RATIO_GOAL = 0.999
SHORT = {'scenario.duration_s': 15.0}   # N = 30
NLEH = {'harvest.model': 'nonlinear'}


def _merge(*dicts):
    out = {}
    for d in dicts:
        out.update(d)
    return out


NAMED = {
    'default-N200-leh': {},
    'default-N200-nleh': NLEH,
    'default-leh': SHORT,
    'default-nleh': _merge(SHORT, NLEH),
    'alpha2.2-leh': _merge(SHORT, {'radio.path_loss_exponent': 2.2}),
    'alpha2.2-nleh': _merge(SHORT, NLEH, {'radio.path_loss_exponent': 2.2}),
    'alpha3-leh': _merge(SHORT, {'radio.path_loss_exponent': 3.0}),
    'alpha3-nleh': _merge(SHORT, NLEH, {'radio.path_loss_exponent': 3.0}),
    'h8-v10-leh': _merge(SHORT, {'scenario.altitude_m': 8.0, 'scenario.max_speed_mps': 10.0}),
    'h8-v10-nleh': _merge(SHORT, NLEH, {'scenario.altitude_m': 8.0,
                                        'scenario.max_speed_mps': 10.0}),
    'h20-leh': _merge(SHORT, {'scenario.altitude_m': 20.0}),
    'h3-leh': _merge(SHORT, {'scenario.altitude_m': 3.0}),
    'h3-nleh': _merge(SHORT, NLEH, {'scenario.altitude_m': 3.0}),
    'slot1-T30-leh': _merge(SHORT, {'scenario.slot_s': 1.0, 'scenario.duration_s': 30.0}),
    'slot0.2-T6-ps1-nleh': _merge(SHORT, NLEH, {'scenario.slot_s': 0.2,
                                                'scenario.duration_s': 6.0,
                                                'radio.source_power_w': 1.0}),
    'T40-leh': _merge(SHORT, {'scenario.duration_s': 40.0}),
    'v5-T20-leh': _merge(SHORT, {'scenario.max_speed_mps': 5.0, 'scenario.duration_s': 20.0}),
    'ps20-nleh': _merge(SHORT, NLEH, {'radio.source_power_w': 20.0}),
    'geometry-leh': _merge(SHORT, {'scenario.source_xy_m': [-5.0, 3.0],
                                   'scenario.destination_xy_m': [25.0, -4.0]}),
    'geometry2-nleh': _merge(SHORT, NLEH, {'scenario.source_xy_m': [10.0, 30.0],
                                           'scenario.destination_xy_m': [-10.0, 5.0],
                                           'scenario.start_xy_m': [0.0, 0.0],
                                           'scenario.end_xy_m': [40.0, 0.0]}),
    # literal uplink SNR (docs/model.md D1): R_u ~ 70 bit/s, so (P1:b) binds; S = 10 kbit
    'literal-uplink-leh': _merge(SHORT, {'radio.uplink_noise_normalised': False,
                                         'cache.demand_bits': 1.0e4}),
}


def _random_cases(seed, count):
    """Seeded random scenarios: geometry, altitude, alpha and EH model."""
    rng = np.random.default_rng(seed)
    cases = {}
    for i in range(count):
        src = rng.uniform([-10.0, -10.0], [30.0, 10.0])
        dst = rng.uniform([-10.0, -10.0], [30.0, 10.0])
        start = rng.uniform([-10.0, -10.0], [10.0, 20.0])
        end = rng.uniform([10.0, -10.0], [30.0, 20.0])
        cases['random{}-{}'.format(seed, i)] = _merge(SHORT, {
            'scenario.source_xy_m': [float(v) for v in src],
            'scenario.destination_xy_m': [float(v) for v in dst],
            'scenario.start_xy_m': [float(v) for v in start],
            'scenario.end_xy_m': [float(v) for v in end],
            'scenario.altitude_m': float(rng.uniform(5.0, 15.0)),
            'radio.path_loss_exponent': float(rng.choice([2.0, 2.2, 3.0])),
            'harvest.model': str(rng.choice(['linear', 'nonlinear'])),
        })
    return cases


CASES = dict(NAMED)
CASES.update(_random_cases(seed=20201116, count=4))
CASES.update(_random_cases(seed=7, count=8))


@pytest.fixture(scope='module')
def planner():
    """One planner for the module, so compiled subproblems are reused."""
    return Planner()


@pytest.fixture(scope='module')
def stored():
    """Best IPOPT plan of every scenario (scripts/gen_ipopt_golden.py, which imports CASES)."""
    sys.path.insert(0, str(SCRIPTS))
    import gen_ipopt_golden

    return gen_ipopt_golden.load()['cases']


def test_every_scenario_has_a_stored_reference(stored):
    """The stored file covers exactly these scenarios, with these settings."""
    assert sorted(stored) == sorted(CASES)
    assert all(stored[name]['overrides'] == CASES[name] for name in CASES), \
        'scenarios changed: python scripts/gen_ipopt_golden.py'


@pytest.mark.parametrize('name', list(CASES))
def test_bcd_reaches_stored_best_ipopt(name, planner, stored):
    """BCD objective >= 99.9% of the stored best IPOPT plan, re-judged under today's model."""
    cfg = Config.from_flat(CASES[name])
    sc = Scenario.from_config(cfg)
    ref = stored[name]
    judged = evaluate_plan(sc, np.array(ref['q_xy_m']), np.array(ref['tau']),
                           np.array(ref['eta']), check_demand=False)
    assert ref['feasible'] and judged.feasible, judged.failed()
    assert judged.objective_bits == pytest.approx(ref['objective_bits'], rel=1e-9), \
        'the model changed: python scripts/gen_ipopt_golden.py'
    bcd = plan_mission(cfg, planner=planner)
    again = evaluate_plan(sc, bcd.q_xy_m, bcd.tau, bcd.eta, check_demand=False)
    assert again.feasible, (bcd.status, bcd.message, again.failed())
    assert again.objective_bits == pytest.approx(bcd.objective_bits, rel=1e-12)
    ratio = bcd.objective_bits / judged.objective_bits
    assert ratio >= RATIO_GOAL, '{}: ratio {:.5f} < {}; BCD {:.7g} bit vs IPOPT {}'.format(
        name, ratio, RATIO_GOAL, bcd.objective_bits, ref['starts'])


#: solved by IPOPT live in the fast set (both EH models, binding (P1:b), a random one).
LIVE = ('default-leh', 'default-nleh', 'literal-uplink-leh', 'random7-0')


def _slow_unless_live(names):
    return [name if name in LIVE else pytest.param(name, marks=pytest.mark.slow)
            for name in names]


@pytest.mark.parametrize('name', _slow_unless_live(CASES))
def test_bcd_reaches_best_ipopt(name, planner, stored):
    """BCD objective >= 99.9% of the best feasible IPOPT local optimum (three starts)."""
    cfg = Config.from_flat(CASES[name])
    sc = Scenario.from_config(cfg)
    bcd = plan_mission(cfg, planner=planner)
    again = evaluate_plan(sc, bcd.q_xy_m, bcd.tau, bcd.eta, check_demand=False)
    assert again.feasible, (bcd.status, bcd.message, again.failed())
    assert again.objective_bits == pytest.approx(bcd.objective_bits, rel=1e-12)
    best, results = best_reference(cfg, starts=('straight', 'via_midpoint', bcd),
                                   check_demand=False)
    assert best.feasible, [r.summary() for r in results]
    ratio = bcd.objective_bits / best.objective_bits
    detail = '{}: BCD {:.7g} bit ({} after {} iterations) vs IPOPT {}'.format(
        name, bcd.objective_bits, bcd.status.value, bcd.iterations,
        ', '.join('{}={:.7g}{}'.format(r.start, r.objective_bits,
                                       '' if r.feasible else ' (infeasible)')
                  for r in results))
    assert ratio >= RATIO_GOAL, 'ratio {:.5f} < {}; {}'.format(ratio, RATIO_GOAL, detail)
    # The stored reference of the fast test is not weaker than today's IPOPT optimum.  IPOPT
    # is a local solver: a rounding-level change of the model can move it to a neighbouring
    # local optimum, so the bound is one-sided and 1e-4 (a tenth of the 99.9 % goal's slack).
    assert best.objective_bits <= stored[name]['objective_bits'] * (1.0 + 1e-4), \
        'python scripts/gen_ipopt_golden.py; stored {:.7g} bit; {}'.format(
            stored[name]['objective_bits'], detail)
