"""Each concept has one definition: Schedule/Mode/Command, the exceptions, ``num_slots``."""

import ast
from pathlib import Path

import numpy as np
import pytest

from uavbc_ros.core import errors, executor_schedule as es
from uavbc_ros.core.config import Config
from uavbc_ros.core.model import Scenario
from uavbc_ros.nodes import conversions as cv

pytestmark = pytest.mark.ros

PACKAGE = Path(__file__).resolve().parents[1] / 'uavbc_ros'


def test_conversions_reexport_the_core_family():
    assert cv.Schedule is es.Schedule and cv.Mode is es.Mode and cv.Command is es.Command
    assert cv.slot_index_at is es.slot_index_at
    cmd = cv.Command(cv.Mode.BACKSCATTER, 0.2, 3)
    assert cmd.slot_index == cmd.slot == 3 and cmd.stamp_s is None and cmd.plan_id == 0


def test_num_slots_is_n_for_scenario_path_and_schedule():
    cfg = Config.from_flat({'scenario.duration_s': 4.0, 'scenario.slot_s': 0.5})
    n = cfg.num_slots
    assert n == 8 and Scenario.from_config(cfg).num_slots == n
    q = np.zeros((n + 1, 2))
    path = cv.path_to_plan(cv.plan_to_path(q, 10.0, 20.0, 0.5))
    sched = cv.Schedule(20.0, 0.5, 0, np.zeros(n + 1), np.zeros(n + 1))
    assert (path.num_slots, path.num_points) == (n, n + 1)
    assert (sched.num_slots, sched.num_points) == (n, n + 1)
    assert sched.end_time_s == pytest.approx(20.0 + (n + 1) * 0.5)
    assert sched.slot_index(sched.end_time_s - 0.01) == n
    assert sched.slot_index(sched.end_time_s) is None
    # the executor's phases: slot N is the last executed one, N + 1 the safe mode after it
    assert es.phase_at(sched, sched.end_time_s - 0.01).slot == n
    assert es.phase_at(sched, sched.end_time_s).slot == n + 1
    # expected_slots is N in both validators
    es.validate_schedule(sched, 0.5, expected_slots=n)
    cv.schedule_from_msg(cv.schedule_to_msg(sched), expected_slots=n)
    with pytest.raises(es.ScheduleError, match='N = 9'):
        es.validate_schedule(sched, 0.5, expected_slots=n + 1)


def test_schedule_refuses_an_array_as_plan_id():
    with pytest.raises(TypeError, match='start_time_s, slot_s, plan_id, tau, eta'):
        cv.Schedule(0.0, 0.5, np.zeros(3), np.zeros(3), 0)


def _public_exceptions():
    """Return (module path, class name) of every public exception class of the package."""
    found = []
    for path in sorted(PACKAGE.rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and not node.name.startswith('_'):
                bases = [ast.unparse(b) for b in node.bases]
                if any(b.endswith(('Error', 'Exception')) for b in bases):
                    found.append((path.relative_to(PACKAGE).as_posix(), node.name))
    return found


def test_every_public_exception_lives_in_core_errors():
    found = _public_exceptions()
    assert {name for _, name in found} >= {'ConfigError', 'BagError', 'MissionError'}
    assert [item for item in found if item[0] != 'core/errors.py'] == []
    # and the modules that raise them still export them
    from uavbc_ros.analysis import bag, bag_repair
    from uavbc_ros.commands import mission, sweep
    from uavbc_ros.core import config, tau_step
    from uavbc_ros.nodes import param_check, recorder_node
    assert bag.BagError is errors.BagError and bag_repair.RepairError is errors.RepairError
    assert mission.MissionError is errors.MissionError and sweep.SpecError is errors.SpecError
    assert config.ConfigError is errors.ConfigError
    assert tau_step.SubproblemError is errors.SubproblemError
    assert param_check.UnknownParameterError is errors.UnknownParameterError
    assert recorder_node.RecorderError is errors.RecorderError
