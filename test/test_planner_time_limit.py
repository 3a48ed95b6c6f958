"""``solver.time_limit_s`` is held inside the BCD, and refused when it cannot be held.

The planner reads the time from ``Planner(clock=...)``; these tests give it a clock that
stands still until its k-th reading and then jumps far past the limit, so that where the
limit passes is exact and the verdict does not depend on the machine's load.  The limit is
checked before each BCD step, between the candidates of the line search and between the
slots of the transit snapping, and the coarse multi-start of a long mission (N > 200)
counts against the same limit.  After the jump, no step is started and no candidate is
evaluated any more: the plan stops at that point of the BCD instead of finishing the
portfolio (before: each check only between iterations, the coarse portfolio with a limit of
its own, so ``time_limit_s=15`` returned after 51.8 s at N = 100 000).
"""

from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from uavbc_ros.core.config import ConfigError, load_config
from uavbc_ros.core.planning.bcd_run import BcdRun
from uavbc_ros.core.planning.planner import check_time_limit, plan_mission, Planner
from uavbc_ros.core.planning.result import PlanStatus

BIN = Path(sys.executable).parent
# N = 300 (> 200: coarse multi-start on 200 slots, then the fine runs); one thread, so the
# order of the clock readings is fixed
SETS = ['scenario.duration_s=150', 'solver.threads=1', 'solver.time_limit_s=10']


class JumpClock:
    """Reads 0 s until its ``trip``-th reading, then 1e9 s (far past any limit)."""

    def __init__(self, trip=None):
        self.trip, self.readings, self.tripped_at = trip, 0, None

    def __call__(self):
        self.readings += 1
        if self.trip is not None and self.readings >= self.trip:
            return 1e9
        return 0.0


@pytest.fixture
def work_counter(monkeypatch):
    """Count the BCD steps and line-search candidates, and those after the clock jumped."""
    counts = {'steps': 0, 'tries': 0, 'steps_after': 0, 'tries_after': 0}
    clock_box = {}
    step_taken, try_ = BcdRun._step_taken, BcdRun._try

    def after():
        clock = clock_box.get('clock')
        return clock is not None and clock.trip is not None and clock.readings >= clock.trip

    def counted_step(self, *args):
        counts['steps'] += 1
        counts['steps_after'] += after()
        return step_taken(self, *args)

    def counted_try(self, *args):
        counts['tries'] += 1
        counts['tries_after'] += after()
        return try_(self, *args)

    monkeypatch.setattr(BcdRun, '_step_taken', counted_step)
    monkeypatch.setattr(BcdRun, '_try', counted_try)
    return counts, clock_box


def _plan(clock, counts, clock_box):
    for key in counts:
        counts[key] = 0
    clock_box['clock'] = clock
    return plan_mission(load_config(None, SETS), planner=Planner(clock=clock))


def test_the_limit_stops_the_bcd_where_it_passes(work_counter):
    counts, box = work_counter
    still = JumpClock()
    reference = _plan(still, counts, box)
    assert reference.status == PlanStatus.OPTIMAL
    total_readings, total_tries = still.readings, counts['tries']
    assert total_tries > 20 and total_readings > 20
    # readings inside the BCD (the last ones come after it, when the runs have converged)
    for trip in (2, total_readings // 4, total_readings // 2, 3 * total_readings // 4):
        clock = JumpClock(trip)
        result = _plan(clock, counts, box)
        assert result.status == PlanStatus.TIME_LIMIT, trip
        assert result.message == 'time limit of 10 s reached'
        # nothing was started once the limit had passed, and the portfolio was cut short
        assert counts['steps_after'] == 0 and counts['tries_after'] == 0, (trip, counts)
        assert counts['tries'] < total_tries
        assert result.iterations <= reference.iterations
        # the best plan so far: it meets every true constraint but (maybe) the demand
        assert set(result.evaluation.failed()) <= {'demand'}, result.evaluation.failed()
        assert result.q_xy_m.shape == reference.q_xy_m.shape


def test_plans_are_identical_when_the_limit_is_not_reached():
    cfg = load_config(None, SETS)
    timed = plan_mission(cfg, planner=Planner())
    still = plan_mission(cfg, planner=Planner(clock=JumpClock()))
    assert timed.status == still.status == PlanStatus.OPTIMAL
    assert timed.iterations == still.iterations
    np.testing.assert_array_equal(timed.q_xy_m, still.q_xy_m)
    np.testing.assert_array_equal(timed.tau, still.tau)
    np.testing.assert_array_equal(timed.eta, still.eta)


def test_a_limit_that_cannot_be_held_is_refused_up_front():
    check_time_limit(40, 1e-6)          # tiny N: the start plan comes back (time_limit)
    check_time_limit(100_000, 15.0)
    with pytest.raises(ConfigError) as err:
        check_time_limit(200_000, 1.0)
    text = str(err.value)
    assert text.startswith('solver.time_limit_s = 1 s cannot be held at N = 200000 slots')
    assert 'allowed: solver.time_limit_s >= 1.73 s, or N <= 120000' in text
    # through the planner: refused before any work (the clock is never read)
    clock = JumpClock()
    cfg = load_config(None, ['scenario.duration_s=100000', 'scenario.slot_s=0.5',
                             'solver.time_limit_s=1'])
    with pytest.raises(ConfigError):
        plan_mission(cfg, planner=Planner(clock=clock))
    assert clock.readings == 0


def test_uavbc_plan_refuses_it_with_one_line_and_exit_2():
    done = subprocess.run([str(BIN / 'uavbc'), 'plan', '--set', 'scenario.duration_s=100000',
                           '--set', 'scenario.slot_s=0.5', '--set', 'solver.time_limit_s=1'],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(
        'uavbc: error: solver.time_limit_s = 1 s cannot be held at N = 200000 slots')
    assert done.stdout == ''
