"""The mission plots' own logic: which part of each plan was in force over time."""

import numpy as np
import pytest

from uavbc_ros.analysis.mission import PlanRecord
from uavbc_ros.analysis.plots import plan_in_force


def _plan(t_s, stamps, x0):
    stamps = np.asarray(stamps, dtype=float)
    xyz = np.column_stack([x0 + stamps, 2.0 * stamps, np.full(stamps.size, 10.0)])
    return PlanRecord(t_s=t_s, stamps_s=stamps, xyz_m=xyz)


def test_each_plan_is_in_force_from_its_arrival_to_the_next():
    """Plan 0 (waypoints at 0..4 s) until plan 1 arrives at 2.5 s, then plan 1 to 6 s."""
    plans = [_plan(0.0, [0, 1, 2, 3, 4], 0.0), _plan(2.5, [2, 3, 4, 5, 6], 100.0)]
    parts = plan_in_force(plans)
    assert len(parts) == 2
    (t0, xy0), (t1, xy1) = parts
    np.testing.assert_allclose(t0, [0, 1, 2, 2.5])
    np.testing.assert_allclose(xy0[-1], [2.5, 5.0])  # plan 0 interpolated at the switch
    np.testing.assert_allclose(t1, [2.5, 3, 4, 5, 6])
    np.testing.assert_allclose(xy1[0], [102.5, 5.0])  # plan 1 at the same instant
    np.testing.assert_allclose(xy1[-1], [106.0, 12.0])


def test_a_plan_replaced_before_its_first_waypoint_has_no_part():
    plans = [_plan(0.0, [0, 1, 2], 0.0), _plan(5.0, [6, 7, 8], 0.0), _plan(5.5, [6, 7], 0.0)]
    parts = plan_in_force(plans)
    assert parts[1][0].size == 0 and parts[1][1].shape == (0, 2)
    np.testing.assert_allclose(parts[0][0], [0, 1, 2])
    np.testing.assert_allclose(parts[2][0], [6, 7])
    assert parts[2][1][0] == pytest.approx([6.0, 12.0])
