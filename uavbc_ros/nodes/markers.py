"""The planner's ``markers`` (visualization_msgs/MarkerArray) for RViz and Foxglove.

:func:`plan_markers` describes the scene of one plan as plain :class:`MarkerSpec` values
(no ROS needed, so the content is testable anywhere): the source S and destination D on
the ground, q_I and q_F, the plan coloured by its harvest/backscatter split, the hover
spots with their durations, and the UB at its last pose.  :func:`to_marker_array` turns
them into a visualization_msgs/MarkerArray; the message package is imported only there.

Geometry (``docs/model.md``, slot convention): in slot n the UB moves linearly from q_n to
q_{n+1} and first harvests for (1 - tau_n) delta_t, then backscatters for tau_n delta_t, so
the segment q_n -> q_{n+1} is drawn harvest-coloured up to q_n + (1 - tau_n)(q_{n+1} - q_n)
and backscatter-coloured from there.  Slot N is the final hover at q_F.  A hover spot is a
run of slots in which the UB does not move (|q_{n+1} - q_n| below ``HOVER_TOL_M``), with
the final slot N counted at q_F; its text is the hover time in s.

Namespaces (``ns``) and ids: the first marker is a DELETEALL (clears the markers of an
earlier plan, such as hover spots that a replan removed); then ``source``, ``destination``,
``q_I``, ``q_F``, ``plan`` (0: harvest segments, 1: backscatter segments; left out when
empty), ``hover`` and
``hover_text`` (id k for the k-th spot), ``labels`` (0..3: S, D, q_I, q_F) and ``ub`` (0: the
UB, only once a pose is known).  Colours are RGBA in [0, 1].
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

#: visualization_msgs/Marker type and action constants (the message's values).
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST = 0, 1, 2, 3, 4, 5
TEXT_VIEW_FACING = 9
ADD, DELETEALL = 0, 3
#: Consecutive plan positions closer than this are a hover [m].
HOVER_TOL_M = 1e-3

#: RGBA colours of the scene.
HARVEST_RGBA = (0.10, 0.70, 0.20, 1.0)       # green: harvesting
BACKSCATTER_RGBA = (0.95, 0.45, 0.05, 1.0)   # orange: backscattering
SOURCE_RGBA = (0.85, 0.10, 0.10, 1.0)
DESTINATION_RGBA = (0.10, 0.30, 0.90, 1.0)
ENDPOINT_RGBA = (0.40, 0.40, 0.40, 1.0)
HOVER_RGBA = (0.60, 0.20, 0.80, 0.6)
TEXT_RGBA = (1.0, 1.0, 1.0, 1.0)
UB_RGBA = (1.0, 0.85, 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class MarkerSpec:
    """One visualization_msgs/Marker, as plain values (positions in m, ENU, ``frame_id``)."""

    ns: str
    id: int     # noqa: A003 (the Marker field)
    type: int   # noqa: A003 (the Marker field)
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale_m: tuple[float, float, float] = (1.0, 1.0, 1.0)
    rgba: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    points_m: tuple[tuple[float, float, float], ...] = ()
    text: str = ''
    action: int = ADD
    stamp_ns: int = 0


def _xyz(xy: Sequence[float], z_m: float) -> tuple[float, float, float]:
    return (float(xy[0]), float(xy[1]), float(z_m))


def split_segments(q_xy_m: np.ndarray, tau: np.ndarray, altitude_m: float
                   ) -> tuple[list, list]:
    """Harvest and backscatter line segments of the plan, as two lists of point pairs.

    Segment n (n = 0..N-1) from q_n to q_{n+1} is split at the fraction 1 - tau_n; parts of
    zero length (tau_n = 0 or 1, or a hover) are left out.
    """
    q = np.asarray(q_xy_m, dtype=float)
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    harvest, backscatter = [], []
    for n in range(q.shape[0] - 1):
        a, b = q[n], q[n + 1]
        if float(np.linalg.norm(b - a)) < HOVER_TOL_M:
            continue
        mid = a + (1.0 - tau[n]) * (b - a)
        if tau[n] < 1.0:
            harvest.append((_xyz(a, altitude_m), _xyz(mid, altitude_m)))
        if tau[n] > 0.0:
            backscatter.append((_xyz(mid, altitude_m), _xyz(b, altitude_m)))
    return harvest, backscatter


def hover_spots(q_xy_m: np.ndarray, slot_s: float) -> list[tuple[np.ndarray, float]]:
    """(position (2,), hover time [s]) of every hover spot, in slot order.

    A run of slots n with |q_{n+1} - q_n| < ``HOVER_TOL_M`` is one spot of (run length)
    delta_t; the final slot N (hover at q_F) adds delta_t to the spot at q_F.
    """
    q = np.asarray(q_xy_m, dtype=float)
    spots: list[tuple[np.ndarray, float]] = []
    run = 0
    for n in range(q.shape[0] - 1):
        if float(np.linalg.norm(q[n + 1] - q[n])) < HOVER_TOL_M:
            run += 1
            continue
        if run:
            spots.append((q[n].copy(), run * slot_s))
        run = 0
    spots.append((q[-1].copy(), (run + 1) * slot_s))    # slot N: the final hover at q_F
    return spots


def plan_markers(q_xy_m: np.ndarray, tau: np.ndarray, slot_s: float, altitude_m: float,
                 source_xy_m: Sequence[float], destination_xy_m: Sequence[float],
                 plan_id: int, stamp_ns: int = 0,
                 ub_xyz_m: Sequence[float] | None = None, ub_stamp_ns: int = 0
                 ) -> list[MarkerSpec]:
    """Return the markers of one plan (module docstring); ``ub_xyz_m`` adds the UB."""
    q = np.asarray(q_xy_m, dtype=float)
    h = float(altitude_m)
    size = max(0.5, min(5.0, 0.02 * float(np.ptp(q, axis=0).max() + abs(h))))
    ball = (size, size, size)
    text_h = (0.0, 0.0, 0.8 * size)
    out = [MarkerSpec(ns='', id=0, type=ARROW, action=DELETEALL, stamp_ns=stamp_ns)]

    def add(**kwargs) -> None:
        out.append(MarkerSpec(stamp_ns=stamp_ns, **kwargs))
    add(ns='source', id=0, type=CYLINDER, position_m=_xyz(source_xy_m, 0.5 * size),
        scale_m=(size, size, size), rgba=SOURCE_RGBA)
    add(ns='destination', id=0, type=CYLINDER, position_m=_xyz(destination_xy_m, 0.5 * size),
        scale_m=(size, size, size), rgba=DESTINATION_RGBA)
    add(ns='q_I', id=0, type=CUBE, position_m=_xyz(q[0], h), scale_m=ball, rgba=ENDPOINT_RGBA)
    add(ns='q_F', id=0, type=CUBE, position_m=_xyz(q[-1], h), scale_m=ball,
        rgba=ENDPOINT_RGBA)
    harvest, backscatter = split_segments(q, tau, h)
    width = (0.3 * size, 0.0, 0.0)
    for marker_id, segments, rgba in ((0, harvest, HARVEST_RGBA),
                                      (1, backscatter, BACKSCATTER_RGBA)):
        if not segments:
            continue
        add(ns='plan', id=marker_id, type=LINE_LIST, scale_m=width, rgba=rgba,
            points_m=tuple(p for pair in segments for p in pair))
    for k, (xy, hover_s) in enumerate(hover_spots(q, slot_s)):
        add(ns='hover', id=k, type=SPHERE, position_m=_xyz(xy, h),
            scale_m=(1.5 * size,) * 3, rgba=HOVER_RGBA)
        add(ns='hover_text', id=k, type=TEXT_VIEW_FACING,
            position_m=_xyz(xy, h + 1.5 * size), scale_m=text_h, rgba=TEXT_RGBA,
            text='hover {:.3g} s'.format(hover_s))
    for k, (label, xy, z) in enumerate((('S', source_xy_m, 2.0 * size),
                                        ('D', destination_xy_m, 2.0 * size),
                                        ('q_I', q[0], h + size), ('q_F', q[-1], h + size))):
        add(ns='labels', id=k, type=TEXT_VIEW_FACING, position_m=_xyz(xy, z), scale_m=text_h,
            rgba=TEXT_RGBA, text=label if k != 3 else 'q_F (plan {})'.format(plan_id))
    if ub_xyz_m is not None:
        out.append(MarkerSpec(ns='ub', id=0, type=SPHERE, position_m=tuple(
            float(v) for v in ub_xyz_m), scale_m=(1.2 * size,) * 3, rgba=UB_RGBA,
            stamp_ns=ub_stamp_ns))
    return out


def to_marker_array(specs: Sequence[MarkerSpec], frame_id: str):
    """visualization_msgs/MarkerArray of ``specs`` in ``frame_id`` (imports the package)."""
    from visualization_msgs.msg import Marker, MarkerArray

    from .conversions import time_to_msg_ns
    array = MarkerArray()
    for spec in specs:
        marker = Marker()
        marker.header.frame_id = frame_id
        marker.header.stamp = time_to_msg_ns(spec.stamp_ns)
        marker.ns, marker.id, marker.type, marker.action = (
            spec.ns, int(spec.id), int(spec.type), int(spec.action))
        marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = \
            spec.position_m
        marker.pose.orientation.w = 1.0
        marker.scale.x, marker.scale.y, marker.scale.z = spec.scale_m
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = spec.rgba
        marker.text = spec.text
        pts = []
        for x, y, z in spec.points_m:
            p = type(marker.pose.position)()
            p.x, p.y, p.z = float(x), float(y), float(z)
            pts.append(p)
        marker.points = pts
        array.markers.append(marker)
    return array
