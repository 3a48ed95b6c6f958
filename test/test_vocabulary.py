"""The shared definitions of the mission summaries (uavbc_ros.analysis.vocabulary)."""

import pytest

from uavbc_ros.analysis import vocabulary as vb


def test_energy_stats_count_only_the_mission_window():
    window = vb.mission_window_s(10.0, 0.5, 3)       # [10, 12] s: slots 0..3
    assert window == (10.0, 12.0)
    stamps = [9.0, 9.99, 10.0, 11.0, 12.0, 12.5]
    values = [0.0, 0.0, 2e-6, 4e-6, 3e-6, 9.0]     # before t0 (0 J) and after the end
    stats = vb.energy_stats(stamps, values, window)
    assert stats == {'energy_min_j': 2e-6, 'energy_mean_j': pytest.approx(3e-6),
                     'energy_final_j': 3e-6, 'energy_samples': 3}
    everything = vb.energy_stats(stamps, values, None)
    assert everything['energy_min_j'] == 0.0 and everything['energy_final_j'] == 9.0
    assert vb.energy_stats([], [], window) == {
        'energy_min_j': None, 'energy_mean_j': None, 'energy_final_j': None,
        'energy_samples': 0}


def test_replans_deviation_and_aliases():
    assert vb.replans_from_plan_ids([0, 1, 1, 2]) == 2
    assert vb.replans_from_plan_ids([]) is None
    assert vb.deviation_stats([0.5, 1.5, float('nan')]) == {
        'deviation_max_m': 1.5, 'deviation_mean_m': 1.0, 'deviation_samples': 2}
    summary = vb.with_mission_aliases({'energy_min_j': 1.0, 'deviation_max_m': 2.0,
                                       'plan_messages': 3})
    assert (summary['min_energy_j'], summary['max_deviation_m'],
            summary['plans_received']) == (1.0, 2.0, 3)
    assert set(vb.MISSION_ALIASES.values()) <= set(vb.SHARED_KEYS)
