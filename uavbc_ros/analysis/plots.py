"""PNG plots of a recorded mission (matplotlib, Agg canvas, no pyplot state).

Four figures, each from :class:`~uavbc_ros.analysis.mission.MissionData`:

* ``trajectory.png``: the plan in force over mission time (each plan from its arrival to the
  next replan, coloured by the time of each waypoint), the parts replaced by a replan, and
  the flown poses, over the source and destination;
* ``schedule.png``: tau_n and eta_n over mission time (final schedule, first one dotted if
  replanned), eta on [0, eta_max];
* ``energy.png``: recorded energy buffer against the planned stored energy (eq. 8), in µJ;
* ``delivered_bits.png``: cumulative delivered bits against the plan (P1:a).

Every time axis is mission time [s] (0 = the schedule's start).
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
import numpy as np

from .mission import MissionData, PlannedCurves, PlanRecord
from ..core.model import Scenario


def _legend(ax) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc='best', fontsize=8)


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def _mission_time(data: MissionData, t_s: np.ndarray) -> np.ndarray:
    start = data.mission_start_s
    return np.asarray(t_s) - (start if start is not None else 0.0)


def plan_in_force(plans: list[PlanRecord]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Return the part of each plan that was in force: ``[(stamps_s, xy_m)]``, one per plan.

    Plan k governs from its arrival (bag time ``t_s``; the first plan from its first
    waypoint) until the next plan arrives; the waypoints in that window are kept, with the
    plan interpolated at both ends so consecutive parts join.  A plan replaced before its
    first waypoint contributes an empty part.
    """
    out = []
    for k, plan in enumerate(plans):
        stamps = np.asarray(plan.stamps_s, dtype=float)
        lo = stamps[0] if k == 0 else max(plan.t_s, stamps[0])
        hi = stamps[-1] if k + 1 == len(plans) else min(plans[k + 1].t_s, stamps[-1])
        if hi < lo:
            out.append((np.zeros(0), np.zeros((0, 2))))
            continue
        inside = stamps[(stamps > lo) & (stamps < hi)]
        t = np.concatenate([[lo], inside, [hi]])
        xy = np.column_stack([np.interp(t, stamps, plan.xyz_m[:, i]) for i in range(2)])
        out.append((t, xy))
    return out


def plot_trajectory(data: MissionData, sc: Scenario, positions_source: str, path: Path
                    ) -> Path:
    """Plan in force over mission time, replaced plan parts and flown path, with w_s, w_d."""
    fig = Figure(figsize=(7.6, 5.0))
    ax = fig.add_subplot(1, 1, 1)
    parts = plan_in_force(data.plans)
    start = data.mission_start_s if data.mission_start_s is not None else 0.0
    for k, plan in enumerate(data.plans[:-1]):
        ax.plot(plan.xyz_m[:, 0], plan.xyz_m[:, 1], ':', color='0.6', lw=1.0,
                label='replaced part of a plan' if k == 0 else None)
    segments, times = [], []
    for t, xy in parts:
        if t.size >= 2:
            segments += [xy[i:i + 2] for i in range(t.size - 1)]
            times += list(0.5 * (t[:-1] + t[1:]) - start)
    if segments:
        lines = LineCollection(segments, cmap='viridis', lw=2.4)
        lines.set_array(np.asarray(times))
        ax.add_collection(lines)
        bar = fig.colorbar(lines, ax=ax, pad=0.02)
        bar.set_label('mission time of the plan in force [s]')
        ax.plot([], [], '-', color='tab:green', lw=2.4,
                label='plan in force ({} plan{})'.format(len(data.plans),
                                                         's' if len(data.plans) > 1 else ''))
    for k, (t, xy) in enumerate(parts[1:], start=1):
        if t.size:
            ax.plot(xy[0, 0], xy[0, 1], 'D', color='k', ms=5, mfc='w',
                    label='replan takes over' if k == 1 else None)
            ax.annotate('{:.0f} s'.format(t[0] - start), xy[0], xytext=(4, 4),
                        textcoords='offset points', fontsize=7)
    if data.pose_xyz_m.shape[0]:
        ax.plot(data.pose_xyz_m[:, 0], data.pose_xyz_m[:, 1], '-', color='tab:orange',
                lw=1.0, alpha=0.9, label='flown (pose)')
    ax.plot(*sc.source_xy_m, 'k^', ms=10, label='source $w_s$')
    ax.plot(*sc.destination_xy_m, 'ks', ms=9, mfc='none', mew=2, label='destination $w_d$')
    ax.plot(*sc.start_xy_m, 'go', ms=7, label='start $q_I$')
    ax.plot(*sc.end_xy_m, 'rx', ms=9, mew=2, label='end $q_F$')
    ax.autoscale_view()
    ax.set_xlabel('x [m] (east)')
    ax.set_ylabel('y [m] (north)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.set_title('Trajectory (source/destination from {})'.format(positions_source))
    _legend(ax)
    fig.tight_layout()
    return _save(fig, path)


def _slot_edges_s(sched, start_s: float) -> np.ndarray:
    """Mission-time edges of the slots of a schedule: slot n spans [n, n + 1) slot_s."""
    return sched.start_s - start_s + np.arange(sched.tau.size + 1) * sched.slot_s


def plot_schedule(data: MissionData, path: Path, eta_max: float | None = None) -> Path:
    """tau_n and eta_n over mission time, final schedule (first schedule dotted).

    The eta axis spans [0, eta_max] (constraint P1:h) when ``eta_max`` is given.
    """
    fig = Figure(figsize=(7.0, 5.0))
    ax_tau = fig.add_subplot(2, 1, 1)
    ax_eta = fig.add_subplot(2, 1, 2, sharex=ax_tau)
    sched = data.final_schedule
    start = data.mission_start_s if data.mission_start_s is not None else 0.0
    if sched is not None:
        if len(data.schedules) > 1:
            first = data.schedules[0]
            edges = _slot_edges_s(first, start)
            ax_tau.stairs(first.tau, edges, baseline=None, linestyle=':', color='0.5',
                          label='first schedule (plan {})'.format(first.plan_id))
            ax_eta.stairs(first.eta, edges, baseline=None, linestyle=':', color='0.5',
                          clip_on=False)
        edges = _slot_edges_s(sched, start)
        ax_tau.stairs(sched.tau, edges, baseline=None, color='tab:blue', lw=1.6,
                      label='final schedule (plan {})'.format(sched.plan_id))
        ax_eta.stairs(sched.eta, edges, baseline=None, color='tab:green', lw=1.6,
                      clip_on=False)
        _legend(ax_tau)
    ax_tau.set_ylabel(r'$\tau_n$ (backscatter share)')
    ax_tau.set_ylim(-0.05, 1.05)
    ax_eta.set_ylabel(r'$\eta_n$ (reflection)')
    if eta_max is not None:
        ax_eta.set_ylim(0.0, eta_max)
        ax_eta.set_yticks(np.linspace(0.0, eta_max, 6))
    ax_eta.set_xlabel(r'mission time [s] (slot $n$ spans $[n, n + 1)\,\delta_t$)')
    for ax in (ax_tau, ax_eta):
        ax.grid(True, alpha=0.3)
    ax_tau.set_title('Time split and reflection coefficient per slot')
    fig.tight_layout()
    return _save(fig, path)


def plot_energy(data: MissionData, curves: PlannedCurves | None, path: Path) -> Path:
    """Plot the recorded energy buffer over mission time, with the planned stored energy."""
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    if 'energy_j' in data.series:
        t, e = data.series['energy_j']
        ax.plot(_mission_time(data, t), e * 1e6, '-', color='tab:red', lw=1.2,
                label='energy_j (recorded)')
    if curves is not None:
        ax.step(np.concatenate([[0.0], curves.slot_end_s]),
                np.concatenate([[curves.initial_energy_j], curves.energy_j]) * 1e6,
                '--', where='post', color='0.3', lw=1.0, label='planned (eq. 8, slot ends)')
    ax.set_xlabel('mission time [s]')
    ax.set_ylabel('stored energy [µJ]')
    ax.grid(True, alpha=0.3)
    _legend(ax)
    ax.set_title('Energy buffer')
    fig.tight_layout()
    return _save(fig, path)


def plot_delivered(data: MissionData, curves: PlannedCurves | None, path: Path) -> Path:
    """Cumulative delivered bits against the planned cumulative bits."""
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    if curves is not None:
        ax.step(np.concatenate([[0.0], curves.slot_end_s]),
                np.concatenate([[0.0], np.cumsum(curves.bits_per_slot)]) / 1e6, '--',
                where='post', color='0.3', lw=1.0, label='planned (sum tau dt R_d)')
    if 'delivered_bits' in data.series:
        t, bits = data.series['delivered_bits']
        ax.plot(_mission_time(data, t), bits / 1e6, '-', color='tab:purple', lw=1.4,
                label='delivered_bits (recorded)')
    ax.set_xlabel('mission time [s]')
    ax.set_ylabel('cumulative bits [Mbit]')
    ax.grid(True, alpha=0.3)
    _legend(ax)
    ax.set_title('Delivered bits against the plan')
    fig.tight_layout()
    return _save(fig, path)


def write_plots(data: MissionData, sc: Scenario, curves: PlannedCurves | None,
                positions_source: str, out_dir: Path) -> list[Path]:
    """Write the four PNGs into ``out_dir``; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        plot_trajectory(data, sc, positions_source, out_dir / 'trajectory.png'),
        plot_schedule(data, out_dir / 'schedule.png', eta_max=sc.eta_max),
        plot_energy(data, curves, out_dir / 'energy.png'),
        plot_delivered(data, curves, out_dir / 'delivered_bits.png'),
    ]
