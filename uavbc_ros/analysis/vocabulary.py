"""One vocabulary for the mission summaries of ``uavbc mission`` and ``uavbc report``.

``uavbc mission --summary-json`` (what the runner observed on the topics,
:mod:`uavbc_ros.nodes.mission_observer`) and ``uavbc report`` (what a bag holds,
:mod:`uavbc_ros.analysis.mission`) name a quantity both report with one key of
:data:`SHARED_KEYS`, and compute it with the functions below:

* the **mission window** is [t0, t0 + (N + 1) delta_t] of the final schedule (t0 its
  ``start_time``): the slots 0..N including the final hover (docs/model.md);
* ``energy_*`` are statistics of the ``energy_j`` samples whose stamp (the ROS time the
  value refers to; the receive time for unstamped legacy samples) lies in the mission
  window (:func:`energy_stats`), so samples of the harvest-only time before t0 or after
  the end, which one of the two may have seen and the other not, do not count;
* ``deviation_*`` are over the poses stamped in the mission window, each the horizontal
  distance from the plan in force, linear between q_n and q_{n+1} (q_N held in slot N);
* ``replans`` is the number of distinct ``plan_id`` values of the schedules, minus one
  (:func:`replans_from_plan_ids`);
* ``planned_bits`` is sum_n tau_n delta_t R_d(q_n, eta_n) (P1:a, Lemma 1) on the final
  plan and schedule, paired by plan stamp; ``delivered_bits`` the last ``delivered_bits``.

The mission summary keeps its older names as aliases (:data:`MISSION_ALIASES`).
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Sequence

import numpy as np

#: Keys both summaries carry, with one meaning (module docstring).
SHARED_KEYS = ('planned_bits', 'delivered_bits', 'energy_min_j', 'energy_mean_j',
               'energy_final_j', 'energy_samples', 'deviation_max_m', 'deviation_mean_m',
               'deviation_samples', 'replans', 'plan_ids', 'plan_messages',
               'schedule_messages', 'mission_start_s', 'mission_end_s', 'slot_s',
               'num_slots')
#: Older key of the ``uavbc mission`` summary -> its shared name (both are written).
MISSION_ALIASES = {'min_energy_j': 'energy_min_j', 'final_energy_j': 'energy_final_j',
                   'max_deviation_m': 'deviation_max_m',
                   'mean_deviation_m': 'deviation_mean_m', 'plans_received': 'plan_messages'}


def mission_window_s(start_s: float | None, slot_s: float | None, num_slots: int | None
                     ) -> tuple[float, float] | None:
    """[t0, t0 + (N + 1) delta_t] of a schedule, or None without one."""
    if start_s is None or slot_s is None or num_slots is None:
        return None
    return float(start_s), float(start_s) + (int(num_slots) + 1) * float(slot_s)


def energy_stats(stamps_s: Sequence[float], values_j: Sequence[float],
                 window: tuple[float, float] | None) -> dict[str, Any]:
    """energy_min_j, energy_mean_j, energy_final_j, energy_samples of the samples in window.

    ``window`` None takes every sample.  The final energy is that of the latest stamp (of
    equal stamps, the last received: samples of one topic may arrive out of stamp order
    behind others).  Without a sample the three values are None and the count 0.
    """
    t = np.asarray(stamps_s, dtype=float)
    v = np.asarray(values_j, dtype=float)
    keep = np.isfinite(v)
    if window is not None:
        keep &= (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    t, v = t[keep], v[keep]
    if v.size == 0:
        return {'energy_min_j': None, 'energy_mean_j': None, 'energy_final_j': None,
                'energy_samples': 0}
    return {'energy_min_j': float(np.min(v)), 'energy_mean_j': float(np.mean(v)),
            'energy_final_j': float(v[int(np.flatnonzero(t == t.max())[-1])]),
            'energy_samples': int(v.size)}


def deviation_stats(deviations_m: Iterable[float]) -> dict[str, Any]:
    """deviation_max_m, deviation_mean_m, deviation_samples of per-pose deviations [m]."""
    d = np.asarray([x for x in deviations_m if math.isfinite(x)], dtype=float)
    if d.size == 0:
        return {'deviation_max_m': None, 'deviation_mean_m': None, 'deviation_samples': 0}
    return {'deviation_max_m': float(np.max(d)), 'deviation_mean_m': float(np.mean(d)),
            'deviation_samples': int(d.size)}


def replans_from_plan_ids(plan_ids: Iterable[int]) -> int | None:
    """Distinct plan ids minus one (None without a schedule)."""
    ids = {int(i) for i in plan_ids}
    return len(ids) - 1 if ids else None


def with_mission_aliases(summary: dict[str, Any]) -> dict[str, Any]:
    """Add the older mission keys (:data:`MISSION_ALIASES`) with their shared values."""
    for old, new in MISSION_ALIASES.items():
        if new in summary:
            summary[old] = summary[new]
    return summary
