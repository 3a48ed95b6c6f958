"""The path of the fixed-trajectory benchmark (``benchmark.fixed_path``).

``evenly_spaced`` is checked against an independent transcription of the MATLAB loop of
the research line's public code (td2510/Optimization-for-Multiple-UAV-Networks-Block-
coordinate-descent-versus-Genetic-algorithm-, ``DrawT-Traj-GA/Main_UB.m``), both paths
against the speed limit (eq. 1) and the end points (eq. 2), and a planned LFTra against
every true constraint.
"""

import numpy as np
import pytest

from uavbc_ros.core.config import Config, ConfigError
from uavbc_ros.core.model import fixed_trajectory, midpoint, Scenario, via_point
from uavbc_ros.core.planning.planner import plan_mission, Planner


def _scenario(**overrides):
    return Scenario.from_config(Config.from_flat(overrides))


def _matlab_colon(start, step, stop):
    """Return MATLAB's ``start:step:stop``: start + k step, k = 0 .. (stop - start) // step."""
    count = int(np.floor((stop - start) / step + 1e-10))
    return start + step * np.arange(count + 1)


def test_evenly_spaced_is_the_matlab_initial_trajectory():
    """T = 20 s, delta_t = 0.5 s (the MATLAB case): N = 40, N_seg = 19.5."""
    sc = _scenario(**{'scenario.duration_s': 20.0})
    q = fixed_trajectory(sc, 'evenly_spaced')
    # Main_UB.m: x = q_I:(q_e - q_I)/N_seg:q_e on the line through q_I and the midpoint,
    # then q_e appended; then x = q_e + step : step : q_F on the second line, q_F appended.
    n_seg = (40 - 1) / 2
    x1 = _matlab_colon(0.0, 10.0 / n_seg, 10.0)
    x2 = _matlab_colon(10.0 + 10.0 / n_seg, 10.0 / n_seg, 20.0)
    x = np.concatenate([x1, [10.0], x2, [20.0]])
    y = np.concatenate([-x1 + 10.0, [0.0], x2 - 10.0, [10.0]])  # m = -1, center 10; m = 1
    assert q.shape == (41, 2) == (x.size, 2)
    np.testing.assert_allclose(q[:, 0], x, atol=1e-12)
    np.testing.assert_allclose(q[:, 1], y, atol=1e-12)
    # the comment of the MATLAB loop: 10.5128:10/19.5:20
    assert q[21, 0] == pytest.approx(10.5128, abs=1e-4)


def test_evenly_spaced_never_hovers_for_even_n_and_one_slot_for_odd_n():
    for slots in (40, 41):
        sc = _scenario(**{'scenario.duration_s': slots * 0.5})
        q = fixed_trajectory(sc, 'evenly_spaced')
        steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
        assert q.shape == (slots + 1, 2)
        np.testing.assert_allclose(q[0], sc.start_xy_m)
        np.testing.assert_allclose(q[-1], sc.end_xy_m)
        at_mid = np.flatnonzero(np.linalg.norm(q - midpoint(sc), axis=1) < 1e-12)
        assert len(at_mid) == (1 if slots % 2 == 0 else 2)
        assert np.sum(steps < 1e-12) == (0 if slots % 2 == 0 else 1)
        regular = 2 * np.linalg.norm(midpoint(sc) - sc.start_xy_m) / (slots - 1)
        assert np.max(steps) == pytest.approx(regular, rel=1e-12)


@pytest.mark.parametrize('path', ['evenly_spaced', 'vmax_hover'])
@pytest.mark.parametrize('slots, speed_mps', [(3, 20.0), (4, 20.0), (5, 10.0), (9, 5.0),
                                              (14, 3.0), (50, 1.0), (200, 10.0), (501, 20.0)])
def test_fixed_paths_respect_the_speed_limit_and_end_points(path, slots, speed_mps):
    """Every step <= V_max delta_t (eq. 1); too short a T falls back to V_max and hover.

    Each case can reach q_F (N V_max delta_t >= |q_F - q_I| = 20 m); the evenly spaced path
    is too fast for (3, 20), (9, 5), (14, 3) and (50, 1).
    """
    assert slots * 0.5 * speed_mps >= 20.0
    sc = _scenario(**{'scenario.duration_s': slots * 0.5, 'scenario.max_speed_mps': speed_mps})
    q = fixed_trajectory(sc, path)
    assert q.shape == (slots + 1, 2)
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    assert np.all(steps <= sc.step_m * (1 + 1e-9)), (np.max(steps), sc.step_m)
    np.testing.assert_allclose(q[0], sc.start_xy_m)
    np.testing.assert_allclose(q[-1], sc.end_xy_m)
    legs = 2 * np.linalg.norm(midpoint(sc) - sc.start_xy_m) / (slots - 1)
    if path == 'evenly_spaced' and legs > sc.step_m:
        np.testing.assert_array_equal(q, via_point(sc, midpoint(sc)))


def test_fixed_path_key_is_validated():
    with pytest.raises(ConfigError, match='benchmark.fixed_path must be one of'):
        Config.from_flat({'benchmark.fixed_path': 'zigzag'})
    with pytest.raises(ValueError, match='fixed_path'):
        fixed_trajectory(_scenario(), 'zigzag')


@pytest.mark.parametrize('model', ['linear', 'nonlinear'])
def test_planned_fixed_trajectory_flies_the_path_and_meets_every_true_constraint(model):
    """LFTra/NLFTra with evenly_spaced: the plan is that path, every constraint holds."""
    cfg = Config.from_flat({'benchmark.fixed_path': 'evenly_spaced', 'harvest.model': model,
                            'scenario.duration_s': 10.0, 'cache.demand_bits': 1.0e5})
    result = plan_mission(cfg, 'fixed-trajectory', planner=Planner())
    np.testing.assert_array_equal(result.q_xy_m,
                                  fixed_trajectory(Scenario.from_config(cfg), 'evenly_spaced'))
    failed = [k for k, c in result.evaluation.constraints.items() if not c.holds]
    assert failed == [] and result.feasible, failed
    assert result.status.value == 'optimal'
    hover = plan_mission(cfg.updated({'benchmark.fixed_path': 'vmax_hover'}),
                         'fixed-trajectory', planner=Planner())
    assert not np.allclose(hover.q_xy_m, result.q_xy_m)
