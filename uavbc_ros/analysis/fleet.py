"""A fleet in one bag: its UB namespaces, the closest approach flown, and the fleet plots.

A fleet mission (``uavbc mission --set fleet.size=K --bag DIR``) records every UB's mission
topics under ``/ub<k>/`` in one bag.  ``uavbc report`` without ``--namespace`` then
reports every UB (:func:`mission_namespaces`) and draws them together:

* ``fleet_trajectory.png``: each UB's final plan (dashed) and flown poses (solid) in its
  own colour, with its q_I / q_F, over the source and the destination;
* ``fleet_schedule.png``: each UB's tau_n (and their sum, which the time sharing keeps
  <= 1) and eta_n over mission time.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Sequence

from matplotlib.figure import Figure
import numpy as np

from .bag import BagInfo
from .mission import MissionData
from .plots import _legend, _save, _slot_edges_s
from .topics import GLOBAL_TOPIC_SPECS, MISSION_TOPICS
from ..core.model import Scenario

#: Colours of the UBs (matplotlib's tab10 cycle).
COLOURS = ('tab:blue', 'tab:orange', 'tab:green', 'tab:red', 'tab:purple', 'tab:brown',
           'tab:pink', 'tab:gray', 'tab:olive', 'tab:cyan')


def mission_namespaces(info: BagInfo) -> list[str]:
    """Namespaces ('' for the root) whose mission topics the bag holds, sorted.

    ``/ub10`` sorts after ``/ub9`` (by the number after ``ub``).
    """
    found = set()
    for topic in info.topics:
        if topic in GLOBAL_TOPIC_SPECS:
            continue
        for spec in MISSION_TOPICS:
            suffix = '/' + spec.name
            if topic.endswith(suffix):
                found.add(topic[:-len(suffix)])

    def key(ns: str):
        tail = ns.rsplit('/', 1)[-1]
        number = tail[2:] if tail.startswith('ub') else ''
        return (ns.rsplit('/', 1)[0], int(number) if number.isdigit() else math.inf, ns)
    return sorted(found, key=key)


def closest_flown_m(tracks: Sequence[tuple[np.ndarray, np.ndarray]]) -> float | None:
    """Closest horizontal distance of two UBs at the same time [m], or None.

    ``tracks[k]`` = (stamps [s] (P,), xy [m] (P, 2)) of UB k, in stamp order; UB j is
    interpolated at UB i's stamps inside its own time span.
    """
    best = math.inf
    for (ta, xa), (tb, xb) in itertools.combinations(tracks, 2):
        ta, tb = np.asarray(ta, dtype=float), np.asarray(tb, dtype=float)
        if ta.size < 2 or tb.size < 2:
            continue
        inside = (ta >= tb[0]) & (ta <= tb[-1])
        if not np.any(inside):
            continue
        t = ta[inside]
        bx = np.interp(t, tb, np.asarray(xb)[:, 0])
        by = np.interp(t, tb, np.asarray(xb)[:, 1])
        xa = np.asarray(xa)[inside]
        best = min(best, float(np.min(np.hypot(xa[:, 0] - bx, xa[:, 1] - by))))
    return best if math.isfinite(best) else None


def pose_track(data: MissionData) -> tuple[np.ndarray, np.ndarray]:
    """(stamps, xy) of the poses of one UB, in stamp order, without repeated stamps."""
    stamps = np.asarray(data.pose_stamp_s, dtype=float)
    xy = np.asarray(data.pose_xyz_m, dtype=float).reshape(-1, 3)[:, :2]
    if stamps.size == 0:
        return stamps, xy
    order = np.argsort(stamps, kind='stable')
    stamps, xy = stamps[order], xy[order]
    keep = np.concatenate([[True], np.diff(stamps) > 0.0])
    return stamps[keep], xy[keep]


def plot_fleet_trajectory(datas: Sequence[MissionData], scenarios: Sequence[Scenario],
                          path: Path) -> Path:
    """Every UB's final plan and flown path, with its start and end, over w_s and w_d."""
    fig = Figure(figsize=(7.6, 5.4))
    ax = fig.add_subplot(1, 1, 1)
    for k, (data, sc) in enumerate(zip(datas, scenarios)):
        colour = COLOURS[k % len(COLOURS)]
        name = data.namespace.strip('/') or 'UB {}'.format(k)
        plan = data.final_plan
        if plan is not None:
            ax.plot(plan.xyz_m[:, 0], plan.xyz_m[:, 1], '--', color=colour, lw=1.2,
                    label='{} plan'.format(name))
        if data.pose_xyz_m.shape[0]:
            ax.plot(data.pose_xyz_m[:, 0], data.pose_xyz_m[:, 1], '-', color=colour,
                    lw=2.0, alpha=0.7, label='{} flown'.format(name))
        ax.plot(*sc.start_xy_m, 'o', color=colour, ms=7)
        ax.plot(*sc.end_xy_m, 'x', color=colour, ms=9, mew=2)
    if scenarios:
        sc = scenarios[0]
        ax.plot(*sc.source_xy_m, 'k^', ms=10, label='source $w_s$')
        ax.plot(*sc.destination_xy_m, 'ks', ms=9, mfc='none', mew=2,
                label='destination $w_d$')
    ax.plot([], [], 'ko', ms=6, label='start $q_I$ (UB colour)')
    ax.plot([], [], 'kx', ms=8, mew=2, label='end $q_F$')
    ax.set_xlabel('x [m] (east)')
    ax.set_ylabel('y [m] (north)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.set_title('Fleet of {} UBs: plans and flown paths'.format(len(datas)))
    _legend(ax)
    fig.tight_layout()
    return _save(fig, path)


def plot_fleet_schedule(datas: Sequence[MissionData], path: Path,
                        eta_max: float | None = None) -> Path:
    """Every UB's tau_n and their sum (time sharing: <= 1), and every UB's eta_n."""
    fig = Figure(figsize=(7.0, 5.4))
    ax_tau = fig.add_subplot(2, 1, 1)
    ax_eta = fig.add_subplot(2, 1, 2, sharex=ax_tau)
    starts = [d.mission_start_s for d in datas if d.mission_start_s is not None]
    start = min(starts) if starts else 0.0
    total, total_edges = None, None
    for k, data in enumerate(datas):
        sched = data.final_schedule
        if sched is None:
            continue
        colour = COLOURS[k % len(COLOURS)]
        name = data.namespace.strip('/') or 'UB {}'.format(k)
        edges = _slot_edges_s(sched, start)
        ax_tau.stairs(sched.tau, edges, baseline=None, color=colour, lw=1.4,
                      label='{} (plan {})'.format(name, sched.plan_id))
        ax_eta.stairs(sched.eta, edges, baseline=None, color=colour, lw=1.4, clip_on=False)
        if total is None:
            total, total_edges = np.array(sched.tau, dtype=float), edges
        elif total.shape == sched.tau.shape:
            total = total + sched.tau
    if total is not None and len(datas) > 1:
        ax_tau.stairs(total, total_edges, baseline=None, color='k', lw=0.9, linestyle=':',
                      label=r'$\sum_k \tau_{k,n}$ (<= 1)')
    _legend(ax_tau)
    ax_tau.set_ylabel(r'$\tau_{k,n}$ (backscatter share)')
    ax_tau.set_ylim(-0.05, 1.1)
    ax_eta.set_ylabel(r'$\eta_{k,n}$ (reflection)')
    if eta_max is not None:
        ax_eta.set_ylim(0.0, eta_max)
    ax_eta.set_xlabel(r'mission time [s] (slot $n$ spans $[n, n + 1)\,\delta_t$)')
    for ax in (ax_tau, ax_eta):
        ax.grid(True, alpha=0.3)
    ax_tau.set_title('Fleet time sharing and reflection coefficients per slot')
    fig.tight_layout()
    return _save(fig, path)
